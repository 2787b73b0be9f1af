//! Controllers: the linear single-track model of the eight-wheeler, LQR design, and the
//! torque-vectoring, LQR yaw and active-rear-steer controllers of the seed's line of research.
//!
//! Every controller is a [`Controller`]: state in, commands out, once per tick. [`run`] drives one
//! over a [`Vehicle`] in real time or in lockstep; the same controller can be stepped against any
//! source of states (the tests step them against the daemon over loopback).

use nalgebra::{Matrix2, Vector2};
use secv_schemas::vehicle::WHEELS;
use secv_schemas::wire::{Combine, StateMsg, VehicleSummary, WheelCmd, WheelDrive};

use crate::{Error, Result, Vehicle};

/// Gravity, m/s².
const G: f64 = 9.81;
/// The shipped controllers run at 200 Hz: every 5th tick of the 1 kHz daemon (set
/// `Config::period_ticks` to this). Vehicle-dynamics ECUs of this kind run at 100-500 Hz; in
/// lockstep it lets the daemon run five ticks per network round trip.
pub const CONTROL_PERIOD_TICKS: u32 = 5;
/// Below this speed the single-track model (which divides by speed) is not used, m/s.
pub const MIN_SPEED_MPS: f64 = 0.1;

/// What a controller sends in answer to one state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Command {
    /// Per-wheel commands, if any.
    pub wheels: Option<[WheelCmd; WHEELS]>,
}

/// A controller: a state in, a command out, every tick.
pub trait Controller {
    /// The name it announces itself with.
    fn name(&self) -> &str;
    /// The command answering `state`.
    fn update(&mut self, state: &StateMsg) -> Command;
}

/// Runs `controller` over `vehicle` until `done` says so or states stop coming for
/// `timeout`; answers every `period_ticks`-th state once (in lockstep the daemon waits for
/// these answers). Returns the number of states answered.
pub fn run(
    vehicle: &Vehicle,
    controller: &mut dyn Controller,
    timeout: std::time::Duration,
    mut done: impl FnMut(&StateMsg) -> bool,
) -> Result<u64> {
    let period = u64::from(vehicle.period_ticks());
    let mut last: Option<u64> = None;
    let mut next_due: Option<u64> = None;
    let mut answered = 0;
    loop {
        let s = match vehicle.recv_state(timeout) {
            Ok(s) => s,
            Err(Error::Timeout(_)) => return Ok(answered),
            Err(e) => return Err(e),
        };
        if last == Some(s.tick) {
            continue; // re-published while the daemon waited
        }
        // A restarted or reset daemon starts again from a lower tick: follow it.
        if last.is_some_and(|l| s.tick < l) {
            next_due = None;
        }
        last = Some(s.tick);
        if done(&s) {
            return Ok(answered);
        }
        // At a period of p ticks, answer the states of ticks k, k + p, ...: the daemon runs
        // p ticks on each answer and waits at the next due tick.
        if next_due.is_some_and(|due| s.tick < due) {
            continue;
        }
        next_due = Some(s.tick + period);
        let cmd = controller.update(&s);
        match cmd.wheels {
            Some(w) => vehicle.send_wheels(w, Some(s.tick))?,
            None => vehicle.answer(s.tick)?,
        }
        answered += 1;
    }
}

/// The linear single-track ("bicycle") model of an n-axle vehicle, state `[β, r]` (side slip at
/// the mass centre, yaw rate), with the axle slip angles `α_i = β + x_i·r/v − δ_i` and lateral
/// forces `−C_i·α_i`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SingleTrack {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Yaw inertia, kg·m².
    pub yaw_inertia_kgm2: f64,
    /// Axle positions ahead of the mass centre, m.
    pub axle_x_m: [f64; 4],
    /// Axle cornering stiffnesses, N/rad.
    pub axle_c_n_per_rad: [f64; 4],
    /// Road friction.
    pub mu: f64,
}

impl SingleTrack {
    /// The model of a vehicle the daemon describes.
    pub fn of(s: &VehicleSummary) -> Self {
        SingleTrack {
            mass_kg: s.mass_kg,
            yaw_inertia_kgm2: s.yaw_inertia_kgm2,
            axle_x_m: s.axle_x_m,
            axle_c_n_per_rad: s.axle_cornering_stiffness_n_per_rad,
            mu: s.mu,
        }
    }

