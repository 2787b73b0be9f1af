//! A scenario made runnable: the vehicle model, its powertrain controller and its built-in
//! driver, stepped at a fixed rate. The same `Sim` serves the offline `run` and (later) the
//! daemon's loop; it allocates only when it is built.

pub mod driver;
pub mod path;

use secv_schemas::scenario::{Maneuver, ScenarioFile};
use secv_schemas::vehicle::VehicleFile;

use crate::model::{Inputs, Params, Vehicle};
use driver::{Driver, DriverCommand, Powertrain, SpeedGains, Steer};
use path::Path;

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
    /// The daemon's configuration: 1 kHz, two sub-steps of 0.5 ms, 2 s of settling.
    pub const SECV_1KHZ: StepConfig = StepConfig {
        rate_hz: 1000.0,
        substeps: 2,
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
    duration_s: f64,
}

impl Sim {
    /// Builds the simulation of a scenario with its vehicle, settled at the origin.
    pub fn new(scenario: &ScenarioFile, params: Params, config: StepConfig) -> Self {
        let dt = config.dt_s();
        let vehicle = Vehicle::settled(
            params,
            scenario.road.mu,
            config.substeps,
            dt,
            config.settle_s,
        );
        let mode = scenario.steering.mode;
        let (steer, end_m) = match &scenario.maneuver {
            Maneuver::Straight { length_m } => (
                Steer::Follow(Path::straight(-1.0, length_m + 20.0, PATH_STEP_M)),
                Some(*length_m),
            ),
            Maneuver::ConstantRadius {
                radius_m,
                direction,
            } => (
                Steer::Follow(Path::circle(*radius_m, direction.sign(), PATH_STEP_M)),
                None,
            ),
            Maneuver::StepSteer {
                steering_wheel_deg,
                at_s,
            } => (
                Steer::StepAfter {
                    path: Path::straight(-1.0, 1000.0, PATH_STEP_M),
                    at_s: *at_s,
                    steering_wheel_rad: steering_wheel_deg.to_radians(),
                },
                None,
            ),
        };
        let driver = Driver::new(&scenario.driver, steer, mode, end_m);
        let powertrain = Powertrain::new(SpeedGains::from_scenario(&scenario.driver));
        let last_command = DriverCommand {
            speed: driver::SpeedDemand::Throttle(0.0),
            steering_wheel_rad: 0.0,
            mode,
        };
        Sim {
            vehicle,
            powertrain,
            driver,
            config,
            tick: 0,
            last_command,
            last_inputs: Inputs::ZERO,
            duration_s: scenario.duration_s,
        }
    }

    /// Loads a scenario file and its vehicle and builds the simulation.
    pub fn load(path: &std::path::Path, config: StepConfig) -> Result<Self, anyhow::Error> {
        let scenario = ScenarioFile::load(path)?;
        let vehicle = scenario.load_vehicle()?;
        let params = params_of(&vehicle)?;
        Ok(Sim::new(&scenario, params, config))
    }

    /// Advances one tick with the built-in driver.
    pub fn step(&mut self) {
        let dt = self.config.dt_s();
        let t = self.time_s();
        let cmd = self.driver.command(t, &self.vehicle, dt);
        let inputs = self.powertrain.inputs(&cmd, &self.vehicle, dt);
        self.vehicle.step(&inputs, dt);
        self.last_command = cmd;
        self.last_inputs = inputs;
        self.tick += 1;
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
        (self.duration_s * self.config.rate_hz).round() as u64
    }

    /// The vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The built-in driver.
    pub fn driver(&self) -> &Driver {
        &self.driver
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
    Params::new(vehicle, tables).map_err(anyhow::Error::msg)
}
