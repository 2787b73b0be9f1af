//! The attack and soak harness (`secv-attack`, and a CI-sized slice of it in
//! `tests/tests/attack.rs`): what a hostile or unlucky peer can do to the daemon, at scale.
//!
//! 1. **Decoders and checkers**: valid command and request encodings, mutated (bits flipped,
//!    bytes replaced, cut short, lengthened, spliced) and random bytes, through every decoder and
//!    checker the daemon runs on peer data (`serve::check::{driver, wheels}`, the request
//!    decoders, `serve::confine::{scenario_file, world_under}`); a panic is caught and counted as a crash.
//! 2. **The wire**: mutated commands on `cmd/intruder/{driver,wheels}` and mutated requests on
//!    every `srv/*` key, from a session that holds no token, at a daemon over loopback: every
//!    command must be counted as rejected in `diag`, and the daemon must still answer.
//! 3. **Token churn**: liveliness tokens joining and leaving under fresh names; afterwards no slot
//!    may be left taken (an SDK controller still joins and drives).
//! 4. **Soak**: the daemon in lockstep with recording on (CSV to `/dev/null`), stepped through
//!    simulated hours by `srv/step` while controllers join, command and leave: resident memory
//!    sampled along the way (its slope, kB per simulated hour), lateness and every counter.
//!
//! Every part returns figures as JSON. A harness that cannot set itself up (no daemon, no
//! session) has nothing to measure, so it panics there.
#![allow(clippy::panic)]

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use secv_client::Vehicle;
use secv_schemas::SCHEMA_VERSION;
use secv_schemas::keys::{Service, VehicleId};
use secv_schemas::vehicle::WHEELS;
use secv_schemas::wire::{
    self, ClockMode, Combine, DriverCmd, RejectReason, ScenarioRequest, SpeedCmd, StepRequest,
    Watchdog, WheelCmd, WheelDrive, WheelsCmd, WireSteeringMode,
};
use secv_server::serve::ServeConfig;
use secv_server::serve::check::{self, Limits};
use secv_server::serve::rt::RtMode;
use serde_json::json;
use zenoh::Wait;

use crate::{Daemon, DiagSubscriber, client, diag_until, scenarios_dir};

/// A small deterministic generator (xorshift64*).
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    pub fn bits(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// A number below `n`.
    pub fn below(&mut self, n: usize) -> usize {
        (self.bits() % n.max(1) as u64) as usize
    }

    /// A value that is sometimes extreme: finite, huge, NaN or infinite.
    fn f64(&mut self) -> f64 {
        match self.below(8) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => -1e300,
            3 => f64::from_bits(self.bits()),
            _ => (self.below(2000) as f64 - 1000.0) * 0.01,
        }
    }
}

/// A valid-looking driver command of random values.
fn driver_cmd(r: &mut Rng, session: u64) -> Vec<u8> {
    wire::encode(&DriverCmd {
        schema: SCHEMA_VERSION,
        session,
        seq: r.bits(),
        answers_tick: (r.below(2) == 0).then(|| r.bits()),
        period_ticks: r.below(1000) as u32,
        speed: if r.below(2) == 0 {
            SpeedCmd::TargetMps(r.f64())
        } else {
            SpeedCmd::Throttle(r.f64())
        },
        steering_wheel_rad: r.f64(),
        mode: WireSteeringMode::FrontTwoAxle,
    })
}

/// A valid-looking wheels command of random values.
fn wheels_cmd(r: &mut Rng, session: u64) -> Vec<u8> {
    let mut w = [WheelCmd {
        drive: WheelDrive::None,
        steer_rad: None,
    }; WHEELS];
    for c in &mut w {
        let combine = if r.below(2) == 0 {
            Combine::Add
        } else {
            Combine::Override
        };
        c.drive = match r.below(3) {
            0 => WheelDrive::None,
            1 => WheelDrive::CurrentA(r.f64(), combine),
            _ => WheelDrive::TorqueNm(r.f64(), combine),
        };
        c.steer_rad = (r.below(2) == 0).then(|| r.f64());
    }
    wire::encode(&WheelsCmd {
        schema: SCHEMA_VERSION,
        session,
        seq: r.bits(),
        answers_tick: (r.below(2) == 0).then(|| r.bits()),
        period_ticks: r.below(1000) as u32,
        wheels: w,
    })
}

