//! `secv-bench`: the daemon's timing against this machine's floor, printed as JSON.
//!
//! In one run, one after the other on the same machine:
//! 1. `bare`: a 1 kHz absolute-deadline loop doing no work (the scheduler's floor);
//! 2. `daemon`: `secv-server serve` of the 1 km/h DLC in real time, with one client in another
//!    process subscribed to the state and answering every state with a wheels command: tick
//!    lateness, overruns, and the round trip from a state leaving the tick to the answer arriving;
//! 3. `zenoh`: a raw Zenoh ping-pong between two processes with a payload of a state's size
//!    (the transport's floor for that round trip);
//! 4. `lockstep`: the demanding scenario in lockstep with the TVC controller in another process
//!    at 200 Hz: how much faster than real time the closed loop runs;
//! 5. `sensors`: the daemon in real time on the same scenario with and without its `[sensors]`
//!    (every sensor published at its rate to a client subscribed to all of them), in
//!    alternating rounds: the tick's lateness with them over without (`secv-bench sensors`
//!    runs this alone).
//!
//! The client of (2) is the shipped TVC controller answering every state.
//!
//! `secv-bench fleet [--vehicles 1,10,100,1000,10000] [--workers 1,2] [--rounds 3]` measures fleets offline
//! instead, and
//! `secv-bench fleet --realtime 250,500,1000 [--seconds 20]` in real time at 1 kHz, and
//! `secv-bench fleet --serve 250,500,1000 [--seconds 60] [--state-hz 100] [--listen fleet|each]`
//! the fleet daemon with a subscriber in another process counting every vehicle's states, on
//! `secv/fleet/states` (`fleet`, the default) or on each vehicle's `secv/<id>/state` (`each`)
//! (see `secv_tests::fleet_bench`), and `secv-bench fleet --contend 10,100,1000` two 2-worker
//! fleets stepped at once, in one process and in two, against one alone.
//!
//! `secv-bench hosts-drive --connect EP --vehicle ID --until TICK` is a lockstep controller of
//! one vehicle (how fast the world went, as JSON) and `secv-bench hosts-diag --connect EP
//! [--zenoh-config F] [--seconds 3]` the last diag of every daemon of a split world: what `ops/hosts.sh` runs in
//! its namespaces; `secv-bench hosts-acl --connect EP --configs DIR [--vehicle f1] [--granted
//! ctl-f1] [--intruder ctl-f2]` checks that only the granted controller acts through a router
//! under access control (`ops/hosts.sh acl`). `secv-bench hosts [--ticks 3000] [--seconds 20] [--link-hz 250]` (from the
//! repository's root, as root) runs the lab: lockstep ticks per second over four daemons and in
//! one, and each daemon's lateness and the age of the others' states in real time.
//!
//! `secv-bench [--seconds 60] [--rt auto|on|off] [--port 17500]`,
//! `secv-bench sensors [--seconds 20] [--rounds 2] [--rt auto|on|off] [--port 17510]`

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, anyhow};
use secv_server::serve::clock::{self, Histogram, Percentiles};
use secv_server::serve::rt::{self, RtMode};
use secv_server::serve::{Daemon, ServeConfig};
use secv_tests::bench::{arg, counts, machine, percentiles as pj};
use zenoh::Wait;

