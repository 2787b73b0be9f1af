//! `secv-server replay`: a run rebuilt from its command tape. The world comes from the tape's
//! header (file contents, not paths), and every input the tick applied is applied again before
//! the step of the tick it was applied at, as fast as the CPU allows. The simulation is a pure
//! function of its world and its inputs, so the states, and the CSV written from them, are the
//! same to the byte; with another vehicle (`--vehicle`) they are a what-if, not a copy.

use std::io::BufReader;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use secv_schemas::tape::{TapeEnd, TapeHeader, TapeReader, TapeRecord, TapeWorld};
use secv_schemas::wire::{EventKind, EventMsg};

use crate::record::tape::{from_tape, step_config, with_vehicle};
use crate::record::{Extra, RecordConfig, Recorded, Recorder, World};
use crate::sim::Sim;
use crate::sim::arbiter::Accepted;

/// What to replay and where to write it.
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// The tape.
    pub tape: PathBuf,
    /// CSV and Rerun outputs (a tape is not written).
    pub record: RecordConfig,
    /// Stop once the simulation reaches this tick (of the world in force).
    pub until_tick: Option<u64>,
    /// Replay on this vehicle file instead of the tape's (a what-if).
    pub vehicle: Option<PathBuf>,
}

/// How a replay went.
#[derive(Debug, Clone)]
pub struct ReplaySummary {
    /// Records read after the header.
    pub records: u64,
    /// Commands applied.
    pub commands: u64,
    /// Worlds built (the first included).
    pub worlds: u64,
    /// Ticks stepped, over all worlds.
    pub ticks: u64,
    /// The tick the replay ended at (of the last world).
    pub last_tick: u64,
    /// Watchdog changes on the tape, and in the replay.
    pub watchdog_changes: (u64, u64),
    /// Commands the tape says were applied that the replay's arbiter refused (0 when the tape
    /// is this build's and the world is the tape's).
    pub refused: u64,
    /// How the tape ended.
    pub end: TapeEnd,
    /// Whether the tape had its `End` record (a clean stop).
    pub ended_cleanly: bool,
    /// Whether a changed vehicle makes this a what-if.
    pub what_if: bool,
}

/// What a replay goes through, in order, for a caller that watches it (`export`). `ticks` is
/// the ticks stepped so far over all worlds: a clock that never runs backwards.
#[derive(Debug)]
pub enum Seen<'a> {
    /// The state after a step.
    State {
        /// The state.
        state: &'a secv_schemas::wire::StateMsg,
        /// Ticks stepped so far.
        ticks: u64,
    },
    /// A record of the tape, as it is applied.
    Record {
        /// The record.
        record: &'a TapeRecord,
        /// Ticks stepped so far.
        ticks: u64,
    },
    /// What the sensors published in a step (after its state; only a step that published any).
    Sensors {
        /// The measurements.
        published: &'a crate::sensors::Published,
        /// Ticks stepped so far.
        ticks: u64,
    },
    /// Something the simulation reported in a step.
    Event {
        /// The simulation's tick.
        tick: u64,
        /// What.
        kind: &'a EventKind,
        /// Ticks stepped so far.
        ticks: u64,
    },
}

