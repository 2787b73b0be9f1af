//! The tick: what the real-time thread does every period, and the loops around it.
//!
//! Everything the tick touches was allocated before the loop started: commands arrive through a
//! bounded lock-free queue ([`Inbound`]), states leave through bounded lock-free rings, counters
//! are atomics. A new simulation (reset, scenario load) is built by another thread and swapped
//! in as a `Box`; the old one leaves through a queue so that it is freed elsewhere.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU64, Ordering};
use std::thread::Thread;

use crossbeam_queue::ArrayQueue;
use secv_schemas::tape::TapeWorld;
use secv_schemas::wire::{RejectReason, StateMsg, Watchdog};

use super::clock::{self, Histogram};
use crate::record::Recorded;
use crate::sim::arbiter::{Accepted, External, MAX_CONTROLLERS, WatchdogChange};
use crate::sim::{MAX_STRIKES_PER_TICK, Sim};

/// What other threads hand the tick. Commands travel inline, not boxed: a box would be freed
/// on the tick.
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
pub enum Inbound {
    /// A validated command from controller `slot`, answering the state of tick `answers`.
    Command {
        /// Controller slot.
        slot: u8,
        /// Tick answered (lockstep).
        answers: Option<u64>,
        /// Ticks the daemon may run past `answers` before waiting for this controller again.
        period_ticks: u32,
        /// The command.
        cmd: External,
    },
    /// A controller announced itself.
    Join {
        /// Controller slot.
        slot: u8,
        /// Whether the daemon waits for it in lockstep.
        lockstep: bool,
        /// Its name, for the tape.
        name: SlotName,
    },
    /// A controller's token went away.
    Leave {
        /// Controller slot.
        slot: u8,
    },
    /// Advance this many ticks (lockstep).
    Step(u32),
    /// Replace the simulation (reset or new scenario).
    Swap(Box<Sim>),
}

/// A controller's name carried inline (the tick frees nothing): up to 64 bytes, cut at a
/// character boundary beyond.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SlotName {
    len: u8,
    bytes: [u8; 64],
}

impl SlotName {
    /// The name, cut to 64 bytes.
    pub fn new(name: &str) -> Self {
        let mut end = name.len().min(64);
        while !name.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0u8; 64];
        bytes[..end].copy_from_slice(&name.as_bytes()[..end]);
        SlotName {
            len: end as u8,
            bytes,
        }
    }

    /// The name.
    pub fn as_str(&self) -> &str {
        std::str::from_utf8(&self.bytes[..self.len as usize]).unwrap_or_default()
    }
}

/// What the tick hands the tape writer (`record::tape`), in the order it applied it: plain
/// data, or a reference count it only increments, so that nothing is freed on the tick.
#[derive(Debug, Clone)]
#[allow(clippy::large_enum_variant)]
pub enum TapeEvent {
    /// An accepted command, applied before the step from `tick`.
    Command {
        /// Tick.
        tick: u64,
        /// Controller slot.
        slot: u8,
        /// The command.
        cmd: External,
    },
    /// A controller joined.
    Join {
        /// Tick.
        tick: u64,
        /// Controller slot.
        slot: u8,
        /// Lockstep.
        lockstep: bool,
        /// Name.
        name: SlotName,
    },
    /// A controller left; its commands were released.
    Leave {
        /// Tick.
        tick: u64,
        /// Controller slot.
        slot: u8,
    },
    /// A step budget was granted.
    Step {
        /// Tick.
        tick: u64,
        /// Ticks.
        ticks: u32,
    },
    /// A new simulation was swapped in at `tick` of the old one.
    World {
        /// Tick of the old one.
        tick: u64,
        /// What the new one was built from.
        world: Option<Arc<TapeWorld>>,
    },
    /// The watchdog changed.
    Watchdog {
        /// Tick.
        tick: u64,
        /// Change.
        change: WatchdogChange,
    },
    /// Every input before `tick` has been handed over.
    Progress {
        /// Tick.
        tick: u64,
    },
    /// In a world split over daemons, another daemon's vehicle as the contacts met it from
    /// `tick` on (`None`: its daemon lost, it left them).
    Body {
        /// Tick.
        tick: u64,
        /// The body.
        body: Option<crate::sim::fleet::RemoteBody>,
    },
}

