//! How external commands compose with the built-in driver, and the command watchdog.
//!
//! The rules, in the order they are applied each tick:
//!
//! 1. Until a driver command arrives, the scenario's built-in driver drives (a controller that
//!    sends only wheels commands acts on top of it).
//! 2. `cmd/driver`: a driver command replaces the built-in driver (speed demand, steering-wheel
//!    angle, steering mode). It feeds the seed's powertrain controller and the steering geometry,
//!    as the built-in driver does. One controller owns the driver at a time: the first whose
//!    driver command is accepted; another's is rejected (`RejectReason::Owner`) while the owner's
//!    command is in force. Takeover: once the owner's command is released (it went silent for
//!    the watchdog, or its token went), the next driver command from anyone takes the driver.
//! 3. `cmd/wheels`, drive: every controller keeps its own latest wheels command. Per wheel, an
//!    `Override` replaces the powertrain controller's current (the controller in the lowest slot —
//!    the one that joined first — wins when two override the same wheel); every `Add` is then
//!    added on top, from all controllers. Added torques are turned into current through the
//!    motor's torque constant and the gear (`I = T / (kt·G)`), so that current and torque adds
//!    sum; an overriding torque stays a torque command with the adds (as torque) added to it.
//! 4. `cmd/wheels`, steering: a wheel-angle override replaces the steering geometry's angle for
//!    that wheel (lowest slot wins). A torque-vectoring controller therefore adds currents and
//!    leaves the steering alone; an active-rear-steer controller overrides axles 3-4 only.
//! 5. Watchdog, per controller: when a controller sends nothing for longer than the watchdog
//!    (default 100 ms, counted in ticks of simulated time), or its liveliness token goes, its
//!    commands are released and the others' stay (`Tripped` until the next accepted command,
//!    which lifts it: `Recovered`). If it owned the driver, the vehicle is brought to a
//!    controlled stop: target speed 0 through the speed controller, the last steering-wheel
//!    angle held, and no wheels command applied, until a driver command takes over.
//! 6. After the scenario's duration the vehicle is held at rest the same way, whatever arrives.

use secv_schemas::scenario::SteeringMode;
use secv_schemas::vehicle::WHEELS;
use secv_schemas::wire::{Combine, Watchdog, WheelCmd, WheelDrive};

use super::driver::{DriverCommand, SpeedDemand};
use crate::model::{Drive, Inputs, Params};

/// Controllers the daemon tells apart at once.
pub const MAX_CONTROLLERS: usize = 16;

// (The arbiter keeps a bit per controller in a `u32`.)
const _: () = assert!(MAX_CONTROLLERS <= 32);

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
    /// The driver command in force and the slot of the controller that owns it.
    driver: Option<(usize, DriverCommand)>,
    /// Boxed: 4 KB that a tick without a wheels command never reads, kept out of the way of
    /// what it does (a fleet's thousand simulations share the cache).
    wheels: Box<[Option<[WheelCmd; WHEELS]>; MAX_CONTROLLERS]>,
    /// Tick of each controller's latest accepted command, while it has commands in force.
    last_tick: [Option<u64>; MAX_CONTROLLERS],
    /// A released driver left the vehicle in a controlled stop.
    stopped: bool,
    state: Watchdog,
    held_steering_wheel_rad: f64,
    /// Bit `slot` set while `last_tick[slot]` is, and while `wheels[slot]` is: so that a tick
    /// with no controller (the built-in driver's, a fleet's every vehicle) reads two words
    /// instead of every slot.
    timed: u32,
    wheeled: u32,
}

/// What became of an offered command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accepted {
    /// Taken; lifting a trip when it says so.
    Yes(Option<WatchdogChange>),
    /// Refused: another controller owns the driver.
    DriverOwned,
}

impl Arbiter {
    /// No external command yet; a controller's commands are released after `watchdog_ticks`
    /// silent ticks.
    pub fn new(watchdog_ticks: u64) -> Self {
        Arbiter {
            watchdog_ticks,
            driver: None,
            wheels: Box::new([None; MAX_CONTROLLERS]),
            last_tick: [None; MAX_CONTROLLERS],
            stopped: false,
            state: Watchdog::Idle,
            held_steering_wheel_rad: 0.0,
            timed: 0,
            wheeled: 0,
        }
    }