/// A watcher of a replay.
pub type Observer<'o> = &'o mut dyn FnMut(Seen<'_>) -> anyhow::Result<()>;

struct Replay<'a, 'o> {
    sim: Sim,
    out: Option<Recorder>,
    observe: Observer<'o>,
    until: Option<u64>,
    ticks: u64,
    changes: u64,
    vehicle: Option<&'a Path>,
    config: crate::sim::StepConfig,
    watchdog_s: f64,
}

/// The simulation of a world, on `vehicle` instead of the world's when given.
fn build(
    world: &TapeWorld,
    vehicle: Option<&Path>,
    config: crate::sim::StepConfig,
    watchdog_s: f64,
) -> anyhow::Result<Sim> {
    let world = match vehicle {
        Some(v) => with_vehicle(world, v)?,
        None => world.clone(),
    };
    let mut sim = Sim::from_world(&world, config)?;
    sim.set_watchdog_s(watchdog_s);
    Ok(sim)
}

impl Replay<'_, '_> {
    fn build(&self, world: &TapeWorld) -> anyhow::Result<Sim> {
        build(world, self.vehicle, self.config, self.watchdog_s)
    }

    /// Whether `--until-tick` has been reached.
    fn done(&self) -> bool {
        self.until.is_some_and(|u| self.sim.tick() >= u)
    }

    /// Steps until the simulation is at `tick` (or `--until-tick`), recording every state.
    fn advance(&mut self, tick: u64) -> anyhow::Result<()> {
        while self.sim.tick() < tick && !self.done() {
            let ev = self.sim.step();
            self.ticks += 1;
            if ev.watchdog.is_some() {
                self.changes += 1;
            }
            let t = self.sim.tick();
            let mut kinds = [None, None, None, None, None, None];
            for (k, cone) in kinds.iter_mut().zip(ev.cones_hit.iter().flatten()) {
                *k = Some(EventKind::ConeHit { cone: *cone });
            }
            if ev.scenario_end {
                kinds[5] = Some(EventKind::ScenarioEnd);
            }
            let state = self.sim.state_msg();
            for kind in kinds.iter().flatten() {
                (self.observe)(Seen::Event {
                    tick: t,
                    kind,
                    ticks: self.ticks,
                })?;
                if let Some(r) = self.out.as_mut() {
                    r.extra(&event(t, kind.clone()))?;
                }
            }
            (self.observe)(Seen::State {
                state: &state,
                ticks: self.ticks,
            })?;
            let published = self.sim.published();
            if !published.is_empty() {
                (self.observe)(Seen::Sensors {
                    published: &published,
                    ticks: self.ticks,
                })?;
            }
            if let Some(r) = self.out.as_mut() {
                r.push(&Recorded {
                    state,
                    late_ns: 0,
                    overruns: 0,
                    sensors: self.sim.published(),
                })?;
            }
        }
        Ok(())
    }
}

fn event(tick: u64, kind: EventKind) -> Extra {
    Extra::Event(EventMsg {
        schema: secv_schemas::SCHEMA_VERSION,
        tick,
        kind,
    })
}

/// Replays a tape (a fleet's as [`replay_fleet_observed`] does).
pub fn replay(o: &ReplayOptions) -> anyhow::Result<ReplaySummary> {
    let (header, tape) = open(&o.tape)?;
    if fleet_ids_of(&header)?.is_some() {
        fleet_replay(o, header, tape, &mut |_| Ok(()))
    } else {
        single_replay(o, header, tape, &mut |_| Ok(()))
    }
}

/// An open tape: its header, and the reader past it.
type OpenTape = TapeReader<BufReader<std::fs::File>>;

fn open(path: &Path) -> anyhow::Result<(TapeHeader, OpenTape)> {
    let file =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let tape =
        TapeReader::new(BufReader::new(file)).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let header = tape.header.clone();
    if !(header.rate_hz >= 10.0 && header.rate_hz <= 10_000.0) || header.substeps == 0 {
        return Err(anyhow!(
            "{}: the header's step ({} Hz, {} sub-steps) cannot be right",
            path.display(),
            header.rate_hz,
            header.substeps
        ));
    }
    Ok((header, tape))
}

/// The ids of a fleet's tape's vehicles, in the fleet's order; `None` for one vehicle's tape.
pub fn fleet_ids(tape: &Path) -> anyhow::Result<Option<Vec<String>>> {
    fleet_ids_of(&open(tape)?.0)
}

/// The ids of the fleet a tape's header holds (its scenario's `[[fleet]]` entries); `None`
/// for one vehicle.
fn fleet_ids_of(header: &TapeHeader) -> anyhow::Result<Option<Vec<String>>> {
    let (scenario, _, _) = crate::sim::world::parse_world(&header.world)?;
    Ok((!scenario.fleet.is_empty()).then(|| scenario.fleet.iter().map(|e| e.id.clone()).collect()))
}

/// What a fleet's replay goes through, in order, for a caller that watches it (`export`).
#[derive(Debug)]
pub enum FleetSeen<'a> {
    /// The fleet after a step.
    Stepped {
        /// The fleet.
        fleet: &'a crate::sim::fleet::Fleet,
        /// Ticks stepped so far.
        ticks: u64,
    },
    /// A record of one vehicle, as it is applied.
    Record {
        /// The vehicle's index.
        vehicle: usize,
        /// The record.
        record: &'a TapeRecord,
        /// Ticks stepped so far.
        ticks: u64,
    },
}