/// `bytes` mutated one of five ways, or replaced by random bytes.
fn mutate(r: &mut Rng, mut bytes: Vec<u8>) -> Vec<u8> {
    match r.below(6) {
        0 if !bytes.is_empty() => {
            let i = r.below(bytes.len());
            bytes[i] ^= 1 << r.below(8);
        }
        1 if !bytes.is_empty() => {
            let i = r.below(bytes.len());
            bytes[i] = r.bits() as u8;
        }
        2 => bytes.truncate(r.below(bytes.len() + 1)),
        3 => bytes.extend((0..r.below(64)).map(|_| r.bits() as u8)),
        4 if bytes.len() > 2 => {
            let (a, b) = (r.below(bytes.len()), r.below(bytes.len()));
            bytes.swap(a, b);
        }
        _ => {
            let n = r.below(300);
            bytes = (0..n).map(|_| r.bits() as u8).collect();
        }
    }
    bytes
}

/// The limits of the shipped vehicle.
fn limits() -> Limits {
    let s = secv_schemas::scenario::ScenarioFile::load(&scenarios_dir().join("straight-2kmh.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    let p = secv_server::sim::params_of(&s.load_vehicle().unwrap_or_else(|e| panic!("{e}")))
        .unwrap_or_else(|e| panic!("{e}"));
    Limits::of(&p)
}

/// Part 1: `inputs` mutated inputs through every decoder and checker.
pub fn decoders(inputs: u64, seed: u64) -> serde_json::Value {
    let lim = limits();
    let root = scenarios_dir();
    let mut r = Rng(seed | 1);
    let (mut crashes, mut accepted) = (0u64, 0u64);
    let mut rejected = [0u64; RejectReason::ALL.len()];
    let started = Instant::now();
    for k in 0..inputs {
        let base = match k % 4 {
            0 => driver_cmd(&mut r, 1),
            1 => wheels_cmd(&mut r, 1),
            2 => wire::encode(&StepRequest {
                schema: SCHEMA_VERSION,
                ticks: r.bits() as u32,
            }),
            _ => wire::encode(&ScenarioRequest {
                schema: SCHEMA_VERSION,
                path: "dlc-1kmh".into(),
            }),
        };
        let bytes = if r.below(4) == 0 {
            base
        } else {
            mutate(&mut r, base)
        };
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let d = check::driver(&bytes, &lim);
            let w = check::wheels(&bytes, &lim);
            let _ = wire::decode::<StepRequest>(&bytes);
            if let Ok(req) = wire::decode::<ScenarioRequest>(&bytes) {
                let _ = secv_server::serve::confine::scenario_file(&req.path);
            }
            let name = String::from_utf8_lossy(&bytes).into_owned();
            if secv_server::serve::confine::scenario_file(&name).is_ok() {
                let _ = secv_server::serve::confine::world_under(&root, &name);
            }
            (d, w)
        }));
        match outcome {
            Err(_) => crashes += 1,
            Ok((d, w)) => {
                for c in [d, w] {
                    match c {
                        Ok(_) => accepted += 1,
                        Err(reason) => rejected[reason.index()] += 1,
                    }
                }
            }
        }
    }
    json!({
        "inputs": inputs,
        "crashes": crashes,
        "checker_accepted": accepted,
        "checker_rejected": rejected_json(&rejected),
        "seconds": started.elapsed().as_secs_f64(),
    })
}

fn rejected_json(r: &[u64]) -> serde_json::Value {
    RejectReason::ALL
        .iter()
        .zip(r)
        .map(|(reason, n)| (format!("{reason:?}"), json!(n)))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// A daemon for the network parts, in lockstep so that nothing depends on the clock.
fn daemon(port: u16, record: bool) -> Daemon {
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("straight-2kmh.toml"));
    cfg.clock = ClockMode::Lockstep;
    cfg.rt = RtMode::Off;
    cfg.duration_s = None;
    if record {
        cfg.record.csv = Some(PathBuf::from("/dev/null"));
    }
    Daemon::start(cfg, port)
}

