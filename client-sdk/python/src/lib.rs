//! `secv._secv`: the extension module behind the Python package `secv` (its Python half, in
//! `python/secv/`, wraps these in documented, typed classes and NumPy arrays).
//!
//! Everything here is the Rust crates' own code: the offline simulation is `secv-sim`'s
//! `Sim` stepped exactly as `secv-server run` steps it, and the network side is `secv-client`'s
//! `Vehicle`, so the wire format has one implementation. Every wait (a state, a reply, a batch of
//! simulation steps) releases the GIL.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use pyo3::exceptions::{PyRuntimeError, PyTimeoutError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use secv_client::control::{self, Controller};
use secv_schemas::SCHEMA_VERSION;
use secv_schemas::scenario::ScenarioFile;
use secv_schemas::vehicle::{WHEEL_NAMES, WHEELS};
use secv_schemas::wire::{
    self, Combine, SpeedCmd, StateMsg, VehicleSummary, Watchdog, WheelCmd, WheelDrive,
    WireSteeringMode,
};
use secv_sim::arbiter::External;
use secv_sim::csv::{ALL_COLUMNS as COLUMNS, row_values};
use secv_sim::driver::DriverCommand;
use secv_sim::{Sim as RustSim, StepConfig};

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn sdk_error(e: secv_client::Error) -> PyErr {
    match e {
        secv_client::Error::Timeout(what) => {
            PyTimeoutError::new_err(format!("timed out waiting for {what}"))
        }
        other => PyRuntimeError::new_err(other.to_string()),
    }
}

/// The CSV's column names with the ground's, in the order every row and array has them (a
/// scenario without a ground writes the first `COLUMNS` of them to its CSV; its arrays have
/// all, the ground's height 0 and the road's friction).
fn columns() -> Vec<String> {
    secv_sim::csv::header(true)
        .split(',')
        .map(str::to_string)
        .collect()
}

/// The shipped scenario folder, built in (see build.rs).
mod shipped {
    include!(concat!(env!("OUT_DIR"), "/scenarios.rs"));

    /// A file of the shipped folder by its relative path.
    pub fn file(rel: &str) -> Option<&'static [u8]> {
        FILES.iter().find(|(p, _)| *p == rel).map(|(_, b)| *b)
    }

    /// The shipped scenarios' names (their files without `.toml`, vehicles and maps aside).
    pub fn names() -> Vec<&'static str> {
        FILES
            .iter()
            .filter_map(|(p, _)| p.strip_suffix(".toml"))
            .filter(|p| !p.contains('/'))
            .collect()
    }
}

/// The world of a shipped scenario, every file it names taken from the built-in folder.
fn shipped_world(name: &str) -> anyhow::Result<secv_schemas::tape::TapeWorld> {
    let file = format!("{name}.toml");
    let text = |rel: &str| -> anyhow::Result<String> {
        let bytes = shipped::file(rel).ok_or_else(|| anyhow::anyhow!("no shipped file {rel}"))?;
        Ok(String::from_utf8(bytes.to_vec())?)
    };
    let scenario_toml = text(&file)?;
    let parsed = ScenarioFile::parse(Path::new(&file), &scenario_toml)?;
    let vehicle_rel = parsed.vehicle.to_string_lossy().replace('\\', "/");
    let heightmap = match &parsed.ground.heightmap {
        Some(h) => {
            let rel = h.file.to_string_lossy().replace('\\', "/");
            Some(
                shipped::file(&rel)
                    .ok_or_else(|| anyhow::anyhow!("no shipped height map {rel}"))?
                    .to_vec(),
            )
        }
        None => None,
    };
    Ok(secv_schemas::tape::TapeWorld {
        scenario_name: file,
        vehicle_toml: text(&vehicle_rel)?,
        scenario_toml,
        tables: Vec::new(),
        heightmap,
        sensors_preset: parsed
            .sensors
            .is_some()
            .then(|| secv_schemas::sensors::SECV_PRESET.to_string()),
    })
}

/// One override of `set=`: a dotted key of the scenario file (`road.mu`) or, after `vehicle.`,
/// of its vehicle file (`vehicle.mass.sprung_kg`), and its value.
type Overrides = Vec<(String, toml::Value)>;

/// The `set=` mapping as overrides: numbers, booleans and strings.
fn overrides_of(set: Option<&Bound<'_, PyDict>>) -> PyResult<Option<Overrides>> {
    let Some(d) = set else { return Ok(None) };
    let mut out = Vec::new();
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| value_error("set: every key is a dotted key, a str"))?;
        let value = if let Ok(b) = v.downcast::<pyo3::types::PyBool>() {
            toml::Value::Boolean(b.is_true())
        } else if let Ok(i) = v.extract::<i64>() {
            toml::Value::Integer(i)
        } else if let Ok(f) = v.extract::<f64>() {
            toml::Value::Float(f)
        } else if let Ok(t) = v.extract::<String>() {
            toml::Value::String(t)
        } else {
            return Err(value_error(format!(
                "set[{key:?}]: a number, a bool or a str"
            )));
        };
        out.push((key, value));
    }
    Ok(Some(out))
}

/// Sets dotted `key` of a TOML document's text to `value` (making the tables on the way).
fn set_key(text: &str, key: &str, value: &toml::Value, file: &str) -> PyResult<String> {
    let mut doc: toml::Table = text
        .parse()
        .map_err(|e| value_error(format!("{file}: {e}")))?;
    let parts: Vec<&str> = key.split('.').collect();
    let (last, tables) = parts
        .split_last()
        .ok_or_else(|| value_error("set: an empty key"))?;
    let mut t = &mut doc;
    for p in tables {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| value_error(format!("set[{key:?}]: {p} is not a table in {file}")))?;
    }
    t.insert(last.to_string(), value.clone());
    toml::to_string(&doc).map_err(|e| value_error(format!("{file}: {e}")))
}

/// What a scenario argument names: TOML text, a file, or a shipped scenario.
enum ScenarioArg<'a> {
    Text(&'a str),
    File(&'a Path),
    Shipped(&'a str),
}

/// Which a scenario argument is; neither a file nor a shipped scenario's name raises
/// `FileNotFoundError` naming it.
fn scenario_arg(scenario: &str) -> PyResult<ScenarioArg<'_>> {
    let path = Path::new(scenario);
    let name = scenario.strip_suffix(".toml").unwrap_or(scenario);
    if scenario.contains('\n') {
        Ok(ScenarioArg::Text(scenario))
    } else if path.is_file() {
        Ok(ScenarioArg::File(path))
    } else if shipped::names().contains(&name) {
        Ok(ScenarioArg::Shipped(name))
    } else {
        Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
            "{scenario}: no such file, and no shipped scenario of that name (secv.scenarios() \
             lists them)"
        )))
    }
}

/// The world of scenario text, read as if it were `scenario.toml` in the working folder.
fn text_world(text: &str) -> anyhow::Result<secv_schemas::tape::TapeWorld> {
    let here = std::env::current_dir()
        .unwrap_or_default()
        .join("scenario.toml");
    secv_sim::world::world_of_text(&here, text.to_string())
}

