//! The driver side of the vehicle: the seed's powertrain controller (speed PD, or open-loop
//! throttle, split equally over the eight motors), and the built-in driver that follows a
//! scenario's path with preview.

use secv_schemas::scenario::{DriverSection, PowertrainKind, SteeringMode};
use secv_schemas::vehicle::WHEELS;

use super::params::steering_mode;
use super::path::Path;
use crate::model::{Drive, Inputs, Vehicle};

/// What a driver asks of the vehicle: a speed (or throttle), a steering-wheel angle, a mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverCommand {
    /// Speed demand.
    pub speed: SpeedDemand,
    /// Steering-wheel angle, rad (positive turns left).
    pub steering_wheel_rad: f64,
    /// Steering mode.
    pub mode: SteeringMode,
}

/// Speed demand of a driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SpeedDemand {
    /// Target speed for the speed controller, m/s.
    TargetMps(f64),
    /// Open-loop throttle, 0..1 of the maximum motor current (negative brakes).
    Throttle(f64),
}

/// Gains of the seed's speed controller, with an optional integral term.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedGains {
    /// A per m/s.
    pub kp_a_per_mps: f64,
    /// A per m.
    pub ki_a_per_m: f64,
    /// A per m/s².
    pub kd_a_per_mps2: f64,
}

impl SpeedGains {
    /// The gains a scenario's `[driver]` gives.
    pub fn from_scenario(d: &DriverSection) -> Self {
        SpeedGains {
            kp_a_per_mps: d.speed_kp_a_per_mps,
            ki_a_per_m: d.speed_ki_a_per_m,
            kd_a_per_mps2: d.speed_kd_a_per_mps2,
        }
    }
}

/// The onboard powertrain controller: turns a driver command into motor currents and actuator
/// angles. As in the seed, one mean current goes to all eight motors; or, as on the real SECV,
/// each motor has its own speed loop ([`PowertrainKind`]).
#[derive(Debug, Clone)]
pub struct Powertrain {
    kind: PowertrainKind,
    gains: SpeedGains,
    /// The seed's one loop on the vehicle's speed (`seed-mean-current`).
    mean_loop: SpeedLoop,
    /// The eight loops on the wheels' speeds (`per-wheel-speed`).
    wheel_loops: [SpeedLoop; WHEELS],
    /// The steering geometry's last answer and what it was asked (the same question, bit for
    /// bit, gets it again without the trigonometry).
    last_steer: Option<(SteeringMode, u64, [f64; WHEELS])>,
}

/// Stiffness of a stop's hold on the place it came to rest at, A per m: with about 25 N of
/// drive per ampere of mean current, 12.5 kN/m on the 36.9 kg SECV (a 2.9 Hz hold, damped by the
/// speed gain's 40 A per m/s at a ratio of about 0.75). A fourfold stiffer hold was tried and
/// turned the wheels back further on split friction.
const HOLD_A_PER_M: f64 = 500.0;

/// A speed loop: a PD(+I) on a speed, the vehicle's or one wheel's as its encoder reads it,
/// with the stop's rules. The mean-current powertrain runs one, the per-wheel one eight.
#[derive(Debug, Clone, Copy, Default)]
struct SpeedLoop {
    integral_m: f64,
    last_error_mps: Option<f64>,
    /// How far the speed has carried since a stop brought it to rest, m (`None` before).
    rest_m: Option<f64>,
}

impl SpeedLoop {
    /// Back to rest (an open-loop throttle has taken over).
    fn reset(&mut self) {
        self.integral_m = 0.0;
        self.last_error_mps = None;
    }

    /// The current for a target speed at the measured one, A, within ±`max_a`.
    fn current_a(&mut self, g: SpeedGains, target: f64, speed: f64, max_a: f64, dt_s: f64) -> f64 {
        let e = target - speed;
        let de = self.last_error_mps.map_or(0.0, |l| (e - l) / dt_s);
        self.last_error_mps = Some(e);
        let unclamped = g.kp_a_per_mps * e + g.ki_a_per_m * self.integral_m + g.kd_a_per_mps2 * de;
        // Anti-windup: integrate only while the output is not pushed further into its limit.
        let saturated = unclamped.abs() >= max_a && unclamped.signum() == e.signum();
        if !saturated {
            self.integral_m += e * dt_s;
        }
        if target != 0.0 {
            self.rest_m = None;
            return unclamped.clamp(-max_a, max_a);
        }
        // A stop: until the speed comes to rest the loop brakes the motion there is and never
        // drives it past rest (what it braked with would otherwise carry it backward); its
        // integral is kept (on a grade it holds the climb's current). From rest on it holds the
        // place it came to rest at (HOLD_A_PER_M), as the real vehicle's wheel loops hold their
        // encoders' counts.
        if self.rest_m.is_none() && speed <= 0.0 {
            self.rest_m = Some(0.0);
        }
        match self.rest_m.as_mut() {
            Some(x) => {
                *x += speed * dt_s;
                (unclamped - HOLD_A_PER_M * *x).clamp(-max_a, max_a)
            }
            None => unclamped.clamp(-max_a, max_a).min(0.0),
        }
    }
}

