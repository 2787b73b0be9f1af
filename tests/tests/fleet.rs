//! A fleet served over Zenoh: each vehicle in its own key space, one commanded by its
//! controller while the others stand, every vehicle's state at the fleet's rate, and the fleet's
//! poses in one message.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::Duration;

use secv_client::Vehicle;
use secv_schemas::keys::VehicleId;
use secv_schemas::wire::{self, FleetPosesMsg, SpeedCmd, StateMsg, WireSteeringMode};
use secv_server::serve::rt::RtMode;
use secv_server::serve::{ServeConfig, Stopper};
use secv_tests::{client, scenarios_dir};
use zenoh::Wait;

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
    let stopper = Stopper::polled();
    let stop = stopper.clone();
    let daemon = std::thread::spawn(move || secv_server::serve::fleet::serve_fleet(&cfg, &stop));

    let f1 = Vehicle::connect(&client("platoon-f1", endpoint, false), "f1").unwrap();
    f1.wait_for_server(Duration::from_secs(10)).unwrap();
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
    for w in f2.windows(2) {
        assert_eq!(w[1].tick - w[0].tick, 10, "f2's states are every 10th tick");
    }
    let x2 = f2.last().unwrap().position_m[0];
    assert!((x2 - (-2.2)).abs() < 0.01, "f2 stands at -2.2 m: {x2}");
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
    assert_eq!(summary.states_dropped, 0);
}

#[test]
fn the_platoon_follows_its_leader_over_zenoh() {
    let _rt = secv_tests::REALTIME
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    let endpoint = "tcp/127.0.0.1:17586";
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("convoy-4-dlc-2kmh.toml"));
    cfg.listen = endpoint.into();
    cfg.rt = RtMode::Off;
    cfg.duration_s = Some(30.0);
    let stopper = Stopper::polled();
    let stop = stopper.clone();
    let daemon = std::thread::spawn(move || secv_server::serve::fleet::serve_fleet(&cfg, &stop));
    let run = secv_client::platoon::PlatoonRun {
        connect: endpoint.into(),
        zenoh_config: None,
        leader: "lead".into(),
        followers: vec!["f1".into(), "f2".into(), "f3".into()],
        gains: secv_client::platoon::PlatoonGains::default(),
        // 5 s of the leader's run: its speed ramp, passed down the column.
        until_tick: Some(5000),
        timeout: Duration::from_secs(10),
    };
    let r = secv_client::platoon::run_platoon(&run).unwrap();
    stopper.stop("the test is done");
    daemon.join().unwrap().unwrap();
    assert!(r.last_tick >= 5000);
    assert!(r.commands > 3 * 300, "{} commands", r.commands);
    // The leader's built-in driver starts with the daemon, before the followers have joined
    // (by as long as connecting takes: 0.3-2 s seen), so a follower may start behind and catch
    // up: the bounds hold for any start. (The figures of a start at tick 0 are the convoy
    // report's, in process.)
    for k in 0..3 {
        assert!(r.driven_m[k] > 0.3, "f{}: {} m", k + 1, r.driven_m[k]);
        assert!(
            r.min_distance_m[k] > 0.2,
            "f{}: {} m",
            k + 1,
            r.min_distance_m[k]
        );
        assert!(
            r.peak_spacing_error_m[k] < 0.5,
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
    let stopper = Stopper::polled();
    let stop = stopper.clone();
    let daemon = std::thread::spawn(move || secv_server::serve::fleet::serve_fleet(&cfg, &stop));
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
