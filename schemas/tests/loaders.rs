//! The loaders refuse what cannot be right and say where: file, key, reason.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use secv_schemas::LoadError;
use secv_schemas::scenario::{Maneuver, ScenarioFile, SteeringMode};
use secv_schemas::tire_table::TireTable;
use secv_schemas::vehicle::VehicleFile;

fn scenarios() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

const GOOD: &str = r#"vehicle = "vehicles/secv.toml"
duration_s = 30.0
[road]
mu = 0.8
[maneuver]
kind = "constant-radius"
radius_m = 3.0
direction = "left"
[driver]
speed_kmh = 1.0
[steering]
mode = "front-two-axle"
"#;

/// Parses scenario text and expects a refusal naming `key` with a reason containing `reason`.
fn check_refused(text: &str, key: &str, reason: &str) {
    let path = scenarios().join("broken.toml");
    let err = ScenarioFile::parse(&path, text).expect_err("a broken scenario loaded");
    let shown = err.to_string();
    assert!(
        shown.starts_with(&path.display().to_string()),
        "error does not name the file: {shown}"
    );
    let p = err.problem().expect("a problem with a key");
    assert_eq!(p.key, key, "wrong key in: {shown}");
    assert!(
        p.reason.contains(reason),
        "reason {:?} lacks {reason:?}",
        p.reason
    );
    assert!(!shown.ends_with('.'), "trailing period: {shown}");
}

#[test]
fn the_contract_example_scenario_loads() {
    let s = ScenarioFile::parse(&scenarios().join("x.toml"), GOOD).unwrap();
    assert!(matches!(s.maneuver, Maneuver::ConstantRadius { radius_m, .. } if radius_m == 3.0));
    assert_eq!(s.steering.mode, SteeringMode::FrontTwoAxle);
    assert_eq!(s.vehicle_path(), scenarios().join("vehicles/secv.toml"));
    s.load_vehicle().unwrap();
}

#[test]
fn broken_scenarios_are_refused_with_file_key_and_reason() {
    check_refused(
        &GOOD.replace("mu = 0.8", "mu = 0.8\ngrip = 1"),
        "road.grip",
        "unknown field `grip`",
    );
    check_refused(
        &GOOD.replace("radius_m = 3.0\n", ""),
        "maneuver",
        "missing field `radius_m`",
    );
    check_refused(
        &GOOD.replace("radius_m = 3.0", "radius_m = 3.0\nspeed = 2"),
        "maneuver",
        "unknown field `speed`",
    );
    check_refused(
        &GOOD.replace("radius_m = 3.0", "radius_m = -3.0"),
        "maneuver.radius_m",
        "must lie within",
    );
    check_refused(
        &GOOD.replace("mu = 0.8", "mu = \"high\""),
        "road.mu",
        "invalid type",
    );
    check_refused(
        &GOOD.replace("speed_kmh = 1.0", "speed_kmh = 1.0\nthrottle = 0.5"),
        "driver.throttle",
        "not both",
    );
    check_refused(
        &GOOD.replace("speed_kmh = 1.0", ""),
        "driver.speed_kmh",
        "missing",
    );
    check_refused(
        &GOOD.replace("front-two-axle", "tank"),
        "steering.mode",
        "unknown variant `tank`",
    );
    check_refused(
        &GOOD.replace("constant-radius", "drift"),
        "maneuver.kind",
        "unknown variant `drift`",
    );
    check_refused("vehicle = [", "", "");
}

#[test]
fn a_missing_file_is_named() {
    let err = ScenarioFile::load(Path::new("/nonexistent/dlc.toml")).unwrap_err();
    assert!(matches!(err, LoadError::Io { .. }));
    assert!(
        err.to_string()
            .starts_with("/nonexistent/dlc.toml: cannot read")
    );
}

