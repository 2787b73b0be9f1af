//! The 23-degree-of-freedom vehicle: the sprung body in six, eight wheels in vertical travel
//! and eight in spin, and the steering system; stepped at a fixed rate by semi-implicit Euler.
//!
//! # Equations
//!
//! The body's velocities are in its own frame (x forward, y left, z up, ISO 8855) and obey
//! Newton-Euler: `m·(v̇ + ω×v) = F`, `I·ω̇ + ω×(I·ω) = M`. The unsprung masses move horizontally
//! with the body, so the total mass resists x and y (under the tires' horizontal forces, their
//! vertical support and the whole weight) and the sprung mass alone z; the yaw inertia
//! includes the wheels'. Each wheel centre moves vertically in the world under its tire's load,
//! its suspension force, its link's vertical reaction and its weight.
//!
//! Load reaches the body through each wheel's spring (along the vertical between the body at
//! the wheel's station and the wheel centre) and its link. The link passes on the tire's
//! horizontal force, less what the wheel's own mass needs to follow the body, and reacts
//! vertically by its geometry: in roll along the line from the contact patch through the axle's
//! roll centre (the geometric load transfer, `F_y·h_rc / (t/2)` per wheel, with the wheel's own
//! `m_u·a_y·h_u`), in pitch by the anti-dive or anti-squat slope (0 unless the vehicle file says
//! otherwise). So in a steady turn or a steady acceleration the wheel loads carry the whole
//! moment `Σ m·a·h` of the masses, split between springs and links as the geometry says. Each
//! wheel spins under its drive torque (motor times gear), the tire's longitudinal force times
//! the rolling radius and rolling resistance, with the wheel's inertia plus the rotor's reflected
//! through the gear, as in the seed's §2.3.3.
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

use crate::WHEELS;
use nalgebra::Vector3;

use std::sync::Arc;

use super::ground::{Ground, GroundLanes, GroundMemo};
use super::lanes::{self, Lanes};
use super::params::{GRAVITY_MPS2, Params};
use super::step::{Commands, ROLLING_FADE_RADPS, STOP_STIFFNESS_RATIO, StepCache};
pub use super::step::{Outputs, State};
use super::tire::{MAX_SLIP_RATIO, MAX_TAN_SLIP_ANGLE, TireModel};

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
    /// Shared by a vehicle's copies (a fleet of one vehicle file reads one, hot in cache).
    params: Arc<Params>,
    /// The state and the buffer the next step is written into; `current` says which is which,
    /// so that a step needs no copy of the state to be undone.
    states: [State; 2],
    current: usize,
    /// What depends on the step's length alone.
    step_cache: StepCache,
    outputs: Outputs,
    health: Health,
    mu: f64,
    /// The ground; `None` for the flat plane of `mu` (the step's flat path).
    ground: Option<Arc<Ground>>,
    /// What the fast step keeps of the ground under the wheels from one step to the next
    /// (boxed: a vehicle on the flat plane, as most of a fleet's are, carries none of it).
    ground_memo: Option<Box<GroundMemo>>,
    /// The kind of `ground` the step is compiled for (`GROUND_FLAT` without one).
    ground_kind: u8,
    substeps: u32,
    /// Constants derived from the parameters, computed once (shared as the parameters are).
    inv: Arc<Inverses>,
    /// The instructions the step is compiled for, the widest the CPU has; the results are the
    /// same bits on each.
    isa: StepIsa,
    /// Whether the readable reference step (`reference.rs`) runs instead of the fast one.
    reference: bool,
}

/// The kinds of ground the step is compiled for, each apart: the flat plane (no ground), a
/// plane of its own slope or friction patches (no heights above the plane: every wheel meets the
/// plane, as on the flat one), and a ground with heights (the general contact).
const GROUND_FLAT: u8 = 0;
const GROUND_PLANE: u8 = 1;
const GROUND_HEIGHTS: u8 = 2;

/// The instruction sets the step is compiled for. The eight wheels fill two 256-bit vectors of
/// `f64` or eight scalar registers; every operation of the step is an exactly rounded IEEE one
/// (no fused multiply-add, no reordered sum), so both give the same bits. Ordered by width.
///
/// There is no AVX-512 variant: compiled for `avx512f`, the step filled one 512-bit vector with
/// the eight wheels but took 224 ns against AVX2's 191 on an AVX-512 Xeon (best of 15 runs each).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum StepIsa {
    /// One wheel at a time (x86-64's baseline SSE2, or any other architecture).
    Scalar,
    /// Four wheels per instruction.
    Avx2,
}

impl StepIsa {
    /// The widest the running CPU has.
    pub fn detect() -> StepIsa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                return StepIsa::Avx2;
            }
        }
        StepIsa::Scalar
    }

    /// Every one the running CPU has, narrowest first.
    pub fn available() -> Vec<StepIsa> {
        let widest = StepIsa::detect();
        [StepIsa::Scalar, StepIsa::Avx2]
            .into_iter()
            .filter(|&isa| isa <= widest)
            .collect()
    }

    /// Its name, as benches and tests print it.
    pub fn name(self) -> &'static str {
        match self {
            StepIsa::Scalar => "scalar",
            StepIsa::Avx2 => "avx2",
        }
    }
}

