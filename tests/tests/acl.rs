//! The shipped access-control configurations over loopback: with `ops/zenoh/daemon-usrpwd.json5`
//! (user names and passwords) and with `ops/zenoh/daemon-mtls.json5` (mutual TLS, certificates of
//! `ops/make-test-certs.sh`) only authenticated peers act, each within its role. An unauthenticated session's driver
//! command, `srv/reset`, `srv/scenario` and `alive/lockstep/x` token change nothing (it cannot
//! complete the handshake); an authenticated observer's driver command and reset are denied by
//! the access control; an authenticated operator steps the daemon and an authenticated
//! controller drives it.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::time::Duration;

use secv_client::Vehicle;
use secv_schemas::SCHEMA_VERSION;
use secv_schemas::keys::{Service, VehicleId};
use secv_schemas::vehicle::WHEELS;
use secv_schemas::wire::{
    self, ClockMode, Combine, Denial, DriverCmd, SpeedCmd, Watchdog, WheelCmd, WheelDrive,
    WheelsCmd, WireSteeringMode,
};
use secv_server::serve::ServeConfig;
use secv_server::serve::rt::RtMode;
use secv_tests::{Daemon, client, scenarios_dir};
use zenoh::Wait;

fn ops() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../ops/zenoh")
}

/// The shipped daemon configuration with a dictionary of test users in `dir`.
fn daemon_config(dir: &Path) -> PathBuf {
    let dict = dir.join("credentials.txt");
    std::fs::write(
        &dict,
        "driver:pw-driver\ntvc:pw-tvc\nobserver:pw-observer\noperator:pw-operator\n\
         platoon-car3:pw-car3\nplatoon-car4:pw-car4\n",
    )
    .unwrap();
    let text = std::fs::read_to_string(ops().join("daemon-usrpwd.json5"))
        .unwrap()
        .replace("/etc/secv/credentials.txt", dict.to_str().unwrap());
    let f = dir.join("daemon.json5");
    std::fs::write(&f, text).unwrap();
    f
}

/// The shipped peer configuration for `user`.
fn peer_config(dir: &Path, user: &str, password: &str) -> PathBuf {
    let text = std::fs::read_to_string(ops().join("peer-usrpwd.json5"))
        .unwrap()
        .replace("CHANGE-ME-user", user)
        .replace("CHANGE-ME-password", password);
    let f = dir.join(format!("{user}.json5"));
    std::fs::write(&f, text).unwrap();
    f
}

fn joined(name: &str, endpoint: &str, zenoh_config: PathBuf) -> Vehicle {
    joined_to("secv", name, endpoint, zenoh_config)
}

fn joined_to(vehicle: &str, name: &str, endpoint: &str, zenoh_config: PathBuf) -> Vehicle {
    let mut c = client(name, endpoint, false);
    c.zenoh_config = Some(zenoh_config);
    let v = Vehicle::connect(&c, vehicle).unwrap();
    v.wait_for_server(Duration::from_secs(10)).unwrap();
    v
}

/// The first state at or after `tick` (states travel apart from the step's reply).
fn state_at(v: &Vehicle, tick: u64) -> secv_schemas::wire::StateMsg {
    loop {
        let s = v.recv_state(Duration::from_secs(2)).unwrap();
        if s.tick >= tick {
            return s;
        }
    }
}