fn vehicle_text_with(from: &str, to: &str) -> Result<VehicleFile, LoadError> {
    let text = std::fs::read_to_string(scenarios().join("vehicles/secv.toml")).unwrap();
    assert!(
        text.contains(from),
        "fixture text {from:?} not in secv.toml"
    );
    let dir = std::env::temp_dir().join(format!("secv-schemas-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("v{}.toml", from.len() + to.len()));
    std::fs::write(&path, text.replace(from, to)).unwrap();
    let loaded = VehicleFile::load(&path);
    // Nothing is left in the machine's temporary folder once the case is read.
    std::fs::remove_file(&path).unwrap();
    let _ = std::fs::remove_dir(&dir);
    loaded
}

#[test]
fn vehicle_files_that_cannot_describe_a_vehicle_are_refused() {
    let cases = [
        ("sprung_kg = 29.94", "sprung_kg = -29.94", "mass.sprung_kg"),
        ("sprung_kg = 29.94", "", "mass"),
        ("total_kg = 36.9", "total_kg = 50.0", "mass.total_kg"),
        (
            "gear_ratio = 15.0",
            "gear_ratio = 0.0",
            "drivetrain.gear_ratio",
        ),
        (
            "track_mm = [525.0, 525.0, 525.0, 525.0]",
            "track_mm = [525.0, 525.0, 700.0, 525.0]",
            "axles.track_mm[2]",
        ),
        ("kind = \"magic-formula\"", "kind = \"table\"", "tire.table"),
    ];
    for (from, to, key) in cases {
        let err = vehicle_text_with(from, to).expect_err(to);
        assert_eq!(err.problem().unwrap().key, key, "{err}");
    }
}

#[test]
fn both_shipped_vehicles_load() {
    for f in ["secv.toml", "secv-corrected.toml"] {
        let v = VehicleFile::load(&scenarios().join("vehicles").join(f)).unwrap();
        assert_eq!(v.mass.total_kg, 36.9);
    }
}

#[test]
fn tire_tables_round_trip_and_bad_ones_name_the_line() {
    let path = Path::new("fx.csv");
    let text = "# a comment\nslip_ratio,20,45\n-0.5,-15,-30\n0,0,0\n0.5,15,30\n";
    let t = TireTable::parse(path, text, "slip_ratio").unwrap();
    assert_eq!(t.loads_n, vec![20.0, 45.0]);
    assert_eq!(
        TireTable::parse(path, &t.to_csv(), "slip_ratio").unwrap(),
        t
    );
    let bad = |text: &str, line: Option<usize>| {
        let e = TireTable::parse(path, text, "slip_ratio").unwrap_err();
        assert_eq!(e.problem().unwrap().line, line, "{e}");
    };
    bad(
        "slip_ratio,20,45\n-0.5,-15,-30\n0,0,NaN\n0.5,15,30\n",
        Some(3),
    );
    bad(
        "slip_ratio,20,45\n-0.5,-15,-30\n-0.6,0,0\n0.5,15,30\n",
        Some(3),
    );
    bad("slip_ratio,20,45\n-0.5,-15\n", Some(2));
    bad("slip_angle_deg,20\n", Some(1));
    bad("", None);
}

#[test]
fn bad_measured_logs_name_the_line() {
    use secv_schemas::measured::MeasuredLog;
    let path = Path::new("log.csv");
    let good = "t_s,speed_kmh,yaw_rate_degps,steer_1l_deg\n0.0,1.0,0.0,0.0\n0.1,1.0,0.5,1.0\n";
    let log = MeasuredLog::parse(path, good).unwrap();
    assert!((log.speed_mps[0] - 1.0 / 3.6).abs() < 1e-12);
    assert!(log.steer_rad[0].is_some() && log.steer_rad[1].is_none());
    let bad = |text: &str, line: Option<usize>, needle: &str| {
        let e = MeasuredLog::parse(path, text).unwrap_err();
        assert_eq!(e.problem().unwrap().line, line, "{e}");
        assert!(e.to_string().contains(needle), "{e} lacks {needle:?}");
    };
    bad("t_s,yaw_rate_degps\n0,0\n", Some(1), "missing speed column");
    bad(
        "t_s,speed_mps,yaw_rate_radps\n0,1,0\n0.1,1,0\n0.05,1,0\n",
        Some(4),
        "time goes backwards",
    );
    bad(
        "t_s,speed_mps,yaw_rate_radps\n0,1,0\n0.1,NaN,0\n",
        Some(3),
        "not a finite number",
    );
    bad(
        "t_s,speed_mps,yaw_rate_radps\n0,1,0\n0.1,,0\n",
        Some(3),
        "speed_mps",
    );
    bad("", None, "empty file");
    bad(
        "t_s,speed_mps,yaw_rate_radps\n",
        None,
        "at least two data rows",
    );
}
