//! Golden outputs: the SHA-256 of the CSV that `secv-server run` writes for every shipped
//! scenario, committed in `scenarios/golden.sha256` (the format `sha256sum -c` reads, so a user
//! can check a run of their own by hand). Any change to the physics, the driver, the course or
//! the CSV changes a digest, so "same bits" claims of performance work are checked here, and a
//! change that means to alter results says so by regenerating the file:
//! `UPDATE_GOLDEN=1 cargo test -p secv-server --test golden`, in a commit that says why.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use sha2::{Digest, Sha256};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Whether a scenario file holds a fleet (`[[fleet]]` entries).
fn is_fleet(path: &Path) -> bool {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .any(|l| l.trim_start().starts_with("[[fleet]]"))
}

/// The shipped scenarios: the single vehicles' (`fleets == false`) or the fleets'.
fn shipped(fleets: bool) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(repo().join("scenarios"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml") && is_fleet(p) == fleets)
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// The fleets whose CSVs are golden too: those whose files stay small (a column of 100 for
/// 330 s would write 8 GB).
const GOLDEN_FLEETS: &[&str] = &["convoy-4-dlc-2kmh.toml"];

fn hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .fold(String::new(), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// `secv-server run scenarios/<name> --csv OUT` (a file, or a folder for a fleet).
fn run_csv(name: &str, out: &Path) {
    let run = Command::new(env!("CARGO_BIN_EXE_secv-server"))
        .args(["run", &format!("scenarios/{name}"), "--csv"])
        .arg(out)
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
}

/// The digests of the CSVs `secv-server run scenarios/<name> --csv DIR` writes for a fleet, as
/// `sha256sum` lines named `<name>/<id>.csv`.
fn fleet_digests(name: &str, dir: &Path) -> String {
    let stem = name.trim_end_matches(".toml");
    let out_dir = dir.join(stem);
    run_csv(name, &out_dir);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let mut text = String::new();
    for f in files {
        let bytes = std::fs::read(&f).unwrap();
        let file = f.file_name().unwrap().to_string_lossy().into_owned();
        let _ = writeln!(text, "{}  {stem}/{file}", hex(&bytes));
    }
    std::fs::remove_dir_all(&out_dir).unwrap();
    text
}

/// The digest of the CSV of `secv-server run scenarios/<name> --csv F`.
fn digest(name: &str, dir: &Path) -> String {
    let csv = dir.join(format!("{name}.csv"));
    run_csv(name, &csv);
    let bytes = std::fs::read(&csv).unwrap();
    std::fs::remove_file(&csv).unwrap();
    hex(&bytes)
}

#[test]
fn every_shipped_scenario_gives_its_golden_csv() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("golden");
    std::fs::create_dir_all(&dir).unwrap();
    let names = shipped(false);
    assert!(names.len() >= 10, "found only {names:?}");
    for f in GOLDEN_FLEETS {
        assert!(shipped(true).iter().any(|n| n == f), "{f} is not shipped");
    }
    // Two runs at a time: the scenarios are independent processes.
    let mut got: Vec<(String, String)> = Vec::new();
    for pair in names.chunks(2) {
        let ds: Vec<(String, String)> = std::thread::scope(|s| {
            let hs: Vec<_> = pair
                .iter()
                .map(|n| {
                    let dir = &dir;
                    s.spawn(move || (digest(n, dir), n.clone()))
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        got.extend(ds);
    }
    let mut text: String = got
        .iter()
        .map(|(d, n)| format!("{d}  {}.csv\n", n.trim_end_matches(".toml")))
        .collect();
    for f in GOLDEN_FLEETS {
        text.push_str(&fleet_digests(f, &dir));
    }
    let file = repo().join("scenarios/golden.sha256");
    if std::env::var_os("UPDATE_GOLDEN").is_some() {
        std::fs::write(&file, &text).unwrap();
        eprintln!("wrote {}", file.display());
        return;
    }
    let want = std::fs::read_to_string(&file).unwrap_or_default();
    let changed: Vec<&str> = text
        .lines()
        .filter(|l| !want.lines().any(|w| w == *l))
        .collect();
    assert!(
        changed.is_empty() && want.lines().count() == text.lines().count(),
        "CSV digests differ from scenarios/golden.sha256 (regenerate with UPDATE_GOLDEN=1 in a \
         commit that says why):\n{}",
        changed.join("\n")
    );
}
