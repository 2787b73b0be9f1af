//! The Zenoh front of the daemon: subscribers that check commands and hand them to the tick,
//! the state publisher, diag and events, the queryables and the liveliness tokens.
//!
//! Quality of service, chosen on purpose. Zenoh keeps one transmission queue per peer and
//! priority (two batches of up to 64 KiB by default); what a slow peer costs is decided by
//! what a publisher does when that peer's queue is full:
//! - `state` is published `CongestionControl::Drop`, priority `DataHigh`, not express. A peer
//!   whose queue is full (it stopped reading, and its socket buffers are full too) loses its
//!   own states: the first put waits up to Zenoh's `wait_before_drop` (1 ms), then that peer is
//!   marked congested and its states are dropped at once until it reads again. Every other
//!   subscriber's states go out as before. Not express, so that a subscriber that falls behind
//!   for a moment has its states batched (up to 64 KiB, about 80 states, per batch) instead of
//!   one state per batch filling its queue in two ticks; without back-pressure a batch leaves
//!   at once, so a keeping-up subscriber sees no added latency. Measured with a subscriber
//!   stopped by SIGSTOP (`secv-attack stall`): with `Block` the other subscriber saw a 4.9 s
//!   gap and the publisher's ring overflowed; with `Drop` its longest gap was 5 ms.
//! - `diag` is `Drop` at `Data`: it is periodic and the next one supersedes it.
//! - `event` is `Drop` at `DataHigh`, not express. Events are rare and each matters (a watchdog
//!   trip, a rejected command), but with `Block` one stopped subscriber would hold the diag
//!   thread (it publishes both) for up to Zenoh's `wait_before_close` (5 s), and every peer's
//!   diag with it. A peer only loses an event when its queue is full, so only a peer that has
//!   stopped reading misses one; every event is also in the recording.
//! - Replies of queryables carry the query's QoS; a querier that stops reading can hold only
//!   the service thread, never the tick, the state or the diag.
//!
//! Commands are sent by `secv-client` with `Drop`, priority `RealTime`, express.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use anyhow::anyhow;
use secv_schemas::SCHEMA_VERSION;
use secv_schemas::keys::{Alive, Service, VehicleId};
use secv_schemas::wire::{
    self, AckReply, ClockMode, Denial, DiagMsg, EventKind, EventMsg, InfoReply,
    MAX_COMMANDS_PER_TICK, ParamsReply, RejectReason, RtStatus, ScenarioRequest, StepRequest,
};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::SampleKind;

use super::check::{self, Limits};
use super::confine;
use super::tick::{Inbound, Queues, Shared, SlotName, TickEvent};
use crate::record::Extra;
use crate::sim::arbiter::MAX_CONTROLLERS;
use secv_schemas::scenario::ScenarioFile;
use secv_schemas::tape::TapeWorld;

/// Queries waiting for the service thread; more are dropped (and counted in `diag`) until it
/// catches up, so a peer that floods the queryables costs a bounded amount of memory.
pub const SERVICE_QUEUE: usize = 16;

/// Largest payload of a command, bytes (a wheel command with a 64-byte name is about 250).
pub const MAX_COMMAND_BYTES: usize = 1024;

/// Largest payload of a query, bytes (the largest request, `srv/scenario`'s, is a name).
pub const MAX_QUERY_BYTES: usize = 512;

/// Oldest tick a command may answer, in ticks behind the newest published: 5 s at 1 kHz, far
/// beyond any answer in time and short of a replay from another run.
pub const MAX_ANSWER_AGE_TICKS: u64 = 5000;

/// Most ticks one `srv/step` may ask for: as many as the state and record rings hold, so that a
/// step's states all reach the publisher and the recorder (4 s at 1 kHz).
pub const MAX_STEP_TICKS: u32 = 4000;

/// Longest the service thread waits for a `srv/step` to be reached before it answers.
const STEP_WAIT: Duration = Duration::from_secs(10);

/// Boxes a Zenoh error into anyhow.
pub fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow!("zenoh: {e}")
}

/// Who holds a slot: a controller's name and the session nonce of its token.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Holder {
    name: String,
    session: u64,
}

/// Controller names to slots, kept off the tick (the tick sees only slot numbers), with what
/// the front checks per slot: the last accepted sequence number, and the commands accepted in
/// the current tick.
pub struct Registry {
    slots: Mutex<Vec<Option<Holder>>>,
    seq: [AtomicU64; MAX_CONTROLLERS],
    rate_tick: [AtomicU64; MAX_CONTROLLERS],
    rate_count: [AtomicU32; MAX_CONTROLLERS],
}

impl Default for Registry {
    fn default() -> Self {
        Registry::new()
    }
}

/// Whether a command of a controller may act, and in which slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Admit {
    /// In this slot.
    Slot(u8),
    /// Refused for this reason.
    Refused(RejectReason),
}