impl Powertrain {
    /// A controller at rest.
    pub fn new(gains: SpeedGains, kind: PowertrainKind) -> Self {
        Powertrain {
            kind,
            gains,
            mean_loop: SpeedLoop::default(),
            wheel_loops: [SpeedLoop::default(); WHEELS],
            last_steer: None,
        }
    }

    /// Each wheel's target ground speed, m/s, for a vehicle speed `v` (at the mass centre) in
    /// the turn a steering-wheel angle asks for: a rigid body turning about the centre that the
    /// mode's geometry puts on its turn-centre line at radius 1/κ, each point's speed in
    /// proportion to its distance from that centre.
    fn wheel_targets(p: &crate::model::Params, cmd: &DriverCommand, v: f64) -> [f64; WHEELS] {
        let mode = steering_mode(cmd.mode);
        let k = p.steering.curvature_for(mode, cmd.steering_wheel_rad);
        let xc = p.steering.layout(mode).centre_x_m;
        let at = |x: f64, y: f64| ((1.0 - k * y).powi(2) + (k * (x - xc)).powi(2)).sqrt();
        let cg = at(0.0, 0.0);
        let mut out = [0.0; WHEELS];
        for (w, o) in out.iter_mut().enumerate() {
            *o = v * at(p.wheel_x_m[w], p.wheel_y_m[w]) / cg;
        }
        out
    }

    /// Mean motor current for a speed demand at the vehicle's speed, A, within ±max current.
    pub fn mean_current_a(
        &mut self,
        demand: SpeedDemand,
        speed_mps: f64,
        max_a: f64,
        dt_s: f64,
    ) -> f64 {
        match demand {
            SpeedDemand::Throttle(t) => {
                self.mean_loop.reset();
                t.clamp(-1.0, 1.0) * max_a
            }
            SpeedDemand::TargetMps(target) => self
                .mean_loop
                .current_a(self.gains, target, speed_mps, max_a, dt_s),
        }
    }

    /// Model inputs for a driver command: the mean current on every motor, the steering geometry's
    /// angles on every actuator.
    pub fn inputs(&mut self, cmd: &DriverCommand, vehicle: &Vehicle, dt_s: f64) -> Inputs {
        let p = vehicle.params();
        let max_a = p.max_current_a();
        let drive = match (self.kind, cmd.speed) {
            (PowertrainKind::PerWheelSpeed, SpeedDemand::TargetMps(v)) => {
                let targets = Self::wheel_targets(p, cmd, v);
                let spin = vehicle.state().spin_radps;
                let mut drive = [Drive::CurrentA(0.0); WHEELS];
                for w in 0..WHEELS {
                    // The encoder reads the shaft's angle; the loop turns it into ground speed
                    // with the tire's unloaded radius, as the onboard controller does.
                    let measured = spin[w] * p.tire_radius_m;
                    let i = self.wheel_loops[w]
                        .current_a(self.gains, targets[w], measured, max_a, dt_s);
                    drive[w] = Drive::CurrentA(i);
                }
                drive
            }
            _ => {
                let i = self.mean_current_a(cmd.speed, vehicle.speed_mps(), max_a, dt_s);
                [Drive::CurrentA(i); WHEELS]
            }
        };
        let asked = (cmd.mode, cmd.steering_wheel_rad.to_bits());
        let steer_rad = match self.last_steer {
            Some((mode, bits, angles)) if (mode, bits) == asked => angles,
            _ => {
                let angles = p
                    .steering
                    .wheel_angles(steering_mode(cmd.mode), cmd.steering_wheel_rad);
                self.last_steer = Some((asked.0, asked.1, angles));
                angles
            }
        };
        Inputs { drive, steer_rad }
    }
}

