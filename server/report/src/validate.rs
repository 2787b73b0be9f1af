//! `secv-server validate`: run a scenario, measure it as the seed did, and compare it with the
//! seed's reported values and, when given, a measured log; write `report.md`, `metrics.json`
//! and PNG plots like the seed's figures.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use secv_schemas::SCHEMA_VERSION;
use secv_schemas::measured::MeasuredLog;
use secv_schemas::report::{
    DriveLimit, GroundMetrics, KinematicMetrics, KinematicSeed, MeasuredComparison, ModeMetrics,
    RunMetrics, SeedComparison, Sensitivity, SensitivityRow, SignalComparison, ValidationMetrics,
};
use secv_schemas::scenario::{
    Maneuver, OffsetReading, PowertrainKind, ScenarioFile, SeedReference, SteeringMode,
};
use secv_schemas::vehicle::VehicleFile;
use secv_schemas::vehicle::{WHEEL_NAMES, WHEELS};

use crate::model::Params;
#[cfg(feature = "plots")]
use crate::plot::{PALETTE, Series, line_chart, path_chart};
use crate::sim::{Sim, StepConfig};

/// Signals of a run, one sample per tick.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Time, s.
    pub t_s: Vec<f64>,
    /// Mass-centre position, m.
    pub x_m: Vec<f64>,
    /// See `x_m`.
    pub y_m: Vec<f64>,
    /// Yaw angle, rad.
    pub yaw_rad: Vec<f64>,
    /// Body-frame velocity, m/s.
    pub vx_mps: Vec<f64>,
    /// See `vx_mps`.
    pub vy_mps: Vec<f64>,
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: Vec<f64>,
    /// Lateral acceleration, m/s².
    pub ay_mps2: Vec<f64>,
    /// Wheel angles, rad.
    pub steer_rad: [Vec<f64>; WHEELS],
    /// Whether the driver had finished its course and was stopping.
    pub stopping: Vec<bool>,
    /// Tire loads, N.
    pub fz_n: [Vec<f64>; WHEELS],
    /// The tires' summed longitudinal force, N.
    pub sum_fx_n: Vec<f64>,
    /// Largest |suspension travel| of the eight, m.
    pub max_travel_m: Vec<f64>,
    /// Body vertical acceleration (specific force less its static value), m/s².
    pub az_mps2: Vec<f64>,
}

impl Trace {
    fn push(&mut self, sim: &Sim) {
        let s = sim.vehicle().state();
        self.t_s.push(sim.time_s());
        self.x_m.push(s.position_m.x);
        self.y_m.push(s.position_m.y);
        self.yaw_rad.push(s.attitude_rad.z);
        self.vx_mps.push(s.velocity_mps.x);
        self.vy_mps.push(s.velocity_mps.y);
        self.yaw_rate_radps.push(s.rate_radps.z);
        self.ay_mps2.push(sim.vehicle().outputs().accel_mps2[1]);
        for w in 0..WHEELS {
            self.steer_rad[w].push(s.steer_rad[w]);
        }
        self.stopping.push(sim.driver().finished());
        let o = sim.vehicle().outputs();
        for w in 0..WHEELS {
            self.fz_n[w].push(o.fz_n[w]);
        }
        self.sum_fx_n.push(o.fx_n.iter().sum());
        self.max_travel_m
            .push(o.travel_m.iter().fold(0.0, |m, t| m.max(t.abs())));
        self.az_mps2.push(o.accel_mps2[2]);
    }
}

/// Runs a scenario for its whole duration, recording every tick.
pub fn run_traced(scenario: &ScenarioFile, params: Params) -> (Trace, Sim) {
    let mut sim = Sim::new(scenario, params, StepConfig::SECV_1KHZ);
    let mut trace = Trace::default();
    for _ in 0..sim.duration_ticks() {
        sim.step();
        trace.push(&sim);
    }
    (trace, sim)
}

/// The largest magnitude of a signal before the driver's stop.
fn peak_before_stop(v: &[f64], trace: &Trace) -> f64 {
    v.iter()
        .zip(&trace.stopping)
        .filter(|(_, s)| !**s)
        .fold(0.0, |m, (x, _)| m.max(x.abs()))
}

/// Speed below which side slip and curvature are not defined, m/s.
const MOVING_MPS: f64 = 0.05;

/// The run's metrics. Mean speed is taken over the course (first cone to last) when there is one,
/// as the seed averages over the test; over the second half of the run otherwise.
pub fn run_metrics(trace: &Trace, sim: &Sim) -> RunMetrics {
    let n = trace.t_s.len();
    let window: Vec<usize> = match sim.course() {
        Some(c) if !c.cones.is_empty() => {
            let (lo, hi) = c
                .cones
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                    (lo.min(p[0]), hi.max(p[0]))
                });
            (0..n)
                .filter(|&i| trace.x_m[i] >= lo && trace.x_m[i] <= hi)
                .collect()
        }
        _ => (n / 2..n).collect(),
    };
    let mean_speed = if window.is_empty() {
        0.0
    } else {
        window.iter().map(|&i| trace.vx_mps[i]).sum::<f64>() / window.len() as f64
    };
    let mut side_slip: f64 = 0.0;
    let mut curvature: f64 = 0.0;
    // The stop at the end of a course is no part of the manoeuvre: the peaks are taken before it.
    for i in (0..n).filter(|&i| !trace.stopping[i]) {
        let v = trace.vx_mps[i].hypot(trace.vy_mps[i]);
        if trace.vx_mps[i] > MOVING_MPS {
            side_slip = side_slip.max(trace.vy_mps[i].atan2(trace.vx_mps[i]).abs());
            curvature = curvature.max(trace.yaw_rate_radps[i].abs() / v);
        }
    }
    RunMetrics {
        duration_s: trace.t_s.last().copied().unwrap_or(0.0),
        mean_speed_kmh: mean_speed * 3.6,
        peak_yaw_rate_deg_s: peak_before_stop(&trace.yaw_rate_radps, trace).to_degrees(),
        peak_wheel_angle_1l_deg: peak_before_stop(&trace.steer_rad[0], trace).to_degrees(),
        peak_side_slip_deg: side_slip.to_degrees(),
        peak_lateral_accel_mps2: peak_before_stop(&trace.ay_mps2, trace),
        peak_path_curvature_per_m: curvature,
        course_peak_curvature_per_m: sim
            .course()
            .map(|c| c.path.peak_curvature_per_m(COURSE_CHORD_M)),
        cones_struck: sim.cones_struck(),
        cone_strikes: sim.cone_strikes().map(|s| (s.cone, s.t_s)).collect(),
    }
}

/// The kinematic steering gain of a run (see [`KinematicMetrics`]), and the seed's data sets read
/// the same way; `None` for crab steering (no turn centre) or a run that did not steer.
pub fn kinematic_metrics(
    trace: &Trace,
    sim: &Sim,
    run: &RunMetrics,
    mode: SteeringMode,
    mu: f64,
    seed: Option<&SeedReference>,
) -> Option<KinematicMetrics> {
    if mode == SteeringMode::Crab {
        return None;
    }
    let model_mode = crate::sim::params::steering_mode(mode);
    let geometry = &sim.vehicle().params().steering;
    // Least squares through the origin of curvature on tan(wheel angle), over moving samples
    // whose wheel angle is not negligible (0.3°: the actuators' noise floor at rest).
    let gain = |w: usize| -> Option<f64> {
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for i in 0..trace.t_s.len() {
            let v = trace.vx_mps[i].hypot(trace.vy_mps[i]);
            let t = trace.steer_rad[w][i].tan();
            if trace.vx_mps[i] > MOVING_MPS && t.abs() > 0.3f64.to_radians().tan() {
                let k = trace.yaw_rate_radps[i] / v;
                sxy += t * k;
                sxx += t * t;
            }
        }
        (sxx > 0.0).then(|| sxy / sxx)
    };
    let gains: Vec<Option<f64>> = (0..WHEELS).map(gain).collect();
    let peak_tan = run.peak_wheel_angle_1l_deg.to_radians().tan();
    if peak_tan <= 0.0 {
        return None;
    }
    let k_peak = run.peak_path_curvature_per_m;
    let sw = geometry.steering_wheel_for(model_mode, k_peak);
    let ackermann_1l = k_peak / geometry.wheel_angles(model_mode, sw)[0].tan();
    let layout = geometry.layout(model_mode);
    let x_1l = geometry.wheel_x_m[0];
    // The tandem's scrub (see `KinematicMetrics::scrub_curvature_per_tan_steer_1l`).
    let summary = crate::sim::vehicle_summary(sim.vehicle().params(), mu, sim.config().rate_hz);
    let (mut s0, mut s1, mut s2, mut p0, mut p1) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for a in 0..summary.axle_x_m.len() {
        let (c, x) = (
            summary.axle_cornering_stiffness_n_per_rad[a],
            summary.axle_x_m[a],
        );
        s0 += c;
        s1 += c * x;
        s2 += c * x * x;
        if layout.steered[a] {
            p0 += c * (x - layout.centre_x_m);
            p1 += c * x * (x - layout.centre_x_m);
        }
    }
    let scrub_ratio = (s0 * p1 - s1 * p0) / (s0 * s2 - s1 * s1);
    let speed_mps = run.mean_speed_kmh / 3.6;
    let line_k = run.course_peak_curvature_per_m.filter(|k| *k > 0.0);
    // Wheel 1l's angle at a curvature: the geometry's, with the scrub's gain, and secv's own.
    let ackermann_deg = |k: f64| {
        let sw = geometry.steering_wheel_for(model_mode, k);
        geometry.wheel_angles(model_mode, sw)[0].to_degrees()
    };
    let scrub_deg = |k: f64| {
        let sw = geometry.steering_wheel_for(model_mode, k);
        let ack = k / geometry.wheel_angles(model_mode, sw)[0].tan();
        (k / (ack * scrub_ratio)).atan().to_degrees()
    };
    let secv_gain = gains[0].filter(|g| *g > 0.0);
    let seed_rows = seed
        .map(|s| {
            [
                (
                    "simulation",
                    s.sim_peak_yaw_rate_deg_s,
                    s.sim_mean_speed_kmh,
                    s.sim_peak_wheel_angle_1l_deg,
                ),
                (
                    "experiment",
                    s.exp_peak_yaw_rate_deg_s,
                    s.exp_mean_speed_kmh,
                    s.exp_peak_wheel_angle_1l_deg,
                ),
            ]
            .into_iter()
            .filter_map(|(source, yaw, speed, angle)| {
                let k = yaw?.to_radians() / (speed? / 3.6);
                Some(KinematicSeed {
                    source: source.to_string(),
                    implied_peak_curvature_per_m: k,
                    curvature_per_tan_steer_1l: angle.map(|a| k / a.to_radians().tan()),
                    over_line_curvature: line_k.map(|l| k / l),
                    wheel_angle_1l_deg: angle,
                    secv_wheel_angle_1l_deg: secv_gain.map(|g| (k / g).atan().to_degrees()),
                    ackermann_wheel_angle_1l_deg: ackermann_deg(k),
                    scrub_wheel_angle_1l_deg: scrub_deg(k),
                })
            })
            .collect()
        })
        .unwrap_or_default();
    let turn_centre_x_m = gains[0].filter(|g| *g > 0.0).map(|g| x_1l - 1.0 / g);
    Some(KinematicMetrics {
        curvature_per_tan_steer: gains,
        peak_curvature_per_tan_steer_1l: k_peak / peak_tan,
        ackermann_curvature_per_tan_steer_1l: ackermann_1l,
        scrub_curvature_per_tan_steer_1l: ackermann_1l * scrub_ratio,
        turn_centre_x_m,
        ackermann_turn_centre_x_m: layout.centre_x_m,
        yaw_over_speed_times_line_curvature: run
            .course_peak_curvature_per_m
            .filter(|k| *k > 0.0 && speed_mps > 0.0)
            .map(|k| run.peak_yaw_rate_deg_s.to_radians() / (speed_mps * k)),
        seed: seed_rows,
    })
}

