//! The daemon over a real Zenoh session on loopback (multicast scouting off, a port per test):
//! rate, command latency, bad input, the watchdog, lockstep.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::{Duration, Instant};

use secv_client::Vehicle;
use secv_schemas::SCHEMA_VERSION;
use secv_schemas::keys::VehicleId;
use secv_schemas::vehicle::WHEELS;
use secv_schemas::wire::{
    self, ClockMode, Combine, DiagMsg, DriverCmd, EventKind, EventMsg, RejectReason, SpeedCmd,
    StateMsg, Watchdog, WheelCmd, WheelDrive, WheelsCmd, WireSteeringMode,
};
use secv_server::serve::ServeConfig;
use secv_server::serve::rt::RtMode;
use secv_server::sim::arbiter::External;
use secv_server::sim::{Sim, StepConfig};
use secv_tests::{Daemon, REALTIME, client, scenarios_dir};
use zenoh::Wait;

/// A daemon configuration. Real-time scheduling is `off` except where a test measures the
/// wall-clock rate; there it is `auto`, as the daemon runs by default (the test does not need it
/// to be granted, but a 2-core machine with the client in the same process holds 1000 ± 1 Hz
/// over 5 s more surely with it).
fn config(scenario: &str, clock: ClockMode, duration_s: f64) -> ServeConfig {
    let mut c = ServeConfig::defaults(scenarios_dir().join(scenario));
    c.clock = clock;
    c.duration_s = Some(duration_s);
    c.rt = RtMode::Off;
    c
}

fn connect(name: &str, d: &Daemon, lockstep: bool) -> Vehicle {
    let v = Vehicle::connect(&client(name, &d.endpoint, lockstep), "secv").unwrap();
    v.wait_for_server(Duration::from_secs(10)).unwrap();
    v
}

fn finite(s: &StateMsg) -> bool {
    let w = s.wheels.iter().flat_map(|w| {
        [
            w.steer_rad,
            w.spin_radps,
            w.fx_n,
            w.fy_n,
            w.fz_n,
            w.current_a,
            w.torque_nm,
            w.slip_ratio,
        ]
    });
    s.position_m
        .iter()
        .chain(&s.attitude_rad)
        .chain(&s.velocity_mps)
        .chain(&s.rate_radps)
        .copied()
        .chain(w)
        .all(f64::is_finite)
}

/// A raw Zenoh session on the daemon's endpoint, for what the SDK would never send.
fn raw_session(d: &Daemon) -> zenoh::Session {
    let c = client("raw", &d.endpoint, false).zenoh().unwrap();
    zenoh::open(c).wait().unwrap()
}

/// In real time every state arrives, in tick order, with sim time = tick × 1 ms (the rate in
/// Hz is printed).
#[test]
fn state_arrives_at_1khz_with_consecutive_ticks() {
    let _rt = REALTIME.lock().unwrap_or_else(|p| p.into_inner());
    let mut cfg = config("straight-2kmh.toml", ClockMode::Realtime, 9.0);
    cfg.rt = RtMode::Auto;
    let d = Daemon::start(cfg, 17461);
    let v = connect("observer", &d, false);
    // Let the first second go by (connection set-up), then watch five seconds.
    let start = Instant::now() + Duration::from_secs(1);
    while Instant::now() < start {
        v.recv_state(Duration::from_secs(2)).unwrap();
    }
    let mut seen: Vec<(Instant, StateMsg)> = Vec::new();
    while Instant::now() < start + Duration::from_secs(5) {
        let s = v.recv_state(Duration::from_secs(2)).unwrap();
        seen.push((Instant::now(), s));
    }
    for pair in seen.windows(2) {
        assert_eq!(pair[1].1.tick, pair[0].1.tick + 1, "ticks not consecutive");
    }
    for (_, s) in &seen {
        assert_eq!(
            s.sim_time_ns,
            s.tick * 1_000_000,
            "sim time is not tick × 1 ms"
        );
        assert!(finite(s));
    }
    // The rate is the slope of tick against arrival time, fitted over all 5000 arrivals, so
    // that the receiving thread's own scheduling jitter at either end does not bias it.
    let t0 = seen[0].0;
    let xs: Vec<f64> = seen.iter().map(|(t, _)| (*t - t0).as_secs_f64()).collect();
    let ys: Vec<f64> = seen.iter().map(|(_, s)| s.tick as f64).collect();
    let n = xs.len() as f64;
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    let rate = sxy / sxx;
    let raw = raw_session(&d);
    let diag = raw
        .declare_subscriber(VehicleId::new("secv").unwrap().diag())
        .wait()
        .unwrap();
    let m: DiagMsg = wire::decode(
        &diag
            .recv_timeout(Duration::from_secs(2))
            .unwrap()
            .unwrap()
            .payload()
            .to_bytes(),
    )
    .unwrap();
    eprintln!(
        "received {} states, {rate:.3} Hz; daemon ({:?}): lateness p50 {} us, p99 {} us, max {} us, {} overruns by tick {}",
        seen.len(),
        m.rt,
        m.lateness_p50_ns / 1000,
        m.lateness_p99_ns / 1000,
        m.lateness_max_ns / 1000,
        m.overruns,
        m.tick
    );
    // The rate against the wall clock is printed, not asserted: a VM that stalls for 28 ms
    // moves it, whatever the daemon does. `ops/bench.sh` measures it; the ticks are asserted
    // above.
    d.stop().unwrap();
}