impl Registry {
    /// A registry with [`MAX_CONTROLLERS`] free slots.
    pub fn new() -> Self {
        Registry {
            slots: Mutex::new(vec![None; MAX_CONTROLLERS]),
            seq: std::array::from_fn(|_| AtomicU64::new(0)),
            rate_tick: std::array::from_fn(|_| AtomicU64::new(u64::MAX)),
            rate_count: std::array::from_fn(|_| AtomicU32::new(0)),
        }
    }

    /// Whether a command of `name` (the key's sender) carrying `session` and `seq`, arriving at
    /// tick `now`, may act: the name holds a slot (its token is live), the session is its
    /// token's, the sequence number is above the last accepted, and the controller has had
    /// fewer than [`MAX_COMMANDS_PER_TICK`] commands accepted this tick.
    pub fn admit(&self, name: &str, session: u64, seq: u64, now: u64) -> Admit {
        let slot = {
            let s = self.slots.lock().unwrap_or_else(|p| p.into_inner());
            match s
                .iter()
                .position(|h| h.as_ref().is_some_and(|h| h.name == name))
            {
                Some(i) if s[i].as_ref().is_some_and(|h| h.session == session) => i,
                Some(_) => return Admit::Refused(RejectReason::Replay),
                None => return Admit::Refused(RejectReason::Name),
            }
        };
        if self.seq[slot].fetch_max(seq, Ordering::AcqRel) >= seq {
            return Admit::Refused(RejectReason::Replay);
        }
        if self.rate_tick[slot].swap(now, Ordering::AcqRel) != now {
            self.rate_count[slot].store(0, Ordering::Release);
        }
        if self.rate_count[slot].fetch_add(1, Ordering::AcqRel) >= MAX_COMMANDS_PER_TICK {
            return Admit::Refused(RejectReason::Rate);
        }
        Admit::Slot(slot as u8)
    }

    /// The slot of a token: the name's own (its session replaced: the newest token of a name
    /// is the one whose commands act), or a free one. `None` when all are taken.
    pub fn join(&self, name: &str, session: u64) -> Option<u8> {
        let mut s = self.slots.lock().unwrap_or_else(|p| p.into_inner());
        let i = match s
            .iter()
            .position(|h| h.as_ref().is_some_and(|h| h.name == name))
        {
            Some(i) => i,
            None => s.iter().position(Option::is_none)?,
        };
        s[i] = Some(Holder {
            name: name.to_string(),
            session,
        });
        self.seq[i].store(0, Ordering::Release);
        Some(i as u8)
    }

    /// Frees the slot of a token that went away, if it still holds it (a name's older token
    /// going after a newer one came leaves the newer one in place).
    pub fn leave(&self, name: &str, session: u64) -> Option<u8> {
        let mut s = self.slots.lock().unwrap_or_else(|p| p.into_inner());
        let i = s.iter().position(|h| {
            h.as_ref()
                .is_some_and(|h| h.name == name && h.session == session)
        })?;
        s[i] = None;
        Some(i as u8)
    }
}

/// Events raised off the tick (joins, leaves, rejections, resets), to the diag thread.
pub type EventSender = mpsc::SyncSender<EventKind>;

/// Events waiting for the diag thread; more are dropped and counted in `event_dropped`.
pub const EVENT_QUEUE: usize = 256;

/// Messages waiting for the recorder besides the states (events, new worlds); more are dropped
/// and counted in `record_dropped`.
pub const RECORDER_QUEUE: usize = 1024;

/// Sends an event to the diag thread without waiting; a full queue counts it as dropped.
pub fn raise(events: &EventSender, shared: &Shared, kind: EventKind) {
    if events.try_send(kind).is_err() {
        shared.event_dropped.fetch_add(1, Ordering::Relaxed);
    }
}

/// Sends something to the recorder without waiting; a full queue counts it as dropped.
pub fn to_recorder(tx: &mpsc::SyncSender<Extra>, shared: &Shared, e: Extra) {
    if let Err(mpsc::TrySendError::Full(_)) = tx.try_send(e) {
        shared.record_dropped.fetch_add(1, Ordering::Relaxed);
    }
}

/// What the callbacks share.
pub struct Front {
    /// Vehicle id.
    pub id: VehicleId,
    /// Queues into and out of the tick.
    pub queues: Queues,
    /// Counters.
    pub shared: Arc<Shared>,
    /// Controller slots.
    pub registry: Registry,
    /// Command limits (updated when a scenario with another vehicle is loaded).
    pub limits: Mutex<Limits>,
    /// Events from callbacks.
    pub events: EventSender,
    /// The tick thread, to wake in lockstep.
    pub tick_thread: Mutex<Option<std::thread::Thread>>,
}