/// A watcher of a fleet's replay.
pub type FleetObserver<'o> = &'o mut dyn FnMut(FleetSeen<'_>) -> anyhow::Result<()>;

/// Replays a fleet's tape, showing `observe` the fleet after every step and each vehicle's
/// records as they are applied: the fleet rebuilt from the header's files, each vehicle's
/// inputs applied before the step of the tick they were applied at, and `--csv DIR` one CSV
/// per vehicle (`DIR/<id>.csv`, as `run` and `serve` of a fleet write them), `--record F.rrd`
/// the fleet's Rerun recording (as `run` of a fleet writes it). A what-if vehicle, a live
/// viewer, sensors and `--until-tick` are not built for a fleet's replay.
pub fn replay_fleet_observed(
    o: &ReplayOptions,
    observe: FleetObserver<'_>,
) -> anyhow::Result<ReplaySummary> {
    let (header, tape) = open(&o.tape)?;
    fleet_replay(o, header, tape, observe)
}

fn fleet_replay(
    o: &ReplayOptions,
    header: TapeHeader,
    mut tape: OpenTape,
    observe: FleetObserver<'_>,
) -> anyhow::Result<ReplaySummary> {
    use crate::sim::fleet::{Fleet, FleetWorld};
    let observe = std::cell::RefCell::new(observe);
    let r = &o.record;
    if o.vehicle.is_some()
        || r.rerun_connect.is_some()
        || r.sensors.is_some()
        || o.until_tick.is_some()
    {
        anyhow::bail!(
            "{}: a fleet's tape replays to --csv DIR and --record F.rrd (--vehicle, a live \
             viewer, --sensors and --until-tick are not built for a fleet)",
            o.tape.display()
        );
    }
    let config = step_config(&header);
    let world = FleetWorld {
        world: header.world.clone(),
        vehicles: header.fleet_vehicles.clone(),
    };
    let mut fleet = Fleet::from_world(&world, config, 1)?;
    for i in 0..fleet.ids().len() {
        if let Some(sim) = fleet.sim_mut(i) {
            sim.set_watchdog_s(header.watchdog_s);
        }
    }
    let n = fleet.ids().len();
    // A daemon of a split world's tape starts with the vehicles it stepped: the replay steps
    // those (and records them alone, as the daemon did) and meets the others as it met them.
    let mut records = 0u64;
    let mut first = tape
        .next_record()
        .map_err(|e| anyhow!("{}: {e}", o.tape.display()))?;
    if let Some(TapeRecord::Placement { owned }) = &first {
        records += 1;
        let mut mine = vec![false; n];
        for &i in owned {
            let slot = mine.get_mut(i as usize).ok_or_else(|| {
                anyhow!(
                    "{}: the placement names vehicle {i}; the fleet has {n}",
                    o.tape.display()
                )
            })?;
            *slot = true;
        }
        fleet
            .set_owned(&mine)
            .map_err(|e| anyhow!("{}: {e}", o.tape.display()))?;
        first = None;
    }
    let mut csvs = match &r.csv {
        Some(dir) => crate::fleet_run::csv_files(dir, &fleet)?,
        None => Vec::new(),
    };
    #[cfg(feature = "rerun")]
    let mut rrd = match &r.rrd {
        Some(f) => Some(crate::record::fleet_rrd::FleetRrd::create(
            f,
            &format!("secv replay {}", o.tape.display()),
            &fleet,
            r.record_hz,
        )?),
        None => None,
    };
    #[cfg(not(feature = "rerun"))]
    if let Some(f) = &r.rrd {
        anyhow::bail!(
            "{}: this build of secv has no Rerun recording (built without the `rerun` feature)",
            f.display()
        );
    }
    let mut advance = |fleet: &mut Fleet, tick: u64, ticks: &mut u64| -> anyhow::Result<()> {
        while fleet.tick() < tick {
            fleet.step();
            *ticks += 1;
            crate::fleet_run::write_rows(&mut csvs, fleet)?;
            #[cfg(feature = "rerun")]
            if let Some(r) = rrd.as_mut() {
                r.push(fleet)?;
            }
            (observe.borrow_mut())(FleetSeen::Stepped {
                fleet,
                ticks: *ticks,
            })?;
        }
        Ok(())
    };
    let (mut commands, mut refused, mut ticks) = (0u64, 0u64, 0u64);
    let mut ended_cleanly = false;
    loop {
        let rec = match first.take() {
            Some(rec) => rec,
            None => match tape
                .next_record()
                .map_err(|e| anyhow!("{}: {e}", o.tape.display()))?
            {
                Some(rec) => rec,
                None => break,
            },
        };
        records += 1;
        match rec {
            TapeRecord::Progress { tick } => advance(&mut fleet, tick, &mut ticks)?,
            TapeRecord::End { tick } => {
                advance(&mut fleet, tick, &mut ticks)?;
                ended_cleanly = true;
            }
            TapeRecord::Of { vehicle, record } => {
                let i = vehicle as usize;
                anyhow::ensure!(
                    i < n,
                    "{}: a record of vehicle {i}; the fleet has {n}",
                    o.tape.display()
                );
                if let TapeRecord::Command { tick, .. }
                | TapeRecord::Leave { tick, .. }
                | TapeRecord::Join { tick, .. }
                | TapeRecord::Body { tick, .. } = *record
                {
                    advance(&mut fleet, tick, &mut ticks)?;
                }
                (observe.borrow_mut())(FleetSeen::Record {
                    vehicle: i,
                    record: &record,
                    ticks,
                })?;
                match *record {
                    TapeRecord::Command { slot, cmd, .. } => {
                        commands += 1;
                        if let Some(sim) = fleet.sim_mut(i)
                            && let Accepted::DriverOwned =
                                sim.accept(slot as usize, &from_tape(&cmd))
                        {
                            refused += 1;
                        }
                    }
                    TapeRecord::Leave { slot, .. } => {
                        if let Some(sim) = fleet.sim_mut(i) {
                            let _ = sim.release(slot as usize);
                        }
                    }
                    TapeRecord::Join { .. } => {}
                    TapeRecord::Body { body, .. } => {
                        let met = match body {
                            Some(b) => fleet.set_remote_body(i, &b.into()),
                            None => fleet.set_remote_absent(i),
                        };
                        met.map_err(|e| anyhow!("{}: vehicle {i}'s body: {e}", o.tape.display()))?;
                    }
                    other => anyhow::bail!(
                        "{}: {other:?} is not a record of a fleet's vehicle",
                        o.tape.display()
                    ),
                }
            }
            other => anyhow::bail!(
                "{}: {other:?} on a fleet's tape (a fleet has no world swaps or step grants)",
                o.tape.display()
            ),
        }
    }
    crate::fleet_run::finish(csvs)?;
    #[cfg(feature = "rerun")]
    if let Some(r) = rrd {
        r.finish()?;
    }
    Ok(ReplaySummary {
        records,
        commands,
        worlds: 1,
        ticks,
        last_tick: fleet.tick(),
        watchdog_changes: (0, 0),
        refused,
        end: tape.end().unwrap_or(TapeEnd::Clean),
        ended_cleanly,
        what_if: false,
    })
}

/// Replays a tape, showing `observe` every state, record and event on the way.
pub fn replay_observed(o: &ReplayOptions, observe: Observer<'_>) -> anyhow::Result<ReplaySummary> {
    let (header, tape) = open(&o.tape)?;
    if fleet_ids_of(&header)?.is_some() {
        anyhow::bail!(
            "{}: a fleet's tape (replay_fleet_observed replays it)",
            o.tape.display()
        );
    }
    single_replay(o, header, tape, observe)
}

fn single_replay(
    o: &ReplayOptions,
    header: TapeHeader,
    mut tape: OpenTape,
    observe: Observer<'_>,
) -> anyhow::Result<ReplaySummary> {
    let config = step_config(&header);
    let mut r = Replay {
        sim: build(
            &header.world,
            o.vehicle.as_deref(),
            config,
            header.watchdog_s,
        )?,
        out: None,
        observe,
        until: o.until_tick,
        ticks: 0,
        changes: 0,
        vehicle: o.vehicle.as_deref(),
        config,
        watchdog_s: header.watchdog_s,
    };
    if o.record.any_states() {
        let world = World::of(&r.sim, &header.world.scenario_name);
        let mut rec = Recorder::create(
            &RecordConfig {
                tape: None,
                ..o.record.clone()
            },
            &world,
            &format!("secv replay {}", o.tape.display()),
            None,
        )?;
        rec.extra(&event(
            0,
            EventKind::ScenarioStart {
                scenario: header.world.scenario_name.clone(),
            },
        ))?;
        r.out = Some(rec);
    }
    let (mut records, mut commands, mut worlds, mut refused, mut on_tape) = (0u64, 0, 1, 0, 0);
    let mut ended_cleanly = false;
    while !r.done() {
        let rec = match tape.next_record() {
            Ok(Some(rec)) => rec,
            Ok(None) => break,
            Err(e) => return Err(anyhow!("{}: {e}", o.tape.display())),
        };
        records += 1;
        let applies_at = match &rec {
            TapeRecord::Join { tick, .. }
            | TapeRecord::Leave { tick, .. }
            | TapeRecord::Command { tick, .. }
            | TapeRecord::Step { tick, .. }
            | TapeRecord::World { tick, .. }
            | TapeRecord::Progress { tick }
            | TapeRecord::End { tick } => Some(*tick),
            TapeRecord::Watchdog { .. } => None,
            TapeRecord::Of { .. } | TapeRecord::Placement { .. } | TapeRecord::Body { .. } => {
                return Err(anyhow!(
                    "{}: a fleet's record on a single vehicle's tape",
                    o.tape.display()
                ));
            }
        };
        if let Some(t) = applies_at {
            r.advance(t)?;
            if r.done() {
                break;
            }
        }
        (r.observe)(Seen::Record {
            record: &rec,
            ticks: r.ticks,
        })?;
        match rec {
            // Each record's tick was reached above.
            TapeRecord::Command { slot, cmd, .. } => {
                commands += 1;
                match r.sim.accept(slot as usize, &from_tape(&cmd)) {
                    Accepted::Yes(change) => r.changes += u64::from(change.is_some()),
                    Accepted::DriverOwned => refused += 1,
                }
            }
            TapeRecord::Leave { slot, .. } => {
                r.changes += u64::from(r.sim.release(slot as usize).is_some());
            }
            TapeRecord::Join { .. } | TapeRecord::Step { .. } | TapeRecord::Progress { .. } => {}
            TapeRecord::Watchdog { .. } => on_tape += 1,
            TapeRecord::World { world, .. } => {
                r.sim = r.build(&world)?;
                worlds += 1;
                if let Some(out) = r.out.as_mut() {
                    out.extra(&Extra::World(Box::new(World::of(
                        &r.sim,
                        &world.scenario_name,
                    ))))?;
                }
            }
            TapeRecord::End { .. } => ended_cleanly = true,
            TapeRecord::Of { .. } | TapeRecord::Placement { .. } | TapeRecord::Body { .. } => {}
        }
    }
    if let Some(out) = r.out.take() {
        out.finish()?;
    }
    Ok(ReplaySummary {
        records,
        commands,
        worlds,
        ticks: r.ticks,
        last_tick: r.sim.tick(),
        watchdog_changes: (on_tape, r.changes),
        refused,
        end: tape.end().unwrap_or(TapeEnd::Clean),
        ended_cleanly,
        what_if: o.vehicle.is_some(),
    })
}