/// A plain session on the daemon (no token, no credentials) and its subscription to `diag`.
fn raw_session(endpoint: &str, name: &str) -> (VehicleId, zenoh::Session, DiagSubscriber) {
    let id = VehicleId::new("secv").unwrap_or_else(|e| panic!("{e}"));
    let raw = zenoh::open(
        client(name, endpoint, false)
            .zenoh()
            .unwrap_or_else(|e| panic!("{e}")),
    )
    .wait()
    .unwrap_or_else(|e| panic!("{e}"));
    let diag = raw
        .declare_subscriber(id.diag())
        .wait()
        .unwrap_or_else(|e| panic!("{e}"));
    (id, raw, diag)
}

/// Parts 2 and 3: `messages` mutated commands and requests on the wire from a session without a
/// token, then `churn` token joins and leaves, at a daemon on `port`.
pub fn wire_and_churn(messages: u64, churn: u64, port: u16, seed: u64) -> serde_json::Value {
    let d = daemon(port, false);
    let (id, raw, diag) = raw_session(&d.endpoint, "raw");
    let publish = |key: String| {
        raw.declare_publisher(key)
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let (to_driver, to_wheels) = (
        publish(id.cmd_driver("intruder").unwrap_or_else(|e| panic!("{e}"))),
        publish(id.cmd_wheels("intruder").unwrap_or_else(|e| panic!("{e}"))),
    );
    let ops = Vehicle::connect(&client("ops", &d.endpoint, false), "secv")
        .unwrap_or_else(|e| panic!("{e}"));
    let _ = ops.wait_for_server(Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(300));
    let mut r = Rng(seed | 1);
    let started = Instant::now();
    let (mut commands, mut queries, mut answered) = (0u64, 0u64, 0u64);
    let services = [
        Service::Info,
        Service::Params,
        Service::Reset,
        Service::Scenario,
        Service::Step,
    ];
    for k in 0..messages {
        if k % 100 == 99 {
            // A mutated request on a service, now and then (each waits for its reply).
            let s = services[r.below(services.len())];
            let base = wire::encode(&StepRequest {
                schema: SCHEMA_VERSION,
                ticks: r.bits() as u32,
            });
            let payload = mutate(&mut r, base);
            if let Ok(replies) = raw
                .get(id.srv(s))
                .payload(payload)
                .timeout(Duration::from_secs(2))
                .wait()
                && replies
                    .recv_timeout(Duration::from_secs(3))
                    .ok()
                    .flatten()
                    .is_some()
            {
                answered += 1;
            }
            queries += 1;
            continue;
        }
        let driver = r.below(2) == 0;
        let session = r.bits();
        let base = if driver {
            driver_cmd(&mut r, session)
        } else {
            wheels_cmd(&mut r, session)
        };
        let bytes = if r.below(3) == 0 {
            base
        } else {
            mutate(&mut r, base)
        };
        let p = if driver { &to_driver } else { &to_wheels };
        let _ = p.put(bytes).wait();
        commands += 1;
    }
    let wire_s = started.elapsed().as_secs_f64();
    let counted = diag_until(
        &diag,
        |m| m.rejected.iter().sum::<u64>() >= commands,
        Duration::from_secs(10),
    );
    let rejected_total: u64 = counted.as_ref().map_or(0, |m| m.rejected.iter().sum());
    let info_ok = ops.info().is_ok();

    // Token churn.
    let started = Instant::now();
    for i in 0..churn {
        let key = id
            .alive_controller(&format!("churn-{}", i % 997), r.below(2) == 0, r.bits())
            .unwrap_or_else(|e| panic!("{e}"));
        if let Ok(t) = raw.liveliness().declare_token(key).wait() {
            let _ = t.undeclare().wait();
        }
    }
    let churn_s = started.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(500));
    // Afterwards a controller joins and drives: no slot was left behind.
    let ctl = Vehicle::connect(&client("after-churn", &d.endpoint, false), "secv")
        .unwrap_or_else(|e| panic!("{e}"));
    let _ = ctl.wait_for_server(Duration::from_secs(10));
    std::thread::sleep(Duration::from_millis(300));
    let _ = ctl.send_driver(
        SpeedCmd::TargetMps(0.5),
        0.0,
        WireSteeringMode::FrontTwoAxle,
        None,
    );
    std::thread::sleep(Duration::from_millis(200));
    let stepped = ops.step(10).is_ok();
    let fed = (0..50).any(|_| {
        ops.latest_state(Duration::from_millis(200))
            .is_ok_and(|s| s.watchdog == Watchdog::Fed)
    });
    drop(ctl);
    drop(ops);
    let end = d.stop();
    json!({
        "commands": commands,
        "rejected_counted": rejected_total,
        "rejected": counted.as_ref().map(|m| rejected_json(&m.rejected)),
        "queries": queries,
        "queries_answered": answered,
        "info_answers_after": info_ok,
        "wire_seconds": wire_s,
        "token_churn": churn,
        "churn_seconds": churn_s,
        "controller_drives_after_churn": fed && stepped,
        "daemon_ended": end.as_ref().map(|_| "ok").unwrap_or("error"),
        "daemon_error": end.err(),
    })
}

