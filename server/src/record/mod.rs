//! Recordings of a run: the CSV of CONTRACT.md and the Rerun `.rrd`, written from one stream of
//! state messages, so that `run` and `serve` record through the same code.
//!
//! The daemon feeds a [`Recorder`] on its own thread (`secv-rec`) from the tick's bounded record
//! ring; `run` feeds one inline. What reaches the recorder besides states (events, the world of a
//! newly loaded scenario) comes as [`Extra`] over a channel, never from the tick.
//!
//! # Durability
//!
//! What was recorded is flushed to the CSV and handed to the Rerun writer within
//! [`FLUSH_PERIOD`] (the tape's preamble at once); the `.rrd` writer appends each message to the file as it gets it. A killed
//! process therefore loses at most about a second of data, and the file it leaves loads (it has
//! no footer, which only costs a viewer random access). SIGINT/SIGTERM finish both files.

#[cfg(feature = "rerun")]
pub mod fleet_rrd;
#[cfg(feature = "rerun")]
pub mod rrd;
#[cfg(not(feature = "rerun"))]
#[path = "rrd_absent.rs"]
pub mod rrd;
pub mod tape;
pub mod world;

use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use secv_schemas::wire::{EventMsg, StateMsg};

pub use world::World;

/// Where a Rerun recording goes (the same in a build without the `rerun` feature, which
/// refuses one).
#[derive(Debug, Clone)]
pub struct RrdOptions {
    /// A `.rrd` file.
    pub file: Option<PathBuf>,
    /// A viewer's address (`rerun+http://127.0.0.1:9876/proxy`).
    pub connect: Option<String>,
    /// Recording name.
    pub name: String,
    /// Whether the file ends with Rerun's footer (a manifest of every chunk, for random access).
    /// Rerun keeps that manifest in memory until the file is finished, so it grows with the
    /// recording's length: the daemon, which may run for days, writes none (`rerun rrd
    /// optimize` adds one afterwards); `run`, which ends, writes it.
    pub footer: bool,
    /// Rate of the recorded signals, Hz (`None`: every tick).
    pub record_hz: Option<f64>,
}

/// Longest time recorded data stays in memory before it goes to the files.
pub const FLUSH_PERIOD: Duration = Duration::from_secs(1);

/// One state with the loop's timing of the tick that made it (zero offline and in lockstep).
#[derive(Debug, Clone, Copy)]
pub struct Recorded {
    /// The state.
    pub state: StateMsg,
    /// How late the tick started, ns.
    pub late_ns: u64,
    /// Overruns counted up to this tick.
    pub overruns: u64,
    /// What the vehicle's sensors published at this tick.
    pub sensors: crate::sensors::Published,
}

/// What reaches the recorder besides states.
#[derive(Debug, Clone)]
pub enum Extra {
    /// Something happened (what the daemon publishes on `event`).
    Event(EventMsg),
    /// A new scenario was loaded: its world replaces the recording's.
    World(Box<World>),
}

/// Where a run is recorded.
#[derive(Debug, Clone, Default)]
pub struct RecordConfig {
    /// CSV file.
    pub csv: Option<PathBuf>,
    /// Rerun file.
    pub rrd: Option<PathBuf>,
    /// A Rerun viewer to stream to (`rerun+http://host:port/proxy`).
    pub rerun_connect: Option<String>,
    /// Leave out the `.rrd` footer (see [`RrdOptions::footer`]): the daemon does.
    pub no_rrd_footer: bool,
    /// The command tape (`record::tape`).
    pub tape: Option<PathBuf>,
    /// Rate of the `.rrd`'s signals, Hz (`None`: every tick; see `record::rrd`).
    pub record_hz: Option<f64>,
    /// A folder for one CSV per sensor (`sensor_csv`).
    pub sensors: Option<PathBuf>,
}

impl RecordConfig {
    /// Whether anything is recorded.
    pub fn any(&self) -> bool {
        self.any_states() || self.tape.is_some()
    }

    /// Whether states are recorded (CSV, Rerun).
    pub fn any_states(&self) -> bool {
        self.csv.is_some()
            || self.rrd.is_some()
            || self.rerun_connect.is_some()
            || self.sensors.is_some()
    }
}

/// Writes the recordings of one run.
pub struct Recorder {
    csv: Option<BufWriter<std::fs::File>>,
    csv_path: Option<PathBuf>,
    /// Whether the CSV has the ground's columns: set by the world the recorder opened with, so
    /// that every row has the header's columns.
    csv_ground: bool,
    sensor_csvs: Option<crate::sensor_csv::SensorCsvs>,
    rrd: Option<rrd::RrdLog>,
    tape: Option<tape::TapeWriter>,
    last_flush: Instant,
    /// Whether anything was recorded since the last flush.
    written: bool,
}