/// How the built-in driver steers.
#[derive(Debug, Clone)]
pub enum Steer {
    /// Follow a path with preview.
    Follow(Path),
    /// Follow a path until an open-loop steering program starts, then play the program.
    Program {
        /// Path before the program starts.
        path: Path,
        /// The open-loop steering-wheel program.
        program: SteerProgram,
    },
}

/// Open-loop steering-wheel programs of the standard manoeuvres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SteerProgram {
    /// A step to `angle_rad` at `at_s`.
    Step {
        /// Start, s.
        at_s: f64,
        /// Steering-wheel angle, rad.
        angle_rad: f64,
    },
    /// A ramp at `rate_radps` from `at_s` to `angle_rad`, then hold (J-turn).
    Ramp {
        /// Start, s.
        at_s: f64,
        /// Final angle, rad.
        angle_rad: f64,
        /// Ramp rate, rad/s.
        rate_radps: f64,
    },
    /// Ramp to `angle_rad`, hold `dwell_s`, ramp to `−angle_rad`, hold (fishhook).
    Fishhook {
        /// Start, s.
        at_s: f64,
        /// First angle, rad.
        angle_rad: f64,
        /// Ramp rate, rad/s.
        rate_radps: f64,
        /// Hold at the first angle, s.
        dwell_s: f64,
    },
    /// Three quarters of a sine, a dwell at the second peak, the last quarter (FMVSS 126).
    SineWithDwell {
        /// Start, s.
        at_s: f64,
        /// Amplitude, rad.
        amplitude_rad: f64,
        /// Frequency, Hz.
        frequency_hz: f64,
        /// Dwell, s.
        dwell_s: f64,
    },
}

impl SteerProgram {
    /// The steering-wheel angle at time `t_s`, or `None` before the program starts.
    pub fn angle_rad(&self, t_s: f64) -> Option<f64> {
        match *self {
            SteerProgram::Step { at_s, angle_rad } => (t_s >= at_s).then_some(angle_rad),
            SteerProgram::Ramp {
                at_s,
                angle_rad,
                rate_radps,
            } => (t_s >= at_s)
                .then(|| angle_rad.signum() * (rate_radps * (t_s - at_s)).min(angle_rad.abs())),
            SteerProgram::Fishhook {
                at_s,
                angle_rad,
                rate_radps,
                dwell_s,
            } => {
                if t_s < at_s {
                    return None;
                }
                let a = angle_rad.abs();
                let sign = angle_rad.signum();
                let t = t_s - at_s;
                let up = a / rate_radps;
                let v = if t < up {
                    rate_radps * t
                } else if t < up + dwell_s {
                    a
                } else {
                    (a - rate_radps * (t - up - dwell_s)).max(-a)
                };
                Some(sign * v)
            }
            SteerProgram::SineWithDwell {
                at_s,
                amplitude_rad,
                frequency_hz,
                dwell_s,
            } => {
                if t_s < at_s {
                    return None;
                }
                let t = t_s - at_s;
                let w = std::f64::consts::TAU * frequency_hz;
                let three_quarters = 0.75 / frequency_hz;
                let v = if t < three_quarters {
                    (w * t).sin()
                } else if t < three_quarters + dwell_s {
                    -1.0
                } else if t < 1.0 / frequency_hz + dwell_s {
                    (w * (t - dwell_s)).sin()
                } else {
                    0.0
                };
                Some(amplitude_rad * v)
            }
        }
    }
}

/// The scenario's built-in driver.
#[derive(Debug, Clone)]
pub struct Driver {
    steer: Steer,
    mode: SteeringMode,
    speed: SpeedDemand,
    ramp_mps2: f64,
    ramped_target_mps: f64,
    preview_time_s: f64,
    preview_min_m: f64,
    nearest_hint: Option<usize>,
    end_m: Option<f64>,
    finished: bool,
    /// The path follower's rate, Hz, the ticks until its next look, and what it last chose.
    update_hz: f64,
    until_update: u32,
    held_steering_wheel_rad: f64,
    /// The frame its path is laid out in, when that is not the world's (a fleet's vehicle
    /// that starts away from the origin): the vehicle's pose is read into it.
    frame: Option<Pose>,
    /// The sine and cosine of the frame's heading (worked out once, not every tick).
    frame_turn: (f64, f64),
}