/// Constants derived from the parameters once: inverses, so that the step multiplies instead of
/// dividing, the stops' stiffness, and the wheels' mass distribution.
#[derive(Debug, Clone, Copy)]
struct Inverses {
    spin_inertia: f64,
    unsprung: [f64; WHEELS],
    gear_ratio: f64,
    total_mass: f64,
    sprung_mass: f64,
    inertia: [f64; 3],
    /// Stiffness of each wheel's bump and rebound stops, N/m.
    stop_n_per_m: [f64; WHEELS],
    /// Inverse relaxation lengths, longitudinal and lateral, 1/m.
    relaxation: [f64; 2],
    /// The wheels' mass, kg, and its first moments about the sprung-mass centre, kg·m.
    unsprung_kg: f64,
    unsprung_x: f64,
    unsprung_y: f64,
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
            stop_n_per_m: p.spring_n_per_m.map(|k| STOP_STIFFNESS_RATIO * k),
            relaxation: p.relaxation_m.map(|l| 1.0 / l),
            unsprung_kg: p.unsprung_kg.iter().sum(),
            unsprung_x: (0..WHEELS).map(|w| p.unsprung_kg[w] * p.wheel_x_m[w]).sum(),
            unsprung_y: (0..WHEELS).map(|w| p.unsprung_kg[w] * p.wheel_y_m[w]).sum(),
        }
    }
}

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
            inv: Arc::new(Inverses::of(&params)),
            step_cache: StepCache::of(&params, 0.0, 1),
            params: Arc::new(params),
            states: [state; 2],
            current: 0,
            outputs: Outputs::default(),
            health: Health::default(),
            mu,
            ground: None,
            ground_memo: None,
            ground_kind: GROUND_FLAT,
            substeps: substeps.max(1),
            isa: StepIsa::detect(),
            reference: false,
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
        let s = &mut v.states[v.current];
        s.position_m.x = 0.0;
        s.position_m.y = 0.0;
        s.attitude_rad.z = 0.0;
        v
    }

    /// Moves a vehicle standing on a plane by `dx`, `dy` (m) and turns it by `dyaw` (rad) about
    /// its mass centre, and sets it rolling straight ahead at `speed_mps` (its wheels turning
    /// with it, their treads relaxed): a start other than the settled one. On a ground with
    /// heights the wheels would meet other heights where they land, so there it moves nothing
    /// and returns `false`.
    pub fn shift_start(&mut self, dx: f64, dy: f64, dyaw: f64, speed_mps: f64) -> bool {
        if self.ground.as_deref().is_some_and(Ground::has_heights) {
            return false;
        }
        let r = self.params.tire_radius_m;
        let s = &mut self.states[self.current];
        s.position_m.x += dx;
        s.position_m.y += dy;
        s.attitude_rad.z += dyaw;
        s.velocity_mps = Vector3::new(speed_mps, 0.0, 0.0);
        s.spin_radps = [speed_mps / r; WHEELS];
        s.tread_x_m = [0.0; WHEELS];
        s.tread_y_m = [0.0; WHEELS];
        true
    }

    /// Moves a vehicle (before it is put on a ground) by `dx`, `dy` (m) and turns it by `dyaw`
    /// (rad) about its mass centre, its velocities in its own frame kept: where a fleet's
    /// vehicle starts.
    pub fn place(&mut self, dx: f64, dy: f64, dyaw: f64) {
        let s = &mut self.states[self.current];
        s.position_m.x += dx;
        s.position_m.y += dy;
        s.attitude_rad.z += dyaw;
    }

    /// Adds an impulse to the body: `impulse` (world x, y; N·s) applied at the world point
    /// `at` (x, y) in the plane of the mass centre. The body's velocities change by it at
    /// once; the next step starts from them. A fleet's contacts between bodies act so.
    pub fn apply_impulse(&mut self, impulse: [f64; 2], at: [f64; 2]) {
        let s = &mut self.states[self.current];
        let (sy, cy) = s.attitude_rad.z.sin_cos();
        // Into the body frame (the level approximation: roll and pitch are small).
        let jx = cy * impulse[0] + sy * impulse[1];
        let jy = -sy * impulse[0] + cy * impulse[1];
        let (rx, ry) = (at[0] - s.position_m.x, at[1] - s.position_m.y);
        let yaw_impulse = rx * impulse[1] - ry * impulse[0];
        s.velocity_mps.x += jx * self.inv.total_mass;
        s.velocity_mps.y += jy * self.inv.total_mass;
        s.rate_radps.z += yaw_impulse * self.inv.inertia[2];
    }

    /// The body's velocity at the world point `at` (x, y) in the plane of its mass centre,
    /// world x and y, m/s.
    pub fn point_velocity(&self, at: [f64; 2]) -> [f64; 2] {
        let s = self.state();
        let (sy, cy) = s.attitude_rad.z.sin_cos();
        let (u, v) = (s.velocity_mps.x, s.velocity_mps.y);
        let r = s.rate_radps.z;
        let (rx, ry) = (at[0] - s.position_m.x, at[1] - s.position_m.y);
        [cy * u - sy * v - r * ry, sy * u + cy * v + r * rx]
    }

    /// Sets the road's friction coefficient (where no friction patch holds another).
    pub fn set_mu(&mut self, mu: f64) {
        self.mu = mu;
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The state.
    pub fn state(&self) -> &State {
        &self.states[self.current]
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

    /// The ground the vehicle drives on (`None`: the flat plane of [`Vehicle::mu`]).
    pub fn ground(&self) -> Option<&Ground> {
        self.ground.as_deref()
    }

    /// Puts the vehicle on a ground where it stands: each wheel and the body raised by the
    /// ground's height under it, the body pitched and rolled to the plane through the wheels'
    /// contacts; then `settle_s` of simulated time with its wheels held (a parked vehicle on a
    /// grade), so that it starts at rest on its tires. A flat ground is no ground.
    pub fn put_on_ground(&mut self, ground: Arc<Ground>, dt_s: f64, settle_s: f64) {
        if ground.is_flat() {
            self.ground = None;
            self.ground_memo = None;
            self.ground_kind = GROUND_FLAT;
            return;
        }
        let mut memo = Box::<GroundMemo>::default();
        memo.follow(&ground);
        self.ground_memo = Some(memo);
        self.ground_kind = if ground.has_heights() {
            GROUND_HEIGHTS
        } else {
            GROUND_PLANE
        };
        let (wheel_x, wheel_y) = (self.params.wheel_x_m, self.params.wheel_y_m);
        let s = &mut self.states[self.current];
        let (px, py) = (s.position_m.x, s.position_m.y);
        let centre = ground.at(px, py, self.mu);
        let [mut gx, mut gy] = centre.gradient;
        // The wheels' stations and the gradient in the body's heading (a vehicle heading +x,
        // as every single vehicle starts, reads them as they are).
        let yaw = s.attitude_rad.z;
        let (sy, cy) = yaw.sin_cos();
        let station = |w: usize| {
            if yaw == 0.0 {
                (px + wheel_x[w], py + wheel_y[w])
            } else {
                (
                    px + cy * wheel_x[w] - sy * wheel_y[w],
                    py + sy * wheel_x[w] + cy * wheel_y[w],
                )
            }
        };
        if yaw != 0.0 {
            (gx, gy) = (cy * gx + sy * gy, -sy * gx + cy * gy);
        }
        // (The plane's own slope is the frame: only the features under it tilt the body.)
        for w in 0..WHEELS {
            let (x, y) = station(w);
            let c = ground.at(x, y, self.mu);
            s.wheel_z_m[w] += c.height_m;
        }
        s.position_m.z += centre.height_m;
        s.attitude_rad.y = -gx.atan();
        s.attitude_rad.x = gy.atan();
        self.ground = Some(ground.clone());
        let n = (settle_s / dt_s).round() as u64;
        for _ in 0..n {
            self.step(&Inputs::ZERO, dt_s);
            self.states[self.current].spin_radps = [0.0; WHEELS];
        }
        // Back to where it was put, along the ground (it creeps while its held tires' treads
        // take up the slope's pull, and as it first sits down): the whole vehicle moved by the
        // difference of the ground's height between there and here.
        let mu = self.mu;
        let s = &mut self.states[self.current];
        let rise =
            ground.at(px, py, mu).height_m - ground.at(s.position_m.x, s.position_m.y, mu).height_m;
        s.position_m.x = px;
        s.position_m.y = py;
        s.position_m.z += rise;
        for z in &mut s.wheel_z_m {
            *z += rise;
        }
    }

    /// Body-frame speed along x, m/s.
    pub fn speed_mps(&self) -> f64 {
        self.state().velocity_mps.x
    }

    /// Advances the model by `dt_s` (split into the sub-steps given at construction).
    pub fn step(&mut self, inputs: &Inputs, dt_s: f64) {
        let commands = self.sanitise(inputs);
        // The sub-step's length and the actuators' step over it, computed again only when the
        // step's length changes.
        if self.step_cache.dt_s != dt_s {
            self.step_cache = StepCache::of(&self.params, dt_s, self.substeps);
        }
        let step = self.step_cache;
        if self.reference {
            for _ in 0..self.substeps {
                self.guarded_substep::<true, GROUND_HEIGHTS, false>(&commands, &step);
            }
            return;
        }
        // The flat plane's step is compiled apart from the ground's, without a line of the
        // ground's code in it; a ground without heights above its plane (a grade, a cross
        // slope, friction patches) apart from one with them, without the general contact.
        let kind = self.ground_kind;
        for _ in 0..self.substeps {
            match (self.isa, kind) {
                // SAFETY: `isa` is only ever an instruction set that `StepIsa::detect` found on
                // this CPU (see `Vehicle::new` and `Vehicle::use_isa`).
                #[cfg(target_arch = "x86_64")]
                (StepIsa::Avx2, GROUND_FLAT) => unsafe {
                    self.guarded_substep_avx2::<GROUND_FLAT>(&commands, &step)
                },
                #[cfg(target_arch = "x86_64")]
                (StepIsa::Avx2, GROUND_PLANE) => unsafe {
                    self.guarded_substep_avx2::<GROUND_PLANE>(&commands, &step)
                },
                #[cfg(target_arch = "x86_64")]
                (StepIsa::Avx2, _) => unsafe {
                    self.guarded_substep_avx2::<GROUND_HEIGHTS>(&commands, &step)
                },
                (_, GROUND_FLAT) => {
                    self.guarded_substep::<false, GROUND_FLAT, false>(&commands, &step)
                }
                (_, GROUND_PLANE) => {
                    self.guarded_substep::<false, GROUND_PLANE, false>(&commands, &step)
                }
                (_, _) => self.guarded_substep::<false, GROUND_HEIGHTS, false>(&commands, &step),
            }
        }
    }

    /// The instruction set the step runs in.
    pub fn isa(&self) -> StepIsa {
        self.isa
    }

    /// Makes the step run in `isa`, or in the widest the CPU has if it lacks `isa`: for the
    /// benches and for the test that every one gives the same bits.
    #[doc(hidden)]
    pub fn use_isa(&mut self, isa: StepIsa) {
        self.isa = isa.min(StepIsa::detect());
    }

    /// [`Vehicle::guarded_substep`] compiled for 256-bit vectors.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn guarded_substep_avx2<const GROUND: u8>(&mut self, commands: &Commands, step: &StepCache) {
        self.guarded_substep::<false, GROUND, true>(commands, step);
    }

    /// Makes the vehicle step by the readable reference step (`reference.rs`: one wheel at a
    /// time, libm's trigonometry) instead of the fast one, or back: for the test that checks
    /// the one against the other, and for anyone changing the physics.
    pub fn use_reference_step(&mut self, on: bool) {
        self.reference = on;
    }

    /// Whether the reference step runs.
    pub fn uses_reference_step(&self) -> bool {
        self.reference
    }

    /// One sub-step (the reference one if `REFERENCE`, which takes the vehicle's ground as it
    /// is; else compiled for the `GROUND` kind: the flat plane, a plane, or heights) into the
    /// spare state buffer, which becomes the state only if it is finite.
    #[inline(always)]
    fn guarded_substep<const REFERENCE: bool, const GROUND: u8, const AVX2: bool>(
        &mut self,
        commands: &Commands,
        step: &StepCache,
    ) {
        let next = 1 - self.current;
        let (first, second) = self.states.split_at_mut(1);
        let (old, new) = if next == 1 {
            (&first[0], &mut second[0])
        } else {
            (&second[0], &mut first[0])
        };
        if REFERENCE {
            super::reference::substep(
                &self.params,
                self.mu,
                self.ground.as_deref(),
                old,
                new,
                &mut self.outputs,
                commands,
                step,
            );
        } else {
            let ground = match (
                GROUND != GROUND_FLAT,
                self.ground.as_deref(),
                self.ground_memo.as_deref_mut(),
            ) {
                (true, Some(g), Some(m)) => Some((g, m)),
                _ => None,
            };
            Self::substep::<GROUND, AVX2>(
                &self.params,
                &self.inv,
                self.mu,
                ground,
                old,
                new,
                &mut self.outputs,
                commands,
                step,
            );
        }
        if is_finite(new) {
            self.current = next;
        } else {
            let kept = &mut self.states[self.current];
            kept.tread_x_m = [0.0; WHEELS];
            kept.tread_y_m = [0.0; WHEELS];
            self.health.nonfinite_steps += 1;
        }
    }

    /// The inputs with non-finite values replaced by zero (and counted), drive commands split
    /// into a value and a flag so that the step can treat all eight wheels alike.
    #[inline(always)]
    fn sanitise(&mut self, inputs: &Inputs) -> Commands {
        let mut out = Commands {
            steer_rad: inputs.steer_rad,
            drive: [0.0; WHEELS],
            by_torque: [false; WHEELS],
        };
        for w in 0..WHEELS {
            // Both variants carry one value: one read of it, and one test of the variant.
            let (Drive::CurrentA(v) | Drive::WheelTorqueNm(v)) = inputs.drive[w];
            out.drive[w] = v;
            out.by_torque[w] = matches!(inputs.drive[w], Drive::WheelTorqueNm(_));
        }
        // `x·0` is zero for a finite `x` and NaN otherwise: one test for all sixteen values,
        // and the count only when one fails.
        let mut probe: Lanes = [0.0; WHEELS];
        for w in 0..WHEELS {
            probe[w] = out.steer_rad[w] * 0.0 + out.drive[w] * 0.0;
        }
        if lanes::sum(&probe) != 0.0 {
            let mut bad = 0;
            let mut fix = |v: &mut f64| {
                if !v.is_finite() {
                    *v = 0.0;
                    bad += 1;
                }
            };
            for w in 0..WHEELS {
                fix(&mut out.steer_rad[w]);
                fix(&mut out.drive[w]);
            }
            self.health.nonfinite_inputs += bad;
        }
        out
    }

    /// One integration step of `h` from `s` into `n`, which it fills entirely. Written as a
    /// few passes over the eight wheels, each a loop the compiler vectorises (see `lanes`),
    /// around the body's Newton-Euler in the middle.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn substep<const GROUND: u8, const AVX2: bool>(
        p: &Params,
        inv: &Inverses,
        mu: f64,
        ground: Option<(&Ground, &mut GroundMemo)>,
        s: &State,
        n: &mut State,
        out: &mut Outputs,
        commands: &Commands,
        step: &StepCache,
    ) {
        let (h, act) = (step.h, &step.actuators);
        let g = GRAVITY_MPS2;
        // Gravity's direction in the plane's frame, and its part along the plane's normal, which
        // the wheels' vertical motion feels.
        // The memo is the ground's (`Vehicle::put_on_ground`).
        let (ground, memo) = match ground {
            Some((g, m)) => (Some(g), Some(m)),
            None => (None, None),
        };
        let down = memo.as_deref().map(GroundMemo::gravity_unit);
        let g_normal = match down {
            None => g,
            Some(d) => -d[2] * g,
        };
        // A ground with heights above its plane takes the general contact; one without (a grade,
        // a cross slope, friction patches) meets the plane, which is the frame: the flat path's.
        let heights = if GROUND == GROUND_HEIGHTS {
            ground
        } else {
            None
        };

        // The body's attitude. Each wheel's velocities and forces are resolved in the heading
        // frame (world axes turned by the yaw), in which the wheel's own frame is turned by its
        // steering angle alone: the yaw enters only where the position is integrated.
        let (roll, pitch, yaw) = (s.attitude_rad.x, s.attitude_rad.y, s.attitude_rad.z);
        let (sy, cy) = lanes::sin_cos_unbounded(yaw);
        let (sr, cr) = lanes::sin_cos(roll);
        let (sp, cp_raw) = lanes::sin_cos(pitch);
        // The heading frame's x and y axes and the world vertical in body coordinates: rows of
        // the Z-Y-X rotation with the yaw taken out.
        let hx = Vector3::new(cp_raw, sp * sr, sp * cr);
        let hy = Vector3::new(0.0, cr, -sr);
        let up = Vector3::new(-sp, cp_raw * sr, cp_raw * cr);
        let v = s.velocity_mps;
        let om = s.rate_radps;
        let pz = s.position_m.z;
        // The contact patch lies the body's height below the suspension station of its wheel;
        // the velocity that adds to the station's is the same for every wheel.
        let (ex, ey) = (-om.y * pz, om.x * pz);
        // Every velocity the wheels need is affine in the wheel's position (x, y): the station
        // velocity is v + ω×(x, y, 0), and a·(ω×r) = r·(a×ω). So each is a constant of the step
        // plus x and y times the components of one cross product.
        let up_om = up.cross(&om);
        let hx_om = hx.cross(&om);
        let hy_om = hy.cross(&om);
        let up_v = up.dot(&v);
        let patch_v = v + Vector3::new(ex, ey, 0.0);
        let (hx_v, hy_v) = (hx.dot(&patch_v), hy.dot(&patch_v));
        let [sig_x, sig_y] = p.relaxation_m;
        let [inv_sig_x, inv_sig_y] = inv.relaxation;
        let (h_sig_x, h_sig_y) = (h * inv_sig_x, h * inv_sig_y);
        let (max_ux, max_uy) = (MAX_SLIP_RATIO * sig_x, MAX_TAN_SLIP_ANGLE * sig_y);
        let tau_h = p.carcass_damping_s * step.inv_h;
        let radius = p.tire_radius_m;
        let (k_tire, c_tire) = (p.tire_k_n_per_m, p.tire_c_n_s_per_m);

        // Pass 1: actuators, suspension, tire load, contact-patch velocity, transient slip.
        let mut f_susp: Lanes = [0.0; WHEELS];
        let mut fz: Lanes = [0.0; WHEELS];
        let mut r_eff: Lanes = [0.0; WHEELS];
        let mut sin_steer: Lanes = [0.0; WHEELS];
        let mut cos_steer: Lanes = [0.0; WHEELS];
        let mut kappa: Lanes = [0.0; WHEELS];
        let mut tan_alpha: Lanes = [0.0; WHEELS];
        // Each contact patch's velocity along and across its wheel, m/s.
        let mut slip_v: [Lanes; 2] = [[0.0; WHEELS]; 2];
        for w in 0..WHEELS {
            n.steer_rad[w] = act.advance(s.steer_rad[w], commands.steer_rad[w]);
        }
        lanes::sin_cos_lanes(&n.steer_rad, &mut sin_steer, &mut cos_steer);
        // The suspension: spring, damper and stops along the vertical between the body at each
        // wheel's station and the wheel.
        for w in 0..WHEELS {
            let (xw, yw) = (p.wheel_x_m[w], p.wheel_y_m[w]);
            let length = pz + (up.x * xw + up.y * yw) - s.wheel_z_m[w];
            let length_rate = (up_v + up_om.x * xw + up_om.y * yw) - s.wheel_vz_mps[w];
            let travel = p.static_length_m[w] - length;
            let bump = lanes::max(travel - p.bump_travel_m, 0.0);
            let rebound = lanes::max(-travel - p.rebound_travel_m, 0.0);
            f_susp[w] = p.spring_n_per_m[w] * (p.free_length_m[w] - length)
                - p.damper_n_s_per_m[w] * length_rate
                + inv.stop_n_per_m[w] * (bump - rebound);
            out.travel_m[w] = travel;
        }
        // On a ground that is not flat (see `ground.rs`), each wheel meets it where it stands:
        // the ground's height, gradient and friction under its contact patch; the tire's load
        // along the surface's normal there and its slips and forces in the tangent plane.
        let mut mu_w: Lanes = [mu; WHEELS];
        // Per wheel, the contact's frame (the surface normal and the tangents along and across
        // the wheel, in the heading frame (x, y) and the world vertical (z); `contact_frame`),
        // kept from this pass to the forces' as the gradient in the heading frame, the normal's
        // and the tangent's inverse lengths and the cross tangent, the rest worked out again
        // there: on the first-generation EPYC, whose 256-bit stores take two cycles, storing
        // the normal and the tangent cost more than working them out again, the cross product
        // more than its stores.
        let mut grad: [Lanes; 2] = [[0.0; WHEELS]; 2];
        let mut inv_len: [Lanes; 2] = [[1.0; WHEELS]; 2];
        let mut across_kept: [Lanes; 3] = [[0.0; WHEELS]; 3];
        // The ground under each contact patch, where it is in the plane's frame, for a ground
        // with heights or friction patches.
        let mut under = GroundLanes::default();
        if let (Some(ground), Some(memo)) = (
            ground.filter(|gr| GROUND == GROUND_HEIGHTS || !gr.patches.is_empty()),
            memo,
        ) {
            let (mut wx, mut wy): (Lanes, Lanes) = ([0.0; WHEELS], [0.0; WHEELS]);
            for w in 0..WHEELS {
                let (xw, yw) = (p.wheel_x_m[w], p.wheel_y_m[w]);
                let a = hx.x * xw + hx.y * yw - hx.z * pz;
                let b = hy.x * xw + hy.y * yw - hy.z * pz;
                wx[w] = s.position_m.x + cy * a - sy * b;
                wy[w] = s.position_m.y + sy * a + cy * b;
            }
            if GROUND == GROUND_HEIGHTS {
                ground.at_lanes_kept::<AVX2>(&wx, &wy, mu, memo, &mut under);
            } else {
                // No heights above the plane: the friction alone.
                ground.friction_lanes_kept(&wx, &wy, mu, memo, &mut under.mu);
            }
            mu_w = under.mu;
        }
        out.ground_z_m = under.height_m;
        out.mu = mu_w;
        if heights.is_some() {
            let height = under.height_m;
            // The gradient in the heading frame.
            for w in 0..WHEELS {
                let (gx, gy) = (under.gradient[0][w], under.gradient[1][w]);
                grad[0][w] = cy * gx + sy * gy;
                grad[1][w] = cy * gy - sy * gx;
            }
            for w in 0..WHEELS {
                let (sd, cd) = (sin_steer[w], cos_steer[w]);
                let (xw, yw) = (p.wheel_x_m[w], p.wheel_y_m[w]);
                // The surface's normal and the wheel's tangents.
                let (gx, gy) = (grad[0][w], grad[1][w]);
                let inv_n = 1.0 / (1.0 + gx * gx + gy * gy).sqrt();
                let rise = gx * cd + gy * sd;
                let inv_t = 1.0 / (1.0 + rise * rise).sqrt();
                (inv_len[0][w], inv_len[1][w]) = (inv_n, inv_t);
                let [[_, _, nz], [tx, ty, tz], [bx, by, bz]] =
                    contact_frame(gx, gy, sd, cd, inv_n, inv_t);
                (across_kept[0][w], across_kept[1][w], across_kept[2][w]) = (bx, by, bz);

                // The wheel centre's velocity: the body's at the patch, horizontally, and the
                // wheel's own vertically.
                let vhx = hx_v + hx_om.x * xw + hx_om.y * yw;
                let vhy = hy_v + hy_om.x * xw + hy_om.y * yw;
                let vz = s.wheel_vz_mps[w];

                // The tire's load along the normal: its deflection is the wheel radius less
                // the centre's distance from the surface's plane, and that distance shrinks
                // as the wheel sinks or the ground under it rises.
                let deflection = radius - (s.wheel_z_m[w] - height[w]) * nz;
                let closing = (vz - (gx * vhx + gy * vhy)) * nz;
                let push = lanes::max(k_tire * deflection - c_tire * closing, 0.0);
                let load = if deflection > 0.0 { push } else { 0.0 };
                fz[w] = load;
                r_eff[w] = radius - lanes::clamp(deflection, 0.0, 0.5 * radius) * (1.0 / 3.0);

                // Slip velocities in the tangent plane.
                slip_v[0][w] = tx * vhx + ty * vhy + tz * vz;
                slip_v[1][w] = bx * vhx + by * vhy + bz * vz;
            }
        } else {
            for w in 0..WHEELS {
                let (sd, cd) = (sin_steer[w], cos_steer[w]);
                let (xw, yw) = (p.wheel_x_m[w], p.wheel_y_m[w]);

                // Tire vertical load: a spring-damper that can only push.
                let deflection = radius - s.wheel_z_m[w];
                let push = lanes::max(k_tire * deflection - c_tire * s.wheel_vz_mps[w], 0.0);
                let load = if deflection > 0.0 { push } else { 0.0 };
                fz[w] = load;
                // The rolling radius drops by a third of the deflection (a multiplication by the
                // constant's inverse: a division by 3 would cost a divider pass per wheel).
                r_eff[w] = radius - lanes::clamp(deflection, 0.0, 0.5 * radius) * (1.0 / 3.0);

                // Contact-patch velocity in the heading frame, then in the wheel's.
                let vhx = hx_v + hx_om.x * xw + hx_om.y * yw;
                let vhy = hy_v + hy_om.x * xw + hy_om.y * yw;
                slip_v[0][w] = cd * vhx + sd * vhy;
                slip_v[1][w] = cd * vhy - sd * vhx;
            }
        }
        // Transient slip: tread deflections relax toward the sliding velocity (see tire.rs).
        for w in 0..WHEELS {
            let (vx, vy) = (slip_v[0][w], slip_v[1][w]);
            let slide_x = s.spin_radps[w] * r_eff[w] - vx;
            let ux_old = s.tread_x_m[w];
            let uy_old = s.tread_y_m[w];
            // The two implicit relaxation steps divide by 1 + |vx|·h/σ: one division for both.
            let (den_x, den_y) = (1.0 + vx.abs() * h_sig_x, 1.0 + vx.abs() * h_sig_y);
            let inv_both = 1.0 / (den_x * den_y);
            let ux = lanes::clamp((ux_old + slide_x * h) * (den_y * inv_both), -max_ux, max_ux);
            let uy = lanes::clamp((uy_old - vy * h) * (den_x * inv_both), -max_uy, max_uy);
            let grounded = fz[w] > 0.0;
            n.tread_x_m[w] = if grounded { ux } else { 0.0 };
            n.tread_y_m[w] = if grounded { uy } else { 0.0 };
            kappa[w] = (ux + tau_h * (ux - ux_old)) * inv_sig_x;
            tan_alpha[w] = (uy + tau_h * (uy - uy_old)) * inv_sig_y;
        }
        let alpha = lanes::atan_lanes(&tan_alpha);

        // Pass 2: the motors' commands and their torque from the table.
        let mut motor_speed: Lanes = [0.0; WHEELS];
        let mut command_a: Lanes = [0.0; WHEELS];
        // Currents as commanded; the torque commands' currents only if there are any (the
        // built-in powertrain and most controllers command currents: 6 ns of the step). The
        // eight flags are tested at once as the bytes of one word.
        let any_by_torque = u64::from_ne_bytes(commands.by_torque.map(u8::from)) != 0;
        for w in 0..WHEELS {
            motor_speed[w] = s.spin_radps[w] * p.gear_ratio;
            command_a[w] = commands.drive[w];
        }
        if any_by_torque {
            for w in 0..WHEELS {
                let for_torque = p
                    .motor
                    .current_for_torque_a(commands.drive[w] * inv.gear_ratio, motor_speed[w]);
                command_a[w] = if commands.by_torque[w] {
                    for_torque
                } else {
                    commands.drive[w]
                };
            }
        }
        for w in 0..WHEELS {
            out.current_a[w] = p.motor.current_a(command_a[w], motor_speed[w]);
        }
        let mut motor_torque: Lanes = [0.0; WHEELS];
        p.motor_table
            .torque_lanes(&command_a, &motor_speed, &mut motor_torque);

        // Pass 3: tire forces.
        let mut tire: [Lanes; 3] = [[0.0; WHEELS]; 3];
        match &p.tire {
            TireModel::MagicFormula(m) => m.forces_lanes(&kappa, &alpha, &fz, &mu_w, &mut tire),
            TireModel::Table(_) => {
                for w in 0..WHEELS {
                    let f = p.tire.forces(kappa[w], alpha[w], fz[w], mu_w[w]);
                    (tire[0][w], tire[1][w], tire[2][w]) = (f.fx_n, f.fy_n, f.mz_nm);
                }
            }
        }
        let [fx, fy, mz] = tire;

        // Pass 4: wheel spin, and each tire's horizontal force in the heading frame.
        let mut force_h: [Lanes; 2] = [[0.0; WHEELS]; 2];
        for w in 0..WHEELS {
            let wheel_torque = motor_torque[w] * p.gear_ratio;
            let rolling = p.rolling_resistance
                * fz[w]
                * r_eff[w]
                * lanes::clamp(s.spin_radps[w] / ROLLING_FADE_RADPS, -1.0, 1.0);
            let spin_acc = (wheel_torque - fx[w] * r_eff[w] - rolling) * inv.spin_inertia;
            let (sd, cd) = (sin_steer[w], cos_steer[w]);
            force_h[0][w] = cd * fx[w] - sd * fy[w];
            force_h[1][w] = sd * fx[w] + cd * fy[w];

            out.fx_n[w] = fx[w];
            out.fy_n[w] = fy[w];
            out.fz_n[w] = fz[w];
            out.mz_nm[w] = mz[w];
            out.slip_ratio[w] = kappa[w];
            out.slip_angle_rad[w] = alpha[w];
            out.wheel_torque_nm[w] = wheel_torque;
            n.spin_radps[w] = s.spin_radps[w] + spin_acc * h;
        }
        // The tires' forces' world-vertical parts, which hold up the wheels: the load alone on
        // the flat plane; on a ground, the load along the normal and the tangential forces
        // along their tangents, and their horizontal parts in place of the flat plane's.
        let mut f_up: Lanes = fz;
        if heights.is_some() {
            for w in 0..WHEELS {
                let [normal, along, _] = contact_frame(
                    grad[0][w],
                    grad[1][w],
                    sin_steer[w],
                    cos_steer[w],
                    inv_len[0][w],
                    inv_len[1][w],
                );
                let across = [across_kept[0][w], across_kept[1][w], across_kept[2][w]];
                let (l, a, b) = (fz[w], fx[w], fy[w]);
                force_h[0][w] = l * normal[0] + a * along[0] + b * across[0];
                force_h[1][w] = l * normal[1] + a * along[1] + b * across[1];
                f_up[w] = l * normal[2] + a * along[2] + b * across[2];
            }
        }
        // The horizontal acceleration every mass shares (the wheels move horizontally with the
        // body): the tires' horizontal forces over the whole mass, in the heading frame, where
        // neither gravity nor the tires' support has a horizontal part.
        let (fh_x, fh_y) = (lanes::sum(&force_h[0]), lanes::sum(&force_h[1]));
        let (acc_hx, acc_hy) = (fh_x * inv.total_mass, fh_y * inv.total_mass);

        // Pass 5: each wheel's link. It passes on to the body the tire's horizontal force less
        // what the wheel's own mass needs to follow the body, and reacts vertically by the
        // link's geometry: in roll along the line from the contact patch through the roll
        // centre, plus the couple of the wheel's own inertia at its centre's height; in pitch
        // by the anti-dive or anti-squat slope. That reaction pushes the body up and the wheel
        // down; the spring acts between them along the world vertical at the wheel's station.
        let mut lift: Lanes = [0.0; WHEELS];
        let mut arm_x: [Lanes; 2] = [[0.0; WHEELS]; 2];
        let mut arm_y: [Lanes; 2] = [[0.0; WHEELS]; 2];
        let mut susp_arm: [Lanes; 2] = [[0.0; WHEELS]; 2];
        let mut unsprung_z: Lanes = [0.0; WHEELS];
        for w in 0..WHEELS {
            let (xw, yw) = (p.wheel_x_m[w], p.wheel_y_m[w]);
            let m_u = p.unsprung_kg[w];
            let (fhx, fhy) = (force_h[0][w], force_h[1][w]);
            let link_x = fhx - m_u * acc_hx;
            let link_y = fhy - m_u * acc_hy;
            let v_link = link_x * p.pitch_link_slope[w]
                - (link_y * p.roll_centre_height_m[w] + m_u * acc_hy * s.wheel_z_m[w])
                    * p.inv_patch_y_m[w];
            let up_force = f_susp[w] + v_link;
            lift[w] = up_force;
            unsprung_z[w] = m_u * s.wheel_z_m[w];
            (arm_x[0][w], arm_x[1][w]) = (fhx * xw, fhx * yw);
            (arm_y[0][w], arm_y[1][w]) = (fhy * xw, fhy * yw);
            susp_arm[0][w] = up_force * xw;
            susp_arm[1][w] = up_force * yw;

            let wheel_acc = (f_up[w] - up_force) * inv.unsprung[w] - g_normal;
            // Semi-implicit Euler for the wheels: velocities first, then positions from the
            // new velocities (the body's forces above used the old ones).
            n.wheel_vz_mps[w] = s.wheel_vz_mps[w] + wheel_acc * h;
            n.wheel_z_m[w] = s.wheel_z_m[w] + n.wheel_vz_mps[w] * h;
        }
        let lift_sum = lanes::sum(&lift);
        let (lift_x, lift_y) = (lanes::sum(&susp_arm[0]), lanes::sum(&susp_arm[1]));
        let support = lanes::sum(&f_up);
        let mz_sum = lanes::sum(&mz);
        let sum2 = |a: &[Lanes; 2]| (lanes::sum(&a[0]), lanes::sum(&a[1]));
        let horizontal = hx * fh_x + hy * fh_y;
        // The tires' horizontal forces act at the contact patches, the body's height below
        // the stations.
        let (ax0, ax1) = sum2(&arm_x);
        let (ay0, ay1) = sum2(&arm_y);
        let arms_x = Vector3::new(ax0, ax1, -pz * fh_x);
        let arms_y = Vector3::new(ay0, ay1, -pz * fh_y);
        // The wheels' horizontal inertia acts at their centres: Σ m_u·r_c × (−a).
        let wheel_z_moment = lanes::sum(&unsprung_z) - inv.unsprung_kg * pz;
        let unsprung_arm = Vector3::new(inv.unsprung_x, inv.unsprung_y, wheel_z_moment);
        let acc_h = hx * acc_hx + hy * acc_hy;
        let moment_b = arms_x.cross(&hx) + arms_y.cross(&hy) - unsprung_arm.cross(&acc_h)
            + Vector3::new(lift_x, lift_y, 0.0).cross(&up)
            + up * mz_sum;

        // Newton-Euler for the body: the whole mass in x and y, under the tires' forces and
        // their support against the whole weight; the sprung mass alone in z, carried by the
        // springs and links.
        // Gravity: straight down the body's vertical on the flat plane; on a ground, tilted by
        // its plane's slope (in the heading frame).
        let gravity_b = match down {
            None => up * -g,
            Some([ux, uy, uz]) => {
                let (ghx, ghy) = (cy * ux + sy * uy, cy * uy - sy * ux);
                (hx * ghx + hy * ghy + up * uz) * g
            }
        };
        let xy = horizontal + up * support;
        let specific = Vector3::new(
            xy.x * inv.total_mass,
            xy.y * inv.total_mass,
            (horizontal.z + up.z * lift_sum) * inv.sprung_mass,
        );
        let lin_acc = specific + gravity_b - om.cross(&v);
        let inertia = Vector3::from(p.inertia_kgm2);
        let gyro = om.cross(&inertia.component_mul(&om));
        let ang_acc = (moment_b - gyro).component_mul(&Vector3::from(inv.inertia));
        out.accel_mps2 = [specific.x, specific.y, specific.z];

        // Semi-implicit Euler for the body.
        n.velocity_mps = s.velocity_mps + lin_acc * h;
        n.rate_radps = s.rate_radps + ang_acc * h;
        // Body to world: the heading frame turned by the yaw (which is not bounded).
        let vel = n.velocity_mps;
        let (heading, lateral) = (hx.dot(&vel), hy.dot(&vel));
        let world_vel = Vector3::new(
            cy * heading - sy * lateral,
            sy * heading + cy * lateral,
            up.dot(&vel),
        );
        n.position_m = s.position_m + world_vel * h;
        // Euler-angle rates; the pitch's cosine is kept from zero (a vertical body is not a
        // state this vehicle reaches) and divided by once.
        let inv_cp = 1.0 / cp_raw.max(1e-6);
        let (pr, qr, rr) = (n.rate_radps.x, n.rate_radps.y, n.rate_radps.z);
        let yaw_rate = (qr * sr + rr * cr) * inv_cp;
        n.attitude_rad =
            s.attitude_rad + Vector3::new(pr + yaw_rate * sp, qr * cr - rr * sr, yaw_rate) * h;
    }
}

