//! One world split over several daemons (`secv-server serve SCENARIO --own ID,…`): each daemon
//! builds the whole fleet of the scenario, steps only the vehicles it owns, and meets the others
//! through the bodies their daemons report.
//!
//! # What crosses between daemons
//!
//! Every tick each daemon puts the states of its own vehicles on
//! `secv/fleet/host/<host>/states` ([`HostStatesMsg`]) and reads every other daemon's. A state
//! is the whole `StateMsg`, so the body the contacts read (mass centre, heading, velocities) is
//! the owner's, bit for bit; the vehicle's box is its file's, which every daemon reads. A
//! vehicle belongs to the first daemon that reports it; another daemon's report of it is
//! refused and counted, as is anything undecodable, not finite or of a vehicle this daemon
//! steps. Who may write a host's key is the access control's business (one user per daemon,
//! `ops/zenoh/router-*.json5`).
//!
//! # Time
//!
//! - Lockstep: a daemon takes tick t + 1 only once every lockstep controller of its own
//!   vehicles has answered and every other daemon's vehicles have reported tick t (a barrier
//!   whose messages are the states themselves; no wall clock). A daemon waiting republishes
//!   its last states every [`LINK_REPUBLISH_NS`] for a daemon that joined late or lost one.
//!   The split world's CSVs are then the bytes of the same fleet in one daemon
//!   (`tests/tests/hosts.rs`).
//! - Real time: the daemons agree on the wall-clock instant of tick 0 (each proposes one a
//!   second after it has heard every other; the world starts at the latest proposal) and each
//!   keeps its own absolute deadlines from it. A tick meets the other vehicles where their
//!   newest reports put them; how late those arrived and how many ticks old they were is in
//!   `secv/fleet/host/<host>/diag` ([`HostDiagMsg`]).
//!
//! # Faults
//!
//! A daemon whose states stop for [`HOST_SILENCE_NS`] or whose liveliness token goes is lost:
//! each other daemon says so on the lost vehicles' `event` keys ([`EventKind::VehicleLost`])
//! and goes on with them where they last reported (a lockstep world stops waiting for them).
//! In real time, a lost daemon whose states arrive again is back ([`EventKind::VehicleBack`]).
//! A daemon that starts and finds the world already running refuses to join it and says why:
//! its vehicles' states since they were lost are not anywhere it could take them from.

use std::collections::HashMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use anyhow::anyhow;
use secv_schemas::SCHEMA_VERSION;
use secv_schemas::keys::{HostName, VehicleId};
use secv_schemas::wire::{self, EventKind, HostDiagMsg, HostStatesMsg, StateMsg};
use serde::Serialize;

use super::clock::{Histogram, unix_ns};
use crate::sim::fleet::{Fleet, RemoteBody};

/// A daemon whose states are silent this long is lost, ns (a waiting lockstep daemon
/// republishes every [`LINK_REPUBLISH_NS`], a real-time one sends every tick).
pub const HOST_SILENCE_NS: u64 = 300_000_000;

/// A daemon waiting (in lockstep, or for the world's start) republishes its states this often,
/// ns.
pub const LINK_REPUBLISH_NS: u64 = 50_000_000;

/// A real-time daemon proposes to start this long after it has heard every other, ns.
pub const START_DELAY_NS: u64 = 1_000_000_000;

/// A daemon that finds the world started longer ago than this does not join it, ns.
pub const LATE_START_NS: u64 = 100_000_000;

/// Which vehicles of the world this daemon steps, and its name among the others.
#[derive(Debug, Clone)]
pub struct Placement {
    /// The daemon's name (its keys `secv/fleet/host/<host>/…`).
    pub host: HostName,
    /// Per vehicle of the fleet, whether this daemon steps it.
    pub owned: Vec<bool>,
}

