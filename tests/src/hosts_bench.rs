//! What `ops/hosts.sh` runs in the namespaces beside the daemons (`secv-bench hosts-drive`,
//! `secv-bench hosts-diag`), each printing one JSON object.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use secv_client::Vehicle;
use secv_schemas::keys::HostName;
use secv_schemas::wire::{self, HostDiagMsg, SpeedCmd, WireSteeringMode};
use zenoh::Wait;

/// A lockstep controller of `vehicle` on `endpoint` (named `lockstep-<vehicle>`, with the Zenoh
/// configuration file `config` if given): it answers
/// every state up to tick `until` with 1 m/s straight on, and says how fast the world went.
pub fn drive(
    endpoint: &str,
    config: Option<&str>,
    vehicle: &str,
    until: u64,
) -> anyhow::Result<serde_json::Value> {
    let mut c = secv_client::Config::new(&format!("lockstep-{vehicle}"));
    c.connect = endpoint.to_string();
    c.zenoh_config = config.map(std::path::PathBuf::from);
    c.lockstep = true;
    c.state_buffer = 200_000;
    let v = Vehicle::connect(&c, vehicle)?;
    v.wait_for_server(Duration::from_secs(60))?;
    let mut started: Option<(Instant, u64)> = None;
    let (mut seen, mut same) = (u64::MAX, 0u32);
    loop {
        let s = v.recv_state(Duration::from_secs(30))?;
        let (t0, k0) = *started.get_or_insert((Instant::now(), s.tick));
        if s.tick >= until {
            let secs = t0.elapsed().as_secs_f64();
            return Ok(serde_json::json!({
                "vehicle": vehicle,
                "ticks": s.tick - k0,
                "seconds": secs,
                "ticks_per_s": (s.tick - k0) as f64 / secs.max(1e-9),
            }));
        }
        same = if s.tick == seen { same + 1 } else { 0 };
        seen = s.tick;
        anyhow::ensure!(same < 100, "the world stands at tick {seen}");
        v.send_driver(
            SpeedCmd::TargetMps(1.0),
            0.0,
            WireSteeringMode::FrontTwoAxle,
            Some(s.tick),
        )?;
    }
}

/// Every host's last `secv/fleet/host/<host>/diag` heard on `endpoint` within `seconds` (with
/// the Zenoh configuration file `config` if given: behind a router, a client's).
pub fn diag(
    endpoint: &str,
    config: Option<&str>,
    seconds: u64,
) -> anyhow::Result<serde_json::Value> {
    let mut c = secv_client::Config::new("hosts-diag");
    c.connect = endpoint.to_string();
    c.zenoh_config = config.map(std::path::PathBuf::from);
    let json = |e: zenoh::Error| anyhow::anyhow!("{e}");
    let s = zenoh::open(c.zenoh()?).wait().map_err(json)?;
    let sub = s
        .declare_subscriber(HostName::all_diag())
        .wait()
        .map_err(json)?;
    let mut last: BTreeMap<String, HostDiagMsg> = BTreeMap::new();
    let end = Instant::now() + Duration::from_secs(seconds);
    while let Some(left) = end.checked_duration_since(Instant::now()) {
        if let Ok(Some(sample)) = sub.recv_timeout(left)
            && let Ok(m) = wire::decode::<HostDiagMsg>(&sample.payload().to_bytes())
        {
            last.insert(m.host.clone(), m);
        }
    }
    let hosts: Vec<serde_json::Value> = last
        .values()
        .map(|m| {
            serde_json::json!({
                "host": m.host,
                "tick": m.tick,
                "lateness_us": { "p50": m.lateness_ns[0] as f64 / 1e3, "p99": m.lateness_ns[1] as f64 / 1e3, "max": m.lateness_ns[2] as f64 / 1e3 },
                "overruns": m.overruns,
                "remote_age_us": { "p50": m.remote_age_ns[0] as f64 / 1e3, "p99": m.remote_age_ns[1] as f64 / 1e3, "max": m.remote_age_ns[2] as f64 / 1e3 },
                "remote_age_ticks": { "p50": m.remote_age_ticks[0], "p99": m.remote_age_ticks[1], "max": m.remote_age_ticks[2] },
                "remote_rejected": m.remote_rejected,
                "lost": m.lost,
            })
        })
        .collect();
    Ok(serde_json::json!({ "hosts": hosts }))
}

