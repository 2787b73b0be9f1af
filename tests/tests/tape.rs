//! A real-time session reproduced from its tape: the daemon at 1 kHz with the TVC controller and
//! a driver controller over loopback, reset once in the middle, stopped as SIGTERM stops it;
//! `replay` of its tape writes the session's own CSV to the byte. Nothing here depends on
//! timing: whatever the commands' arrival, the tape holds them at the ticks they were applied.
//! The tape's and the CSV's MCAP exports are then read back by the `mcap` Python package: every
//! topic and message count as written.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;
use std::time::Duration;

use secv_client::Vehicle;
use secv_client::control;
use secv_schemas::wire::{ClockMode, SpeedCmd, WireSteeringMode};
use secv_server::record::RecordConfig;
use secv_server::replay::{ReplayOptions, replay};
use secv_server::serve::ServeConfig;
use secv_server::serve::rt::RtMode;
use secv_tests::{Daemon, client, scenarios_dir};

#[test]
fn a_real_time_session_replays_to_its_own_csv_bytes() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("tape-session");
    std::fs::create_dir_all(&dir).unwrap();
    let (csv, tape, again) = (
        dir.join("session.csv"),
        dir.join("session.tape"),
        dir.join("replay.csv"),
    );
    let mut cfg = ServeConfig::defaults(scenarios_dir().join("dlc-1kmh.toml"));
    cfg.clock = ClockMode::Realtime;
    cfg.rt = RtMode::Off;
    cfg.record.csv = Some(csv.clone());
    cfg.record.tape = Some(tape.clone());
    let d = Daemon::start(cfg, 17567);

    // The TVC controller answers every fifth state until the daemon is past tick 2500 of the
    // world after the reset.
    let tvc = {
        let mut c = client("tvc", &d.endpoint, false);
        c.period_ticks = control::CONTROL_PERIOD_TICKS;
        let v = Vehicle::connect(&c, "secv").unwrap();
        v.wait_for_server(Duration::from_secs(10)).unwrap();
        let summary = v.params().unwrap().summary;
        std::thread::spawn(move || {
            let mut ctl = control::by_name("tvc", &summary).unwrap();
            let mut resets = 0;
            let mut last = 0;
            control::run(&v, ctl.as_mut(), Duration::from_secs(10), |s| {
                if s.tick < last {
                    resets += 1;
                }
                last = s.tick;
                resets >= 1 && s.tick >= 2500
            })
            .unwrap()
        })
    };
    // A driver that slows the vehicle and steers a little, then resets the world once, then
    // drives again.
    let driver = Vehicle::connect(&client("driver", &d.endpoint, false), "secv").unwrap();
    driver.wait_for_server(Duration::from_secs(10)).unwrap();
    let mut sent = 0;
    // `fresh`: wait for the new world's first states (states of the old one may still be in
    // the buffer).
    let mut drive_until = |until: u64, steer: f64, fresh: bool| {
        let mut started = !fresh;
        loop {
            let s = driver.recv_state(Duration::from_secs(10)).unwrap();
            started |= s.tick < 500;
            if !started {
                continue;
            }
            if s.tick >= until {
                break;
            }
            if s.tick.is_multiple_of(20) {
                driver
                    .send_driver(
                        SpeedCmd::TargetMps(0.25),
                        steer,
                        WireSteeringMode::FrontTwoAxle,
                        None,
                    )
                    .unwrap();
                sent += 1;
            }
        }
    };
    drive_until(2000, 0.3, false);
    driver.reset().unwrap();
    drive_until(2000, -0.2, true);
    let answered = tvc.join().unwrap();
    drop(driver);
    let summary = d.stop().unwrap().unwrap();
    assert!(
        answered > 100,
        "the TVC controller answered {answered} states"
    );
    assert!(sent > 100, "the driver sent {sent} commands");

    let r = replay(&ReplayOptions {
        tape: tape.clone(),
        record: RecordConfig {
            csv: Some(again.clone()),
            ..RecordConfig::default()
        },
        ..ReplayOptions::default()
    })
    .unwrap();
    eprintln!("session {summary:?}\nreplay {r:?}");
    assert_eq!(r.worlds, 2, "the reset is a second world");
    assert!(r.commands > 200, "{} commands on the tape", r.commands);
    assert_eq!(r.refused, 0);
    assert!(r.ended_cleanly);
    assert_eq!(r.watchdog_changes.0, r.watchdog_changes.1);
    let (a, b) = (std::fs::read(&csv).unwrap(), std::fs::read(&again).unwrap());
    assert!(a.len() > 100_000, "the session's CSV has {} bytes", a.len());
    assert!(a == b, "the replay's CSV differs from the session's");

    // The MCAP exports of the tape and of the CSV, read back by the `mcap` Python package.
    let rows = a.iter().filter(|&&c| c == b'\n').count() as u64 - 1;
    for (input, topics) in [(&tape, 7), (&csv, 3)] {
        let out = input.with_extension(format!(
            "{}.mcap",
            input.extension().unwrap().to_string_lossy()
        ));
        let written = secv_server::export::export_mcap(input, &out).unwrap();
        let read = std::process::Command::new(secv_tests::venv_tool("python3"))
            .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("python/mcap_counts.py"))
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            read.status.success(),
            ".venv/bin/python3 mcap_counts.py (run ops/setup.sh, which installs mcap there): {}",
            String::from_utf8_lossy(&read.stderr)
        );
        let read: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
        eprintln!(
            "{}: wrote {:?}\nread {read}",
            out.display(),
            written.messages
        );
        assert_eq!(written.messages.len(), topics);
        assert_eq!(read.as_object().unwrap().len(), topics, "{read}");
        for (topic, n) in &written.messages {
            let t = &read[topic];
            assert_eq!(t["count"], *n, "{topic}");
            assert_eq!(t["json"], true, "{topic}");
            assert_eq!(t["ordered"], true, "{topic}");
            assert_eq!(t["schema_encoding"], "jsonschema", "{topic}");
        }
        assert_eq!(read["/secv/state"]["count"], rows);
        assert_eq!(read["/secv/pose"]["schema"], "foxglove.PoseInFrame");
        if topics == 7 {
            let commands = read["/secv/cmd/driver"]["count"].as_u64().unwrap()
                + read["/secv/cmd/wheels"]["count"].as_u64().unwrap();
            assert_eq!(commands, r.commands);
        }
    }
}