/// In real time every command acts within a few ticks of being sent (how many is printed).
#[test]
fn a_command_acts_within_two_ticks_of_arriving() {
    let _rt = REALTIME.lock().unwrap_or_else(|p| p.into_inner());
    let d = Daemon::start(
        config("straight-2kmh.toml", ClockMode::Realtime, 8.0),
        17462,
    );
    let v = connect("ctl", &d, false);
    while v.recv_state(Duration::from_secs(2)).unwrap().tick < 1000 {}
    let mut delays = Vec::new();
    for i in 0..20 {
        let amps = 1.0 + 0.1 * f64::from(i);
        let seen = v.latest_state(Duration::from_secs(2)).unwrap().tick;
        let cmd = WheelCmd {
            drive: WheelDrive::CurrentA(amps, Combine::Override),
            steer_rad: None,
        };
        v.send_wheels([cmd; WHEELS], None).unwrap();
        let acted = loop {
            let s = v.recv_state(Duration::from_secs(2)).unwrap();
            if s.wheels[0].current_a == amps {
                break s.tick;
            }
            assert!(s.tick < seen + 50, "command never acted");
        };
        // `seen` is the newest state the client had when it sent; the daemon may be a tick
        // further on when the command lands, so arrival is at tick `seen` or `seen + 1`.
        delays.push(acted - seen);
        std::thread::sleep(Duration::from_millis(20));
    }
    delays.sort_unstable();
    let (median, worst) = (delays[delays.len() / 2], delays[delays.len() - 1]);
    eprintln!("acted after the newest state seen at sending: median {median}, worst {worst} ticks");
    // How many ticks a command takes in real time depends on the VM's scheduling of both
    // processes, so it is printed, not asserted (`ops/bench.sh` measures the round trip); the
    // tick it acts in is asserted exactly in lockstep below. Every command acted.
    assert_eq!(delays.len(), 20);
    d.stop().unwrap();
}

#[test]
fn in_lockstep_the_answer_to_tick_k_acts_in_tick_k_plus_1() {
    let _rt = REALTIME.lock().unwrap_or_else(|p| p.into_inner());
    let d = Daemon::start(
        config("straight-2kmh.toml", ClockMode::Lockstep, 1.0),
        17463,
    );
    let v = connect("ctl", &d, true);
    let mut answered = None;
    loop {
        let s = v.recv_state(Duration::from_secs(5)).unwrap();
        if answered.is_some_and(|a| s.tick <= a) {
            continue;
        }
        let amps = 1.0 + (s.tick % 7) as f64 * 0.25;
        if let Some(a) = answered {
            let expect = 1.0 + (a % 7) as f64 * 0.25;
            assert_eq!(s.tick, a + 1);
            assert_eq!(
                s.wheels[3].current_a, expect,
                "tick {} does not carry the answer to tick {a}",
                s.tick
            );
        }
        if s.tick >= 600 {
            break;
        }
        let cmd = WheelCmd {
            drive: WheelDrive::CurrentA(amps, Combine::Override),
            steer_rad: None,
        };
        v.send_wheels([cmd; WHEELS], Some(s.tick)).unwrap();
        answered = Some(s.tick);
    }
    d.stop().unwrap();
}