/// A wheel's contact frame on a ground, in the heading frame (x, y) and the world vertical (z):
/// the surface's normal, the tangent along the wheel and the one across it, from the ground's
/// gradient (gx, gy) in the heading frame, the wheel's steering angle's sine and cosine, and
/// the inverse lengths of (−gx, −gy, 1) and of (cd, sd, rise), rise = gx·cd + gy·sd. The same
/// operations in the same order wherever it is called, so the same bits.
#[inline(always)]
fn contact_frame(gx: f64, gy: f64, sd: f64, cd: f64, inv_n: f64, inv_t: f64) -> [[f64; 3]; 3] {
    let (nx, ny, nz) = (-gx * inv_n, -gy * inv_n, inv_n);
    let rise = gx * cd + gy * sd;
    let (tx, ty, tz) = (cd * inv_t, sd * inv_t, rise * inv_t);
    let (bx, by, bz) = (ny * tz - nz * ty, nz * tx - nx * tz, nx * ty - ny * tx);
    [[nx, ny, nz], [tx, ty, tz], [bx, by, bz]]
}

/// Whether every state variable is finite: their sum is NaN or infinite if one of them is, and
/// finite otherwise, so one sum (additions only) answers for all of them without a branch per
/// value. A state whose values are finite but so large that their sum overflows (beyond 1e307)
/// counts as not finite, which for a vehicle's state it is in all but name.
#[inline(always)]
fn is_finite(s: &State) -> bool {
    let mut acc: Lanes = [0.0; WHEELS];
    for w in 0..WHEELS {
        acc[w] = s.wheel_z_m[w]
            + s.wheel_vz_mps[w]
            + s.spin_radps[w]
            + s.steer_rad[w]
            + s.tread_x_m[w]
            + s.tread_y_m[w];
    }
    let body = (s.position_m + s.attitude_rad + s.velocity_mps + s.rate_radps).sum();
    (lanes::sum(&acc) + body).is_finite()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resting() -> State {
        State {
            position_m: Vector3::new(12.0, -3.0, 0.2),
            attitude_rad: Vector3::new(0.01, -0.02, 7.0),
            velocity_mps: Vector3::new(0.5, 0.0, 0.0),
            rate_radps: Vector3::zeros(),
            wheel_z_m: [0.05; WHEELS],
            wheel_vz_mps: [0.0; WHEELS],
            spin_radps: [-4.0; WHEELS],
            steer_rad: [0.1; WHEELS],
            tread_x_m: [1e-4; WHEELS],
            tread_y_m: [-1e-4; WHEELS],
        }
    }

    /// One NaN or infinity anywhere in the state makes it not finite; opposite infinities do not
    /// cancel out, and large finite values (a long run's position) pass.
    #[test]
    fn one_non_finite_value_anywhere_is_caught() {
        assert!(is_finite(&resting()));
        let mut far = resting();
        far.position_m.x = 1e12;
        far.attitude_rad.z = -1e9;
        assert!(is_finite(&far));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for k in 0..(6 * WHEELS + 12) {
                let mut s = resting();
                let (field, w) = (k / WHEELS, k % WHEELS);
                match field {
                    0 => s.wheel_z_m[w] = bad,
                    1 => s.wheel_vz_mps[w] = bad,
                    2 => s.spin_radps[w] = bad,
                    3 => s.steer_rad[w] = bad,
                    4 => s.tread_x_m[w] = bad,
                    5 => s.tread_y_m[w] = bad,
                    _ => {
                        let i = k - 6 * WHEELS;
                        let body = [
                            &mut s.position_m,
                            &mut s.attitude_rad,
                            &mut s.velocity_mps,
                            &mut s.rate_radps,
                        ];
                        body[i / 3][i % 3] = bad;
                    }
                }
                assert!(!is_finite(&s), "value {k} = {bad}");
            }
        }
        let mut both = resting();
        both.spin_radps[0] = f64::INFINITY;
        both.spin_radps[1] = f64::NEG_INFINITY;
        assert!(!is_finite(&both));
    }
}