    /// Offers a command from controller `slot` arriving before tick `tick`.
    pub fn accept(&mut self, tick: u64, slot: usize, cmd: &External) -> Accepted {
        if slot >= MAX_CONTROLLERS {
            return Accepted::Yes(None);
        }
        match cmd {
            External::Driver(d) => {
                if self.driver.is_some_and(|(owner, _)| owner != slot) {
                    return Accepted::DriverOwned;
                }
                self.driver = Some((slot, *d));
                self.stopped = false;
            }
            External::Wheels(w) => {
                self.wheels[slot] = Some(*w);
                self.wheeled |= 1 << slot;
            }
        }
        self.last_tick[slot] = Some(tick);
        self.timed |= 1 << slot;
        // A controlled stop lasts until a driver command takes over: wheels commands are kept
        // meanwhile but do not lift it.
        if self.stopped {
            return Accepted::Yes(None);
        }
        let was = self.state;
        self.state = Watchdog::Fed;
        Accepted::Yes((was == Watchdog::Tripped).then_some(WatchdogChange::Recovered))
    }

    /// Releases what controller `slot` asked; a released driver leaves a controlled stop.
    /// Returns whether it had anything in force.
    fn release_slot(&mut self, slot: usize) -> bool {
        let mut had = self.wheels[slot].take().is_some();
        self.last_tick[slot] = None;
        self.timed &= !(1 << slot);
        self.wheeled &= !(1 << slot);
        if let Some((owner, d)) = self.driver
            && owner == slot
        {
            self.held_steering_wheel_rad = d.steering_wheel_rad;
            self.driver = None;
            self.stopped = true;
            had = true;
        }
        had
    }

    /// Forgets what controller `slot` asked (its token went). Returns a watchdog change when
    /// it had commands in force.
    pub fn release(&mut self, slot: usize) -> Option<WatchdogChange> {
        if slot >= MAX_CONTROLLERS || !self.release_slot(slot) {
            return None;
        }
        self.state = Watchdog::Tripped;
        Some(WatchdogChange::Tripped)
    }

    /// Watchdog state: `Fed` while commands are in force and none was released since the last
    /// accepted one, `Tripped` after a release (and throughout a controlled stop).
    pub fn watchdog(&self) -> Watchdog {
        self.state
    }

    /// Checks every controller's watchdog at the start of tick `tick`: a silent one's commands
    /// are released.
    pub fn check(&mut self, tick: u64) -> Option<WatchdogChange> {
        if self.timed == 0 {
            return None;
        }
        let mut tripped = false;
        for slot in 0..MAX_CONTROLLERS {
            if self.last_tick[slot]
                .is_some_and(|last| tick.saturating_sub(last) > self.watchdog_ticks)
            {
                tripped |= self.release_slot(slot);
            }
        }
        if tripped && self.state != Watchdog::Tripped {
            self.state = Watchdog::Tripped;
            return Some(WatchdogChange::Tripped);
        }
        None
    }

    /// Whether the built-in driver is in charge: no driver command is in force and none was
    /// released into a controlled stop (wheels commands alone act on top of the built-in driver).
    pub fn builtin_drives(&self) -> bool {
        self.driver.is_none() && !self.stopped
    }

    /// The driver command in force when the built-in driver is not in charge.
    pub fn driver_command(&self, mode: SteeringMode) -> DriverCommand {
        match self.driver {
            Some((_, d)) => d,
            None => stop_command(self.held_steering_wheel_rad, mode),
        }
    }

    /// The controller that owns the driver, if one does.
    pub fn driver_owner(&self) -> Option<usize> {
        self.driver.map(|(slot, _)| slot)
    }

