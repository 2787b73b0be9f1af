//! The command tape on the server's side (the format is `secv_schemas::tape`): the writer the
//! recorder thread runs, and the conversions between what the tick applies and what the tape
//! keeps. The world a tape holds (read once into memory, so that the tape holds exactly what was
//! simulated) is `secv_sim::world`'s, re-exported here.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use secv_schemas::tape::{self, TapeCommand, TapeHeader, TapeRecord, TapeWorld};
use secv_schemas::wire::{SpeedCmd, WireSteeringMode};

use crate::sim::StepConfig;
use crate::sim::arbiter::{External, WatchdogChange};
use crate::sim::check::mode_of;
use crate::sim::driver::{DriverCommand, SpeedDemand};
pub use crate::sim::world::{
    DEFAULT_SCENARIO_NAME, default_world, fit_sensors, parse_world, with_vehicle, world_of,
    world_of_text,
};

/// The step configuration a tape's header gives.
pub fn step_config(h: &TapeHeader) -> StepConfig {
    StepConfig {
        rate_hz: h.rate_hz,
        substeps: h.substeps,
        settle_s: h.settle_s,
    }
}

/// A tape header for a run of `world`.
pub fn header(job: &str, world: TapeWorld, config: StepConfig, watchdog_s: f64) -> TapeHeader {
    TapeHeader {
        build: env!("CARGO_PKG_VERSION").to_string(),
        job: job.to_string(),
        rate_hz: config.rate_hz,
        substeps: config.substeps,
        settle_s: config.settle_s,
        watchdog_s,
        world,
        fleet_vehicles: Vec::new(),
    }
}

/// A tape header for a run of the fleet of `world`.
pub fn fleet_header(
    job: &str,
    world: &crate::sim::fleet::FleetWorld,
    config: StepConfig,
    watchdog_s: f64,
) -> TapeHeader {
    TapeHeader {
        fleet_vehicles: world.vehicles.clone(),
        ..header(job, world.world.clone(), config, watchdog_s)
    }
}

/// A command as the tape keeps it.
pub fn to_tape(cmd: &External) -> TapeCommand {
    match cmd {
        External::Driver(d) => TapeCommand::Driver {
            speed: match d.speed {
                SpeedDemand::TargetMps(v) => SpeedCmd::TargetMps(v),
                SpeedDemand::Throttle(t) => SpeedCmd::Throttle(t),
            },
            steering_wheel_rad: d.steering_wheel_rad,
            mode: wire_mode(d.mode),
        },
        External::Wheels(w) => TapeCommand::Wheels(*w),
    }
}

/// A command from the tape, as the tick applied it.
pub fn from_tape(cmd: &TapeCommand) -> External {
    match *cmd {
        TapeCommand::Driver {
            speed,
            steering_wheel_rad,
            mode,
        } => External::Driver(DriverCommand {
            speed: match speed {
                SpeedCmd::TargetMps(v) => SpeedDemand::TargetMps(v),
                SpeedCmd::Throttle(t) => SpeedDemand::Throttle(t),
            },
            steering_wheel_rad,
            mode: mode_of(mode),
        }),
        TapeCommand::Wheels(w) => External::Wheels(w),
    }
}

fn wire_mode(m: secv_schemas::scenario::SteeringMode) -> WireSteeringMode {
    use secv_schemas::scenario::SteeringMode as S;
    match m {
        S::FrontTwoAxle => WireSteeringMode::FrontTwoAxle,
        S::AllWheelCounter => WireSteeringMode::AllWheelCounter,
        S::Crab => WireSteeringMode::Crab,
        S::FixedThirdAxle => WireSteeringMode::FixedThirdAxle,
        S::FourthAxle => WireSteeringMode::FourthAxle,
    }
}

/// A watchdog change as the tape keeps it.
pub fn watchdog_record(tick: u64, change: WatchdogChange) -> TapeRecord {
    TapeRecord::Watchdog {
        tick,
        tripped: change == WatchdogChange::Tripped,
    }
}

/// Writes a tape: the preamble at once, records as they come (its `Recorder` flushes them at
/// least every [`super::FLUSH_PERIOD`]), and an `End` record when finished.
pub struct TapeWriter {
    out: BufWriter<std::fs::File>,
    path: PathBuf,
    last_tick: u64,
}

impl TapeWriter {
    /// Creates the file and writes the header.
    pub fn create(path: &Path, header: &TapeHeader) -> anyhow::Result<Self> {
        let f = std::fs::File::create(path)
            .with_context(|| format!("{}: cannot create", path.display()))?;
        let mut w = TapeWriter {
            out: BufWriter::new(f),
            path: path.to_path_buf(),
            last_tick: 0,
        };
        w.out
            .write_all(&tape::preamble(header))
            .and_then(|()| w.out.flush())
            .with_context(|| w.context())?;
        Ok(w)
    }

    fn context(&self) -> String {
        format!("{}: cannot write", self.path.display())
    }

    /// Appends one record.
    pub fn write(&mut self, r: &TapeRecord) -> anyhow::Result<()> {
        if let TapeRecord::Progress { tick } | TapeRecord::End { tick } = r {
            self.last_tick = *tick;
        }
        self.out
            .write_all(&tape::frame(r))
            .with_context(|| self.context())
    }

    /// Hands everything buffered to the file (the `Recorder` does, at least every
    /// [`super::FLUSH_PERIOD`]).
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.out.flush().with_context(|| self.context())
    }

    /// Writes `End` at the last tick the run reported and flushes.
    pub fn finish(&mut self) -> anyhow::Result<()> {
        let end = TapeRecord::End {
            tick: self.last_tick,
        };
        self.out
            .write_all(&tape::frame(&end))
            .with_context(|| self.context())?;
        self.flush()?;
        self.out
            .get_ref()
            .sync_all()
            .with_context(|| self.context())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// The built-in world is the shipped scenario's, byte for byte, with everything it names.
    #[test]
    fn the_built_in_default_is_the_shipped_scenario() {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(DEFAULT_SCENARIO_NAME);
        assert_eq!(default_world(), world_of(&shipped).unwrap());
    }
}