const PERIOD_NS: u64 = 1_000_000;
/// Payload of the raw ping-pong: the size of an encoded state message.
const PING_BYTES: usize = 760;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("client") => return client(&args),
        Some("pong") => return pong(&args),
        Some("hosts-drive") => {
            let out = secv_tests::hosts_bench::drive(
                &arg(&args, "--connect", "tcp/127.0.0.1:7447".to_string()),
                Some(arg(&args, "--zenoh-config", String::new()))
                    .filter(|c| !c.is_empty())
                    .as_deref(),
                &arg(&args, "--vehicle", "f1".to_string()),
                arg(&args, "--until", 5000),
            )?;
            println!("{}", serde_json::to_string(&out)?);
            return Ok(());
        }
        Some("hosts") => {
            let mut out = secv_tests::hosts_bench::run_lab(
                arg(&args, "--ticks", 3000),
                arg(&args, "--seconds", 20),
                arg(&args, "--link-hz", 250.0),
            )?;
            out["machine"] = machine();
            println!("{}", serde_json::to_string_pretty(&out)?);
            return Ok(());
        }
        Some("hosts-acl") => {
            let out = secv_tests::hosts_bench::acl(
                &arg(&args, "--connect", "tls/127.0.0.1:7447".to_string()),
                std::path::Path::new(&arg(&args, "--configs", ".".to_string())),
                &arg(&args, "--vehicle", "f1".to_string()),
                &arg(&args, "--granted", "ctl-f1".to_string()),
                &arg(&args, "--intruder", "ctl-f2".to_string()),
            )?;
            println!("{}", serde_json::to_string(&out)?);
            return Ok(());
        }
        Some("hosts-diag") => {
            let out = secv_tests::hosts_bench::diag(
                &arg(&args, "--connect", "tcp/127.0.0.1:7447".to_string()),
                Some(arg(&args, "--zenoh-config", String::new()))
                    .filter(|c| !c.is_empty())
                    .as_deref(),
                arg(&args, "--seconds", 3),
            )?;
            println!("{}", serde_json::to_string(&out)?);
            return Ok(());
        }
        Some("fleet-sub") => {
            let endpoint: String = arg(&args, "--endpoint", "tcp/127.0.0.1:17520".to_string());
            let listen =
                secv_tests::fleet_bench::Listen::of(&arg(&args, "--listen", "fleet".to_string()))?;
            let out = secv_tests::fleet_bench::subscriber(
                &endpoint,
                arg(&args, "--seconds", 60),
                listen,
            )?;
            println!("{}", serde_json::to_string(&out)?);
            return Ok(());
        }
        Some("fleet") if args.iter().any(|a| a == "--serve") => {
            let sizes = counts(&args, "--serve", "250,500,1000")?;
            let me = std::env::current_exe()?;
            let listen =
                secv_tests::fleet_bench::Listen::of(&arg(&args, "--listen", "fleet".to_string()))?;
            let mut rows = Vec::new();
            for (k, &n) in sizes.iter().enumerate() {
                rows.push(secv_tests::fleet_bench::served(
                    n,
                    arg(&args, "--seconds", 60),
                    arg(&args, "--state-hz", 100.0),
                    arg(&args, "--port", 17520u16) + k as u16,
                    listen,
                    &me,
                )?);
            }
            let out = serde_json::json!({ "machine": machine(), "served": rows });
            println!("{}", serde_json::to_string_pretty(&out)?);
            return Ok(());
        }
        Some("fleet") if args.iter().any(|a| a == "--contend") => {
            let sizes = counts(&args, "--contend", "10,100,1000")?;
            let rows = sizes
                .iter()
                .map(|&n| secv_tests::fleet_bench::contended(n, &std::env::current_exe()?))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let out = serde_json::json!({ "machine": machine(), "contended": rows });
            println!("{}", serde_json::to_string_pretty(&out)?);
            return Ok(());
        }
        Some("fleet") => {
            let sizes = counts(&args, "--vehicles", "1,10,100,1000,10000")?;
            let realtime = counts(&args, "--realtime", "")?;
            let workers = counts(&args, "--workers", "1,2")?;
            let seconds: u64 = arg(&args, "--seconds", 20);
            let out = if realtime.is_empty() {
                serde_json::json!({
                    "machine": machine(),
                    "offline": secv_tests::fleet_bench::offline(&sizes, &workers, arg(&args, "--rounds", 3))?,
                })
            } else {
                let rows = realtime
                    .iter()
                    .map(|&n| secv_tests::fleet_bench::realtime(n, seconds))
                    .collect::<anyhow::Result<Vec<_>>>()?;
                serde_json::json!({ "machine": machine(), "realtime": rows })
            };
            println!("{}", serde_json::to_string_pretty(&out)?);
            return Ok(());
        }
        Some("sensors") => {
            let out = serde_json::json!({
                "machine": machine(),
                "sensors": sensors(&args, &std::env::current_exe()?)?,
            });
            println!("{}", serde_json::to_string_pretty(&out)?);
            return Ok(());
        }
        _ => {}
    }
    let seconds: u64 = arg(&args, "--seconds", 60);
    let port: u16 = arg(&args, "--port", 17500);
    let rt_mode = match arg(&args, "--rt", "auto".to_string()).as_str() {
        "on" => RtMode::On,
        "off" => RtMode::Off,
        _ => RtMode::Auto,
    };
    let me = std::env::current_exe()?;

    // 1. The bare loop, with the scheduling the daemon's tick gets.
    let bare = {
        let t = std::thread::spawn(move || {
            let rt = match rt_mode {
                RtMode::Off => false,
                _ => rt::make_realtime().is_ok(),
            };
            (clock::bare_loop(PERIOD_NS, seconds * 1000, 0), rt)
        });
        t.join().map_err(|_| anyhow!("bare loop panicked"))?
    };

    // 2. The daemon with one client in another process answering every state.
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let scenario = secv_tests::scenarios_dir().join("dlc-1kmh.toml");
    let mut cfg = ServeConfig::defaults(scenario);
    cfg.listen = endpoint.clone();
    cfg.rt = rt_mode;
    // Warm-up for the client to connect, then the measured span; the summary covers both.
    cfg.duration_s = Some(seconds as f64 + 2.0);
    let mut child = Command::new(&me)
        .args(["client", "--endpoint", &endpoint])
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .context("starting the client process")?;
    let daemon = Daemon::start(&cfg)?.wait()?;
    let _ = child.wait();

    // 3. Raw Zenoh ping-pong between two processes.
    let zport = port + 1;
    let zep = format!("tcp/127.0.0.1:{zport}");
    let mut ponger = Command::new(&me)
        .args(["pong", "--endpoint", &zep])
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .context("starting the pong process")?;
    let zenoh_rtt = ping(&zep, (seconds * 1000).min(20_000))?;
    let _ = ponger.kill();
    let _ = ponger.wait();

    // 4. Lockstep with a controller in the loop.
    let (lockstep_factor, lockstep_ticks) = lockstep(&me, port + 2)?;

    // 5. The sensors' cost to the tick.
    let mut sensor_args = args.clone();
    sensor_args.extend(["--port".to_string(), (port + 10).to_string()]);
    let sensors = sensors(&sensor_args, &me)?;

    let late_bare = bare.0.over;
    let late_daemon = daemon.lateness.over;
    let p99_ratio = daemon.lateness.p99_ns as f64 / bare.0.p99_ns.max(1) as f64;
    let rtt_ratio = daemon.roundtrip.p50_ns as f64 / zenoh_rtt.p50_ns.max(1) as f64;
    let out = serde_json::json!({
        "machine": machine(),
        "seconds": seconds,
        "rate_hz": 1000,
        "bare_loop": { "realtime": bare.1, "lateness_ns": pj(&bare.0), "ticks_later_than_one_period": late_bare },
        "daemon": {
            "realtime": daemon.realtime,
            "ticks": daemon.ticks,
            "lateness_ns": pj(&daemon.lateness),
            "overruns": daemon.overruns,
            "skipped_slots": daemon.skipped,
            "ticks_later_than_one_period": late_daemon,
            "state_dropped": daemon.state_dropped,
            "roundtrip_state_to_command_ns": pj(&daemon.roundtrip),
        },
        "raw_zenoh_ping_pong_ns": pj(&zenoh_rtt),
        "lockstep_tvc_200hz": {
            "ticks": lockstep_ticks,
            "real_time_factor_including_connection": lockstep_factor,
        },
        "sensors": sensors,
        "realtime_tvc_every_tick": {
            "answers": daemon.roundtrip.count,
            "answers_later_than_one_period": daemon.roundtrip.over,
            "share_within_one_period": 1.0 - daemon.roundtrip.over as f64 / daemon.roundtrip.count.max(1) as f64,
        },
        "targets": {
            "lateness_p99_ratio_daemon_over_bare": p99_ratio,
            "lateness_p99_within_1_5x": p99_ratio <= 1.5,
            "late_ticks_no_more_than_bare": late_daemon <= late_bare,
            "roundtrip_p50_ratio_over_raw_zenoh": rtt_ratio,
            "roundtrip_p50_within_1_5x": rtt_ratio <= 1.5,
        }
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}

fn zenoh_config(connect: Option<&str>, listen: Option<&str>) -> anyhow::Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    let z = |e: zenoh::Error| anyhow!("zenoh: {e}");
    c.insert_json5("scouting/multicast/enabled", "false")
        .map_err(z)?;
    if let Some(ep) = connect {
        c.insert_json5("connect/endpoints", &format!("[\"{ep}\"]"))
            .map_err(z)?;
        c.insert_json5("connect/timeout_ms", "10000").map_err(z)?;
    }
    if let Some(ep) = listen {
        c.insert_json5("listen/endpoints", &format!("[\"{ep}\"]"))
            .map_err(z)?;
    }
    Ok(c)
}