    /// System matrix at speed `v`.
    pub fn a(&self, v: f64) -> Matrix2<f64> {
        let v = v.max(MIN_SPEED_MPS);
        let (m, iz) = (self.mass_kg, self.yaw_inertia_kgm2);
        let (mut c0, mut c1, mut c2) = (0.0, 0.0, 0.0);
        for (c, x) in self.axle_c_n_per_rad.iter().zip(&self.axle_x_m) {
            c0 += c;
            c1 += c * x;
            c2 += c * x * x;
        }
        Matrix2::new(
            -c0 / (m * v),
            -1.0 - c1 / (m * v * v),
            -c1 / iz,
            -c2 / (iz * v),
        )
    }

    /// Input vector of a steer angle on the axles in `axles` (all at the same angle), at speed `v`.
    pub fn b_steer(&self, v: f64, axles: &[usize]) -> Vector2<f64> {
        let v = v.max(MIN_SPEED_MPS);
        let mut b = Vector2::zeros();
        for &i in axles {
            let c = self.axle_c_n_per_rad[i];
            b += Vector2::new(
                c / (self.mass_kg * v),
                c * self.axle_x_m[i] / self.yaw_inertia_kgm2,
            );
        }
        b
    }

    /// Input vector of a yaw moment.
    pub fn b_moment(&self) -> Vector2<f64> {
        Vector2::new(0.0, 1.0 / self.yaw_inertia_kgm2)
    }

    /// Steady state `[β, r]` for the axle steer angles `delta` at speed `v`.
    pub fn steady_state(&self, v: f64, delta: &[f64; 4]) -> Vector2<f64> {
        let mut u = Vector2::zeros();
        for i in 0..4 {
            u += self.b_steer(v, &[i]) * delta[i];
        }
        self.a(v)
            .try_inverse()
            .map_or(Vector2::zeros(), |ai| -ai * u)
    }

    /// Reference yaw rate: the linear steady state of the front axles' angles, limited by what
    /// the road can give (`0.85·mu·g/v`).
    pub fn reference_yaw_rate(&self, v: f64, front_delta: [f64; 2]) -> f64 {
        let r = self.steady_state(v, &[front_delta[0], front_delta[1], 0.0, 0.0])[1];
        let limit = 0.85 * self.mu * G / v.max(MIN_SPEED_MPS);
        r.clamp(-limit, limit)
    }
}

/// Side slip at the mass centre from a state, rad.
pub fn side_slip(s: &StateMsg) -> f64 {
    s.velocity_mps[1].atan2(s.velocity_mps[0].abs().max(1e-3))
}

/// Mean angle of each axle's two wheels, rad.
pub fn axle_angles(s: &StateMsg) -> [f64; 4] {
    std::array::from_fn(|a| 0.5 * (s.wheels[2 * a].steer_rad + s.wheels[2 * a + 1].steer_rad))
}

/// A discrete LQR design: the gain and what checks it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lqr {
    /// State feedback gain: `u = −K·x`.
    pub k: nalgebra::RowVector2<f64>,
    /// Riccati solution.
    pub p: Matrix2<f64>,
    /// Largest absolute entry of the discrete Riccati residual.
    pub residual: f64,
    /// Closed-loop eigenvalues of the continuous model with this gain `(re, im)`.
    pub eigenvalues: [(f64, f64); 2],
}