/// A scenario given as the name of a shipped one (`"dlc-1kmh"`), a path to a file, or TOML text
/// (relative vehicle paths then resolve against the current folder), with `set` applied to its
/// files' texts first (errors then name the key as a file with that value would). A name that is
/// neither a shipped scenario nor a file raises `FileNotFoundError` naming it; a file that does
/// not load, `ValueError` naming the key.
fn load_sim_set(scenario: &str, set: Option<Overrides>) -> PyResult<RustSim> {
    let world = match scenario_arg(scenario)? {
        ScenarioArg::Text(t) => text_world(t),
        ScenarioArg::File(p) => secv_sim::world::world_of(p),
        ScenarioArg::Shipped(name) => shipped_world(name),
    }
    .map_err(|e| value_error(format!("{e:#}")))?;
    let mut world = world;
    for (key, value) in set.unwrap_or_default() {
        match key.strip_prefix("vehicle.") {
            Some(k) => {
                world.vehicle_toml = set_key(&world.vehicle_toml, k, &value, "the vehicle file")?
            }
            None => {
                world.scenario_toml =
                    set_key(&world.scenario_toml, &key, &value, &world.scenario_name)?
            }
        }
    }
    RustSim::from_world(&world, StepConfig::SECV_1KHZ).map_err(|e| value_error(format!("{e:#}")))
}

/// The shipped scenarios' names.
#[pyfunction]
fn scenario_names() -> Vec<&'static str> {
    shipped::names()
}

fn finite(name: &str, v: f64) -> PyResult<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(value_error(format!(
            "{name} is {v}: must be a finite number"
        )))
    }
}

fn eight(name: &str, v: &[f64]) -> PyResult<[f64; WHEELS]> {
    let a: [f64; WHEELS] = v.try_into().map_err(|_| {
        value_error(format!(
            "{name} has {} values: give one per wheel (8)",
            v.len()
        ))
    })?;
    for (i, x) in a.iter().enumerate() {
        finite(&format!("{name}[{i}] ({})", WHEEL_NAMES[i]), *x)?;
    }
    Ok(a)
}

fn mode_of(name: &str) -> PyResult<WireSteeringMode> {
    Ok(match name {
        "front-two-axle" => WireSteeringMode::FrontTwoAxle,
        "all-wheel-counter" => WireSteeringMode::AllWheelCounter,
        "crab" => WireSteeringMode::Crab,
        "fixed-third-axle" => WireSteeringMode::FixedThirdAxle,
        "fourth-axle" => WireSteeringMode::FourthAxle,
        other => {
            return Err(value_error(format!(
                "mode {other:?}: one of front-two-axle, all-wheel-counter, crab, fixed-third-axle, fourth-axle"
            )));
        }
    })
}

fn combine_of(name: &str) -> PyResult<Combine> {
    match name {
        "add" => Ok(Combine::Add),
        "override" => Ok(Combine::Override),
        other => Err(value_error(format!("combine {other:?}: add or override"))),
    }
}

/// Per-wheel commands from currents (A) and steer angles (rad, or None for the driver's).
fn wheel_cmds(
    currents: Option<Vec<f64>>,
    steer: Option<Vec<f64>>,
    combine: Combine,
) -> PyResult<[WheelCmd; WHEELS]> {
    let i = currents.map(|c| eight("currents", &c)).transpose()?;
    let s = steer.map(|s| eight("steer", &s)).transpose()?;
    Ok(std::array::from_fn(|w| WheelCmd {
        drive: match i {
            Some(i) => WheelDrive::CurrentA(i[w], combine),
            None => WheelDrive::None,
        },
        steer_rad: s.map(|s| s[w]),
    }))
}

/// One state of the vehicle (the `state` message): the body, the eight wheels, the command
/// state. `row()` gives the CSV's columns (`COLUMNS`), `to_bytes()` the message's wire bytes.
#[pyclass(frozen, module = "secv._secv")]
#[derive(Clone, Copy)]
struct State(StateMsg);

#[pymethods]
impl State {
    /// Tick since the scenario started.
    #[getter]
    fn tick(&self) -> u64 {
        self.0.tick
    }
    /// Simulated time, s.
    #[getter]
    fn t_s(&self) -> f64 {
        self.0.sim_time_ns as f64 / 1e9
    }
    /// Simulated time, ns.
    #[getter]
    fn sim_time_ns(&self) -> u64 {
        self.0.sim_time_ns
    }
    /// Mass-centre position in the world (x, y, z), m.
    #[getter]
    fn position_m(&self) -> [f64; 3] {
        self.0.position_m
    }
    /// Roll, pitch, yaw, rad.
    #[getter]
    fn attitude_rad(&self) -> [f64; 3] {
        self.0.attitude_rad
    }
    /// Body-frame velocity, m/s.
    #[getter]
    fn velocity_mps(&self) -> [f64; 3] {
        self.0.velocity_mps
    }
    /// Body angular velocity (roll, pitch, yaw rate), rad/s.
    #[getter]
    fn rate_radps(&self) -> [f64; 3] {
        self.0.rate_radps
    }
    /// Body-frame acceleration without gravity, m/s².
    #[getter]
    fn accel_mps2(&self) -> [f64; 3] {
        self.0.accel_mps2
    }
    /// Steering-wheel angle in force, rad.
    #[getter]
    fn steering_wheel_rad(&self) -> f64 {
        self.0.steering_wheel_rad
    }
    /// The command watchdog: "idle", "fed" or "tripped".
    #[getter]
    fn watchdog(&self) -> &'static str {
        match self.0.watchdog {
            Watchdog::Idle => "idle",
            Watchdog::Fed => "fed",
            Watchdog::Tripped => "tripped",
        }
    }
    /// Whether the scenario has ended.
    #[getter]
    fn scenario_done(&self) -> bool {
        self.0.scenario_done
    }
    /// The eight wheels (1l 1r 2l 2r 3l 3r 4l 4r), each a dict of its signals (SI units).
    #[getter]
    fn wheels<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.0
            .wheels
            .iter()
            .enumerate()
            .map(|(i, w)| {
                let d = PyDict::new(py);
                d.set_item("name", WHEEL_NAMES[i])?;
                d.set_item("steer_rad", w.steer_rad)?;
                d.set_item("spin_radps", w.spin_radps)?;
                d.set_item("slip_ratio", w.slip_ratio)?;
                d.set_item("slip_angle_rad", w.slip_angle_rad)?;
                d.set_item("fx_n", w.fx_n)?;
                d.set_item("fy_n", w.fy_n)?;
                d.set_item("fz_n", w.fz_n)?;
                d.set_item("mz_nm", w.mz_nm)?;
                d.set_item("current_a", w.current_a)?;
                d.set_item("torque_nm", w.torque_nm)?;
                d.set_item("travel_m", w.travel_m)?;
                d.set_item("ground_z_m", w.ground_z_m)?;
                d.set_item("mu", w.mu)?;
                Ok(d)
            })
            .collect()
    }
    /// The CSV row of this state, in `COLUMNS` order.
    fn row(&self) -> Vec<f64> {
        row_values(&self.0).to_vec()
    }
    /// The state message's bytes on the wire (postcard), for exact comparisons.
    // A Python method: `self` is a reference to the Python object.
    #[allow(clippy::wrong_self_convention)]
    fn to_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &wire::encode(&self.0))
    }
    fn __repr__(&self) -> String {
        format!(
            "State(tick={}, t_s={}, speed_mps={:.4}, yaw_rate_radps={:.4})",
            self.0.tick,
            self.t_s(),
            self.0.velocity_mps[0],
            self.0.rate_radps[2]
        )
    }
}