/// `secv-bench hosts`: `ops/hosts.sh` (run from the repository's root; root and network
/// namespaces needed) in lockstep, the 16-vehicle convoy for `ticks` over four daemons and in
/// one, and in real time for `seconds` with the platoon controller of its 15 followers, states
/// between daemons at `link_hz`: ticks per second of both, their ratio, every daemon's last diag
/// (lateness, the others' states' age) and its overruns and collisions.
pub fn run_lab(ticks: u64, seconds: u64, link_hz: f64) -> anyhow::Result<serde_json::Value> {
    use anyhow::Context;
    let script = std::path::Path::new("ops/hosts.sh");
    anyhow::ensure!(
        script.exists(),
        "secv-bench hosts runs ops/hosts.sh: start it from the repository's root"
    );
    let out = std::env::temp_dir().join(format!("secv-bench-hosts-{}", std::process::id()));
    let sh = |args: &[&str], env: &[(&str, String)]| -> anyhow::Result<()> {
        let mut c = std::process::Command::new("bash");
        c.arg(script).args(args);
        for (k, v) in env {
            c.env(k, v);
        }
        let st = c
            .status()
            .with_context(|| format!("ops/hosts.sh {args:?}"))?;
        anyhow::ensure!(st.success(), "ops/hosts.sh {args:?} failed");
        Ok(())
    };
    let read = |p: std::path::PathBuf| -> anyhow::Result<serde_json::Value> {
        let text = std::fs::read_to_string(&p).with_context(|| p.display().to_string())?;
        Ok(serde_json::from_str(&text)?)
    };
    sh(&["up"], &[])?;
    let result = (|| -> anyhow::Result<serde_json::Value> {
        let lock = out.join("lockstep");
        sh(
            &["lockstep", &lock.display().to_string(), &ticks.to_string()],
            &[],
        )?;
        let rt = out.join("realtime");
        sh(
            &[
                "realtime",
                &rt.display().to_string(),
                &seconds.to_string(),
                "nocut",
            ],
            &[("SECV_LINK_HZ", link_hz.to_string())],
        )?;
        // Each daemon's last line: its ticks, overruns and collisions over the whole run.
        let mut stopped = serde_json::Map::new();
        for k in 1..=4 {
            let log = std::fs::read_to_string(rt.join(format!("daemon-h{k}.log")))?;
            let line = log
                .lines()
                .rev()
                .find(|l| l.contains("fleet stopped"))
                .unwrap_or("");
            let field = |name: &str| -> Option<u64> {
                let at = line.find(&format!(" {name}="))? + name.len() + 2;
                line[at..].split(' ').next()?.parse().ok()
            };
            stopped.insert(
                format!("h{k}"),
                serde_json::json!({
                    "ticks": field("ticks"),
                    "overruns": field("overruns"),
                    "collisions": field("collisions"),
                }),
            );
        }
        let (split, one) = (
            read(lock.join("drive-split.json"))?,
            read(lock.join("drive-one.json"))?,
        );
        let rate = |v: &serde_json::Value| v["ticks_per_s"].as_f64().unwrap_or(0.0);
        Ok(serde_json::json!({
            "lockstep": {
                "ticks": ticks,
                "four_daemons_ticks_per_s": rate(&split),
                "one_daemon_ticks_per_s": rate(&one),
                "four_over_one": rate(&split) / rate(&one).max(1e-9),
            },
            "realtime": {
                "seconds": seconds,
                "link_hz": link_hz,
                "controllers": "the 15 followers' platoon (client-sdk/examples/platoon.rs) in host 1",
                "diag": read(rt.join("diag.json"))?,
                "daemons": stopped,
            },
        }))
    })();
    sh(&["down"], &[])?;
    // The runs' CSVs are most of a gigabyte; what the bench reports is in `result`.
    let _ = std::fs::remove_dir_all(&out);
    result
}