    /// Applies the wheels commands to the powertrain's inputs.
    pub fn compose(&self, inputs: &mut Inputs, params: &Params) {
        // A controlled stop takes no wheels command; with none in force there is nothing to do.
        if self.stopped || self.wheeled == 0 {
            return;
        }
        let amps_per_wheel_nm = 1.0 / (params.motor.torque_constant_nm_per_a * params.gear_ratio);
        // Slot by slot (the commands in force are few), each wheel's terms gathered in slot
        // order: the first override and the first steer angle win, the additions sum.
        let mut overridden: [Option<Drive>; WHEELS] = [None; WHEELS];
        let mut steer: [Option<f64>; WHEELS] = [None; WHEELS];
        let mut add_a = [0.0; WHEELS];
        for cmd in self.wheels.iter().flatten() {
            for w in 0..WHEELS {
                let c = cmd[w];
                if steer[w].is_none() {
                    steer[w] = c.steer_rad;
                }
                match c.drive {
                    WheelDrive::None => {}
                    WheelDrive::CurrentA(i, Combine::Add) => add_a[w] += i,
                    WheelDrive::TorqueNm(t, Combine::Add) => add_a[w] += t * amps_per_wheel_nm,
                    WheelDrive::CurrentA(i, Combine::Override) => {
                        overridden[w] = overridden[w].or(Some(Drive::CurrentA(i)));
                    }
                    WheelDrive::TorqueNm(t, Combine::Override) => {
                        overridden[w] = overridden[w].or(Some(Drive::WheelTorqueNm(t)));
                    }
                }
            }
        }
        for w in 0..WHEELS {
            let base = overridden[w].unwrap_or(inputs.drive[w]);
            inputs.drive[w] = match base {
                Drive::CurrentA(i) => Drive::CurrentA(i + add_a[w]),
                Drive::WheelTorqueNm(t) => Drive::WheelTorqueNm(t + add_a[w] / amps_per_wheel_nm),
            };
            if let Some(a) = steer[w] {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn driver(speed_mps: f64) -> External {
        External::Driver(DriverCommand {
            speed: SpeedDemand::TargetMps(speed_mps),
            steering_wheel_rad: 0.3,
            mode: SteeringMode::FrontTwoAxle,
        })
    }

    fn wheels(amps: f64) -> External {
        External::Wheels(
            [WheelCmd {
                drive: WheelDrive::CurrentA(amps, Combine::Add),
                steer_rad: None,
            }; WHEELS],
        )
    }

    /// A driver controller (slot 0) and a wheels controller (slot 1) feed the arbiter every
    /// tick; the driver goes silent at tick 100. Its command is released at the first tick
    /// more than the watchdog (100 ticks) after its last, while the wheels controller's stays;
    /// the vehicle is then in a controlled stop with the driver's last steering held, until a
    /// driver command takes over, which slot 1 may do now that nobody owns the driver.
    #[test]
    fn a_silent_drivers_command_is_released_in_its_own_watchdog() {
        let mut a = Arbiter::new(100);
        assert_eq!(a.accept(0, 0, &driver(1.0)), Accepted::Yes(None));
        // Slot 1 may not drive while slot 0 owns the driver.
        assert_eq!(a.accept(0, 1, &driver(2.0)), Accepted::DriverOwned);
        let mut released_at = None;
        for tick in 1..400 {
            if tick <= 100 {
                a.accept(tick, 0, &driver(1.0));
            }
            a.accept(tick, 1, &wheels(0.5));
            if a.check(tick) == Some(WatchdogChange::Tripped) {
                released_at.get_or_insert(tick);
            }
        }
        assert_eq!(released_at, Some(201), "released at tick {released_at:?}");
        assert_eq!(a.driver_owner(), None);
        assert!(
            !a.builtin_drives(),
            "a released driver leaves a controlled stop"
        );
        let stop = a.driver_command(SteeringMode::FrontTwoAxle);
        assert_eq!(stop.speed, SpeedDemand::TargetMps(0.0));
        assert_eq!(stop.steering_wheel_rad, 0.3);
        assert!(
            a.wheels[1].is_some(),
            "the live controller's wheels went too"
        );
        // The wheels controller takes over the driver; the trip lifts.
        assert_eq!(
            a.accept(400, 1, &driver(2.0)),
            Accepted::Yes(Some(WatchdogChange::Recovered))
        );
        assert_eq!(a.driver_owner(), Some(1));
        assert_eq!(a.watchdog(), Watchdog::Fed);
    }

    /// A wheels-only controller that goes silent loses its wheels and nothing else: the
    /// built-in driver keeps driving, and the next accepted command lifts the trip. One that
    /// leaves (its token gone) loses them at once.
    #[test]
    fn a_silent_wheels_controller_loses_only_its_wheels() {
        let mut a = Arbiter::new(100);
        a.accept(0, 3, &wheels(1.0));
        a.accept(0, 4, &wheels(1.0));
        for tick in 1..=300 {
            let c = a.check(tick);
            // Slot 3 is silent from tick 0 on: released at the first tick past 100 after it.
            assert_eq!(
                c,
                (tick == 101).then_some(WatchdogChange::Tripped),
                "tick {tick}"
            );
            let lifted = a.accept(tick, 4, &wheels(1.0));
            let expect = (tick == 101).then_some(WatchdogChange::Recovered);
            assert_eq!(lifted, Accepted::Yes(expect), "tick {tick}");
        }
        assert!(a.builtin_drives());
        assert!(a.wheels[3].is_none() && a.wheels[4].is_some());
        assert_eq!(a.release(4), Some(WatchdogChange::Tripped));
        assert!(a.wheels[4].is_none());
        assert_eq!(a.release(4), None, "nothing left to release");
    }
}
