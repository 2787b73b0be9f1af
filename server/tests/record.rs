//! The Rerun recordings: read back with the rerun crates' own decoder and checked against the
//! run (entities, samples, time range); `rerun rrd verify` (the viewer's command line, from
//! `rerun-sdk==0.36.3`, which ops/setup.sh installs into .venv/) on the files of `run`, of `serve` stopped by
//! SIGTERM and of `serve` killed by SIGKILL.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::common;

use common::bin;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

fn out_dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("record")
        .join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// What one entity holds in a recording.
#[derive(Debug, Default, Clone)]
struct Entity {
    /// Rows logged with a time.
    rows: usize,
    /// Rows logged static.
    static_rows: usize,
    /// Smallest and largest `tick`.
    tick: Option<(i64, i64)>,
    /// Smallest and largest `sim_time`, ns.
    sim_time_ns: Option<(i64, i64)>,
    /// Every `tick` value, in file order.
    ticks: Vec<i64>,
}

/// Decodes a recording's data store (the blueprint store aside) into its entities; `Err` when the
/// file cannot be decoded up to its last complete message.
fn read_rrd(path: &Path) -> Result<BTreeMap<String, Entity>, String> {
    let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out: BTreeMap<String, Entity> = BTreeMap::new();
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(f)) {
        let msg = msg.map_err(|e| format!("{}: {e}", path.display()))?;
        let LogMsg::ArrowMsg(store, arrow) = msg else {
            continue;
        };
        if !store.is_recording() {
            continue;
        }
        let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| e.to_string())?;
        let path = chunk.entity_path().to_string();
        let e = out
            .entry(path.trim_start_matches('/').to_string())
            .or_default();
        if chunk.is_static() {
            e.static_rows += chunk.num_rows();
            continue;
        }
        e.rows += chunk.num_rows();
        let widen = |r: &mut Option<(i64, i64)>, times: &[i64]| {
            for &t in times {
                *r = Some(r.map_or((t, t), |(lo, hi)| (lo.min(t), hi.max(t))));
            }
        };
        for (name, col) in chunk.timelines() {
            match name.as_str() {
                "tick" => {
                    widen(&mut e.tick, col.times_raw());
                    e.ticks.extend_from_slice(col.times_raw());
                }
                "sim_time" => widen(&mut e.sim_time_ns, col.times_raw()),
                _ => {}
            }
        }
    }
    Ok(out)
}