/// A scenario simulated in this process, tick by tick, exactly as `secv-server run` steps it
/// (the built-in driver drives unless commands are given).
#[pyclass(module = "secv._secv")]
struct Sim {
    sim: RustSim,
    /// The simulation at its start, built once: a reset is a copy of it (building a course's
    /// driver's line again costs far more).
    start: RustSim,
}

impl Sim {
    fn apply(
        &mut self,
        currents: Option<Vec<f64>>,
        steer: Option<Vec<f64>>,
        driver: Option<(f64, f64)>,
        mode: &str,
        combine: &str,
    ) -> PyResult<()> {
        // What the daemon would refuse, refused here, with the daemon's reason.
        let lim = secv_sim::check::Limits::of(self.sim.vehicle().params());
        let refused = |what: &str, r: secv_schemas::wire::RejectReason| {
            value_error(format!("{what} refused ({r:?}), as the daemon refuses it"))
        };
        if let Some((speed, sw)) = driver {
            let (speed, sw) = secv_sim::check::driver_within(
                secv_schemas::wire::SpeedCmd::TargetMps(finite("driver speed", speed)?),
                finite("driver steering_wheel_rad", sw)?,
                &lim,
            )
            .map_err(|r| refused("driver command", r))?;
            let cmd = External::Driver(DriverCommand {
                speed,
                steering_wheel_rad: sw,
                mode: secv_sim::check::mode_of(mode_of(mode)?),
            });
            let _ = self.sim.accept(1, &cmd);
        }
        if currents.is_some() || steer.is_some() {
            let w = wheel_cmds(currents, steer, combine_of(combine)?)?;
            secv_sim::check::wheels_within(&w, &lim).map_err(|r| refused("wheels command", r))?;
            let _ = self.sim.accept(0, &External::Wheels(w));
        }
        Ok(())
    }
}

#[pymethods]
impl Sim {
    /// A simulation of `scenario` (a shipped one's name, a path, or TOML text), with the
    /// overrides of `set` (`{"road.mu": 0.3, "vehicle.mass.sprung_kg": 32.0}`).
    #[new]
    #[pyo3(signature = (scenario, set=None))]
    fn new(scenario: &str, set: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let start = load_sim_set(scenario, overrides_of(set)?)?;
        Ok(Sim {
            sim: start.clone(),
            start,
        })
    }
    /// One tick. `currents` (A) and `steer` (rad): eight values each, in wheel order, added to
    /// (or with combine="override" replacing) the driver's; `driver`: (speed m/s, steering-wheel
    /// angle rad) instead of the built-in driver. Commands hold until replaced, and are released
    /// by the watchdog (100 ms) when not repeated.
    #[pyo3(signature = (currents=None, steer=None, driver=None, mode="front-two-axle", combine="add"))]
    fn step(
        &mut self,
        currents: Option<Vec<f64>>,
        steer: Option<Vec<f64>>,
        driver: Option<(f64, f64)>,
        mode: &str,
        combine: &str,
    ) -> PyResult<()> {
        self.apply(currents, steer, driver, mode, combine)?;
        self.sim.step();
        Ok(())
    }
    /// A copy of the simulation as it is now (`copy.copy`, `copy.deepcopy`): it steps on from
    /// here to the same bytes as this one would.
    fn copy(&self) -> Self {
        Sim {
            sim: self.sim.clone(),
            start: self.start.clone(),
        }
    }
    fn __copy__(&self) -> Self {
        self.copy()
    }
    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.copy()
    }
    /// Steps `n` ticks with the built-in driver (the GIL released).
    fn run_ticks(&mut self, py: Python<'_>, n: u64) {
        let sim = &mut self.sim;
        py.allow_threads(|| {
            for _ in 0..n {
                sim.step();
            }
        });
    }
    /// The current state.
    fn state(&self) -> State {
        State(self.sim.state_msg())
    }
    /// The current state's CSV row (`COLUMNS` order).
    fn row(&self) -> Vec<f64> {
        row_values(&self.sim.state_msg()).to_vec()
    }
    /// What the sensors published at the last tick: sensor name to its CSV row's values
    /// (`t_s, t_pub_s, seq`, then the sensor's own), for each that published.
    fn sensors(&self) -> Vec<(&'static str, Vec<f64>)> {
        let published = self.sim.published();
        let mut out = Vec::new();
        for name in secv_schemas::sensors::SENSOR_NAMES {
            let mut row = Vec::new();
            if secv_sim::sensor_csv::row_of(&published, name, &mut row) {
                out.push((name, row));
            }
        }
        out
    }
    /// Back to the scenario's start, or (given `vary`: lateral offset m, heading rad, speed
    /// m/s, road friction) to a start varied from it.
    #[pyo3(signature = (vary=None))]
    fn reset(&mut self, vary: Option<(f64, f64, f64, f64)>) -> PyResult<()> {
        let mut sim = self.start.clone();
        if let Some((dy, dyaw, v, mu)) = vary {
            sim.vary_start(dy, dyaw, v, mu).map_err(value_error)?;
        }
        self.sim = sim;
        Ok(())
    }
    /// Ticks taken.
    #[getter]
    fn tick(&self) -> u64 {
        self.sim.tick()
    }
    /// Simulated time, s.
    #[getter]
    fn time_s(&self) -> f64 {
        self.sim.time_s()
    }
    /// The scenario's length in ticks.
    #[getter]
    fn duration_ticks(&self) -> u64 {
        self.sim.duration_ticks()
    }
    /// Whether the scenario's time has run out.
    #[getter]
    fn done(&self) -> bool {
        self.sim.scenario_done()
    }
    /// How far the mass centre lies from the scenario's path, m.
    #[getter]
    fn distance_from_path_m(&self) -> f64 {
        self.sim.distance_from_path_m()
    }
    /// Whether the scenario lays out a course of cones (a lane change, a slalom).
    #[getter]
    fn has_course(&self) -> bool {
        self.sim.course().is_some()
    }
    /// Cones struck so far.
    #[getter]
    fn cones_struck(&self) -> u32 {
        self.sim.cones_struck()
    }
    /// The vehicle's summary (what `srv/params` gives), as JSON text.
    fn summary_json(&self) -> PyResult<String> {
        let v = self.sim.vehicle();
        let s = secv_sim::vehicle_summary(v.params(), v.mu(), self.sim.config().rate_hz);
        serde_json::to_string(&s).map_err(value_error)
    }
}

/// A fleet's world from a scenario argument: a shipped scenario's name, a path (its fleet's
/// vehicle files read beside it), or TOML text.
fn load_fleet_world(scenario: &str) -> PyResult<secv_sim::fleet::FleetWorld> {
    let alone = |world| secv_sim::fleet::FleetWorld {
        world,
        vehicles: Vec::new(),
    };
    match scenario_arg(scenario)? {
        ScenarioArg::Text(t) => text_world(t).map(alone),
        ScenarioArg::File(p) => secv_sim::fleet::fleet_world_of(p),
        ScenarioArg::Shipped(name) => shipped_world(name).map(alone),
    }
    .map_err(|e| value_error(format!("{e:#}")))
}

