//! The 23-degree-of-freedom vehicle: the sprung body in six, eight wheels in vertical travel
//! and eight in spin, and the steering system; stepped at a fixed rate by semi-implicit Euler.
//!
//! # Equations
//!
//! The body's velocities are in its own frame (x forward, y left, z up, ISO 8855) and obey
//! Newton-Euler: `m·(v̇ + ω×v) = F`, `I·ω̇ + ω×(I·ω) = M`. The unsprung masses move horizontally
//! with the body, so the total mass resists x and y and the sprung mass alone z; the yaw inertia
//! includes the wheels'. Each wheel centre moves vertically in the world under its tire's load,
//! its suspension force and its weight. The suspension force acts along the vertical between the
//! body at the wheel's station and the wheel centre; the tire's horizontal forces reach the body
//! at the axle's roll centre, so the roll and pitch arms are the height of the mass centre over
//! the roll centre (27.5 mm on the SECV). Each wheel spins under its drive torque (motor times
//! gear), the tire's longitudinal force times the rolling radius and rolling resistance, with the
//! wheel's inertia plus the rotor's reflected through the gear, as in the seed's §2.3.3.
//!
//! The twenty-third degree of freedom, the steering system, is here eight position-controlled
//! actuators (first-order lag, rate- and angle-limited) rather than a single steering column,
//! since each SECV wheel has its own.
//!
//! # Invariants
//!
//! A step reads only its arguments, allocates nothing and cannot fail: non-finite inputs are
//! replaced by zero, and a step whose result is not finite is undone (the state before it kept,
//! its transient slip cleared); both are counted in [`Health`].

use nalgebra::{Matrix3, Vector3};
use secv_schemas::vehicle::WHEELS;

use super::params::{GRAVITY_MPS2, Params};
use super::steering::ActuatorStep;
use super::tire::{MAX_SLIP_RATIO, MAX_TAN_SLIP_ANGLE};

/// What drives one wheel's motor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Drive {
    /// A motor current command, A.
    CurrentA(f64),
    /// A torque command at the wheel, N·m (turned into the current that gives it).
    WheelTorqueNm(f64),
}

/// The inputs the model is stepped with: per-wheel drive and steering commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inputs {
    /// Drive command of each motor.
    pub drive: [Drive; WHEELS],
    /// Commanded wheel angle of each actuator, rad (left positive).
    pub steer_rad: [f64; WHEELS],
}

impl Inputs {
    /// No drive, wheels straight.
    pub const ZERO: Inputs = Inputs {
        drive: [Drive::CurrentA(0.0); WHEELS],
        steer_rad: [0.0; WHEELS],
    };
}

/// The integrated state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Sprung-mass centre in the world (x, y, z up), m.
    pub position_m: Vector3<f64>,
    /// Roll, pitch, yaw (Z-Y-X Euler angles), rad; yaw is continuous, not wrapped.
    pub attitude_rad: Vector3<f64>,
    /// Sprung-mass centre velocity in the body frame, m/s.
    pub velocity_mps: Vector3<f64>,
    /// Body angular velocity in the body frame (p, q, r), rad/s.
    pub rate_radps: Vector3<f64>,
    /// World height of each wheel centre, m.
    pub wheel_z_m: [f64; WHEELS],
    /// Vertical velocity of each wheel centre, m/s.
    pub wheel_vz_mps: [f64; WHEELS],
    /// Spin rate of each wheel, rad/s (positive rolls forward).
    pub spin_radps: [f64; WHEELS],
    /// Angle of each wheel, rad (left positive).
    pub steer_rad: [f64; WHEELS],
    /// Longitudinal tread deflection of each tire, m (transient slip state).
    pub tread_x_m: [f64; WHEELS],
    /// Lateral tread deflection of each tire, m (transient slip state).
    pub tread_y_m: [f64; WHEELS],
}