/// Something the tick reports on `event`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TickEvent {
    /// A cone was struck.
    Cone {
        /// Tick.
        tick: u64,
        /// Cone index.
        cone: u32,
    },
    /// The watchdog changed.
    Watchdog {
        /// Tick.
        tick: u64,
        /// Change.
        change: WatchdogChange,
    },
    /// The scenario's time ran out.
    ScenarioEnd {
        /// Tick.
        tick: u64,
    },
    /// A new simulation was swapped in.
    Swapped,
    /// A lockstep member kept the others waiting too long and left lockstep.
    LockstepLeft {
        /// Tick.
        tick: u64,
        /// Its name.
        name: SlotName,
    },
}

/// Counters shared between the tick and the threads that report them.
pub struct Shared {
    /// Current tick.
    pub tick: AtomicU64,
    /// Simulations swapped in so far.
    pub swaps: AtomicU64,
    /// Tick-start lateness.
    pub lateness: Histogram,
    /// Ticks that started more than one period late.
    pub overruns: AtomicU64,
    /// Schedule slots skipped after overruns.
    pub skipped: AtomicU64,
    /// States the publisher ring had no room for.
    pub state_dropped: AtomicU64,
    /// Ticks of sensor measurements the publisher ring had no room for.
    pub sensor_dropped: AtomicU64,
    /// Queries the service queue had no room for.
    pub srv_dropped: AtomicU64,
    /// The recorder failed to write.
    pub recorder_failed: AtomicBool,
    /// States the recorder ring had no room for.
    pub record_dropped: AtomicU64,
    /// Events the event ring had no room for.
    pub event_dropped: AtomicU64,
    /// Rejected messages by reason.
    pub rejected: [AtomicU64; RejectReason::ALL.len()],
    /// Inbound messages the inbox had no room for.
    pub inbox_dropped: AtomicU64,
    /// Watchdog state (0 idle, 1 fed, 2 tripped).
    pub watchdog: AtomicU8,
    /// Set to end the loop.
    pub stop: AtomicBool,
    /// Set by the tick thread when it has left its loop.
    pub finished: AtomicBool,
    /// When the state of each recent tick was handed to the publisher (ns, monotonic), by
    /// `tick % STAMPS`, with the tick it belongs to.
    pub state_stamp_ns: Box<[AtomicU64]>,
    /// The tick each entry of `state_stamp_ns` belongs to.
    pub state_stamp_tick: Box<[AtomicU64]>,
    /// Round trip: from a state leaving the tick to the arrival of a command answering it.
    pub roundtrip: Histogram,
}

/// Recent ticks whose state hand-over times are kept for the round-trip measurement.
pub const STAMPS: usize = 4096;

impl Shared {
    /// The reasons of rejection counted since the daemon started that `reported` has not
    /// marked yet, now marked (for a log line and an event once per reason, off the tick).
    pub fn newly_rejected(
        &self,
        reported: &mut [bool; RejectReason::ALL.len()],
    ) -> Vec<RejectReason> {
        let mut new = Vec::new();
        for (i, r) in RejectReason::ALL.iter().enumerate() {
            if !reported[i] && self.rejected[i].load(Ordering::Relaxed) > 0 {
                reported[i] = true;
                new.push(*r);
            }
        }
        new
    }