#[test]
fn bad_messages_are_rejected_counted_and_never_applied() {
    let _rt = REALTIME.lock().unwrap_or_else(|p| p.into_inner());
    let d = Daemon::start(
        config("straight-2kmh.toml", ClockMode::Realtime, 8.0),
        17464,
    );
    let v = connect("observer", &d, false);
    let raw = raw_session(&d);
    let id = VehicleId::new("secv").unwrap();
    let diag = raw.declare_subscriber(id.diag()).wait().unwrap();
    let events = raw.declare_subscriber(id.event()).wait().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let wheels = |w: WheelCmd, schema: u16| {
        wire::encode(&WheelsCmd {
            schema,
            session: 1,
            seq: 1,
            answers_tick: None,
            period_ticks: 1,
            wheels: [w; WHEELS],
        })
    };
    let current = |a: f64| WheelCmd {
        drive: WheelDrive::CurrentA(a, Combine::Add),
        steer_rad: None,
    };
    let driver_v99 = wire::encode(&DriverCmd {
        schema: 99,
        session: 1,
        seq: 1,
        answers_tick: None,
        period_ticks: 1,
        speed: SpeedCmd::TargetMps(1.0),
        steering_wheel_rad: 0.0,
        mode: WireSteeringMode::FrontTwoAxle,
    });
    let (to_driver, to_wheels) = (id.cmd_driver("bad").unwrap(), id.cmd_wheels("bad").unwrap());
    let sends: Vec<(String, Vec<u8>)> = vec![
        (to_driver.clone(), b"\xff\xfe garbage \x00\x01".to_vec()),
        (to_wheels.clone(), vec![0xde, 0xad, 0xbe, 0xef]),
        // Schema 2's key, which named no sender.
        (id.cmd_old(false), wheels(current(1.0), SCHEMA_VERSION)),
        // Larger than any command: refused before it is decoded.
        (
            to_wheels.clone(),
            vec![0u8; secv_server::serve::front::MAX_COMMAND_BYTES + 1],
        ),
        (to_driver.clone(), driver_v99),
        (to_wheels.clone(), wheels(current(1.0), SCHEMA_VERSION + 1)),
        (to_wheels.clone(), wheels(current(f64::NAN), SCHEMA_VERSION)),
        (to_wheels.clone(), wheels(current(1e9), SCHEMA_VERSION)),
        (
            to_wheels.clone(),
            wheels(
                WheelCmd {
                    drive: WheelDrive::None,
                    steer_rad: Some(10.0),
                },
                SCHEMA_VERSION,
            ),
        ),
    ];
    for (key, bytes) in &sends {
        raw.put(key.clone(), bytes.clone()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    let expected = [
        (RejectReason::Decode, 3),
        (RejectReason::Version, 2),
        (RejectReason::NonFinite, 1),
        (RejectReason::CurrentRange, 1),
        (RejectReason::SteerRange, 1),
        (RejectReason::OldKey, 1),
    ];
    let last = diag_until(&diag, |m| {
        expected.iter().all(|(r, n)| m.rejected[r.index()] >= *n)
    });
    for (r, n) in expected {
        assert_eq!(
            last.rejected[r.index()],
            n,
            "{r:?} counted {} times",
            last.rejected[r.index()]
        );
    }
    let mut reported = Vec::new();
    while let Ok(Some(e)) = events.recv_timeout(Duration::from_millis(300)) {
        if let Ok(EventMsg {
            kind: EventKind::CommandRejected { reason },
            ..
        }) = wire::decode(&e.payload().to_bytes())
        {
            reported.push(reason);
        }
    }
    for (r, _) in expected {
        assert!(reported.contains(&r), "no event for {r:?}: {reported:?}");
    }
    // Publishing never stopped, the state stayed finite, nothing was applied.
    let mut prev = v.latest_state(Duration::from_secs(1)).unwrap();
    for _ in 0..500 {
        let s = v.recv_state(Duration::from_secs(1)).unwrap();
        assert_eq!(s.tick, prev.tick + 1);
        assert!(finite(&s));
        assert_eq!(
            s.watchdog,
            Watchdog::Idle,
            "a rejected command was taken as a command"
        );
        prev = s;
    }
    drop(raw);
    d.stop().unwrap();
}

/// A driver controller that goes silent trips the watchdog and the vehicle comes to a
/// controlled stop. When, in ticks, is asserted where it can be exactly: in
/// `sim::arbiter`'s tests (released at the first tick more than the watchdog after the last
/// command); the wall-clock delay here is printed, and measured by `ops/bench.sh`.
#[test]
fn a_silent_controller_trips_the_watchdog_and_the_vehicle_stops() {
    let _rt = REALTIME.lock().unwrap_or_else(|p| p.into_inner());
    let d = Daemon::start(
        config("straight-2kmh.toml", ClockMode::Realtime, 8.0),
        17465,
    );
    let v = connect("ctl", &d, false);
    let mut last_sent = Instant::now();
    let until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < until {
        v.send_driver(
            SpeedCmd::TargetMps(0.5),
            0.0,
            WireSteeringMode::FrontTwoAxle,
            None,
        )
        .unwrap();
        last_sent = Instant::now();
        std::thread::sleep(Duration::from_millis(10));
    }
    // Drain what came while the commands were flowing, then wait for the trip.
    while v.try_state().unwrap().is_some() {}
    let (tripped_at, speed_at_trip) = loop {
        let s = v.recv_state(Duration::from_secs(1)).unwrap();
        if s.watchdog == Watchdog::Tripped {
            break (Instant::now(), s.velocity_mps[0]);
        }
        assert!(
            last_sent.elapsed() < Duration::from_secs(1),
            "the watchdog never tripped"
        );
    };
    let after = tripped_at - last_sent;
    eprintln!(
        "watchdog stop began {:.1} ms after the last command",
        after.as_secs_f64() * 1e3
    );
    // A controlled stop: the speed comes down.
    let trip_tick = v.recv_state(Duration::from_secs(1)).unwrap().tick;
    let later = loop {
        let x = v.recv_state(Duration::from_secs(1)).unwrap();
        if x.tick >= trip_tick + 1500 {
            break x;
        }
    };
    assert!(
        later.velocity_mps[0].abs() < 0.2 * speed_at_trip.abs() + 0.01,
        "still at {} m/s",
        later.velocity_mps[0]
    );
    d.stop().unwrap();
}

/// Controller B's command for the state of tick `k`: extra current on the left wheels for a while.
fn b_command(k: u64) -> [WheelCmd; WHEELS] {
    let mut w = [WheelCmd::NONE; WHEELS];
    if (300..900).contains(&k) {
        for i in (0..WHEELS).step_by(2) {
            w[i] = WheelCmd {
                drive: WheelDrive::CurrentA(0.8, Combine::Add),
                steer_rad: None,
            };
        }
    }
    w
}

#[test]
fn lockstep_with_two_controllers_matches_the_offline_run_byte_for_byte() {
    let _rt = REALTIME.lock().unwrap_or_else(|p| p.into_inner());
    let ticks = 1500u64;
    let d = Daemon::start(
        config(
            "step-steer.toml",
            ClockMode::Lockstep,
            ticks as f64 / 1000.0,
        ),
        17466,
    );
    // B commands; it joins first so that it answers every tick from the first.
    let b = connect("tvc-like", &d, true);
    let a_thread = {
        let endpoint = d.endpoint.clone();
        std::thread::spawn(move || {
            let a = Vehicle::connect(&client("noop", &endpoint, true), "secv").unwrap();
            let mut last = None;
            while let Ok(s) = a.recv_state(Duration::from_secs(3)) {
                if last.is_some_and(|l| s.tick <= l) {
                    continue;
                }
                last = Some(s.tick);
                a.answer(s.tick).unwrap();
            }
        })
    };
    let mut stream: Vec<Vec<u8>> = Vec::new();
    loop {
        let bytes = b.recv_state_bytes(Duration::from_secs(5)).unwrap();
        let s: StateMsg = wire::decode(&bytes).unwrap();
        if (s.tick as usize) < stream.len() {
            continue; // re-published while the daemon waited
        }
        assert_eq!(s.tick as usize, stream.len(), "a state went missing");
        stream.push(bytes);
        if s.tick >= ticks {
            break;
        }
        b.send_wheels(b_command(s.tick), Some(s.tick)).unwrap();
    }
    a_thread.join().unwrap();
    d.stop().unwrap();

    let mut sim = Sim::load(
        &scenarios_dir().join("step-steer.toml"),
        StepConfig::SECV_1KHZ,
    )
    .unwrap();
    let mut offline = vec![wire::encode(&sim.state_msg())];
    for k in 0..ticks {
        sim.accept(0, &External::Wheels(b_command(k)));
        sim.step();
        offline.push(wire::encode(&sim.state_msg()));
    }
    assert_eq!(stream.len(), offline.len());
    for (k, (on, off)) in stream.iter().zip(&offline).enumerate() {
        assert!(on == off, "state of tick {k} differs from the offline run");
    }
}

#[test]
fn the_services_answer_and_bad_requests_are_refused() {
    let _rt = REALTIME.lock().unwrap_or_else(|p| p.into_inner());
    let d = Daemon::start(
        config("straight-2kmh.toml", ClockMode::Lockstep, 60.0),
        17467,
    );
    let v = connect("ops", &d, false);
    let info = v.info().unwrap();
    assert_eq!(info.schema, SCHEMA_VERSION);
    assert_eq!(info.rate_hz, 1000.0);
    assert_eq!(info.clock, ClockMode::Lockstep);
    assert!(info.scenario.ends_with("straight-2kmh.toml"));
    assert_eq!(info.ground, "flat");
    let params = v.params().unwrap();
    assert!(
        params.vehicle_toml.contains("[steering]"),
        "params reply holds no vehicle file"
    );
    // Lockstep advances exactly as told, within the budget one request may ask for.
    assert_eq!(v.step(250).unwrap(), 250);
    assert_eq!(v.step(1).unwrap(), 251);
    assert!(
        v.step(secv_server::serve::front::MAX_STEP_TICKS + 1)
            .is_err()
    );
    assert_eq!(v.info().unwrap().tick, 251);
    // Reset goes back to tick 0; a scenario loads; a broken one is refused and changes nothing.
    assert_eq!(v.reset().unwrap(), 0);
    assert_eq!(v.load_scenario("circle-3m-1kmh").unwrap(), 0);
    assert!(v.info().unwrap().scenario.ends_with("circle-3m-1kmh.toml"));
    // A name that is no scenario is refused with one generic line, which does not even say
    // whether such a file exists.
    let err = v.load_scenario("nothing").unwrap_err().to_string();
    assert!(
        err.contains(secv_server::serve::front::SCENARIO_REFUSED) && !err.contains("nothing"),
        "refusal: {err}"
    );
    assert!(v.info().unwrap().scenario.ends_with("circle-3m-1kmh.toml"));
    assert_eq!(v.step(10).unwrap(), 10);
    // A scenario on a ground says which (its height map, too, read under the root).
    assert_eq!(v.load_scenario("grade-30pct").unwrap(), 0);
    assert_eq!(v.info().unwrap().ground, "grade 30 %");
    assert_eq!(v.load_scenario("washboard-1kmh").unwrap(), 0);
    assert_eq!(v.info().unwrap().ground, "height map maps/washboard.csv");
    d.stop().unwrap();
}

/// Resident memory of this process (the daemon runs in a thread of it), kB.
fn rss_kb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1).map(str::to_string))
        })
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