/// LQR for `ẋ = A·x + b·u` sampled at `dt` (forward Euler), weights `Q`, `r`: iterates the
/// discrete algebraic Riccati equation to convergence.
pub fn lqr(a: &Matrix2<f64>, b: &Vector2<f64>, q: &Matrix2<f64>, r: f64, dt: f64) -> Lqr {
    let ad = Matrix2::identity() + a * dt;
    let bd = b * dt;
    let mut p = *q;
    let gain = |p: &Matrix2<f64>| -> nalgebra::RowVector2<f64> {
        let s = r + (bd.transpose() * p * bd)[0];
        (bd.transpose() * p * ad) / s
    };
    for _ in 0..200_000 {
        let k = gain(&p);
        let next = q + ad.transpose() * p * ad - ad.transpose() * p * bd * k;
        let next = 0.5 * (next + next.transpose());
        let change = (next - p).abs().max();
        p = next;
        if change <= 1e-12 * p.abs().max().max(1e-12) {
            break;
        }
    }
    let k = gain(&p);
    let res = q + ad.transpose() * p * ad - ad.transpose() * p * bd * k - p;
    // The continuous loop: u = −K·x with the same K.
    let cl = a - b * k;
    let ev = cl.complex_eigenvalues();
    Lqr {
        k,
        p,
        residual: res.abs().max(),
        eigenvalues: [(ev[0].re, ev[0].im), (ev[1].re, ev[1].im)],
    }
}

/// Turns a yaw moment into left/right current differences on the four axles: each right wheel
/// pushes `ΔF`, each left wheel pulls `ΔF`, `M = Σ ΔF·t_i`.
pub fn moment_to_currents(s: &VehicleSummary, moment_nm: f64) -> [WheelCmd; WHEELS] {
    let lever: f64 = s.track_m.iter().sum();
    let df = moment_nm / lever.max(1e-6);
    let amps_per_n = s.rolling_radius_m / (s.torque_constant_nm_per_a * s.gear_ratio);
    // Leave headroom for the speed controller's own current.
    let limit = 0.5 * s.max_current_a;
    let di = (df * amps_per_n).clamp(-limit, limit);
    std::array::from_fn(|w| {
        let sign = if w % 2 == 0 { -1.0 } else { 1.0 };
        WheelCmd {
            drive: WheelDrive::CurrentA(sign * di, Combine::Add),
            steer_rad: None,
        }
    })
}

/// Rear steer angle on axles 3-4 as overriding wheel commands.
pub fn rear_steer(s: &VehicleSummary, angle_rad: f64) -> [WheelCmd; WHEELS] {
    let a = angle_rad.clamp(-s.max_wheel_angle_rad, s.max_wheel_angle_rad);
    std::array::from_fn(|w| WheelCmd {
        drive: WheelDrive::None,
        steer_rad: (w >= 4).then_some(a),
    })
}

/// Torque vectoring: a PID on the yaw-rate error gives a direct yaw moment, spread as left/right
/// current differences over the four axles.
#[derive(Debug, Clone)]
pub struct Tvc {
    name: String,
    summary: VehicleSummary,
    model: SingleTrack,
    /// Proportional gain, N·m per rad/s.
    pub kp: f64,
    /// Integral gain, N·m per rad.
    pub ki: f64,
    /// Derivative gain, N·m per rad/s².
    pub kd: f64,
    integral: f64,
    last_error: Option<f64>,
    dt: f64,
}

impl Tvc {
    /// A TVC for a vehicle, with gains scaled to its yaw inertia (a yaw-rate loop of about 8 Hz).
    pub fn new(name: &str, s: &VehicleSummary) -> Self {
        let iz = s.yaw_inertia_kgm2;
        Tvc {
            name: name.into(),
            summary: *s,
            model: SingleTrack::of(s),
            kp: 50.0 * iz,
            ki: 200.0 * iz,
            kd: 0.0,
            integral: 0.0,
            last_error: None,
            dt: 1.0 / s.rate_hz,
        }
    }
}

impl Controller for Tvc {
    fn name(&self) -> &str {
        &self.name
    }

    fn update(&mut self, s: &StateMsg) -> Command {
        let v = s.velocity_mps[0];
        if v < MIN_SPEED_MPS {
            self.integral = 0.0;
            self.last_error = None;
            return Command::default();
        }
        let d = axle_angles(s);
        let r_ref = self.model.reference_yaw_rate(v, [d[0], d[1]]);
        let e = r_ref - s.rate_radps[2];
        let de = self.last_error.map_or(0.0, |l| (e - l) / self.dt);
        self.last_error = Some(e);
        self.integral = (self.integral + e * self.dt).clamp(-0.5, 0.5);
        let m = self.kp * e + self.ki * self.integral + self.kd * de;
        Command {
            wheels: Some(moment_to_currents(&self.summary, m)),
        }
    }
}