impl Placement {
    /// `--own ID,…` (and `--host NAME`, default the first id) against the fleet's ids: every
    /// id must be the fleet's, once; at least one vehicle must be left to other daemons.
    pub fn of(ids: &[VehicleId], own: &[String], host: Option<&str>) -> anyhow::Result<Placement> {
        if own.is_empty() {
            return Err(anyhow!("--own: name at least one of the fleet's vehicles"));
        }
        let mut owned = vec![false; ids.len()];
        for o in own {
            let i = ids.iter().position(|v| v.as_str() == o).ok_or_else(|| {
                anyhow!(
                    "--own {o}: the fleet has no such vehicle (it has {})",
                    ids.iter()
                        .map(VehicleId::as_str)
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            })?;
            if owned[i] {
                return Err(anyhow!("--own {o}: named twice"));
            }
            owned[i] = true;
        }
        if owned.iter().all(|o| *o) {
            return Err(anyhow!(
                "--own names every vehicle of the fleet: serve it without --own"
            ));
        }
        let name = host.unwrap_or(&own[0]);
        let host = HostName::new(name).map_err(|e| anyhow!("--host: {e}"))?;
        Ok(Placement { host, owned })
    }
}

/// A body another daemon reported.
#[derive(Debug, Clone, Copy)]
pub struct Arrived {
    /// The vehicle, by its index in the fleet.
    pub vehicle: u32,
    /// The tick it describes (the end of its owner's tick `tick`).
    pub tick: u64,
    /// The body.
    pub body: RemoteBody,
}

/// What another daemon is, as its messages say.
#[derive(Debug, Clone)]
struct Peer {
    name: String,
    /// Its vehicles, by index.
    vehicles: Vec<u32>,
    /// Its proposal for the world's start (or the start it keeps, once started).
    epoch_unix_ns: u64,
    started: bool,
    members: bool,
    tick: u64,
    /// When it was last heard, on this host's `CLOCK_MONOTONIC`.
    heard_ns: u64,
    token: bool,
    lost: bool,
}

/// A lost daemon or one that is back, for the event thread.
#[derive(Debug, Clone)]
pub struct PeerChange {
    /// The daemon.
    pub host: String,
    /// Its vehicles, by index.
    pub vehicles: Vec<u32>,
    /// Lost (else back).
    pub lost: bool,
}

/// What the Zenoh callbacks share with the tick and the watch thread: the bodies that arrived
/// (a lock-free ring the tick drains), whether each vehicle's daemon is reachable (atomics the
/// tick reads), and the peers' table (behind a lock only the callbacks and the watch thread
/// take).
pub struct Remote {
    /// Bodies for the tick.
    pub ring: crossbeam_queue::ArrayQueue<Arrived>,
    /// Per vehicle: another daemon's, reachable now.
    pub live: Vec<AtomicBool>,
    /// Whether this daemon steps each vehicle.
    owned: Vec<bool>,
    index: HashMap<String, u32>,
    peers: Mutex<Vec<Peer>>,
    /// Messages refused.
    pub rejected: AtomicU64,
    /// Bodies the ring had no room for.
    pub dropped: AtomicU64,
    /// How late other daemons' states arrived (real time), ns.
    pub age: Histogram,
    /// The world's tick 0, ns since the Unix epoch (0 until agreed; lockstep: never).
    pub epoch_unix_ns: AtomicU64,
    /// This daemon's proposal for it (0: not yet).
    pub proposal_unix_ns: AtomicU64,
    /// Whether this daemon's clock runs.
    pub started: AtomicBool,
    /// Whether this daemon has a lockstep member now (the tick says).
    pub members: AtomicBool,
    /// Whether another daemon, not lost, says it has one.
    pub peer_members: AtomicBool,
    period_ns: u64,
    /// The daemon's name.
    pub host: HostName,
    lockstep: bool,
    /// The tick thread, woken when bodies arrive (a lockstep tick waits for them).
    pub waker: std::sync::OnceLock<std::thread::Thread>,
}

impl Remote {
    /// The table for a fleet placed as `placement`, at `period_ns` a tick.
    pub fn new(fleet: &Fleet, placement: &Placement, period_ns: u64, lockstep: bool) -> Remote {
        let n = fleet.ids().len();
        let others = placement.owned.iter().filter(|o| !**o).count();
        Remote {
            ring: crossbeam_queue::ArrayQueue::new((64 * others).max(64)),
            live: (0..n).map(|_| AtomicBool::new(false)).collect(),
            owned: placement.owned.clone(),
            index: fleet
                .ids()
                .iter()
                .enumerate()
                .map(|(i, id)| (id.as_str().to_string(), i as u32))
                .collect(),
            peers: Mutex::new(Vec::new()),
            rejected: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            age: Histogram::new(period_ns),
            epoch_unix_ns: AtomicU64::new(0),
            proposal_unix_ns: AtomicU64::new(0),
            started: AtomicBool::new(false),
            members: AtomicBool::new(false),
            peer_members: AtomicBool::new(false),
            period_ns,
            host: placement.host.clone(),
            lockstep,
            waker: std::sync::OnceLock::new(),
        }
    }