    /// Fresh counters for a loop of period `period_ns`.
    pub fn new(period_ns: u64) -> Self {
        Shared {
            tick: AtomicU64::new(0),
            swaps: AtomicU64::new(0),
            lateness: Histogram::new(period_ns),
            overruns: AtomicU64::new(0),
            skipped: AtomicU64::new(0),
            state_dropped: AtomicU64::new(0),
            sensor_dropped: AtomicU64::new(0),
            srv_dropped: AtomicU64::new(0),
            recorder_failed: AtomicBool::new(false),
            record_dropped: AtomicU64::new(0),
            event_dropped: AtomicU64::new(0),
            rejected: Default::default(),
            inbox_dropped: AtomicU64::new(0),
            watchdog: AtomicU8::new(0),
            stop: AtomicBool::new(false),
            finished: AtomicBool::new(false),
            state_stamp_ns: (0..STAMPS).map(|_| AtomicU64::new(0)).collect(),
            state_stamp_tick: (0..STAMPS).map(|_| AtomicU64::new(u64::MAX)).collect(),
            roundtrip: Histogram::new(period_ns),
        }
    }

    /// Records the round trip of a command answering the state of `tick`, arriving now.
    pub fn record_answer(&self, tick: u64) {
        let i = (tick % STAMPS as u64) as usize;
        if self.state_stamp_tick[i].load(Ordering::Acquire) == tick {
            let sent = self.state_stamp_ns[i].load(Ordering::Relaxed);
            self.roundtrip.record(clock::now_ns().saturating_sub(sent));
        }
    }

    /// Watchdog state as last published by the tick.
    pub fn watchdog(&self) -> Watchdog {
        match self.watchdog.load(Ordering::Relaxed) {
            1 => Watchdog::Fed,
            2 => Watchdog::Tripped,
            _ => Watchdog::Idle,
        }
    }
}

/// The queues between the tick and the rest of the daemon.
#[derive(Clone)]
pub struct Queues {
    /// Into the tick.
    pub inbox: Arc<ArrayQueue<Inbound>>,
    /// States for the publisher.
    pub states: Arc<ArrayQueue<StateMsg>>,
    /// The sensors' measurements for the publisher, a tick's at a time (only ticks that
    /// published any).
    pub sensors: Arc<ArrayQueue<crate::sensors::Published>>,
    /// States for the recorder, with the loop's timing, when recording.
    pub record: Option<Arc<ArrayQueue<Recorded>>>,
    /// Events.
    pub events: Arc<ArrayQueue<TickEvent>>,
    /// Simulations swapped out, to be freed off the tick.
    pub graveyard: Arc<ArrayQueue<Box<Sim>>>,
    /// Inputs for the tape, when taping.
    pub tape: Option<Arc<ArrayQueue<TapeEvent>>>,
}

/// Ring sizes: 4 s of states for the publisher, 30 s for the recorder (a disk stall of that
/// long loses rows, counted), events and inbound commands in the thousands, the tape's inputs
/// for 8 s of two controllers answering every tick.
impl Queues {
    /// Allocates the queues (before the loop starts): the recorder's ring when `recording`
    /// states, the tape's when `taping`.
    pub fn new(recording: bool, taping: bool) -> Self {
        Queues {
            inbox: Arc::new(ArrayQueue::new(4096)),
            states: Arc::new(ArrayQueue::new(4096)),
            sensors: Arc::new(ArrayQueue::new(4096)),
            record: recording.then(|| Arc::new(ArrayQueue::new(30_000))),
            events: Arc::new(ArrayQueue::new(1024)),
            graveyard: Arc::new(ArrayQueue::new(8)),
            tape: taping.then(|| Arc::new(ArrayQueue::new(16_384))),
        }
    }

    /// The queues of one vehicle of a served fleet: a thousand vehicles' rings must fit, so
    /// 64 commands each, no state ring (a fleet's states go out in batches of every vehicle:
    /// `serve/fleet.rs`), and no recorder or tape.
    pub fn for_fleet() -> Self {
        Queues {
            inbox: Arc::new(ArrayQueue::new(64)),
            states: Arc::new(ArrayQueue::new(1)),
            sensors: Arc::new(ArrayQueue::new(1)),
            record: None,
            events: Arc::new(ArrayQueue::new(16)),
            graveyard: Arc::new(ArrayQueue::new(1)),
            tape: None,
        }
    }
}

