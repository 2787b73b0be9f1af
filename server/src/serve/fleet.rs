//! `secv-server serve` of a fleet scenario: every vehicle of one world on the network, each in
//! its own key space `secv/<id>/…`.
//!
//! Each vehicle has the single daemon's command front ([`Front`]: the sender from the key, the
//! session and sequence checks, the rate limit, the controllers' slots by liveliness token)
//! and its own arbiter and watchdog (its `Sim`'s); its `alive/server` token; its state at
//! `--state-hz` on `secv/<id>/state` while some subscriber matches that key. For observers of
//! many, `secv/fleet/states` carries every vehicle's state of one tick in one message at
//! `--state-hz`, and `secv/fleet/poses` every vehicle's pose and velocity at [`POSES_HZ`].
//! One tick thread steps the fleet at the fixed rate on the fleet's workers (under SCHED_FIFO
//! when granted; they park between ticks); it copies the states into one of a few batches
//! made before the loop, and one publisher thread encodes and puts them; nothing the tick
//! touches is allocated after the loop starts.
//!
//! Why one message for the fleet: Zenoh 1.10 routes a message whose key was not declared to
//! the receiving session by matching its key against every key that session knows, so a
//! subscriber to `secv/*/state` of N vehicles pays O(N) for each of N·rate messages; at 250
//! SECVs and 100 Hz that took both cores of the 2-core VM and it heard 46 % of the states,
//! while one message per period of all 1000 reaches it whole (`secv-bench fleet --serve`).
//!
//! Each vehicle answers `srv/params` (its vehicle file and summary, as the single daemon's) and
//! `srv/info` (with every vehicle served). With `--clock lockstep` the fleet takes its next tick
//! once every lockstep controller of every vehicle has answered its state (every tick's states
//! are sent by default). Not built yet, and refused by name: the other services (`reset`,
//! `scenario`, `step`), the live viewer and sensors of a fleet.
//!
//! With `--own ID,…` the daemon steps only those vehicles of the world and trades every tick's
//! states with the daemons that step the others ([`super::hosts`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

use anyhow::{Context, anyhow};
use secv_schemas::SCHEMA_VERSION;
use secv_schemas::keys::{Service, VehicleId};
use secv_schemas::wire::{
    self, ClockMode, FleetPose, FleetPosesMsg, InfoReply, ParamsReply, StateMsg,
};
use serde::Serialize;
use zenoh::Wait;

use super::clock::{Histogram, Schedule};
use super::front::{self, Front, Registry, zerr};
use super::rt::{self, RtMode};
use super::tick::{Inbound, Lockstep, Queues, Shared, TapeEvent, TickEvent};
use super::{ServeConfig, Stopper};
use crate::sim::StepConfig;
use crate::sim::arbiter::Accepted;
use crate::sim::check::Limits;
use crate::sim::fleet::{Fleet, fleet_world_of};

/// Collisions waiting for the event thread.
const COLLISION_QUEUE: usize = 256;

/// The fleet's state batches the tick fills and the publisher empties: 80 ms of them at the
/// fleet's 100 Hz.
const BATCHES: usize = 8;

/// Every vehicle's state of one tick, in the fleet's order: filled by the tick in a buffer
/// made before the loop (no allocation: it holds the fleet), handed to the publisher, and
/// handed back empty.
pub struct Batch {
    /// The tick of every state.
    pub tick: u64,
    /// Its simulated time, ns.
    pub sim_time_ns: u64,
    /// The states, in the fleet's order.
    pub states: Vec<StateMsg>,
}

/// The tick's and the publisher's batches: `free` ones for the tick to fill, `full` ones for
/// the publisher.
pub struct Batches {
    /// Empty batches, for the tick.
    pub free: crossbeam_queue::ArrayQueue<Box<Batch>>,
    /// Filled batches, for their reader (which hands them back to `free`).
    pub full: crossbeam_queue::ArrayQueue<Box<Batch>>,
}

impl Batch {
    /// The states of the vehicles `which` names (by index, in that order) as the fleet's last
    /// tick left them, within the capacity the batch was made with (no allocation for at most
    /// that many).
    fn fill(&mut self, fleet: &Fleet, which: &[u32]) {
        self.states.clear();
        let sims = fleet.sims();
        self.states
            .extend(which.iter().map(|&i| sims[i as usize].state_msg()));
        self.tick = fleet.tick();
        self.sim_time_ns = self.states.first().map_or(0, |m| m.sim_time_ns);
    }
}

impl Batches {
    /// `count` batches, each with room for `vehicles` states.
    pub fn new(vehicles: usize, count: usize) -> Batches {
        let b = Batches {
            free: crossbeam_queue::ArrayQueue::new(count),
            full: crossbeam_queue::ArrayQueue::new(count),
        };
        for _ in 0..count {
            let _ = b.free.push(Box::new(Batch {
                tick: 0,
                sim_time_ns: 0,
                states: Vec::with_capacity(vehicles),
            }));
        }
        b
    }
}

/// [`FleetStatesMsg`](secv_schemas::wire::FleetStatesMsg) as it is encoded, borrowing the batch
/// and the ids (the same fields in the same order: the same bytes).
#[derive(Serialize)]
struct FleetStatesRef<'a> {
    schema: u16,
    tick: u64,
    sim_time_ns: u64,
    ids: &'a [String],
    states: &'a [StateMsg],
}

/// Inputs waiting for the tape's writer.
const TAPE_QUEUE: usize = 1 << 16;

/// Ticks between the tape's `Progress` marks.
const TAPE_PROGRESS_TICKS: u64 = 1000;

/// The vehicle index of a tape event of the whole fleet (its `Progress`).
const FLEET_WIDE: usize = u32::MAX as usize;

/// Batches of every tick's states for the CSV writer: four seconds of them, or fewer for a
/// large fleet (at most about 64 MB of states held). A quarter of a second was too little on a
/// busy machine: in a CI run of `ops/hosts.sh check` two of the four daemons' writers fell
/// 589 and 718 ticks behind (rows lost, counted as `record_dropped`).
fn record_batches(vehicles: usize) -> usize {
    (64_000 / vehicles.max(1)).clamp(8, 4096)
}

/// A served fleet's Rerun recording (none in a build without Rerun).
#[cfg(feature = "rerun")]
type FleetRecording = crate::record::fleet_rrd::FleetRrd;
/// A served fleet's Rerun recording (none in a build without Rerun).
#[cfg(not(feature = "rerun"))]
type FleetRecording = std::convert::Infallible;