/// What a step computed besides the new state: forces, currents, accelerations.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Outputs {
    /// Tire longitudinal force in the wheel frame, N.
    pub fx_n: [f64; WHEELS],
    /// Tire lateral force in the wheel frame, N.
    pub fy_n: [f64; WHEELS],
    /// Tire vertical load, N.
    pub fz_n: [f64; WHEELS],
    /// Tire aligning moment, N·m.
    pub mz_nm: [f64; WHEELS],
    /// Transient slip ratio.
    pub slip_ratio: [f64; WHEELS],
    /// Transient slip angle, rad (positive pushes the tire to its left).
    pub slip_angle_rad: [f64; WHEELS],
    /// Motor current that flows, A.
    pub current_a: [f64; WHEELS],
    /// Drive torque at the wheel (motor torque times gear ratio), N·m.
    pub wheel_torque_nm: [f64; WHEELS],
    /// Suspension compression from static (positive: bump), m.
    pub travel_m: [f64; WHEELS],
    /// Acceleration of the sprung-mass centre in body axes, gravity excluded, m/s².
    pub accel_mps2: [f64; 3],
}

/// Counters of what the model had to neutralise.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Health {
    /// Non-finite input values replaced by zero.
    pub nonfinite_inputs: u64,
    /// Steps undone because their result was not finite.
    pub nonfinite_steps: u64,
}

/// The vehicle model: parameters, state and the step.
#[derive(Debug, Clone)]
pub struct Vehicle {
    params: Params,
    state: State,
    outputs: Outputs,
    health: Health,
    mu: f64,
    substeps: u32,
    /// Inverses of the parameters the step divides by, computed once.
    inv: Inverses,
}

/// Inverses of parameters, so that the step multiplies instead of dividing.
#[derive(Debug, Clone, Copy)]
struct Inverses {
    spin_inertia: f64,
    unsprung: [f64; WHEELS],
    gear_ratio: f64,
    total_mass: f64,
    sprung_mass: f64,
    inertia: [f64; 3],
}

impl Inverses {
    fn of(p: &Params) -> Self {
        Inverses {
            spin_inertia: 1.0 / p.spin_inertia_kgm2,
            unsprung: p.unsprung_kg.map(|m| 1.0 / m),
            gear_ratio: 1.0 / p.gear_ratio,
            total_mass: 1.0 / p.total_kg,
            sprung_mass: 1.0 / p.sprung_kg,
            inertia: p.inertia_kgm2.map(|i| 1.0 / i),
        }
    }
}

/// Stiffness of the bump and rebound stops relative to the spring.
const STOP_STIFFNESS_RATIO: f64 = 10.0;
/// Speed below which rolling resistance fades in, rad/s of wheel spin.
const ROLLING_FADE_RADPS: f64 = 0.5;

impl Vehicle {
    /// A vehicle at rest at the origin heading +x on a road of friction `mu`, not yet settled;
    /// `substeps` integration steps are taken per call of [`Vehicle::step`].
    pub fn new(params: Params, mu: f64, substeps: u32) -> Self {
        let loads = params.static_wheel_loads_n();
        let mut wheel_z_m = [0.0; WHEELS];
        for w in 0..WHEELS {
            wheel_z_m[w] = params.tire_radius_m - loads[w] / params.tire_k_n_per_m;
        }
        let mean_wheel_z = wheel_z_m.iter().sum::<f64>() / WHEELS as f64;
        let mean_static = params.static_length_m.iter().sum::<f64>() / WHEELS as f64;
        let state = State {
            position_m: Vector3::new(0.0, 0.0, mean_wheel_z + mean_static),
            attitude_rad: Vector3::zeros(),
            velocity_mps: Vector3::zeros(),
            rate_radps: Vector3::zeros(),
            wheel_z_m,
            wheel_vz_mps: [0.0; WHEELS],
            spin_radps: [0.0; WHEELS],
            steer_rad: [0.0; WHEELS],
            tread_x_m: [0.0; WHEELS],
            tread_y_m: [0.0; WHEELS],
        };
        Vehicle {
            inv: Inverses::of(&params),
            params,
            state,
            outputs: Outputs::default(),
            health: Health::default(),
            mu,
            substeps: substeps.max(1),
        }
    }