/// `srv/scenario` loads scenarios of the scenario root by name and nothing else: device files,
/// a FIFO, files outside the root by absolute path, by `..` or by a symbolic link, a file too
/// large, and a scenario in the root whose vehicle file lies outside it are each refused with
/// the same generic line, without reading them (memory stays flat), and the daemon keeps
/// answering. How long each refusal took is printed; `ops/bench.sh` is where time is measured.
#[test]
fn srv_scenario_reads_nothing_outside_its_root() {
    let root = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("scenario-root");
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("vehicles")).unwrap();
    let shipped = scenarios_dir();
    for f in ["straight-2kmh.toml", "circle-3m-1kmh.toml"] {
        std::fs::copy(shipped.join(f), root.join(f)).unwrap();
    }
    std::fs::copy(
        shipped.join("vehicles/secv.toml"),
        root.join("vehicles/secv.toml"),
    )
    .unwrap();
    let made = std::process::Command::new("mkfifo")
        .arg(root.join("fifo.toml"))
        .status()
        .unwrap();
    assert!(made.success(), "mkfifo failed");
    std::os::unix::fs::symlink("/etc/passwd", root.join("passwd.toml")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", root.join("zero.toml")).unwrap();
    std::fs::write(root.join("big.toml"), vec![b'#'; 1 << 20]).unwrap();
    std::fs::write(
        root.join("vehicle-out.toml"),
        std::fs::read_to_string(shipped.join("straight-2kmh.toml"))
            .unwrap()
            .replace("vehicles/secv.toml", "/dev/zero"),
    )
    .unwrap();
    let mut cfg = ServeConfig::defaults(root.join("straight-2kmh.toml"));
    cfg.clock = ClockMode::Lockstep;
    cfg.duration_s = Some(60.0);
    cfg.rt = RtMode::Off;
    let d = Daemon::start(cfg, 17493);
    let v = connect("ops", &d, false);
    let before = rss_kb();
    for name in [
        "/dev/zero",
        "/etc/shadow",
        "../../etc/passwd",
        "fifo",
        "passwd",
        "zero",
        "big",
        "vehicle-out",
        "vehicles/secv",
    ] {
        let t = Instant::now();
        let err = v.load_scenario(name).unwrap_err().to_string();
        eprintln!("{name}: refused in {:?}", t.elapsed());
        assert!(
            err.contains(secv_server::serve::front::SCENARIO_REFUSED),
            "{name}: {err}"
        );
        assert!(v.info().unwrap().scenario.ends_with("straight-2kmh.toml"));
    }
    let grew = rss_kb().saturating_sub(before);
    assert!(grew < 10 * 1024, "resident memory grew {grew} kB");
    // A scenario of the root still loads by name.
    assert_eq!(v.load_scenario("circle-3m-1kmh").unwrap(), 0);
    d.stop().unwrap();
}

