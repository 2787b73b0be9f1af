//! Peers that would hold the daemon up or make it read what it must not, over loopback: a
//! lockstep member that goes silent, and a scenario root whose entries are swapped for links
//! while `srv/scenario` reads them. Asserted in ticks, counts and replies; the bounds on time
//! are guards against a hang.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;

use secv_client::Vehicle;
use secv_schemas::keys::VehicleId;
use secv_schemas::wire::ClockMode;
use secv_server::serve::ServeConfig;
use secv_server::serve::front::SCENARIO_REFUSED;
use secv_server::serve::rt::RtMode;
use secv_tests::{Daemon, client, scenarios_dir};
use zenoh::Wait;

fn lockstep_daemon(scenario: &Path, port: u16) -> Daemon {
    let mut cfg = ServeConfig::defaults(scenario.to_path_buf());
    cfg.clock = ClockMode::Lockstep;
    cfg.rt = RtMode::Off;
    cfg.duration_s = Some(600.0);
    cfg.lockstep_silence_ms = 300.0;
    Daemon::start(cfg, port)
}

/// A plain session on the daemon: no token, it only watches.
fn watcher(d: &Daemon) -> zenoh::Session {
    zenoh::open(client("watch", &d.endpoint, false).zenoh().unwrap())
        .wait()
        .unwrap()
}

fn connect(name: &str, d: &Daemon, lockstep: bool) -> Vehicle {
    let v = Vehicle::connect(&client(name, &d.endpoint, lockstep), "secv").unwrap();
    v.wait_for_server(Duration::from_secs(10)).unwrap();
    v
}

/// A lockstep member that never answers holds the world back only until the silence limit:
/// then it leaves lockstep with an event naming it, and the operator's `srv/step` completes
/// (without the limit the step would wait for it and be refused). A member that answers keeps
/// its place.
#[test]
fn a_silent_lockstep_member_leaves_lockstep_instead_of_stalling_the_world() {
    let d = lockstep_daemon(&scenarios_dir().join("straight-2kmh.toml"), 17621);
    let id = VehicleId::new("secv").unwrap();
    let raw = watcher(&d);
    let events = raw.declare_subscriber(id.event()).wait().unwrap();
    let ops = connect("ops", &d, false);
    assert_eq!(ops.step(10).unwrap(), 10);
    // The silent member: a token and nothing else.
    let _silent = raw
        .liveliness()
        .declare_token(id.alive_controller("silent", true, 99).unwrap())
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(
        ops.step(50).unwrap(),
        60,
        "the step waited on a silent member"
    );
    assert_eq!(
        secv_tests::lockstep_left(&events).as_deref(),
        Some("silent")
    );
    // It no longer holds anything back: the next step goes at once.
    assert_eq!(ops.step(50).unwrap(), 110);
    d.stop().unwrap();
}