    fn reject(&self, why: &str, host: &str) {
        let n = self.rejected.fetch_add(1, Ordering::Relaxed);
        if n.is_power_of_two() {
            tracing::warn!(
                host,
                refused = n + 1,
                "another daemon's states refused: {why}"
            );
        }
    }

    /// A message on `key` (a callback of the states' subscriber): checked, its bodies onto the
    /// ring.
    pub fn take(&self, key: &str, payload: &[u8]) {
        let Some(host) = HostName::of_key(key) else {
            return self.reject("a key that names no host", key);
        };
        if host == self.host {
            return;
        }
        let Ok(msg) = wire::decode::<HostStatesMsg>(payload) else {
            return self.reject("undecodable", host.as_str());
        };
        if msg.ids.len() != msg.states.len() || msg.ids.len() > self.owned.len() {
            return self.reject("ids and states do not match", host.as_str());
        }
        let now = super::clock::now_ns();
        let mut peers = self.peers.lock().unwrap_or_else(|p| p.into_inner());
        let me = match peers.iter().position(|p| p.name == host.as_str()) {
            Some(k) => k,
            // A daemon first heard must claim a vehicle no other has: every peer holds one at
            // least, so a sender naming ever new hosts grows nothing.
            None if !msg.ids.iter().any(|id| {
                self.index.get(id).is_some_and(|&i| {
                    !self.owned[i as usize] && !peers.iter().any(|p| p.vehicles.contains(&i))
                })
            }) =>
            {
                return self.reject("a new daemon that claims no free vehicle", host.as_str());
            }
            None => {
                peers.push(Peer {
                    name: host.as_str().to_string(),
                    vehicles: Vec::new(),
                    epoch_unix_ns: 0,
                    started: false,
                    members: false,
                    tick: 0,
                    heard_ns: now,
                    token: true,
                    lost: false,
                });
                peers.len() - 1
            }
        };
        for (id, state) in msg.ids.iter().zip(&msg.states) {
            let Some(&i) = self.index.get(id) else {
                self.reject("a vehicle the world does not have", host.as_str());
                continue;
            };
            if self.owned[i as usize] {
                self.reject("a vehicle this daemon steps", host.as_str());
                continue;
            }
            let owner = peers.iter().position(|p| p.vehicles.contains(&i));
            match owner {
                Some(k) if k != me => {
                    self.reject("a vehicle another daemon steps", host.as_str());
                    continue;
                }
                Some(_) => {}
                None => peers[me].vehicles.push(i),
            }
            let body = RemoteBody::of(state);
            let finite = state.tick == msg.tick
                && body.position_m.iter().all(|v| v.is_finite())
                && body.velocity_mps.iter().all(|v| v.is_finite())
                && body.yaw_rad.is_finite()
                && body.yaw_rate_radps.is_finite();
            if !finite {
                self.reject("a state not finite or of another tick", host.as_str());
                continue;
            }
            if self
                .ring
                .push(Arrived {
                    vehicle: i,
                    tick: msg.tick,
                    body,
                })
                .is_err()
            {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
        if let Some(t) = self.waker.get() {
            t.unpark();
        }
        let p = &mut peers[me];
        p.heard_ns = now;
        (p.epoch_unix_ns, p.started, p.tick) = (msg.epoch_unix_ns, msg.started, msg.tick);
        p.members = msg.members;
        let any = peers.iter().any(|p| p.members && !p.lost);
        self.peer_members.store(any, Ordering::Release);
        // How late it arrived against the world's schedule: tick t is the end of the tick that
        // started at epoch + (t - 1) periods.
        let epoch = self.epoch_unix_ns.load(Ordering::Relaxed);
        if epoch != 0 && msg.started && msg.tick > 0 {
            let made = epoch + (msg.tick - 1) * self.period_ns;
            self.age.record(unix_ns().saturating_sub(made));
        }
    }

    /// A liveliness change of the daemon `key` names.
    pub fn token(&self, key: &str, alive: bool) {
        let Some(host) = HostName::of_key(key) else {
            return;
        };
        let mut peers = self.peers.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(p) = peers.iter_mut().find(|p| p.name == host.as_str()) {
            p.token = alive;
        }
    }

    /// Whether every vehicle this daemon does not step has a daemon that reported it, and
    /// every such daemon is still there.
    pub fn all_heard(&self) -> bool {
        let peers = self.peers.lock().unwrap_or_else(|p| p.into_inner());
        let claimed = peers.iter().map(|p| p.vehicles.len()).sum::<usize>();
        claimed == self.owned.iter().filter(|o| !**o).count() && peers.iter().all(|p| p.token)
    }

    /// Whether every other daemon says it has heard all the others (in lockstep).
    pub fn all_started(&self) -> bool {
        let peers = self.peers.lock().unwrap_or_else(|p| p.into_inner());
        peers.iter().all(|p| p.started)
    }

    /// The world's start, once every daemon has proposed one: the latest proposal (or the start
    /// a running daemon keeps). `Err` when the world started too long ago to join.
    pub fn agreed_epoch(&self, now_unix_ns: u64) -> anyhow::Result<Option<u64>> {
        let peers = self.peers.lock().unwrap_or_else(|p| p.into_inner());
        let running = peers.iter().find(|p| p.started);
        let epoch = match running {
            Some(p) => p.epoch_unix_ns,
            None => {
                let mine = self.proposal_unix_ns.load(Ordering::Relaxed);
                if mine == 0 || peers.iter().any(|p| p.epoch_unix_ns == 0) {
                    return Ok(None);
                }
                peers.iter().map(|p| p.epoch_unix_ns).fold(mine, u64::max)
            }
        };
        if now_unix_ns > epoch + LATE_START_NS {
            let p = running.map_or("?", |p| p.name.as_str());
            return Err(anyhow!(
                "the world is already running (daemon {p} at tick {}, started {:.1} s ago): a \
                 daemon cannot join a world after its start, as its vehicles' states since then \
                 are nowhere to take from; restart every daemon of the world",
                running.map_or(0, |p| p.tick),
                (now_unix_ns - epoch) as f64 / 1e9
            ));
        }
        Ok(Some(epoch))
    }

    /// A lockstep daemon at its start: `Err` if another is past tick 1 (one that heard this
    /// daemon's tick 0 before this one heard it may be at tick 1, waiting for it).
    pub fn lockstep_may_start(&self) -> anyhow::Result<()> {
        let peers = self.peers.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(p) = peers.iter().find(|p| p.tick > 1) {
            return Err(anyhow!(
                "the lockstep world is already at tick {} (daemon {}): a daemon cannot join it \
                 after its start; restart every daemon of the world",
                p.tick,
                p.name
            ));
        }
        Ok(())
    }

    /// The watch thread's round: daemons silent for [`HOST_SILENCE_NS`] or without a token are
    /// lost, lost ones heard again (in real time) are back; each change once.
    pub fn watch(&self, now_ns: u64) -> Vec<PeerChange> {
        let mut peers = self.peers.lock().unwrap_or_else(|p| p.into_inner());
        let mut changes = Vec::new();
        for p in peers.iter_mut() {
            let silent = now_ns.saturating_sub(p.heard_ns) > HOST_SILENCE_NS || !p.token;
            let change = if !p.lost && silent {
                Some(true)
            } else if p.lost && !silent && !self.lockstep {
                Some(false)
            } else {
                None
            };
            if let Some(lost) = change {
                p.lost = lost;
                for &v in &p.vehicles {
                    self.live[v as usize].store(!lost, Ordering::Release);
                }
                changes.push(PeerChange {
                    host: p.name.clone(),
                    vehicles: p.vehicles.clone(),
                    lost,
                });
            }
        }
        if !changes.is_empty() {
            let any = peers.iter().any(|p| p.members && !p.lost);
            self.peer_members.store(any, Ordering::Release);
        }
        changes
    }

    /// The daemons lost now.
    pub fn lost(&self) -> Vec<String> {
        let peers = self.peers.lock().unwrap_or_else(|p| p.into_inner());
        peers
            .iter()
            .filter(|p| p.lost)
            .map(|p| p.name.clone())
            .collect()
    }

    /// Marks every claimed vehicle live (at the start, once all are heard).
    pub fn all_live(&self) {
        let peers = self.peers.lock().unwrap_or_else(|p| p.into_inner());
        for p in peers.iter() {
            for &v in &p.vehicles {
                self.live[v as usize].store(true, Ordering::Release);
            }
        }
    }
}

/// The event a change of a peer raises on each of its vehicles' keys.
pub fn change_event(c: &PeerChange, me: &HostName) -> EventKind {
    if c.lost {
        EventKind::VehicleLost {
            host: c.host.clone(),
            by: me.as_str().to_string(),
        }
    } else {
        EventKind::VehicleBack {
            host: c.host.clone(),
            by: me.as_str().to_string(),
        }
    }
}

/// The tick's side of the link: the bodies taken from the ring and not yet met, up to two per
/// vehicle (in lockstep another daemon can be at most one tick ahead), made before the loop.
pub struct Link<'a> {
    /// What the callbacks fill.
    pub remote: &'a Remote,
    /// Batches of this daemon's vehicles' states, every tick, for the link's publisher.
    pub batches: &'a super::fleet::Batches,
    pending: Vec<[Option<(u64, RemoteBody)>; 2]>,
    /// Vehicles taken out of the contacts (their daemon lost).
    absent: Vec<bool>,
    /// How many ticks old the bodies a tick met were, as ns (ticks × period).
    pub age_ticks: &'a Histogram,
    /// Batches the link's publisher had no room for.
    pub dropped: u64,
    /// When the link's states last went out (for the republish while waiting).
    pub last_sent_ns: u64,
}

impl<'a> Link<'a> {
    /// The link of the fleet `remote` was made for.
    pub fn new(
        remote: &'a Remote,
        batches: &'a super::fleet::Batches,
        age_ticks: &'a Histogram,
    ) -> Link<'a> {
        let n = remote.live.len();
        Link {
            remote,
            batches,
            pending: vec![[None, None]; n],
            absent: vec![false; n],
            age_ticks,
            dropped: 0,
            last_sent_ns: 0,
        }
    }

