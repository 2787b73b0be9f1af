//! End-to-end tests of secv live in `tests/`; this library holds what they share.
#![deny(missing_docs)]

use std::path::PathBuf;

pub mod attack;
pub mod fleet_bench;
pub mod hosts_bench;

/// What the benchmark programs share: their argument reader and the machine's description.
pub mod bench {
    /// The value after `name` in `args`, parsed, or `default`.
    pub fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    }

    /// The comma-separated counts after `name` in `args` (as `1,10,100`; empty entries
    /// skipped), or `default`'s; an entry that is not a count is an error naming `name`.
    pub fn counts(args: &[String], name: &str, default: &str) -> anyhow::Result<Vec<usize>> {
        arg(args, name, default.to_string())
            .split(',')
            .filter(|v| !v.trim().is_empty())
            .map(|v| v.trim().parse())
            .collect::<Result<_, _>>()
            .map_err(|e| anyhow::anyhow!("{name}: a list of counts, as 1,10,100 ({e})"))
    }

    /// Lateness or round-trip percentiles as JSON, ns.
    pub fn percentiles(p: &secv_server::serve::clock::Percentiles) -> serde_json::Value {
        serde_json::json!({
            "count": p.count, "p50_ns": p.p50_ns, "p99_ns": p.p99_ns, "p999_ns": p.p999_ns,
            "max_ns": p.max_ns, "over_one_period": p.over,
        })
    }

    /// CPU model (name, family, model), core count and kernel, as JSON.
    pub fn machine() -> serde_json::Value {
        let cpu = secv_server::serve::rt::cpu_name();
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .unwrap_or_default()
            .trim()
            .to_string();
        let cores = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(0);
        serde_json::json!({ "cpu": cpu, "cores": cores, "kernel": kernel })
    }
}

/// The repository's `scenarios/` folder.
pub fn scenarios_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

/// A program of the project's Python environment (`.venv/`, made by ops/setup.sh).
pub fn venv_tool(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../.venv/bin")
        .join(name)
}

/// Every single-vehicle scenario file shipped in `scenarios/` (not the vehicle files, not the
/// fleets), sorted.
pub fn shipped_scenarios() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(scenarios_dir())
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml") && !is_fleet(p))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Whether a scenario file holds a fleet (`[[fleet]]` entries).
pub fn is_fleet(path: &std::path::Path) -> bool {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .any(|l| l.trim_start().starts_with("[[fleet]]"))
}

/// Every fleet scenario shipped in `scenarios/`, sorted.
pub fn shipped_fleets() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(scenarios_dir())
        .map(|d| {
            d.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "toml") && is_fleet(p))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// A daemon running in a thread of the test, on a loopback port of its own, with multicast
/// scouting off. Stopped (and joined) on drop.
pub struct Daemon {
    stopper: Option<secv_server::serve::Stopper>,
    /// The supervisor's thread, or why the daemon did not start.
    thread: Option<
        Result<std::thread::JoinHandle<anyhow::Result<secv_server::serve::Summary>>, String>,
    >,
    /// The endpoint it listens on.
    pub endpoint: String,
}

impl Daemon {
    /// Starts `secv-server serve` on `port` with `cfg` adjusted to listen there (its `rt` is
    /// kept: `ServeConfig::defaults` has `auto`, which falls back with a warning).
    pub fn start(cfg: secv_server::serve::ServeConfig, port: u16) -> Daemon {
        Daemon::start_on(cfg, &format!("tcp/127.0.0.1:{port}"))
    }

    /// Starts `secv-server serve` listening on `endpoint` (a loopback one: `tls/127.0.0.1:P`).
    /// A daemon that fails to start says why from [`Daemon::stop`].
    pub fn start_on(mut cfg: secv_server::serve::ServeConfig, endpoint: &str) -> Daemon {
        let endpoint = endpoint.to_string();
        cfg.listen = endpoint.clone();
        let (stopper, thread) = match secv_server::serve::Daemon::start(&cfg) {
            Ok(d) => (
                Some(d.stopper()),
                Some(Ok(std::thread::spawn(move || d.wait()))),
            ),
            Err(e) => (None, Some(Err(format!("{e:#}")))),
        };
        Daemon {
            stopper,
            thread,
            endpoint,
        }
    }

    /// Stops the daemon and returns how it ended.
    pub fn stop(mut self) -> Result<Option<secv_server::serve::Summary>, String> {
        self.finish()
    }

    fn finish(&mut self) -> Result<Option<secv_server::serve::Summary>, String> {
        if let Some(s) = &self.stopper {
            s.stop("the test stopped it");
        }
        match self.thread.take() {
            Some(Ok(t)) => t
                .join()
                .map_err(|_| "daemon thread panicked".to_string())?
                .map(Some)
                .map_err(|e| format!("{e:#}")),
            Some(Err(e)) => Err(e),
            None => Ok(None),
        }
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}

/// A client configuration for a daemon's endpoint.
pub fn client(name: &str, endpoint: &str, lockstep: bool) -> secv_client::Config {
    let mut c = secv_client::Config::new(name);
    c.connect = endpoint.to_string();
    c.lockstep = lockstep;
    c.state_buffer = 200_000;
    c
}

/// A driver command at 0.5 m/s with the front two axles steered to `steer_rad` (of the
/// steering wheel): what the access-control tests send, their steering telling whose command
/// acted.
pub fn steer_at(v: &secv_client::Vehicle, steer_rad: f64) -> secv_client::Result<()> {
    v.send_driver(
        secv_schemas::wire::SpeedCmd::TargetMps(0.5),
        steer_rad,
        secv_schemas::wire::WireSteeringMode::FrontTwoAxle,
        None,
    )
}

/// The controller named by the first `LockstepLeft` event on `events` (a subscriber to a
/// vehicle's `event` key) within 5 s, skipping the other events.
pub fn lockstep_left(
    events: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
) -> Option<String> {
    use secv_schemas::wire::{self, EventKind, EventMsg};
    (0..50).find_map(|_| {
        let s = events
            .recv_timeout(std::time::Duration::from_millis(100))
            .ok()
            .flatten()?;
        match wire::decode::<EventMsg>(&s.payload().to_bytes()).ok()?.kind {
            EventKind::LockstepLeft { name } => Some(name),
            _ => None,
        }
    })
}

/// Serialises the tests that measure real time, so that two of them do not share the CPU.
pub static REALTIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A subscription to a daemon's `diag`.
pub type DiagSubscriber =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// The first `diag` message for which `done` holds, or the last one received when none does
/// within `within` (a guard against a hang, not a timing window); `None` when none came at all.
pub fn diag_until(
    sub: &DiagSubscriber,
    done: impl Fn(&secv_schemas::wire::DiagMsg) -> bool,
    within: std::time::Duration,
) -> Option<secv_schemas::wire::DiagMsg> {
    let deadline = std::time::Instant::now() + within;
    let mut last = None;
    while std::time::Instant::now() < deadline {
        if let Ok(Some(s)) = sub.recv_timeout(std::time::Duration::from_millis(200))
            && let Ok(m) = secv_schemas::wire::decode(&s.payload().to_bytes())
        {
            let ok = done(&m);
            last = Some(m);
            if ok {
                break;
            }
        }
    }
    last
}
