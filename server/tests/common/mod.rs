//! Shared helpers of the physics tests: build a scenario from text, run it, collect signals.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use secv_schemas::scenario::ScenarioFile;
use secv_schemas::vehicle::{VehicleFile, WHEELS};
use secv_server::model::{Params, Vehicle};
use secv_server::sim::{Sim, StepConfig, params_of};

/// The `secv-server` program, as the user runs it.
pub fn bin() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_secv-server"))
}

/// The repository's `scenarios/` folder.
pub fn scenarios_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

/// A program of the project's Python environment (`.venv/`, made by ops/setup.sh).
pub fn venv_tool(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../.venv/bin")
        .join(name)
}

/// The seed vehicle, or the corrected one.
pub fn vehicle_file(name: &str) -> VehicleFile {
    VehicleFile::load(&scenarios_dir().join("vehicles").join(name)).unwrap()
}

/// The model parameters of a vehicle file in `scenarios/vehicles/`.
pub fn params(name: &str) -> Params {
    params_of(&vehicle_file(name)).unwrap()
}

/// A scenario given as TOML text, placed as if in `scenarios/`.
pub fn scenario(text: &str) -> ScenarioFile {
    ScenarioFile::parse(&scenarios_dir().join("test.toml"), text).unwrap()
}

/// One sample of the signals the tests look at.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub yaw_rad: f64,
    pub vx_mps: f64,
    pub vy_mps: f64,
    pub yaw_rate_radps: f64,
    pub steer_rad: [f64; WHEELS],
    pub fz_n: [f64; WHEELS],
    pub steering_wheel_rad: f64,
    /// Whether the driver had finished its course and was stopping.
    pub stopping: bool,
    /// The eight wheels' mean rolling speed, spin × unloaded radius, m/s.
    pub wheel_speed_mps: f64,
}

/// Runs a scenario for its duration and samples every tick.
pub fn run(s: &ScenarioFile) -> Vec<Sample> {
    let v = s.load_vehicle().unwrap();
    let mut sim = Sim::new(s, params_of(&v).unwrap(), StepConfig::SECV_1KHZ);
    let mut out = Vec::with_capacity(sim.duration_ticks() as usize);
    for _ in 0..sim.duration_ticks() {
        sim.step();
        out.push(sample(&sim));
    }
    out
}

fn sample(sim: &Sim) -> Sample {
    let st = sim.vehicle().state();
    let o = sim.vehicle().outputs();
    Sample {
        t_s: sim.time_s(),
        x_m: st.position_m.x,
        y_m: st.position_m.y,
        yaw_rad: st.attitude_rad.z,
        vx_mps: st.velocity_mps.x,
        vy_mps: st.velocity_mps.y,
        yaw_rate_radps: st.rate_radps.z,
        steer_rad: st.steer_rad,
        fz_n: o.fz_n,
        steering_wheel_rad: sim.last_command().steering_wheel_rad,
        stopping: sim.driver().finished(),
        wheel_speed_mps: st.spin_radps.iter().sum::<f64>() / WHEELS as f64
            * sim.vehicle().params().tire_radius_m,
    }
}

/// Mean of a signal over a time window.
pub fn mean(samples: &[Sample], from_s: f64, to_s: f64, f: impl Fn(&Sample) -> f64) -> f64 {
    let sel: Vec<f64> = samples
        .iter()
        .filter(|s| s.t_s >= from_s && s.t_s <= to_s)
        .map(f)
        .collect();
    assert!(!sel.is_empty(), "no samples in {from_s}..{to_s}");
    sel.iter().sum::<f64>() / sel.len() as f64
}

/// A settled vehicle of a file, on mu 0.8.
pub fn settled(name: &str) -> Vehicle {
    let c = StepConfig::SECV_1KHZ;
    Vehicle::settled(params(name), 0.8, c.substeps, c.dt_s(), c.settle_s)
}
