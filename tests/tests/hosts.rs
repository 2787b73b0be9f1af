//! One world split over several daemons (`serve --own`): in lockstep the split world gives the
//! bytes of the same fleet in one daemon (two daemons on loopback; four in network namespaces
//! through routers, `ops/hosts.sh check`), a daemon that goes away is announced and the others
//! go on, and a daemon restarted into a running world refuses to join.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use secv_schemas::wire::ClockMode;
use secv_server::serve::fleet::FleetServeSummary;
use secv_server::serve::rt::RtMode;
use secv_server::serve::{ServeConfig, Stopper};
use secv_tests::scenarios_dir;

type Daemon = std::thread::JoinHandle<anyhow::Result<FleetServeSummary>>;

fn serve(cfg: ServeConfig, stopper: &Stopper) -> Daemon {
    let stop = stopper.clone();
    std::thread::spawn(move || secv_server::serve::fleet::serve_fleet(&cfg, &stop))
}

/// A lockstep daemon of the convoy on `listen`, connected to `connect`, owning `own` (all if
/// empty), writing its vehicles' CSVs into `csv`.
fn daemon(listen: &str, connect: &[&str], own: &[&str], csv: &Path) -> ServeConfig {
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("convoy-4-dlc-2kmh.toml"));
    cfg.listen = listen.into();
    cfg.connect = connect.iter().map(|c| c.to_string()).collect();
    cfg.own = own.iter().map(|o| o.to_string()).collect();
    cfg.rt = RtMode::Off;
    cfg.clock = ClockMode::Lockstep;
    cfg.record.csv = Some(csv.to_path_buf());
    cfg
}

/// f1's lockstep controller on `endpoint`: 1 m/s straight on (it catches the leader, which
/// drives at 2 km/h 0.3 m ahead of it, and pushes it), answering every state up to `last` (a
/// world that stops moving fails the test rather than hang it).
fn drive_f1(endpoint: &str, last: u64) {
    secv_tests::hosts_bench::drive(endpoint, None, "f1", last).unwrap();
}

/// The header and the first `rows` rows of a CSV.
fn head(path: &Path, rows: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().take(rows + 1).collect();
    assert_eq!(lines.len(), rows + 1, "{}: fewer rows", path.display());
    lines.join("\n")
}

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn a_lockstep_world_split_over_two_daemons_gives_one_daemons_bytes() {
    secv_server::serve::log::init();
    let last = 2500;
    // The whole fleet in one daemon.
    let one = tmp("hosts-one");
    let stopper = Stopper::polled();
    let d = serve(daemon("tcp/127.0.0.1:17701", &[], &[], &one), &stopper);
    drive_f1("tcp/127.0.0.1:17701", last);
    stopper.stop("done");
    let whole = d.join().unwrap().unwrap();
    // The same world over two daemons: a owns the leader and f2, b owns f1 and f3 (so that f1
    // pushing the leader is a contact between daemons); f1's controller joins b.
    let (dir_a, dir_b) = (tmp("hosts-a"), tmp("hosts-b"));
    let stopper = Stopper::polled();
    let a = serve(
        daemon("tcp/127.0.0.1:17702", &[], &["lead", "f2"], &dir_a),
        &stopper,
    );
    let b = serve(
        daemon(
            "tcp/127.0.0.1:17703",
            &["tcp/127.0.0.1:17702"],
            &["f1", "f3"],
            &dir_b,
        ),
        &stopper,
    );
    drive_f1("tcp/127.0.0.1:17703", last);
    stopper.stop("done");
    let (a, b) = (a.join().unwrap().unwrap(), b.join().unwrap().unwrap());
    assert_eq!((a.vehicles, b.vehicles), (2, 2));
    assert_eq!(a.remote_rejected + b.remote_rejected, 0);
    assert!(whole.collisions >= 1, "f1 never reached the leader");
    assert!(
        a.collisions >= 1 && b.collisions >= 1,
        "both daemons see the contact"
    );
    for (id, dir) in [
        ("lead", &dir_a),
        ("f2", &dir_a),
        ("f1", &dir_b),
        ("f3", &dir_b),
    ] {
        let file = format!("{id}.csv");
        assert!(
            head(&dir.join(&file), last as usize) == head(&one.join(&file), last as usize),
            "{id}: the split world's CSV differs from one daemon's"
        );
    }
    // Each daemon wrote only its own vehicles.
    assert!(!dir_a.join("f1.csv").exists() && !dir_b.join("lead.csv").exists());
}

#[test]
fn four_namespaces_through_routers_keep_lockstep_bytes_and_survive_a_cut_link() {
    // ops/hosts.sh check: four namespaces on a private bridge, a zenohd and a daemon in each,
    // the 16-vehicle convoy: in lockstep every CSV equals the one-daemon run's; in real time a
    // daemon killed and started again refuses the running world and says why; under the routers'
    // access control only the controller granted f1 acts on it from two routers away; a cut of
    // host 3's link for 2 s is announced by the others, who see it back after, and every
    // daemon's CSV has every tick. (Skipped where the machine refuses the lab: ops/hosts.sh
    // probe exits 3.)
    let repo = scenarios_dir().join("..");
    let probe = std::process::Command::new("bash")
        .args(["ops/hosts.sh", "probe"])
        .current_dir(&repo)
        .output()
        .unwrap();
    if probe.status.code() == Some(3) {
        eprintln!("SKIPPED: {}", String::from_utf8_lossy(&probe.stderr).trim());
        return;
    }
    assert!(probe.status.success(), "ops/hosts.sh probe: {probe:?}");
    let _rt = secv_tests::REALTIME
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    let out = std::process::Command::new("bash")
        .arg("ops/hosts.sh")
        .arg("check")
        .env("SECV_BENCH", env!("CARGO_BIN_EXE_secv-bench"))
        .current_dir(&repo)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "ops/hosts.sh check failed:\n{said}");
    assert!(said.contains("check passed"), "{said}");
}