/// The roles of the shipped access control, whichever way peers authenticate: `daemon` is the
/// daemon's configuration, `endpoint` its loopback endpoint, `peer` a role's configuration.
fn roles_hold(daemon: PathBuf, endpoint: &str, peer: &dyn Fn(&str) -> PathBuf) {
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("straight-2kmh.toml"));
    cfg.clock = ClockMode::Lockstep;
    cfg.duration_s = Some(60.0);
    cfg.rt = RtMode::Off;
    cfg.zenoh_config = Some(daemon);
    // The program's log, whose gate counts the access control's denials (as the daemon's does).
    secv_server::serve::log::init();
    let d = Daemon::start_on(cfg, endpoint);
    let operator = joined("operator", &d.endpoint, peer("operator"));
    assert_eq!(operator.step(50).unwrap(), 50);

    // An unauthenticated peer: a driver command, a reset, a scenario swap and a lockstep token
    // that would hold the daemon still if it counted.
    let id = VehicleId::new("secv").unwrap();
    let plain = client("intruder", &d.endpoint, false).zenoh().unwrap();
    let intruder = zenoh::open(plain).wait().unwrap();
    let _token = intruder
        .liveliness()
        .declare_token(id.alive_controller("x", true, 1).unwrap())
        .wait()
        .unwrap();
    intruder
        .put(
            id.cmd_driver("x").unwrap(),
            wire::encode(&DriverCmd {
                schema: SCHEMA_VERSION,
                session: 1,
                seq: 1,
                answers_tick: None,
                period_ticks: 1,
                speed: SpeedCmd::TargetMps(2.0),
                steering_wheel_rad: 1.0,
                mode: WireSteeringMode::FrontTwoAxle,
            }),
        )
        .wait()
        .unwrap();
    for s in [Service::Reset, Service::Scenario] {
        let replies = intruder
            .get(id.srv(s))
            .timeout(Duration::from_millis(500))
            .wait()
            .unwrap();
        assert!(
            replies
                .recv_timeout(Duration::from_secs(2))
                .ok()
                .flatten()
                .is_none(),
            "the daemon answered an unauthenticated {s}"
        );
    }
    // An authenticated observer, whose role is to watch: its driver command (under a name it
    // holds a token for) and its reset are denied by the access control.
    let observer = joined("observer", &d.endpoint, peer("observer"));
    observer
        .send_driver(
            SpeedCmd::TargetMps(2.0),
            1.0,
            WireSteeringMode::FrontTwoAxle,
            None,
        )
        .unwrap();
    assert!(observer.reset().is_err(), "an observer reset the daemon");
    std::thread::sleep(Duration::from_millis(300));
    // Nothing changed: no reset (the tick goes on from 50), no member to wait for (the step
    // completes), no driver command (the watchdog is idle).
    assert_eq!(operator.step(50).unwrap(), 100);
    let s = state_at(&operator, 100);
    assert_eq!(s.tick, 100);
    assert_eq!(
        s.watchdog,
        Watchdog::Idle,
        "a command from outside its role acted"
    );

    // An authenticated controller drives.
    let driver = joined("driver", &d.endpoint, peer("driver"));
    driver
        .send_driver(
            SpeedCmd::TargetMps(0.5),
            0.0,
            WireSteeringMode::FrontTwoAxle,
            None,
        )
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(operator.step(10).unwrap(), 110);
    let s = state_at(&operator, 110);
    assert_eq!(
        s.watchdog,
        Watchdog::Fed,
        "the authenticated driver did not act"
    );

    // Impersonation: the authenticated controller `tvc` writes a wheels override on the key of
    // `driver` (with the session nonce driver's token shows everyone), and declares a token
    // under driver's name; under its own key it sends a command that says nothing of driver.
    // None of it touches driver's commands: every wheel keeps the powertrain's one current.
    let session_of = |user: &str| {
        let mut c = client(user, &d.endpoint, false);
        c.zenoh_config = Some(peer(user));
        zenoh::open(c.zenoh().unwrap()).wait().unwrap()
    };
    let watch = session_of("observer");
    let diag = watch.declare_subscriber(id.diag()).wait().unwrap();
    let before = secv_tests::diag_until(&diag, |_| true, Duration::from_secs(3)).unwrap();
    let tvc = session_of("tvc");
    let _stolen = tvc
        .liveliness()
        .declare_token(id.alive_controller("driver", false, 7).unwrap())
        .wait()
        .unwrap();
    let hijack = |session: u64, seq: u64| {
        wire::encode(&WheelsCmd {
            schema: SCHEMA_VERSION,
            session,
            seq,
            answers_tick: None,
            period_ticks: 1,
            wheels: [WheelCmd {
                drive: WheelDrive::CurrentA(-5.0, Combine::Override),
                steer_rad: Some(0.3),
            }; WHEELS],
        })
    };
    std::thread::sleep(Duration::from_millis(200));
    // With driver's session (seen on its token) and with the stolen token's.
    for k in 0..10 {
        for session in [driver.session_nonce(), 7] {
            tvc.put(
                id.cmd_wheels("driver").unwrap(),
                hijack(session, 1_000_000 + k),
            )
            .wait()
            .unwrap();
        }
    }
    // driver's own commands still act: its new steering-wheel angle is taken.
    driver
        .send_driver(
            SpeedCmd::TargetMps(0.5),
            0.25,
            WireSteeringMode::FrontTwoAxle,
            None,
        )
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(operator.step(10).unwrap(), 120);
    let s = state_at(&operator, 120);
    assert!(
        s.watchdog == Watchdog::Fed && (s.steering_wheel_rad - 0.25).abs() < 1e-9,
        "driver's own command did not act: {:?} {}",
        s.watchdog,
        s.steering_wheel_rad
    );
    for w in &s.wheels {
        assert!(
            (w.current_a - s.wheels[0].current_a).abs() < 1e-9 && w.steer_rad.abs() < 0.2,
            "tvc's command on driver's key acted: {w:?}"
        );
    }
    // The access control's refusals are counted in diag.
    let after = secv_tests::diag_until(
        &diag,
        |m| m.denied[Denial::Acl.index()] > before.denied[Denial::Acl.index()],
        Duration::from_secs(5),
    );
    let acl = |m: &secv_schemas::wire::DiagMsg| m.denied[Denial::Acl.index()];
    assert!(
        after.as_ref().is_some_and(|m| acl(m) > acl(&before)),
        "the ACL's denials were not counted: {:?} then {:?}",
        before.denied,
        after.map(|m| m.denied)
    );
    drop(tvc);
    drop(watch);
    drop(intruder);
    d.stop().unwrap();
}