/// Many vehicles in one world (a scenario's `[[fleet]]`), stepped on `workers` threads.
#[pyclass(module = "secv._secv")]
struct Fleet {
    fleet: secv_sim::fleet::Fleet,
}

#[pymethods]
impl Fleet {
    /// The fleet of `scenario` (a shipped one's name, a path, or TOML text) on `workers`
    /// threads (the calling one included).
    #[new]
    #[pyo3(signature = (scenario, workers=1))]
    fn new(scenario: &str, workers: usize) -> PyResult<Self> {
        if workers == 0 {
            return Err(value_error("workers: at least 1"));
        }
        let world = load_fleet_world(scenario)?;
        let fleet = secv_sim::fleet::Fleet::from_world(&world, StepConfig::SECV_1KHZ, workers)
            .map_err(|e| value_error(format!("{e:#}")))?;
        Ok(Fleet { fleet })
    }
    /// The vehicles' ids, in the fleet's order.
    #[getter]
    fn ids(&self) -> Vec<String> {
        self.fleet
            .ids()
            .iter()
            .map(|i| i.as_str().to_string())
            .collect()
    }
    /// `n` ticks (the GIL released); returns the collisions they began, as (id, id, tick).
    #[pyo3(signature = (n=1))]
    fn step(&mut self, py: Python<'_>, n: u64) -> Vec<(String, String, u64)> {
        let fleet = &mut self.fleet;
        let hits = py.allow_threads(|| {
            let mut hits = Vec::new();
            for _ in 0..n {
                fleet.step();
                for c in fleet.collisions() {
                    hits.push((c.a, c.b, fleet.tick()));
                }
            }
            hits
        });
        let id = |i: u32| self.fleet.ids()[i as usize].as_str().to_string();
        hits.into_iter()
            .map(|(a, b, t)| (id(a), id(b), t))
            .collect()
    }
    /// Every vehicle's state, in the fleet's order.
    fn states(&self) -> Vec<State> {
        self.fleet
            .sims()
            .iter()
            .map(|s| State(s.state_msg()))
            .collect()
    }
    /// A driver command for vehicle `i` (speed m/s, steering-wheel angle rad), checked as the
    /// daemon checks one, held until replaced and released by the watchdog (100 ms) when not
    /// repeated.
    #[pyo3(signature = (i, speed_mps, steering_wheel_rad, mode="front-two-axle"))]
    fn drive(
        &mut self,
        i: usize,
        speed_mps: f64,
        steering_wheel_rad: f64,
        mode: &str,
    ) -> PyResult<()> {
        let mode = secv_sim::check::mode_of(mode_of(mode)?);
        let sim = self
            .fleet
            .sim_mut(i)
            .ok_or_else(|| value_error(format!("vehicle {i}: the fleet has fewer")))?;
        let lim = secv_sim::check::Limits::of(sim.vehicle().params());
        let (speed, sw) = secv_sim::check::driver_within(
            secv_schemas::wire::SpeedCmd::TargetMps(finite("speed_mps", speed_mps)?),
            finite("steering_wheel_rad", steering_wheel_rad)?,
            &lim,
        )
        .map_err(|r| {
            value_error(format!(
                "driver command refused ({r:?}), as the daemon refuses it"
            ))
        })?;
        let _ = sim.accept(
            1,
            &External::Driver(DriverCommand {
                speed,
                steering_wheel_rad: sw,
                mode,
            }),
        );
        Ok(())
    }
    /// Whether vehicle `i` is driven by external commands only.
    fn external(&self, i: usize) -> PyResult<bool> {
        self.fleet
            .sims()
            .get(i)
            .map(|s| s.external_only())
            .ok_or_else(|| value_error(format!("vehicle {i}: the fleet has fewer")))
    }
    /// Vehicle `i`'s summary (what `srv/params` gives) with its body's length, as JSON text.
    fn summary_json(&self, i: usize) -> PyResult<String> {
        let sim = self
            .fleet
            .sims()
            .get(i)
            .ok_or_else(|| value_error(format!("vehicle {i}: the fleet has fewer")))?;
        let v = sim.vehicle();
        let s = secv_sim::vehicle_summary(v.params(), v.mu(), sim.config().rate_hz);
        let mut j = serde_json::to_value(s).map_err(value_error)?;
        j["body_length_m"] = serde_json::json!(v.params().body_size_m[0]);
        serde_json::to_string(&j).map_err(value_error)
    }
    /// Ticks taken since t = 0.
    #[getter]
    fn tick(&self) -> u64 {
        self.fleet.tick()
    }
    /// Ticks the scenario lasts.
    #[getter]
    fn duration_ticks(&self) -> u64 {
        self.fleet.duration_ticks()
    }
    /// Pairs of bodies that have started to touch since the start.
    #[getter]
    fn collisions_total(&self) -> u64 {
        self.fleet.collisions_total()
    }
    /// The worker threads.
    #[getter]
    fn workers(&self) -> usize {
        self.fleet.workers()
    }
    fn __len__(&self) -> usize {
        self.fleet.ids().len()
    }
}

/// Runs a scenario to its end with its built-in driver (the GIL released): the number of rows
/// and the rows' values, row-major little-endian f64 in `COLUMNS` order (what `secv-server run
/// --csv` writes, value for value).
#[pyfunction]
#[pyo3(signature = (scenario, set=None))]
fn run_raw<'py>(
    py: Python<'py>,
    scenario: &str,
    set: Option<&Bound<'_, PyDict>>,
) -> PyResult<(usize, Bound<'py, PyBytes>)> {
    let mut sim = load_sim_set(scenario, overrides_of(set)?)?;
    let ticks = sim.duration_ticks() as usize;
    let values = py.allow_threads(|| {
        let mut out: Vec<f64> = Vec::with_capacity(ticks * COLUMNS);
        for _ in 0..ticks {
            sim.step();
            out.extend_from_slice(&row_values(&sim.state_msg()));
        }
        out
    });
    Ok((ticks, f64_bytes(py, &values)?))
}

