//! The seed's double lane change end to end: the run, the comparison with the seed, the
//! comparison with a measured log, the steering modes.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use std::path::{Path, PathBuf};

use common::scenarios_dir;
use secv_schemas::measured::MeasuredLog;
use secv_schemas::report::ValidationMetrics;
use secv_schemas::scenario::ScenarioFile;
use secv_server::sim::params_of;
use secv_server::validate::{compare_measured, run_traced, validate};

fn out_dir(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("validation")
        .join(name)
}

/// Validates a scenario into a directory of its own for this caller (tests run in parallel, and
/// two writing one report directory would read each other's half-written files).
fn validate_file(file: &str, measured: Option<(&Path, MeasuredLog)>) -> ValidationMetrics {
    let s = ScenarioFile::load(&scenarios_dir().join(file)).unwrap();
    let p = params_of(&s.load_vehicle().unwrap()).unwrap();
    let tag = if measured.is_some() {
        "measured"
    } else {
        "seed"
    };
    let out = out_dir(&format!("{tag}-{file}"));
    let m = validate(&s, p, measured, &out).unwrap();
    for f in [
        "report.md",
        "metrics.json",
        "speed.png",
        "wheel_angles.png",
        "yaw_rate.png",
        "path.png",
    ] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{file}: {f} missing or empty");
    }
    let back: ValidationMetrics =
        serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(back, m, "metrics.json does not hold what was measured");
    m
}

/// Where a run's figure is outside a factor of 1.5 of the seed data set it is compared with,
/// the numbers must say why: the run is kinematic (the tires barely slip), its vehicle drives
/// the curvature of its course's path, and the seed's yaw rate over its speed implies a path
/// whose curvature differs from that course's by the same ratio as the yaw rates. A vehicle
/// model that lagged, overshot or slid would fail the second; a discrepancy that the course
/// does not explain would fail the third.
fn check_against_seed(file: &str, m: &ValidationMetrics) {
    let s = ScenarioFile::load(&scenarios_dir().join(file)).unwrap();
    let course = m.run.course_peak_curvature_per_m.unwrap();
    let seed = s.seed.as_ref().unwrap();
    for c in &m.seed {
        let (yaw, speed) = match c.source.as_str() {
            "simulation" => (seed.sim_peak_yaw_rate_deg_s, seed.sim_mean_speed_kmh),
            _ => (seed.exp_peak_yaw_rate_deg_s, seed.exp_mean_speed_kmh),
        };
        let implied = yaw.unwrap().to_radians() / (speed.unwrap() / 3.6);
        eprintln!(
            "{file}: {} {}: {:.3} against {:.3} ({:.2}x); course {course:.3} 1/m, driven {:.3}, \
             the seed's implied {implied:.3}",
            c.source, c.signal, c.secv, c.seed, c.ratio, m.run.peak_path_curvature_per_m
        );
        if c.within_factor_1_5 {
            continue;
        }
        assert!(
            c.signal == "peak yaw rate",
            "{file}: {} {} off by {:.2}x",
            c.source,
            c.signal,
            c.ratio
        );
        assert!(
            m.run.peak_lateral_accel_mps2 < 0.05 * 9.81,
            "{file}: lateral acceleration peaks at {:.3} m/s²: not kinematic",
            m.run.peak_lateral_accel_mps2
        );
        let follows = m.run.peak_path_curvature_per_m / course;
        assert!(
            (follows - 1.0).abs() < 0.25,
            "{file}: the vehicle drove a peak curvature {:.3} 1/m on a path of {course:.3} 1/m",
            m.run.peak_path_curvature_per_m
        );
        let explained = c.ratio / (course / implied);
        assert!(
            (explained - 1.0).abs() < 0.25,
            "{file}: the yaw rate is {:.2}x the seed's, the course's curvature {:.2}x the seed's \
             implied: the course does not explain the gap",
            c.ratio,
            course / implied
        );
    }
}

/// A shipped scenario with the seed's vehicle file as published instead of the corrected one.
fn as_published(file: &str) -> ValidationMetrics {
    let mut s = ScenarioFile::load(&scenarios_dir().join(file)).unwrap();
    s.vehicle = PathBuf::from("vehicles/secv.toml");
    let p = params_of(&s.load_vehicle().unwrap()).unwrap();
    validate(&s, p, None, &out_dir(&format!("published-{file}"))).unwrap()
}

