//! A fleet served over Zenoh: each vehicle in its own key space, one commanded by its
//! controller while the others stand, every vehicle's state at the fleet's rate, and the fleet's
//! poses in one message.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::Duration;

use secv_client::Vehicle;
use secv_schemas::keys::VehicleId;
use secv_schemas::wire::{
    self, FleetPosesMsg, FleetStatesMsg, SpeedCmd, StateMsg, WireSteeringMode,
};
use secv_server::serve::rt::RtMode;
use secv_server::serve::{ServeConfig, Stopper};
use secv_tests::{client, scenarios_dir};
use zenoh::Wait;

/// A fleet daemon serving `cfg` on a thread of its own, and what stops it.
fn serve(
    cfg: ServeConfig,
) -> (
    Stopper,
    std::thread::JoinHandle<anyhow::Result<secv_server::serve::fleet::FleetServeSummary>>,
) {
    let stopper = Stopper::polled();
    let stop = stopper.clone();
    let daemon = std::thread::spawn(move || secv_server::serve::fleet::serve_fleet(&cfg, &stop));
    (stopper, daemon)
}

#[test]
fn a_served_fleet_gives_each_vehicle_its_own_keys() {
    let _rt = secv_tests::REALTIME
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    let endpoint = "tcp/127.0.0.1:17585";
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("convoy-4-dlc-2kmh.toml"));
    cfg.listen = endpoint.into();
    cfg.rt = RtMode::Off;
    cfg.duration_s = Some(60.0);
    let (stopper, daemon) = serve(cfg);

    let f1 = Vehicle::connect(&client("platoon-f1", endpoint, false), "f1").unwrap();
    f1.wait_for_server(Duration::from_secs(10)).unwrap();
    // Each vehicle's `srv/info` names it and lists the fleet.
    let info = f1.info().unwrap();
    assert_eq!(info.vehicle_id, "f1");
    assert_eq!(info.vehicles, ["lead", "f1", "f2", "f3"]);
    assert_eq!(info.rate_hz, 1000.0);
    let watch = zenoh::open(client("observer", endpoint, false).zenoh().unwrap())
        .wait()
        .unwrap();
    let f2_states = watch
        .declare_subscriber(VehicleId::new("f2").unwrap().state())
        .wait()
        .unwrap();
    let poses = watch
        .declare_subscriber(VehicleId::fleet_poses())
        .wait()
        .unwrap();
    let batches = watch
        .declare_subscriber(VehicleId::fleet_states())
        .wait()
        .unwrap();
    let first = f1.recv_state(Duration::from_secs(5)).unwrap();
    // f1 driven at 0.5 m/s for 3 s of simulated time (a command every 50 ms, inside the 100 ms
    // watchdog); nothing commands f2.
    let mut last = first;
    while last.tick < first.tick + 3000 {
        f1.send_driver(
            SpeedCmd::TargetMps(0.5),
            0.0,
            WireSteeringMode::FrontTwoAxle,
            None,
        )
        .unwrap();
        std::thread::sleep(Duration::from_millis(50));
        while let Some(s) = f1.try_state().unwrap() {
            last = s;
        }
    }
    let moved = last.position_m[0] - first.position_m[0];
    assert!(moved > 0.5, "f1 moved {moved} m under its controller");
    // f2's states: at the fleet's 100 Hz, standing where it started.
    let mut f2: Vec<StateMsg> = Vec::new();
    while let Ok(Some(s)) = f2_states.try_recv() {
        f2.push(wire::decode(&s.payload().to_bytes()).unwrap());
    }
    assert!(f2.len() > 100, "{} states of f2", f2.len());
    // Every 10th tick; a publisher starved past its ring's 80 ms (this program runs other
    // tests beside it) skips some, never sends another tick's.
    let gaps: Vec<u64> = f2.windows(2).map(|w| w[1].tick - w[0].tick).collect();
    assert!(gaps.iter().all(|g| g % 10 == 0 && *g > 0), "{gaps:?}");
    let tens = gaps.iter().filter(|&&g| g == 10).count();
    assert!(
        tens * 10 >= gaps.len() * 9,
        "{tens} of {} gaps are 10 ticks",
        gaps.len()
    );
    let x2 = f2.last().unwrap().position_m[0];
    assert!((x2 - (-2.2)).abs() < 0.01, "f2 stands at -2.2 m: {x2}");
    // The fleet's states in one message a period: every vehicle of one tick, in the fleet's
    // order, f2's the very state its own key carried for that tick.
    let mut batch: Vec<FleetStatesMsg> = Vec::new();
    while let Ok(Some(s)) = batches.try_recv() {
        batch.push(wire::decode(&s.payload().to_bytes()).unwrap());
    }
    assert!(batch.len() > 100, "{} batches", batch.len());
    let mut same = 0;
    for b in &batch {
        assert_eq!(b.ids, ["lead", "f1", "f2", "f3"]);
        assert_eq!(b.states.len(), 4);
        assert!(b.states.iter().all(|s| s.tick == b.tick), "one tick");
        if let Some(own) = f2.iter().find(|s| s.tick == b.tick) {
            assert_eq!(own, &b.states[2], "f2 at tick {}", b.tick);
            same += 1;
        }
    }
    assert!(same > 100, "{same} of f2's states met in the batches");
    // The fleet's poses: every vehicle, in the fleet's order.
    let p: FleetPosesMsg = wire::decode(
        &poses
            .recv_timeout(Duration::from_secs(2))
            .unwrap()
            .unwrap()
            .payload()
            .to_bytes(),
    )
    .unwrap();
    let ids: Vec<&str> = p.poses.iter().map(|v| v.id.as_str()).collect();
    assert_eq!(ids, ["lead", "f1", "f2", "f3"]);
    stopper.stop("the test is done");
    let summary = daemon.join().unwrap().unwrap();
    assert_eq!(summary.vehicles, 4);
    assert!(summary.states_published > 4 * 300);
    assert!(summary.states_dropped * 10 < summary.states_published);
    // Each vehicle's own key is put only while someone subscribes to it: f1 (its controller)
    // and f2 (the observer), not the leader or f3.
    assert!(
        summary.vehicle_states_put * 10 < summary.states_published * 6,
        "{} of {} put on the vehicles' own keys",
        summary.vehicle_states_put,
        summary.states_published
    );
    assert!(summary.vehicle_states_put * 10 > summary.states_published * 4);
}