/// User names and passwords (transport/auth/usrpwd), as `ops/zenoh/*-usrpwd.json5` ship.
#[test]
fn only_authenticated_roles_act_under_the_shipped_acl() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("acl-usrpwd");
    std::fs::create_dir_all(&dir).unwrap();
    let daemon = daemon_config(&dir);
    roles_hold(daemon, "tcp/127.0.0.1:17495", &|user| {
        peer_config(&dir, user, &format!("pw-{user}"))
    });
}

/// Mutual TLS with certificates of `ops/make-test-certs.sh`, as `ops/zenoh/*-mtls.json5` ship:
/// the certificates' common names are the subjects.
#[test]
fn only_certified_roles_act_under_the_shipped_mtls_acl() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("acl-mtls");
    let _ = std::fs::remove_dir_all(&dir);
    let made = std::process::Command::new("bash")
        .arg(ops().join("../make-test-certs.sh"))
        .args([
            "-d",
            dir.to_str().unwrap(),
            "driver",
            "tvc",
            "observer",
            "operator",
        ])
        .status()
        .unwrap();
    assert!(made.success(), "make-test-certs.sh failed");
    let certs = dir.to_str().unwrap().to_string();
    let daemon = dir.join("daemon.json5");
    std::fs::write(
        &daemon,
        std::fs::read_to_string(ops().join("daemon-mtls.json5"))
            .unwrap()
            .replace("/etc/secv/certs", &certs)
            .replace("tls/127.0.0.1:7447", "tls/127.0.0.1:17496"),
    )
    .unwrap();
    roles_hold(daemon, "tls/127.0.0.1:17496", &|name| {
        let f = dir.join(format!("{name}.json5"));
        std::fs::write(
            &f,
            std::fs::read_to_string(ops().join("peer-mtls.json5"))
                .unwrap()
                .replace("/etc/secv/certs", &certs)
                .replace("NAME", name),
        )
        .unwrap();
        f
    });
}

/// A fleet's per-vehicle grants under the shipped ACL: the controller granted car3 holds a token
/// and sends a driver command on car4's keys, and nothing acts; car4's own controller drives.
#[test]
fn a_controller_granted_car3_is_denied_on_car4() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("acl-fleet");
    std::fs::create_dir_all(&dir).unwrap();
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("straight-2kmh.toml"));
    cfg.vehicle_id = "car4".into();
    cfg.clock = ClockMode::Lockstep;
    cfg.duration_s = Some(60.0);
    cfg.rt = RtMode::Off;
    cfg.zenoh_config = Some(daemon_config(&dir));
    secv_server::serve::log::init();
    let d = Daemon::start_on(cfg, "tcp/127.0.0.1:17583");
    let peer = |user: &str, pw: &str| peer_config(&dir, user, pw);
    let operator = joined_to(
        "car4",
        "operator",
        &d.endpoint,
        peer("operator", "pw-operator"),
    );
    assert_eq!(operator.step(50).unwrap(), 50);
    let drive = |v: &Vehicle, steer: f64| secv_tests::steer_at(v, steer).unwrap();
    // car3's controller, authenticated, on car4: its token and its commands are refused.
    let car3 = joined_to(
        "car4",
        "platoon-car3",
        &d.endpoint,
        peer("platoon-car3", "pw-car3"),
    );
    std::thread::sleep(Duration::from_millis(200));
    for _ in 0..5 {
        drive(&car3, 0.4);
    }
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(operator.step(50).unwrap(), 100);
    let s = state_at(&operator, 100);
    assert_eq!(
        s.watchdog,
        Watchdog::Idle,
        "car3's controller acted on car4"
    );
    assert!(
        s.steering_wheel_rad.abs() < 0.1,
        "car3's steering was taken: {}",
        s.steering_wheel_rad
    );
    // car4's controller drives car4.
    let car4 = joined_to(
        "car4",
        "platoon-car4",
        &d.endpoint,
        peer("platoon-car4", "pw-car4"),
    );
    std::thread::sleep(Duration::from_millis(200));
    drive(&car4, 0.25);
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(operator.step(10).unwrap(), 110);
    let s = state_at(&operator, 110);
    assert!(
        s.watchdog == Watchdog::Fed && (s.steering_wheel_rad - 0.25).abs() < 1e-9,
        "car4's own controller did not act: {:?} {}",
        s.watchdog,
        s.steering_wheel_rad
    );
    drop(car3);
    drop(car4);
    d.stop().unwrap();
}