/// The seed's double lane changes: the road test's course against the experiment, the
/// TruckSim course against the seed's simulation, every steering mode through the road test's
/// course clean, and the published vehicle file beside the corrected one.
#[test]
fn the_seeds_double_lane_changes_run_clean_and_stay_kinematic() {
    let road = [("dlc-1kmh.toml", 1.0), ("dlc-2kmh.toml", 2.0)];
    let trucksim = [
        ("dlc-1kmh-trucksim.toml", 1.0),
        ("dlc-2kmh-trucksim.toml", 2.0),
    ];
    let mut by_file = Vec::new();
    for (file, target) in road.iter().chain(&trucksim) {
        let m = validate_file(file, None);
        assert_eq!(
            m.run.cones_struck, 0,
            "{file}: cones struck at {:?}",
            m.run.cone_strikes
        );
        let err = (m.run.mean_speed_kmh - target).abs() / target;
        assert!(
            err < 0.01,
            "{file}: mean speed {:.4} km/h against {target}",
            m.run.mean_speed_kmh
        );
        check_against_seed(file, &m);
        by_file.push(m);
    }
    // The road test's course is compared with the experiment, the TruckSim course with the
    // simulation, and the road-test scenarios are within 1.5x of every figure.
    for (m, source) in by_file
        .iter()
        .zip(["experiment", "experiment", "simulation", "simulation"])
    {
        assert!(!m.seed.is_empty() && m.seed.iter().all(|c| c.source == source));
    }
    for m in &by_file[..2] {
        for c in &m.seed {
            assert!(
                c.within_factor_1_5,
                "{}: {} {:.3} against the experiment's {:.3}",
                m.scenario, c.signal, c.secv, c.seed
            );
        }
    }
    // The same path at twice the speed: twice the yaw rate.
    for pair in [&by_file[0..2], &by_file[2..4]] {
        let ratio = pair[1].run.peak_yaw_rate_deg_s / pair[0].run.peak_yaw_rate_deg_s;
        assert!(
            (ratio - 2.0).abs() < 0.2,
            "{}: 2 km/h peak yaw rate is {ratio:.3} times the 1 km/h peak",
            pair[0].scenario
        );
    }
    // The published vehicle file: its yaw inertia (a radius of gyration beyond the body's
    // half-diagonal) lags the yaw at 2 km/h; where the speed ratio is off, that is the file's.
    let (p1, p2) = (as_published("dlc-1kmh.toml"), as_published("dlc-2kmh.toml"));
    let seed_ratio = p2.run.peak_yaw_rate_deg_s / p1.run.peak_yaw_rate_deg_s;
    eprintln!(
        "published vehicle: peak yaw rate {:.3} / {:.3} deg/s (corrected {:.3} / {:.3}), cones {} / {}",
        p1.run.peak_yaw_rate_deg_s,
        p2.run.peak_yaw_rate_deg_s,
        by_file[0].run.peak_yaw_rate_deg_s,
        by_file[1].run.peak_yaw_rate_deg_s,
        p1.run.cones_struck,
        p2.run.cones_struck
    );
    if (seed_ratio - 2.0).abs() >= 0.2 {
        let p = common::params("secv.toml");
        let [len, wid, _] = p.body_size_m;
        let k_yaw = (p.inertia_kgm2[2] / p.total_kg).sqrt();
        assert!(
            k_yaw > 0.5 * len.hypot(wid),
            "seed vehicle ratio {seed_ratio:.3} with a plausible yaw inertia (k {k_yaw:.3} m)"
        );
    }
    // Every steering mode was driven through the road test's course, clean.
    let m1 = &by_file[0];
    assert_eq!(m1.modes.len(), 5);
    for md in &m1.modes {
        assert!(md.completed, "{} did not finish the course", md.mode);
        assert_eq!(md.cones_struck, 0, "{} struck cones", md.mode);
    }
    let crab = m1.modes.iter().find(|md| md.mode == "crab").unwrap();
    let conventional = m1
        .modes
        .iter()
        .find(|md| md.mode == "front-two-axle")
        .unwrap();
    assert!(
        crab.peak_yaw_deg < 0.1 * conventional.peak_yaw_deg,
        "crab steering yawed {} deg",
        crab.peak_yaw_deg
    );
}

