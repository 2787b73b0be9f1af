//! `secv-server serve`: the fixed-rate daemon.
//!
//! Threads, and what crosses between them:
//!
//! | thread | does | talks to the tick through |
//! | --- | --- | --- |
//! | `secv-tick` | the loop: drain inbox, model step, push state | — |
//! | Zenoh's own | decode and check commands, liveliness | `inbox` (lock-free, bounded) |
//! | `secv-pub` | encode and publish `state` | `states` ring (lock-free, bounded) |
//! | `secv-rec` | CSV rows and the Rerun recording (`crate::record`) | `record` ring (lock-free, bounded); events and new worlds over a channel from `secv-diag` and `secv-srv` |
//! | `secv-diag` | `diag` at 10 Hz, `event` | `events` ring, atomics |
//! | `secv-srv` | queryables; builds new simulations | `inbox` (`Swap`), `graveyard` |
//! | `secv-signal` | waits on a pipe the SIGINT/SIGTERM handler writes to (`serve` only) | — |
//!
//! [`Daemon`] holds each thread's handle by name. Its supervisor ([`Daemon::wait`], on the
//! caller's thread) blocks on one bounded channel: every thread says when it ends (a guard
//! that also runs while a panic unwinds), and a [`Stopper`] (the signal thread's, or the
//! embedding program's) says when a stop is asked for. A stop, or any thread ending before the
//! tick, stops the tick; then every thread is joined and its result checked, and the first
//! failure (a panic included) is the daemon's error, so `secv-server serve` exits non-zero.
//! Every channel between threads is bounded; what does not fit is counted in `diag`.
//!
//! The tick never allocates, locks, blocks or logs: see `tests/no_alloc.rs`.

pub use crate::sim::check;
pub mod clock;
pub mod confine;
pub mod fleet;
pub mod front;
pub mod hosts;
pub mod log;
pub mod rt;
pub mod tick;

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex, mpsc};
use std::time::Duration;

use anyhow::{Context, anyhow};
use secv_schemas::SCHEMA_VERSION;
use secv_schemas::keys::VehicleId;
use secv_schemas::tape::{TapeRecord, TapeWorld};
use secv_schemas::wire::{ClockMode, EventKind, ParamsReply, RtStatus};
use zenoh::Wait;

use crate::record::{Extra, RecordConfig, Recorder, World};
pub use crate::sim::vehicle_summary;
use crate::sim::{Sim, StepConfig};
use check::Limits;
use front::{Front, Registry, Services, zerr};
use rt::RtMode;
use tick::{Queues, Shared, TickCore};

/// How the daemon runs.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// Scenario file (`None`: the default scenario built into the program,
    /// [`crate::record::tape::default_world`]).
    pub scenario: Option<PathBuf>,
    /// The folder `srv/scenario` resolves names in (`None`: the folder of `scenario`; with the
    /// built-in scenario and no root, `srv/scenario` refuses every name).
    pub scenario_root: Option<PathBuf>,
    /// Vehicle id of the key space.
    pub vehicle_id: String,
    /// Tick rate, Hz.
    pub rate_hz: f64,
    /// Clock.
    pub clock: ClockMode,
    /// Real-time scheduling.
    pub rt: RtMode,
    /// Zenoh listen endpoint.
    pub listen: String,
    /// Zenoh configuration file.
    pub zenoh_config: Option<PathBuf>,
    /// Recordings: CSV, Rerun file, Rerun viewer.
    pub record: RecordConfig,
    /// Stop after this much simulated time, s.
    pub duration_s: Option<f64>,
    /// Command watchdog, ms.
    pub watchdog_ms: f64,
    /// Spin this long before each deadline instead of sleeping, µs.
    pub spin_us: u64,
    /// Lockstep: how long a member may keep the others (or a `srv/step`) waiting before it
    /// leaves lockstep, ms.
    pub lockstep_silence_ms: f64,
    /// Listen beyond loopback without authentication.
    pub insecure: bool,
    /// A fleet's state rate per vehicle, Hz (`None`: [`fleet::FLEET_STATE_HZ`]); a single
    /// vehicle publishes every tick.
    pub state_hz: Option<f64>,
    /// In a world split over daemons: the vehicles of the fleet this daemon steps (empty: all).
    pub own: Vec<String>,
    /// Its name among the world's daemons (`None`: the first of `own`).
    pub host: Option<String>,
    /// Zenoh endpoints to connect to (a router, another daemon), besides the configuration's.
    pub connect: Vec<String>,
    /// In a world split over daemons, in real time: how often this daemon's states go to the
    /// others, Hz (`None`: every tick; lockstep always sends every tick).
    pub link_hz: Option<f64>,
}