    /// Takes the ring's bodies: in lockstep keeps those of tick `now` and later (the two
    /// newest), in real time the newest.
    pub fn absorb(&mut self, now: u64) {
        let lockstep = self.remote.lockstep;
        while let Some(a) = self.remote.ring.pop() {
            let Some(slots) = self.pending.get_mut(a.vehicle as usize) else {
                continue;
            };
            if lockstep && a.tick < now {
                continue;
            }
            let entry = Some((a.tick, a.body));
            if lockstep {
                // The two lowest ticks at or after `now`, one entry each.
                for s in slots.iter_mut() {
                    if s.is_some_and(|(t, _)| t < now) {
                        *s = None;
                    }
                }
                if slots.iter().any(|s| s.is_some_and(|(t, _)| t == a.tick)) {
                    continue;
                }
                match slots.iter().position(Option::is_none) {
                    Some(k) => slots[k] = entry,
                    None => {
                        let tick_of = |k: usize| slots[k].map_or(0, |(t, _)| t);
                        let hi = if tick_of(0) > tick_of(1) { 0 } else { 1 };
                        if a.tick < tick_of(hi) {
                            slots[hi] = entry;
                        }
                    }
                }
            } else if slots[0].is_none_or(|(t, _)| a.tick > t) {
                slots[0] = entry;
            }
        }
    }