/// Resident memory of this process, kB.
pub fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0)
}

/// The soak's daemon, run as its own process by `exe daemon --port P` (`secv-attack`): the
/// configuration of [`daemon`] with recording on, stopped by SIGTERM.
pub fn daemon_process(port: u16) -> anyhow::Result<()> {
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("straight-2kmh.toml"));
    cfg.clock = ClockMode::Lockstep;
    cfg.rt = RtMode::Off;
    cfg.duration_s = None;
    cfg.record.csv = Some(PathBuf::from("/dev/null"));
    cfg.listen = format!("tcp/127.0.0.1:{port}");
    secv_server::serve::serve(&cfg).map(|_| ())
}

/// Resident memory of process `pid`, kB (0 when it cannot be read).
pub fn rss_kb_of(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0)
}

/// Least-squares slope of `(x, y)` samples over their second half (the first holds start-up
/// growth: allocator arenas, Zenoh's buffers).
fn second_half_slope(samples: &[(f64, u64)]) -> f64 {
    let half = &samples[samples.len() / 2..];
    let n = half.len() as f64;
    let (mx, my) = (
        half.iter().map(|s| s.0).sum::<f64>() / n,
        half.iter().map(|s| s.1 as f64).sum::<f64>() / n,
    );
    let sxy: f64 = half.iter().map(|s| (s.0 - mx) * (s.1 as f64 - my)).sum();
    let sxx: f64 = half.iter().map(|s| (s.0 - mx).powi(2)).sum();
    if sxx > 0.0 { sxy / sxx } else { 0.0 }
}