impl Recorder {
    /// Opens the files of `cfg` (creating them) for a run of `world`, named `name`; the tape,
    /// when `cfg` has one, starts with `tape_header`.
    pub fn create(
        cfg: &RecordConfig,
        world: &World,
        name: &str,
        tape_header: Option<&secv_schemas::tape::TapeHeader>,
    ) -> anyhow::Result<Self> {
        let tape = match (&cfg.tape, tape_header) {
            (Some(p), Some(h)) => Some(tape::TapeWriter::create(p, h)?),
            (Some(p), None) => {
                return Err(anyhow::anyhow!(
                    "{}: no tape without the files the run was built from",
                    p.display()
                ));
            }
            (None, _) => None,
        };
        let csv = match &cfg.csv {
            Some(p) => {
                let f = std::fs::File::create(p)
                    .with_context(|| format!("{}: cannot create", p.display()))?;
                let mut w = BufWriter::new(f);
                writeln!(w, "{}", crate::csv::header(world.ground.is_some()))?;
                Some(w)
            }
            None => None,
        };
        let sensor_csvs = match (&cfg.sensors, &world.sensors) {
            (Some(dir), Some(fitted)) => Some(crate::sensor_csv::SensorCsvs::create(dir, |n| {
                fitted.timing(n).is_some_and(|t| t.enabled)
            })?),
            (Some(dir), None) => {
                return Err(anyhow::anyhow!(
                    "{}: the scenario fits no sensors (add [sensors] with preset = \"secv\")",
                    dir.display()
                ));
            }
            (None, _) => None,
        };
        let rrd = if cfg.rrd.is_some() || cfg.rerun_connect.is_some() {
            Some(rrd::RrdLog::create(
                &RrdOptions {
                    file: cfg.rrd.clone(),
                    connect: cfg.rerun_connect.clone(),
                    name: name.to_string(),
                    footer: !cfg.no_rrd_footer,
                    record_hz: cfg.record_hz,
                },
                world,
            )?)
        } else {
            None
        };
        Ok(Recorder {
            csv,
            csv_path: cfg.csv.clone(),
            csv_ground: world.ground.is_some(),
            sensor_csvs,
            rrd,
            tape,
            last_flush: Instant::now(),
            written: false,
        })
    }

    /// Records one state.
    pub fn push(&mut self, r: &Recorded) -> anyhow::Result<()> {
        if let Some(w) = self.csv.as_mut() {
            crate::csv::write_row(w, &r.state, self.csv_ground)
                .with_context(|| self.csv_context())?;
        }
        if let Some(s) = self.sensor_csvs.as_mut()
            && !r.sensors.is_empty()
        {
            s.push(&r.sensors)?;
        }
        if let Some(l) = self.rrd.as_mut() {
            l.push(r)?;
        }
        self.written = true;
        self.flush_if_due()
    }

    /// Appends a record to the tape, when there is one.
    pub fn tape(&mut self, r: &secv_schemas::tape::TapeRecord) -> anyhow::Result<()> {
        if let Some(t) = self.tape.as_mut() {
            t.write(r)?;
        }
        self.written = true;
        self.flush_if_due()
    }

    /// Records what is not a state.
    pub fn extra(&mut self, e: &Extra) -> anyhow::Result<()> {
        if let Some(l) = self.rrd.as_mut() {
            match e {
                Extra::Event(m) => l.event(m),
                Extra::World(w) => l.world(w)?,
            }
            self.written = true;
        }
        Ok(())
    }

    /// Flushes when something was recorded and the last flush is [`FLUSH_PERIOD`] ago (after
    /// every push, and by a recorder that has nothing to push for a while). A recorder that has
    /// recorded nothing new writes nothing: a daemon waiting for its first step leaves the CSV's
    /// header in the buffer, and a disk that is full fails the first write of a state, when a
    /// subscriber can hear of it, not a second after start.
    pub fn flush_if_due(&mut self) -> anyhow::Result<()> {
        if self.written && self.last_flush.elapsed() >= FLUSH_PERIOD {
            self.flush()?;
        }
        Ok(())
    }

    /// Sends everything buffered on to the files.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.last_flush = Instant::now();
        self.written = false;
        if let Some(w) = self.csv.as_mut() {
            w.flush().with_context(|| self.csv_context())?;
        }
        if let Some(s) = self.sensor_csvs.as_mut() {
            s.flush().context("sensor CSVs: cannot write")?;
        }
        if let Some(l) = self.rrd.as_mut() {
            l.flush()?;
        }
        if let Some(t) = self.tape.as_mut() {
            t.flush()?;
        }
        Ok(())
    }

    /// Flushes and closes the files, waiting until the `.rrd` writer has written everything.
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.flush()?;
        if let Some(t) = self.tape.as_mut() {
            t.finish()?;
        }
        if let Some(l) = self.rrd.take() {
            l.finish()?;
        }
        Ok(())
    }

    fn csv_context(&self) -> String {
        match &self.csv_path {
            Some(p) => format!("{}: cannot write", p.display()),
            None => "csv: cannot write".into(),
        }
    }
}