    /// In lockstep: whether every reachable vehicle of another daemon has reported tick `now`.
    pub fn ready(&self, owned: &[bool], now: u64) -> bool {
        (0..self.pending.len()).all(|i| {
            owned[i]
                || !self.remote.live[i].load(Ordering::Acquire)
                || self.pending[i]
                    .iter()
                    .any(|s| s.is_some_and(|(t, _)| t == now))
        })
    }

    /// Puts the bodies into the fleet before its tick: in lockstep those of tick `now`, in real
    /// time the newest of each (its age recorded); in real time a vehicle whose daemon is lost
    /// leaves the contacts until it reports again. `met` is told each body the fleet took, and
    /// each vehicle it took out (`None`), by the vehicle's index (for the tape).
    pub fn apply(&mut self, fleet: &mut Fleet, mut met: impl FnMut(usize, Option<&RemoteBody>)) {
        let (now, lockstep) = (fleet.tick(), self.remote.lockstep);
        for i in 0..self.pending.len() {
            if fleet.owned()[i] {
                continue;
            }
            let live = self.remote.live[i].load(Ordering::Acquire);
            if !lockstep && !live && !self.absent[i] {
                self.absent[i] = fleet.set_remote_absent(i).is_ok();
                if self.absent[i] {
                    met(i, None);
                }
            }
            if self.pending[i].iter().any(Option::is_some) {
                self.absent[i] = false;
            }
            for s in &mut self.pending[i] {
                let Some((t, body)) = *s else { continue };
                if lockstep && t != now {
                    continue;
                }
                if fleet.set_remote_body(i, &body).is_err() {
                    self.remote.rejected.fetch_add(1, Ordering::Relaxed);
                } else {
                    met(i, Some(&body));
                }
                if !lockstep {
                    self.age_ticks
                        .record(now.saturating_sub(t).saturating_mul(self.remote.period_ns));
                }
                *s = None;
            }
        }
    }
}

/// [`HostStatesMsg`] as it is encoded, borrowing the batch and the ids (the same fields in the
/// same order: the same bytes).
#[derive(Serialize)]
struct HostStatesRef<'a> {
    schema: u16,
    tick: u64,
    epoch_unix_ns: u64,
    started: bool,
    members: bool,
    ids: &'a [String],
    states: &'a [StateMsg],
}