#[test]
fn the_platoon_follows_its_leader_over_zenoh() {
    let _rt = secv_tests::REALTIME
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fleet-platoon");
    std::fs::create_dir_all(&dir).unwrap();
    // The convoy's layout on a straight, its leader external too: it stands braked until this
    // test drives it, once every follower is under its controller's commands, so that the
    // platoon starts as the in-process report's does however long joining takes.
    let vehicle = scenarios_dir().join("vehicles/secv-corrected.toml");
    let mut text = format!(
        "vehicle = \"{}\"\nduration_s = 30.0\n[road]\nmu = 0.8\n[maneuver]\nkind = \"straight\"\n\
         length_m = 30.0\n[driver]\nspeed_kmh = 2.0\n",
        vehicle.display()
    );
    for (id, x) in [("lead", 0.0), ("f1", -1.1), ("f2", -2.2), ("f3", -3.3)] {
        text.push_str(&format!(
            "[[fleet]]\nid = \"{id}\"\nstart = [{x}, 0.0, 0.0]\nexternal = true\n"
        ));
    }
    let file = dir.join("platoon.toml");
    std::fs::write(&file, text).unwrap();
    let endpoint = "tcp/127.0.0.1:17586";
    let mut cfg = ServeConfig::defaults(file);
    cfg.listen = endpoint.into();
    cfg.rt = RtMode::Off;
    cfg.duration_s = Some(30.0);
    let (stopper, daemon) = serve(cfg);
    let lead = Vehicle::connect(&client("driver-lead", endpoint, false), "lead").unwrap();
    lead.wait_for_server(Duration::from_secs(10)).unwrap();
    let watch = zenoh::open(client("observer", endpoint, false).zenoh().unwrap())
        .wait()
        .unwrap();
    let followers: Vec<_> = ["f1", "f2", "f3"]
        .iter()
        .map(|id| {
            watch
                .declare_subscriber(VehicleId::new(id).unwrap().state())
                .wait()
                .unwrap()
        })
        .collect();
    // The leader runs until tick 8000.
    const UNTIL: u64 = 8000;
    let platoon = std::thread::spawn(move || {
        secv_client::platoon::run_platoon(&secv_client::platoon::PlatoonRun {
            connect: endpoint.into(),
            zenoh_config: None,
            leader: "lead".into(),
            followers: vec!["f1".into(), "f2".into(), "f3".into()],
            gains: secv_client::platoon::PlatoonGains::default(),
            until_tick: Some(UNTIL),
            timeout: Duration::from_secs(10),
        })
    });
    // Every follower under its controller's commands (its watchdog fed) before the leader
    // moves.
    for f in &followers {
        loop {
            // (A guard against a hang, not a timing window.)
            let s = f.recv_timeout(Duration::from_secs(20)).unwrap().unwrap();
            let m: StateMsg = wire::decode(&s.payload().to_bytes()).unwrap();
            if m.watchdog == secv_schemas::wire::Watchdog::Fed {
                break;
            }
        }
    }
    // The leader's target speed ramps to 0.5 m/s at the built-in driver's 0.5 m/s² (a step
    // would be another test: the followers' gap opens by decimetres behind it).
    let mut tick = 0;
    let mut started: Option<u64> = None;
    while tick < UNTIL {
        let since_s = started.map_or(0.0, |t0| (tick - t0) as f64 / 1000.0);
        let target = (0.5 * since_s).min(0.5);
        lead.send_driver(
            SpeedCmd::TargetMps(target),
            0.0,
            WireSteeringMode::FrontTwoAxle,
            None,
        )
        .unwrap();
        std::thread::sleep(Duration::from_millis(20));
        while let Some(s) = lead.try_state().unwrap() {
            tick = s.tick;
            started.get_or_insert(s.tick);
        }
    }
    let r = platoon.join().unwrap().unwrap();
    stopper.stop("the test is done");
    daemon.join().unwrap().unwrap();
    let driven_s = (UNTIL - started.unwrap()) as f64 / 1000.0;
    assert!(r.last_tick >= UNTIL);
    assert!(r.commands > 3 * 200, "{} commands", r.commands);
    for k in 0..3 {
        // Each came along behind the leader (for however long it drove: at least the 0.25 m
        // the first second of its speed ramp gives), never closer than most of its standstill distance,
        // its spacing error within centimetres (the report's straight start: 18-20 mm; the
        // bound leaves room for a watchdog trip of a follower whose controller this loaded
        // test program starves for 100 ms).
        assert!(
            r.driven_m[k] > 0.2,
            "f{}: {} m in {driven_s} s",
            k + 1,
            r.driven_m[k]
        );
        assert!(
            r.min_distance_m[k] > 0.2,
            "f{}: {} m",
            k + 1,
            r.min_distance_m[k]
        );
        assert!(
            r.peak_spacing_error_m[k] < 0.15,
            "f{}: {} m",
            k + 1,
            r.peak_spacing_error_m[k]
        );
    }
}