impl Front {
    fn reject(&self, reason: RejectReason) {
        self.shared.rejected[reason.index()].fetch_add(1, Ordering::Relaxed);
    }

    fn wake_tick(&self) {
        if let Some(t) = self
            .tick_thread
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
        {
            t.unpark();
        }
    }

    /// Hands a message to the tick, counting it when the inbox is full.
    pub fn push(&self, msg: Inbound) -> bool {
        let ok = self.queues.inbox.push(msg).is_ok();
        if !ok {
            self.shared.inbox_dropped.fetch_add(1, Ordering::Relaxed);
        }
        self.wake_tick();
        ok
    }

    /// Checks a command that arrived on `key` and hands it to the tick, or counts its
    /// rejection. The sender is the key's `<controller>`, never a field of the payload.
    pub fn on_command(&self, key: &str, bytes: &[u8], driver: bool) {
        if bytes.len() > MAX_COMMAND_BYTES {
            self.reject(RejectReason::Decode);
            return;
        }
        let Some(sender) = self.id.sender_of(key) else {
            self.reject(RejectReason::Name);
            return;
        };
        let lim = *self.limits.lock().unwrap_or_else(|p| p.into_inner());
        let checked = if driver {
            check::driver(bytes, &lim)
        } else {
            check::wheels(bytes, &lim)
        };
        let c = match checked {
            Ok(c) => c,
            Err(reason) => return self.reject(reason),
        };
        let now = self.shared.tick.load(Ordering::Relaxed);
        // Only a controller whose liveliness token is live holds a slot: a name without one acts
        // on nothing and takes nothing.
        let slot = match self.registry.admit(&sender, c.session, c.seq, now) {
            Admit::Slot(s) => s,
            Admit::Refused(reason) => return self.reject(reason),
        };
        if let Some(k) = c.answers {
            if k > now || now - k > MAX_ANSWER_AGE_TICKS {
                self.reject(RejectReason::Tick);
                return;
            }
            self.shared.record_answer(k);
        }
        self.push(Inbound::Command {
            slot,
            answers: c.answers,
            period_ticks: c.period_ticks,
            cmd: c.cmd,
        });
    }

    /// A liveliness sample under `alive/**`.
    pub fn on_liveliness(&self, key: &str, put: bool) {
        let Some(Alive {
            name,
            lockstep,
            session,
        }) = self.id.controller_of(key)
        else {
            return;
        };
        let send = |k: EventKind| raise(&self.events, &self.shared, k);
        if put {
            match self.registry.join(&name, session) {
                Some(slot) => {
                    tracing::info!(controller = %name, lockstep, slot, "controller joined");
                    self.push(Inbound::Join {
                        slot,
                        lockstep,
                        name: SlotName::new(&name),
                    });
                    send(EventKind::ControllerJoined { name, lockstep });
                }
                None => tracing::warn!(controller = %name, "no free controller slot; ignored"),
            }
        } else if let Some(slot) = self.registry.leave(&name, session) {
            tracing::info!(controller = %name, slot, "controller left");
            self.push(Inbound::Leave { slot });
            send(EventKind::ControllerLeft { name });
        }
    }
}

/// The Zenoh transport limits every daemon runs with, whatever its configuration file says
/// (a file may set them lower): the key, the value, and why.
pub const TRANSPORT_LIMITS: [(&str, u64); 4] = [
    // The largest message the daemon takes is a 1 KiB command: reassembly stops here, before
    // memory is taken (Zenoh's default is 1 GiB, and an ACL-denied put was reassembled first).
    ("transport/link/rx/max_message_size", 65_536),
    // Peers at once: controllers, observers, viewers of one vehicle.
    ("transport/unicast/max_sessions", 64),
    // Handshakes under way at once, and how long one may take, ms.
    ("transport/unicast/accept_pending", 16),
    ("transport/unicast/accept_timeout", 5_000),
];

/// Who can reach a daemon, as its start-up line says.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Access {
    /// No authentication, on loopback: every local user and process can command it.
    LocalOpen,
    /// No authentication, beyond loopback, asked for with `--insecure`.
    Insecure,
    /// Peers authenticate (user name and password, or a client certificate).
    Authenticated(&'static str),
}

impl std::fmt::Display for Access {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Access::LocalOpen => f.write_str(
                "no authentication: every local user and process can command this daemon \
                 (ops/zenoh/daemon-usrpwd.json5 or daemon-mtls.json5 with --zenoh-config restrict it)",
            ),
            Access::Insecure => f.write_str(
                "--insecure: no authentication, and reachable beyond this machine: anyone who \
                 reaches the endpoint can command this daemon",
            ),
            Access::Authenticated(how) => write!(f, "peers authenticate by {how}"),
        }
    }
}

