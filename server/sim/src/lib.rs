//! A scenario made runnable: the vehicle model, its powertrain controller and its built-in
//! driver, stepped at a fixed rate. The same `Sim` serves the offline `run` and (later) the
//! daemon's loop; it allocates only when it is built.

pub mod arbiter;
pub mod check;
pub mod course;
pub mod csv;
pub mod driver;
pub mod fleet;
pub mod ground;
pub mod line;
pub mod params;
pub mod path;
pub mod sensor_csv;
pub mod world;

pub use secv_model as model;
pub use secv_sensors as sensors;

use secv_schemas::scenario::{Maneuver, ScenarioFile};
use secv_schemas::vehicle::VehicleFile;

use secv_schemas::SCHEMA_VERSION;
use secv_schemas::wire::{StateMsg, VehicleSummary, WheelState};

use crate::model::{Inputs, Params, Vehicle};
use arbiter::{Arbiter, External, WatchdogChange};
use course::Course;
pub use driver::Pose;
use driver::{Driver, DriverCommand, Powertrain, SpeedGains, Steer, SteerProgram};
use path::Path;
use std::sync::Arc;

/// How a simulation is stepped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepConfig {
    /// Tick rate, Hz (1000 for the SECV daemon).
    pub rate_hz: f64,
    /// Integration sub-steps per tick.
    pub substeps: u32,
    /// Simulated time the vehicle settles on its suspension before t = 0, s.
    pub settle_s: f64,
}

impl StepConfig {
    /// The daemon's configuration: 1 kHz, one semi-implicit Euler step per tick, 2 s of settling.
    ///
    /// One step of 1 ms is enough: the stiffest mode, wheel hop on the 21.29 N/mm tire (about
    /// 25 Hz), has ω·dt ≈ 0.16, well inside the semi-implicit scheme's stability limit of 2, and the
    /// tread-deflection slip states are integrated implicitly. Two sub-steps of 0.5 ms change the
    /// peak yaw rate, lateral acceleration and tire forces of the shipped manoeuvres (J-turn,
    /// fishhook, sine with dwell, slalom, step steer) by less than 0.1 % at twice the cost.
    pub const SECV_1KHZ: StepConfig = StepConfig {
        rate_hz: 1000.0,
        substeps: 1,
        settle_s: 2.0,
    };

    /// Tick length, s.
    pub fn dt_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
}

/// Spacing of the points of generated paths, m.
const PATH_STEP_M: f64 = 0.02;

/// One running scenario.
#[derive(Debug, Clone)]
pub struct Sim {
    vehicle: Vehicle,
    powertrain: Powertrain,
    driver: Driver,
    config: StepConfig,
    tick: u64,
    last_command: DriverCommand,
    last_inputs: Inputs,
    /// Ticks the scenario lasts (its duration at the tick rate, worked out once).
    duration_ticks: u64,
    /// Shared by a fleet's copies of one simulation (a thousand vehicles read one course, hot in
    /// cache, instead of a thousand copies of it: its cones' loads were 54 % of a fleet tick's
    /// own time at N = 1000).
    course: Option<Arc<Course>>,
    /// The course's cones in the order of their x (ties by index), shared as the course is:
    /// the cone check reads only those within reach along x.
    cones_by_x: Arc<ConeOrder>,
    /// Where in that order the last tick's window began (the vehicle moves a few millimetres a
    /// tick, so the next window begins there or a cone or two away).
    cone_from: usize,
    /// How far from the mass centre a cone can touch the body, m (`course::footprint_reach_m` of
    /// the vehicle's box, worked out once).
    cone_reach_m: f64,
    /// Time each cone was first struck, by cone index.
    struck_s: Vec<Option<f64>>,
    strikes: u32,
    arbiter: Arbiter,
    /// What it was built from, when it was built from files (for the tape).
    source: Option<std::sync::Arc<secv_schemas::tape::TapeWorld>>,
    /// The vehicle's sensors, when the scenario fits them (boxed: most runs have none).
    sensors: Option<Box<crate::sensors::Sensors>>,
    /// Driven by external controllers only (a fleet's `external = true`): with no driver
    /// command in force it stands braked instead of following its manoeuvre.
    external_only: bool,
}