/// Puts every batch of this daemon's states the tick hands over on its host key, until the
/// tick has finished.
pub fn publish_link(
    publisher: &zenoh::pubsub::Publisher<'_>,
    remote: &Remote,
    ids: &[String],
    batches: &super::fleet::Batches,
    finished: &AtomicBool,
) -> anyhow::Result<()> {
    use zenoh::Wait;
    let mut size = 0usize;
    loop {
        let Some(batch) = batches.full.pop() else {
            if finished.load(Ordering::SeqCst) && batches.full.is_empty() {
                return Ok(());
            }
            std::thread::park_timeout(std::time::Duration::from_millis(1));
            continue;
        };
        let started = remote.started.load(Ordering::Acquire);
        let epoch = if started {
            remote.epoch_unix_ns.load(Ordering::Relaxed)
        } else {
            remote.proposal_unix_ns.load(Ordering::Relaxed)
        };
        let msg = HostStatesRef {
            schema: SCHEMA_VERSION,
            tick: batch.tick,
            epoch_unix_ns: epoch,
            started,
            members: remote.members.load(Ordering::Acquire),
            ids,
            states: &batch.states,
        };
        let bytes = wire::encode_sized(&msg, size);
        size = bytes.len();
        if let Err(e) = publisher.put(bytes).wait() {
            tracing::warn!("the link's states: {e}");
        }
        let _ = batches.free.push(batch);
    }
}

/// The host's diag message of now.
pub fn diag(
    remote: &Remote,
    tick: u64,
    lateness: &Histogram,
    overruns: u64,
    age_ticks: &Histogram,
    period_ns: u64,
) -> HostDiagMsg {
    let l = lateness.percentiles();
    let a = remote.age.percentiles();
    let t = age_ticks.percentiles();
    let ticks = |ns: u64| ns / period_ns.max(1);
    HostDiagMsg {
        schema: SCHEMA_VERSION,
        host: remote.host.as_str().to_string(),
        tick,
        lateness_ns: [l.p50_ns, l.p99_ns, l.max_ns],
        overruns,
        remote_age_ns: [a.p50_ns, a.p99_ns, a.max_ns],
        remote_age_ticks: [ticks(t.p50_ns), ticks(t.p99_ns), ticks(t.max_ns)],
        remote_rejected: remote.rejected.load(Ordering::Relaxed),
        lost: remote.lost(),
    }
}

/// What a daemon of a split world declares on its session: its states' publisher, its diag's,
/// its liveliness token, and its subscribers to the other daemons' states and tokens.
pub struct LinkIo {
    /// `secv/fleet/host/<host>/states`.
    pub publisher: zenoh::pubsub::Publisher<'static>,
    /// `secv/fleet/host/<host>/diag`.
    pub diag: zenoh::pubsub::Publisher<'static>,
    _token: zenoh::liveliness::LivelinessToken,
    _states: zenoh::pubsub::Subscriber<()>,
    _alive: zenoh::pubsub::Subscriber<()>,
}