/// Gains of an LQR scheduled with speed: designed on a grid of speeds, looked up at the nearest.
#[derive(Debug, Clone)]
struct Schedule {
    step_mps: f64,
    gains: Vec<Option<nalgebra::RowVector2<f64>>>,
}

impl Schedule {
    fn new() -> Self {
        Schedule {
            step_mps: 0.1,
            gains: Vec::new(),
        }
    }

    fn gain(&mut self, v: f64, design: impl FnOnce(f64) -> Lqr) -> nalgebra::RowVector2<f64> {
        let i = (v / self.step_mps).round().max(1.0) as usize;
        if self.gains.len() <= i {
            self.gains.resize(i + 1, None);
        }
        *self.gains[i].get_or_insert_with(|| design(i as f64 * self.step_mps).k)
    }
}

/// LQR yaw control: state `[β, r]` against the reference `[β_ss, r_ref]`, a direct yaw moment
/// as input, gains from the Riccati equation at the operating speed (scheduled on a 0.1 m/s grid).
#[derive(Debug, Clone)]
pub struct LqrYaw {
    name: String,
    summary: VehicleSummary,
    model: SingleTrack,
    schedule: Schedule,
    /// Weights on side slip and yaw-rate error, and on the moment.
    pub weights: (f64, f64, f64),
}

impl LqrYaw {
    /// An LQR yaw controller for a vehicle.
    pub fn new(name: &str, s: &VehicleSummary) -> Self {
        LqrYaw {
            name: name.into(),
            summary: *s,
            model: SingleTrack::of(s),
            schedule: Schedule::new(),
            weights: (10.0, 100.0, 1e-3),
        }
    }

    /// The design at speed `v`.
    pub fn design(&self, v: f64) -> Lqr {
        let (qb, qr, r) = self.weights;
        lqr(
            &self.model.a(v),
            &self.model.b_moment(),
            &Matrix2::new(qb, 0.0, 0.0, qr),
            r,
            1.0 / self.summary.rate_hz,
        )
    }

    /// The gain at speed `v`, designed once per 0.1 m/s and kept.
    fn scheduled_gain(&mut self, v: f64) -> nalgebra::RowVector2<f64> {
        // The schedule is taken out while the design borrows the controller (no clone per tick).
        let mut schedule = std::mem::replace(&mut self.schedule, Schedule::new());
        let k = schedule.gain(v, |v| self.design(v));
        self.schedule = schedule;
        k
    }
}

impl Controller for LqrYaw {
    fn name(&self) -> &str {
        &self.name
    }

    fn update(&mut self, s: &StateMsg) -> Command {
        let v = s.velocity_mps[0];
        if v < MIN_SPEED_MPS {
            return Command::default();
        }
        let d = axle_angles(s);
        let target = self.model.steady_state(v, &[d[0], d[1], 0.0, 0.0]);
        let r_ref = self.model.reference_yaw_rate(v, [d[0], d[1]]);
        let x = Vector2::new(side_slip(s) - target[0], s.rate_radps[2] - r_ref);
        let k = self.scheduled_gain(v);
        let m = -(k * x)[0];
        Command {
            wheels: Some(moment_to_currents(&self.summary, m)),
        }
    }
}

/// Active rear steer by LQR: axles 3-4 steer together against the reference `[0, r_ref]`
/// (no side slip, the reference yaw rate).
#[derive(Debug, Clone)]
pub struct ArsLqr {
    name: String,
    summary: VehicleSummary,
    model: SingleTrack,
    schedule: Schedule,
    /// Weights on side slip and yaw-rate error, and on the rear angle.
    pub weights: (f64, f64, f64),
}

impl ArsLqr {
    /// An ARS-LQR controller for a vehicle.
    pub fn new(name: &str, s: &VehicleSummary) -> Self {
        ArsLqr {
            name: name.into(),
            summary: *s,
            model: SingleTrack::of(s),
            schedule: Schedule::new(),
            weights: (100.0, 1.0, 30.0),
        }
    }

    /// The design at speed `v`.
    pub fn design(&self, v: f64) -> Lqr {
        let (qb, qr, r) = self.weights;
        lqr(
            &self.model.a(v),
            &self.model.b_steer(v, &[2, 3]),
            &Matrix2::new(qb, 0.0, 0.0, qr),
            r,
            1.0 / self.summary.rate_hz,
        )
    }