/// Links swapped into the scenario root while peers ask for its scenarios: entries are
/// exchanged atomically (renameat2 RENAME_EXCHANGE) between a real scenario file and a link to
/// a scenario outside the root, and between the real `vehicles` folder and a link to a folder
/// outside holding a vehicle of another name, at least 1000 times. Every request is answered
/// (no thread blocks), every answer is a load or the uniform refusal, and the vehicle in force
/// is never the outside one.
#[test]
fn links_swapped_in_during_srv_scenario_are_never_followed() {
    let base = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("race");
    let _ = std::fs::remove_dir_all(&base);
    let (root, outside) = (base.join("root"), base.join("outside"));
    for d in [
        root.join("vehicles"),
        root.join("vehicles.swap"),
        outside.join("vehicles"),
    ] {
        std::fs::create_dir_all(d).unwrap();
    }
    let shipped = scenarios_dir();
    let vehicle = std::fs::read_to_string(shipped.join("vehicles/secv.toml")).unwrap();
    let scenario = std::fs::read_to_string(shipped.join("straight-2kmh.toml")).unwrap();
    assert!(
        vehicle.contains("name = "),
        "the vehicle file has no name to tell it by"
    );
    let evil = vehicle.replacen("name = \"", "name = \"OUTSIDE ", 1);
    std::fs::write(root.join("vehicles/secv.toml"), &vehicle).unwrap();
    std::fs::write(outside.join("vehicles/secv.toml"), &evil).unwrap();
    std::fs::write(outside.join("race.toml"), &scenario).unwrap();
    std::fs::write(root.join("race.toml"), &scenario).unwrap();
    std::fs::write(root.join("start.toml"), &scenario).unwrap();
    // The other halves of the exchanges: links leading out.
    std::fs::remove_dir(root.join("vehicles.swap")).unwrap();
    std::os::unix::fs::symlink(outside.join("vehicles"), root.join("vehicles.swap")).unwrap();
    std::os::unix::fs::symlink(outside.join("race.toml"), root.join("race.swap")).unwrap();

    let d = lockstep_daemon(&root.join("start.toml"), 17622);
    let ops = connect("ops", &d, false);
    let stop = Arc::new(AtomicBool::new(false));
    let swaps = Arc::new(AtomicU64::new(0));
    let swapper = {
        let (stop, swaps, root) = (stop.clone(), swaps.clone(), root.clone());
        std::thread::spawn(move || {
            let c = |p: &Path| std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).unwrap();
            let pairs = [
                (c(&root.join("race.toml")), c(&root.join("race.swap"))),
                (c(&root.join("vehicles")), c(&root.join("vehicles.swap"))),
            ];
            while !stop.load(Ordering::Relaxed) {
                for (a, b) in &pairs {
                    // SAFETY: both are NUL-terminated paths alive for the call.
                    let r = unsafe {
                        libc::renameat2(
                            libc::AT_FDCWD,
                            a.as_ptr(),
                            libc::AT_FDCWD,
                            b.as_ptr(),
                            libc::RENAME_EXCHANGE,
                        )
                    };
                    assert_eq!(r, 0, "renameat2: {}", std::io::Error::last_os_error());
                }
                swaps.fetch_add(1, Ordering::Relaxed);
                std::thread::sleep(Duration::from_micros(200));
            }
        })
    };
    let (mut loaded, mut refused) = (0u32, 0u32);
    while swaps.load(Ordering::Relaxed) < 1000 || loaded + refused < 100 {
        match ops.load_scenario("race") {
            Ok(_) => {
                loaded += 1;
                let p = ops.params().unwrap();
                assert!(
                    !p.vehicle_toml.contains("OUTSIDE") && !p.name.contains("OUTSIDE"),
                    "a vehicle from outside the root was loaded"
                );
            }
            Err(e) => {
                assert!(e.to_string().contains(SCENARIO_REFUSED), "{e}");
                refused += 1;
            }
        }
    }
    stop.store(true, Ordering::Relaxed);
    swapper.join().unwrap();
    eprintln!(
        "{} swaps: {loaded} loads, {refused} refusals",
        swaps.load(Ordering::Relaxed)
    );
    assert!(loaded > 0, "no request found the real files in place");
    // The daemon still serves.
    assert!(ops.step(10).is_ok());
    d.stop().unwrap();
}

/// One controller's flood of commands within one tick: four are accepted, the rest rejected
/// (`Rate`) and counted, so that no source grows the tape or the inbox faster than that.
#[test]
fn a_controller_gets_four_commands_a_tick() {
    let d = lockstep_daemon(&scenarios_dir().join("straight-2kmh.toml"), 17623);
    let id = VehicleId::new("secv").unwrap();
    let raw = watcher(&d);
    let diag = raw.declare_subscriber(id.diag()).wait().unwrap();
    let flood = connect("flood", &d, false);
    std::thread::sleep(Duration::from_millis(200));
    // In lockstep nothing steps: every command lands in the same tick.
    for _ in 0..50 {
        flood
            .send_wheels(
                [secv_schemas::wire::WheelCmd::NONE; secv_schemas::vehicle::WHEELS],
                None,
            )
            .unwrap();
    }
    let rate = secv_schemas::wire::RejectReason::Rate.index();
    let m =
        secv_tests::diag_until(&diag, |m| m.rejected[rate] >= 46, Duration::from_secs(5)).unwrap();
    assert_eq!(m.rejected[rate], 46, "{:?}", m.rejected);
    assert_eq!(m.tick, 0);
    d.stop().unwrap();
}