/// A course's cones in the order of their x, ties by index: their indices, and their x in
/// that order (read without going through the index).
#[derive(Debug, Default)]
struct ConeOrder {
    index: Vec<u32>,
    x: Vec<f64>,
}

impl ConeOrder {
    /// Where in the order the cones at or beyond `lo` along x begin: `x.partition_point(|&x| x
    /// < lo)`, found by moving from `from`, where the last search ended.
    fn start_at(&self, lo: f64, from: usize) -> usize {
        let x = &self.x;
        // The search's own test (not `c >= lo` for its opposite: a cone not a number is
        // neither below nor at or beyond). A bound not a number has nothing below it.
        let below = |c: f64| c < lo;
        let mut k = from.min(x.len());
        while k > 0 && !below(x[k - 1]) {
            k -= 1;
        }
        while k < x.len() && below(x[k]) {
            k += 1;
        }
        k
    }
}

/// A course's cones in the order of their x, ties by index.
fn cones_by_x(course: &Course) -> Arc<ConeOrder> {
    let mut index: Vec<u32> = (0..course.cones.len() as u32).collect();
    // A stable sort: cones of one x keep the order of their indices.
    index.sort_by(|&a, &b| course.cones[a as usize][0].total_cmp(&course.cones[b as usize][0]));
    let x = index.iter().map(|&i| course.cones[i as usize][0]).collect();
    Arc::new(ConeOrder { index, x })
}

/// Cone strikes one tick can report.
pub const MAX_STRIKES_PER_TICK: usize = 4;

/// What happened during one tick, for the daemon's `event` key.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepEvents {
    /// Cones first struck this tick (the first few, by index).
    pub cones_hit: [Option<u32>; MAX_STRIKES_PER_TICK],
    /// A watchdog change at the start of this tick.
    pub watchdog: Option<WatchdogChange>,
    /// The scenario's duration ran out with this tick.
    pub scenario_end: bool,
}

/// Default command watchdog, s.
pub const DEFAULT_WATCHDOG_S: f64 = 0.1;

/// A cone strike: which cone, and when.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConeStrike {
    /// Index into the course's cones.
    pub cone: usize,
    /// Time of the first contact, s.
    pub t_s: f64,
}

impl Sim {
    /// Builds the simulation of a scenario with its vehicle, settled at the origin.
    pub fn new(scenario: &ScenarioFile, params: Params, config: StepConfig) -> Self {
        Sim::new_at(scenario, params, config, Pose::default())
    }