/// The report's section on the kinematic steering gain.
fn kinematic_section(r: &mut String, k: &KinematicMetrics, run: &RunMetrics) {
    let _ = writeln!(
        r,
        "## What the data can test: the kinematic steering gain\n"
    );
    let _ = writeln!(
        r,
        "Peak lateral acceleration {:.3} g: the vehicle turns kinematically, so its yaw rate is its speed times the curvature of the line it drives, whatever that line is. What the vehicle itself decides is how much curvature a wheel angle gives: curvature / tan(wheel angle), 1/m (the inverse of the lever from the wheel to the turn-centre line). No driver parameter moves it.\n",
        run.peak_lateral_accel_mps2 / 9.80665
    );
    let _ = writeln!(r, "| figure | curvature per tan δ1l (1/m) |\n| --- | --- |");
    let _ = writeln!(
        r,
        "| secv, at its peaks (peak curvature / tan peak δ1l) | {:.3} |",
        k.peak_curvature_per_tan_steer_1l
    );
    if let Some(g) = k.curvature_per_tan_steer[0] {
        let _ = writeln!(r, "| secv, least squares over the run | {g:.3} |");
    }
    let _ = writeln!(
        r,
        "| the steering geometry's Ackermann gain at that curvature | {:.3} |",
        k.ackermann_curvature_per_tan_steer_1l
    );
    let _ = writeln!(
        r,
        "| Ackermann less the unsteered axles' scrub (linear tires, no lateral acceleration) | {:.3} |",
        k.scrub_curvature_per_tan_steer_1l
    );
    for s in &k.seed {
        match s.curvature_per_tan_steer_1l {
            Some(g) => {
                let _ = writeln!(
                    r,
                    "| seed {} (peak yaw rate / mean speed = {:.3} 1/m, over tan peak δ1l) | {g:.3} |",
                    s.source, s.implied_peak_curvature_per_m
                );
            }
            None => {
                let _ = writeln!(
                    r,
                    "| seed {} (peak yaw rate / mean speed = {:.3} 1/m; no wheel angle given) | — |",
                    s.source, s.implied_peak_curvature_per_m
                );
            }
        }
    }
    let _ = writeln!(r);
    let names: Vec<String> = k
        .curvature_per_tan_steer
        .iter()
        .zip(WHEEL_NAMES)
        .map(|(g, n)| match g {
            Some(g) => format!("{n} {g:.3}"),
            None => format!("{n} —"),
        })
        .collect();
    let _ = writeln!(
        r,
        "Per wheel (least squares): {}. Turn-centre line: {} m ahead of the mass centre from wheel 1l's gain, {:.3} m in the steering geometry.",
        names.join(", "),
        k.turn_centre_x_m
            .map_or_else(|| "—".to_string(), |x| format!("{x:.3}")),
        k.ackermann_turn_centre_x_m
    );
    if let Some(q) = k.yaw_over_speed_times_line_curvature {
        let _ = writeln!(
            r,
            "Peak yaw rate / (mean speed × peak curvature of the reference line) = {q:.3}: how closely the vehicle followed its line (1 for a kinematic vehicle on it)."
        );
    }
    if !k.seed.is_empty() {
        let _ = writeln!(
            r,
            "\nWheel 1l at each data set's driven curvature (its peak yaw rate over its mean speed), and that curvature beside the peak of the reference line the reading lays out:\n"
        );
        let _ = writeln!(
            r,
            "| data set | driven curvature (1/m) | over the line's peak | its δ1l (deg) | secv's δ1l there (deg) | Ackermann (deg) | Ackermann with scrub (deg) |\n| --- | --- | --- | --- | --- | --- | --- |"
        );
        let opt = |v: Option<f64>, p: usize| v.map_or("—".to_string(), |v| format!("{v:.p$}"));
        for s in &k.seed {
            let _ = writeln!(
                r,
                "| {} | {:.3} | {} | {} | {} | {:.2} | {:.2} |",
                s.source,
                s.implied_peak_curvature_per_m,
                opt(s.over_line_curvature, 2),
                opt(s.wheel_angle_1l_deg, 2),
                opt(s.secv_wheel_angle_1l_deg, 2),
                s.ackermann_wheel_angle_1l_deg,
                s.scrub_wheel_angle_1l_deg
            );
        }
        let _ = writeln!(
            r,
            "\nThe Ackermann angle is the least wheel angle a vehicle that does not slip needs for that curvature; the tandem's scrub asks for a little more. A data set whose wheel angle is below the Ackermann angle turned tighter than its wheels can account for. A data set whose driven curvature is not 1 × the line's did not drive the line the reading lays out: that is a finding about the course and the driver, not about the vehicle."
        );
    }
    let _ = writeln!(
        r,
        "\nA data set whose gain exceeds the geometry's turned tighter for a wheel angle than Ackermann steering allows: a wheel angle measured short of the angle the wheel ran at (the seed reports a fault in the top control arm), or tire scrub turning the vehicle; one below it turned wider (tire slip, or a turn centre farther back).\n"
    );
}

/// The seed's values beside secv's.
pub fn compare_seed(seed: &SeedReference, m: &RunMetrics) -> Vec<SeedComparison> {
    let rows = [
        (
            "mean speed",
            "simulation",
            "km/h",
            seed.sim_mean_speed_kmh,
            m.mean_speed_kmh,
        ),
        (
            "peak yaw rate",
            "simulation",
            "deg/s",
            seed.sim_peak_yaw_rate_deg_s,
            m.peak_yaw_rate_deg_s,
        ),
        (
            "peak wheel angle 1l",
            "simulation",
            "deg",
            seed.sim_peak_wheel_angle_1l_deg,
            m.peak_wheel_angle_1l_deg,
        ),
        (
            "mean speed",
            "experiment",
            "km/h",
            seed.exp_mean_speed_kmh,
            m.mean_speed_kmh,
        ),
        (
            "peak yaw rate",
            "experiment",
            "deg/s",
            seed.exp_peak_yaw_rate_deg_s,
            m.peak_yaw_rate_deg_s,
        ),
        (
            "peak wheel angle 1l",
            "experiment",
            "deg",
            seed.exp_peak_wheel_angle_1l_deg,
            m.peak_wheel_angle_1l_deg,
        ),
    ];
    rows.iter()
        .filter_map(|(signal, source, unit, seed, secv)| {
            seed.map(|s| {
                let ratio = secv / s;
                SeedComparison {
                    signal: signal.to_string(),
                    source: source.to_string(),
                    unit: unit.to_string(),
                    seed: s,
                    secv: *secv,
                    ratio,
                    within_factor_1_5: (1.0 / 1.5..=1.5).contains(&ratio),
                }
            })
        })
        .collect()
}

/// Linear interpolation of samples `(t, v)` (t increasing) at `x`; `None` outside.
fn interp(t: &[f64], v: &[f64], x: f64) -> Option<f64> {
    let n = t.len();
    if n < 2 || x < t[0] || x > t[n - 1] {
        return None;
    }
    let i = t.partition_point(|ti| *ti <= x).clamp(1, n - 1);
    let f = (x - t[i - 1]) / (t[i] - t[i - 1]);
    Some(v[i - 1] + (v[i] - v[i - 1]) * f)
}