/// What the recorder does with every tick's states: the vehicles' CSVs (none: empty) and the
/// Rerun recording.
struct StatesOut {
    files: crate::fleet_run::CsvFiles,
    ground: bool,
    rrd: Option<FleetRecording>,
    /// A tick, s (for the Rerun recording's time).
    #[cfg_attr(not(feature = "rerun"), allow(dead_code))]
    dt_s: f64,
}

impl StatesOut {
    fn write(&mut self, batch: &Batch) -> anyhow::Result<()> {
        let states = batch.states.iter().copied();
        crate::fleet_run::write_states(&mut self.files, states, self.ground)?;
        if let Some(r) = self.rrd.as_mut() {
            #[cfg(feature = "rerun")]
            r.push_states(batch.tick, self.dt_s, &batch.states)?;
            #[cfg(not(feature = "rerun"))]
            match *r {}
        }
        Ok(())
    }

    fn flush(&mut self) -> anyhow::Result<()> {
        for (path, f) in &mut self.files {
            std::io::Write::flush(f)
                .with_context(|| format!("{}: cannot write", path.display()))?;
        }
        Ok(())
    }

    fn finish(self) -> anyhow::Result<()> {
        if let Some(r) = self.rrd {
            #[cfg(feature = "rerun")]
            r.finish()?;
            #[cfg(not(feature = "rerun"))]
            match r {}
        }
        crate::fleet_run::finish(self.files)
    }
}

/// The fleet's recorder thread: each input the tick hands over onto the tape (as its vehicle's
/// record), each tick's states into the vehicles' CSVs and the Rerun recording, everything
/// flushed at least every [`crate::record::FLUSH_PERIOD`], until the tick has finished and the
/// queues are empty; then the tape's `End` and the last flush.
fn record(
    tape: Option<(
        crate::record::tape::TapeWriter,
        &crossbeam_queue::ArrayQueue<(u32, TapeEvent)>,
    )>,
    states: Option<(StatesOut, &Batches)>,
    shared: &Shared,
) -> anyhow::Result<()> {
    let (mut writer, queue) = match tape {
        Some((w, q)) => (Some(w), Some(q)),
        None => (None, None),
    };
    let mut states = states;
    let mut last_flush = std::time::Instant::now();
    loop {
        let finished = shared.finished.load(Ordering::SeqCst);
        let mut any = false;
        if let (Some(w), Some(q)) = (writer.as_mut(), queue) {
            while let Some((vehicle, e)) = q.pop() {
                any = true;
                let r = super::tape_record(e)?;
                let r = if vehicle as usize == FLEET_WIDE {
                    r
                } else {
                    secv_schemas::tape::TapeRecord::Of {
                        vehicle,
                        record: Box::new(r),
                    }
                };
                w.write(&r)?;
            }
        }
        if let Some((out, b)) = states.as_mut() {
            while let Some(batch) = b.full.pop() {
                any = true;
                out.write(&batch)?;
                let _ = b.free.push(batch);
            }
        }
        if last_flush.elapsed() >= crate::record::FLUSH_PERIOD {
            last_flush = std::time::Instant::now();
            if let Some(w) = writer.as_mut() {
                w.flush()?;
            }
            if let Some((out, _)) = states.as_mut() {
                out.flush()?;
            }
        }
        if finished && !any {
            break;
        }
        if !any {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    if let Some(w) = writer.as_mut() {
        w.finish()?;
    }
    match states {
        Some((out, _)) => out.finish(),
        None => Ok(()),
    }
}

/// While a lockstep fleet waits, its states go out again this often, ns.
const LOCKSTEP_REPUBLISH_NS: u64 = 200_000_000;

/// What a fleet's tick had no room for, by queue.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FleetDropped {
    /// States (a whole batch's) for the publisher.
    pub states: u64,
    /// Ticks of states for the CSV writer.
    pub record: u64,
    /// Inputs for the tape.
    pub tape: u64,
    /// Collisions for the event thread.
    pub collisions: u64,
}

/// The tick of a served fleet: what it takes from the vehicles' inboxes, the lockstep it keeps,
/// the step, and what it hands over (states to the publisher, every tick's states to the CSV
/// writer, inputs to the tape, collisions and lockstep departures to the event thread). It
/// neither allocates, locks nor logs (`server/tests/no_alloc.rs`); what it has no room for is
/// counted in [`FleetTick::dropped`].
pub struct FleetTick<'a> {
    /// The fleet.
    pub fleet: &'a mut Fleet,
    /// Each vehicle's inbox, in the fleet's order.
    pub inboxes: Vec<Arc<crossbeam_queue::ArrayQueue<Inbound>>>,
    /// Each vehicle's ring of the tick's events (a fleet raises only `LockstepLeft`).
    pub tick_events: Vec<Arc<crossbeam_queue::ArrayQueue<TickEvent>>>,
    /// The fleet's counters.
    pub shared: &'a Shared,
    /// The publisher's batches.
    pub batches: &'a Batches,
    /// The CSV writer's batches, when CSVs are written.
    pub records: Option<&'a Batches>,
    /// The tape writer's queue, when a tape is written: (vehicle, input), `u32::MAX` for the
    /// whole fleet's `Progress`.
    pub tape: Option<&'a crossbeam_queue::ArrayQueue<(u32, TapeEvent)>>,
    /// Collisions for the event thread, as (vehicle, vehicle, tick).
    pub collisions: &'a crossbeam_queue::ArrayQueue<(u32, u32, u64)>,
    /// Who a lockstep fleet waits for.
    members: Lockstep,
    /// Whether the fleet runs in lockstep.
    pub lockstep: bool,
    /// States go out every this many ticks.
    pub state_every: u64,
    /// The publisher, woken when a batch is handed over.
    pub wake: Option<std::thread::Thread>,
    /// The vehicles this daemon steps and publishes, by index (every one but in a world split
    /// over daemons).
    pub which: Vec<u32>,
    /// In a world split over daemons: the other daemons' bodies, and this one's states for
    /// them.
    pub link: Option<super::hosts::Link<'a>>,
    /// The link's publisher, woken when a batch is handed over.
    pub link_wake: Option<std::thread::Thread>,
    /// The link's states go out every this many ticks.
    pub link_every: u64,
    /// Whether the daemon is stopping (a lockstep tick waiting for a free batch gives up).
    pub stopper: &'a Stopper,
    /// What had no room.
    pub dropped: FleetDropped,
    last_progress_ns: u64,
}