/// Whether an endpoint (`proto/addr[?…][#…]`) can be reached only from this machine.
pub fn is_local(endpoint: &str) -> bool {
    let Some((proto, rest)) = endpoint.split_once('/') else {
        return false;
    };
    if proto.starts_with("unixsock") {
        return true;
    }
    let addr = rest.split(['?', '#']).next().unwrap_or(rest);
    let host = match addr.strip_prefix('[') {
        Some(v6) => v6.split(']').next().unwrap_or(""),
        None => addr.rsplit_once(':').map_or(addr, |(h, _)| h),
    };
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// The Zenoh configuration of the daemon: a peer listening on `listen` (one endpoint), with
/// [`TRANSPORT_LIMITS`], multicast scouting off unless a configuration file says otherwise; and
/// who can reach it. An endpoint beyond loopback needs a configuration that authenticates its
/// peers, or `insecure`.
pub fn server_config(
    listen: &str,
    file: Option<&std::path::Path>,
    insecure: bool,
) -> anyhow::Result<(zenoh::Config, Access)> {
    let endpoint: zenoh::config::EndPoint = listen
        .parse()
        .map_err(|e| anyhow!("--listen {listen:?}: not one Zenoh endpoint ({e})"))?;
    let listen = endpoint.to_string();
    let mut c = match file {
        Some(f) => {
            let c = zenoh::Config::from_file(f).map_err(|e| anyhow!("{}: {e}", f.display()))?;
            // A configuration that listens over TLS must not be turned into a plain one by the
            // default (or a careless) --listen.
            let configured = c.get_json("listen/endpoints").unwrap_or_default();
            let secure = |ep: &str| ep.contains("tls/") || ep.contains("quic/");
            if secure(&configured) && !secure(&listen) {
                return Err(anyhow!(
                    "{}: listens over TLS ({configured}); --listen {listen} would drop it (give a tls/ endpoint)",
                    f.display()
                ));
            }
            c
        }
        None => {
            let mut c = zenoh::Config::default();
            c.insert_json5("scouting/multicast/enabled", "false")
                .map_err(zerr)?;
            c
        }
    };
    for (key, limit) in TRANSPORT_LIMITS {
        let set = c.get_json(key).ok().and_then(|v| v.parse::<u64>().ok());
        if set.is_none_or(|v| v > limit) {
            c.insert_json5(key, &limit.to_string())
                .map_err(|e| anyhow!("{key}: {e}"))?;
        }
    }
    let quoted = serde_json::to_string(&[listen.as_str()])?;
    c.insert_json5("listen/endpoints", &quoted)
        .map_err(|e| anyhow!("--listen {listen}: {e}"))?;
    let usrpwd = c
        .get_json("transport/auth/usrpwd/dictionary_file")
        .is_ok_and(|v| v != "null" && v != "\"\"");
    let mtls = c
        .get_json("transport/link/tls/enable_mtls")
        .is_ok_and(|v| v == "true")
        && (listen.starts_with("tls/") || listen.starts_with("quic/"));
    let access = if mtls {
        Access::Authenticated("client certificate (mTLS)")
    } else if usrpwd {
        Access::Authenticated("user name and password")
    } else if is_local(&listen) {
        Access::LocalOpen
    } else if insecure {
        Access::Insecure
    } else {
        return Err(anyhow!(
            "--listen {listen}: reachable beyond this machine, and no authentication is configured: \
             give --zenoh-config ops/zenoh/daemon-usrpwd.json5 (passwords) or ops/zenoh/daemon-mtls.json5 \
             (certificates), or --insecure for a closed lab network"
        ));
    };
    Ok((c, access))
}

/// Adds `endpoints` to the configuration's `connect/endpoints` (`serve --connect`).
pub fn add_connect(c: &mut zenoh::Config, endpoints: &[String]) -> anyhow::Result<()> {
    if endpoints.is_empty() {
        return Ok(());
    }
    let mut all: Vec<String> = c
        .get_json("connect/endpoints")
        .ok()
        .and_then(|j| serde_json::from_str(&j).ok())
        .unwrap_or_default();
    for e in endpoints {
        let ep: zenoh::config::EndPoint = e
            .parse()
            .map_err(|err| anyhow!("--connect {e:?}: not one Zenoh endpoint ({err})"))?;
        all.push(ep.to_string());
    }
    c.insert_json5("connect/endpoints", &serde_json::to_string(&all)?)
        .map_err(|e| anyhow!("--connect: {e}"))
}

/// A publisher of the daemon's output (states, sensors, a fleet's poses): dropped under
/// congestion, a stale state being worth less than the next.
pub fn state_publisher(
    session: &zenoh::Session,
    key: String,
) -> anyhow::Result<zenoh::pubsub::Publisher<'_>> {
    session
        .declare_publisher(key)
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::DataHigh)
        .wait()
        .map_err(zerr)
}

