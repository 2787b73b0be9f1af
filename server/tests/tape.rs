//! The command tape through the program: `run --tape` and `replay` give the same CSV bytes; a
//! daemon killed with SIGKILL leaves a tape that replays to a prefix of its CSV, at most about a
//! second short; a tape with a flipped byte, a cut header or another schema version is one clear
//! error and exit 2.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::common;

use common::bin;

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

fn dir(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("tape")
        .join(name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn replay(tape: &Path, csv: &Path) -> std::process::Output {
    bin()
        .arg("replay")
        .arg(tape)
        .arg("--csv")
        .arg(csv)
        .output()
        .unwrap()
}

#[test]
fn a_run_and_its_replay_write_the_same_csv() {
    let d = dir("run");
    let (csv, tape, again) = (d.join("run.csv"), d.join("run.tape"), d.join("replay.csv"));
    let out = bin()
        .arg("run")
        .arg(common::scenarios_dir().join("slalom-4kmh.toml"))
        .arg("--csv")
        .arg(&csv)
        .arg("--tape")
        .arg(&tape)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = replay(&tape, &again);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(std::fs::read(&csv).unwrap() == std::fs::read(&again).unwrap());
}

#[test]
fn a_killed_daemon_leaves_a_tape_that_replays_its_csv_up_to_its_last_record() {
    let d = dir("sigkill");
    let (csv, tape, again) = (
        d.join("serve.csv"),
        d.join("serve.tape"),
        d.join("replay.csv"),
    );
    for f in [&csv, &tape, &again] {
        let _ = std::fs::remove_file(f);
    }
    let mut child = bin()
        .args([
            "serve",
            "--rt",
            "off",
            "--listen",
            "tcp/127.0.0.1:17477",
            "--scenario",
        ])
        .arg(common::scenarios_dir().join("dlc-1kmh.toml"))
        .arg("--csv")
        .arg(&csv)
        .arg("--tape")
        .arg(&tape)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Until the CSV holds a few seconds of rows (a guard against a hang, not a timing window).
    let deadline = Instant::now() + Duration::from_secs(60);
    while std::fs::read(&csv).map_or(0, |b| b.iter().filter(|&&c| c == b'\n').count()) < 3000 {
        assert!(Instant::now() < deadline, "the daemon recorded nothing");
        std::thread::sleep(Duration::from_millis(50));
    }
    child.kill().unwrap();
    let _ = child.wait();
    let out = replay(&tape, &again);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (served, replayed) = (std::fs::read(&csv).unwrap(), std::fs::read(&again).unwrap());
    let rows = |b: &[u8]| b.iter().filter(|&&c| c == b'\n').count();
    // Both files are flushed at least once a second; whichever is shorter is a prefix of the
    // other, row for row.
    let n = served.len().min(replayed.len());
    let cut = served[..n].iter().rposition(|&c| c == b'\n').unwrap();
    assert!(
        served[..=cut] == replayed[..=cut],
        "the replay differs from the session"
    );
    // The tape is at most its flush period and a progress mark (0.1 s) behind the CSV.
    assert!(
        rows(&replayed) + 1100 >= rows(&served),
        "the replay has {} rows, the session {}",
        rows(&replayed),
        rows(&served)
    );
}

fn one_line_exit_2(tape: &Path, what: &str, says: &str) {
    let out = replay(tape, &tape.with_extension("csv"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{what}: {stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{what}: {stderr}");
    assert!(stderr.contains(says), "{what}: {stderr}");
}

#[test]
fn a_damaged_tape_is_one_clear_error() {
    let d = dir("damaged");
    let tape = d.join("good.tape");
    let out = bin()
        .arg("run")
        .arg(common::scenarios_dir().join("step-steer.toml"))
        .arg("--tape")
        .arg(&tape)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let good = std::fs::read(&tape).unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    // A flipped byte in the header's scenario text, and one in a record in the middle.
    for at in [200, good.len() / 2 + 3] {
        let mut bad = good.clone();
        bad[at] ^= 0x04;
        one_line_exit_2(
            &write("flipped.tape", &bad),
            &format!("byte {at}"),
            "corrupt",
        );
    }
    one_line_exit_2(&write("cut.tape", &good[..100]), "cut header", "cut short");
    let mut other = good.clone();
    other[10] = other[10].wrapping_add(1);
    one_line_exit_2(&write("schema.tape", &other), "schema", "schema version");
    one_line_exit_2(
        &write("text.tape", b"vehicle = 1\n"),
        "not a tape",
        "not a secv tape",
    );
}

/// A split world's records that cannot be right (a placement naming a vehicle the fleet has
/// not, a placement after the first record, a body for one of the daemon's own vehicles, a
/// body not finite) are one clear error each and exit 2, not a replay that goes on.
#[test]
fn a_split_tapes_bad_records_are_one_clear_error() {
    use secv_schemas::tape::{TapeBody, TapeRecord};
    let d = dir("split-bad");
    let world = secv_server::sim::fleet::fleet_world_of(
        &common::scenarios_dir().join("convoy-4-dlc-2kmh.toml"),
    )
    .unwrap();
    let header = secv_server::record::tape::fleet_header(
        "serve",
        &world,
        secv_server::sim::StepConfig::SECV_1KHZ,
        0.1,
    );
    let tape = |name: &str, records: &[TapeRecord]| {
        let p = d.join(name);
        let mut w = secv_server::record::tape::TapeWriter::create(&p, &header).unwrap();
        for r in records {
            w.write(r).unwrap();
        }
        w.finish().unwrap();
        p
    };
    let placed = TapeRecord::Placement { owned: vec![0, 1] };
    let body = |vehicle: u32, x: f64| TapeRecord::Of {
        vehicle,
        record: Box::new(TapeRecord::Body {
            tick: 5,
            body: Some(TapeBody {
                position_m: [x, 0.0],
                yaw_rad: 0.0,
                velocity_mps: [0.0, 0.0],
                yaw_rate_radps: 0.0,
            }),
        }),
    };
    // The good one first: a body for another daemon's vehicle replays.
    let good = tape("good.tape", &[placed.clone(), body(2, -2.2)]);
    let out = replay(&good, &d.join("good-csv"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(d.join("good-csv/lead.csv").exists() && !d.join("good-csv/f2.csv").exists());
    one_line_exit_2(
        &tape("far.tape", &[TapeRecord::Placement { owned: vec![0, 9] }]),
        "placement out of range",
        "the placement names vehicle 9; the fleet has 4",
    );
    one_line_exit_2(
        &tape(
            "late.tape",
            &[TapeRecord::Progress { tick: 0 }, placed.clone()],
        ),
        "placement not first",
        "on a fleet's tape",
    );
    one_line_exit_2(
        &tape("own.tape", &[placed.clone(), body(0, 0.0)]),
        "own vehicle's body",
        "vehicle 0's body: a vehicle this fleet steps",
    );
    one_line_exit_2(
        &tape("nan.tape", &[placed, body(2, f64::NAN)]),
        "body not finite",
        "vehicle 2's body: a value that is not finite",
    );
}