    /// [`Sim::new`] with the vehicle starting at `start` instead of the origin, its manoeuvre's
    /// course laid out from there (a fleet's vehicle).
    pub fn new_at(
        scenario: &ScenarioFile,
        params: Params,
        config: StepConfig,
        start: Pose,
    ) -> Self {
        let dt = config.dt_s();
        let mut vehicle = Vehicle::settled(
            params,
            scenario.road.mu,
            config.substeps,
            dt,
            config.settle_s,
        );
        if !start.is_origin() {
            vehicle.place(start.x_m, start.y_m, start.yaw_rad);
        }
        if !scenario.ground.is_flat() {
            let track_m = 2.0 * vehicle.params().wheel_y_m[0].abs();
            let g = ground::ground_of(&scenario.ground, track_m, vehicle.params().tire_radius_m);
            vehicle.put_on_ground(std::sync::Arc::new(g), dt, config.settle_s);
        }
        let mode = scenario.steering.mode;
        let width_m = vehicle.params().body_size_m[1];
        let line = course::DriverLine::new(scenario.driver.lane_use, mode, vehicle.params());
        let straight = || Path::straight(-1.0, 1000.0, PATH_STEP_M);
        let program = |program: SteerProgram| {
            (
                Steer::Program {
                    path: straight(),
                    program,
                },
                None,
                None,
            )
        };
        let (steer, end_m, course) = match &scenario.maneuver {
            Maneuver::Straight { length_m } => (
                Steer::Follow(Path::straight(-1.0, length_m + 20.0, PATH_STEP_M)),
                Some(*length_m),
                None,
            ),
            Maneuver::ConstantRadius {
                radius_m,
                direction,
            } => (
                Steer::Follow(Path::circle(*radius_m, direction.sign(), PATH_STEP_M)),
                None,
                None,
            ),
            Maneuver::StepSteer {
                steering_wheel_deg,
                at_s,
            } => program(SteerProgram::Step {
                at_s: *at_s,
                angle_rad: steering_wheel_deg.to_radians(),
            }),
            Maneuver::JTurn {
                steering_wheel_deg,
                at_s,
                rate_deg_s,
            } => program(SteerProgram::Ramp {
                at_s: *at_s,
                angle_rad: steering_wheel_deg.to_radians(),
                rate_radps: rate_deg_s.to_radians(),
            }),
            Maneuver::Fishhook {
                steering_wheel_deg,
                at_s,
                rate_deg_s,
                dwell_s,
            } => program(SteerProgram::Fishhook {
                at_s: *at_s,
                angle_rad: steering_wheel_deg.to_radians(),
                rate_radps: rate_deg_s.to_radians(),
                dwell_s: *dwell_s,
            }),
            Maneuver::SineWithDwell {
                amplitude_deg,
                frequency_hz,
                dwell_s,
                at_s,
            } => program(SteerProgram::SineWithDwell {
                at_s: *at_s,
                amplitude_rad: amplitude_deg.to_radians(),
                frequency_hz: *frequency_hz,
                dwell_s: *dwell_s,
            }),
            m @ Maneuver::DoubleLaneChange { run_out_m, .. } => {
                match course::of_double_lane_change(m, width_m, line)
                    .map(|c| c.with_run_out(*run_out_m))
                {
                    Some(c) => (Steer::Follow(c.path.clone()), Some(c.end_m), Some(c)),
                    // (Not reached: a double lane change always lays out its course.)
                    None => (Steer::Follow(straight()), None, None),
                }
            }
            Maneuver::Slalom {
                cone_spacing_m,
                cones,
                amplitude_m,
                run_up_m,
            } => {
                let c = course::slalom(*cone_spacing_m, *cones, *amplitude_m, *run_up_m);
                (Steer::Follow(c.path.clone()), Some(c.end_m), Some(c))
            }
        };
        let mut driver = Driver::new(&scenario.driver, steer, mode, end_m);
        driver.set_frame(start);
        let powertrain = Powertrain::new(
            SpeedGains::from_scenario(&scenario.driver),
            scenario.driver.powertrain,
        );
        let last_command = DriverCommand {
            speed: driver::SpeedDemand::Throttle(0.0),
            steering_wheel_rad: 0.0,
            mode,
        };
        let cone_reach_m = {
            let p = vehicle.params();
            let [len, wid, _] = p.body_size_m;
            course::footprint_reach_m(p.body_front_x_m, len, wid)
        };
        Sim {
            vehicle,
            powertrain,
            driver,
            config,
            tick: 0,
            last_command,
            last_inputs: Inputs::ZERO,
            duration_ticks: (scenario.duration_s * config.rate_hz).round() as u64,
            struck_s: vec![None; course.as_ref().map_or(0, |c| c.cones.len())],
            cones_by_x: course.as_ref().map_or_else(Arc::default, cones_by_x),
            cone_from: 0,
            course: course.map(Arc::new),
            cone_reach_m,
            strikes: 0,
            arbiter: Arbiter::new((DEFAULT_WATCHDOG_S * config.rate_hz).round() as u64),
            source: None,
            sensors: None,
            external_only: false,
        }
    }