/// Who a lockstep daemon waits for: per vehicle (one for a single daemon, each of a fleet's)
/// and per controller slot, whether it is a lockstep member and the tick up to which
/// (exclusive) its answers let the daemon run. The next tick may come once every member of
/// every vehicle has answered (and there is one); a member that keeps others waiting longer
/// than the silence limit leaves lockstep.
pub(crate) struct Lockstep {
    member: Vec<[bool; MAX_CONTROLLERS]>,
    answered: Vec<[Option<u64>; MAX_CONTROLLERS]>,
    /// Per slot: the name of the controller that joined into it, and when (ns, monotonic).
    names: Vec<[SlotName; MAX_CONTROLLERS]>,
    joined_ns: Vec<[u64; MAX_CONTROLLERS]>,
    /// When the wait for the next tick began (someone ready, a member not), ns.
    wait_start_ns: Option<u64>,
    /// How long a member may keep others waiting before it leaves lockstep, ns.
    silence_ns: u64,
}

impl Lockstep {
    pub(crate) fn new(vehicles: usize, silence_ns: u64) -> Self {
        Lockstep {
            member: vec![[false; MAX_CONTROLLERS]; vehicles],
            answered: vec![[None; MAX_CONTROLLERS]; vehicles],
            names: vec![[SlotName::new(""); MAX_CONTROLLERS]; vehicles],
            joined_ns: vec![[0; MAX_CONTROLLERS]; vehicles],
            wait_start_ns: None,
            silence_ns,
        }
    }

    pub(crate) fn set_silence_ns(&mut self, ns: u64) {
        self.silence_ns = ns;
    }

    /// Controller `slot` of vehicle `i` joined, a member if `member`.
    pub(crate) fn join(&mut self, i: usize, slot: u8, member: bool, name: SlotName) {
        let s = usize::from(slot);
        if s < MAX_CONTROLLERS && i < self.member.len() {
            self.member[i][s] = member;
            self.names[i][s] = name;
            self.joined_ns[i][s] = clock::now_ns();
        }
    }

    pub(crate) fn leave(&mut self, i: usize, slot: u8) {
        let s = usize::from(slot);
        if s < MAX_CONTROLLERS && i < self.member.len() {
            self.member[i][s] = false;
            self.answered[i][s] = None;
        }
    }

    /// Every answer forgotten (a new simulation starts).
    pub(crate) fn clear_answers(&mut self) {
        for a in &mut self.answered {
            *a = [None; MAX_CONTROLLERS];
        }
    }

    /// A command of vehicle `i`'s `slot` that answers the state of tick `answers` (the front
    /// checked that it was published) lets the daemon run `period_ticks` past it. No sum of
    /// peer values can overflow.
    pub(crate) fn answer(&mut self, i: usize, slot: u8, answers: Option<u64>, period_ticks: u32) {
        let s = usize::from(slot);
        if let (Some(k), Some(a)) = (answers, self.answered.get_mut(i).and_then(|v| v.get_mut(s))) {
            let until = k.saturating_add(u64::from(period_ticks.max(1)));
            *a = Some(a.map_or(until, |old| old.max(until)));
        }
    }

    fn blocks(&self, i: usize, s: usize, tick: u64) -> bool {
        self.member[i][s] && self.answered[i][s].is_none_or(|until| until <= tick)
    }

    /// Whether there is a member at all.
    pub(crate) fn any_member(&self) -> bool {
        self.member.iter().any(|m| m.iter().any(|&x| x))
    }

    /// Whether the daemon may take tick `tick + 1`: there is a member and none blocks.
    pub(crate) fn ready(&self, tick: u64) -> bool {
        let mut any = false;
        for i in 0..self.member.len() {
            for s in 0..MAX_CONTROLLERS {
                if self.member[i][s] {
                    any = true;
                    if self.blocks(i, s, tick) {
                        return false;
                    }
                }
            }
        }
        any
    }

    /// The daemon took a tick: nobody is waiting.
    pub(crate) fn progressed(&mut self) {
        self.wait_start_ns = None;
    }

