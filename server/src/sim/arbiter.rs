//! How external commands compose with the built-in driver, and the command watchdog.
//!
//! The rules, in the order they are applied each tick:
//!
//! 1. Until a driver command arrives, the scenario's built-in driver drives (a controller that
//!    sends only wheels commands acts on top of it).
//! 2. `cmd/driver`: the newest driver command, from whichever controller, replaces the built-in
//!    driver (speed demand, steering-wheel angle, steering mode). It feeds the seed's powertrain
//!    controller and the steering geometry, as the built-in driver does.
//! 3. `cmd/wheels`, drive: every controller keeps its own latest wheels command. Per wheel, an
//!    `Override` replaces the powertrain controller's current (the controller in the lowest slot —
//!    the one that joined first — wins when two override the same wheel); every `Add` is then
//!    added on top, from all controllers. Added torques are turned into current through the
//!    motor's torque constant and the gear (`I = T / (kt·G)`), so that current and torque adds
//!    sum; an overriding torque stays a torque command with the adds (as torque) added to it.
//! 4. `cmd/wheels`, steering: a wheel-angle override replaces the steering geometry's angle for
//!    that wheel (lowest slot wins). A torque-vectoring controller therefore adds currents and
//!    leaves the steering alone; an active-rear-steer controller overrides axles 3-4 only.
//! 5. Watchdog: once a command stream has started, if no command at all arrives for longer than
//!    the watchdog (default 100 ms, counted in ticks of simulated time), every external command
//!    is dropped and the vehicle is brought to a controlled stop: target speed 0 through the
//!    speed controller, the last steering-wheel angle held (`Tripped`). The next command lifts
//!    the trip (`Fed`).
//! 6. After the scenario's duration the vehicle is held at rest the same way, whatever arrives.

use secv_schemas::scenario::SteeringMode;
use secv_schemas::vehicle::WHEELS;
use secv_schemas::wire::{Combine, Watchdog, WheelCmd, WheelDrive};

use super::driver::{DriverCommand, SpeedDemand};
use crate::model::{Drive, Inputs, Params};

/// Controllers the daemon tells apart at once.
pub const MAX_CONTROLLERS: usize = 16;

/// A validated external command, as the tick applies it (plain data, no allocation; kept
/// unboxed on purpose).
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)]
pub enum External {
    /// A driver command.
    Driver(DriverCommand),
    /// A wheels command.
    Wheels([WheelCmd; WHEELS]),
}

/// A change of the watchdog's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WatchdogChange {
    /// The stream went silent.
    Tripped,
    /// Commands arrive again.
    Recovered,
}

/// The composition state: each controller's latest command and the watchdog.
#[derive(Debug, Clone)]
pub struct Arbiter {
    watchdog_ticks: u64,
    driver: Option<DriverCommand>,
    wheels: [Option<[WheelCmd; WHEELS]>; MAX_CONTROLLERS],
    last_command_tick: Option<u64>,
    state: Watchdog,
    held_steering_wheel_rad: f64,
}

impl Arbiter {
    /// No external command yet; the watchdog trips after `watchdog_ticks` silent ticks.
    pub fn new(watchdog_ticks: u64) -> Self {
        Arbiter {
            watchdog_ticks,
            driver: None,
            wheels: [None; MAX_CONTROLLERS],
            last_command_tick: None,
            state: Watchdog::Idle,
            held_steering_wheel_rad: 0.0,
        }
    }

    /// Takes a command from controller `slot` arriving before tick `tick`.
    /// Returns a watchdog change when the command lifts a trip.
    pub fn accept(&mut self, tick: u64, slot: usize, cmd: &External) -> Option<WatchdogChange> {
        if slot >= MAX_CONTROLLERS {
            return None;
        }
        match cmd {
            External::Driver(d) => self.driver = Some(*d),
            External::Wheels(w) => self.wheels[slot] = Some(*w),
        }
        self.last_command_tick = Some(tick);
        let was = self.state;
        self.state = Watchdog::Fed;
        (was == Watchdog::Tripped).then_some(WatchdogChange::Recovered)
    }

    /// Forgets what controller `slot` asked (it left).
    pub fn release(&mut self, slot: usize) {
        if slot < MAX_CONTROLLERS {
            self.wheels[slot] = None;
        }
    }

    /// Watchdog state.
    pub fn watchdog(&self) -> Watchdog {
        self.state
    }

    /// Checks the watchdog at the start of tick `tick`.
    pub fn check(&mut self, tick: u64) -> Option<WatchdogChange> {
        let last = self.last_command_tick?;
        if self.state == Watchdog::Fed && tick.saturating_sub(last) > self.watchdog_ticks {
            self.state = Watchdog::Tripped;
            if let Some(d) = self.driver {
                self.held_steering_wheel_rad = d.steering_wheel_rad;
            }
            self.driver = None;
            self.wheels = [None; MAX_CONTROLLERS];
            return Some(WatchdogChange::Tripped);
        }
        None
    }

    /// Whether the built-in driver is in charge: no driver command has come (wheels commands
    /// alone act on top of the built-in driver) and the watchdog has not tripped.
    pub fn builtin_drives(&self) -> bool {
        self.driver.is_none() && self.state != Watchdog::Tripped
    }

    /// The driver command in force when the built-in driver is not in charge.
    pub fn driver_command(&self, mode: SteeringMode) -> DriverCommand {
        match (self.state, self.driver) {
            (Watchdog::Fed, Some(d)) => d,
            _ => stop_command(self.held_steering_wheel_rad, mode),
        }
    }

    /// Applies the wheels commands to the powertrain's inputs.
    pub fn compose(&self, inputs: &mut Inputs, params: &Params) {
        if self.state != Watchdog::Fed {
            return;
        }
        let amps_per_wheel_nm = 1.0 / (params.motor.torque_constant_nm_per_a * params.gear_ratio);
        for w in 0..WHEELS {
            let mut overridden: Option<Drive> = None;
            let mut steer: Option<f64> = None;
            let mut add_a = 0.0;
            for cmd in self.wheels.iter().flatten() {
                let c = cmd[w];
                if steer.is_none() {
                    steer = c.steer_rad;
                }
                match c.drive {
                    WheelDrive::None => {}
                    WheelDrive::CurrentA(i, Combine::Add) => add_a += i,
                    WheelDrive::TorqueNm(t, Combine::Add) => add_a += t * amps_per_wheel_nm,
                    WheelDrive::CurrentA(i, Combine::Override) => {
                        overridden = overridden.or(Some(Drive::CurrentA(i)));
                    }
                    WheelDrive::TorqueNm(t, Combine::Override) => {
                        overridden = overridden.or(Some(Drive::WheelTorqueNm(t)));
                    }
                }
            }
            let base = overridden.unwrap_or(inputs.drive[w]);
            inputs.drive[w] = match base {
                Drive::CurrentA(i) => Drive::CurrentA(i + add_a),
                Drive::WheelTorqueNm(t) => Drive::WheelTorqueNm(t + add_a / amps_per_wheel_nm),
            };
            if let Some(a) = steer {
                inputs.steer_rad[w] = a;
            }
        }
    }
}

/// Target speed zero with the steering held: the controlled stop.
pub fn stop_command(steering_wheel_rad: f64, mode: SteeringMode) -> DriverCommand {
    DriverCommand {
        speed: SpeedDemand::TargetMps(0.0),
        steering_wheel_rad,
        mode,
    }
}