#[test]
fn a_served_fleets_collision_is_an_event_on_both_vehicles() {
    let _rt = secv_tests::REALTIME
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fleet-collision");
    std::fs::create_dir_all(&dir).unwrap();
    // A vehicle driven at 4 km/h into one that stands braked 1.5 m ahead of it.
    let vehicle = scenarios_dir().join("vehicles/secv-corrected.toml");
    let text = format!(
        "vehicle = \"{}\"\nduration_s = 30.0\n[road]\nmu = 0.8\n[maneuver]\nkind = \"straight\"\n\
         length_m = 30.0\n[driver]\nspeed_kmh = 4.0\n[[fleet]]\nid = \"hitter\"\n[[fleet]]\n\
         id = \"standing\"\nstart = [1.5, 0.0, 0.0]\nexternal = true\n",
        vehicle.display()
    );
    let file = dir.join("rear-end.toml");
    std::fs::write(&file, text).unwrap();
    let endpoint = "tcp/127.0.0.1:17587";
    let mut cfg = ServeConfig::defaults(file);
    cfg.listen = endpoint.into();
    cfg.rt = RtMode::Off;
    cfg.duration_s = Some(30.0);
    let watch = zenoh::open(client("observer", endpoint, false).zenoh().unwrap())
        .wait()
        .unwrap();
    let (stopper, daemon) = serve(cfg);
    let events = |id: &str| {
        watch
            .declare_subscriber(VehicleId::new(id).unwrap().event())
            .wait()
            .unwrap()
    };
    let (hitter, standing) = (events("hitter"), events("standing"));
    let collision = |sub: &zenoh::pubsub::Subscriber<
        zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>,
    >| {
        loop {
            // (A guard against a hang: the collision comes some 1.7 s of simulated time in.)
            let s = sub.recv_timeout(Duration::from_secs(10)).unwrap().unwrap();
            let m: secv_schemas::wire::EventMsg = wire::decode(&s.payload().to_bytes()).unwrap();
            if let secv_schemas::wire::EventKind::Collision { with } = m.kind {
                return (with, m.tick);
            }
        }
    };
    let (a, ta) = collision(&hitter);
    let (b, tb) = collision(&standing);
    stopper.stop("the test is done");
    let summary = daemon.join().unwrap().unwrap();
    assert_eq!((a.as_str(), b.as_str()), ("standing", "hitter"));
    assert_eq!(ta, tb);
    assert!(
        ta > 500,
        "collided at tick {ta}, before the hitter reached it"
    );
    assert_eq!(summary.collisions, 1);
}