    /// Moves a simulation built at the origin to start at `start`, its course laid out from
    /// there: what [`Sim::new_at`] builds, for a copy of one built at the origin. Only before
    /// the first tick, and only on a ground without heights (where the wheels would land on
    /// other heights); `Err` says why not.
    pub fn place_at(&mut self, start: Pose) -> Result<(), String> {
        if self.tick != 0 {
            return Err(format!("a vehicle is placed at tick 0, not {}", self.tick));
        }
        if self.vehicle.ground().is_some_and(|g| g.has_heights()) {
            return Err("a ground with heights: build it in place with Sim::new_at".into());
        }
        if self.driver.frame().is_some() {
            return Err("the vehicle was placed already".into());
        }
        self.vehicle.place(start.x_m, start.y_m, start.yaw_rad);
        self.driver.set_frame(start);
        Ok(())
    }

    /// An impulse on the body (world x, y; N·s) at the world point `at`: a fleet's contact
    /// between bodies (see [`Vehicle::apply_impulse`]).
    pub fn push_body(&mut self, impulse: [f64; 2], at: [f64; 2]) {
        self.vehicle.apply_impulse(impulse, at);
    }

    /// Makes it driven by external controllers only (see [`Sim::external_only`]).
    pub fn set_external_only(&mut self, on: bool) {
        self.external_only = on;
    }

    /// Whether only external controllers drive it: with none in force it stands braked.
    pub fn external_only(&self) -> bool {
        self.external_only
    }

    /// Fits the sensors of `config` (resolved from the scenario: see
    /// `ScenarioFile::sensors_config`), refusing a sensor faster than the tick rate.
    pub fn fit_sensors(
        &mut self,
        path: &std::path::Path,
        config: Option<secv_schemas::sensors::SensorsConfig>,
    ) -> Result<(), secv_schemas::LoadError> {
        if let Some(c) = &config {
            c.check_rates(path, self.config.rate_hz)?;
        }
        self.sensors = config.map(|c| Box::new(crate::sensors::Sensors::new(&c)));
        Ok(())
    }