/// A pose in the ground plane: where a frame's origin lies in the world and which way its x
/// axis points. A fleet's vehicle starts at one, and its manoeuvre's course is laid out in it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Origin, world x, m.
    pub x_m: f64,
    /// Origin, world y, m.
    pub y_m: f64,
    /// Heading of its x axis from the world's, rad (counter-clockwise).
    pub yaw_rad: f64,
}

impl Pose {
    /// A world point and heading in this frame.
    pub fn to_local(&self, p: [f64; 2], yaw_rad: f64) -> ([f64; 2], f64) {
        self.to_local_turned(p, yaw_rad, self.yaw_rad.sin_cos())
    }

    /// [`Pose::to_local`] given its heading's sine and cosine.
    pub fn to_local_turned(
        &self,
        p: [f64; 2],
        yaw_rad: f64,
        (s, c): (f64, f64),
    ) -> ([f64; 2], f64) {
        let (dx, dy) = (p[0] - self.x_m, p[1] - self.y_m);
        ([c * dx + s * dy, -s * dx + c * dy], yaw_rad - self.yaw_rad)
    }

    /// A point of this frame in the world.
    pub fn to_world(&self, p: [f64; 2]) -> [f64; 2] {
        let (s, c) = self.yaw_rad.sin_cos();
        [
            self.x_m + c * p[0] - s * p[1],
            self.y_m + s * p[0] + c * p[1],
        ]
    }

    /// Whether it is the world's own frame.
    pub fn is_origin(&self) -> bool {
        self.x_m == 0.0 && self.y_m == 0.0 && self.yaw_rad == 0.0
    }
}

/// Arc length over which crab steering reads the path's tangent, m.
const TANGENT_M: f64 = 0.05;

/// Segments searched either side of the last nearest point.
const SEARCH_WINDOW: usize = 40;

impl Driver {
    /// A driver for a scenario's `[driver]` section, steering as given, in a mode; it stops once
    /// it has come `end_m` along its path, when that is given.
    pub fn new(d: &DriverSection, steer: Steer, mode: SteeringMode, end_m: Option<f64>) -> Self {
        let speed = match (d.speed_kmh, d.throttle) {
            (Some(v), _) => SpeedDemand::TargetMps(v / 3.6),
            (None, Some(t)) => SpeedDemand::Throttle(t),
            (None, None) => SpeedDemand::Throttle(0.0),
        };
        Driver {
            steer,
            mode,
            speed,
            ramp_mps2: d.speed_ramp_mps2,
            ramped_target_mps: 0.0,
            preview_time_s: d.preview_time_s,
            preview_min_m: d.preview_min_m,
            nearest_hint: None,
            end_m,
            finished: false,
            update_hz: d.update_hz,
            until_update: 0,
            held_steering_wheel_rad: 0.0,
            frame: None,
            frame_turn: (0.0, 1.0),
        }
    }

    /// Whether the driver has reached the end of its path and is stopping.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// The path the driver follows.
    pub fn path(&self) -> &Path {
        match &self.steer {
            Steer::Follow(p) | Steer::Program { path: p, .. } => p,
        }
    }

    /// Lays its path out in `frame` instead of the world's.
    pub fn set_frame(&mut self, frame: Pose) {
        self.frame = (!frame.is_origin()).then_some(frame);
        self.frame_turn = frame.yaw_rad.sin_cos();
    }

    /// A world point and heading in the frame its path is laid out in ([`Pose::to_local`],
    /// with the frame's turn worked out once).
    pub fn to_frame(&self, p: [f64; 2], yaw_rad: f64) -> ([f64; 2], f64) {
        match &self.frame {
            Some(f) => f.to_local_turned(p, yaw_rad, self.frame_turn),
            None => (p, yaw_rad),
        }
    }

    /// The frame its path is laid out in (`None`: the world's).
    pub fn frame(&self) -> Option<Pose> {
        self.frame
    }

    /// How far `pos` (world x, y) lies from the driver's path, m, searching near where the path
    /// follower last found the vehicle (everywhere before it has).
    pub fn distance_from_path_m(&self, pos: [f64; 2]) -> f64 {
        let pos = self.to_frame(pos, 0.0).0;
        let path = self.path();
        let (seg, s_m) = path.nearest(pos, self.nearest_hint, SEARCH_WINDOW);
        let at = path.at_from(s_m, seg);
        (pos[0] - at[0]).hypot(pos[1] - at[1])
    }