/// A small deterministic noise source (xorshift64* and Box-Muller) for synthetic logs.
struct Noise(u64);
impl Noise {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

#[test]
fn a_measured_log_made_from_a_run_gives_back_its_shift_and_noise() {
    let s = ScenarioFile::load(&scenarios_dir().join("dlc-2kmh.toml")).unwrap();
    let (trace, _) = run_traced(&s, params_of(&s.load_vehicle().unwrap()).unwrap());
    let shift = 0.73;
    let sigma_yaw = 0.2_f64.to_radians();
    let mut noise = Noise(0x5ec5_eed5);
    // A GPS-rate log: every 100th tick (10 Hz), shifted later by `shift`, with noise.
    let mut text = String::from("t_s,speed_kmh,yaw_rate_degps,steer_1l_deg\n");
    for i in (0..trace.t_s.len()).step_by(100) {
        text.push_str(&format!(
            "{},{},{},{}\n",
            trace.t_s[i] + shift,
            trace.vx_mps[i] * 3.6 + 0.05 * noise.gauss(),
            (trace.yaw_rate_radps[i] + sigma_yaw * noise.gauss()).to_degrees(),
            trace.steer_rad[0][i].to_degrees()
        ));
    }
    let path = out_dir("measured").join("log.csv");
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, &text).unwrap();
    let log = MeasuredLog::load(&path).unwrap();
    let c = compare_measured(&trace, &log, "log.csv");
    assert!(
        (c.shift_s - shift).abs() < 0.03,
        "found a shift of {:.3} s, applied {shift} s",
        c.shift_s
    );
    let yaw = c.signals.iter().find(|s| s.signal == "yaw rate").unwrap();
    let sigma_deg = sigma_yaw.to_degrees();
    assert!(
        yaw.rmse > 0.7 * sigma_deg && yaw.rmse < 1.4 * sigma_deg,
        "yaw-rate RMSE {:.4} deg/s against noise {sigma_deg:.4}",
        yaw.rmse
    );
    let speed = c.signals.iter().find(|s| s.signal == "speed").unwrap();
    assert!(
        speed.rmse < 0.1,
        "speed RMSE {} km/h against noise 0.05",
        speed.rmse
    );
    let wheel = c
        .signals
        .iter()
        .find(|s| s.signal == "wheel angle 1l")
        .unwrap();
    assert!(
        wheel.rmse < 0.2,
        "noise-free wheel angle RMSE {} deg",
        wheel.rmse
    );
    // And through the report path.
    let m = validate_file("dlc-2kmh.toml", Some((&path, log)));
    let back = m.measured.unwrap();
    assert_eq!(back.rows, trace.t_s.len().div_ceil(100));
    assert!((back.shift_s - shift).abs() < 0.03);
}