/// Publishes states from the ring, and the sensors' measurements from theirs (each on its own
/// `sensor/<name>` key, as the tick published them), until the tick has finished and the rings
/// are empty.
pub fn publisher_loop(
    session: &zenoh::Session,
    id: &VehicleId,
    queues: &Queues,
    shared: &Shared,
) -> anyhow::Result<()> {
    let declare = |key: String| state_publisher(session, key);
    let publisher = declare(id.state())?;
    let sensor = |name: &str| declare(id.sensor(name));
    let (imu, gps, encoders, pots, currents) = (
        sensor("imu")?,
        sensor("gps")?,
        sensor("encoders")?,
        sensor("steer_pots")?,
        sensor("currents")?,
    );
    let put = |p: &zenoh::pubsub::Publisher<'_>, bytes: Vec<u8>| {
        if let Err(e) = p.put(bytes).wait() {
            tracing::warn!("publish failed: {e}");
        }
    };
    let put_sensors = || {
        let mut any = false;
        while let Some(p) = queues.sensors.pop() {
            any = true;
            if let Some(m) = p.imu {
                put(&imu, wire::encode(&m));
            }
            if let Some(m) = p.gps {
                put(&gps, wire::encode(&m));
            }
            if let Some(m) = p.encoders {
                put(&encoders, wire::encode(&m));
            }
            if let Some(m) = p.steer_pots {
                put(&pots, wire::encode(&m));
            }
            if let Some(m) = p.currents {
                put(&currents, wire::encode(&m));
            }
        }
        any
    };
    loop {
        let mut any = false;
        while let Some(m) = queues.states.pop() {
            any = true;
            // The tick pushes a tick's measurements before its state, so they are in their ring
            // now: they go out first, and a controller holding the state of tick k has every
            // measurement published up to tick k (in lockstep, before it answers).
            put_sensors();
            put(&publisher, wire::encode(&m));
        }
        any |= put_sensors();
        if !any {
            if shared.finished.load(Ordering::SeqCst)
                && queues.states.is_empty()
                && queues.sensors.is_empty()
            {
                break;
            }
            std::thread::park_timeout(Duration::from_millis(2));
        }
    }
    Ok(())
}

