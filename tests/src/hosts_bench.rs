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
        anyhow::ensure!(same < 150, "the world stands at tick {seen}");
        v.send_driver(
            SpeedCmd::TargetMps(1.0),
            0.0,
            WireSteeringMode::FrontTwoAxle,
            Some(s.tick),
        )?;
    }
}

/// Every host's last `secv/fleet/host/<host>/diag` heard on `endpoint` within `seconds`.
pub fn diag(endpoint: &str, seconds: u64) -> anyhow::Result<serde_json::Value> {
    let mut c = zenoh::Config::default();
    let json = |e: zenoh::Error| anyhow::anyhow!("{e}");
    c.insert_json5("scouting/multicast/enabled", "false")
        .map_err(json)?;
    c.insert_json5("connect/endpoints", &serde_json::to_string(&[endpoint])?)
        .map_err(json)?;
    let s = zenoh::open(c).wait().map_err(json)?;
    let sub = s
        .declare_subscriber(HostName::all_states().replace("/states", "/diag"))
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