/// Step of the common time grid on which run and log are compared, s.
const GRID_S: f64 = 0.01;
/// Largest time shift searched either way, s.
const MAX_SHIFT_S: f64 = 5.0;

/// Both signals on a common grid with the log shifted back by `shift`: (run, log) pairs.
fn paired(
    trace: &Trace,
    run: &[f64],
    log_t: &[f64],
    log_v: &[f64],
    shift_s: f64,
) -> Vec<(f64, f64)> {
    let t_end = trace.t_s.last().copied().unwrap_or(0.0);
    let t0 = trace.t_s.first().copied().unwrap_or(0.0);
    let n = ((t_end - t0) / GRID_S) as usize;
    (0..=n)
        .filter_map(|k| {
            let t = t0 + k as f64 * GRID_S;
            Some((
                interp(&trace.t_s, run, t)?,
                interp(log_t, log_v, t + shift_s)?,
            ))
        })
        .collect()
}

fn correlation(pairs: &[(f64, f64)]) -> f64 {
    let n = pairs.len() as f64;
    if pairs.len() < 10 {
        return f64::NEG_INFINITY;
    }
    let (ma, mb) = pairs
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.0 / n, b + p.1 / n));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (a, b) in pairs {
        sab += (a - ma) * (b - mb);
        saa += (a - ma) * (a - ma);
        sbb += (b - mb) * (b - mb);
    }
    sab / (saa * sbb).sqrt().max(1e-300)
}

/// The run against a measured log: the time shift that best aligns their yaw rates
/// (normalised cross-correlation over ±5 s in 10 ms steps, refined by a parabola through the
/// best three), then RMSE and peak error of each signal after the shift.
pub fn compare_measured(trace: &Trace, log: &MeasuredLog, file: &str) -> MeasuredComparison {
    let steps = (MAX_SHIFT_S / GRID_S) as i64;
    let mut best = (f64::NEG_INFINITY, 0i64);
    let mut scores = Vec::with_capacity((2 * steps + 1) as usize);
    for k in -steps..=steps {
        let c = correlation(&paired(
            trace,
            &trace.yaw_rate_radps,
            &log.t_s,
            &log.yaw_rate_radps,
            k as f64 * GRID_S,
        ));
        scores.push(c);
        if c > best.0 {
            best = (c, k);
        }
    }
    let idx = (best.1 + steps) as usize;
    let mut shift = best.1 as f64 * GRID_S;
    if idx > 0 && idx + 1 < scores.len() {
        let (a, b, c) = (scores[idx - 1], scores[idx], scores[idx + 1]);
        let den = a - 2.0 * b + c;
        if den.abs() > 1e-12 && a.is_finite() && c.is_finite() {
            shift += 0.5 * (a - c) / den * GRID_S;
        }
    }
    let signal = |name: &str, unit: &str, scale: f64, run: &[f64], meas: &[f64]| {
        let pairs = paired(trace, run, &log.t_s, meas, shift);
        let n = pairs.len().max(1) as f64;
        let rmse = (pairs.iter().map(|(a, b)| (a - b).powi(2)).sum::<f64>() / n).sqrt() * scale;
        let peak_run = pairs.iter().fold(0.0_f64, |m, p| m.max(p.0.abs())) * scale;
        let peak_measured = pairs.iter().fold(0.0_f64, |m, p| m.max(p.1.abs())) * scale;
        SignalComparison {
            signal: name.to_string(),
            unit: unit.to_string(),
            rmse,
            peak_error: peak_measured - peak_run,
            peak_run,
            peak_measured,
            mean_run: pairs.iter().map(|p| p.0).sum::<f64>() / n * scale,
            mean_measured: pairs.iter().map(|p| p.1).sum::<f64>() / n * scale,
        }
    };
    let deg = 180.0 / std::f64::consts::PI;
    let mut signals = vec![
        signal("speed", "km/h", 3.6, &trace.vx_mps, &log.speed_mps),
        signal(
            "yaw rate",
            "deg/s",
            deg,
            &trace.yaw_rate_radps,
            &log.yaw_rate_radps,
        ),
    ];
    for w in 0..WHEELS {
        if let Some(m) = &log.steer_rad[w] {
            signals.push(signal(
                &format!("wheel angle {}", WHEEL_NAMES[w]),
                "deg",
                deg,
                &trace.steer_rad[w],
                m,
            ));
        }
    }
    MeasuredComparison {
        file: file.to_string(),
        rows: log.t_s.len(),
        shift_s: shift,
        correlation: best.0,
        signals,
    }
}

/// The scenario's manoeuvre driven in each steering mode (for course manoeuvres).
pub fn mode_metrics(scenario: &ScenarioFile, params: &Params) -> Vec<ModeMetrics> {
    if !matches!(
        scenario.maneuver,
        Maneuver::DoubleLaneChange { .. } | Maneuver::Slalom { .. }
    ) {
        return Vec::new();
    }
    let modes = [
        (SteeringMode::FrontTwoAxle, "front-two-axle"),
        (SteeringMode::AllWheelCounter, "all-wheel-counter"),
        (SteeringMode::Crab, "crab"),
        (SteeringMode::FixedThirdAxle, "fixed-third-axle"),
        (SteeringMode::FourthAxle, "fourth-axle"),
    ];
    modes
        .iter()
        .map(|(mode, name)| {
            let mut s = scenario.clone();
            s.steering.mode = *mode;
            let (trace, sim) = run_traced(&s, params.clone());
            let m = run_metrics(&trace, &sim);
            ModeMetrics {
                mode: name.to_string(),
                completed: sim.driver().finished(),
                cones_struck: m.cones_struck,
                peak_yaw_rate_deg_s: m.peak_yaw_rate_deg_s,
                peak_side_slip_deg: m.peak_side_slip_deg,
                peak_yaw_deg: peak_before_stop(&trace.yaw_rad, &trace).to_degrees(),
                peak_wheel_angle_deg: trace
                    .steer_rad
                    .iter()
                    .map(|v| peak_before_stop(v, &trace))
                    .fold(0.0, f64::max)
                    .to_degrees(),
            }
        })
        .collect()
}

/// How secv reads the seed's course, from the thesis's text alone: the first section of every
/// report, committed before the comparisons it governs.
pub const COURSE_READING: &str = include_str!("reading.md");

/// Chord over which a course path's curvature is read, m: a tenth of a lane change of the seed's
/// course, long against the path's 2 cm point spacing.
const COURSE_CHORD_M: f64 = 0.2;

/// The figures of the sensitivity table, and how each is read off a run.
const SENSITIVITY_FIGURES: [&str; 9] = [
    "peak yaw rate (deg/s)",
    "peak wheel angle 1l (deg)",
    "peak path curvature driven (1/m)",
    "peak yaw rate / (speed × line's peak curvature)",
    "peak curvature / tan peak δ1l (1/m)",
    "least-squares curvature / tan δ1l (1/m)",
    "mean speed (km/h)",
    "peak lateral acceleration (m/s²)",
    "peak side slip (deg)",
];

fn sensitivity_figures(run: &RunMetrics, k: Option<&KinematicMetrics>) -> Vec<Option<f64>> {
    vec![
        Some(run.peak_yaw_rate_deg_s),
        Some(run.peak_wheel_angle_1l_deg),
        Some(run.peak_path_curvature_per_m),
        k.and_then(|k| k.yaw_over_speed_times_line_curvature),
        k.map(|k| k.peak_curvature_per_tan_steer_1l),
        k.and_then(|k| k.curvature_per_tan_steer[0]),
        Some(run.mean_speed_kmh),
        Some(run.peak_lateral_accel_mps2),
        Some(run.peak_side_slip_deg),
    ]
}

/// A figure that moves less than this under ±50 % of a parameter, %, does not test it.
pub const TESTED_THRESHOLD_PCT: f64 = 1.0;

/// One row of the sensitivity table: how to change the scenario and its vehicle, down and up.
struct Knob {
    parameter: &'static str,
    group: &'static str,
    low: String,
    high: String,
    apply: fn(&mut ScenarioFile, &mut VehicleFile, bool) -> bool,
}

/// ×0.5 for `low`, ×1.5 for `high`.
fn half(low: bool) -> f64 {
    if low { 0.5 } else { 1.5 }
}

fn knobs(scenario: &ScenarioFile) -> Vec<Knob> {
    let x = || ("×0.5".to_string(), "×1.5".to_string());
    let lane = scenario.driver.lane_use;
    let lane_lo = (lane + 0.25).min(1.0);
    let lane_hi = (lane + 0.5).min(1.0);
    let row = |parameter, group, apply| {
        let (low, high) = x();
        Knob {
            parameter,
            group,
            low,
            high,
            apply,
        }
    };
    vec![
        row("cornering stiffness", "vehicle", |_, v, low| {
            match v.tire.magic_formula.as_mut() {
                Some(mf) => {
                    mf.cornering_stiffness_per_load_per_rad *= half(low);
                    true
                }
                None => false,
            }
        }),
        row("mass (sprung and unsprung)", "vehicle", |_, v, low| {
            let f = half(low);
            v.mass.total_kg *= f;
            v.mass.sprung_kg *= f;
            for m in &mut v.mass.axle_unsprung_kg {
                *m *= f;
            }
            true
        }),
        row("yaw inertia", "vehicle", |_, v, low| {
            v.mass.yaw_inertia_kgm2 *= half(low);
            true
        }),
        row("CG height", "vehicle", |_, v, low| {
            v.mass.cg_height_mm *= half(low);
            true
        }),
        row("relaxation lengths", "vehicle", |_, v, low| {
            v.tire.relaxation_length_x_mm *= half(low);
            v.tire.relaxation_length_y_mm *= half(low);
            true
        }),
        row("friction (road mu)", "road", |s, _, low| {
            s.road.mu *= half(low);
            true
        }),
        Knob {
            parameter: "lane use (driver.lane_use)",
            group: "driver",
            low: format!("{lane_lo:.2}"),
            high: format!("{lane_hi:.2}"),
            apply: |s, _, low| {
                let lane = s.driver.lane_use;
                s.driver.lane_use = (lane + if low { 0.25 } else { 0.5 }).min(1.0);
                true
            },
        },
        row(
            "preview time (driver.preview_time_s)",
            "driver",
            |s, _, low| {
                s.driver.preview_time_s *= half(low);
                true
            },
        ),
        row(
            "least preview (driver.preview_min_m)",
            "driver",
            |s, _, low| {
                s.driver.preview_min_m *= half(low);
                true
            },
        ),
        row(
            "speed loop gain (driver.speed_kp_a_per_mps)",
            "driver",
            |s, _, low| {
                s.driver.speed_kp_a_per_mps *= half(low);
                true
            },
        ),
    ]
}