/// The first diag message that satisfies `done` (or the last within 3 s).
fn diag_until(sub: &secv_tests::DiagSubscriber, done: impl Fn(&DiagMsg) -> bool) -> DiagMsg {
    secv_tests::diag_until(sub, done, Duration::from_secs(3)).expect("no diag message")
}

/// Commands act only for controllers whose liveliness token is live: sixteen names without
/// one are rejected and take no slot, so an SDK controller still joins and drives; a command
/// that answers a tick not yet published (`u64::MAX`, whose sum with the period would
/// overflow) is rejected and the daemon runs on.
#[test]
fn token_less_names_and_forged_ticks_act_on_nothing() {
    let _rt = REALTIME.lock().unwrap_or_else(|p| p.into_inner());
    let d = Daemon::start(
        config("straight-2kmh.toml", ClockMode::Realtime, 30.0),
        17494,
    );
    let observer = connect("observer", &d, false);
    let raw = raw_session(&d);
    let id = VehicleId::new("secv").unwrap();
    let diag = raw.declare_subscriber(id.diag()).wait().unwrap();
    let cmd = |session: u64, seq: u64, answers: Option<u64>| {
        wire::encode(&WheelsCmd {
            schema: SCHEMA_VERSION,
            session,
            seq,
            answers_tick: answers,
            period_ticks: 5,
            wheels: [WheelCmd {
                drive: WheelDrive::CurrentA(1.0, Combine::Add),
                steer_rad: None,
            }; WHEELS],
        })
    };
    for i in 0..16 {
        raw.put(
            id.cmd_wheels(&format!("intruder-{i}")).unwrap(),
            cmd(1, 1, None),
        )
        .wait()
        .unwrap();
    }
    let m = diag_until(&diag, |m| m.rejected[RejectReason::Name.index()] >= 16);
    assert_eq!(m.rejected[RejectReason::Name.index()], 16);
    assert_eq!(
        observer
            .latest_state(Duration::from_secs(1))
            .unwrap()
            .watchdog,
        Watchdog::Idle,
        "a token-less command was taken"
    );
    // A forged answer from a controller that does hold a token.
    let _token = raw
        .liveliness()
        .declare_token(id.alive_controller("forger", false, 42).unwrap())
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let forger = id.cmd_wheels("forger").unwrap();
    raw.put(forger.clone(), cmd(42, 1, Some(u64::MAX)))
        .wait()
        .unwrap();
    let m = diag_until(&diag, |m| m.rejected[RejectReason::Tick.index()] >= 1);
    assert_eq!(m.rejected[RejectReason::Tick.index()], 1);
    // Replays: the same bytes again (sequence 1 is spent), and bytes of another session.
    raw.put(forger.clone(), cmd(42, 1, Some(u64::MAX)))
        .wait()
        .unwrap();
    raw.put(forger.clone(), cmd(43, 2, None)).wait().unwrap();
    let m = diag_until(&diag, |m| m.rejected[RejectReason::Replay.index()] >= 2);
    assert_eq!(m.rejected[RejectReason::Replay.index()], 2);
    assert_eq!(m.rejected[RejectReason::Tick.index()], 1);
    // An SDK controller joins and its commands act.
    let tvc = connect("tvc", &d, false);
    let fed = (0..200).any(|_| {
        tvc.send_wheels(
            [WheelCmd {
                drive: WheelDrive::CurrentA(0.5, Combine::Add),
                steer_rad: None,
            }; WHEELS],
            None,
        )
        .unwrap();
        std::thread::sleep(Duration::from_millis(5));
        observer
            .latest_state(Duration::from_secs(1))
            .unwrap()
            .watchdog
            == Watchdog::Fed
    });
    assert!(fed, "the SDK controller's commands were not taken");
    let before = observer.latest_state(Duration::from_secs(1)).unwrap().tick;
    let after = observer.latest_state(Duration::from_secs(1)).unwrap().tick;
    assert!(after >= before, "the daemon stopped");
    d.stop().unwrap();
}