/// Part 4: `hours` of simulated time in lockstep with recording on, a controller joining,
/// commanding and leaving every `churn_every_s` simulated seconds, at a daemon on `port` in a
/// process of its own (`exe daemon`, see [`daemon_process`]), so that its resident memory is
/// its own: the harness's, where every joining session opens and closes, is reported beside
/// it (Zenoh keeps about 0.3 MB of each session opened and closed in a process: a bare
/// `zenoh::open`, subscribe, `close` cycle grows the same).
pub fn soak(exe: &std::path::Path, hours: f64, churn_every_s: f64, port: u16) -> serde_json::Value {
    let mut child = std::process::Command::new(exe)
        .args(["daemon", "--port", &port.to_string()])
        .spawn()
        .unwrap_or_else(|e| panic!("starting {}: {e}", exe.display()));
    let pid = child.id();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    // The operator keeps few states: it reads none (the soak watches memory, and a deep buffer
    // would be the largest thing in it).
    let mut c = client("ops", &endpoint, false);
    c.state_buffer = 100;
    let ops = Vehicle::connect(&c, "secv").unwrap_or_else(|e| panic!("{e}"));
    let _ = ops.wait_for_server(Duration::from_secs(10));
    // The session must live as long as its subscriber is read.
    let (_, _raw, diag) = raw_session(&endpoint, "soak-diag");
    let total_ticks = (hours * 3600.0 * 1000.0) as u64;
    // Steps of a second: each is answered once the tick has reached it, so the publisher's and
    // the recorder's rings (four seconds each) never fall behind by more than that.
    let chunk = 1000u32.min((churn_every_s * 1000.0) as u32).max(1);
    let started = Instant::now();
    // (simulated hours, the daemon's RSS, the harness's RSS), kB.
    let mut samples: Vec<(f64, u64, u64)> = Vec::new();
    let mut tick = 0u64;
    let mut joins = 0u64;
    let mut step_errors = 0u64;
    let mut next_churn = 0u64;
    let mut ctl: Option<Vehicle> = None;
    while tick < total_ticks {
        if tick >= next_churn {
            // The controller of the last period leaves; a new one joins and commands.
            if let Some(v) = ctl.take() {
                let _ = v.close();
            }
            let mut c = client(&format!("soak-{}", joins % 7), &endpoint, false);
            c.state_buffer = 100;
            if let Ok(v) = Vehicle::connect(&c, "secv") {
                let _ = v.send_wheels(
                    [WheelCmd {
                        drive: WheelDrive::CurrentA(0.2, Combine::Add),
                        steer_rad: None,
                    }; WHEELS],
                    None,
                );
                ctl = Some(v);
                joins += 1;
            }
            next_churn += (churn_every_s * 1000.0) as u64;
        }
        match ops.step(chunk) {
            Ok(t) => tick = t,
            Err(_) => {
                step_errors += 1;
                tick += u64::from(chunk);
            }
        }
        if samples
            .last()
            .is_none_or(|&(h, _, _)| tick as f64 / 3.6e6 - h >= hours / 50.0)
        {
            samples.push((tick as f64 / 3.6e6, rss_kb_of(pid), rss_kb()));
        }
    }
    drop(ctl);
    let last = diag_until(&diag, |m| m.tick >= tick, Duration::from_secs(10));
    let own: Vec<(f64, u64)> = samples.iter().map(|s| (s.0, s.2)).collect();
    let samples: Vec<(f64, u64)> = samples.iter().map(|s| (s.0, s.1)).collect();
    let slope = second_half_slope(&samples);
    let wall = started.elapsed().as_secs_f64();
    drop(ops);
    // SIGTERM, as systemd stops it; the exit status says whether it ended cleanly.
    let _ = std::process::Command::new("kill")
        .args(["-TERM", &pid.to_string()])
        .status();
    let end = match child.wait() {
        Ok(s) if s.success() => Ok(()),
        Ok(s) => Err(format!("the daemon exited with {s}")),
        Err(e) => Err(format!("waiting for the daemon: {e}")),
    };
    json!({
        "simulated_hours": tick as f64 / 3.6e6,
        "wall_seconds": wall,
        "real_time_factor": tick as f64 / 1000.0 / wall,
        "controller_joins": joins,
        "step_errors": step_errors,
        "rss_kb_first": samples.first().map(|s| s.1),
        "rss_kb_last": samples.last().map(|s| s.1),
        "rss_slope_kb_per_simulated_hour": slope,
        "harness_rss_kb_first": own.first().map(|s| s.1),
        "harness_rss_kb_last": own.last().map(|s| s.1),
        "harness_rss_slope_kb_per_simulated_hour": second_half_slope(&own),
        "diag": last.map(|m| json!({
            "tick": m.tick,
            "lateness_p99_ns": m.lateness_p99_ns,
            "overruns": m.overruns,
            "state_dropped": m.state_dropped,
            "record_dropped": m.record_dropped,
            "inbox_dropped": m.inbox_dropped,
            "event_dropped": m.event_dropped,
            "skipped": m.skipped,
            "srv_dropped": m.srv_dropped,
            "recorder_failed": m.recorder_failed,
            "rejected": rejected_json(&m.rejected),
        })),
        "daemon_ended": end.as_ref().map(|_| "ok").unwrap_or("error"),
        "daemon_error": end.err(),
    })
}