/// Publishes `diag` every 100 ms and events as they come, until `shared.finished`.
// Each argument is a different channel or handle of the daemon; a struct would only rename them.
#[allow(clippy::too_many_arguments)]
pub fn diag_loop(
    session: &zenoh::Session,
    id: &VehicleId,
    queues: &Queues,
    shared: &Shared,
    events_rx: &mpsc::Receiver<EventKind>,
    recorder: Option<&mpsc::SyncSender<Extra>>,
    rt: RtStatus,
    period_ns: u64,
) -> anyhow::Result<()> {
    let diag = session
        .declare_publisher(id.diag())
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::Data)
        .wait()
        .map_err(zerr)?;
    let event = session
        .declare_publisher(id.event())
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::DataHigh)
        .wait()
        .map_err(zerr)?;
    let send_event = |tick: u64, kind: EventKind| {
        tracing::info!(tick, ?kind, "event");
        let msg = EventMsg {
            schema: SCHEMA_VERSION,
            tick,
            kind,
        };
        if let Err(e) = event.put(wire::encode(&msg)).wait() {
            tracing::warn!("event publish failed: {e}");
        }
        if let Some(tx) = recorder {
            to_recorder(tx, shared, Extra::Event(msg));
        }
    };
    let mut reported = [false; RejectReason::ALL.len()];
    let mut next_diag = Instant::now();
    loop {
        let done = shared.finished.load(Ordering::SeqCst);
        while let Some(e) = queues.events.pop() {
            match e {
                TickEvent::Cone { tick, cone } => send_event(tick, EventKind::ConeHit { cone }),
                TickEvent::Watchdog { tick, change } => send_event(
                    tick,
                    match change {
                        crate::sim::arbiter::WatchdogChange::Tripped => EventKind::WatchdogTrip,
                        crate::sim::arbiter::WatchdogChange::Recovered => {
                            EventKind::WatchdogRecovered
                        }
                    },
                ),
                TickEvent::ScenarioEnd { tick } => send_event(tick, EventKind::ScenarioEnd),
                TickEvent::Swapped => {
                    send_event(shared.tick.load(Ordering::Relaxed), EventKind::Reset)
                }
                TickEvent::LockstepLeft { tick, name } => send_event(
                    tick,
                    EventKind::LockstepLeft {
                        name: name.as_str().to_string(),
                    },
                ),
            }
        }
        while let Ok(kind) = events_rx.try_recv() {
            send_event(shared.tick.load(Ordering::Relaxed), kind);
        }
        for r in shared.newly_rejected(&mut reported) {
            tracing::warn!(reason = ?r, "command rejected (reported once per reason; counts in diag)");
            send_event(
                shared.tick.load(Ordering::Relaxed),
                EventKind::CommandRejected { reason: r },
            );
        }
        if Instant::now() >= next_diag || done {
            next_diag += Duration::from_millis(100);
            let p = shared.lateness.percentiles();
            let rtt = shared.roundtrip.percentiles();
            let msg = DiagMsg {
                schema: SCHEMA_VERSION,
                tick: shared.tick.load(Ordering::Relaxed),
                period_ns,
                lateness_p50_ns: p.p50_ns,
                lateness_p99_ns: p.p99_ns,
                lateness_max_ns: p.max_ns,
                overruns: shared.overruns.load(Ordering::Relaxed),
                rejected: std::array::from_fn(|i| shared.rejected[i].load(Ordering::Relaxed)),
                watchdog: shared.watchdog(),
                rt,
                state_dropped: shared.state_dropped.load(Ordering::Relaxed),
                roundtrip_p50_ns: rtt.p50_ns,
                roundtrip_p99_ns: rtt.p99_ns,
                record_dropped: shared.record_dropped.load(Ordering::Relaxed),
                inbox_dropped: shared.inbox_dropped.load(Ordering::Relaxed),
                event_dropped: shared.event_dropped.load(Ordering::Relaxed),
                skipped: shared.skipped.load(Ordering::Relaxed),
                srv_dropped: shared.srv_dropped.load(Ordering::Relaxed),
                recorder_failed: shared.recorder_failed.load(Ordering::Relaxed),
                denied: super::log::denied(),
                log_suppressed: super::log::suppressed(),
            };
            if let Err(e) = diag.put(wire::encode(&msg)).wait() {
                tracing::warn!("diag publish failed: {e}");
            }
        }
        if done {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}

/// Builds a simulation of a world (read into memory beforehand: nothing is read from disk).
pub type BuildSim = Box<dyn Fn(TapeWorld) -> anyhow::Result<super::Built> + Send + Sync>;

/// What the service thread needs to answer queries.
pub struct Services {
    /// Vehicle id.
    pub id: VehicleId,
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// Clock.
    pub clock: ClockMode,
    /// The world in force (what `srv/reset` builds again, without reading a file).
    pub world: Mutex<TapeWorld>,
    /// The folder `srv/scenario` resolves names in (`None`: it refuses every name).
    pub root: Option<std::path::PathBuf>,
    /// Builds a simulation of a scenario (with the daemon's step configuration and watchdog).
    pub build: BuildSim,
    /// The `srv/params` reply of the scenario in force.
    pub params: Mutex<ParamsReply>,
    /// The recorder, told of each new scenario's world.
    pub recorder: Option<mpsc::SyncSender<Extra>>,
}

/// Answers queries until `shared.finished`.
pub fn service_loop(
    front: &Front,
    services: &Services,
    rx: &mpsc::Receiver<(Service, zenoh::query::Query)>,
) {
    while !front.shared.finished.load(Ordering::SeqCst) {
        let Ok((service, query)) = rx.recv_timeout(Duration::from_millis(50)) else {
            continue;
        };
        let size = query.payload().map_or(0, |p| p.len());
        if size > MAX_QUERY_BYTES {
            tracing::warn!(%service, size, "query payload too large; refused");
            let reply = wire::encode(&refused(front, "request too large".into()));
            if let Err(e) = query.reply(query.key_expr().clone(), reply).wait() {
                tracing::warn!("reply to {service} failed: {e}");
            }
            continue;
        }
        let payload = query
            .payload()
            .map(|p| p.to_bytes().into_owned())
            .unwrap_or_default();
        let reply = match service {
            Service::Info => {
                // The scenario's name (where the daemon's files live is not a peer's business)
                // and its text, copied out of the lock; its ground is read from the text after.
                let (scenario, text) = {
                    let w = services.world.lock().unwrap_or_else(|p| p.into_inner());
                    (w.scenario_name.clone(), w.scenario_toml.clone())
                };
                let ground = ScenarioFile::parse(std::path::Path::new(&scenario), &text)
                    .map_or_else(|_| "unknown".to_string(), |s| s.ground.describe());
                wire::encode(&InfoReply {
                    schema: SCHEMA_VERSION,
                    vehicle_id: services.id.to_string(),
                    rate_hz: services.rate_hz,
                    clock: services.clock,
                    scenario,
                    ground,
                    tick: front.shared.tick.load(Ordering::Relaxed),
                    vehicles: vec![services.id.to_string()],
                })
            }
            Service::Params => {
                wire::encode(&*services.params.lock().unwrap_or_else(|p| p.into_inner()))
            }
            Service::Step => wire::encode(&step(front, services, &payload)),
            Service::Reset => {
                let world = services
                    .world
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .clone();
                wire::encode(&swap(front, services, world).unwrap_or_else(|e| refused(front, e)))
            }
            Service::Scenario => {
                let reply = wire::decode::<ScenarioRequest>(&payload)
                    .map_err(|e| confine::Refusal(format!("undecodable request: {e}")))
                    .and_then(|r| {
                        let root = services.root.as_deref().ok_or_else(|| {
                            confine::Refusal(
                                "the daemon was started without a scenario root".into(),
                            )
                        })?;
                        confine::world_under(root, &r.path)
                            .map_err(|w| confine::Refusal(format!("{:?}: {w}", r.path)))
                    })
                    .and_then(|world| swap(front, services, world).map_err(confine::Refusal));
                match reply {
                    Ok(ack) => wire::encode(&ack),
                    Err(why) => {
                        super::log::count(Denial::Scenario);
                        tracing::warn!(%why, "srv/scenario refused");
                        wire::encode(&refused(front, SCENARIO_REFUSED.into()))
                    }
                }
            }
        };
        if let Err(e) = query.reply(query.key_expr().clone(), reply).wait() {
            tracing::warn!("reply to {service} failed: {e}");
        }
    }
}

/// All a peer learns of a refused `srv/scenario`: whether a file exists, and what it holds,
/// stay in the daemon's log.
pub const SCENARIO_REFUSED: &str = "scenario refused (see the daemon's log)";

fn refused(front: &Front, error: String) -> AckReply {
    AckReply {
        schema: SCHEMA_VERSION,
        tick: front.shared.tick.load(Ordering::Relaxed),
        error: Some(error),
    }
}

fn step(front: &Front, services: &Services, payload: &[u8]) -> AckReply {
    if services.clock != ClockMode::Lockstep {
        return refused(front, "srv/step needs --clock lockstep".into());
    }
    let req = match wire::decode::<StepRequest>(payload) {
        Ok(r) => r,
        Err(e) => return refused(front, format!("bad step request: {e}")),
    };
    if req.ticks > MAX_STEP_TICKS {
        return refused(front, format!("at most {MAX_STEP_TICKS} ticks a step"));
    }
    let target = front.shared.tick.load(Ordering::Relaxed) + u64::from(req.ticks);
    if !front.push(Inbound::Step(req.ticks)) {
        return refused(front, "inbox full".into());
    }
    let deadline = Instant::now() + STEP_WAIT;
    // Done once the tick has reached the target and its states have left: published, and taken
    // by the recorder. So a peer that steps the daemon as fast as it answers loses no state to
    // a full ring (a step asks for fewer ticks than the rings hold).
    let behind = || {
        front.shared.tick.load(Ordering::Relaxed) < target
            || !front.queues.states.is_empty()
            || !front.queues.sensors.is_empty()
            || front.queues.record.as_ref().is_some_and(|r| !r.is_empty())
    };
    while behind() {
        if Instant::now() > deadline || front.shared.finished.load(Ordering::SeqCst) {
            return refused(front, "step did not complete".into());
        }
        std::thread::sleep(Duration::from_micros(200));
    }
    AckReply {
        schema: SCHEMA_VERSION,
        tick: front.shared.tick.load(Ordering::Relaxed),
        error: None,
    }
}

/// Builds a simulation of `source` and swaps it in; `Err` says why not (for the log).
fn swap(front: &Front, services: &Services, source: TapeWorld) -> Result<AckReply, String> {
    let super::Built {
        sim,
        params,
        limits,
        world,
    } = (services.build)(source.clone()).map_err(|e| format!("{e:#}"))?;
    // Free what earlier swaps left behind before handing over a new one.
    while front.queues.graveyard.pop().is_some() {}
    let swaps = front.shared.swaps.load(Ordering::SeqCst);
    if !front.push(Inbound::Swap(sim)) {
        return Err("inbox full".into());
    }
    let deadline = Instant::now() + Duration::from_secs(5);
    while front.shared.swaps.load(Ordering::SeqCst) == swaps {
        if Instant::now() > deadline {
            return Err("the loop did not take the new scenario".into());
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    *services.world.lock().unwrap_or_else(|p| p.into_inner()) = source;
    *services.params.lock().unwrap_or_else(|p| p.into_inner()) = params;
    *front.limits.lock().unwrap_or_else(|p| p.into_inner()) = limits;
    if let Some(tx) = &services.recorder {
        to_recorder(tx, &front.shared, Extra::World(world));
    }
    Ok(AckReply {
        schema: SCHEMA_VERSION,
        tick: front.shared.tick.load(Ordering::Relaxed),
        error: None,
    })
}

/// Declares the queryables, forwarding each query to the service thread.
pub fn declare_services(
    session: &zenoh::Session,
    id: &VehicleId,
    tx: &mpsc::SyncSender<(Service, zenoh::query::Query)>,
    shared: &Arc<Shared>,
) -> anyhow::Result<Vec<zenoh::query::Queryable<()>>> {
    let mut out = Vec::new();
    for s in [
        Service::Info,
        Service::Params,
        Service::Reset,
        Service::Scenario,
        Service::Step,
    ] {
        let (tx, shared) = (tx.clone(), shared.clone());
        let q = session
            .declare_queryable(id.srv(s))
            .callback(move |query| {
                // Never wait here (this is Zenoh's thread): a full queue drops the query, which
                // the peer sees as no reply.
                if tx.try_send((s, query)).is_err() {
                    shared.srv_dropped.fetch_add(1, Ordering::Relaxed);
                }
            })
            .wait()
            .map_err(zerr)?;
        out.push(q);
    }
    Ok(out)
}

/// Declares the command subscribers and the liveliness subscriber.
pub fn declare_inputs(
    session: &zenoh::Session,
    front: &Arc<Front>,
) -> anyhow::Result<(
    Vec<zenoh::pubsub::Subscriber<()>>,
    zenoh::pubsub::Subscriber<()>,
)> {
    let mut subs = Vec::new();
    for driver in [true, false] {
        let f = front.clone();
        let s = session
            .declare_subscriber(front.id.cmd_any(driver))
            .callback(move |sample| {
                f.on_command(
                    sample.key_expr().as_str(),
                    &sample.payload().to_bytes(),
                    driver,
                )
            })
            .wait()
            .map_err(zerr)?;
        subs.push(s);
        // Schema 2's keys named no sender: what still arrives there is refused, and counted.
        let f = front.clone();
        let s = session
            .declare_subscriber(front.id.cmd_old(driver))
            .callback(move |_| f.reject(RejectReason::OldKey))
            .wait()
            .map_err(zerr)?;
        subs.push(s);
    }
    let f = front.clone();
    let alive = session
        .liveliness()
        .declare_subscriber(front.id.alive_all())
        .history(true)
        .callback(move |sample| {
            f.on_liveliness(sample.key_expr().as_str(), sample.kind() == SampleKind::Put)
        })
        .wait()
        .map_err(zerr)?;
    Ok((subs, alive))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// A configuration that listens over TLS keeps doing so: a plain `--listen` is an error,
    /// a TLS one is taken.
    #[test]
    fn listen_never_drops_tls_from_a_config() {
        let f = std::env::temp_dir().join(format!("secv-tls-{}.json5", std::process::id()));
        std::fs::write(
            &f,
            r#"{ mode: "peer", listen: { endpoints: ["tls/127.0.0.1:7448"] } }"#,
        )
        .unwrap();
        let err = server_config("tcp/127.0.0.1:7447", Some(&f), false).unwrap_err();
        assert!(err.to_string().contains("would drop it"), "{err}");
        assert!(server_config("tls/127.0.0.1:7449", Some(&f), false).is_ok());
        std::fs::remove_file(&f).unwrap();
    }

    /// Beyond loopback without authentication: refused unless `--insecure`; on loopback, open
    /// and said so; a quote cannot smuggle in a second endpoint; the transport limits hold.
    #[test]
    fn who_can_reach_the_daemon_is_decided_before_it_listens() {
        let err = server_config("tcp/0.0.0.0:7447", None, false)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("daemon-usrpwd.json5") && err.contains("--insecure"),
            "{err}"
        );
        assert_eq!(
            server_config("tcp/0.0.0.0:7447", None, true).unwrap().1,
            Access::Insecure
        );
        for local in ["tcp/127.0.0.1:7447", "tcp/[::1]:7447", "tcp/localhost:7447"] {
            assert_eq!(
                server_config(local, None, false).unwrap().1,
                Access::LocalOpen,
                "{local}"
            );
        }
        let two = r#"tcp/127.0.0.1:7447","tcp/0.0.0.0:7448"#;
        match server_config(two, None, false) {
            Err(_) => {}
            Ok((c, _)) => {
                let eps = c.get_json("listen/endpoints").unwrap();
                assert!(!eps.contains("0.0.0.0:7448\""), "{eps}");
            }
        }
        let (c, _) = server_config("tcp/127.0.0.1:7447", None, false).unwrap();
        for (key, limit) in TRANSPORT_LIMITS {
            assert_eq!(c.get_json(key).unwrap(), limit.to_string(), "{key}");
        }
        for shipped in ["daemon-usrpwd.json5", "daemon-mtls.json5"] {
            let f = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../ops/zenoh")
                .join(shipped);
            let file = zenoh::Config::from_file(&f).unwrap();
            for (key, limit) in TRANSPORT_LIMITS {
                let v: u64 = file.get_json(key).unwrap().parse().unwrap();
                assert!(v <= limit, "{shipped}: {key} = {v}");
            }
        }
    }
}