#[test]
fn a_lockstep_fleet_gives_the_offline_fleets_bytes() {
    use secv_schemas::wire::{ClockMode, DriverCmd};
    use secv_server::sim::StepConfig;
    use secv_server::sim::check::{self, Limits};
    use secv_server::sim::fleet::{Fleet, fleet_world_of};
    let scenario = scenarios_dir().join("convoy-4-dlc-2kmh.toml");
    let endpoint = "tcp/127.0.0.1:17588";
    let mut cfg = ServeConfig::defaults(scenario.clone());
    cfg.listen = endpoint.into();
    cfg.rt = RtMode::Off;
    cfg.clock = ClockMode::Lockstep;
    let (stopper, daemon) = serve(cfg);
    let watch = zenoh::open(client("observer", endpoint, false).zenoh().unwrap())
        .wait()
        .unwrap();
    // Room for every batch of the run (a full channel would hold up this session's reception).
    let batches = watch
        .declare_subscriber(VehicleId::fleet_states())
        .with(zenoh::handlers::FifoChannel::new(8192))
        .wait()
        .unwrap();
    // f1's controller, in lockstep: it answers every state of f1 with the same command; until it
    // joins, the fleet waits at tick 0.
    let f1 = Vehicle::connect(&client("lockstep-f1", endpoint, true), "f1").unwrap();
    f1.wait_for_server(Duration::from_secs(10)).unwrap();
    assert_eq!(f1.info().unwrap().clock, ClockMode::Lockstep);
    let (speed, steer, mode) = (
        SpeedCmd::TargetMps(0.4),
        0.05,
        WireSteeringMode::FrontTwoAxle,
    );
    let last = 1500;
    loop {
        let s = f1.recv_state(Duration::from_secs(10)).unwrap();
        if s.tick >= last {
            break;
        }
        f1.send_driver(speed, steer, mode, Some(s.tick)).unwrap();
    }
    stopper.stop("the test is done");
    daemon.join().unwrap().unwrap();
    // Each tick's batch (a waiting fleet sends its states again: the same ones).
    let mut served: std::collections::BTreeMap<u64, FleetStatesMsg> = Default::default();
    while let Ok(Some(s)) = batches.try_recv() {
        let b: FleetStatesMsg = wire::decode(&s.payload().to_bytes()).unwrap();
        if let Some(seen) = served.get(&b.tick) {
            assert_eq!(seen, &b, "tick {} sent twice, differently", b.tick);
        }
        served.insert(b.tick, b);
    }
    assert!(
        (0..=last).all(|k| served.contains_key(&k)),
        "every tick's batch, 0 to {last}: {} of them",
        served.len()
    );
    // The same fleet offline, f1 given the same command before every step from tick 0 (the
    // first it answered), as the daemon applied it once the answer came.
    let mut fleet = Fleet::from_world(
        &fleet_world_of(&scenario).unwrap(),
        StepConfig::SECV_1KHZ,
        1,
    )
    .unwrap();
    let lim = Limits::of(fleet.sims()[1].vehicle().params());
    let bytes = wire::encode(&DriverCmd {
        schema: secv_schemas::SCHEMA_VERSION,
        session: 1,
        seq: 1,
        answers_tick: None,
        period_ticks: 1,
        speed,
        steering_wheel_rad: steer,
        mode,
    });
    let cmd = check::driver(&bytes, &lim).unwrap().cmd;
    for k in 0..=last {
        let states: Vec<StateMsg> = fleet.sims().iter().map(|s| s.state_msg()).collect();
        let b = &served[&k];
        for (v, (ours, theirs)) in states.iter().zip(&b.states).enumerate() {
            assert!(
                wire::encode(ours) == wire::encode(theirs),
                "vehicle {} at tick {k}: other bytes",
                b.ids[v]
            );
        }
        let _ = fleet.sim_mut(1).unwrap().accept(0, &cmd);
        fleet.step();
    }
    let moved = served[&last].states[1].position_m[0] - served[&0].states[1].position_m[0];
    assert!(moved > 0.3, "f1 moved {moved} m under its controller");
}