/// The client process: the shipped TVC controller answering every state (`--period 1`, real
/// time) or every 5th in lockstep (`--lockstep`).
fn client(args: &[String]) -> anyhow::Result<()> {
    let endpoint: String = arg(args, "--endpoint", "tcp/127.0.0.1:17500".to_string());
    let lockstep = args.iter().any(|a| a == "--lockstep");
    let mut cfg = secv_client::Config::new("bench-tvc");
    cfg.connect = endpoint;
    cfg.lockstep = lockstep;
    cfg.period_ticks = arg(args, "--period", 1);
    let v = secv_client::Vehicle::connect(&cfg, "secv").map_err(|e| anyhow!("{e}"))?;
    v.wait_for_server(Duration::from_secs(30))
        .map_err(|e| anyhow!("{e}"))?;
    let summary = v.params().map_err(|e| anyhow!("{e}"))?.summary;
    let mut tvc = secv_client::control::Tvc::new("bench-tvc", &summary);
    // With `--sensors`, a thread drains every sensor's key as a subscriber would.
    if args.iter().any(|a| a == "--sensors") {
        use secv_schemas::wire::{CurrentsMsg, EncodersMsg, GpsMsg, ImuMsg, SteerPotsMsg};
        let e = |e: secv_client::Error| anyhow!("{e}");
        let (imu, gps, enc, pots, cur) = (
            v.recv_sensor::<ImuMsg>(1024).map_err(e)?,
            v.recv_sensor::<GpsMsg>(1024).map_err(e)?,
            v.recv_sensor::<EncodersMsg>(1024).map_err(e)?,
            v.recv_sensor::<SteerPotsMsg>(1024).map_err(e)?,
            v.recv_sensor::<CurrentsMsg>(1024).map_err(e)?,
        );
        std::thread::spawn(move || {
            loop {
                let mut n = 0;
                while let Ok(Some(_)) = imu.try_recv() {
                    n += 1;
                }
                while let Ok(Some(_)) = gps.try_recv() {
                    n += 1;
                }
                while let Ok(Some(_)) = enc.try_recv() {
                    n += 1;
                }
                while let Ok(Some(_)) = pots.try_recv() {
                    n += 1;
                }
                while let Ok(Some(_)) = cur.try_recv() {
                    n += 1;
                }
                if n == 0 {
                    std::thread::sleep(Duration::from_millis(2));
                }
            }
        });
    }
    // Until the daemon goes quiet at the end of its run.
    secv_client::control::run(&v, &mut tvc, Duration::from_secs(3), |_| false)
        .map_err(|e| anyhow!("{e}"))?;
    let _ = v.close();
    Ok(())
}