/// Declares the link of daemon `host` on `session`, its callbacks filling `remote`.
pub fn declare(
    session: &zenoh::Session,
    remote: &std::sync::Arc<Remote>,
    host: &HostName,
) -> anyhow::Result<LinkIo> {
    use super::front::zerr;
    use zenoh::Wait;
    // In lockstep a daemon one tick ahead does not send the tick before again: a state lost
    // there would hold the world for ever, so the link blocks rather than drop one. In real
    // time a newer state replaces a lost one.
    let congestion = if remote.lockstep {
        zenoh::qos::CongestionControl::Block
    } else {
        zenoh::qos::CongestionControl::Drop
    };
    let publisher = session
        .declare_publisher(host.states())
        .congestion_control(congestion)
        .priority(zenoh::qos::Priority::RealTime)
        .express(true)
        .wait()
        .map_err(zerr)?;
    let diag = session
        .declare_publisher(host.diag())
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .wait()
        .map_err(zerr)?;
    let r = remote.clone();
    let states = session
        .declare_subscriber(HostName::all_states())
        .callback(move |sample| {
            r.take(sample.key_expr().as_str(), &sample.payload().to_bytes());
        })
        .wait()
        .map_err(zerr)?;
    let r = remote.clone();
    let alive = session
        .liveliness()
        .declare_subscriber(HostName::all_alive())
        .history(true)
        .callback(move |sample| {
            r.token(
                sample.key_expr().as_str(),
                sample.kind() == zenoh::sample::SampleKind::Put,
            );
        })
        .wait()
        .map_err(zerr)?;
    let token = session
        .liveliness()
        .declare_token(host.alive())
        .wait()
        .map_err(zerr)?;
    Ok(LinkIo {
        publisher,
        diag,
        _token: token,
        _states: states,
        _alive: alive,
    })
}