/// The sensitivity table of a scenario whose run as given measured `base`.
pub fn sensitivity(
    scenario: &ScenarioFile,
    vehicle: &VehicleFile,
    base: &[Option<f64>],
) -> anyhow::Result<Sensitivity> {
    let figures_of = |s: &ScenarioFile, v: &VehicleFile| -> anyhow::Result<Vec<Option<f64>>> {
        let params = crate::sim::params_of(v)?;
        let (trace, sim) = run_traced(s, params);
        let run = run_metrics(&trace, &sim);
        let k = kinematic_metrics(&trace, &sim, &run, s.steering.mode, s.road.mu, None);
        Ok(sensitivity_figures(&run, k.as_ref()))
    };
    let change = |new: &[Option<f64>]| -> Vec<Option<f64>> {
        new.iter()
            .zip(base)
            .map(|(n, b)| match (n, b) {
                (Some(n), Some(b)) if b.abs() > 1e-12 => Some(100.0 * (n - b) / b.abs()),
                _ => None,
            })
            .collect()
    };
    let mut rows = Vec::new();
    for knob in knobs(scenario) {
        let mut changed = [None, None];
        for (slot, low) in [(0, true), (1, false)] {
            let (mut s, mut v) = (scenario.clone(), vehicle.clone());
            if !(knob.apply)(&mut s, &mut v, low) {
                continue;
            }
            changed[slot] = Some(change(&figures_of(&s, &v)?));
        }
        let [Some(lo), Some(hi)] = changed else {
            continue;
        };
        let tests = lo
            .iter()
            .zip(&hi)
            .map(|(a, b)| {
                a.unwrap_or(0.0).abs().max(b.unwrap_or(0.0).abs()) >= TESTED_THRESHOLD_PCT
            })
            .collect();
        rows.push(SensitivityRow {
            parameter: knob.parameter.to_string(),
            group: knob.group.to_string(),
            low: knob.low,
            high: knob.high,
            low_change_pct: lo,
            high_change_pct: hi,
            tests,
        });
    }
    Ok(Sensitivity {
        figures: SENSITIVITY_FIGURES.iter().map(|s| s.to_string()).collect(),
        base: base.to_vec(),
        rows,
        tested_threshold_pct: TESTED_THRESHOLD_PCT,
    })
}