    /// The members that have kept someone waiting (an answered member, or `also_waiting`: a
    /// `srv/step`) longer than the silence limit (from when the waiting began, or from when
    /// they joined if later) leave lockstep: `left(vehicle, name)` for each. A member nobody
    /// waits for may take as long as it likes: a learning agent may pause to train.
    pub(crate) fn expel_silent(
        &mut self,
        now_ns: u64,
        tick: u64,
        also_waiting: bool,
        mut left: impl FnMut(usize, SlotName),
    ) {
        let someone_waits = also_waiting
            || (0..self.member.len()).any(|i| {
                (0..MAX_CONTROLLERS).any(|s| self.member[i][s] && !self.blocks(i, s, tick))
            });
        if !someone_waits {
            self.wait_start_ns = None;
            return;
        }
        let began = *self.wait_start_ns.get_or_insert(now_ns);
        for i in 0..self.member.len() {
            for s in 0..MAX_CONTROLLERS {
                let since = began.max(self.joined_ns[i][s]);
                if self.blocks(i, s, tick) && now_ns.saturating_sub(since) > self.silence_ns {
                    self.member[i][s] = false;
                    left(i, self.names[i][s]);
                }
            }
        }
    }
}

/// The tick's own state.
pub struct TickCore {
    sim: Box<Sim>,
    queues: Queues,
    shared: Arc<Shared>,
    /// Who lockstep waits for (the one vehicle's controllers).
    members: Lockstep,
    step_budget: u64,
    wake: Option<Thread>,
    end_tick: Option<u64>,
    /// Lateness of the tick being taken, ns (for the recording).
    late_ns: u64,
    /// Ticks between the tape's progress marks (a tenth of a simulated second: a killed
    /// daemon's tape then replays to within about its writer's last flush).
    progress_every: u64,
}

impl TickCore {
    /// A core around a simulation; `wake` is unparked whenever a state is pushed (the publisher).
    pub fn new(sim: Box<Sim>, queues: Queues, shared: Arc<Shared>, wake: Option<Thread>) -> Self {
        shared.tick.store(sim.tick(), Ordering::Relaxed);
        let sim_rate_hz = sim.config().rate_hz;
        TickCore {
            sim,
            queues,
            shared,
            members: Lockstep::new(1, u64::MAX),
            step_budget: 0,
            wake,
            end_tick: None,
            late_ns: 0,
            progress_every: ((sim_rate_hz / 10.0).round() as u64).max(1),
        }
    }