/// A lockstep run of the demanding scenario with TVC in another process at 200 Hz: how much
/// faster than real time the closed loop runs.
fn lockstep(me: &std::path::Path, port: u16) -> anyhow::Result<(f64, u64)> {
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut cfg =
        ServeConfig::defaults(secv_tests::scenarios_dir().join("sine-with-dwell-mu03.toml"));
    cfg.listen = endpoint.clone();
    cfg.clock = secv_schemas::wire::ClockMode::Lockstep;
    cfg.rt = RtMode::Off;
    cfg.duration_s = Some(9.5);
    let mut child = Command::new(me)
        .args(["client", "--endpoint", &endpoint, "--lockstep", "--period"])
        .arg(secv_client::control::CONTROL_PERIOD_TICKS.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .context("starting the lockstep client")?;
    // The clock starts at the first tick taken, not while the client connects.
    let started = Instant::now();
    let summary = Daemon::start(&cfg)?.wait()?;
    let wall = started.elapsed().as_secs_f64();
    let _ = child.wait();
    Ok((summary.ticks as f64 / 1000.0 / wall, summary.ticks))
}

/// The daemon in real time on `sine-with-dwell-mu03` with its sensors and on the same scenario
/// without them, a client answering every state (and, with sensors, subscribed to every sensor),
/// in alternating rounds: lateness with over without.
fn sensors(args: &[String], me: &std::path::Path) -> anyhow::Result<serde_json::Value> {
    let seconds: u64 = arg(args, "--seconds", 20);
    let rounds: u64 = arg(args, "--rounds", 2);
    let port: u16 = arg(args, "--port", 17510);
    let rt_mode = match arg(args, "--rt", "auto".to_string()).as_str() {
        "on" => RtMode::On,
        "off" => RtMode::Off,
        _ => RtMode::Auto,
    };
    let with = secv_tests::scenarios_dir().join("sine-with-dwell-mu03.toml");
    let text = std::fs::read_to_string(&with)?;
    let cut = text.find("[sensors]").unwrap_or(text.len());
    let vehicles = secv_tests::scenarios_dir().join("vehicles");
    let without_text = text[..cut].replace("vehicles/", &format!("{}/", vehicles.display()));
    let without =
        std::env::temp_dir().join(format!("secv-bench-no-sensors-{}.toml", std::process::id()));
    std::fs::write(&without, without_text)?;
    let run = |scenario: &std::path::Path,
               port: u16,
               subscribe: bool|
     -> anyhow::Result<secv_server::serve::Summary> {
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let mut cfg = ServeConfig::defaults(scenario.to_path_buf());
        cfg.listen = endpoint.clone();
        cfg.rt = rt_mode;
        cfg.duration_s = Some(seconds as f64);
        let mut c = Command::new(me);
        c.args(["client", "--endpoint", &endpoint]);
        if subscribe {
            c.arg("--sensors");
        }
        let mut child = c
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .context("starting the client process")?;
        let summary = Daemon::start(&cfg)?.wait()?;
        let _ = child.wait();
        Ok(summary)
    };
    let mut rows = Vec::new();
    let (mut p99_with, mut p99_without) = (Vec::new(), Vec::new());
    for k in 0..rounds {
        let off = run(&without, port + 2 * k as u16, false)?;
        let on = run(&with, port + 2 * k as u16 + 1, true)?;
        p99_without.push(off.lateness.p99_ns as f64);
        p99_with.push(on.lateness.p99_ns as f64);
        rows.push(serde_json::json!({
            "without_sensors": { "lateness_ns": pj(&off.lateness), "overruns": off.overruns },
            "with_sensors": {
                "lateness_ns": pj(&on.lateness),
                "overruns": on.overruns,
                "sensor_dropped": on.sensor_dropped,
            },
        }));
    }
    let _ = std::fs::remove_file(&without);
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let ratio = mean(&p99_with) / mean(&p99_without).max(1.0);
    Ok(serde_json::json!({
        "scenario": "sine-with-dwell-mu03 (with and without its [sensors])",
        "seconds_per_run": seconds,
        "rounds": rows,
        "lateness_p99_ratio_with_over_without": ratio,
        "lateness_p99_within_1_1x": ratio <= 1.1,
    }))
}

/// The pong process: sends every ping back.
fn pong(args: &[String]) -> anyhow::Result<()> {
    let endpoint: String = arg(args, "--endpoint", "tcp/127.0.0.1:17501".to_string());
    let s = zenoh::open(zenoh_config(None, Some(&endpoint))?)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    let back = s
        .declare_publisher("secv-bench/pong")
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .priority(zenoh::qos::Priority::RealTime)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    let sub = s
        .declare_subscriber("secv-bench/ping")
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    while let Ok(sample) = sub.recv() {
        let _ = back.put(sample.payload().clone()).wait();
    }
    Ok(())
}

/// Pings `n` times at 1 kHz and returns the round-trip percentiles.
fn ping(endpoint: &str, n: u64) -> anyhow::Result<Percentiles> {
    let s = zenoh::open(zenoh_config(Some(endpoint), None)?)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    let out = s
        .declare_publisher("secv-bench/ping")
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .priority(zenoh::qos::Priority::DataHigh)
        .express(true)
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    let sub = s
        .declare_subscriber("secv-bench/pong")
        .wait()
        .map_err(|e| anyhow!("{e}"))?;
    let payload = vec![0u8; PING_BYTES];
    // Wait until the pong side answers.
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        out.put(payload.clone())
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        if sub
            .recv_timeout(Duration::from_millis(100))
            .map_err(|e| anyhow!("{e}"))?
            .is_some()
        {
            break;
        }
        if Instant::now() > deadline {
            return Err(anyhow!("the pong process never answered"));
        }
    }
    while sub.try_recv().map_err(|e| anyhow!("{e}"))?.is_some() {}
    let h = Histogram::new(PERIOD_NS);
    let t0 = clock::now_ns() + PERIOD_NS;
    for k in 0..n {
        clock::sleep_until_ns(t0 + k * PERIOD_NS, 0);
        let sent = clock::now_ns();
        out.put(payload.clone())
            .wait()
            .map_err(|e| anyhow!("{e}"))?;
        if sub
            .recv_timeout(Duration::from_millis(100))
            .map_err(|e| anyhow!("{e}"))?
            .is_some()
        {
            h.record(clock::now_ns() - sent);
        }
    }
    let _ = s.close().wait();
    Ok(h.percentiles())
}