    /// The gain at speed `v`, designed once per 0.1 m/s and kept.
    fn scheduled_gain(&mut self, v: f64) -> nalgebra::RowVector2<f64> {
        // The schedule is taken out while the design borrows the controller (no clone per tick).
        let mut schedule = std::mem::replace(&mut self.schedule, Schedule::new());
        let k = schedule.gain(v, |v| self.design(v));
        self.schedule = schedule;
        k
    }
}

impl Controller for ArsLqr {
    fn name(&self) -> &str {
        &self.name
    }

    fn update(&mut self, s: &StateMsg) -> Command {
        let v = s.velocity_mps[0];
        if v < MIN_SPEED_MPS {
            return Command {
                wheels: Some(rear_steer(&self.summary, 0.0)),
            };
        }
        let d = axle_angles(s);
        let r_ref = self.model.reference_yaw_rate(v, [d[0], d[1]]);
        let x = Vector2::new(side_slip(s), s.rate_radps[2] - r_ref);
        let k = self.scheduled_gain(v);
        Command {
            wheels: Some(rear_steer(&self.summary, -(k * x)[0])),
        }
    }
}

/// Zero-side-slip feed-forward rear steer: the axle 3-4 angle for which the linear model's
/// steady-state side slip is zero at the front angles and speed in force.
#[derive(Debug, Clone)]
pub struct ArsZss {
    name: String,
    summary: VehicleSummary,
    model: SingleTrack,
}

impl ArsZss {
    /// A ZSS controller for a vehicle.
    pub fn new(name: &str, s: &VehicleSummary) -> Self {
        ArsZss {
            name: name.into(),
            summary: *s,
            model: SingleTrack::of(s),
        }
    }

    /// The rear angle giving zero steady-state side slip for front angles `front` at speed `v`,
    /// unless the steady-state yaw rate it would give exceeds what the road can carry
    /// (`0.85·mu·g/v`): then the angle that gives that limit. (At low speed zero side slip needs
    /// counter-phase rear steer, which raises the yaw gain; on a slippery road, unchecked, it
    /// asks for more yaw than the tires give and spins the vehicle.)
    pub fn rear_angle(&self, v: f64, front: [f64; 2]) -> f64 {
        // β_ss and r_ss are linear in the inputs: x(front) + x(rear)·δr.
        let f = self.model.steady_state(v, &[front[0], front[1], 0.0, 0.0]);
        let r = self.model.steady_state(v, &[0.0, 0.0, 1.0, 1.0]);
        if r[0].abs() < 1e-12 || r[1].abs() < 1e-12 {
            return 0.0;
        }
        let zss = -f[0] / r[0];
        let limit = 0.85 * self.model.mu * G / v.max(MIN_SPEED_MPS);
        let yaw = f[1] + r[1] * zss;
        if yaw.abs() <= limit {
            zss
        } else {
            (yaw.clamp(-limit, limit) - f[1]) / r[1]
        }
    }
}

impl Controller for ArsZss {
    fn name(&self) -> &str {
        &self.name
    }

    fn update(&mut self, s: &StateMsg) -> Command {
        let v = s.velocity_mps[0];
        let d = axle_angles(s);
        let a = if v < MIN_SPEED_MPS {
            0.0
        } else {
            self.rear_angle(v, [d[0], d[1]])
        };
        Command {
            wheels: Some(rear_steer(&self.summary, a)),
        }
    }
}

/// The controller shipped under `name` (`tvc`, `lqr-yaw`, `ars-lqr`, `ars-zss`).
pub fn by_name(name: &str, s: &VehicleSummary) -> Option<Box<dyn Controller + Send>> {
    Some(match name {
        "tvc" => Box::new(Tvc::new("tvc", s)),
        "lqr-yaw" => Box::new(LqrYaw::new("lqr-yaw", s)),
        "ars-lqr" => Box::new(ArsLqr::new("ars-lqr", s)),
        "ars-zss" => Box::new(ArsZss::new("ars-zss", s)),
        _ => return None,
    })
}