/// The world's start for the daemon whose tick is `tick`: it republishes its tick-0 states
/// until it has heard every other daemon's vehicles; in lockstep that is all (`Ok(None)`); in
/// real time it then proposes a start and waits for the others' proposals, and returns tick 0's
/// instant on this host's `CLOCK_MONOTONIC`. `Ok(None)` too when `stopper` stops it first;
/// `Err` when the world is already running.
pub fn start(
    tick: &mut super::fleet::FleetTick<'_>,
    remote: &Remote,
    lockstep: bool,
    stopper: &super::Stopper,
) -> anyhow::Result<Option<u64>> {
    use super::clock::now_ns;
    // A round of waiting: this daemon's tick-0 states again when due, the others' taken (in
    // lockstep kept for the barrier; in real time the fleet already stands them there).
    let idle = |tick: &mut super::fleet::FleetTick<'_>| {
        tick.republish_link(now_ns());
        if let Some(link) = tick.link.as_mut() {
            link.absorb(0);
        }
    };
    let mut heard = false;
    let mut said = now_ns();
    while !stopper.stopped() {
        let now = now_ns();
        idle(tick);
        if !heard && remote.all_heard() {
            heard = true;
            remote.all_live();
            tracing::info!(host = %remote.host, "every other daemon of the world heard");
            if lockstep {
                // Heard: said in every message from now on; the world leaves tick 0 once
                // every daemon has said it (so that each has the others' tick 0).
                remote.started.store(true, Ordering::Release);
                tick.hand_over_link();
                continue;
            }
            remote
                .proposal_unix_ns
                .store(unix_ns() + START_DELAY_NS, Ordering::Relaxed);
            tick.hand_over_link();
        }
        if heard && lockstep && remote.all_started() {
            remote.lockstep_may_start()?;
            return Ok(None);
        }
        if heard && !lockstep {
            let unix = unix_ns();
            if let Some(epoch) = remote.agreed_epoch(unix)? {
                remote.epoch_unix_ns.store(epoch, Ordering::Relaxed);
                remote.started.store(true, Ordering::Release);
                tracing::info!(host = %remote.host, in_ms = (epoch as i64 - unix as i64) / 1_000_000, "the world's tick 0 agreed");
                let mono = now_ns();
                let t0 = if epoch >= unix {
                    mono + (epoch - unix)
                } else {
                    mono.saturating_sub(unix - epoch)
                };
                // Until then, the others must not take this daemon's silence for a loss.
                while now_ns() + 2_000_000 < t0 && !stopper.stopped() {
                    idle(tick);
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
                return Ok(Some(t0));
            }
        }
        if now.saturating_sub(said) > 5_000_000_000 {
            said = now;
            tracing::info!(host = %remote.host, "waiting for the other daemons of the world");
        }
        std::thread::park_timeout(std::time::Duration::from_millis(2));
    }
    Ok(None)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use crate::sim::StepConfig;

    fn convoy() -> Fleet {
        let scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios/convoy-4-dlc-2kmh.toml");
        Fleet::load(&scenario, StepConfig::SECV_1KHZ, 1).unwrap()
    }

    /// A message of `host` with the tick-0 states of the vehicles `ids` (`fleet`'s).
    fn msg(fleet: &Fleet, ids: &[&str], tick: u64) -> Vec<u8> {
        let states = ids
            .iter()
            .map(|id| {
                let i = fleet.ids().iter().position(|v| v.as_str() == *id).unwrap();
                let mut s = fleet.sims()[i].state_msg();
                s.tick = tick;
                s
            })
            .collect();
        wire::encode(&HostStatesMsg {
            schema: SCHEMA_VERSION,
            tick,
            epoch_unix_ns: 0,
            started: false,
            members: false,
            ids: ids.iter().map(|s| s.to_string()).collect(),
            states,
        })
    }

    #[test]
    fn another_daemons_states_are_taken_only_for_what_it_may_claim() {
        let fleet = convoy();
        let p = Placement::of(fleet.ids(), &["lead".into(), "f2".into()], Some("a")).unwrap();
        let r = Remote::new(&fleet, &p, 1_000_000, true);
        let key = |h: &str| HostName::new(h).unwrap().states();
        // b claims f1 and f3: both bodies arrive.
        r.take(&key("b"), &msg(&fleet, &["f1", "f3"], 0));
        assert_eq!((r.ring.len(), r.rejected.load(Ordering::Relaxed)), (2, 0));
        assert!(r.all_heard());
        // c claims f1 (b's) and lead (this daemon's): both refused; and, holding no free
        // vehicle, c is not even remembered.
        r.take(&key("c"), &msg(&fleet, &["f1", "lead"], 0));
        assert_eq!(r.ring.len(), 2);
        assert_eq!(r.rejected.load(Ordering::Relaxed), 1);
        assert_eq!(r.peers.lock().unwrap().len(), 1);
        // b again: a body not finite, a state of another tick, garbage, a key of no host.
        let mut bad: HostStatesMsg = wire::decode(&msg(&fleet, &["f1"], 5)).unwrap();
        bad.states[0].position_m[0] = f64::NAN;
        r.take(&key("b"), &wire::encode(&bad));
        bad.states[0].position_m[0] = 0.0;
        bad.states[0].tick = 4;
        r.take(&key("b"), &wire::encode(&bad));
        r.take(&key("b"), b"not a message");
        r.take("secv/fleet/host", &msg(&fleet, &["f1"], 0));
        assert_eq!(r.ring.len(), 2, "nothing bad reached the tick");
        assert_eq!(r.rejected.load(Ordering::Relaxed), 5);
        // This daemon's own key is its own echo: ignored, not counted.
        r.take(&key("a"), &msg(&fleet, &["lead"], 0));
        assert_eq!(r.rejected.load(Ordering::Relaxed), 5);
    }

    #[test]
    fn a_placement_names_the_fleets_vehicles_once_and_leaves_some_to_others() {
        let fleet = convoy();
        let own = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert!(Placement::of(fleet.ids(), &own(&["lead", "f9"]), None).is_err());
        assert!(Placement::of(fleet.ids(), &own(&["lead", "lead"]), None).is_err());
        assert!(Placement::of(fleet.ids(), &own(&["lead", "f1", "f2", "f3"]), None).is_err());
        assert!(Placement::of(fleet.ids(), &own(&["f1"]), Some("a/b")).is_err());
        let p = Placement::of(fleet.ids(), &own(&["f2"]), None).unwrap();
        assert_eq!(p.host.as_str(), "f2");
        assert_eq!(p.owned, vec![false, false, true, false]);
    }
}