    /// The driver's command at time `t_s` for the vehicle as it is.
    pub fn command(&mut self, t_s: f64, vehicle: &Vehicle, dt_s: f64) -> DriverCommand {
        let programmed = match &self.steer {
            Steer::Program { program, .. } => program.angle_rad(t_s),
            Steer::Follow(_) => None,
        };
        let steering_wheel_rad = match programmed {
            Some(a) => a,
            // The path follower looks at the road at its own rate and holds its steering
            // between looks.
            None => {
                if self.until_update == 0 {
                    self.held_steering_wheel_rad = self.follow(vehicle);
                    let every = (1.0 / (self.update_hz * dt_s)).round().max(1.0);
                    self.until_update = every as u32;
                }
                self.until_update -= 1;
                self.held_steering_wheel_rad
            }
        };
        // Past the end of its path the driver stops as it started, at the ramp's rate, and then
        // holds zero: a step to zero would overshoot through it and roll the vehicle back.
        let speed = match self.speed {
            SpeedDemand::TargetMps(v) => {
                let goal = if self.finished { 0.0 } else { v };
                let step = self.ramp_mps2 * dt_s;
                self.ramped_target_mps += (goal - self.ramped_target_mps).clamp(-step, step);
                SpeedDemand::TargetMps(self.ramped_target_mps)
            }
            _ if self.finished => {
                let step = self.ramp_mps2 * dt_s;
                self.ramped_target_mps -= self.ramped_target_mps.clamp(-step, step);
                SpeedDemand::TargetMps(self.ramped_target_mps)
            }
            t @ SpeedDemand::Throttle(_) => {
                // The stop's ramp starts from the speed the throttle reached.
                self.ramped_target_mps = vehicle.speed_mps();
                t
            }
        };
        DriverCommand {
            speed,
            steering_wheel_rad,
            mode: self.mode,
        }
    }

    /// Pure pursuit from the steering reference point (the turn-centre line of the mode, on the
    /// centre line): the curvature of the arc, tangent to the heading, that reaches the point one
    /// preview distance ahead on the path.
    fn follow(&mut self, vehicle: &Vehicle) -> f64 {
        let p = vehicle.params();
        let s = vehicle.state();
        let (mut at, mut yaw) = ([s.position_m.x, s.position_m.y], s.attitude_rad.z);
        (at, yaw) = self.to_frame(at, yaw);
        let (sy, cy) = yaw.sin_cos();
        let layout = p.steering.layout(steering_mode(self.mode));
        let ref_x = if self.mode == SteeringMode::Crab {
            0.0
        } else {
            layout.centre_x_m
        };
        let pos = [at[0] + cy * ref_x, at[1] + sy * ref_x];
        let path = self.path();
        let (seg, s_m) = path.nearest(pos, self.nearest_hint, SEARCH_WINDOW);
        let preview = (self.preview_time_s * vehicle.speed_mps().abs()).max(self.preview_min_m);
        let target = path.at_from(s_m + preview, seg);
        let crab = (self.mode == SteeringMode::Crab)
            .then(|| (path.at_from(s_m, seg), path.at_from(s_m + TANGENT_M, seg)));
        self.nearest_hint = Some(seg);
        if self.end_m.is_some_and(|end| s_m >= end) {
            self.finished = true;
        }
        let dx = target[0] - pos[0];
        let dy = target[1] - pos[1];
        let lx = cy * dx + sy * dy;
        let ly = -sy * dx + cy * dy;
        let d2 = (lx * lx + ly * ly).max(1e-6);
        let curvature = 2.0 * ly / d2;
        if let Some((here, on)) = crab {
            // Crab steering cannot yaw, and its wheels' angle is its direction of travel: it
            // steers along the path's tangent where it is, plus the offset back to the path
            // closed over one preview distance. Aiming at a point ahead on the path, as the
            // yawing modes do, would cut across the lanes' ends before the path turns.
            let (tx, ty) = (on[0] - here[0], on[1] - here[1]);
            let norm = (tx * tx + ty * ty).sqrt().max(1e-9);
            let dx = tx / norm * preview + here[0] - pos[0];
            let dy = ty / norm * preview + here[1] - pos[1];
            let (lx, ly) = (cy * dx + sy * dy, -sy * dx + cy * dy);
            return p.steering.gear_ratio * ly.atan2(lx.max(1e-3));
        }
        p.steering
            .steering_wheel_for(steering_mode(self.mode), curvature)
    }
}