impl<'a> FleetTick<'a> {
    /// A tick of `fleet` (states out every tick, no CSV, no tape, nobody woken), in lockstep
    /// with the silence limit `lockstep` (ns) if given.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        fleet: &'a mut Fleet,
        inboxes: Vec<Arc<crossbeam_queue::ArrayQueue<Inbound>>>,
        tick_events: Vec<Arc<crossbeam_queue::ArrayQueue<TickEvent>>>,
        shared: &'a Shared,
        batches: &'a Batches,
        collisions: &'a crossbeam_queue::ArrayQueue<(u32, u32, u64)>,
        stopper: &'a Stopper,
        lockstep: Option<u64>,
    ) -> Self {
        let n = fleet.ids().len();
        FleetTick {
            fleet,
            inboxes,
            tick_events,
            shared,
            batches,
            records: None,
            tape: None,
            collisions,
            members: Lockstep::new(n, lockstep.unwrap_or(u64::MAX)),
            lockstep: lockstep.is_some(),
            state_every: 1,
            wake: None,
            which: (0..n as u32).collect(),
            link: None,
            link_wake: None,
            link_every: 1,
            stopper,
            dropped: FleetDropped::default(),
            last_progress_ns: super::clock::now_ns(),
        }
    }

    /// An input for the tape (with no room: counted, and the tape no longer replays the run).
    fn tape_input(&mut self, i: usize, e: TapeEvent) {
        if let Some(q) = self.tape
            && q.push((i as u32, e)).is_err()
        {
            self.dropped.tape += 1;
        }
    }

    /// Every vehicle's state of this tick into a batch for the publisher. In real time a batch
    /// with no room is dropped and counted; in lockstep, where a controller waits for each
    /// state it answers, the tick waits for the publisher instead.
    pub fn hand_over(&mut self) {
        let n = self.which.len() as u64;
        let (lockstep, stopper) = (self.lockstep, self.stopper);
        let handed = hand(
            self.batches,
            lockstep,
            stopper,
            self.wake.as_ref(),
            self.fleet,
            &self.which,
        );
        if !handed {
            self.dropped.states += n;
        }
    }

    /// This daemon's states of this tick for the other daemons of its world (in lockstep,
    /// where they wait for them, the tick waits for room rather than drop them).
    pub fn hand_over_link(&mut self) {
        let Some(link) = self.link.as_mut() else {
            return;
        };
        let handed = hand(
            link.batches,
            self.lockstep,
            self.stopper,
            self.link_wake.as_ref(),
            self.fleet,
            &self.which,
        );
        if !handed {
            link.dropped += 1;
        }
        link.last_sent_ns = super::clock::now_ns();
    }

    /// While this daemon waits (for the world's start, or in lockstep for the others): its
    /// link's states again once [`super::hosts::LINK_REPUBLISH_NS`] has passed since the last
    /// went out, for a daemon that joined late or lost one.
    pub fn republish_link(&mut self, now_ns: u64) {
        if self.link.as_ref().is_some_and(|l| {
            now_ns.saturating_sub(l.last_sent_ns) > super::hosts::LINK_REPUBLISH_NS
        }) {
            self.hand_over_link();
        }
    }

    /// In a world split over daemons, before a real-time tick: the other vehicles where their
    /// newest reports put them.
    pub fn meet_remote(&mut self) {
        if let Some(link) = self.link.as_mut() {
            link.absorb(self.fleet.tick());
        }
        self.apply_link();
    }

    /// The other daemons' bodies into the fleet ([`super::hosts::Link::apply`]), each onto the
    /// tape as the contacts met it (a replay meets them so again).
    fn apply_link(&mut self) {
        let Some(link) = self.link.as_mut() else {
            return;
        };
        let tick = self.fleet.tick();
        let (tape, dropped) = (self.tape, &mut self.dropped.tape);
        link.apply(self.fleet, |i, body| {
            let e = TapeEvent::Body {
                tick,
                body: body.copied(),
            };
            if let Some(q) = tape
                && q.push((i as u32, e)).is_err()
            {
                *dropped += 1;
            }
        });
    }

    /// Takes everything waiting in the vehicles' inboxes: commands (onto the tape when
    /// accepted, and as lockstep answers), joins and leaves.
    pub fn drain_inboxes(&mut self) {
        for i in 0..self.inboxes.len() {
            while let Some(msg) = self.inboxes[i].pop() {
                let Some(sim) = self.fleet.sim_mut(i) else {
                    break;
                };
                let tick = sim.tick();
                match msg {
                    Inbound::Command {
                        slot,
                        answers,
                        period_ticks,
                        cmd,
                    } => {
                        let taken = matches!(sim.accept(usize::from(slot), &cmd), Accepted::Yes(_));
                        if taken {
                            self.tape_input(i, TapeEvent::Command { tick, slot, cmd });
                        }
                        self.members.answer(i, slot, answers, period_ticks);
                    }
                    Inbound::Join {
                        slot,
                        lockstep: member,
                        name,
                    } => {
                        let join = TapeEvent::Join {
                            tick,
                            slot,
                            lockstep: member,
                            name,
                        };
                        self.tape_input(i, join);
                        self.members.join(i, slot, member, name);
                    }
                    Inbound::Leave { slot } => {
                        let _ = sim.release(usize::from(slot));
                        self.tape_input(i, TapeEvent::Leave { tick, slot });
                        self.members.leave(i, slot);
                    }
                    // (Steps and swaps are not served for a fleet.)
                    Inbound::Step(_) | Inbound::Swap(_) => {}
                }
            }
        }
    }

    /// In lockstep: whether every member has answered, so that the fleet may step. If not, the
    /// silent members leave lockstep (each with an event on its vehicle's ring) and the states
    /// go out again every [`LOCKSTEP_REPUBLISH_NS`], for a controller that joined late or lost
    /// a sample.
    pub fn lockstep_allows(&mut self, now_ns: u64) -> bool {
        let tick = self.fleet.tick();
        let others = match self.link.as_mut() {
            Some(link) => {
                link.absorb(tick);
                link.ready(self.fleet.owned(), tick)
            }
            None => true,
        };
        // A daemon of a split world without a member of its own waits only for the others, once
        // another daemon has one (as one daemon, a split world waits for some member).
        let own = match self.link.as_ref() {
            Some(link) => {
                let mine = self.members.any_member();
                link.remote.members.store(mine, Ordering::Release);
                self.members.ready(tick)
                    || (!mine && link.remote.peer_members.load(Ordering::Acquire))
            }
            None => self.members.ready(tick),
        };
        if own && others {
            self.apply_link();
            self.members.progressed();
            self.last_progress_ns = now_ns;
            return true;
        }
        self.republish_link(now_ns);
        if !own {
            let (rings, shared) = (&self.tick_events, self.shared);
            self.members.expel_silent(now_ns, tick, false, |i, name| {
                let left = TickEvent::LockstepLeft { tick, name };
                if rings.get(i).is_some_and(|r| r.push(left).is_err()) {
                    shared.event_dropped.fetch_add(1, Ordering::Relaxed);
                }
            });
        }
        if now_ns.saturating_sub(self.last_progress_ns) > LOCKSTEP_REPUBLISH_NS {
            self.hand_over();
            self.last_progress_ns = now_ns;
        }
        false
    }

    /// One tick: the fleet's step, its collisions, its states out (to the publisher at the
    /// state rate, to the CSV writer every tick) and the tape's progress mark.
    pub fn step(&mut self) {
        self.fleet.step();
        let tick = self.fleet.tick();
        self.shared.tick.store(tick, Ordering::Relaxed);
        for c in self.fleet.collisions() {
            if self.collisions.push((c.a, c.b, tick)).is_err() {
                self.dropped.collisions += 1;
            }
        }
        if tick.is_multiple_of(self.link_every) {
            self.hand_over_link();
        }
        if tick.is_multiple_of(self.state_every) {
            self.hand_over();
        }
        if let Some(rec) = self.records {
            match rec.free.pop() {
                Some(mut b) => {
                    b.fill(self.fleet, &self.which);
                    if let Err(b) = rec.full.push(b) {
                        let _ = rec.free.push(b);
                        self.dropped.record += 1;
                    }
                }
                None => self.dropped.record += 1,
            }
        }
        if tick.is_multiple_of(TAPE_PROGRESS_TICKS) {
            self.tape_input(FLEET_WIDE, TapeEvent::Progress { tick });
        }
    }
}