/// `secv-bench hosts-acl`: who acts on `vehicle` through a router under access control
/// (`ops/hosts.sh acl`). `configs` holds a Zenoh client configuration per login (`<login>.json5`)
/// and `stranger.json5`, a session that does not log in. An observer watches the vehicle's
/// states; first the stranger, the login `intruder` under its own controller name and the same
/// login under `granted`'s name each send driver commands with a steering of their own, one per
/// state seen; after 100 more states the controller `granted` sends its commands until a state
/// shows them. Fails if a state ever carries an intruder's steering, or the granted controller
/// never acts within 5000 states. (Commands that took the same two routers' links first would
/// have acted before the granted one's.)
pub fn acl(
    endpoint: &str,
    configs: &std::path::Path,
    vehicle: &str,
    granted: &str,
    intruder: &str,
) -> anyhow::Result<serde_json::Value> {
    let join = |config: &str, name: &str| -> anyhow::Result<Vehicle> {
        let mut c = secv_client::Config::new(name);
        c.connect = endpoint.to_string();
        c.zenoh_config = Some(configs.join(format!("{config}.json5")));
        Ok(Vehicle::connect(&c, vehicle)?)
    };
    let observer = join("observer", "observer")?;
    observer.wait_for_server(Duration::from_secs(60))?;
    let first = observer.recv_state(Duration::from_secs(30))?;
    eprintln!(
        "hosts-acl: the observer sees {vehicle} at tick {}",
        first.tick
    );
    let bad = [
        ("stranger", "stranger", 0.10),
        (intruder, intruder, 0.40),
        (intruder, granted, 0.30),
    ];
    // A client's session opens only once its router took it: the stranger's is refused at the
    // handshake (it stays in the list, as None, to say so).
    let mut refused = Vec::new();
    let mut intruders = Vec::new();
    for (config, name, _) in &bad {
        match join(config, name) {
            Ok(v) => intruders.push(Some(v)),
            Err(e) if *config == "stranger" => {
                refused.push(format!("{name}: {e}"));
                intruders.push(None);
            }
            Err(e) => return Err(e),
        }
    }
    let drive = crate::steer_at;
    let mut seen = 0u64;
    let mut taken: Vec<String> = Vec::new();
    let mut watch = |s: &wire::StateMsg, taken: &mut Vec<String>| {
        seen += 1;
        for (config, name, steer) in &bad {
            if (s.steering_wheel_rad - steer).abs() < 1e-9 {
                taken.push(format!(
                    "tick {}: the steering {steer} of {name} (logged in as {config})",
                    s.tick
                ));
            }
        }
    };
    eprintln!("hosts-acl: refused at the handshake: {refused:?}");
    for _ in 0..30 {
        for (v, (_, _, steer)) in intruders.iter().zip(&bad) {
            if let Some(v) = v {
                drive(v, *steer)?;
            }
        }
        let s = observer.recv_state(Duration::from_secs(30))?;
        watch(&s, &mut taken);
    }
    for _ in 0..100 {
        let s = observer.recv_state(Duration::from_secs(30))?;
        watch(&s, &mut taken);
    }
    eprintln!("hosts-acl: 130 states watched since the intruders began; now {granted}");
    let ours = join(granted, granted)?;
    let mut acted = None;
    for _ in 0..5000 {
        drive(&ours, 0.25)?;
        let s = observer.recv_state(Duration::from_secs(30))?;
        watch(&s, &mut taken);
        if s.watchdog == wire::Watchdog::Fed && (s.steering_wheel_rad - 0.25).abs() < 1e-9 {
            acted = Some(s.tick);
            break;
        }
    }
    anyhow::ensure!(
        taken.is_empty(),
        "commands without their grant acted on {vehicle} in {} states, first: {}",
        taken.len(),
        taken[..taken.len().min(3)].join("; ")
    );
    let acted =
        acted.ok_or_else(|| anyhow::anyhow!("{granted}'s commands never acted on {vehicle}"))?;
    Ok(serde_json::json!({
        "vehicle": vehicle,
        "first_state_tick": first.tick,
        "states_seen": seen,
        "denied": bad.iter().map(|(c, n, _)| format!("{n} (logged in as {c})")).collect::<Vec<_>>(),
        "refused_at_handshake": refused,
        "granted": granted,
        "granted_acted_at_tick": acted,
    }))
}