    /// A start other than the scenario's: the vehicle moved across and turned from its start
    /// (`dy_m`, `dyaw_rad`), already rolling at `speed_mps`, on a road of friction `mu`. Only
    /// before the first tick, and only on a ground without heights; `Err` says why not.
    pub fn vary_start(
        &mut self,
        dy_m: f64,
        dyaw_rad: f64,
        speed_mps: f64,
        mu: f64,
    ) -> Result<(), String> {
        if self.tick != 0 {
            return Err(format!(
                "the start can be varied at tick 0, not {}",
                self.tick
            ));
        }
        for (name, v, lo, hi) in [
            ("dy_m", dy_m, -10.0, 10.0),
            ("dyaw_rad", dyaw_rad, -1.0, 1.0),
            ("speed_mps", speed_mps, 0.0, 20.0),
            ("mu", mu, 0.05, 2.0),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(format!("{name} is {v}: must lie within {lo}..={hi}"));
            }
        }
        if !self.vehicle.shift_start(0.0, dy_m, dyaw_rad, speed_mps) {
            return Err("a ground with heights: the start stays the scenario's".into());
        }
        self.vehicle.set_mu(mu);
        Ok(())
    }

    /// How far the mass centre lies from the path the scenario's driver follows (or, for an
    /// open-loop manoeuvre, the straight line it starts on), m.
    pub fn distance_from_path_m(&self) -> f64 {
        let s = self.vehicle.state();
        self.driver
            .distance_from_path_m([s.position_m.x, s.position_m.y])
    }

    /// The sensors, if the scenario fits them.
    pub fn sensors(&self) -> Option<&crate::sensors::Sensors> {
        self.sensors.as_deref()
    }

    /// What the sensors published at the last tick (nothing without sensors).
    pub fn published(&self) -> crate::sensors::Published {
        self.sensors
            .as_deref()
            .map(|s| *s.published())
            .unwrap_or_default()
    }

    /// Simulated time, ns: the tick times the tick's whole period in ns (what the state message
    /// and the sensors' stamps carry).
    fn sim_time_ns(&self) -> u64 {
        self.tick * (1e9 / self.config.rate_hz).round() as u64
    }

    /// What the vehicle's sensors read now (see `secv_sensors::Truth`).
    pub fn truth(&self) -> crate::sensors::Truth {
        let v = &self.vehicle;
        let s = v.state();
        let o = v.outputs();
        crate::sensors::Truth {
            t_ns: self.sim_time_ns(),
            position_m: [s.position_m.x, s.position_m.y, s.position_m.z],
            attitude_rad: [s.attitude_rad.x, s.attitude_rad.y, s.attitude_rad.z],
            velocity_mps: [s.velocity_mps.x, s.velocity_mps.y, s.velocity_mps.z],
            rate_radps: [s.rate_radps.x, s.rate_radps.y, s.rate_radps.z],
            specific_force_mps2: o.accel_mps2,
            spin_radps: s.spin_radps,
            steer_rad: s.steer_rad,
            current_a: o.current_a,
        }
    }

    /// Sets the command watchdog, s (rounded to whole ticks).
    pub fn set_watchdog_s(&mut self, watchdog_s: f64) {
        self.arbiter = Arbiter::new((watchdog_s * self.config.rate_hz).round().max(1.0) as u64);
    }

    /// Takes a validated external command from controller `slot`, applied from the next tick on.
    pub fn accept(&mut self, slot: usize, cmd: &External) -> arbiter::Accepted {
        self.arbiter.accept(self.tick, slot, cmd)
    }

    /// Forgets controller `slot`'s commands (its token went); a watchdog change when it had
    /// commands in force.
    pub fn release(&mut self, slot: usize) -> Option<WatchdogChange> {
        self.arbiter.release(slot)
    }

    /// The command arbiter and watchdog.
    pub fn arbiter(&self) -> &Arbiter {
        &self.arbiter
    }

    /// Whether the scenario's duration has run out (the vehicle is then held at rest).
    pub fn scenario_done(&self) -> bool {
        self.tick >= self.duration_ticks()
    }

    /// Loads a scenario file and its vehicle and builds the simulation.
    pub fn load(path: &std::path::Path, config: StepConfig) -> Result<Self, anyhow::Error> {
        Sim::from_world(&world::world_of(path)?, config)
    }

    /// Advances one tick: the built-in driver, or the external commands the arbiter holds.
    pub fn step(&mut self) -> StepEvents {
        let dt = self.config.dt_s();
        let t = self.time_s();
        let mut events = StepEvents {
            watchdog: self.arbiter.check(self.tick),
            ..StepEvents::default()
        };
        let done = self.scenario_done();
        let cmd = if done {
            arbiter::stop_command(self.last_command.steering_wheel_rad, self.last_command.mode)
        } else if self.arbiter.builtin_drives() && !self.external_only {
            self.driver.command(t, &self.vehicle, dt)
        } else {
            self.arbiter.driver_command(self.last_command.mode)
        };
        let mut inputs = self.powertrain.inputs(&cmd, &self.vehicle, dt);
        if !done {
            self.arbiter.compose(&mut inputs, self.vehicle.params());
        }
        self.vehicle.step(&inputs, dt);
        self.last_command = cmd;
        self.last_inputs = inputs;
        self.tick += 1;
        if self.sensors.is_some() {
            let truth = self.truth();
            if let Some(sensors) = self.sensors.as_mut() {
                sensors.tick(&truth);
            }
        }
        self.check_cones(&mut events);
        events.scenario_end = self.tick == self.duration_ticks();
        events
    }

    /// Marks every cone the body's footprint touches now (each counts once).
    fn check_cones(&mut self, events: &mut StepEvents) {
        // (A fleet's external vehicle drives no course of its own: the cones it passes are
        // another's, which the convoy's report checks.)
        if self.external_only {
            return;
        }
        let Some(course) = &self.course else { return };
        let p = self.vehicle.params();
        let s = self.vehicle.state();
        let ([x, y], yaw) = self
            .driver
            .to_frame([s.position_m.x, s.position_m.y], s.attitude_rad.z);
        let pose = [x, y, yaw];
        let [len, wid, _] = p.body_size_m;
        let t = self.tick as f64 / self.config.rate_hz;
        // The heading's sine and cosine only once a cone is within reach (most ticks none is).
        let mut turned: Option<(f64, f64)> = None;
        let reach = self.cone_reach_m;
        // Only the cones within reach along x can be within reach: those between `lo` and `hi`
        // (a micrometre wider, so that no cone the distance test below would pass is left out
        // by rounding), found by their order along x.
        let (lo, hi) = (pose[0] - (reach + 1e-6), pose[0] + (reach + 1e-6));
        let order = &*self.cones_by_x;
        let start = order.start_at(lo, self.cone_from);
        self.cone_from = start;
        // The cones struck this tick are reported in the order of their indices, the first few:
        // the least indices, kept sorted as they come.
        let mut first = [u32::MAX; MAX_STRIKES_PER_TICK];
        for &i in &order.index[start..] {
            let cone = course.cones[i as usize];
            if cone[0] > hi {
                break;
            }
            let (dx, dy) = (cone[0] - pose[0], cone[1] - pose[1]);
            if dx * dx + dy * dy > reach * reach || self.struck_s[i as usize].is_some() {
                continue;
            }
            let (sin, cos) = *turned.get_or_insert_with(|| pose[2].sin_cos());
            if course::footprint_hits_turned(pose, sin, cos, p.body_front_x_m, len, wid, cone) {
                self.struck_s[i as usize] = Some(t);
                self.strikes += 1;
                let mut k = i;
                for slot in &mut first {
                    if k < *slot {
                        std::mem::swap(&mut k, slot);
                    }
                }
            }
        }
        for (slot, &i) in events.cones_hit.iter_mut().zip(&first) {
            *slot = (i != u32::MAX).then_some(i);
        }
    }

    /// The state message of the current tick (what `secv/<id>/state` carries).
    pub fn state_msg(&self) -> StateMsg {
        let v = &self.vehicle;
        let s = v.state();
        let o = v.outputs();
        StateMsg {
            schema: SCHEMA_VERSION,
            tick: self.tick,
            sim_time_ns: self.sim_time_ns(),
            position_m: [s.position_m.x, s.position_m.y, s.position_m.z],
            attitude_rad: [s.attitude_rad.x, s.attitude_rad.y, s.attitude_rad.z],
            velocity_mps: [s.velocity_mps.x, s.velocity_mps.y, s.velocity_mps.z],
            rate_radps: [s.rate_radps.x, s.rate_radps.y, s.rate_radps.z],
            accel_mps2: o.accel_mps2,
            wheels: std::array::from_fn(|w| WheelState {
                steer_rad: s.steer_rad[w],
                spin_radps: s.spin_radps[w],
                slip_ratio: o.slip_ratio[w],
                slip_angle_rad: o.slip_angle_rad[w],
                fx_n: o.fx_n[w],
                fy_n: o.fy_n[w],
                fz_n: o.fz_n[w],
                mz_nm: o.mz_nm[w],
                current_a: o.current_a[w],
                torque_nm: o.wheel_torque_nm[w],
                travel_m: o.travel_m[w],
                ground_z_m: o.ground_z_m[w],
                mu: o.mu[w],
            }),
            steering_wheel_rad: self.last_command.steering_wheel_rad,
            watchdog: self.arbiter.watchdog(),
            scenario_done: self.scenario_done(),
        }
    }

    /// The cone course, for manoeuvres that have one.
    pub fn course(&self) -> Option<&Course> {
        self.course.as_deref()
    }

    /// Cones struck so far, in cone order.
    pub fn cone_strikes(&self) -> impl Iterator<Item = ConeStrike> + '_ {
        self.struck_s
            .iter()
            .enumerate()
            .filter_map(|(cone, t)| t.map(|t_s| ConeStrike { cone, t_s }))
    }

    /// Number of cones struck so far.
    pub fn cones_struck(&self) -> u32 {
        self.strikes
    }

    /// Ticks taken since t = 0.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time, s.
    pub fn time_s(&self) -> f64 {
        self.tick as f64 / self.config.rate_hz
    }

    /// Ticks the scenario lasts.
    pub fn duration_ticks(&self) -> u64 {
        self.duration_ticks
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// Steps the vehicle by the model's readable reference step instead of the fast one (see
    /// [`Vehicle::use_reference_step`]).
    pub fn use_reference_step(&mut self, on: bool) {
        self.vehicle.use_reference_step(on);
    }

    /// What it was built from, when that was recorded ([`Sim::set_source`]).
    pub fn source(&self) -> Option<&std::sync::Arc<secv_schemas::tape::TapeWorld>> {
        self.source.as_ref()
    }

    /// Keeps what it was built from, for the tape.
    pub fn set_source(&mut self, world: std::sync::Arc<secv_schemas::tape::TapeWorld>) {
        self.source = Some(world);
    }

    /// The built-in driver.
    pub fn driver(&self) -> &Driver {
        &self.driver
    }

    /// The model inputs of the last tick (after composition with external commands).
    pub fn last_inputs(&self) -> &Inputs {
        &self.last_inputs
    }

    /// The last driver command applied.
    pub fn last_command(&self) -> &DriverCommand {
        &self.last_command
    }

    /// The step configuration.
    pub fn config(&self) -> StepConfig {
        self.config
    }
}