impl ServeConfig {
    /// The embedded defaults of CONTRACT.md for a scenario.
    pub fn defaults(scenario: PathBuf) -> Self {
        ServeConfig {
            scenario: Some(scenario),
            scenario_root: None,
            vehicle_id: "secv".into(),
            rate_hz: 1000.0,
            clock: ClockMode::Realtime,
            rt: RtMode::Auto,
            listen: "tcp/127.0.0.1:7447".into(),
            zenoh_config: None,
            record: RecordConfig::default(),
            duration_s: None,
            watchdog_ms: 100.0,
            spin_us: 0,
            lockstep_silence_ms: 1000.0,
            insecure: false,
            state_hz: None,
            own: Vec::new(),
            host: None,
            connect: Vec::new(),
            link_hz: None,
        }
    }

    /// The folder `srv/scenario` resolves names in, if any.
    pub fn scenario_root(&self) -> Option<PathBuf> {
        self.scenario_root.clone().or_else(|| {
            self.scenario.as_ref().map(|s| {
                s.parent()
                    .filter(|p| !p.as_os_str().is_empty())
                    .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
            })
        })
    }

    /// The world the daemon starts with: the scenario file and what it names, read once, or
    /// the built-in default.
    pub fn world(&self) -> anyhow::Result<TapeWorld> {
        match &self.scenario {
            Some(p) => crate::record::tape::world_of(p),
            None => Ok(crate::record::tape::default_world()),
        }
    }

    /// How the start-up line and the recording name the scenario.
    pub fn scenario_label(&self) -> String {
        match &self.scenario {
            Some(p) => p.display().to_string(),
            None => format!(
                "{} (built into the program)",
                crate::record::tape::DEFAULT_SCENARIO_NAME
            ),
        }
    }

    fn step_config(&self) -> StepConfig {
        StepConfig {
            rate_hz: self.rate_hz,
            ..StepConfig::SECV_1KHZ
        }
    }
}

/// A simulation built for the daemon, with what the services tell about it.
pub struct Built {
    /// The simulation.
    pub sim: Box<Sim>,
    /// The reply of `srv/params` for it.
    pub params: ParamsReply,
    /// The command limits of its vehicle.
    pub limits: Limits,
    /// What its recording draws.
    pub world: Box<World>,
}

/// Builds the simulation of a world for the daemon (the simulation keeps the world, for the
/// tape); nothing is read from disk.
pub fn build_sim(source: TapeWorld, config: StepConfig, watchdog_s: f64) -> anyhow::Result<Built> {
    let mut sim = Box::new(Sim::from_world(&source, config)?);
    let limits = Limits::of(sim.vehicle().params());
    let summary = vehicle_summary(sim.vehicle().params(), sim.vehicle().mu(), config.rate_hz);
    sim.set_watchdog_s(watchdog_s);
    let world = Box::new(World::of(&sim, &source.scenario_name));
    let params = ParamsReply {
        schema: SCHEMA_VERSION,
        name: vehicle_name(&source.vehicle_toml),
        vehicle_toml: source.vehicle_toml.clone(),
        summary,
    };
    sim.set_source(Arc::new(source));
    Ok(Built {
        sim,
        params,
        limits,
        world,
    })
}