    /// A vehicle that has settled on its suspension at rest (`settle_s` of simulated time with no
    /// input), then placed back at the origin heading +x.
    pub fn settled(params: Params, mu: f64, substeps: u32, dt_s: f64, settle_s: f64) -> Self {
        let mut v = Vehicle::new(params, mu, substeps);
        let n = (settle_s / dt_s).round() as u64;
        for _ in 0..n {
            v.step(&Inputs::ZERO, dt_s);
        }
        v.state.position_m.x = 0.0;
        v.state.position_m.y = 0.0;
        v.state.attitude_rad.z = 0.0;
        v
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// What the last step computed.
    pub fn outputs(&self) -> &Outputs {
        &self.outputs
    }

    /// Counters of neutralised values.
    pub fn health(&self) -> Health {
        self.health
    }

    /// Road friction coefficient.
    pub fn mu(&self) -> f64 {
        self.mu
    }

    /// Body-frame speed along x, m/s.
    pub fn speed_mps(&self) -> f64 {
        self.state.velocity_mps.x
    }

    /// Advances the model by `dt_s` (split into the sub-steps given at construction).
    pub fn step(&mut self, inputs: &Inputs, dt_s: f64) {
        let inputs = self.sanitise(inputs);
        let h = dt_s / f64::from(self.substeps);
        let act = self.params.actuators.over(h);
        for _ in 0..self.substeps {
            let before = self.state;
            self.substep(&inputs, h, &act);
            if !self.state_is_finite() {
                self.state = before;
                self.state.tread_x_m = [0.0; WHEELS];
                self.state.tread_y_m = [0.0; WHEELS];
                self.health.nonfinite_steps += 1;
            }
        }
    }

    fn sanitise(&mut self, inputs: &Inputs) -> Inputs {
        let mut out = *inputs;
        let mut bad = 0;
        for w in 0..WHEELS {
            let fix = |v: f64, bad: &mut u64| {
                if v.is_finite() {
                    v
                } else {
                    *bad += 1;
                    0.0
                }
            };
            out.steer_rad[w] = fix(out.steer_rad[w], &mut bad);
            out.drive[w] = match out.drive[w] {
                Drive::CurrentA(a) => Drive::CurrentA(fix(a, &mut bad)),
                Drive::WheelTorqueNm(t) => Drive::WheelTorqueNm(fix(t, &mut bad)),
            };
        }
        self.health.nonfinite_inputs += bad;
        out
    }

    fn state_is_finite(&self) -> bool {
        let s = &self.state;
        let v3 = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        let a8 = |a: &[f64; WHEELS]| a.iter().all(|x| x.is_finite());
        v3(&s.position_m)
            && v3(&s.attitude_rad)
            && v3(&s.velocity_mps)
            && v3(&s.rate_radps)
            && a8(&s.wheel_z_m)
            && a8(&s.wheel_vz_mps)
            && a8(&s.spin_radps)
            && a8(&s.steer_rad)
            && a8(&s.tread_x_m)
            && a8(&s.tread_y_m)
    }

    fn substep(&mut self, inputs: &Inputs, h: f64, act: &ActuatorStep) {
        let p = &self.params;
        let inv = &self.inv;
        let s = &mut self.state;
        let out = &mut self.outputs;
        let g = GRAVITY_MPS2;
        let inv_h = 1.0 / h;

        for w in 0..WHEELS {
            s.steer_rad[w] = act.advance(s.steer_rad[w], inputs.steer_rad[w]);
        }

        let (roll, pitch, yaw) = (s.attitude_rad.x, s.attitude_rad.y, s.attitude_rad.z);
        // The Z-Y-X (yaw, pitch, roll) rotation of nalgebra's `from_euler_angles`, built from
        // one sine and cosine per angle, each also used below. Its rows are the world axes in
        // body coordinates: row 2 is the world vertical, which carries the suspension forces and
        // the aligning moments.
        let (sr, cr) = roll.sin_cos();
        let (sp, cp_raw) = pitch.sin_cos();
        let (sy, cy) = yaw.sin_cos();
        let rot = Matrix3::new(
            cy * cp_raw,
            cy * sp * sr - sy * cr,
            cy * sp * cr + sy * sr,
            sy * cp_raw,
            sy * sp * sr + cy * cr,
            sy * sp * cr - cy * sr,
            -sp,
            cp_raw * sr,
            cp_raw * cr,
        );
        let row_x = Vector3::new(rot.m11, rot.m12, rot.m13);
        let row_y = Vector3::new(rot.m21, rot.m22, rot.m23);
        let up_b = Vector3::new(rot.m31, rot.m32, rot.m33);
        let v = s.velocity_mps;
        let om = s.rate_radps;
        // The contact patch lies the body's height below the suspension station of its wheel;
        // the velocity that adds to the station's is the same for every wheel.
        let patch_extra_w = rot * om.cross(&Vector3::new(0.0, 0.0, -s.position_m.z));
        let [sig_x, sig_y] = p.relaxation_m;
        let (inv_sig_x, inv_sig_y) = (1.0 / sig_x, 1.0 / sig_y);
        let tau_h = p.carcass_damping_s * inv_h;

        let mut tire_force_b = Vector3::zeros();
        let mut moment_b = Vector3::zeros();
        // Sums over the wheels of the suspension force, of its moment arms and of the aligning
        // moments: all act along the world vertical.
        let (mut susp_sum, mut susp_x, mut susp_y, mut mz_sum) = (0.0, 0.0, 0.0, 0.0);
        let mut spin_acc = [0.0; WHEELS];
        let mut wheel_acc = [0.0; WHEELS];

        for w in 0..WHEELS {
            let (xw, yw) = (p.wheel_x_m[w], p.wheel_y_m[w]);

            // Suspension: vertical distance from the body at the wheel's station to the wheel.
            let att_b = Vector3::new(xw, yw, 0.0);
            let station_vel_b = v + om.cross(&att_b);
            let length = s.position_m.z + up_b.dot(&att_b) - s.wheel_z_m[w];
            let length_rate = up_b.dot(&station_vel_b) - s.wheel_vz_mps[w];
            let mut f_susp = p.spring_n_per_m[w] * (p.free_length_m[w] - length)
                - p.damper_n_s_per_m[w] * length_rate;
            let travel = p.static_length_m[w] - length;
            let k_stop = STOP_STIFFNESS_RATIO * p.spring_n_per_m[w];
            if travel > p.bump_travel_m {
                f_susp += k_stop * (travel - p.bump_travel_m);
            } else if -travel > p.rebound_travel_m {
                f_susp -= k_stop * (-travel - p.rebound_travel_m);
            }
            out.travel_m[w] = travel;

            // Tire vertical load: a spring-damper that can only push.
            let deflection = p.tire_radius_m - s.wheel_z_m[w];
            let fz = if deflection > 0.0 {
                (p.tire_k_n_per_m * deflection - p.tire_c_n_s_per_m * s.wheel_vz_mps[w]).max(0.0)
            } else {
                0.0
            };
            let r_eff = p.tire_radius_m - deflection.clamp(0.0, 0.5 * p.tire_radius_m) / 3.0;

            // Contact-patch velocity in the wheel's ground frame, whose heading is yaw + steer.
            let vcx = row_x.dot(&station_vel_b) + patch_extra_w.x;
            let vcy = row_y.dot(&station_vel_b) + patch_extra_w.y;
            let (sd, cd) = s.steer_rad[w].sin_cos();
            let (sh, ch) = (sy * cd + cy * sd, cy * cd - sy * sd);
            let vx = ch * vcx + sh * vcy;
            let vy = -sh * vcx + ch * vcy;

            // Transient slip: tread deflections relax toward the sliding velocity (see tire.rs).
            let slide_x = s.spin_radps[w] * r_eff - vx;
            let ux_old = s.tread_x_m[w];
            let uy_old = s.tread_y_m[w];
            let ux = ((ux_old + slide_x * h) / (1.0 + vx.abs() * h * inv_sig_x))
                .clamp(-MAX_SLIP_RATIO * sig_x, MAX_SLIP_RATIO * sig_x);
            let uy = ((uy_old - vy * h) / (1.0 + vx.abs() * h * inv_sig_y))
                .clamp(-MAX_TAN_SLIP_ANGLE * sig_y, MAX_TAN_SLIP_ANGLE * sig_y);
            s.tread_x_m[w] = if fz > 0.0 { ux } else { 0.0 };
            s.tread_y_m[w] = if fz > 0.0 { uy } else { 0.0 };
            let kappa = (ux + tau_h * (ux - ux_old)) * inv_sig_x;
            let tan_alpha = (uy + tau_h * (uy - uy_old)) * inv_sig_y;
            let alpha = tan_alpha.atan();
            let tf = p.tire.forces(kappa, alpha, fz, self.mu);

            // Motor and wheel spin.
            let motor_speed = s.spin_radps[w] * p.gear_ratio;
            let command_a = match inputs.drive[w] {
                Drive::CurrentA(a) => a,
                Drive::WheelTorqueNm(t) => p
                    .motor
                    .current_for_torque_a(t * inv.gear_ratio, motor_speed),
            };
            let motor_torque = p.motor_table.torque_nm(command_a, motor_speed);
            let wheel_torque = motor_torque * p.gear_ratio;
            let rolling = p.rolling_resistance
                * fz
                * r_eff
                * (s.spin_radps[w] / ROLLING_FADE_RADPS).clamp(-1.0, 1.0);
            spin_acc[w] = (wheel_torque - tf.fx_n * r_eff - rolling) * inv.spin_inertia;

            // Wheel hop.
            wheel_acc[w] = (fz - f_susp) * inv.unsprung[w] - g;

            // Forces on the body: suspension along the world vertical at the station, tire forces
            // at the roll centre, aligning moment about the world vertical.
            let fxw = ch * tf.fx_n - sh * tf.fy_n;
            let fyw = sh * tf.fx_n + ch * tf.fy_n;
            let f_tire_b = row_x * fxw + row_y * fyw;
            let rc_b = Vector3::new(xw, yw, p.roll_centre_z_m[w]);
            tire_force_b += f_tire_b;
            moment_b += rc_b.cross(&f_tire_b);
            susp_sum += f_susp;
            susp_x += f_susp * xw;
            susp_y += f_susp * yw;
            mz_sum += tf.mz_nm;

            out.fx_n[w] = tf.fx_n;
            out.fy_n[w] = tf.fy_n;
            out.fz_n[w] = fz;
            out.mz_nm[w] = tf.mz_nm;
            out.slip_ratio[w] = kappa;
            out.slip_angle_rad[w] = alpha;
            out.current_a[w] = p.motor.current_a(command_a, motor_speed);
            out.wheel_torque_nm[w] = wheel_torque;
        }
        let force_b = tire_force_b + up_b * susp_sum;
        moment_b += Vector3::new(susp_x, susp_y, 0.0).cross(&up_b) + up_b * mz_sum;

        // Newton-Euler for the body.
        let gravity_b = up_b * -g;
        let specific = Vector3::new(
            force_b.x * inv.total_mass,
            force_b.y * inv.total_mass,
            force_b.z * inv.sprung_mass,
        );
        let lin_acc = specific + gravity_b - om.cross(&v);
        let inertia = Vector3::from(p.inertia_kgm2);
        let gyro = om.cross(&inertia.component_mul(&om));
        let ang_acc = (moment_b - gyro).component_mul(&Vector3::from(inv.inertia));
        out.accel_mps2 = [specific.x, specific.y, specific.z];

        // Semi-implicit Euler: velocities first, then positions from the new velocities.
        s.velocity_mps += lin_acc * h;
        s.rate_radps += ang_acc * h;
        for w in 0..WHEELS {
            s.spin_radps[w] += spin_acc[w] * h;
            s.wheel_vz_mps[w] += wheel_acc[w] * h;
            s.wheel_z_m[w] += s.wheel_vz_mps[w] * h;
        }
        s.position_m += rot * s.velocity_mps * h;
        let cp = cp_raw.max(1e-6);
        let tp = sp / cp;
        let (pr, qr, rr) = (s.rate_radps.x, s.rate_radps.y, s.rate_radps.z);
        s.attitude_rad += Vector3::new(
            pr + (qr * sr + rr * cr) * tp,
            qr * cr - rr * sr,
            (qr * sr + rr * cr) / cp,
        ) * h;
    }
}