/// The model parameters of a vehicle file, loading its tire tables when it uses them.
pub fn params_of(vehicle: &VehicleFile) -> Result<Params, anyhow::Error> {
    let tables = vehicle.load_tire_tables()?;
    params::params_from(vehicle, tables).map_err(anyhow::Error::msg)
}

/// The figures of a vehicle a controller designer needs, from the model's own parameters: axle
/// positions, static loads, and cornering stiffness read off the tire model at those loads.
pub fn vehicle_summary(p: &Params, mu: f64, rate_hz: f64) -> VehicleSummary {
    let loads = p.static_wheel_loads_n();
    let axle =
        |f: &dyn Fn(usize) -> f64| -> [f64; 4] { std::array::from_fn(|a| f(2 * a) + f(2 * a + 1)) };
    let fz_nominal = loads.iter().sum::<f64>() / loads.len() as f64;
    VehicleSummary {
        mass_kg: p.total_kg,
        yaw_inertia_kgm2: p.inertia_kgm2[2],
        axle_x_m: std::array::from_fn(|a| p.wheel_x_m[2 * a]),
        track_m: std::array::from_fn(|a| p.wheel_y_m[2 * a] - p.wheel_y_m[2 * a + 1]),
        static_axle_load_n: axle(&|w| loads[w]),
        axle_cornering_stiffness_n_per_rad: axle(&|w| p.tire.stiffnesses(loads[w], mu).1),
        mu,
        rolling_radius_m: p.tire_radius_m - fz_nominal / p.tire_k_n_per_m / 3.0,
        torque_constant_nm_per_a: p.motor.torque_constant_nm_per_a,
        gear_ratio: p.gear_ratio,
        max_current_a: p.motor.max_current_a,
        steering_gear_ratio: p.steering.gear_ratio,
        max_wheel_angle_rad: p.actuators.max_angle_rad,
        rate_hz,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::expect_used)]
    use super::*;

    /// The window's start found from the last one is the binary search's, wherever the last
    /// one was: cones of equal x, both zeros, a cone not a number (sorted last), bounds of
    /// either infinity and not a number, bounds that jump far as well as creep.
    #[test]
    fn the_cone_cursor_finds_the_binary_searchs_start() {
        let x = vec![
            -3.0,
            -1.0,
            -0.0,
            0.0,
            0.0,
            0.5,
            0.5,
            0.5,
            2.0,
            7.0,
            f64::NAN,
        ];
        let order = ConeOrder {
            index: (0..x.len() as u32).collect(),
            x,
        };
        let mut bounds = vec![f64::NEG_INFINITY, f64::INFINITY, f64::NAN, -0.0, 0.0, 8.0];
        // Creeping up and down, and jumping by a pseudo-random sequence.
        bounds.extend((0..200).map(|k| -4.0 + 0.05 * f64::from(k)));
        bounds.extend((0..200).map(|k| 6.0 - 0.05 * f64::from(k)));
        let mut r = 12345_u32;
        bounds.extend((0..200).map(|_| {
            r = r.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            f64::from(r >> 16) / 65536.0 * 12.0 - 5.0
        }));
        let mut from = 0;
        for (k, &lo) in bounds.iter().enumerate() {
            let expected = order.x.partition_point(|&c| c < lo);
            for start in 0..=order.x.len() + 1 {
                assert_eq!(
                    order.start_at(lo, start),
                    expected,
                    "bound {lo} from {start}"
                );
            }
            from = order.start_at(lo, from);
            assert_eq!(from, expected, "bound {k}: {lo}");
        }
    }

    /// The cone check reads only the cones within reach along x, and reports a tick's strikes
    /// by their indices: every tick of a double lane change driven too fast to stay in its
    /// lanes gives the strikes a check of every cone in the order of their indices gives.
    #[test]
    fn the_cone_window_finds_what_a_scan_of_every_cone_finds() {
        let file =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/dlc-2kmh.toml");
        let text = std::fs::read_to_string(&file)
            .unwrap_or_default()
            .replace("speed_kmh = 2.0", "speed_kmh = 14.0");
        let world = world::world_of_text(&file, text).expect("the scenario");
        let mut sim = Sim::from_world(&world, StepConfig::SECV_1KHZ).expect("the simulation");
        let course = sim.course.clone().expect("a course");
        let mut struck_total = 0;
        for _ in 0..12_000 {
            let before = sim.struck_s.clone();
            let strikes = sim.strikes;
            let events = sim.step();
            // Every cone, in the order of its index, as the check did before it had a window.
            let s = sim.vehicle.state();
            let ([x, y], yaw) = sim
                .driver
                .to_frame([s.position_m.x, s.position_m.y], s.attitude_rad.z);
            let p = sim.vehicle.params();
            let [len, wid, _] = p.body_size_m;
            let reach = sim.cone_reach_m;
            let (sin, cos) = yaw.sin_cos();
            let hits: Vec<u32> = (0..course.cones.len())
                .filter(|&i| {
                    let c = course.cones[i];
                    let (dx, dy) = (c[0] - x, c[1] - y);
                    dx * dx + dy * dy <= reach * reach
                        && before[i].is_none()
                        && course::footprint_hits_turned(
                            [x, y, yaw],
                            sin,
                            cos,
                            p.body_front_x_m,
                            len,
                            wid,
                            c,
                        )
                })
                .map(|i| i as u32)
                .collect();
            assert_eq!(
                sim.strikes - strikes,
                hits.len() as u32,
                "tick {}",
                sim.tick
            );
            let expected: Vec<Option<u32>> = (0..MAX_STRIKES_PER_TICK)
                .map(|k| hits.get(k).copied())
                .collect();
            assert_eq!(events.cones_hit.to_vec(), expected, "tick {}", sim.tick);
            struck_total += hits.len();
        }
        // The test can fail: cones were struck (one a tick, here).
        assert!(struck_total >= 4, "{struck_total} cones struck");

        // Six cones under the body at once, laid out so that their order along x is not their
        // indices' (x falls as the index rises): one tick strikes all six and reports the four
        // of least index, in order.
        let mut sim = Sim::from_world(&world, StepConfig::SECV_1KHZ).expect("the simulation");
        let mut crowded = (*course).clone();
        let first = crowded.cones.len() as u32;
        let s = sim.vehicle.state();
        for k in 0..6 {
            crowded.cones.push([
                s.position_m.x + 0.05 - 0.02 * k as f64,
                s.position_m.y + 0.01 * k as f64,
            ]);
        }
        sim.cones_by_x = cones_by_x(&crowded);
        sim.struck_s = vec![None; crowded.cones.len()];
        sim.course = Some(Arc::new(crowded));
        let events = sim.step();
        assert_eq!(sim.strikes, 6);
        assert_eq!(
            events.cones_hit,
            [
                Some(first),
                Some(first + 1),
                Some(first + 2),
                Some(first + 3)
            ]
        );
    }
}