/// What a daemon run measured.
#[derive(Debug, Clone, Copy)]
pub struct Summary {
    /// Ticks taken.
    pub ticks: u64,
    /// Tick-start lateness.
    pub lateness: clock::Percentiles,
    /// Ticks that started more than one period late.
    pub overruns: u64,
    /// Schedule slots skipped after overruns.
    pub skipped: u64,
    /// Round trip from a state leaving the tick to a command answering it arriving.
    pub roundtrip: clock::Percentiles,
    /// States the publisher ring had no room for.
    pub state_dropped: u64,
    /// Ticks of sensor measurements the publisher ring had no room for.
    pub sensor_dropped: u64,
    /// States the recorder ring had no room for.
    pub record_dropped: u64,
    /// Real-time scheduling in force.
    pub realtime: bool,
}

/// Runs the daemon until SIGINT/SIGTERM or the end of `duration_s`.
pub fn serve(cfg: &ServeConfig) -> anyhow::Result<Summary> {
    let (stopper, exits) = supervision();
    let on_signal = stopper.clone();
    rt::on_stop_signal(move || on_signal.stop("SIGINT or SIGTERM"))
        .context("installing the stop signals")?;
    Daemon::launch(cfg, stopper, exits)?.wait()
}

/// What wakes the supervisor.
enum Exit {
    /// A stop was asked for, and by what.
    Stop(&'static str),
    /// The named thread has ended (returned or panicked).
    Ended(&'static str),
}

/// Most messages the supervisor's channel holds: one stop and one end per thread fit many
/// times over, so that no thread ever waits to say it ended.
const EXIT_QUEUE: usize = 32;

/// Asks a running daemon to stop; cheap to clone, and safe to call from any thread, any
/// number of times.
#[derive(Clone)]
pub struct Stopper {
    tx: mpsc::SyncSender<Exit>,
    asked: Arc<std::sync::atomic::AtomicBool>,
}

impl Stopper {
    /// Asks the daemon to stop; `why` goes to its log. Only the first call sends anything.
    pub fn stop(&self, why: &'static str) {
        if !self.asked.swap(true, Ordering::SeqCst) {
            let _ = self.tx.try_send(Exit::Stop(why));
        }
    }

    /// Whether a stop was asked for.
    pub fn stopped(&self) -> bool {
        self.asked.load(Ordering::SeqCst)
    }

    /// A stopper of a loop that polls [`Stopper::stopped`] (a fleet's) rather than a
    /// supervisor that waits for it.
    pub fn polled() -> Stopper {
        supervision().0
    }
}

/// `secv-server serve` of a fleet scenario (`fleet::serve_fleet`), stopped by SIGINT or
/// SIGTERM.
pub fn serve_fleet(cfg: &ServeConfig) -> anyhow::Result<fleet::FleetServeSummary> {
    let stopper = Stopper::polled();
    let on_signal = stopper.clone();
    rt::on_stop_signal(move || on_signal.stop("SIGINT or SIGTERM"))
        .context("installing the stop signals")?;
    fleet::serve_fleet(cfg, &stopper)
}

fn supervision() -> (Stopper, mpsc::Receiver<Exit>) {
    let (tx, rx) = mpsc::sync_channel(EXIT_QUEUE);
    let stopper = Stopper {
        tx,
        asked: Arc::new(std::sync::atomic::AtomicBool::new(false)),
    };
    (stopper, rx)
}

/// Tells the supervisor that its thread ended, however it ended (its drop runs while a panic
/// unwinds too).
struct EndGuard(&'static str, mpsc::SyncSender<Exit>);

impl Drop for EndGuard {
    fn drop(&mut self) {
        let _ = self.1.send(Exit::Ended(self.0));
    }
}

/// Starts thread `secv-<name>` running `f`; the supervisor hears when it ends.
fn spawn<T: Send + 'static>(
    name: &'static str,
    exits: &Stopper,
    f: impl FnOnce() -> T + Send + 'static,
) -> anyhow::Result<std::thread::JoinHandle<T>> {
    let guard = EndGuard(name, exits.tx.clone());
    std::thread::Builder::new()
        .name(format!("secv-{name}"))
        .spawn(move || {
            let _guard = guard;
            f()
        })
        .with_context(|| format!("starting the {name} thread"))
}

/// A thread that returns a result when it ends.
type Worker = std::thread::JoinHandle<anyhow::Result<()>>;

/// A running daemon: its threads by name, its Zenoh session and declarations, and the channel
/// its supervisor waits on. [`Daemon::wait`] is the supervisor.
pub struct Daemon {
    tick: std::thread::JoinHandle<()>,
    publisher: Worker,
    recorder: Option<Worker>,
    diag: Worker,
    services: std::thread::JoinHandle<()>,
    exits: mpsc::Receiver<Exit>,
    stopper: Stopper,
    shared: Arc<Shared>,
    session: zenoh::Session,
    token: zenoh::liveliness::LivelinessToken,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    alive_sub: zenoh::pubsub::Subscriber<()>,
    queryables: Vec<zenoh::query::Queryable<()>>,
    rt_status: RtStatus,
}

impl Daemon {
    /// Starts a daemon (for embedding it in another program or a test); stop it with
    /// [`Daemon::stopper`], and collect how it ended with [`Daemon::wait`].
    pub fn start(cfg: &ServeConfig) -> anyhow::Result<Daemon> {
        let (stopper, exits) = supervision();
        Daemon::launch(cfg, stopper, exits)
    }

    /// A handle that stops this daemon.
    pub fn stopper(&self) -> Stopper {
        self.stopper.clone()
    }

    fn launch(
        cfg: &ServeConfig,
        stopper: Stopper,
        exits: mpsc::Receiver<Exit>,
    ) -> anyhow::Result<Daemon> {
        if !(cfg.rate_hz >= 10.0 && cfg.rate_hz <= 10_000.0) {
            return Err(anyhow!("--rate-hz {}: must lie in 10..=10000", cfg.rate_hz));
        }
        if !(cfg.lockstep_silence_ms.is_finite() && cfg.lockstep_silence_ms > 0.0) {
            return Err(anyhow!(
                "--lockstep-silence-ms {}: must be positive",
                cfg.lockstep_silence_ms
            ));
        }
        if !(cfg.watchdog_ms.is_finite() && cfg.watchdog_ms > 0.0) {
            return Err(anyhow!(
                "--watchdog-ms {}: must be positive",
                cfg.watchdog_ms
            ));
        }
        let id = VehicleId::new(&cfg.vehicle_id).map_err(|e| anyhow!("--vehicle-id: {e}"))?;
        let step_config = cfg.step_config();
        let watchdog_s = cfg.watchdog_ms / 1000.0;
        let start_world = cfg.world()?;
        let Built {
            sim,
            params: params_reply,
            limits,
            world,
        } = build_sim(start_world.clone(), step_config, watchdog_s)?;
        let label = cfg.scenario_label();
        let period_ns = (1e9 / cfg.rate_hz).round() as u64;
        let end_tick = cfg.duration_s.map(|d| (d * cfg.rate_hz).round() as u64);
        // The files are created before anything starts, so that a path that cannot be written
        // is an error at once.
        let recorder = if cfg.record.any() {
            // A daemon may record for days: no footer, whose manifest would grow in memory all
            // the while (measured: about 130 kB a second at 1 kHz).
            let record = RecordConfig {
                no_rrd_footer: true,
                ..cfg.record.clone()
            };
            let header = sim.source().map(|w| {
                crate::record::tape::header("serve", (**w).clone(), step_config, watchdog_s)
            });
            Some(Recorder::create(
                &record,
                &world,
                &format!("secv {} {label}", cfg.vehicle_id),
                header.as_ref(),
            )?)
        } else {
            None
        };
        let (extra_tx, extra_rx) = mpsc::sync_channel::<Extra>(front::RECORDER_QUEUE);
        let extra_tx = recorder.is_some().then_some(extra_tx);

        let queues = Queues::new(cfg.record.any_states(), cfg.record.tape.is_some());
        let shared = Arc::new(Shared::new(period_ns));
        // Every Zenoh declaration comes before the first thread, so that a refusal leaves
        // nothing running.
        let (mut zenoh_config, access) =
            front::server_config(&cfg.listen, cfg.zenoh_config.as_deref(), cfg.insecure)?;
        front::add_connect(&mut zenoh_config, &cfg.connect)?;
        let session = zenoh::open(zenoh_config).wait().map_err(zerr)?;
        let (events_tx, events_rx) = mpsc::sync_channel::<EventKind>(front::EVENT_QUEUE);
        let front = Arc::new(Front {
            id: id.clone(),
            queues: queues.clone(),
            shared: shared.clone(),
            registry: Registry::new(),
            limits: Mutex::new(limits),
            events: events_tx.clone(),
            tick_thread: Mutex::new(None),
        });
        let (srv_tx, srv_rx) = mpsc::sync_channel(front::SERVICE_QUEUE);
        let queryables = front::declare_services(&session, &id, &srv_tx, &shared)?;
        let (subscribers, alive_sub) = front::declare_inputs(&session, &front)?;
        let token = session
            .liveliness()
            .declare_token(id.alive_server())
            .wait()
            .map_err(zerr)?;

        // From here on a failure must end the threads already started: `finished` does.
        let threads = (|| -> anyhow::Result<Daemon> {
            // Publisher first: the tick wakes it.
            let publisher = {
                let (s, q, sh, vid) = (session.clone(), queues.clone(), shared.clone(), id.clone());
                spawn("pub", &stopper, move || {
                    front::publisher_loop(&s, &vid, &q, &sh)
                })?
            };
            let recorder = match recorder {
                Some(r) => {
                    let (q, sh, ev) = (queues.clone(), shared.clone(), events_tx.clone());
                    Some(spawn("rec", &stopper, move || {
                        recorder_thread(r, &q, &sh, &ev, &extra_rx)
                    })?)
                }
                None => None,
            };

            // The tick thread: real-time setup, then the loop.
            let (rt_tx, rt_rx) = mpsc::sync_channel::<Result<RtStatus, String>>(1);
            let tick = {
                let (q, sh) = (queues.clone(), shared.clone());
                let wake = Some(publisher.thread().clone());
                let (rt_mode, clock, spin_ns) = (cfg.rt, cfg.clock, cfg.spin_us * 1000);
                let silence_ns = (cfg.lockstep_silence_ms * 1e6) as u64;
                spawn("tick", &stopper, move || {
                    let status = match rt_mode {
                        RtMode::Off => Ok(RtStatus::Normal),
                        RtMode::On => rt::make_realtime(),
                        RtMode::Auto => Ok(rt::make_realtime().unwrap_or_else(|why| {
                            tracing::warn!(
                                "real-time scheduling refused ({why}); running with ordinary scheduling"
                            );
                            RtStatus::Normal
                        })),
                    };
                    let failed = status.is_err();
                    let _ = rt_tx.send(status);
                    if failed {
                        sh.finished.store(true, Ordering::SeqCst);
                        return;
                    }
                    let mut core = TickCore::new(sim, q, sh, wake);
                    core.set_end_tick(end_tick);
                    core.set_lockstep_silence_ns(silence_ns);
                    core.publish();
                    match clock {
                        ClockMode::Realtime => core.run_realtime(period_ns, spin_ns),
                        ClockMode::Lockstep => core.run_lockstep(200_000_000),
                    }
                })?
            };
            *front.tick_thread.lock().unwrap_or_else(|p| p.into_inner()) =
                Some(tick.thread().clone());
            let rt_status = match rt_rx.recv() {
                Ok(Ok(s)) => s,
                Ok(Err(why)) => {
                    let _ = tick.join();
                    shared.finished.store(true, Ordering::SeqCst);
                    let _ = publisher.join();
                    return Err(anyhow!("--rt on: real-time scheduling refused: {why}"));
                }
                Err(_) => return Err(anyhow!("the tick thread did not start")),
            };
            front::raise(
                &events_tx,
                &shared,
                EventKind::ScenarioStart {
                    scenario: label.clone(),
                },
            );
            tracing::info!(
                vehicle = %id, listen = %cfg.listen, clock = ?cfg.clock, rt = ?rt_status,
                rate_hz = cfg.rate_hz, scenario = %label, "serving"
            );
            match access {
                front::Access::Authenticated(_) => tracing::info!("access: {access}"),
                _ => tracing::warn!("access: {access}"),
            }

            let diag = {
                let (s, i, q, sh) = (session.clone(), id.clone(), queues.clone(), shared.clone());
                let to_rec = extra_tx.clone();
                spawn("diag", &stopper, move || {
                    front::diag_loop(
                        &s,
                        &i,
                        &q,
                        &sh,
                        &events_rx,
                        to_rec.as_ref(),
                        rt_status,
                        period_ns,
                    )
                })?
            };
            let services = {
                let f = front.clone();
                let svc = Services {
                    id: id.clone(),
                    rate_hz: cfg.rate_hz,
                    clock: cfg.clock,
                    world: Mutex::new(start_world),
                    root: cfg.scenario_root(),
                    build: Box::new(move |w: TapeWorld| build_sim(w, step_config, watchdog_s)),
                    params: Mutex::new(params_reply),
                    recorder: extra_tx,
                };
                spawn("srv", &stopper, move || {
                    front::service_loop(&f, &svc, &srv_rx)
                })?
            };
            Ok(Daemon {
                tick,
                publisher,
                recorder,
                diag,
                services,
                exits,
                stopper: stopper.clone(),
                shared: shared.clone(),
                session: session.clone(),
                token,
                subscribers,
                alive_sub,
                queryables,
                rt_status,
            })
        })();
        if threads.is_err() {
            shared.stop.store(true, Ordering::SeqCst);
            shared.finished.store(true, Ordering::SeqCst);
        }
        threads
    }

    /// The supervisor: waits until the tick ends, turning a stop request into the tick's stop
    /// and any other thread's end before the tick's (a failure or a panic) into a stop too;
    /// then joins every thread, closes the session, and returns the first failure or the
    /// run's summary.
    pub fn wait(self) -> anyhow::Result<Summary> {
        let shared = &self.shared;
        let mut stopping = false;
        loop {
            let why = match self.exits.recv() {
                Ok(Exit::Ended("tick")) | Err(_) => break,
                Ok(Exit::Stop(why)) => {
                    tracing::info!("{why}: shutting down");
                    why
                }
                Ok(Exit::Ended(name)) => {
                    tracing::error!("the {name} thread ended before the tick; shutting down");
                    "a thread ended"
                }
            };
            if !stopping {
                tracing::debug!(why, "stopping the tick");
                stopping = true;
                shared.stop.store(true, Ordering::SeqCst);
                // A tick waiting in lockstep sleeps until woken.
                self.tick.thread().unpark();
            }
        }
        // A tick that panicked never said it finished: say it for it, so the others end.
        let tick_result = self.tick.join();
        shared.finished.store(true, Ordering::SeqCst);
        let joined = |name: &str, r: std::thread::Result<anyhow::Result<()>>| match r {
            Ok(r) => r.map_err(|e| e.context(format!("the {name} thread failed"))),
            Err(_) => Err(anyhow!("the {name} thread panicked")),
        };
        let mut results = vec![
            tick_result.map_err(|_| anyhow!("the tick thread panicked")),
            joined("publisher", self.publisher.join()),
        ];
        if let Some(r) = self.recorder {
            results.push(joined("recorder", r.join()));
        }
        results.push(joined("diag", self.diag.join()));
        results.push(
            self.services
                .join()
                .map_err(|_| anyhow!("the service thread panicked")),
        );
        let p = shared.lateness.percentiles();
        tracing::info!(
            ticks = shared.tick.load(Ordering::Relaxed),
            lateness_p50_us = p.p50_ns as f64 / 1e3,
            lateness_p99_us = p.p99_ns as f64 / 1e3,
            lateness_max_us = p.max_ns as f64 / 1e3,
            overruns = shared.overruns.load(Ordering::Relaxed),
            state_dropped = shared.state_dropped.load(Ordering::Relaxed),
            sensor_dropped = shared.sensor_dropped.load(Ordering::Relaxed),
            record_dropped = shared.record_dropped.load(Ordering::Relaxed),
            "stopped"
        );
        drop(self.subscribers);
        drop(self.alive_sub);
        drop(self.queryables);
        self.token.undeclare().wait().map_err(zerr)?;
        self.session.close().wait().map_err(zerr)?;
        // The first failure, after everything has been joined and closed.
        results.into_iter().collect::<anyhow::Result<Vec<()>>>()?;
        Ok(Summary {
            ticks: shared.tick.load(Ordering::Relaxed),
            lateness: p,
            overruns: shared.overruns.load(Ordering::Relaxed),
            skipped: shared.skipped.load(Ordering::Relaxed),
            roundtrip: shared.roundtrip.percentiles(),
            state_dropped: shared.state_dropped.load(Ordering::Relaxed),
            sensor_dropped: shared.sensor_dropped.load(Ordering::Relaxed),
            record_dropped: shared.record_dropped.load(Ordering::Relaxed),
            realtime: self.rt_status == RtStatus::Fifo,
        })
    }
}

/// The recorder thread: records until the tick has finished, then finishes the files whatever
/// happened; a failure raises the flag and the event, and the ring's states are then counted
/// as dropped until the tick stops.
fn recorder_thread(
    mut r: Recorder,
    q: &Queues,
    sh: &Shared,
    ev: &front::EventSender,
    extra_rx: &mpsc::Receiver<Extra>,
) -> anyhow::Result<()> {
    let looped = record_loop(&mut r, q, sh, extra_rx);
    if let Err(e) = &looped {
        fail_recording(sh, ev, e);
    }
    // Whatever the loop's outcome, what was recorded is finished properly.
    let finished = r.finish();
    if let (Ok(()), Err(e)) = (&looped, &finished) {
        fail_recording(sh, ev, e);
    }
    let result = looped.and(finished);
    if result.is_err() {
        drain_dropped(q, sh);
    }
    result
}

pub(crate) fn vehicle_name(text: &str) -> String {
    text.lines()
        .find_map(|l| {
            l.trim()
                .strip_prefix("name")
                .and_then(|r| r.trim().strip_prefix('='))
        })
        .map(|n| n.trim().trim_matches('"').to_string())
        .unwrap_or_default()
}

/// Marks the recording failed: a flag in `diag`, an event, a line in the log.
fn fail_recording(shared: &Shared, events: &front::EventSender, e: &anyhow::Error) {
    shared.recorder_failed.store(true, Ordering::Relaxed);
    tracing::error!("recording failed: {e:#}");
    front::raise(
        events,
        shared,
        EventKind::RecorderFailed {
            error: format!("{e:#}"),
        },
    );
}

/// Takes the record and tape rings' entries without recording them, counting each, until the
/// tick has finished.
fn drain_dropped(queues: &Queues, shared: &Shared) {
    let count = |n: bool| {
        if n {
            shared.record_dropped.fetch_add(1, Ordering::Relaxed);
        }
    };
    loop {
        let done = shared.finished.load(Ordering::SeqCst);
        if let Some(ring) = &queues.record {
            while ring.pop().is_some() {
                count(true);
            }
        }
        if let Some(tape) = &queues.tape {
            while tape.pop().is_some() {
                count(true);
            }
        }
        if done {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Records the states of the record ring, the tape ring's inputs and what comes over `extra`,
/// until the tick has finished and both rings are empty (the recorder flushes at least once a
/// second, so that a killed daemon loses at most the last second).
fn record_loop(
    rec: &mut Recorder,
    queues: &Queues,
    shared: &Shared,
    extra: &mpsc::Receiver<Extra>,
) -> anyhow::Result<()> {
    loop {
        let mut any = false;
        while let Ok(e) = extra.try_recv() {
            rec.extra(&e)?;
        }
        if let Some(tape) = &queues.tape {
            while let Some(e) = tape.pop() {
                any = true;
                rec.tape(&tape_record(e)?)?;
            }
        }
        if let Some(ring) = &queues.record {
            while let Some(m) = ring.pop() {
                any = true;
                rec.push(&m)?;
            }
        }
        if !any {
            let empty = queues.record.as_ref().is_none_or(|r| r.is_empty())
                && queues.tape.as_ref().is_none_or(|t| t.is_empty());
            if shared.finished.load(Ordering::SeqCst) && empty {
                // Events of the last moments (the diag thread may still be sending them).
                std::thread::sleep(Duration::from_millis(20));
                while let Ok(e) = extra.try_recv() {
                    rec.extra(&e)?;
                }
                return Ok(());
            }
            rec.flush_if_due()?;
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// The tape's record of an input the tick handed over.
pub(crate) fn tape_record(e: tick::TapeEvent) -> anyhow::Result<TapeRecord> {
    use crate::record::tape::{to_tape, watchdog_record};
    use tick::TapeEvent as E;
    Ok(match e {
        E::Command { tick, slot, cmd } => TapeRecord::Command {
            tick,
            slot,
            cmd: to_tape(&cmd),
        },
        E::Join {
            tick,
            slot,
            lockstep,
            name,
        } => TapeRecord::Join {
            tick,
            slot,
            name: name.as_str().to_string(),
            lockstep,
        },
        E::Leave { tick, slot } => TapeRecord::Leave { tick, slot },
        E::Step { tick, ticks } => TapeRecord::Step { tick, ticks },
        E::World { tick, world } => TapeRecord::World {
            tick,
            world: world
                .map(|w| (*w).clone())
                .ok_or_else(|| anyhow!("a simulation swapped in without its source"))?,
        },
        E::Watchdog { tick, change } => watchdog_record(tick, change),
        E::Progress { tick } => TapeRecord::Progress { tick },
        E::Body { tick, body } => TapeRecord::Body {
            tick,
            body: body.map(Into::into),
        },
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::panic)]
mod tests {
    use super::*;

    #[test]
    fn a_thread_that_panics_still_tells_the_supervisor() {
        let (stopper, exits) = supervision();
        let handle = spawn("probe", &stopper, || panic!("the probe panics")).unwrap();
        assert!(matches!(exits.recv(), Ok(Exit::Ended("probe"))));
        assert!(handle.join().is_err(), "the panic reaches the join");
    }

    #[test]
    fn a_stop_asked_many_times_sends_once_and_never_fills_the_channel() {
        let (stopper, exits) = supervision();
        for _ in 0..10 * EXIT_QUEUE {
            stopper.clone().stop("again");
        }
        assert!(matches!(exits.try_recv(), Ok(Exit::Stop("again"))));
        assert!(exits.try_recv().is_err(), "only the first stop is sent");
        // Every thread can still say it ended.
        let ended: Vec<_> = (0..8)
            .map(|_| spawn("probe", &stopper, || ()).unwrap())
            .collect();
        for h in ended {
            h.join().unwrap();
        }
        assert_eq!(exits.try_iter().count(), 8);
    }
}