/// What the DLC at 1–2 km/h can test, whatever line the driver took: the kinematic steering
/// gain, curvature per tan(wheel angle 1l).
///
/// - In a steady turn at 1 km/h (the 3 m circle: 0.003 g) it is below the steering geometry's
///   Ackermann gain by what the two unsteered axles' scrub takes (the linear moment balance of
///   `KinematicMetrics::scrub_curvature_per_tan_steer_1l`): the lateral acceleration's own share
///   of the wheel angle (an understeer gradient of a few deg/g) is below 0.1 % of the 10° the
///   circle takes. (A first bound of 2 % about the Ackermann gain itself, set before the run,
///   failed at 1.586 against 1.775: it had left the tandem's scrub out.)
/// - The seed's data sets read the same way give the figures their published peaks imply
///   (TARGETS.md: the simulation's 0.116 1/m over tan 4.75°, the experiment's 0.29 over
///   tan 7.70°), computed from the scenario files' `[seed]` values.
///
/// The DLC's own figures (least squares, and at the peaks) are printed and reported, not bounded:
/// in a lane change the curvature lags the wheel angle, which lowers both by an amount of the
/// vehicle's transient response.
#[test]
fn the_kinematic_steering_gain_is_the_geometrys_and_the_seeds_is_read_alike() {
    let circle = ScenarioFile::load(&scenarios_dir().join("circle-3m-1kmh.toml")).unwrap();
    let p = params_of(&circle.load_vehicle().unwrap()).unwrap();
    let (trace, sim) = secv_server::validate::run_traced(&circle, p);
    let run = secv_server::validate::run_metrics(&trace, &sim);
    let k = secv_server::validate::kinematic_metrics(
        &trace,
        &sim,
        &run,
        circle.steering.mode,
        circle.road.mu,
        None,
    )
    .unwrap();
    let lsq = k.curvature_per_tan_steer[0].unwrap();
    let (ack, scrub) = (
        k.ackermann_curvature_per_tan_steer_1l,
        k.scrub_curvature_per_tan_steer_1l,
    );
    eprintln!(
        "circle-3m-1kmh: curvature per tan δ1l {lsq:.4} (least squares), {:.4} (peaks), Ackermann {ack:.4}, less the tandem's scrub {scrub:.4}, peak lateral acceleration {:.4} g",
        k.peak_curvature_per_tan_steer_1l,
        run.peak_lateral_accel_mps2 / 9.80665
    );
    // Two unsteered axles scrub: the gain is below the geometry's, by what the linear moment
    // balance predicts (3 %: the aligning moments and the tires' curvature it leaves out).
    assert!(lsq < ack, "{lsq:.4} against the geometry's {ack:.4}");
    assert!(
        (lsq / scrub - 1.0).abs() < 0.03,
        "{lsq:.4} against {scrub:.4}"
    );
    // The rear axles do not steer in this mode.
    assert!(k.curvature_per_tan_steer[4..].iter().all(Option::is_none));
    for file in [
        "dlc-1kmh.toml",
        "dlc-2kmh.toml",
        "dlc-1kmh-trucksim.toml",
        "dlc-2kmh-trucksim.toml",
    ] {
        let s = ScenarioFile::load(&scenarios_dir().join(file)).unwrap();
        let p = params_of(&s.load_vehicle().unwrap()).unwrap();
        let m = validate(&s, p, None, &out_dir(&format!("kinematic-{file}"))).unwrap();
        let k = m.kinematic.as_ref().expect("no kinematic figures");
        eprintln!(
            "{file}: curvature per tan δ1l {:.3} (least squares), {:.3} (peaks), Ackermann {:.3}; seed {:?}",
            k.curvature_per_tan_steer[0].unwrap_or(f64::NAN),
            k.peak_curvature_per_tan_steer_1l,
            k.ackermann_curvature_per_tan_steer_1l,
            k.seed
        );
        let seed = s.seed.as_ref().unwrap();
        let published = [
            (
                "simulation",
                seed.sim_peak_yaw_rate_deg_s,
                seed.sim_mean_speed_kmh,
                seed.sim_peak_wheel_angle_1l_deg,
            ),
            (
                "experiment",
                seed.exp_peak_yaw_rate_deg_s,
                seed.exp_mean_speed_kmh,
                seed.exp_peak_wheel_angle_1l_deg,
            ),
        ];
        let expected: Vec<_> = published
            .iter()
            .filter_map(|(source, yaw, speed, angle)| {
                let implied = (*yaw)?.to_radians() / ((*speed)? / 3.6);
                Some((
                    *source,
                    implied,
                    angle.map(|a| implied / a.to_radians().tan()),
                ))
            })
            .collect();
        assert_eq!(k.seed.len(), expected.len(), "{file}");
        for (got, (source, implied, gain)) in k.seed.iter().zip(&expected) {
            assert_eq!(got.source, *source);
            assert!((got.implied_peak_curvature_per_m - implied).abs() < 1e-12);
            assert_eq!(got.curvature_per_tan_steer_1l.is_some(), gain.is_some());
            if let (Some(a), Some(b)) = (got.curvature_per_tan_steer_1l, gain) {
                assert!((a - b).abs() < 1e-12);
            }
        }
    }
}