/// `rerun rrd verify FILE`, from the rerun-sdk the setup script installs into `.venv/`; `footer`: whether the
/// file must end with Rerun's footer (`run` writes one, the daemon none).
fn rerun_verify(path: &Path, footer: bool) {
    let out = Command::new(common::venv_tool("rerun"))
        .args(["rrd", "verify", &format!("--check-footers={footer}")])
        .arg(path)
        .env("RERUN_ANALYTICS", "0")
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot start .venv/bin/rerun ({e}): run ops/setup.sh, which installs rerun-sdk==0.36.3")
        });
    assert!(
        out.status.success(),
        "rerun rrd verify {}: {:?}\n{}\n{}",
        path.display(),
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Entities every recording has (the 3D scene, the plots, the loop, the events).
const EXPECTED: [&str; 24] = [
    "world/road",
    "world/course/cones",
    "world/course/lanes",
    "world/course/reference_path",
    "world/vehicle",
    "world/vehicle/body",
    "world/vehicle/wheel_1l",
    "world/vehicle/wheel_4r",
    "world/vehicle/wheel_1l/tire",
    "world/vehicle/wheel_3r/spoke",
    "world/vehicle/tire_forces",
    "world/trajectory/0",
    "signals/speed_kmh",
    "signals/yaw_rate_degps",
    "signals/lateral_accel_mps2",
    "signals/roll_deg",
    "signals/pitch_deg",
    "wheels/steer_deg",
    "wheels/current_a",
    "wheels/torque_nm",
    "wheels/slip_ratio",
    "wheels/slip_angle_deg",
    "wheels/load_n",
    "loop/lateness_us",
];

/// A copy in `dir` of the shipped scenario `name`, its vehicle named by its absolute path and
/// its `duration_s = {from}` made `seconds`.
fn shortened(name: &str, from: &str, dir: &Path, seconds: f64) -> PathBuf {
    let text = std::fs::read_to_string(common::scenarios_dir().join(name))
        .unwrap()
        .replace(
            "vehicle = \"vehicles/secv-corrected.toml\"",
            &format!(
                "vehicle = \"{}\"",
                common::scenarios_dir()
                    .join("vehicles/secv-corrected.toml")
                    .display()
            ),
        )
        .replace(
            &format!("duration_s = {from}"),
            &format!("duration_s = {seconds}"),
        );
    let p = dir.join(format!("short-{name}"));
    std::fs::write(&p, text).unwrap();
    p
}

fn short_dlc(dir: &Path, seconds: f64) -> PathBuf {
    shortened("dlc-1kmh.toml", "100.0", dir, seconds)
}

#[test]
fn run_recording_reads_back_with_every_tick_and_the_scene() {
    let dir = out_dir("run");
    let (rrd, csv) = (dir.join("run.rrd"), dir.join("run.csv"));
    let scenario = short_dlc(&dir, 3.0);
    let out = bin()
        .arg("run")
        .arg(&scenario)
        .arg("--record")
        .arg(&rrd)
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count() - 1;
    assert_eq!(rows, 3000, "the CSV of a 3 s run at 1 kHz");

    let ents = read_rrd(&rrd).unwrap();
    for e in EXPECTED {
        assert!(
            ents.contains_key(e),
            "{e} missing; entities: {:?}",
            ents.keys().collect::<Vec<_>>()
        );
    }
    // Every tick's scalars, on both timelines, from tick 1 (1 ms) to the last.
    for s in ["signals/speed_kmh", "wheels/steer_deg", "loop/lateness_us"] {
        let e = &ents[s];
        assert_eq!(e.rows, rows, "{s}: samples");
        assert_eq!(e.tick, Some((1, rows as i64)), "{s}: tick range");
        assert_eq!(
            e.sim_time_ns,
            Some((1_000_000, rows as i64 * 1_000_000)),
            "{s}: sim_time range"
        );
        let mut t = e.ticks.clone();
        t.sort_unstable();
        t.dedup();
        assert_eq!(t.len(), rows, "{s}: a tick twice or missing");
    }
    // The scene posed at 100 Hz, the trajectory at 10 Hz.
    assert_eq!(ents["world/vehicle"].rows, rows / 10);
    assert_eq!(ents["world/vehicle/wheel_2l"].rows, rows / 10);
    assert_eq!(ents["world/trajectory/0"].rows, rows / 100);
    // The course is the run's: the scaled ISO 3888-2 layout has 2 x 3 cones per lane... at least.
    assert!(ents["world/course/cones"].rows >= 1);
    assert!(ents.contains_key("events"), "the scenario start is logged");
    rerun_verify(&rrd, true);
}

/// `--record-hz 100`: every tenth tick's signals, the scene as before, the CSV untouched, and a
/// recording that grows at most a fifth as fast per simulated minute (the growth between a 3 s
/// and a 9 s run; the world and the blueprint at the start are the same size in both).
#[test]
fn a_lighter_recording_keeps_every_tenth_tick() {
    let dir = out_dir("record-hz");
    let record = |seconds: f64, hz: Option<&str>| {
        let name = format!("{seconds}-{}", hz.unwrap_or("all"));
        let scenario = short_dlc(&dir, seconds);
        let (rrd, csv) = (
            dir.join(format!("{name}.rrd")),
            dir.join(format!("{name}.csv")),
        );
        let mut c = bin();
        c.arg("run")
            .arg(&scenario)
            .arg("--record")
            .arg(&rrd)
            .arg("--csv")
            .arg(&csv);
        if let Some(hz) = hz {
            c.args(["--record-hz", hz]);
        }
        let out = c.output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let bytes = std::fs::metadata(&rrd).unwrap().len() as f64;
        (rrd, std::fs::read(&csv).unwrap(), bytes)
    };
    let (_, _, full_3) = record(3.0, None);
    let (_, full_csv, full_9) = record(9.0, None);
    let (_, _, light_3) = record(3.0, Some("100"));
    let (light, light_csv, light_9) = record(9.0, Some("100"));
    let per_min = |a: f64, b: f64| (b - a) / 6.0 * 60.0 / 1e6;
    let (full, lighter) = (per_min(full_3, full_9), per_min(light_3, light_9));
    eprintln!("DLC: {full:.2} MB per simulated minute at every tick, {lighter:.2} at 100 Hz");
    assert!(
        lighter * 5.0 <= full,
        "{lighter:.2} MB/min at 100 Hz against {full:.2}"
    );
    assert!(full_csv == light_csv, "the CSV keeps every tick");
    let ents = read_rrd(&light).unwrap();
    for s in ["signals/speed_kmh", "wheels/steer_deg"] {
        assert_eq!(ents[s].rows, 900, "{s}");
        assert_eq!(ents[s].tick, Some((10, 9000)), "{s}");
    }
    assert_eq!(ents["world/vehicle"].rows, 900);
    assert_eq!(ents["world/trajectory/0"].rows, 90);
    rerun_verify(&light, true);
    let out = bin()
        .arg("run")
        .arg(short_dlc(&dir, 1.0))
        .args(["--record-hz", "0"])
        .arg("--record")
        .arg(dir.join("bad.rrd"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn recording_survives_sigterm_and_sigkill() {
    for (signal, name, port) in [
        (libc::SIGTERM, "sigterm", 17491),
        (libc::SIGKILL, "sigkill", 17492),
    ] {
        let dir = out_dir(name);
        let rrd = dir.join("serve.rrd");
        let _ = std::fs::remove_file(&rrd);
        let mut child = bin()
            .args(["serve", "--rt", "off", "--listen"])
            .arg(format!("tcp/127.0.0.1:{port}"))
            .arg("--scenario")
            .arg(common::scenarios_dir().join("dlc-1kmh.toml"))
            .arg("--record")
            .arg(&rrd)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let ran = Duration::from_millis(3000);
        std::thread::sleep(ran);
        // SAFETY: sending a signal to our own child.
        unsafe { libc::kill(child.id() as libc::pid_t, signal) };
        let deadline = Instant::now() + Duration::from_secs(15);
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            assert!(Instant::now() < deadline, "{name}: the daemon did not stop");
            std::thread::sleep(Duration::from_millis(20));
        };
        let out = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        if signal == libc::SIGTERM {
            assert_eq!(status.code(), Some(0), "{name}: {status:?}\n{stderr}");
        }
        let ents = read_rrd(&rrd).unwrap_or_else(|e| panic!("{name}: does not load: {e}"));
        let speed = &ents
            .get("signals/speed_kmh")
            .unwrap_or_else(|| panic!("{name}: no speed; entities {:?}", ents.keys()));
        let (first, last) = speed.tick.unwrap();
        assert_eq!(first, 1, "{name}: the recording starts at tick 1");
        // The daemon starts serving a few hundred ms after it is spawned; the recording may lack
        // at most the last second before the signal (SIGKILL) and nothing at all for SIGTERM.
        let floor = if signal == libc::SIGKILL { 1000 } else { 0 };
        assert!(
            last as u64 >= ran.as_millis() as u64 - 1000 - floor,
            "{name}: recording ends at tick {last} after {} ms",
            ran.as_millis()
        );
        assert_eq!(
            speed.rows as i64, last,
            "{name}: a tick missing in 1..={last}"
        );
        if signal == libc::SIGTERM {
            rerun_verify(&rrd, false);
        }
    }
}

#[test]
fn unreachable_viewer_and_bad_address_are_clear_errors() {
    // Nothing listens on this port: refused within a few seconds, exit 2, one line naming it.
    for (addr, expect) in [
        (
            "rerun+http://127.0.0.1:17499/proxy",
            "no Rerun viewer answered",
        ),
        (
            "http://127.0.0.1:17499",
            "--rerun-connect http://127.0.0.1:17499",
        ),
    ] {
        let started = Instant::now();
        let out = bin()
            .args(["run"])
            .arg(common::scenarios_dir().join("straight-2kmh.toml"))
            .args(["--rerun-connect", addr])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{addr}: {stderr}");
        assert!(stderr.contains(expect), "{addr}: {stderr}");
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "{addr}: took {:?}",
            started.elapsed()
        );
    }
}

/// A run on a ground draws it: `world/ground`, a mesh over the course, beside the road's
/// outline; a flat run has none. Rerun's own verifier reads the file.
#[test]
fn a_ground_is_drawn_as_a_mesh() {
    let dir = out_dir("ground");
    let scenario = dir.join("bump.toml");
    std::fs::create_dir_all(dir.join("vehicles")).unwrap();
    std::fs::copy(
        common::scenarios_dir().join("vehicles/secv-corrected.toml"),
        dir.join("vehicles/secv-corrected.toml"),
    )
    .unwrap();
    std::fs::write(
        &scenario,
        "vehicle = \"vehicles/secv-corrected.toml\"\nduration_s = 1.0\n[[ground.feature]]\nkind = \"bump\"\nx_m = 1.0\nlength_m = 0.3\nheight_m = 0.01\n[[ground.patch]]\nmu = 0.3\ny_min_m = 0.0\n[maneuver]\nkind = \"straight\"\nlength_m = 3.0\n[driver]\nspeed_kmh = 1.0\n",
    )
    .unwrap();
    let rrd = dir.join("ground.rrd");
    let out = bin()
        .arg("run")
        .arg(&scenario)
        .arg("--record")
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ents = read_rrd(&rrd).unwrap();
    assert!(
        ents.contains_key("world/ground"),
        "{:?}",
        ents.keys().collect::<Vec<_>>()
    );
    assert!(ents.contains_key("world/road"));
    rerun_verify(&rrd, true);
    let flat = dir.join("flat.rrd");
    let out = bin()
        .arg("run")
        .arg(short_dlc(&dir, 1.0))
        .arg("--record")
        .arg(&flat)
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(!read_rrd(&flat).unwrap().contains_key("world/ground"));
}

/// A run with sensors records each measurement at the instant it describes, beside the truth:
/// the IMU's 100 Hz gyro at ticks 10, 20, …, the receiver's 10 Hz speed and fixes.
#[test]
fn sensors_are_recorded_at_their_own_rates_beside_the_truth() {
    let dir = out_dir("sensors");
    let rrd = dir.join("swd.rrd");
    let out = bin()
        .arg("run")
        .arg(common::scenarios_dir().join("sine-with-dwell-mu03.toml"))
        .arg("--record")
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ents = read_rrd(&rrd).unwrap();
    let gyro = &ents["sensors/imu/gyro_z_degps"];
    // 9.5 s at 100 Hz; the last sample falls due after the run.
    assert_eq!(gyro.rows, 949);
    assert!(
        gyro.ticks.iter().all(|t| t % 10 == 0),
        "{:?}",
        &gyro.ticks[..5]
    );
    assert_eq!(ents["sensors/gps/speed_kmh"].rows, 94);
    assert_eq!(ents["world/gps_fixes"].rows, 94);
    for e in [
        "sensors/encoders/speed_kmh",
        "sensors/steer_pots/steer_deg",
        "sensors/currents/current_a",
        "signals/yaw_rate_degps",
    ] {
        assert!(ents.contains_key(e), "{e}");
    }
    rerun_verify(&rrd, true);
}

#[test]
fn a_fleet_is_recorded_with_an_entity_per_vehicle() {
    let dir = out_dir("fleet");
    let rrd = dir.join("convoy.rrd");
    let scenario = shortened("convoy-4-dlc-2kmh.toml", "70.0", &dir, 3.0);
    let out = bin()
        .arg("run")
        .arg(&scenario)
        .arg("--record")
        .arg(&rrd)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ents = read_rrd(&rrd).unwrap();
    for id in ["lead", "f1", "f2", "f3"] {
        // Posed at 100 Hz (four vehicles are within the poses' budget), from tick 10 to 3000.
        let e = &ents[&format!("world/fleet/{id}")];
        assert_eq!(e.rows, 300, "{id}: poses");
        assert_eq!(e.tick, Some((10, 3000)), "{id}: ticks");
        assert_eq!(ents[&format!("signals/{id}/speed_kmh")].rows, 300);
        assert_eq!(ents[&format!("world/fleet/{id}/body")].static_rows, 1);
    }
    // The driven leader's course is drawn; the external followers drive none of their own.
    assert_eq!(ents["world/courses/lead/cones"].static_rows, 1);
    assert!(!ents.contains_key("world/courses/f1/cones"));
    rerun_verify(&rrd, true);
}

/// A world split over two daemons (`serve --own`), one of them recording: its recording has
/// its own vehicles, each posed every 10 ticks, and none of the other daemon's.
#[test]
fn a_daemon_of_a_split_world_records_its_own_vehicles() {
    use secv_server::serve::rt::RtMode;
    use secv_server::serve::{ServeConfig, Stopper};
    let dir = out_dir("split-fleet");
    let rrd = dir.join("a.rrd");
    let daemon = |listen: &str, connect: &[&str], own: &[&str]| {
        let mut cfg = ServeConfig::defaults(common::scenarios_dir().join("convoy-4-dlc-2kmh.toml"));
        cfg.listen = listen.into();
        cfg.connect = connect.iter().map(|c| c.to_string()).collect();
        cfg.own = own.iter().map(|o| o.to_string()).collect();
        cfg.rt = RtMode::Off;
        cfg.duration_s = Some(0.5);
        cfg
    };
    let mut a = daemon("tcp/127.0.0.1:17594", &[], &["lead", "f2"]);
    a.record.rrd = Some(rrd.clone());
    let b = daemon(
        "tcp/127.0.0.1:17595",
        &["tcp/127.0.0.1:17594"],
        &["f1", "f3"],
    );
    let stopper = Stopper::polled();
    let run = |cfg: ServeConfig| {
        let stop = stopper.clone();
        std::thread::spawn(move || secv_server::serve::fleet::serve_fleet(&cfg, &stop))
    };
    let (a, b) = (run(a), run(b));
    let (a, b) = (a.join().unwrap().unwrap(), b.join().unwrap().unwrap());
    assert_eq!((a.ticks, b.ticks), (500, 500));
    let ents = read_rrd(&rrd).unwrap();
    for id in ["lead", "f2"] {
        let e = &ents[&format!("world/fleet/{id}")];
        assert_eq!(e.rows, 50, "{id}: poses");
        assert_eq!(e.tick, Some((10, 500)), "{id}: ticks");
        assert_eq!(ents[&format!("world/fleet/{id}/body")].static_rows, 1);
    }
    for id in ["f1", "f3"] {
        assert!(
            !ents.keys().any(|k| k.contains(&format!("/{id}"))),
            "the other daemon's {id} is in this one's recording"
        );
    }
    rerun_verify(&rrd, true);
}

#[test]
fn a_served_fleet_and_its_replay_record_an_entity_per_vehicle() {
    use secv_server::serve::rt::RtMode;
    use secv_server::serve::{ServeConfig, Stopper};
    let dir = out_dir("served-fleet");
    let (served, replayed, tape) = (
        dir.join("served.rrd"),
        dir.join("replayed.rrd"),
        dir.join("t.tape"),
    );
    let mut cfg = ServeConfig::defaults(common::scenarios_dir().join("convoy-4-dlc-2kmh.toml"));
    cfg.listen = "tcp/127.0.0.1:17591".into();
    cfg.rt = RtMode::Off;
    cfg.duration_s = Some(0.5);
    cfg.record.rrd = Some(served.clone());
    cfg.record.tape = Some(tape.clone());
    let summary = secv_server::serve::fleet::serve_fleet(&cfg, &Stopper::polled()).unwrap();
    assert_eq!(summary.ticks, 500);
    secv_server::replay::replay(&secv_server::replay::ReplayOptions {
        tape,
        record: secv_server::record::RecordConfig {
            rrd: Some(replayed.clone()),
            ..Default::default()
        },
        ..Default::default()
    })
    .unwrap();
    for rrd in [&served, &replayed] {
        let ents = read_rrd(rrd).unwrap();
        for id in ["lead", "f1", "f2", "f3"] {
            // Posed at 100 Hz, from tick 10 to 500.
            let e = &ents[&format!("world/fleet/{id}")];
            assert_eq!(e.rows, 50, "{}: {id}", rrd.display());
            assert_eq!(e.tick, Some((10, 500)), "{}: {id}", rrd.display());
            assert_eq!(ents[&format!("world/fleet/{id}/body")].static_rows, 1);
        }
        rerun_verify(rrd, true);
    }
}