/// The states of the vehicles `which` names into a free batch of `batches` for its reader
/// (`wake`, woken), `false` if none was free or the reader's queue had no room. In lockstep,
/// where a reader waits for each state, it waits for a free batch (until `stopper` stops).
fn hand(
    batches: &Batches,
    lockstep: bool,
    stopper: &Stopper,
    wake: Option<&std::thread::Thread>,
    fleet: &Fleet,
    which: &[u32],
) -> bool {
    let b = loop {
        match batches.free.pop() {
            Some(b) => break Some(b),
            None if lockstep && !stopper.stopped() => {
                if let Some(t) = wake {
                    t.unpark();
                }
                std::thread::park_timeout(Duration::from_micros(100));
            }
            None => break None,
        }
    };
    let handed = match b {
        Some(mut b) => {
            b.fill(fleet, which);
            match batches.full.push(b) {
                Ok(()) => true,
                Err(b) => {
                    let _ = batches.free.push(b);
                    false
                }
            }
        }
        None => false,
    };
    if let Some(t) = wake {
        t.unpark();
    }
    handed
}

/// Rate of `secv/fleet/poses`, Hz.
pub const POSES_HZ: f64 = 10.0;

/// Default state rate of a fleet's vehicles, Hz: a fleet of a thousand at 1 kHz would be a
/// million messages a second.
pub const FLEET_STATE_HZ: f64 = 100.0;

/// What a fleet's run did.
#[derive(Debug, Clone, Copy)]
pub struct FleetServeSummary {
    /// Ticks run.
    pub ticks: u64,
    /// Vehicles.
    pub vehicles: usize,
    /// The tick's start lateness.
    pub lateness: super::clock::Percentiles,
    /// Ticks that started more than a period late.
    pub overruns: u64,
    /// States published on `secv/fleet/states`, over every vehicle.
    pub states_published: u64,
    /// States put on a vehicle's own `secv/<id>/state` (only while a subscriber matches it).
    pub vehicle_states_put: u64,
    /// States the publisher's rings had no room for.
    pub states_dropped: u64,
    /// Pairs of bodies that started to touch.
    pub collisions: u64,
    /// Collisions the event thread's queue had no room for (they are not published).
    pub collisions_dropped: u64,
    /// Commands refused (decode, range, name, session, rate), over every vehicle.
    pub rejected: u64,
    /// Inputs the tape's queue had no room for (the tape then does not replay the run).
    pub tape_dropped: u64,
    /// Ticks whose states the CSV writer's batches had no room for (rows missing).
    pub record_dropped: u64,
    /// In a split world: other daemons' messages refused.
    pub remote_rejected: u64,
    /// In a split world: how late other daemons' states arrived (real time).
    pub remote_age: super::clock::Percentiles,
    /// In a split world: how many ticks old the other vehicles' bodies were when met.
    pub remote_age_ticks: super::clock::Percentiles,
}