/// A daemon of a split world writes a tape that replays its own vehicles' CSVs byte for byte,
/// in real time too, where which tick met which of the other daemon's bodies is the network's
/// doing: the tape holds each body as the contacts met it. The leader, driven by its driver
/// on one daemon, runs into a vehicle standing braked 0.2 m ahead of it on the other (so the
/// bodies met matter to both: without them a replay runs through); that daemon ends first, and
/// the leader's daemon takes its vehicle out of the contacts once it is lost (on the tape too).
#[test]
fn a_split_daemons_tape_replays_its_own_vehicles_bytes_in_real_time() {
    secv_server::serve::log::init();
    let _rt = secv_tests::REALTIME
        .lock()
        .unwrap_or_else(|p| p.into_inner());
    let dir = tmp("hosts-tape");
    std::fs::create_dir_all(&dir).unwrap();
    let vehicle = scenarios_dir().join("vehicles/secv-corrected.toml");
    let text = format!(
        "vehicle = \"{}\"\nduration_s = 30.0\n[road]\nmu = 0.8\n[maneuver]\nkind = \"straight\"\n\
         length_m = 30.0\n[driver]\nspeed_kmh = 2.0\n\
         [[fleet]]\nid = \"lead\"\nstart = [0.0, 0.0, 0.0]\n\
         [[fleet]]\nid = \"wall\"\nstart = [1.0, 0.0, 0.0]\nexternal = true\n",
        vehicle.display()
    );
    let file = dir.join("split.toml");
    std::fs::write(&file, text).unwrap();
    let config = |listen: &str, connect: &[&str], own: &str| {
        let mut cfg = ServeConfig::defaults(file.clone());
        cfg.listen = listen.into();
        cfg.connect = connect.iter().map(|c| c.to_string()).collect();
        cfg.own = vec![own.to_string()];
        cfg.rt = RtMode::Off;
        cfg.duration_s = Some(if own == "lead" { 4.0 } else { 2.5 });
        cfg.record.csv = Some(dir.join(format!("live-{own}")));
        cfg.record.tape = Some(dir.join(format!("{own}.tape")));
        cfg
    };
    let stopper = Stopper::polled();
    let a = serve(config("tcp/127.0.0.1:17711", &[], "lead"), &stopper);
    let b = serve(
        config("tcp/127.0.0.1:17712", &["tcp/127.0.0.1:17711"], "wall"),
        &stopper,
    );
    let (a, b) = (a.join().unwrap().unwrap(), b.join().unwrap().unwrap());
    assert!(
        a.collisions >= 1 && b.collisions >= 1,
        "the leader never reached the other daemon's vehicle"
    );
    for own in ["lead", "wall"] {
        let out = dir.join(format!("replay-{own}"));
        secv_server::replay::replay(&secv_server::replay::ReplayOptions {
            tape: dir.join(format!("{own}.tape")),
            record: secv_server::record::RecordConfig {
                csv: Some(out.clone()),
                ..Default::default()
            },
            ..Default::default()
        })
        .unwrap();
        let file = format!("{own}.csv");
        let live = std::fs::read_to_string(dir.join(format!("live-{own}")).join(&file)).unwrap();
        let replayed = std::fs::read_to_string(out.join(&file)).unwrap();
        let rows = if own == "lead" { 4001 } else { 2501 };
        assert_eq!(live.lines().count(), rows, "{own}: the live run's rows");
        assert!(
            live == replayed,
            "{own}: the replay's CSV differs from the live run's"
        );
        // Each replay wrote only its daemon's vehicle.
        let other = if own == "lead" { "wall" } else { "lead" };
        assert!(!out.join(format!("{other}.csv")).exists());
    }
    // The leader's daemon met the other's vehicle, then lost it: both are on its tape.
    use secv_schemas::tape::{TapeReader, TapeRecord};
    let mut tape = TapeReader::new(std::fs::File::open(dir.join("lead.tape")).unwrap()).unwrap();
    let (mut met, mut lost) = (0, 0);
    while let Some(r) = tape.next_record().unwrap() {
        if let TapeRecord::Of { vehicle: 1, record } = r
            && let TapeRecord::Body { body, .. } = *record
        {
            if body.is_some() { met += 1 } else { lost += 1 }
        }
    }
    assert!(met > 0 && lost == 1, "bodies met {met}, lost {lost}");
    // Its export has the leader's states, every tick's, and none of the other daemon's vehicle.
    let export =
        secv_server::export::export_mcap(&dir.join("lead.tape"), &dir.join("lead.mcap")).unwrap();
    let count = |topic: &str| export.messages.get(topic).copied().unwrap_or(0);
    assert_eq!(count("/secv/lead/state"), 4000, "{:?}", export.messages);
    assert_eq!(count("/secv/wall/state"), 0, "{:?}", export.messages);
}