    /// Hands an input to the tape writer; a full ring counts it in `record_dropped` (the tape
    /// then no longer replays the run).
    fn tape(&self, e: TapeEvent) {
        if let Some(t) = &self.queues.tape
            && t.push(e).is_err()
        {
            self.shared.record_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Marks on the tape how far the run got (the loops call it as they end).
    pub fn tape_progress(&self) {
        self.tape(TapeEvent::Progress {
            tick: self.sim.tick(),
        });
    }

    /// How long a lockstep member may keep the others (or a `srv/step`) waiting before it
    /// leaves lockstep, ns.
    pub fn set_lockstep_silence_ns(&mut self, ns: u64) {
        self.members.set_silence_ns(ns);
    }

    /// Stops the loop once the simulation reaches `tick`.
    pub fn set_end_tick(&mut self, tick: Option<u64>) {
        self.end_tick = tick;
    }

    /// The simulation.
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// Takes everything waiting in the inbox.
    pub fn drain_inbox(&mut self) {
        while let Some(msg) = self.queues.inbox.pop() {
            match msg {
                Inbound::Command {
                    slot,
                    answers,
                    period_ticks,
                    cmd,
                } => {
                    let tick = self.sim.tick();
                    match self.sim.accept(slot as usize, &cmd) {
                        Accepted::Yes(change) => {
                            self.tape(TapeEvent::Command { tick, slot, cmd });
                            if let Some(change) = change {
                                self.tape(TapeEvent::Watchdog { tick, change });
                                self.event(TickEvent::Watchdog {
                                    tick: self.sim.tick(),
                                    change,
                                });
                            }
                        }
                        Accepted::DriverOwned => {
                            self.shared.rejected[RejectReason::Owner.index()]
                                .fetch_add(1, Ordering::Relaxed);
                            continue;
                        }
                    }
                    self.members.answer(0, slot, answers, period_ticks);
                }
                Inbound::Join {
                    slot,
                    lockstep,
                    name,
                } => {
                    self.members.join(0, slot, lockstep, name);
                    self.tape(TapeEvent::Join {
                        tick: self.sim.tick(),
                        slot,
                        lockstep,
                        name,
                    });
                }
                Inbound::Leave { slot } => {
                    if (slot as usize) < MAX_CONTROLLERS {
                        let tick = self.sim.tick();
                        self.members.leave(0, slot);
                        self.tape(TapeEvent::Leave { tick, slot });
                        if let Some(change) = self.sim.release(slot as usize) {
                            self.tape(TapeEvent::Watchdog { tick, change });
                            self.event(TickEvent::Watchdog { tick, change });
                        }
                    }
                }
                Inbound::Step(n) => {
                    self.step_budget += u64::from(n);
                    self.tape(TapeEvent::Step {
                        tick: self.sim.tick(),
                        ticks: n,
                    });
                }
                Inbound::Swap(new) => {
                    self.tape(TapeEvent::World {
                        tick: self.sim.tick(),
                        world: new.source().cloned(),
                    });
                    let old = std::mem::replace(&mut self.sim, new);
                    self.members.clear_answers();
                    self.step_budget = 0;
                    if self.queues.graveyard.push(old).is_err() {
                        // Cannot happen while the swapper drains the graveyard before each swap;
                        // freeing here would be the lesser evil than leaking.
                        self.shared.event_dropped.fetch_add(1, Ordering::Relaxed);
                    }
                    self.shared.swaps.fetch_add(1, Ordering::Relaxed);
                    self.shared.tick.store(self.sim.tick(), Ordering::Relaxed);
                    self.event(TickEvent::Swapped);
                    self.publish();
                }
            }
        }
    }

    /// Whether lockstep allows the next tick: every lockstep controller (when there is one) has
    /// answered a state recent enough for its period; with none, a `srv/step` budget. A budget
    /// never overrides a member: it would run the daemon past states the member has not seen.
    pub fn lockstep_ready(&self) -> bool {
        if self.step_budget > 0 && !self.members.any_member() {
            return true;
        }
        self.members.ready(self.sim.tick())
    }

    /// Lockstep members that have kept someone waiting (a `srv/step`, or a member that has
    /// answered) for longer than the silence limit leave lockstep, each with an event (see
    /// [`Lockstep::expel_silent`]).
    fn expel_silent(&mut self, now_ns: u64) {
        let tick = self.sim.tick();
        let (queues, shared) = (&self.queues, &self.shared);
        self.members
            .expel_silent(now_ns, tick, self.step_budget > 0, |_, name| {
                if queues
                    .events
                    .push(TickEvent::LockstepLeft { tick, name })
                    .is_err()
                {
                    shared.event_dropped.fetch_add(1, Ordering::Relaxed);
                }
            });
    }

    /// Whether the loop should end.
    pub fn finished(&self) -> bool {
        self.shared.stop.load(Ordering::Relaxed)
            || self.end_tick.is_some_and(|e| self.sim.tick() >= e)
    }

    /// One tick: model step, events, state out. Does not allocate, lock or block.
    pub fn step(&mut self) {
        if self.step_budget > 0 {
            self.step_budget -= 1;
        }
        let ev = self.sim.step();
        let tick = self.sim.tick();
        for cone in ev.cones_hit.iter().take(MAX_STRIKES_PER_TICK).flatten() {
            self.event(TickEvent::Cone { tick, cone: *cone });
        }
        if let Some(change) = ev.watchdog {
            // The change came with the step from `tick - 1`: that is where a replay meets it.
            self.tape(TapeEvent::Watchdog {
                tick: tick - 1,
                change,
            });
            self.event(TickEvent::Watchdog { tick, change });
        }
        if tick.is_multiple_of(self.progress_every) {
            self.tape(TapeEvent::Progress { tick });
        }
        if ev.scenario_end {
            self.event(TickEvent::ScenarioEnd { tick });
        }
        let wd = match self.sim.arbiter().watchdog() {
            Watchdog::Idle => 0,
            Watchdog::Fed => 1,
            Watchdog::Tripped => 2,
        };
        self.shared.watchdog.store(wd, Ordering::Relaxed);
        self.shared.tick.store(tick, Ordering::Relaxed);
        // One state message per tick, copied into both rings.
        let msg = self.sim.state_msg();
        let sensors = self.sim.published();
        if !sensors.is_empty() && self.queues.sensors.push(sensors).is_err() {
            self.shared.sensor_dropped.fetch_add(1, Ordering::Relaxed);
        }
        if let Some(r) = &self.queues.record
            && r.push(Recorded {
                state: msg,
                late_ns: self.late_ns,
                overruns: self.shared.overruns.load(Ordering::Relaxed),
                sensors,
            })
            .is_err()
        {
            self.shared.record_dropped.fetch_add(1, Ordering::Relaxed);
        }
        self.publish_msg(msg);
    }

    /// Pushes the current state to the publisher (again, when called while waiting in lockstep).
    pub fn publish(&self) {
        self.publish_msg(self.sim.state_msg());
    }

    fn publish_msg(&self, msg: StateMsg) {
        let tick = msg.tick;
        let i = (tick % STAMPS as u64) as usize;
        self.shared.state_stamp_ns[i].store(clock::now_ns(), Ordering::Relaxed);
        self.shared.state_stamp_tick[i].store(tick, Ordering::Release);
        if self.queues.states.push(msg).is_err() {
            self.shared.state_dropped.fetch_add(1, Ordering::Relaxed);
        }
        if let Some(t) = &self.wake {
            t.unpark();
        }
    }

    fn event(&self, e: TickEvent) {
        if self.queues.events.push(e).is_err() {
            self.shared.event_dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The real-time loop: tick k is due at `t0 + k·period` on absolute deadlines (see
    /// [`clock::Schedule`]: an overrun is counted, the ticks behind catch up at most at twice the
    /// rate, never back to back, and a backlog of more than 100 ticks is skipped and counted).
    pub fn run_realtime(&mut self, period_ns: u64, spin_ns: u64) {
        let mut schedule = clock::Schedule::new(period_ns);
        while !self.finished() {
            let start = schedule.wait(spin_ns);
            self.shared.lateness.record(start.late_ns);
            self.late_ns = start.late_ns;
            if start.overrun {
                self.shared.overruns.fetch_add(1, Ordering::Relaxed);
            }
            if start.skipped > 0 {
                self.shared
                    .skipped
                    .fetch_add(start.skipped, Ordering::Relaxed);
            }
            self.drain_inbox();
            self.step();
        }
        self.tape_progress();
        self.shared.finished.store(true, Ordering::SeqCst);
    }

    /// The lockstep loop: advances only when [`TickCore::lockstep_ready`]; while it waits it
    /// re-publishes the current state every `republish_ns` so that a controller that joined late
    /// (or lost a sample) learns what to answer.
    pub fn run_lockstep(&mut self, republish_ns: u64) {
        let mut last_progress = clock::now_ns();
        while !self.finished() {
            self.drain_inbox();
            if self.lockstep_ready() {
                self.step();
                self.members.progressed();
                last_progress = clock::now_ns();
                continue;
            }
            let now = clock::now_ns();
            self.expel_silent(now);
            if now - last_progress > republish_ns {
                self.publish();
                last_progress = now;
            }
            std::thread::park_timeout(std::time::Duration::from_micros(200));
        }
        self.tape_progress();
        self.shared.finished.store(true, Ordering::SeqCst);
    }
}