/// Runs a scenario as `run_raw` does, with its sensors: the state rows as `run_raw` gives
/// them, and for each sensor the scenario fits its name, its columns (`t_s, t_pub_s, seq`, then
/// the sensor's own) and its rows, row-major little-endian f64, value for value what
/// `secv-server run --sensors` writes.
#[pyfunction]
#[allow(clippy::type_complexity)]
#[pyo3(signature = (scenario, set=None))]
fn run_sensors_raw<'py>(
    py: Python<'py>,
    scenario: &str,
    set: Option<&Bound<'_, PyDict>>,
) -> PyResult<(
    usize,
    Bound<'py, PyBytes>,
    Vec<(String, Vec<String>, usize, Bound<'py, PyBytes>)>,
)> {
    let mut sim = load_sim_set(scenario, overrides_of(set)?)?;
    let Some(fitted) = sim.sensors().map(|s| *s.config()) else {
        return Err(PyValueError::new_err(
            "the scenario fits no sensors: add [sensors] with preset = \"secv\"",
        ));
    };
    let names: Vec<&'static str> = secv_schemas::sensors::SENSOR_NAMES
        .into_iter()
        .filter(|n| fitted.timing(n).is_some_and(|t| t.enabled))
        .collect();
    let ticks = sim.duration_ticks() as usize;
    let (values, sensors) = py.allow_threads(|| {
        let mut out: Vec<f64> = Vec::with_capacity(ticks * COLUMNS);
        let mut sensors: Vec<(usize, Vec<f64>)> = names.iter().map(|_| (0, Vec::new())).collect();
        let mut row = Vec::new();
        for _ in 0..ticks {
            sim.step();
            out.extend_from_slice(&row_values(&sim.state_msg()));
            let published = sim.published();
            for (k, name) in names.iter().enumerate() {
                if secv_sim::sensor_csv::row_of(&published, name, &mut row) {
                    let (n, v) = &mut sensors[k];
                    *n += 1;
                    v.extend_from_slice(&row);
                }
            }
        }
        (out, sensors)
    });
    let mut per_sensor = Vec::new();
    for (name, (n, v)) in names.iter().zip(sensors) {
        let cols = secv_sim::sensor_csv::header(name)
            .split(',')
            .map(str::to_string)
            .collect();
        per_sensor.push((name.to_string(), cols, n, f64_bytes(py, &v)?));
    }
    Ok((ticks, f64_bytes(py, &values)?, per_sensor))
}

/// Little-endian f64 values as a Python `bytes`, written in place.
fn f64_bytes<'py>(py: Python<'py>, values: &[f64]) -> PyResult<Bound<'py, PyBytes>> {
    PyBytes::new_with(py, values.len() * 8, |buf| {
        for (dst, v) in buf.chunks_exact_mut(8).zip(values) {
            dst.copy_from_slice(&v.to_le_bytes());
        }
        Ok(())
    })
}

/// `n` simulations of one scenario stepped together without the GIL; actions are eight
/// currents (A) and eight steer angles (rad) per simulation.
#[pyclass(module = "secv._secv")]
struct VecSim {
    /// The simulations in fixed runs, one run per thread: run 0 steps on the calling thread,
    /// run k on worker k of `pool` (each run always on the same thread, so the results are the
    /// same bytes with any number of threads).
    runs: Vec<Vec<RustSim>>,
    /// Simulations in each run but the last (which may hold fewer).
    per: usize,
    n: usize,
    /// The simulation at its start, which a reset copies.
    start: RustSim,
    pool: Pool,
}

/// A step's work for one run: the run itself (moved to the worker and back, a vector's header),
/// the whole batch's actions and skip flags, where the run starts in the batch, and the ticks.
struct Job {
    run: Vec<RustSim>,
    actions: Arc<Vec<f64>>,
    skip: Arc<Vec<bool>>,
    first: usize,
    ticks: u32,
}

/// The run back, with its rows.
type Done = (Vec<RustSim>, Vec<u8>);

/// Worker threads started with the `VecSim`, each waiting for its run's job of a step: no
/// thread is started or joined on a step.
struct Pool {
    /// Each worker's job sender and the receiver of its runs back (in a mutex only because a
    /// Python class must be `Sync`: one step at a time holds it, `&mut self`).
    workers: Vec<(
        std::sync::mpsc::SyncSender<Job>,
        std::sync::Mutex<std::sync::mpsc::Receiver<Done>>,
    )>,
    handles: Vec<std::thread::JoinHandle<()>>,
}

impl Pool {
    fn new(workers: usize) -> PyResult<Pool> {
        let mut pool = Pool {
            workers: Vec::new(),
            handles: Vec::new(),
        };
        for k in 0..workers {
            let (job_tx, job_rx) = std::sync::mpsc::sync_channel::<Job>(1);
            let (done_tx, done_rx) = std::sync::mpsc::sync_channel::<Done>(1);
            let handle = std::thread::Builder::new()
                .name(format!("secv-vecsim-{}", k + 1))
                .spawn(move || {
                    while let Ok(mut job) = job_rx.recv() {
                        let rows = step_run(&mut job);
                        if done_tx.send((job.run, rows)).is_err() {
                            break;
                        }
                    }
                })
                .map_err(|e| {
                    PyRuntimeError::new_err(format!("cannot start a worker thread: {e}"))
                })?;
            pool.workers.push((job_tx, std::sync::Mutex::new(done_rx)));
            pool.handles.push(handle);
        }
        Ok(pool)
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        // Closing the job channels ends the workers' loops.
        self.workers.clear();
        for h in self.handles.drain(..) {
            let _ = h.join();
        }
    }
}

/// Steps every simulation of a job's run and returns their rows.
fn step_run(job: &mut Job) -> Vec<u8> {
    let mut rows = Vec::with_capacity(job.run.len() * COLUMNS * 8);
    for (j, sim) in job.run.iter_mut().enumerate() {
        let i = job.first + j;
        let t = if job.skip[i] { 0 } else { job.ticks.max(1) };
        step_one(sim, &job.actions[16 * i..16 * i + 16], t, &mut rows);
    }
    rows
}

impl VecSim {
    fn sims(&self) -> impl Iterator<Item = &RustSim> {
        self.runs.iter().flatten()
    }
}