/// Serves the fleet of `cfg.scenario` until `stopper` says stop or `cfg.duration_s` runs out.
pub fn serve_fleet(cfg: &ServeConfig, stopper: &Stopper) -> anyhow::Result<FleetServeSummary> {
    let path = cfg
        .scenario
        .as_ref()
        .ok_or_else(|| anyhow!("a fleet is served from its scenario file"))?;
    let lockstep = cfg.clock == ClockMode::Lockstep;
    for (what, given) in [
        ("--rerun-connect", cfg.record.rerun_connect.is_some()),
        ("--sensors", cfg.record.sensors.is_some()),
    ] {
        if given {
            anyhow::bail!(
                "{what}: not built for a fleet yet ({} has [[fleet]])",
                path.display()
            );
        }
    }
    if (cfg.rate_hz - StepConfig::SECV_1KHZ.rate_hz).abs() > 1e-9 {
        anyhow::bail!("--rate-hz: a fleet runs at 1000 Hz");
    }
    // In lockstep every tick's states by default: a controller answers the states it is sent.
    let state_hz = cfg.state_hz.unwrap_or(if lockstep {
        cfg.rate_hz
    } else {
        FLEET_STATE_HZ
    });
    if !(state_hz.is_finite() && state_hz > 0.0 && state_hz <= cfg.rate_hz) {
        anyhow::bail!("--state-hz {state_hz}: must lie in (0, {}]", cfg.rate_hz);
    }
    let state_every = (cfg.rate_hz / state_hz).round().max(1.0) as u64;
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    let world = fleet_world_of(path)?;
    let mut fleet = Fleet::from_world(&world, StepConfig::SECV_1KHZ, workers)?;
    // A world split over daemons: the vehicles this one steps.
    let placement = if cfg.own.is_empty() {
        if cfg.host.is_some() || cfg.link_hz.is_some() {
            anyhow::bail!("--host and --link-hz are for a daemon among others: they need --own");
        }
        None
    } else {
        if let Some(hz) = cfg.link_hz
            && (lockstep || !(hz.is_finite() && hz > 0.0 && hz <= cfg.rate_hz))
        {
            anyhow::bail!(
                "--link-hz {hz}: in real time it must lie in (0, {}]; lockstep sends every tick",
                cfg.rate_hz
            );
        }
        let p = super::hosts::Placement::of(fleet.ids(), &cfg.own, cfg.host.as_deref())?;
        fleet.set_owned(&p.owned).map_err(anyhow::Error::msg)?;
        Some(p)
    };
    let which: Vec<u32> = (0..fleet.ids().len() as u32)
        .filter(|&i| fleet.owned()[i as usize])
        .collect();
    let watchdog_s = cfg.watchdog_ms / 1e3;
    for i in 0..fleet.ids().len() {
        if let Some(sim) = fleet.sim_mut(i) {
            sim.set_watchdog_s(watchdog_s);
        }
    }
    // The next tick is a period away: a worker spinning for it would only take the CPU from
    // the publisher (at 1000 SECVs, 5.5 % of the states dropped with the default spins, none
    // without; `secv-bench fleet --serve 1000`).
    fleet.set_worker_spin_ns(0);
    // Each vehicle's file, for its `srv/params`.
    let (scenario, _, _) = crate::sim::world::parse_world(&world.world)?;
    let vehicle_toml = |i: usize| -> &str {
        let named = scenario.fleet.get(i).and_then(|e| e.file.as_ref());
        named
            .and_then(|f| {
                let name = f.display().to_string();
                world.vehicles.iter().find(|(n, _)| *n == name)
            })
            .map_or(&world.world.vehicle_toml, |(_, w)| &w.vehicle_toml)
    };
    let n = fleet.ids().len();
    let (mut zconfig, access) =
        front::server_config(&cfg.listen, cfg.zenoh_config.as_deref(), cfg.insecure)?;
    front::add_connect(&mut zconfig, &cfg.connect)?;
    let session = zenoh::open(zconfig).wait().map_err(zerr)?;
    let period_ns = (1e9 / cfg.rate_hz).round() as u64;
    // One set of counters for the whole fleet (each vehicle's would be two histograms each).
    let shared = Arc::new(Shared::new(period_ns));
    let mut fronts = Vec::with_capacity(n);
    let mut keep = Vec::new();
    let mut tokens = Vec::new();
    let mut event_rx = Vec::with_capacity(n);
    let mut queryables = Vec::with_capacity(2 * n);
    let all_ids: Arc<Vec<String>> = Arc::new(
        which
            .iter()
            .map(|&i| fleet.ids()[i as usize].as_str().to_string())
            .collect(),
    );
    let ground = scenario.ground.describe();
    for (i, (id, sim)) in fleet.ids().iter().zip(fleet.sims()).enumerate() {
        let (tx, rx) = mpsc::sync_channel(front::EVENT_QUEUE);
        let f = Arc::new(Front {
            id: id.clone(),
            queues: Queues::for_fleet(),
            shared: shared.clone(),
            registry: Registry::new(),
            limits: Mutex::new(Limits::of(sim.vehicle().params())),
            events: tx,
            tick_thread: Mutex::new(None),
        });
        event_rx.push((id.clone(), rx));
        fronts.push(f.clone());
        if !fleet.owned()[i] {
            // Another daemon's vehicle: its keys are that daemon's.
            continue;
        }
        // `srv/info`: this vehicle, the daemon's rate and clock, the scenario and its ground,
        // the tick now, and every vehicle served.
        let (vehicles, tick_of) = (all_ids.clone(), shared.clone());
        let (me, scenario_name, ground) =
            (id.to_string(), path.display().to_string(), ground.clone());
        let (rate_hz, clock) = (cfg.rate_hz, cfg.clock);
        queryables.push(
            session
                .declare_queryable(id.srv(Service::Info))
                .callback(move |q| {
                    let info = wire::encode(&InfoReply {
                        schema: SCHEMA_VERSION,
                        vehicle_id: me.clone(),
                        rate_hz,
                        clock,
                        scenario: scenario_name.clone(),
                        ground: ground.clone(),
                        tick: tick_of.tick.load(Ordering::Relaxed),
                        vehicles: vehicles.to_vec(),
                    });
                    if let Err(e) = q.reply(q.key_expr().clone(), info).wait() {
                        tracing::warn!("srv/info: {e}");
                    }
                })
                .wait()
                .map_err(zerr)?,
        );
        let v = sim.vehicle();
        let params = wire::encode(&ParamsReply {
            schema: SCHEMA_VERSION,
            name: super::vehicle_name(vehicle_toml(i)),
            vehicle_toml: vehicle_toml(i).to_string(),
            summary: super::vehicle_summary(v.params(), v.mu(), cfg.rate_hz),
        });
        queryables.push(
            session
                .declare_queryable(id.srv(Service::Params))
                .callback(move |q| {
                    if let Err(e) = q.reply(q.key_expr().clone(), params.clone()).wait() {
                        tracing::warn!("srv/params: {e}");
                    }
                })
                .wait()
                .map_err(zerr)?,
        );
        keep.push(front::declare_inputs(&session, &f)?);
        tokens.push(
            session
                .liveliness()
                .declare_token(id.alive_server())
                .wait()
                .map_err(zerr)?,
        );
    }
    tracing::info!(vehicles = n, listen = %cfg.listen, state_hz, workers, "serving a fleet");
    if access == front::Access::LocalOpen {
        tracing::warn!("access: {access}");
    } else {
        tracing::info!("access: {access}");
    }
    let ticks_max = cfg
        .duration_s
        .map(|d| (d * cfg.rate_hz).round() as u64)
        .unwrap_or(u64::MAX);
    let states_published = std::sync::atomic::AtomicU64::new(0);
    let put_each = std::sync::atomic::AtomicU64::new(0);
    // Collisions the tick saw, as (vehicle, vehicle, tick), for the event thread to publish.
    let collisions: crossbeam_queue::ArrayQueue<(u32, u32, u64)> =
        crossbeam_queue::ArrayQueue::new(COLLISION_QUEUE);
    let lateness = &shared.lateness;
    let mine = which.len();
    let batches = Batches::new(mine, BATCHES);
    // The recordings: the tape (every input, each vehicle's by its index) and one CSV per
    // vehicle (every tick's states, in batches of their own), written by one thread.
    let tape_writer = match &cfg.record.tape {
        Some(p) => {
            let mut w = crate::record::tape::TapeWriter::create(
                p,
                &crate::record::tape::fleet_header(
                    "serve",
                    &world,
                    StepConfig::SECV_1KHZ,
                    watchdog_s,
                ),
            )?;
            // A daemon of a split world: which vehicles it steps, before anything else (the
            // others' bodies follow as its contacts meet them).
            if placement.is_some() {
                w.write(&secv_schemas::tape::TapeRecord::Placement {
                    owned: which.clone(),
                })?;
            }
            Some(w)
        }
        None => None,
    };
    let tape_queue = tape_writer
        .is_some()
        .then(|| crossbeam_queue::ArrayQueue::<(u32, TapeEvent)>::new(TAPE_QUEUE));
    let tape_q = tape_queue.as_ref();
    let csv_files = match &cfg.record.csv {
        // (The daemon's own vehicles: `which`, as `Fleet::owned` says.)
        Some(dir) => Some(crate::fleet_run::csv_files(dir, &fleet)?),
        None => None,
    };
    let rrd: Option<FleetRecording> = match &cfg.record.rrd {
        #[cfg(feature = "rerun")]
        Some(f) => Some(crate::record::fleet_rrd::FleetRrd::create(
            f,
            &format!("secv serve {}", path.display()),
            &fleet,
            cfg.record.record_hz,
        )?),
        #[cfg(not(feature = "rerun"))]
        Some(f) => anyhow::bail!(
            "{}: this build of secv has no Rerun recording (built without the `rerun` feature)",
            f.display()
        ),
        None => None,
    };
    let csv_batches =
        (csv_files.is_some() || rrd.is_some()).then(|| Batches::new(mine, record_batches(mine)));
    let csv_q = csv_batches.as_ref();
    let ground = crate::fleet_run::on_ground(&fleet);
    let mut dropped = FleetDropped::default();
    let ids: Vec<String> = all_ids.to_vec();
    let own_fronts: Vec<Arc<Front>> = which.iter().map(|&i| fronts[i as usize].clone()).collect();
    let outputs = Outputs::declare(&session, &own_fronts)?;
    // The link to the other daemons of a split world: their states in, this one's out.
    let remote = placement
        .as_ref()
        .map(|p| Arc::new(super::hosts::Remote::new(&fleet, p, period_ns, lockstep)));
    let age_ticks = Histogram::new(period_ns);
    let link_batches = Batches::new(mine, BATCHES);
    let link_io = match (&remote, &placement) {
        (Some(r), Some(p)) => Some(super::hosts::declare(&session, r, &p.host)?),
        _ => None,
    };
    let (ticks, fleet_collisions) = std::thread::scope(|scope| -> anyhow::Result<(u64, u64)> {
        let publisher = scope.spawn(|| {
            publish(
                &outputs,
                &ids,
                &batches,
                &shared,
                &states_published,
                &put_each,
            )
        });
        let publisher_thread = publisher.thread().clone();
        let link_publisher = match (&link_io, &remote) {
            (Some(io), Some(r)) => {
                let (ids, b, fin) = (&ids, &link_batches, &shared.finished);
                Some(scope.spawn(move || super::hosts::publish_link(&io.publisher, r, ids, b, fin)))
            }
            _ => None,
        };
        let recorder = (tape_writer.is_some() || csv_q.is_some()).then(|| {
            let out = csv_q.is_some().then(|| StatesOut {
                files: csv_files.unwrap_or_default(),
                ground,
                rrd,
                dt_s: StepConfig::SECV_1KHZ.dt_s(),
            });
            let (writer, shared) = (tape_writer, &shared);
            scope.spawn(move || record(writer.zip(tape_q), out.zip(csv_q), shared))
        });
        let (session_ref, shared_ref, collisions_ref) = (&session, &shared, &collisions);
        let fronts_ref = &fronts;
        let hosts = remote
            .as_ref()
            .zip(link_io.as_ref())
            .map(|(r, io)| HostsWatch {
                remote: r,
                diag: &io.diag,
                age_ticks: &age_ticks,
                period_ns,
            });
        let owned_ref = fleet.owned().to_vec();
        let events = scope.spawn(move || {
            events_loop(
                session_ref,
                event_rx,
                fronts_ref,
                collisions_ref,
                shared_ref,
                &owned_ref,
                hosts,
            )
        });
        // A command or a join wakes the tick waiting in lockstep.
        for f in &fronts {
            *f.tick_thread.lock().unwrap_or_else(|p| p.into_inner()) = Some(std::thread::current());
        }
        // The tick, on this thread.
        let rt_on = match cfg.rt {
            RtMode::Off => false,
            mode => match rt::make_realtime() {
                Ok(_) => fleet.make_workers_realtime(rt::FIFO_PRIORITY).is_ok(),
                Err(e) if mode == RtMode::On => return Err(anyhow!("--rt on: {e}")),
                Err(e) => {
                    tracing::warn!("real-time scheduling refused ({e}): running without it");
                    false
                }
            },
        };
        tracing::info!(rt = rt_on, lockstep, "fleet tick starts");
        let mut tick = FleetTick::new(
            &mut fleet,
            fronts.iter().map(|f| f.queues.inbox.clone()).collect(),
            fronts.iter().map(|f| f.queues.events.clone()).collect(),
            &shared,
            &batches,
            &collisions,
            stopper,
            lockstep.then_some((cfg.lockstep_silence_ms * 1e6) as u64),
        );
        tick.records = csv_q;
        tick.tape = tape_q;
        tick.state_every = state_every;
        tick.wake = Some(publisher_thread.clone());
        tick.which = which.clone();
        tick.link_every = cfg
            .link_hz
            .map_or(1, |hz| (cfg.rate_hz / hz).round().max(1.0) as u64);
        if let Some(r) = &remote {
            tick.link = Some(super::hosts::Link::new(r, &link_batches, &age_ticks));
            tick.link_wake = link_publisher.as_ref().map(|p| p.thread().clone());
            let _ = r.waker.set(std::thread::current());
        }
        let mut schedule = Schedule::new(period_ns);
        if let Some(r) = &remote {
            // The world's start: every other daemon heard, and in real time the instant of
            // tick 0 agreed.
            match super::hosts::start(&mut tick, r, lockstep, stopper) {
                Ok(Some(t0_ns)) => schedule = Schedule::starting_at(t0_ns, period_ns),
                Ok(None) => {}
                Err(e) => {
                    // (The other threads end once the tick has finished.)
                    shared.finished.store(true, Ordering::SeqCst);
                    return Err(e);
                }
            }
        }
        if lockstep {
            // The first state, for the controllers to answer.
            tick.hand_over();
        }
        while tick.fleet.tick() < ticks_max && !stopper.stopped() {
            if !lockstep {
                let start = schedule.wait(cfg.spin_us * 1000);
                lateness.record(start.late_ns);
                shared
                    .overruns
                    .fetch_add(u64::from(start.overrun), Ordering::Relaxed);
                tick.meet_remote();
            }
            tick.drain_inboxes();
            if lockstep && !tick.lockstep_allows(super::clock::now_ns()) {
                std::thread::park_timeout(Duration::from_micros(200));
                continue;
            }
            tick.step();
        }
        dropped = tick.dropped;
        // The tape's last mark, however long its writer takes to make room.
        if let Some(q) = tape_q {
            let mut last = (
                FLEET_WIDE as u32,
                TapeEvent::Progress { tick: fleet.tick() },
            );
            while let Err(back) = q.push(last) {
                last = back;
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        shared.finished.store(true, Ordering::SeqCst);
        publisher
            .join()
            .map_err(|_| anyhow!("the fleet's publisher panicked"))??;
        if let Some(p) = link_publisher {
            p.join()
                .map_err(|_| anyhow!("the link's publisher panicked"))??;
        }
        events
            .join()
            .map_err(|_| anyhow!("the fleet's event thread panicked"))??;
        if let Some(r) = recorder {
            r.join()
                .map_err(|_| anyhow!("the fleet's recorder panicked"))?
                .context("the fleet's recording")?;
        }
        Ok((fleet.tick(), fleet.collisions_total()))
    })?;
    if dropped.tape > 0 {
        tracing::error!(
            lost = dropped.tape,
            "the tape's writer fell behind and inputs were lost: the tape does not replay this run"
        );
    }
    if dropped.record > 0 {
        tracing::error!(
            ticks = dropped.record,
            "the CSV writer fell behind: rows are missing"
        );
    }
    drop(tokens);
    drop(queryables);
    drop(keep);
    drop(link_io);
    session.close().wait().map_err(zerr)?;
    Ok(FleetServeSummary {
        ticks,
        vehicles: mine,
        lateness: lateness.percentiles(),
        overruns: shared.overruns.load(Ordering::Relaxed),
        states_published: states_published.load(Ordering::Relaxed),
        vehicle_states_put: put_each.load(Ordering::Relaxed),
        states_dropped: dropped.states,
        collisions: fleet_collisions,
        collisions_dropped: dropped.collisions,
        rejected: shared
            .rejected
            .iter()
            .map(|r| r.load(Ordering::Relaxed))
            .sum(),
        tape_dropped: dropped.tape,
        record_dropped: dropped.record,
        remote_rejected: remote
            .as_ref()
            .map_or(0, |r| r.rejected.load(Ordering::Relaxed)),
        remote_age: remote
            .as_ref()
            .map_or_else(Default::default, |r| r.age.percentiles()),
        remote_age_ticks: age_ticks.percentiles(),
    })
}

/// The fleet's state outputs, declared before the tick starts (declaring a thousand
/// vehicles' publishers and their matching listeners takes seconds, as each one's matching is
/// computed against every subscriber the daemon has).
struct Outputs<'s> {
    /// Each vehicle's `secv/<id>/state`, and whether a subscriber matches it now.
    each: Vec<(zenoh::pubsub::Publisher<'s>, Arc<AtomicBool>)>,
    states: zenoh::pubsub::Publisher<'s>,
    poses: zenoh::pubsub::Publisher<'s>,
}

impl<'s> Outputs<'s> {
    fn declare(session: &'s zenoh::Session, fronts: &[Arc<Front>]) -> anyhow::Result<Self> {
        // A vehicle's state is put only while some other session subscribes to it: a thousand
        // vehicles' states at 100 Hz are 100 000 messages a second to encode and put, which one
        // thread does not keep up with beside the fleet's batches (`secv-bench fleet --serve
        // 1000`: 40 % of the batches dropped), and which nobody may read.
        let each = fronts
            .iter()
            .map(|f| {
                let p = session
                    .declare_publisher(f.id.state())
                    .congestion_control(zenoh::qos::CongestionControl::Drop)
                    .priority(zenoh::qos::Priority::DataHigh)
                    .allowed_destination(zenoh::sample::Locality::Remote)
                    .wait()
                    .map_err(zerr)?;
                let now = p.matching_status().wait().map_or(true, |m| m.matching());
                let flag = Arc::new(AtomicBool::new(now));
                let f = flag.clone();
                p.matching_listener()
                    .callback(move |m| f.store(m.matching(), Ordering::Relaxed))
                    .background()
                    .wait()
                    .map_err(zerr)?;
                Ok((p, flag))
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(Outputs {
            each,
            states: front::state_publisher(session, VehicleId::fleet_states())?,
            poses: front::state_publisher(session, VehicleId::fleet_poses())?,
        })
    }
}

/// Puts every batch of states the tick hands over: first the whole batch on
/// `secv/fleet/states`, then each vehicle's state on its own `secv/<id>/state` if a subscriber
/// matches it; and `secv/fleet/poses` at [`POSES_HZ`] from the latest batch, until the tick
/// has finished.
fn publish(
    out: &Outputs<'_>,
    ids: &[String],
    batches: &Batches,
    shared: &Shared,
    published: &std::sync::atomic::AtomicU64,
    put_each: &std::sync::atomic::AtomicU64,
) -> anyhow::Result<()> {
    let mut poses = FleetPosesMsg {
        schema: SCHEMA_VERSION,
        tick: 0,
        sim_time_ns: 0,
        poses: Vec::with_capacity(ids.len()),
    };
    let poses_every_ns = (1e9 / POSES_HZ) as u64;
    let mut next_poses = super::clock::now_ns();
    let put = |p: &zenoh::pubsub::Publisher<'_>, bytes: Vec<u8>| {
        if let Err(e) = p.put(bytes).wait() {
            tracing::warn!("publish failed: {e}");
        }
    };
    // The batch's encoding in a buffer of the last one's size (a megabyte for a thousand
    // vehicles, grown by doubling it cost the publisher more than the encoding).
    let mut batch_bytes = 0usize;
    loop {
        let Some(batch) = batches.full.pop() else {
            if shared.finished.load(Ordering::SeqCst) && batches.full.is_empty() {
                return Ok(());
            }
            std::thread::park_timeout(Duration::from_millis(1));
            continue;
        };
        let msg = FleetStatesRef {
            schema: SCHEMA_VERSION,
            tick: batch.tick,
            sim_time_ns: batch.sim_time_ns,
            ids,
            states: &batch.states,
        };
        let bytes = wire::encode_sized(&msg, batch_bytes);
        batch_bytes = bytes.len();
        put(&out.states, bytes);
        for ((p, on), m) in out.each.iter().zip(&batch.states) {
            if on.load(Ordering::Relaxed) {
                put(p, wire::encode(m));
                put_each.fetch_add(1, Ordering::Relaxed);
            }
        }
        published.fetch_add(batch.states.len() as u64, Ordering::Relaxed);
        let now = super::clock::now_ns();
        if now >= next_poses {
            next_poses = now + poses_every_ns;
            (poses.tick, poses.sim_time_ns) = (batch.tick, batch.sim_time_ns);
            poses.poses.clear();
            poses
                .poses
                .extend(ids.iter().zip(&batch.states).map(|(id, m)| FleetPose {
                    id: id.clone(),
                    position_m: m.position_m,
                    yaw_rad: m.attitude_rad[2],
                    velocity_mps: m.velocity_mps,
                    yaw_rate_radps: m.rate_radps[2],
                }));
            put(&out.poses, wire::encode(&poses));
        }
        let _ = batches.free.push(batch);
    }
}

/// Publishes each vehicle's events on `secv/<id>/event`: controllers joining and leaving, and
/// each collision on both vehicles' keys.
/// What the event thread of a daemon of a split world watches: the other daemons (lost, back)
/// and its `diag`.
struct HostsWatch<'a> {
    remote: &'a super::hosts::Remote,
    diag: &'a zenoh::pubsub::Publisher<'static>,
    age_ticks: &'a Histogram,
    period_ns: u64,
}

#[allow(clippy::too_many_arguments)]
fn events_loop(
    session: &zenoh::Session,
    rx: Vec<(VehicleId, mpsc::Receiver<secv_schemas::wire::EventKind>)>,
    fronts: &[Arc<Front>],
    collisions: &crossbeam_queue::ArrayQueue<(u32, u32, u64)>,
    shared: &Shared,
    owned: &[bool],
    hosts: Option<HostsWatch<'_>>,
) -> anyhow::Result<()> {
    use secv_schemas::wire::{EventKind, EventMsg};
    let publishers = rx
        .iter()
        .map(|(id, _)| session.declare_publisher(id.event()).wait().map_err(zerr))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let put = |i: usize, tick: u64, kind: EventKind| -> anyhow::Result<()> {
        let msg = EventMsg {
            schema: SCHEMA_VERSION,
            tick,
            kind,
        };
        publishers[i]
            .put(wire::encode(&msg))
            .wait()
            .map_err(zerr)
            .context("an event")
    };
    let mut next_diag = super::clock::now_ns();
    let mut reported = [false; secv_schemas::wire::RejectReason::ALL.len()];
    loop {
        // A fleet's rejections are counted fleet-wide, not by vehicle: each reason is said
        // once here, and the summary counts them all.
        for r in shared.newly_rejected(&mut reported) {
            tracing::warn!(reason = ?r, "a command rejected (reported once per reason)");
        }
        // (Read before the queues are drained: a collision of the last tick goes out too.)
        let finished = shared.finished.load(Ordering::SeqCst);
        let mut any = false;
        if let Some(h) = &hosts {
            let now = super::clock::now_ns();
            for c in h.remote.watch(now) {
                any = true;
                let tick = shared.tick.load(Ordering::Relaxed);
                if c.lost {
                    tracing::warn!(host = %c.host, vehicles = c.vehicles.len(), tick, "a daemon of the world is lost");
                } else {
                    tracing::info!(host = %c.host, vehicles = c.vehicles.len(), tick, "a daemon of the world is back");
                }
                for &v in &c.vehicles {
                    put(
                        v as usize,
                        tick,
                        super::hosts::change_event(&c, &h.remote.host),
                    )?;
                }
            }
            if now >= next_diag {
                next_diag = now + 1_000_000_000;
                let msg = super::hosts::diag(
                    h.remote,
                    shared.tick.load(Ordering::Relaxed),
                    &shared.lateness,
                    shared.overruns.load(Ordering::Relaxed),
                    h.age_ticks,
                    h.period_ns,
                );
                if let Err(e) = h.diag.put(wire::encode(&msg)).wait() {
                    tracing::warn!("the host's diag: {e}");
                }
            }
        }
        while let Some((a, b, tick)) = collisions.pop() {
            any = true;
            let (a, b) = (a as usize, b as usize);
            let id = |i: usize| rx.get(i).map_or("?", |(v, _)| v.as_str()).to_string();
            tracing::info!(a = %id(a), b = %id(b), tick, "collision");
            // (In a split world each daemon speaks for its own vehicles.)
            if a < rx.len() && b < rx.len() {
                if owned[a] {
                    put(a, tick, EventKind::Collision { with: id(b) })?;
                }
                if owned[b] {
                    put(b, tick, EventKind::Collision { with: id(a) })?;
                }
            }
        }
        for (i, f) in fronts.iter().enumerate() {
            // Of the tick's events, a fleet raises only this one (its collisions come apart).
            while let Some(e) = f.queues.events.pop() {
                if let TickEvent::LockstepLeft { tick, name } = e {
                    any = true;
                    let name = name.as_str().to_string();
                    tracing::info!(vehicle = %f.id.as_str(), controller = %name, "left lockstep");
                    put(i, tick, EventKind::LockstepLeft { name })?;
                }
            }
        }
        for (i, (id, r)) in rx.iter().enumerate() {
            while let Ok(kind) = r.try_recv() {
                any = true;
                tracing::info!(vehicle = %id.as_str(), ?kind, "event");
                put(i, shared.tick.load(Ordering::Relaxed), kind)?;
            }
        }
        if finished {
            return Ok(());
        }
        if !any {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}