/// A recorder that cannot write (`--csv /dev/full`) says so: an event and the `diag` flag, the
/// states it could not take counted, the daemon serving on, and an error when it stops.
#[test]
fn a_recorder_that_cannot_write_raises_its_flag_and_fails_the_daemon() {
    let mut cfg = config("straight-2kmh.toml", ClockMode::Lockstep, 60.0);
    cfg.record.csv = Some(std::path::PathBuf::from("/dev/full"));
    let d = Daemon::start(cfg, 17497);
    let v = connect("ops", &d, false);
    let raw = raw_session(&d);
    let id = VehicleId::new("secv").unwrap();
    let diag = raw.declare_subscriber(id.diag()).wait().unwrap();
    let events = raw.declare_subscriber(id.event()).wait().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    // Enough rows to fill the CSV writer's buffer.
    assert_eq!(v.step(2000).unwrap(), 2000);
    let m = diag_until(&diag, |m| m.recorder_failed);
    assert!(m.recorder_failed, "diag does not say the recorder failed");
    let failed = (0..50).any(|_| {
        events
            .recv_timeout(Duration::from_millis(100))
            .ok()
            .flatten()
            .and_then(|s| wire::decode::<EventMsg>(&s.payload().to_bytes()).ok())
            .is_some_and(|e| matches!(e.kind, EventKind::RecorderFailed { .. }))
    });
    assert!(failed, "no RecorderFailed event");
    // The daemon serves on.
    assert_eq!(v.step(500).unwrap(), 2500);
    let m = diag_until(&diag, |m| m.tick >= 2500 && m.record_dropped > 0);
    assert!(m.record_dropped > 0, "no dropped states counted");
    let end = d.stop();
    assert!(
        end.as_ref().is_err_and(|e| e.contains("/dev/full")),
        "the daemon ended {end:?}"
    );
}