/// The report's sensitivity section and its conclusion.
fn sensitivity_section(r: &mut String, s: &Sensitivity) {
    let _ = writeln!(
        r,
        "## Sensitivity: what each figure is a test of
"
    );
    let _ = writeln!(
        r,
        "Each row runs the scenario again with one parameter changed (vehicle parameters and friction ×0.5 and ×1.5; the driver's lane use raised by 0.25 and 0.5), and gives each figure's change in % of its value in the run as given. A figure that moves less than {:.0} % under both changes is not a test of that parameter (shown as ·).\n",
        s.tested_threshold_pct
    );
    let _ = writeln!(r, "| figure | as given |\n| --- | --- |");
    for (i, (f, b)) in s.figures.iter().zip(&s.base).enumerate() {
        let _ = writeln!(
            r,
            "| F{} {f} | {} |",
            i + 1,
            b.map_or("—".to_string(), |b| format!("{b:.4}"))
        );
    }
    let heads: Vec<String> = (1..=s.figures.len()).map(|i| format!("F{i}")).collect();
    let _ = writeln!(
        r,
        "\n| parameter | change | {} |\n| --- | --- |{}",
        heads.join(" | "),
        " --- |".repeat(heads.len())
    );
    for row in &s.rows {
        for (label, ch) in [
            (&row.low, &row.low_change_pct),
            (&row.high, &row.high_change_pct),
        ] {
            let cells: Vec<String> = ch
                .iter()
                .map(|c| match c {
                    None => "—".to_string(),
                    Some(c) if c.abs() < s.tested_threshold_pct => "·".to_string(),
                    Some(c) => format!("{c:+.1}"),
                })
                .collect();
            let _ = writeln!(
                r,
                "| {} ({}) | {label} | {} |",
                row.parameter,
                row.group,
                cells.join(" | ")
            );
        }
    }
    // The conclusion, from the table: which parameters some figure tests, which none does.
    let tested = |row: &SensitivityRow, figs: &[usize]| figs.iter().any(|&i| row.tests[i]);
    let names = |rows: Vec<&SensitivityRow>| -> String {
        if rows.is_empty() {
            "none".to_string()
        } else {
            rows.iter()
                .map(|r| r.parameter.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        }
    };
    let all: Vec<usize> = (0..s.figures.len()).collect();
    // The figures the seed's data sets give: peak yaw rate, peak wheel angle, mean speed.
    let seed_figs = [0, 1, 6];
    let vehicle: Vec<&SensitivityRow> = s.rows.iter().filter(|r| r.group == "vehicle").collect();
    let moved_by_vehicle = names(
        vehicle
            .iter()
            .copied()
            .filter(|r| tested(r, &seed_figs))
            .collect(),
    );
    let untested = names(
        vehicle
            .iter()
            .copied()
            .filter(|r| !tested(r, &all))
            .collect(),
    );
    let driver = names(
        s.rows
            .iter()
            .filter(|r| r.group == "driver" && tested(r, &seed_figs))
            .collect(),
    );
    let _ = writeln!(
        r,
        "\n**What this run validates.** Of the figures the seed's data sets give (F1 peak yaw rate, F2 peak wheel angle, F7 mean speed), the vehicle parameters that move any by {:.0} % or more are: {moved_by_vehicle}; the driver's parameters that do: {driver}. Vehicle parameters that move no figure of this run by {:.0} %: {untested} — this run cannot test them, whatever it matches. What is left for it to test is what the sections above compare after normalising by the curvature driven: the speed loop (F7 against the target) and the steering geometry (F5, F6 against the Ackermann and scrub gains). The tires, the inertias, the suspension and the powertrain's limits need manoeuvres that load them (the high-g set: `circle-ramp-2m`, `sine-with-dwell-esc`).\n",
        s.tested_threshold_pct, s.tested_threshold_pct
    );
}

/// Rate at which the limit test turns the wheels, deg/s of wheel angle: slow enough that the
/// vehicle is in a steady turn at every instant (ISO 4138's constant-speed method asks for a
/// quasi-steady increase).
const LIMIT_WHEEL_RATE_DEG_S: f64 = 2.0;

/// The limit lateral acceleration of both drive architectures at 10 and 15 km/h, on the
/// scenario's road and vehicle: the steering wheel turned from straight to full lock at
/// [`LIMIT_WHEEL_RATE_DEG_S`] once the launch has settled.
pub fn drive_limits(scenario: &ScenarioFile, params: &Params) -> Vec<DriveLimit> {
    let gear = params.steering.gear_ratio;
    let lock_deg = params.steering.max_wheel_angle_rad.to_degrees();
    let mut out = Vec::new();
    for (kind, name) in [
        (PowertrainKind::SeedMeanCurrent, "seed-mean-current"),
        (PowertrainKind::PerWheelSpeed, "per-wheel-speed"),
    ] {
        for speed_kmh in [10.0, 15.0] {
            let mut s = scenario.clone();
            s.seed = None;
            s.steering.mode = SteeringMode::FrontTwoAxle;
            s.driver.powertrain = kind;
            s.driver.speed_kmh = Some(speed_kmh);
            s.driver.throttle = None;
            let at_s = speed_kmh / 3.6 / s.driver.speed_ramp_mps2 + 2.0;
            s.maneuver = Maneuver::JTurn {
                steering_wheel_deg: gear * lock_deg,
                at_s,
                rate_deg_s: gear * LIMIT_WHEEL_RATE_DEG_S,
            };
            s.duration_s = at_s + lock_deg / LIMIT_WHEEL_RATE_DEG_S + 1.0;
            let (trace, _) = run_traced(&s, params.clone());
            let (mut best, mut at) = (0.0, 0);
            for i in 0..trace.t_s.len() {
                let g = trace.vx_mps[i].hypot(trace.vy_mps[i]) * trace.yaw_rate_radps[i].abs()
                    / 9.80665;
                if g > best {
                    (best, at) = (g, i);
                }
            }
            out.push(DriveLimit {
                powertrain: name.to_string(),
                speed_kmh,
                limit_lateral_g: best,
                speed_at_limit_kmh: trace.vx_mps.get(at).copied().unwrap_or(0.0) * 3.6,
                wheel_angle_1l_at_limit_deg: trace.steer_rad[0]
                    .get(at)
                    .copied()
                    .unwrap_or(0.0)
                    .to_degrees(),
            });
        }
    }
    out
}

/// The report's section on the two drive architectures.
fn drive_section(r: &mut String, limits: &[DriveLimit], mu: f64, lock_deg: f64) {
    let _ = writeln!(
        r,
        "## The drive architecture: the seed's beside the real vehicle's
"
    );
    let _ = writeln!(
        r,
        "The seed's Simulink model gives all eight motors one mean current from one speed loop (`driver.powertrain = \"seed-mean-current\"`); the real SECV runs a speed loop per wheel on its encoder (`\"per-wheel-speed\"`). The limit lateral acceleration of each on this road (mu {mu}), by ISO 4138's constant-speed method: the speed held, the wheels turned at {LIMIT_WHEEL_RATE_DEG_S} deg/s to full lock, the largest speed × yaw rate.\n"
    );
    let _ = writeln!(
        r,
        "| powertrain | speed asked (km/h) | limit lateral acceleration (g) | speed there (km/h) | δ1l there (deg) | what ends it |\n| --- | --- | --- | --- | --- | --- |"
    );
    for l in limits {
        let at_lock = l.wheel_angle_1l_at_limit_deg.abs() >= lock_deg - 0.05;
        let _ = writeln!(
            r,
            "| {} | {:.0} | {:.3} | {:.2} | {:.2} | {} |",
            l.powertrain,
            l.speed_kmh,
            l.limit_lateral_g,
            l.speed_at_limit_kmh,
            l.wheel_angle_1l_at_limit_deg,
            match (at_lock, l.speed_at_limit_kmh < 0.97 * l.speed_kmh) {
                (true, false) => "the steering lock",
                (true, true) => "the steering lock, the speed not held",
                (false, false) => "the tires and the drive",
                (false, true) => "the tires and the drive, the speed not held",
            }
        );
    }
    let _ = writeln!(
        r,
        "\nWith one shared current the outer wheels, which must turn faster, get the same current as the inner ones: near the motors' voltage limit they run short of torque while the inner wheels drive against them. Per-wheel loops give each wheel the ground speed its place in the turn asks for; they hold the wheels' speeds, not the vehicle's, so in a hard turn the tires' cornering drag slows the vehicle (the speed column). Compare the two at the same row's speed, not across speeds.\n"
    );
}

/// Mean and standard deviation of a signal's second half.
fn second_half(v: &[f64]) -> (f64, f64) {
    let s = &v[v.len() / 2..];
    if s.is_empty() {
        return (0.0, 0.0);
    }
    let n = s.len() as f64;
    let mean = s.iter().sum::<f64>() / n;
    let var = s.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// How far a scenario's vehicle gets along x (a search run: no trace kept).
fn travel_of(s: &ScenarioFile, params: &Params) -> f64 {
    let mut sim = Sim::new(s, params.clone(), StepConfig::SECV_1KHZ);
    let x0 = sim.vehicle().state().position_m.x;
    for _ in 0..sim.duration_ticks() {
        sim.step();
    }
    sim.vehicle().state().position_m.x - x0
}

/// The mobility figures of a run on a ground (see [`GroundMetrics`]); with a grade or a step,
/// the steepest grade and the highest step this vehicle climbs at the scenario's speed, found by
/// running it again on each (a climb is travel past the course's length less 1 m).
pub fn ground_metrics(
    scenario: &ScenarioFile,
    params: &Params,
    trace: &Trace,
) -> Option<GroundMetrics> {
    let g = &scenario.ground;
    if g.is_flat() {
        return None;
    }
    const G: f64 = crate::model::params::GRAVITY_MPS2;
    let m = params.total_kg;
    let theta = (0.01 * g.grade_pct).atan();
    let plane_cos =
        1.0 / (1.0 + (0.01 * g.grade_pct).powi(2) + (0.01 * g.cross_slope_pct).powi(2)).sqrt();
    let (sum_fx, _) = second_half(&trace.sum_fx_n);
    let total_fz: Vec<f64> = (0..trace.t_s.len())
        .map(|i| (0..WHEELS).map(|w| trace.fz_n[w][i]).sum())
        .collect();
    let (sum_fz, _) = second_half(&total_fz);
    let side = |first: usize| -> f64 {
        (first..WHEELS)
            .step_by(2)
            .map(|w| second_half(&trace.fz_n[w]).0)
            .sum()
    };
    // The ground rises toward +y: the right wheels (odd) are downhill.
    let (downhill, uphill) = if g.cross_slope_pct >= 0.0 {
        (side(1), side(0))
    } else {
        (side(0), side(1))
    };
    let dlc = (0..WHEELS)
        .map(|w| {
            let (mean, sd) = second_half(&trace.fz_n[w]);
            if mean > 0.0 { sd / mean } else { 0.0 }
        })
        .sum::<f64>()
        / WHEELS as f64;
    let (_, az_rms) = second_half(&trace.az_mps2);
    let travel =
        trace.x_m.last().copied().unwrap_or(0.0) - trace.x_m.first().copied().unwrap_or(0.0);
    let wheel_torque =
        params.motor_table.torque_nm(params.max_current_a(), 0.0) * params.gear_ratio;
    let sin_limit = (WHEELS as f64 * wheel_torque / (m * G * params.tire_radius_m)).min(1.0);
    let motor_limit = 100.0 * sin_limit.asin().tan();
    let unsprung: f64 = params.unsprung_kg.iter().sum();
    let h = (params.sprung_kg * params.cg_height_m + unsprung * params.tire_radius_m) / m;
    let track = 2.0 * params.wheel_y_m[0].abs();
    let course = match &scenario.maneuver {
        Maneuver::Straight { length_m } => Some(*length_m),
        _ => None,
    };
    // The largest of `steps` values (1, 2, ... times `unit`) the vehicle still gets over, each
    // set into a copy of the scenario by `set`: its course's length less 1 m travelled.
    let largest = |steps: u32, unit: f64, set: &dyn Fn(&mut ScenarioFile, f64)| {
        let len = course?;
        let mut best = 0.0;
        for k in 1..=steps {
            let v = unit * f64::from(k);
            let mut s = scenario.clone();
            set(&mut s, v);
            if travel_of(&s, params) <= len - 1.0 {
                break;
            }
            best = v;
        }
        Some(best)
    };
    let feature = |kind| g.feature.iter().position(|f| f.kind == kind);
    use secv_schemas::scenario::FeatureKind;
    let steepest = if g.grade_pct != 0.0 {
        largest(20, 5.0, &|s, v| s.ground.grade_pct = v)
    } else {
        None
    };
    let step = g
        .feature
        .iter()
        .position(|f| f.kind == FeatureKind::Step && f.height_m > 0.0);
    let highest = step.and_then(|i| largest(20, 0.005, &|s, v| s.ground.feature[i].height_m = v));
    let widest = feature(FeatureKind::Trench)
        .and_then(|i| largest(40, 0.025, &|s, v| s.ground.feature[i].length_m = v));
    let yaw0 = trace.yaw_rad.first().copied().unwrap_or(0.0);
    Some(GroundMetrics {
        widest_trench_crossed_m: widest,
        net_travel_m: travel,
        sum_fx_n: sum_fx,
        weight_along_grade_n: m * G * theta.sin(),
        sum_fz_n: sum_fz,
        weight_normal_n: m * G * plane_cos,
        motor_limit_grade_pct: motor_limit,
        friction_limit_grade_pct: 100.0 * scenario.road.mu,
        steepest_climbed_grade_pct: steepest,
        downhill_load_n: downhill,
        uphill_load_n: uphill,
        static_rollover_deg: (0.5 * track / h).atan().to_degrees(),
        highest_step_climbed_m: highest,
        body_vertical_accel_rms_mps2: az_rms,
        dynamic_load_coefficient: dlc,
        max_travel_m: trace.max_travel_m.iter().fold(0.0, |a, b| a.max(*b)),
        bump_travel_m: params.bump_travel_m,
        heading_change_deg: (trace.yaw_rad.last().copied().unwrap_or(0.0) - yaw0).to_degrees(),
        peak_yaw_rate_deg_s: trace
            .yaw_rate_radps
            .iter()
            .fold(0.0, |a: f64, b| a.max(b.abs()))
            .to_degrees(),
    })
}

/// The report's section on the ground.
fn ground_section(r: &mut String, g: &GroundMetrics, scenario: &ScenarioFile) {
    let s = &scenario.ground;
    let _ = writeln!(
        r,
        "## The ground
"
    );
    let _ = writeln!(
        r,
        "Grade {} %, cross slope {} %, {} feature(s), {} friction patch(es){}.\n",
        s.grade_pct,
        s.cross_slope_pct,
        s.feature.len(),
        s.patch.len(),
        s.roughness.as_ref().map_or(String::new(), |r| format!(
            ", an ISO 8608 class {} road (seed {}, 1:{})",
            r.class, r.seed, r.scale
        ))
    );
    let _ = writeln!(r, "| figure | value |\n| --- | --- |");
    let rows: Vec<(String, String)> = vec![
        ("travel along x".into(), format!("{:.3} m", g.net_travel_m)),
        (
            "tires' Σ Fx (second half) against m·g·sin θ".into(),
            format!(
                "{:.3} N against {:.3} N",
                g.sum_fx_n, g.weight_along_grade_n
            ),
        ),
        (
            "tires' Σ Fz (second half) against the weight's normal part".into(),
            format!("{:.3} N against {:.3} N", g.sum_fz_n, g.weight_normal_n),
        ),
        (
            "steepest grade the motors hold (stall torque) / friction holds".into(),
            format!(
                "{:.0} % / {:.0} %",
                g.motor_limit_grade_pct, g.friction_limit_grade_pct
            ),
        ),
        (
            "steepest grade climbed at this speed".into(),
            g.steepest_climbed_grade_pct
                .map_or("—".into(), |v| format!("{v:.0} %")),
        ),
        (
            "downhill / uphill wheels' loads".into(),
            format!("{:.2} / {:.2} N", g.downhill_load_n, g.uphill_load_n),
        ),
        (
            "static rollover angle of the rigid vehicle, atan((t/2)/h)".into(),
            format!("{:.1}°", g.static_rollover_deg),
        ),
        (
            "highest step climbed at this speed".into(),
            g.highest_step_climbed_m
                .map_or("—".into(), |v| format!("{:.0} mm", v * 1e3)),
        ),
        (
            "widest trench crossed at this speed".into(),
            g.widest_trench_crossed_m
                .map_or("—".into(), |v| format!("{:.0} mm", v * 1e3)),
        ),
        (
            "body vertical acceleration RMS".into(),
            format!("{:.4} m/s²", g.body_vertical_accel_rms_mps2),
        ),
        (
            "dynamic load coefficient".into(),
            format!("{:.4}", g.dynamic_load_coefficient),
        ),
        (
            "largest suspension travel / bump stop".into(),
            format!(
                "{:.1} / {:.1} mm",
                g.max_travel_m * 1e3,
                g.bump_travel_m * 1e3
            ),
        ),
        (
            "heading change / peak yaw rate".into(),
            format!(
                "{:.2}° / {:.2} deg/s",
                g.heading_change_deg, g.peak_yaw_rate_deg_s
            ),
        ),
    ];
    for (k, v) in rows {
        let _ = writeln!(r, "| {k} | {v} |");
    }
    let _ = writeln!(
        r,
        "\nThe limits of the contact: a wheel meets the ground at one point along the local normal, except at a step, whose profile is the circle a rigid wheel of the tire's radius rolls over the edge with (so a step is climbed by the angle at which the wheel meets the corner, acos(1 − h/r), not by its vertical face); a bump or a rough road shorter than the contact patch is not filtered by the patch's length. The plane's slope is exact (it tilts gravity); a feature's own slope tilts the tire's forces but not the body's load transfer.\n"
    );
}

/// Runs the whole validation and writes the report into `out`; with `sensitivity`, the vehicle
/// file the run's parameters came from, every figure's sensitivity too.
pub fn validate(
    scenario: &ScenarioFile,
    params: Params,
    measured: Option<(&Path, MeasuredLog)>,
    out: &Path,
    sensitivity_of: Option<&VehicleFile>,
) -> anyhow::Result<ValidationMetrics> {
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    let name = params.name.clone();
    let (trace, sim) = run_traced(scenario, params.clone());
    let run = run_metrics(&trace, &sim);
    let seed = scenario
        .seed
        .as_ref()
        .map(|s| compare_seed(s, &run))
        .unwrap_or_default();
    let cmp = measured
        .as_ref()
        .map(|(p, log)| compare_measured(&trace, log, &p.display().to_string()));
    let modes = mode_metrics(scenario, &params);
    let kinematic = sim.course().and_then(|_| {
        kinematic_metrics(
            &trace,
            &sim,
            &run,
            scenario.steering.mode,
            scenario.road.mu,
            scenario.seed.as_ref(),
        )
    });
    let sens = match sensitivity_of {
        Some(v) => Some(sensitivity(
            scenario,
            v,
            &sensitivity_figures(&run, kinematic.as_ref()),
        )?),
        None => None,
    };
    let ground = ground_metrics(scenario, &params, &trace);
    let drive = if scenario.seed.is_some() {
        drive_limits(scenario, &params)
    } else {
        Vec::new()
    };
    let metrics = ValidationMetrics {
        schema_version: SCHEMA_VERSION,
        scenario: scenario.path.display().to_string(),
        vehicle: name,
        lane_use: scenario.driver.lane_use,
        run,
        seed,
        measured: cmp,
        modes,
        kinematic,
        sensitivity: sens,
        drive_limits: drive,
        ground,
        sensor_loop: crate::sensor_loop::sensor_loop(scenario, &params)?,
    };
    // The PNG plots (a build without the `plots` feature, the Python package's, writes the
    // report and the metrics alone).
    #[cfg(feature = "plots")]
    plots(
        out,
        &trace,
        &sim,
        measured.as_ref().map(|(_, l)| l),
        metrics.measured.as_ref().map_or(0.0, |m| m.shift_s),
    )?;
    let json = serde_json::to_string_pretty(&metrics)?;
    std::fs::write(out.join("metrics.json"), json + "\n")
        .with_context(|| format!("{}: cannot write", out.display()))?;
    std::fs::write(out.join("report.md"), report(scenario, &metrics, &sim))
        .with_context(|| format!("{}: cannot write", out.display()))?;
    Ok(metrics)
}

/// The comparison of several validated scenarios: each against the seed's data set its
/// `[seed]` names, and what the peak curvatures say about the paths driven.
pub fn comparison(all: &[ValidationMetrics]) -> String {
    let mut r = String::new();
    let _ = writeln!(r, "# Validation against the seed\n");
    let _ = writeln!(r, "{COURSE_READING}");
    let _ = writeln!(
        r,
        "Both of the seed's data sets drove one course (the reading above): the road-test scenarios are compared with the experiment, the TruckSim scenarios, the same course, with the seed's simulation. Each has its own report beside this one.\n"
    );
    let _ = writeln!(r, "## A check of the course, not of the vehicle\n");
    let _ = writeln!(
        r,
        "At 1-2 km/h the SECV turns kinematically: yaw rate = speed × the curvature of the line driven. A data set's peak yaw rate over its speed is the peak curvature it drove; the reading's line has its own. Where the two differ, the data set did not drive the line the reading lays out, and the yaw peaks differ by the same factor whatever the vehicle.\n"
    );
    let _ = writeln!(
        r,
        "| scenario | against | line's peak (1/m) | secv drove (1/m) | the seed drove (1/m) | seed / line | secv peak yaw (deg/s) | seed peak yaw (deg/s) |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for m in all {
        let line = m.run.course_peak_curvature_per_m;
        for s in m.kinematic.iter().flat_map(|k| &k.seed) {
            let seed_yaw = m
                .seed
                .iter()
                .find(|c| c.source == s.source && c.signal == "peak yaw rate")
                .map(|c| c.seed);
            let _ = writeln!(
                r,
                "| {} | {} | {} | {:.3} | {:.3} | {} | {:.3} | {} |",
                m.scenario,
                s.source,
                line.map_or("—".to_string(), |k| format!("{k:.3}")),
                m.run.peak_path_curvature_per_m,
                s.implied_peak_curvature_per_m,
                s.over_line_curvature
                    .map_or("—".to_string(), |k| format!("{k:.2}")),
                m.run.peak_yaw_rate_deg_s,
                seed_yaw.map_or("—".to_string(), |y| format!("{y:.3}"))
            );
        }
    }
    let _ = writeln!(
        r,
        "\nThe seed's simulation implies 1.85 deg/s / 0.278 m/s = 0.116 1/m and 3.8 / 0.556 = 0.119 1/m; its road test 4.1 / 0.247 = 0.29 and 7.5 / 0.519 = 0.25 1/m (TARGETS.md). The two differ by a factor of about 2.3 at both speeds while the reading gives them one course: the seed's two runs did not drive one line, and neither drove the reading's line at its centre.\n"
    );
    let _ = writeln!(
        r,
        "## What tests the vehicle: wheel 1l at the driven curvature\n"
    );
    let _ = writeln!(
        r,
        "| scenario | against | driven curvature (1/m) | seed δ1l (deg) | secv δ1l there (deg) | Ackermann (deg) | with the tandem's scrub (deg) | secv's gain at its peaks (1/m) | Ackermann gain (1/m) |\n| --- | --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    for m in all {
        if let Some(k) = &m.kinematic {
            for s in &k.seed {
                let _ = writeln!(
                    r,
                    "| {} | {} | {:.3} | {} | {} | {:.2} | {:.2} | {:.3} | {:.3} |",
                    m.scenario,
                    s.source,
                    s.implied_peak_curvature_per_m,
                    s.wheel_angle_1l_deg
                        .map_or("—".to_string(), |a| format!("{a:.2}")),
                    s.secv_wheel_angle_1l_deg
                        .map_or("—".to_string(), |a| format!("{a:.2}")),
                    s.ackermann_wheel_angle_1l_deg,
                    s.scrub_wheel_angle_1l_deg,
                    k.peak_curvature_per_tan_steer_1l,
                    k.ackermann_curvature_per_tan_steer_1l
                );
            }
        }
    }
    let tighter: Vec<String> = all
        .iter()
        .flat_map(|m| m.kinematic.iter().flat_map(|k| &k.seed))
        .filter_map(|s| {
            let a = s.wheel_angle_1l_deg?;
            (a < s.ackermann_wheel_angle_1l_deg).then(|| {
                format!(
                    "the {}'s {a:.2}° at {:.3} 1/m (Ackermann {:.2}°)",
                    s.source, s.implied_peak_curvature_per_m, s.ackermann_wheel_angle_1l_deg
                )
            })
        })
        .collect();
    let _ = writeln!(
        r,
        "\nA wheel angle below the Ackermann angle turned tighter than rolling wheels allow{}. A wheel angle above the scrub's asked for more slip than secv's tires need for that curvature.\n",
        if tighter.is_empty() {
            String::new()
        } else {
            let mut list = tighter;
            list.dedup();
            format!(
                ": here {}, which fits the seed's fault in the top control arm (the wheel ran at more angle than was measured)",
                list.join("; ")
            )
        }
    );
    let _ = writeln!(r, "## The peaks, labelled for what they test\n");
    let _ = writeln!(
        r,
        "Each value against the data set its scenario is compared with. With the course read as above, the peak yaw rate and wheel angle follow from the line: the ratio is a check of the reading of the course and the driver, not of the vehicle (each report's sensitivity table, with `--sensitivity`, shows which parameters move each figure).\n"
    );
    let _ = writeln!(
        r,
        "| scenario | vehicle | against | signal | seed | secv | ratio |\n| --- | --- | --- | --- | --- | --- | --- |"
    );
    for m in all {
        for c in &m.seed {
            let _ = writeln!(
                r,
                "| {} | {} | {} | {} | {:.3} {} | {:.3} {} | {:.2} |",
                m.scenario, m.vehicle, c.source, c.signal, c.seed, c.unit, c.secv, c.unit, c.ratio
            );
        }
    }
    r
}

/// Every `k`-th sample as plot points (a plot of 90 000 points per line is no clearer).
#[cfg(feature = "plots")]
fn pts(t: &[f64], v: &[f64], scale: f64) -> Vec<(f64, f64)> {
    let k = (t.len() / 4000).max(1);
    t.iter()
        .zip(v)
        .step_by(k)
        .map(|(a, b)| (*a, b * scale))
        .collect()
}

#[cfg(feature = "plots")]
fn plots(
    out: &Path,
    trace: &Trace,
    sim: &Sim,
    log: Option<&MeasuredLog>,
    shift_s: f64,
) -> anyhow::Result<()> {
    let deg = 180.0 / std::f64::consts::PI;
    let measured = |v: &[f64], scale: f64| -> Option<Series<'static>> {
        log.map(|l| Series {
            label: "measured (aligned)",
            points: l
                .t_s
                .iter()
                .zip(v)
                .map(|(t, x)| (t - shift_s, x * scale))
                .collect(),
            color: PALETTE[3],
            dots: true,
        })
    };
    let mut speed = vec![Series {
        label: "secv",
        points: pts(&trace.t_s, &trace.vx_mps, 3.6),
        color: PALETTE[0],
        dots: false,
    }];
    speed.extend(measured(log.map_or(&[][..], |l| &l.speed_mps), 3.6));
    line_chart(
        &out.join("speed.png"),
        "Longitudinal speed",
        "time (s)",
        "speed (km/h)",
        &speed,
    )?;
    let mut yaw = vec![Series {
        label: "secv",
        points: pts(&trace.t_s, &trace.yaw_rate_radps, deg),
        color: PALETTE[0],
        dots: false,
    }];
    yaw.extend(measured(log.map_or(&[][..], |l| &l.yaw_rate_radps), deg));
    line_chart(
        &out.join("yaw_rate.png"),
        "Yaw rate",
        "time (s)",
        "yaw rate (deg/s)",
        &yaw,
    )?;
    let wheels: Vec<Series> = (0..WHEELS)
        .map(|w| Series {
            label: WHEEL_NAMES[w],
            points: pts(&trace.t_s, &trace.steer_rad[w], deg),
            color: PALETTE[w],
            dots: false,
        })
        .collect();
    line_chart(
        &out.join("wheel_angles.png"),
        "Wheel angles",
        "time (s)",
        "wheel angle (deg)",
        &wheels,
    )?;
    let path_pts: Vec<(f64, f64)> = trace
        .x_m
        .iter()
        .zip(&trace.y_m)
        .step_by(10)
        .map(|(x, y)| (*x, *y))
        .collect();
    let mut paths = Vec::new();
    if let Some(c) = sim.course() {
        paths.push(Series {
            label: "reference path",
            points: c.path.points().iter().map(|p| (p[0], p[1])).collect(),
            color: PALETTE[7],
            dots: false,
        });
    }
    paths.push(Series {
        label: "mass centre",
        points: path_pts,
        color: PALETTE[0],
        dots: false,
    });
    let cones = sim.course().map(|c| c.cones.clone()).unwrap_or_default();
    let struck: Vec<usize> = sim.cone_strikes().map(|s| s.cone).collect();
    path_chart(
        &out.join("path.png"),
        "Path seen from above (cones: orange, struck: red)",
        &paths,
        &cones,
        &struck,
    )
}

fn report(scenario: &ScenarioFile, m: &ValidationMetrics, sim: &Sim) -> String {
    let mut r = String::new();
    let run = &m.run;
    let _ = writeln!(r, "# Validation: {}\n", scenario.path.display());
    if scenario.seed.is_some() {
        let _ = writeln!(r, "{COURSE_READING}");
    }
    let _ = writeln!(
        r,
        "Vehicle: {}. Road mu {}. Steering mode {:?}. Simulated {:.1} s at 1 kHz.\n",
        m.vehicle, scenario.road.mu, scenario.steering.mode, run.duration_s
    );
    let _ = writeln!(r, "## The run\n");
    let _ = writeln!(r, "| signal | value |\n| --- | --- |");
    let _ = writeln!(
        r,
        "| mean longitudinal speed over the course | {:.3} km/h |",
        run.mean_speed_kmh
    );
    let _ = writeln!(
        r,
        "| peak yaw rate | {:.3} deg/s |",
        run.peak_yaw_rate_deg_s
    );
    let _ = writeln!(
        r,
        "| peak wheel angle, axle 1 left | {:.3} deg |",
        run.peak_wheel_angle_1l_deg
    );
    let _ = writeln!(
        r,
        "| peak side-slip angle | {:.3} deg |",
        run.peak_side_slip_deg
    );
    let _ = writeln!(
        r,
        "| peak lateral acceleration | {:.4} m/s² |",
        run.peak_lateral_accel_mps2
    );
    let _ = writeln!(
        r,
        "| peak path curvature driven (yaw rate / speed) | {:.4} 1/m |",
        run.peak_path_curvature_per_m
    );
    if let Some(k) = run.course_peak_curvature_per_m {
        let _ = writeln!(
            r,
            "| peak curvature of the driver's line through the course | {k:.4} 1/m |"
        );
    }
    let _ = writeln!(
        r,
        "| cones struck | {} of {} |",
        run.cones_struck,
        sim.course().map_or(0, |c| c.cones.len())
    );
    for (cone, t) in &run.cone_strikes {
        let _ = writeln!(r, "| cone {cone} struck | at {t:.3} s |");
    }
    let _ = writeln!(
        r,
        "\nPlots: `speed.png`, `wheel_angles.png`, `yaw_rate.png`, `path.png`.\n"
    );
    if let Some(c) = sim.course() {
        let _ = writeln!(
            r,
            "Lanes of the course (start, end, centre line, width between cone centres):\n"
        );
        let _ = writeln!(
            r,
            "| lane | x0 (m) | x1 (m) | y (m) | width (m) |\n| --- | --- | --- | --- | --- |"
        );
        for (i, l) in c.lanes.iter().enumerate() {
            let _ = writeln!(
                r,
                "| {} | {:.3} | {:.3} | {:.3} | {:.3} |",
                i + 1,
                l.x0_m,
                l.x1_m,
                l.y_m,
                l.width_m
            );
        }
        let _ = writeln!(r);
    }
    if let Some(k) = &m.kinematic {
        kinematic_section(&mut r, k, &m.run);
    }
    if let Some(s) = &m.sensitivity {
        sensitivity_section(&mut r, s);
    }
    if let Some(g) = &m.ground {
        ground_section(&mut r, g, scenario);
    }
    if let Some(s) = &m.sensor_loop {
        crate::sensor_loop::section(&mut r, s);
    }
    if !m.drive_limits.is_empty() {
        drive_section(
            &mut r,
            &m.drive_limits,
            scenario.road.mu,
            sim.vehicle()
                .params()
                .steering
                .max_wheel_angle_rad
                .to_degrees(),
        );
    }
    if !m.seed.is_empty() {
        let _ = writeln!(r, "## Against the seed\n");
        let _ = writeln!(
            r,
            "At these speeds a peak is speed × the curvature of the line driven: the table tests the reading of the course and the driver's line as much as the vehicle (the kinematic gain above is what tests the vehicle).\n"
        );
        if let Some(s) = &scenario.seed {
            let _ = writeln!(r, "Source: {}.\n", s.source);
        }
        let _ = writeln!(
            r,
            "| signal | seed | unit | seed value | secv | ratio | within 1.5x |\n| --- | --- | --- | --- | --- | --- | --- |"
        );
        for c in &m.seed {
            let _ = writeln!(
                r,
                "| {} | {} | {} | {:.3} | {:.3} | {:.2} | {} |",
                c.signal,
                c.source,
                c.unit,
                c.seed,
                c.secv,
                c.ratio,
                if c.within_factor_1_5 { "yes" } else { "**no**" }
            );
        }
        let _ = writeln!(r);
        let _ = writeln!(
            r,
            "{}",
            seed_discussion(m, scenario, sim.vehicle().params())
        );
    }
    if let Some(c) = &m.measured {
        let _ = writeln!(r, "## Against the measured log `{}`\n", c.file);
        let _ = writeln!(
            r,
            "{} rows. The log's events come {:.3} s after the run's (normalised cross-correlation of yaw rate {:.3}); the figures below compare the two after removing that shift, on a 10 ms grid over their overlap.\n",
            c.rows, c.shift_s, c.correlation
        );
        let _ = writeln!(
            r,
            "| signal | unit | RMSE | peak (run) | peak (log) | peak error | mean (run) | mean (log) |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
        );
        for s in &c.signals {
            let _ = writeln!(
                r,
                "| {} | {} | {:.4} | {:.4} | {:.4} | {:+.4} | {:.4} | {:.4} |",
                s.signal,
                s.unit,
                s.rmse,
                s.peak_run,
                s.peak_measured,
                s.peak_error,
                s.mean_run,
                s.mean_measured
            );
        }
        let _ = writeln!(r);
    }
    if !m.modes.is_empty() {
        let _ = writeln!(r, "## The same manoeuvre in each steering mode\n");
        let _ = writeln!(
            r,
            "| mode | completed | cones struck | peak yaw rate (deg/s) | peak side slip (deg) | peak yaw (deg) | peak wheel angle (deg) |\n| --- | --- | --- | --- | --- | --- | --- |"
        );
        for md in &m.modes {
            let _ = writeln!(
                r,
                "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} |",
                md.mode,
                md.completed,
                md.cones_struck,
                md.peak_yaw_rate_deg_s,
                md.peak_side_slip_deg,
                md.peak_yaw_deg,
                md.peak_wheel_angle_deg
            );
        }
        let _ = writeln!(
            r,
            "\nCrab steering turns every wheel to the same angle: the body translates without yawing, so it changes lanes with a yaw rate near zero and a side-slip angle equal to the wheel angle. The other modes yaw about the turn centre of their layout (see `server/model/src/steering.rs`).\n"
        );
        // Crab steering's direction of travel is its wheels' angle, so it can follow a path no
        // steeper than the actuators' limit.
        if let Some(c) = sim.course() {
            let steepest = c.path.steepest_heading_rad();
            let limit = sim.vehicle().params().steering.max_wheel_angle_rad;
            let crab = crate::sim::course::DriverLine::new(
                scenario.driver.lane_use,
                SteeringMode::Crab,
                sim.vehicle().params(),
            );
            let crab_course = crate::sim::course::of_double_lane_change(
                &scenario.maneuver,
                sim.vehicle().params().body_size_m[1],
                crab,
            );
            let _ = writeln!(
                r,
                "This scenario's line is at its steepest {:.1}° off the straight. Crab steering travels at its wheels' angle, which the actuators limit to {:.1}°, so its driver takes the line that uses the least more of the lanes' slack that keeps its heading within {:.1}° (the rest is the path follower's room to correct).",
                steepest.to_degrees(),
                limit.to_degrees(),
                crab.max_heading_rad.unwrap_or(limit).to_degrees(),
            );
            if let Some(cc) = crab_course {
                let crab_steepest = cc.path.steepest_heading_rad();
                let _ = writeln!(
                    r,
                    "Here it uses {:.2} of the slack (the scenario asks for {:.2}) and runs at most {:.1}° off the straight{}.\n",
                    cc.lane_use,
                    scenario.driver.lane_use,
                    crab_steepest.to_degrees(),
                    if crab_steepest > crab.max_heading_rad.unwrap_or(limit) + 1e-3 {
                        ": even the whole slack leaves the line steeper than the actuators allow, and the run cuts across the lanes where it is"
                    } else {
                        ""
                    }
                );
            }
        }
    }
    r
}

/// Why the run and the seed differ where they do, from the run's own figures.
fn seed_discussion(m: &ValidationMetrics, scenario: &ScenarioFile, params: &Params) -> String {
    let mut r = String::new();
    let off: Vec<&SeedComparison> = m.seed.iter().filter(|c| !c.within_factor_1_5).collect();
    let run = &m.run;
    let v = run.mean_speed_kmh / 3.6;
    let _ = writeln!(
        r,
        "At these speeds the SECV is in its kinematic regime: lateral acceleration peaks at {:.3} m/s² ({:.4} g), the tires barely slip, and the yaw rate is the speed times the curvature of the path driven. The run's peak path curvature is {:.3} 1/m at {:.3} m/s.",
        run.peak_lateral_accel_mps2,
        run.peak_lateral_accel_mps2 / 9.81,
        run.peak_path_curvature_per_m,
        v
    );
    if let Some(k) = run.course_peak_curvature_per_m {
        let _ = writeln!(
            r,
            "The driver's line through the course, as the scenario lays it out, peaks at {k:.3} 1/m; the driver, who previews it, drove {:.2} of it.",
            run.peak_path_curvature_per_m / k
        );
    }
    // Both readings of the course's displacement, side by side.
    if let Maneuver::DoubleLaneChange {
        standard,
        length_m,
        offset_m: Some(offset),
        offset_is,
        run_up_m,
        ..
    } = &scenario.maneuver
    {
        let width = params.body_size_m[1];
        let line = crate::sim::course::DriverLine::new(
            scenario.driver.lane_use,
            scenario.steering.mode,
            params,
        );
        let peak = |reading, lane_use| {
            crate::sim::course::double_lane_change(
                *standard,
                *length_m,
                Some(*offset),
                reading,
                *run_up_m,
                width,
                crate::sim::course::DriverLine { lane_use, ..line },
            )
            .path
            .peak_curvature_per_m(COURSE_CHORD_M)
        };
        let mut uses = vec![0.0, scenario.driver.lane_use, 1.0];
        uses.dedup();
        let _ = writeln!(
            r,
            "The {offset} m displacement's two readings, and the peak curvature (1/m) of the driver's line through each, by the share of each lane's slack it uses (`driver.lane_use`; this scenario's is {:.2}, and it reads the displacement as {}):\n",
            scenario.driver.lane_use,
            match offset_is {
                OffsetReading::CentreLine => "the centre-line shift",
                OffsetReading::ConeSpan => "the cone span",
            }
        );
        let head: Vec<String> = uses.iter().map(|u| format!("lane use {u:.2}")).collect();
        let _ = writeln!(
            r,
            "| reading | {} |\n| --- |{}",
            head.join(" | "),
            " --- |".repeat(uses.len())
        );
        for (name, reading) in [
            ("shift of the centre lines", OffsetReading::CentreLine),
            ("span across the outer cone rows", OffsetReading::ConeSpan),
        ] {
            let cells: Vec<String> = uses
                .iter()
                .map(|&u| format!("{:.3}", peak(reading, u)))
                .collect();
            let _ = writeln!(r, "| {name} | {} |", cells.join(" | "));
        }
        let _ = writeln!(r);
    }
    // What each seed data set's peak yaw rate over its speed says about the path it drove.
    if let Some(s) = scenario.seed.as_ref() {
        for (source, yaw, speed) in [
            (
                "simulation",
                s.sim_peak_yaw_rate_deg_s,
                s.sim_mean_speed_kmh,
            ),
            (
                "experiment",
                s.exp_peak_yaw_rate_deg_s,
                s.exp_mean_speed_kmh,
            ),
        ] {
            if let (Some(yaw), Some(speed)) = (yaw, speed) {
                let k = yaw.to_radians() / (speed / 3.6);
                let _ = writeln!(
                    r,
                    "The seed's {source} ({yaw} deg/s at {speed} km/h) implies a peak path curvature of {k:.3} 1/m: {:.2} times the curvature this run drove.",
                    k / run.peak_path_curvature_per_m.max(1e-9)
                );
            }
        }
    }
    if off.is_empty() {
        let _ = writeln!(
            r,
            "\nEvery compared value lies within a factor of 1.5 of the seed's."
        );
        return r;
    }
    let _ = writeln!(
        r,
        "\n{} value(s) lie outside a factor of 1.5 of the seed's; the model was not tuned to close the gap. Why they differ:\n",
        off.len()
    );
    if let (Maneuver::DoubleLaneChange { .. }, Some(k)) =
        (&scenario.maneuver, run.course_peak_curvature_per_m)
    {
        let _ = writeln!(
            r,
            "- **The course.** A vehicle on one path has one curvature at any low speed. The driver's line through this course peaks at {k:.3} 1/m; where the seed's figures imply a different curvature above, the seed drove a different line, and yaw rate and wheel angle scale with the curvature, not with the vehicle. `dlc-*kmh.toml` and `dlc-*kmh-trucksim.toml` lay out the one course of the reading at the top of this report and are compared with the road test and with TruckSim respectively."
        );
    }
    let _ = writeln!(
        r,
        "- **The seed's yaw rate units.** The seed reports its 1 km/h peak yaw rate as 1.85 \"rad/s\"; at 0.28 m/s that would be a 15 cm turn radius. secv reads it as deg/s, as TARGETS.md does."
    );
    let [len, wid, _] = params.body_size_m;
    let k_yaw = (params.inertia_kgm2[2] / params.total_kg).sqrt();
    // A uniform box of the body's plan has k = sqrt((L² + W²) / 12); no mass distribution inside
    // the outline can exceed the half-diagonal.
    let k_box = ((len * len + wid * wid) / 12.0).sqrt();
    let k_max = 0.5 * (len * len + wid * wid).sqrt();
    if k_yaw > k_max {
        let _ = writeln!(
            r,
            "- **The yaw inertia.** This vehicle file's yaw inertia ({:.2} kg·m²) puts the radius of gyration at {k_yaw:.2} m, more than the {k_max:.2} m half-diagonal of a {len:.2} × {wid:.2} m body (a uniform box gives {k_box:.2} m); `secv-server params check` flags it. Such an inertia makes the yaw lag the steering: the faster the run, the more the driver overshoots the path, so the yaw rate no longer scales with speed as in the kinematic regime. `scenarios/vehicles/secv-corrected.toml` has physically consistent inertias; the validation tests run both.",
            params.inertia_kgm2[2]
        );
    }
    let _ = writeln!(
        r,
        "- **Steering for an eight-wheeler.** With axles 3-4 unsteered the tandem scrubs in a turn, and the vehicle needs more wheel angle than the geometric Ackermann angle for the same radius (the slow-circle test measures it): this raises secv's wheel angles relative to a kinematic model, not its yaw rate."
    );
    r
}