/// Socket buffer, bytes, of the stopped subscriber's connection at both ends in `stall`: small,
/// so that its link congests within a few hundred states instead of the megabytes the kernel
/// would otherwise queue on loopback (which a 10 s stop at about 1 MB/s might never fill).
pub const STALL_SOCKET_BYTES: u32 = 32 * 1024;

/// The stopped peer of `stall`: subscribes to the state, diag and events of `secv` at
/// `endpoint`, prints `ready` and then reads (and throws away) what arrives until killed.
pub fn stalled_subscriber(endpoint: &str) -> anyhow::Result<()> {
    let id = VehicleId::new("secv")?;
    let session = zenoh::open(client("stalled", endpoint, false).zenoh()?)
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let subs = [id.state(), id.diag(), id.event()]
        .into_iter()
        .map(|k| session.declare_subscriber(k).callback(|_| {}).wait())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    println!("ready");
    loop {
        std::thread::sleep(Duration::from_secs(3600));
        let _ = &subs;
    }
}

/// Part 5: one subscriber stopped (SIGSTOP) for `stop_s` seconds while another keeps reading,
/// at a real-time daemon on `port`. `exe` is a binary whose `subscribe --endpoint E` runs
/// [`stalled_subscriber`] (`secv-attack`). Reports, for the healthy subscriber over the stop
/// and one second after it: the longest gap between two states and between two diags
/// (wall-clock figures: this is the harness's JSON, not an assertion) against the same over a
/// control window just before with both reading, how many ticks it never
/// received, how many ticks its newest state trailed the tick each diag carried, and the
/// daemon's own counters.
pub fn stall(exe: &std::path::Path, stop_s: f64, port: u16) -> serde_json::Value {
    use std::sync::{Arc, Mutex};
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("straight-2kmh.toml"));
    cfg.clock = ClockMode::Realtime;
    cfg.rt = RtMode::Off;
    cfg.duration_s = None;
    let d = Daemon::start_on(
        cfg,
        &format!("tcp/127.0.0.1:{port}#so_sndbuf={STALL_SOCKET_BYTES}"),
    );
    let plain = format!("tcp/127.0.0.1:{port}");
    let mut child = std::process::Command::new(exe)
        .args([
            "subscribe",
            "--endpoint",
            &format!("{plain}#so_rcvbuf={STALL_SOCKET_BYTES}"),
        ])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("starting {}: {e}", exe.display()));
    let mut line = String::new();
    if let Some(out) = child.stdout.take() {
        let _ = std::io::BufRead::read_line(&mut std::io::BufReader::new(out), &mut line);
    }
    assert_eq!(line.trim(), "ready", "the stopped subscriber did not start");

    let id = VehicleId::new("secv").unwrap_or_else(|e| panic!("{e}"));
    let session = zenoh::open(
        client("healthy", &plain, false)
            .zenoh()
            .unwrap_or_else(|e| panic!("{e}")),
    )
    .wait()
    .unwrap_or_else(|e| panic!("{e}"));
    // (arrival, tick) of every state, and arrival of every diag, kept in memory for the summary.
    type Arrivals<T> = Arc<Mutex<Vec<(Instant, T)>>>;
    let states: Arrivals<u64> = Arc::new(Mutex::new(Vec::with_capacity(1 << 16)));
    let diags: Arrivals<Option<wire::DiagMsg>> = Arc::default();
    let s = states.clone();
    let _state_sub = session
        .declare_subscriber(id.state())
        .callback(move |sample| {
            if let Ok(m) = wire::decode::<wire::StateMsg>(&sample.payload().to_bytes())
                && let Ok(mut v) = s.lock()
            {
                v.push((Instant::now(), m.tick));
            }
        })
        .wait()
        .unwrap_or_else(|e| panic!("{e}"));
    let g = diags.clone();
    let _diag_sub = session
        .declare_subscriber(id.diag())
        .callback(move |sample| {
            if let Ok(mut v) = g.lock() {
                v.push((
                    Instant::now(),
                    wire::decode(&sample.payload().to_bytes()).ok(),
                ));
            }
        })
        .wait()
        .unwrap_or_else(|e| panic!("{e}"));

    // Settle, then a control window as long as the stop with both subscribers reading: the
    // healthy one's gaps there are the machine's own, to compare the stop's with.
    std::thread::sleep(Duration::from_secs(1));
    let control_from = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(stop_s + 1.0));
    let pid = child.id().to_string();
    let signal = |sig: &str| {
        std::process::Command::new("kill")
            .args([sig, &pid])
            .status()
            .is_ok_and(|s| s.success())
    };
    let stopped_at = Instant::now();
    let stopped = signal("-STOP");
    std::thread::sleep(Duration::from_secs_f64(stop_s));
    let continued = signal("-CONT");
    std::thread::sleep(Duration::from_secs(1));
    let window_end = Instant::now();
    let _ = child.kill();
    let _ = child.wait();

    let states = states.lock().map(|v| v.clone()).unwrap_or_default();
    let diags = diags.lock().map(|v| v.clone()).unwrap_or_default();
    let within = |t: Instant| t >= stopped_at && t <= window_end;
    // The longest gap between arrivals, ms, and when it ended, ms after `from`.
    let gap = |times: &[Instant], from: Instant| {
        times
            .windows(2)
            .map(|w| {
                (
                    (w[1] - w[0]).as_secs_f64() * 1e3,
                    (w[1] - from).as_secs_f64() * 1e3,
                )
            })
            .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a })
    };
    let max_gap_ms = |times: &[Instant]| gap(times, stopped_at).0;
    let control: Vec<Instant> = states
        .iter()
        .map(|s| s.0)
        .filter(|&t| t >= control_from && t < stopped_at)
        .collect();
    let window: Vec<&(Instant, u64)> = states.iter().filter(|s| within(s.0)).collect();
    let state_times: Vec<Instant> = window.iter().map(|s| s.0).collect();
    let missing: u64 = window
        .windows(2)
        .map(|w| w[1].1.saturating_sub(w[0].1 + 1))
        .sum();
    let diag_times: Vec<Instant> = diags.iter().map(|g| g.0).filter(|&t| within(t)).collect();
    // How far the states this subscriber had received trailed the daemon's tick, read off each
    // diag (which carries the tick it was sent at): a tick count, so that it holds or fails
    // the same whatever the machine's speed.
    let lag_ticks = diags
        .iter()
        .filter(|g| within(g.0))
        .filter_map(|(t, m)| {
            let newest = states.iter().take_while(|s| s.0 <= *t).map(|s| s.1).max()?;
            Some(m.as_ref()?.tick.saturating_sub(newest))
        })
        .max();
    let last = diags.iter().rev().find_map(|g| g.1.clone());
    let end = d.stop();
    json!({
        "stop_seconds": stop_s,
        "socket_buffer_bytes": STALL_SOCKET_BYTES,
        "signals_delivered": stopped && continued,
        "states_in_window": window.len(),
        "first_tick": window.first().map(|s| s.1),
        "last_tick": window.last().map(|s| s.1),
        "ticks_missing": missing,
        "state_max_gap_ms": max_gap_ms(&state_times),
        "state_max_gap_ends_ms_after_stop": gap(&state_times, stopped_at).1,
        "control_state_max_gap_ms": max_gap_ms(&control),
        "control_states": control.len(),
        "diags_in_window": diag_times.len(),
        "state_lag_behind_diag_ticks_max": lag_ticks,
        "diag_max_gap_ms": max_gap_ms(&diag_times),
        "daemon_state_dropped": last.as_ref().map(|m| m.state_dropped),
        "daemon_overruns": last.as_ref().map(|m| m.overruns),
        "daemon_ended": end.as_ref().map(|_| "ok").unwrap_or("error"),
        "daemon_error": end.err(),
    })
}