/// Steps one simulation `ticks` times with wheels action `a` (eight currents, eight angles),
/// no further than its scenario's end, and appends its row.
fn step_one(sim: &mut RustSim, a: &[f64], ticks: u32, out: &mut Vec<u8>) {
    let w: [WheelCmd; WHEELS] = std::array::from_fn(|k| WheelCmd {
        drive: WheelDrive::CurrentA(a[k], Combine::Override),
        steer_rad: Some(a[8 + k]),
    });
    for _ in 0..ticks {
        if sim.scenario_done() {
            break;
        }
        let _ = sim.accept(0, &External::Wheels(w));
        sim.step();
    }
    for v in row_values(&sim.state_msg()) {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

#[pymethods]
impl VecSim {
    #[new]
    #[pyo3(signature = (scenario, n, set=None, threads=None))]
    fn new(
        scenario: &str,
        n: usize,
        set: Option<&Bound<'_, PyDict>>,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        if n == 0 {
            return Err(value_error("n must be at least 1"));
        }
        let threads = match threads {
            Some(0) => return Err(value_error("threads must be at least 1")),
            Some(t) => t,
            None => std::thread::available_parallelism().map_or(1, |c| c.get()),
        };
        let start = load_sim_set(scenario, overrides_of(set)?)?;
        let threads = threads.clamp(1, n);
        let per = n.div_ceil(threads);
        let runs: Vec<Vec<RustSim>> = (0..n)
            .step_by(per)
            .map(|first| vec![start.clone(); per.min(n - first)])
            .collect();
        let pool = Pool::new(runs.len() - 1)?;
        Ok(VecSim {
            runs,
            per,
            n,
            start,
            pool,
        })
    }
    /// Steps every simulation `ticks` times (default once) with its action (`actions`: n × 16
    /// little-endian f64: eight currents then eight steer angles; non-finite values are
    /// refused), a simulation whose scenario time has run out no further, and returns the n rows
    /// (n × COLUMNS f64).
    /// `skip[i]` leaves simulation `i` as it is this call (a vector env's sub-environment being
    /// reset).
    #[pyo3(signature = (actions, ticks=1, skip=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &[u8],
        ticks: u32,
        skip: Option<Vec<bool>>,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let n = self.n;
        if actions.len() != n * 16 * 8 {
            return Err(value_error(format!(
                "actions has {} bytes: expected {n} × 16 float64 ({} bytes)",
                actions.len(),
                n * 16 * 8
            )));
        }
        let vals: Vec<f64> = actions
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
            .collect();
        if let Some(i) = vals.iter().position(|v| !v.is_finite()) {
            return Err(value_error(format!(
                "actions[{}][{}] is {}: must be finite",
                i / 16,
                i % 16,
                vals[i]
            )));
        }
        let skip = skip.unwrap_or_else(|| vec![false; n]);
        if skip.len() != n {
            return Err(value_error(format!(
                "skip has {} flags for {n} simulations",
                skip.len()
            )));
        }
        let (actions, skip) = (Arc::new(vals), Arc::new(skip));
        let per = self.per;
        let mut runs = std::mem::take(&mut self.runs);
        let out = py.allow_threads(|| {
            let mut jobs = runs.drain(..).enumerate().map(|(k, run)| Job {
                run,
                actions: Arc::clone(&actions),
                skip: Arc::clone(&skip),
                first: k * per,
                ticks,
            });
            let mut mine = jobs.next();
            // Runs 1.. to their workers, run 0 here, then every run back in order.
            let mut sent = 0;
            for (job, (tx, _)) in jobs.zip(&self.pool.workers) {
                if tx.send(job).is_err() {
                    break;
                }
                sent += 1;
            }
            let mut back: Vec<Done> = Vec::with_capacity(sent + 1);
            if let Some(job) = mine.as_mut() {
                let rows = step_run(job);
                back.push((std::mem::take(&mut job.run), rows));
            }
            for (_, rx) in self.pool.workers.iter().take(sent) {
                match rx.lock().map(|rx| rx.recv()) {
                    Ok(Ok(done)) => back.push(done),
                    _ => break,
                }
            }
            back
        });
        let mut rows = Vec::with_capacity(n * COLUMNS * 8);
        for (run, r) in out {
            self.runs.push(run);
            rows.extend_from_slice(&r);
        }
        if self.runs.iter().map(Vec::len).sum::<usize>() != n {
            return Err(PyRuntimeError::new_err(
                "a worker thread of this VecSim failed: its simulations are lost",
            ));
        }
        Ok(PyBytes::new(py, &rows))
    }
    /// Threads a step uses.
    #[getter]
    fn threads(&self) -> usize {
        self.runs.len().max(1)
    }
    /// The current rows (n × COLUMNS f64).
    fn rows<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        let mut out: Vec<u8> = Vec::with_capacity(self.n * COLUMNS * 8);
        for sim in self.sims() {
            for v in row_values(&sim.state_msg()) {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        PyBytes::new(py, &out)
    }
    /// Resets simulation `i` to the scenario's start, or to one varied from it (`vary` as in
    /// `Sim.reset`).
    #[pyo3(signature = (i, vary=None))]
    fn reset(&mut self, i: usize, vary: Option<(f64, f64, f64, f64)>) -> PyResult<()> {
        let (n, per) = (self.n, self.per);
        let slot = self
            .runs
            .get_mut(i / per)
            .and_then(|run| run.get_mut(i % per))
            .filter(|_| i < n)
            .ok_or_else(|| value_error(format!("index {i} of {n} simulations")))?;
        let mut sim = self.start.clone();
        if let Some((dy, dyaw, v, mu)) = vary {
            sim.vary_start(dy, dyaw, v, mu).map_err(value_error)?;
        }
        *slot = sim;
        Ok(())
    }
    /// Cones each simulation has struck.
    fn cones_struck(&self) -> Vec<u32> {
        self.sims().map(RustSim::cones_struck).collect()
    }
    /// How far each simulation's mass centre lies from its scenario's path, m.
    fn distance_from_path_m(&self) -> Vec<f64> {
        self.sims().map(RustSim::distance_from_path_m).collect()
    }
    /// Ticks of each simulation.
    fn ticks(&self) -> Vec<u64> {
        self.sims().map(RustSim::tick).collect()
    }
    /// Whether each simulation's scenario time has run out.
    fn done(&self) -> Vec<bool> {
        self.sims().map(RustSim::scenario_done).collect()
    }
    fn __len__(&self) -> usize {
        self.n
    }
}

/// A command a controller answers a state with: per-wheel currents and steer angles, or none.
#[pyclass(frozen, module = "secv._secv")]
#[derive(Clone, Copy)]
struct Command(Option<[WheelCmd; WHEELS]>);

#[pymethods]
impl Command {
    /// Per-wheel commands from currents (A) and steer angles (rad); either may be None.
    #[new]
    #[pyo3(signature = (currents=None, steer=None, combine="add"))]
    fn new(currents: Option<Vec<f64>>, steer: Option<Vec<f64>>, combine: &str) -> PyResult<Self> {
        if currents.is_none() && steer.is_none() {
            return Ok(Command(None));
        }
        Ok(Command(Some(wheel_cmds(
            currents,
            steer,
            combine_of(combine)?,
        )?)))
    }
    /// Each wheel's (current A or None, steer rad or None), or None for no command.
    #[getter]
    fn wheels(&self) -> Option<Vec<(Option<f64>, Option<f64>)>> {
        self.0.map(|w| {
            w.iter()
                .map(|c| {
                    let i = match c.drive {
                        WheelDrive::CurrentA(i, _) => Some(i),
                        WheelDrive::TorqueNm(..) | WheelDrive::None => None,
                    };
                    (i, c.steer_rad)
                })
                .collect()
        })
    }
    fn __repr__(&self) -> String {
        format!("Command({:?})", self.wheels())
    }
}

/// One of the shipped Rust controllers (`tvc`, `lqr-yaw`, `ars-lqr`, `ars-zss`), stepped
/// from Python: `update(state)` gives the command the Rust example would send.
#[pyclass(module = "secv._secv")]
struct RustController(std::sync::Mutex<Box<dyn Controller + Send>>);

#[pymethods]
impl RustController {
    #[new]
    fn new(name: &str, summary_json: &str) -> PyResult<Self> {
        let s: VehicleSummary = serde_json::from_str(summary_json).map_err(value_error)?;
        control::by_name(name, &s)
            .map(|c| RustController(std::sync::Mutex::new(c)))
            .ok_or_else(|| {
                value_error(format!(
                    "no controller {name:?}: tvc, lqr-yaw, ars-lqr, ars-zss"
                ))
            })
    }
    /// The command answering `state`.
    fn update(&self, state: &State) -> Command {
        let mut c = self.0.lock().unwrap_or_else(|p| p.into_inner());
        Command(c.update(&state.0).wheels)
    }
    /// Its name.
    #[getter]
    fn name(&self) -> String {
        let c = self.0.lock().unwrap_or_else(|p| p.into_inner());
        c.name().to_string()
    }
}

/// The linear n-axle single-track model of the vehicle in force (from `params()`'s summary).
#[pyclass(frozen, module = "secv._secv")]
struct SingleTrack(control::SingleTrack);

#[pymethods]
impl SingleTrack {
    #[new]
    fn new(summary_json: &str) -> PyResult<Self> {
        let s: VehicleSummary = serde_json::from_str(summary_json).map_err(value_error)?;
        Ok(SingleTrack(control::SingleTrack::of(&s)))
    }
    /// A of ẋ = A·x + B·u with x = [side slip rad, yaw rate rad/s], at speed `v` m/s.
    fn a(&self, v: f64) -> [[f64; 2]; 2] {
        let a = self.0.a(v);
        [[a[(0, 0)], a[(0, 1)]], [a[(1, 0)], a[(1, 1)]]]
    }
    /// B's column for a yaw moment (N·m).
    fn b_moment(&self) -> [f64; 2] {
        let b = self.0.b_moment();
        [b[0], b[1]]
    }
    /// B's column for steering the axles `axles` (0-based) together, rad.
    fn b_steer(&self, v: f64, axles: Vec<usize>) -> PyResult<[f64; 2]> {
        if axles.iter().any(|&a| a >= 4) {
            return Err(value_error("axles are 0..=3"));
        }
        let b = self.0.b_steer(v, &axles);
        Ok([b[0], b[1]])
    }
    /// Steady [side slip, yaw rate] for axle angles `delta` (four, rad) at speed `v`.
    fn steady_state(&self, v: f64, delta: [f64; 4]) -> [f64; 2] {
        let x = self.0.steady_state(v, &delta);
        [x[0], x[1]]
    }
    /// The reference yaw rate for the first two axles' angles, limited by the friction.
    fn reference_yaw_rate(&self, v: f64, front_delta: [f64; 2]) -> f64 {
        self.0.reference_yaw_rate(v, front_delta)
    }
}

/// What `lqr` returns: gain K of u = −K·x, Riccati residual, closed-loop eigenvalues (re, im).
type LqrOut = ([f64; 2], f64, [(f64, f64); 2]);

/// LQR for ẋ = A·x + b·u sampled at `dt`: (gain K of u = −K·x, Riccati residual, closed-loop
/// eigenvalues as (re, im)).
#[pyfunction]
fn lqr(a: [[f64; 2]; 2], b: [f64; 2], q: [[f64; 2]; 2], r: f64, dt: f64) -> PyResult<LqrOut> {
    for v in a
        .iter()
        .flatten()
        .chain(&b)
        .chain(q.iter().flatten())
        .chain([&r, &dt])
    {
        finite("lqr input", *v)?;
    }
    if r <= 0.0 || dt <= 0.0 {
        return Err(value_error("r and dt must be positive"));
    }
    let m = |x: [[f64; 2]; 2]| nalgebra::Matrix2::new(x[0][0], x[0][1], x[1][0], x[1][1]);
    let l = control::lqr(&m(a), &nalgebra::Vector2::new(b[0], b[1]), &m(q), r, dt);
    Ok(([l.k[0], l.k[1]], l.residual, l.eigenvalues))
}

/// A connection to one vehicle of a running daemon (`secv-client`'s `Vehicle`).
#[pyclass(module = "secv._secv")]
struct Vehicle {
    v: Option<secv_client::Vehicle>,
    endpoint: String,
    zenoh_config: Option<PathBuf>,
    id: String,
}

impl Vehicle {
    fn v(&self) -> PyResult<&secv_client::Vehicle> {
        self.v
            .as_ref()
            .ok_or_else(|| PyRuntimeError::new_err("the vehicle is closed"))
    }
}

fn check_answers(answers: Option<i64>) -> PyResult<Option<u64>> {
    answers
        .map(|a| u64::try_from(a).map_err(|_| value_error(format!("answers {a}: a tick is >= 0"))))
        .transpose()
}

#[pymethods]
impl Vehicle {
    /// Joins vehicle `vehicle_id` of the daemon at `endpoint` as controller `name`.
    // Python's keyword arguments, one each.
    #[allow(clippy::too_many_arguments)]
    #[staticmethod]
    #[pyo3(signature = (name, vehicle_id="secv", endpoint="tcp/127.0.0.1:7447", lockstep=false, period_ticks=1, zenoh_config=None, state_buffer=4096))]
    fn connect(
        py: Python<'_>,
        name: &str,
        vehicle_id: &str,
        endpoint: &str,
        lockstep: bool,
        period_ticks: u32,
        zenoh_config: Option<PathBuf>,
        state_buffer: usize,
    ) -> PyResult<Self> {
        let mut c = secv_client::Config::new(name);
        c.connect = endpoint.to_string();
        c.lockstep = lockstep;
        c.period_ticks = period_ticks.max(1);
        c.zenoh_config = zenoh_config.clone();
        c.state_buffer = state_buffer.max(1);
        let id = vehicle_id.to_string();
        let v = py
            .allow_threads(|| secv_client::Vehicle::connect(&c, &id))
            .map_err(sdk_error)?;
        Ok(Vehicle {
            v: Some(v),
            endpoint: endpoint.to_string(),
            zenoh_config,
            id: vehicle_id.to_string(),
        })
    }
    /// Waits until the daemon answers `srv/info`.
    #[pyo3(signature = (timeout_s=10.0))]
    fn wait_for_server(&self, py: Python<'_>, timeout_s: f64) -> PyResult<()> {
        let v = self.v()?;
        let t = Duration::from_secs_f64(finite("timeout_s", timeout_s)?.max(0.0));
        py.allow_threads(|| v.wait_for_server(t)).map_err(sdk_error)
    }
    /// The next state (oldest first), waiting up to `timeout_s`.
    #[pyo3(signature = (timeout_s=1.0))]
    fn recv_state(&self, py: Python<'_>, timeout_s: f64) -> PyResult<State> {
        let v = self.v()?;
        let t = Duration::from_secs_f64(finite("timeout_s", timeout_s)?.max(0.0));
        py.allow_threads(|| v.recv_state(t))
            .map(State)
            .map_err(sdk_error)
    }
    /// The newest state, dropping older ones, waiting up to `timeout_s` for one.
    #[pyo3(signature = (timeout_s=1.0))]
    fn latest_state(&self, py: Python<'_>, timeout_s: f64) -> PyResult<State> {
        let v = self.v()?;
        let t = Duration::from_secs_f64(finite("timeout_s", timeout_s)?.max(0.0));
        py.allow_threads(|| v.latest_state(t))
            .map(State)
            .map_err(sdk_error)
    }
    /// A driver command: a target speed (m/s) or a throttle (-1..1), a steering-wheel angle.
    #[pyo3(signature = (speed_mps=None, steering_wheel_rad=0.0, throttle=None, mode="front-two-axle", answers=None))]
    fn send_driver(
        &self,
        speed_mps: Option<f64>,
        steering_wheel_rad: f64,
        throttle: Option<f64>,
        mode: &str,
        answers: Option<i64>,
    ) -> PyResult<()> {
        let speed = match (speed_mps, throttle) {
            (Some(v), None) => SpeedCmd::TargetMps(finite("speed_mps", v)?),
            (None, Some(t)) => SpeedCmd::Throttle(finite("throttle", t)?),
            _ => return Err(value_error("give one of speed_mps and throttle")),
        };
        let sw = finite("steering_wheel_rad", steering_wheel_rad)?;
        self.v()?
            .send_driver(speed, sw, mode_of(mode)?, check_answers(answers)?)
            .map_err(sdk_error)
    }
    /// A wheels command: eight currents (A) and/or eight steer angles (rad).
    #[pyo3(signature = (currents=None, steer=None, combine="add", answers=None))]
    fn send_wheels(
        &self,
        currents: Option<Vec<f64>>,
        steer: Option<Vec<f64>>,
        combine: &str,
        answers: Option<i64>,
    ) -> PyResult<()> {
        let w = wheel_cmds(currents, steer, combine_of(combine)?)?;
        self.v()?
            .send_wheels(w, check_answers(answers)?)
            .map_err(sdk_error)
    }
    /// Sends a controller's command (or, when it has none, a plain answer) for `answers`.
    #[pyo3(signature = (command, answers=None))]
    fn send_command(&self, command: &Command, answers: Option<i64>) -> PyResult<()> {
        let v = self.v()?;
        let a = check_answers(answers)?;
        match (command.0, a) {
            (Some(w), a) => v.send_wheels(w, a),
            (None, Some(t)) => v.answer(t),
            (None, None) => Ok(()),
        }
        .map_err(sdk_error)
    }
    /// Answers the state of `tick` without commanding (lockstep).
    fn answer(&self, tick: u64) -> PyResult<()> {
        self.v()?.answer(tick).map_err(sdk_error)
    }
    /// `srv/info` as JSON text.
    fn info_json(&self, py: Python<'_>) -> PyResult<String> {
        let v = self.v()?;
        let i = py.allow_threads(|| v.info()).map_err(sdk_error)?;
        serde_json::to_string(&i).map_err(value_error)
    }
    /// `srv/params` as JSON text.
    fn params_json(&self, py: Python<'_>) -> PyResult<String> {
        let v = self.v()?;
        let p = py.allow_threads(|| v.params()).map_err(sdk_error)?;
        serde_json::to_string(&p).map_err(value_error)
    }
    /// `srv/reset`: the scenario again from its start; the tick it took effect.
    fn reset(&self, py: Python<'_>) -> PyResult<u64> {
        let v = self.v()?;
        py.allow_threads(|| v.reset()).map_err(sdk_error)
    }
    /// `srv/scenario`: a scenario of the daemon's scenario root, by name.
    fn load_scenario(&self, py: Python<'_>, name: &str) -> PyResult<u64> {
        let v = self.v()?;
        py.allow_threads(|| v.load_scenario(name))
            .map_err(sdk_error)
    }
    /// `srv/step` (lockstep without lockstep controllers): `ticks` ticks.
    fn step(&self, py: Python<'_>, ticks: u32) -> PyResult<u64> {
        let v = self.v()?;
        py.allow_threads(|| v.step(ticks)).map_err(sdk_error)
    }
    /// Its controller name.
    #[getter]
    fn name(&self) -> PyResult<String> {
        Ok(self.v()?.name().to_string())
    }
    /// Ticks per answer in lockstep.
    #[getter]
    fn period_ticks(&self) -> PyResult<u32> {
        Ok(self.v()?.period_ticks())
    }
    /// Whether it takes part in lockstep.
    #[getter]
    fn lockstep(&self) -> PyResult<bool> {
        Ok(self.v()?.is_lockstep())
    }
    /// Withdraws its token and closes its session.
    fn close(&mut self, py: Python<'_>) -> PyResult<()> {
        match self.v.take() {
            Some(v) => py.allow_threads(|| v.close()).map_err(sdk_error),
            None => Ok(()),
        }
    }
    /// A reader of the daemon's `diag` (its counters), on a session of its own.
    fn diag_reader(&self, py: Python<'_>) -> PyResult<DiagReader> {
        let mut c = secv_client::Config::new("diag-reader");
        c.connect = self.endpoint.clone();
        c.zenoh_config = self.zenoh_config.clone();
        let id = secv_schemas::keys::VehicleId::new(&self.id).map_err(value_error)?;
        py.allow_threads(|| {
            let session = zenoh::open(c.zenoh().map_err(sdk_error)?)
                .wait()
                .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            let sub = session
                .declare_subscriber(id.diag())
                .wait()
                .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            Ok(DiagReader {
                _session: session,
                sub,
            })
        })
    }
}

use zenoh::Wait;

/// The daemon's `diag` messages, as JSON text.
#[pyclass(module = "secv._secv")]
struct DiagReader {
    _session: zenoh::Session,
    sub: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
}

#[pymethods]
impl DiagReader {
    /// The next `diag` as JSON text, waiting up to `timeout_s`.
    #[pyo3(signature = (timeout_s=1.0))]
    fn next_json(&self, py: Python<'_>, timeout_s: f64) -> PyResult<String> {
        let t = Duration::from_secs_f64(finite("timeout_s", timeout_s)?.max(0.0));
        let sub = &self.sub;
        let sample = py
            .allow_threads(|| sub.recv_timeout(t))
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?
            .ok_or_else(|| PyTimeoutError::new_err("timed out waiting for a diag"))?;
        let m: wire::DiagMsg = wire::decode(&sample.payload().to_bytes()).map_err(value_error)?;
        let mut v = serde_json::to_value(&m).map_err(value_error)?;
        // The rejections by reason, named.
        v["rejected_by_reason"] = wire::RejectReason::ALL
            .iter()
            .zip(&m.rejected)
            .map(|(r, n)| (format!("{r:?}"), serde_json::json!(n)))
            .collect::<serde_json::Map<_, _>>()
            .into();
        Ok(v.to_string())
    }
}

/// Validates a scenario file against its seed figures (and a measured log, when given): writes
/// report.md, metrics.json and the plots into `out`, returns the metrics as JSON text.
#[pyfunction]
#[pyo3(signature = (scenario, out, measured=None))]
fn validate_json(
    py: Python<'_>,
    scenario: PathBuf,
    out: PathBuf,
    measured: Option<PathBuf>,
) -> PyResult<String> {
    py.allow_threads(|| -> anyhow::Result<String> {
        let s = ScenarioFile::load(&scenario)?;
        let params = secv_sim::params_of(&s.load_vehicle()?)?;
        let log = match &measured {
            Some(p) => Some((p.as_path(), secv_schemas::measured::MeasuredLog::load(p)?)),
            None => None,
        };
        let m = secv_report::validate::validate(&s, params, log, &out, None)?;
        Ok(serde_json::to_string(&m)?)
    })
    .map_err(|e| value_error(format!("{e:#}")))
}

/// The extension module.
#[pymodule]
fn _secv(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("COLUMNS", columns())?;
    let sensor_columns = PyDict::new(m.py());
    for name in secv_schemas::sensors::SENSOR_NAMES {
        let cols: Vec<String> = secv_sim::sensor_csv::header(name)
            .split(',')
            .map(str::to_string)
            .collect();
        sensor_columns.set_item(name, cols)?;
    }
    m.add("SENSOR_COLUMNS", sensor_columns)?;
    m.add("SCHEMA_VERSION", SCHEMA_VERSION)?;
    m.add("VERSION", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<State>()?;
    m.add_class::<Sim>()?;
    m.add_class::<VecSim>()?;
    m.add_class::<Fleet>()?;
    m.add_class::<Command>()?;
    m.add_class::<RustController>()?;
    m.add_class::<SingleTrack>()?;
    m.add_class::<Vehicle>()?;
    m.add_class::<DiagReader>()?;
    m.add_function(wrap_pyfunction!(run_raw, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_names, m)?)?;
    m.add_function(wrap_pyfunction!(run_sensors_raw, m)?)?;
    m.add_function(wrap_pyfunction!(lqr, m)?)?;
    m.add_function(wrap_pyfunction!(validate_json, m)?)?;
    Ok(())
}