#[test]
fn a_served_fleets_tape_replays_to_the_same_csv_bytes() {
    let _rt = secv_tests::REALTIME
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("fleet-tape");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let (served_csv, replayed_csv, tape) =
        (dir.join("served"), dir.join("replayed"), dir.join("t.tape"));
    let endpoint = "tcp/127.0.0.1:17589";
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("convoy-4-dlc-2kmh.toml"));
    cfg.listen = endpoint.into();
    cfg.rt = RtMode::Off;
    cfg.duration_s = Some(60.0);
    cfg.record.csv = Some(served_csv.clone());
    cfg.record.tape = Some(tape.clone());
    let (stopper, daemon) = serve(cfg);
    // f1 steered to and fro in real time for 2 s of its states, then its controller leaves (and
    // the watchdog brings it to a stop); the leader drives the course meanwhile.
    {
        let f1 = Vehicle::connect(&client("platoon-f1", endpoint, false), "f1").unwrap();
        f1.wait_for_server(Duration::from_secs(10)).unwrap();
        let first = f1.recv_state(Duration::from_secs(5)).unwrap();
        let mut last = first;
        let mut k = 0u32;
        while last.tick < first.tick + 2000 {
            let steer = 0.2 * f64::from(k % 7) - 0.6;
            f1.send_driver(
                SpeedCmd::TargetMps(0.5),
                steer,
                WireSteeringMode::FrontTwoAxle,
                None,
            )
            .unwrap();
            k += 1;
            std::thread::sleep(Duration::from_millis(20));
            while let Some(s) = f1.try_state().unwrap() {
                last = s;
            }
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    stopper.stop("the test is done");
    let summary = daemon.join().unwrap().unwrap();
    assert_eq!((summary.tape_dropped, summary.record_dropped), (0, 0));
    let r = secv_server::replay::replay(&secv_server::replay::ReplayOptions {
        tape: tape.clone(),
        record: secv_server::record::RecordConfig {
            csv: Some(replayed_csv.clone()),
            ..Default::default()
        },
        ..Default::default()
    })
    .unwrap();
    assert!(r.commands > 40, "{} commands on the tape", r.commands);
    assert_eq!(r.refused, 0);
    assert!(r.ended_cleanly);
    for id in ["lead", "f1", "f2", "f3"] {
        let name = format!("{id}.csv");
        let (a, b) = (
            std::fs::read(served_csv.join(&name)).unwrap(),
            std::fs::read(replayed_csv.join(&name)).unwrap(),
        );
        assert!(a.len() > 100_000, "{name}: {} bytes served", a.len());
        assert!(
            a == b,
            "{name}: the replay's CSV differs from the served one"
        );
    }
    // The MCAP export of the tape: a topic per vehicle, every tick's state on each, and f1's
    // commands on f1's alone.
    let e = secv_server::export::export_mcap(&tape, &dir.join("t.mcap")).unwrap();
    let count = |t: &str| e.messages.get(t).copied().unwrap_or(0);
    for id in ["lead", "f1", "f2", "f3"] {
        assert_eq!(count(&format!("/secv/{id}/state")), r.ticks, "{id}");
        assert_eq!(count(&format!("/secv/{id}/pose")), r.ticks, "{id}");
    }
    assert_eq!(count("/secv/f1/cmd/driver"), r.commands);
    assert_eq!(
        count("/secv/lead/cmd/driver") + count("/secv/f2/cmd/driver"),
        0
    );
    assert_eq!(
        count("/secv/f1/event"),
        2,
        "f1's controller joined and left"
    );
    // Read back by the `mcap` Python package (not secv's writer).
    let read = std::process::Command::new(secv_tests::venv_tool("python3"))
        .arg(std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("python/mcap_counts.py"))
        .arg(dir.join("t.mcap"))
        .output()
        .unwrap();
    assert!(
        read.status.success(),
        ".venv/bin/python3 mcap_counts.py (run ops/setup.sh): {}",
        String::from_utf8_lossy(&read.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
    for (topic, &n) in e.messages.iter().filter(|(_, n)| **n > 0) {
        assert_eq!(read[topic]["count"], n, "{topic}");
        assert_eq!(read[topic]["json"], true, "{topic}");
    }
}

/// A lockstep member of one vehicle that never answers holds the fleet back only until the
/// silence limit: then it leaves lockstep with an event on its vehicle's key, and the fleet
/// runs on with the member of another vehicle that answers.
#[test]
fn a_silent_lockstep_member_of_a_fleet_leaves_lockstep() {
    use secv_schemas::wire::ClockMode;
    let endpoint = "tcp/127.0.0.1:17592";
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("convoy-4-dlc-2kmh.toml"));
    cfg.listen = endpoint.into();
    cfg.rt = RtMode::Off;
    cfg.clock = ClockMode::Lockstep;
    cfg.lockstep_silence_ms = 300.0;
    let (stopper, daemon) = serve(cfg);
    let watch = zenoh::open(client("observer", endpoint, false).zenoh().unwrap())
        .wait()
        .unwrap();
    let f2 = VehicleId::new("f2").unwrap();
    let events = watch.declare_subscriber(f2.event()).wait().unwrap();
    let f1 = Vehicle::connect(&client("lockstep-f1", endpoint, true), "f1").unwrap();
    f1.wait_for_server(Duration::from_secs(10)).unwrap();
    // (Bounded: a fleet held back sends the same state again every 200 ms; 25 of them in a
    // row, 5 s, is a fleet held for ever.)
    let answer = |until: u64| {
        let (mut last, mut again) = (u64::MAX, 0);
        loop {
            let s = f1.recv_state(Duration::from_secs(10)).unwrap();
            if s.tick >= until {
                return s.tick;
            }
            again = if s.tick == last { again + 1 } else { 0 };
            last = s.tick;
            assert!(again < 25, "the fleet is held at tick {last}");
            f1.send_driver(
                SpeedCmd::TargetMps(0.3),
                0.0,
                WireSteeringMode::FrontTwoAxle,
                Some(s.tick),
            )
            .unwrap();
        }
    };
    // f1 alone: the fleet steps with its answers.
    answer(100);
    // A member of f2 that only declares its token; f1 pauses so that it has joined before the
    // fleet's next tick (a member nobody waits for may take as long as it likes).
    let _silent = watch
        .liveliness()
        .declare_token(f2.alive_controller("silent", true, 99).unwrap())
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    // f1 answers again: the fleet waits for the silent member, for 300 ms, then runs on.
    let reached = answer(600);
    assert!(reached >= 600);
    assert_eq!(
        secv_tests::lockstep_left(&events).as_deref(),
        Some("silent")
    );
    stopper.stop("the test is done");
    daemon.join().unwrap().unwrap();
}
