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

fn shipped() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(repo().join("scenarios"))
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// The digest of the CSV of `secv-server run scenarios/<name> --csv F`.
fn digest(name: &str, dir: &Path) -> String {
    let csv = dir.join(format!("{name}.csv"));
    let out = Command::new(env!("CARGO_BIN_EXE_secv-server"))
        .args(["run", &format!("scenarios/{name}"), "--csv"])
        .arg(&csv)
        .current_dir(repo())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{name}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&csv).unwrap();
    std::fs::remove_file(&csv).unwrap();
    Sha256::digest(&bytes)
        .iter()
        .fold(String::new(), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

#[test]
fn every_shipped_scenario_gives_its_golden_csv() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("golden");
    std::fs::create_dir_all(&dir).unwrap();
    let names = shipped();
    assert!(names.len() >= 10, "found only {names:?}");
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
    let text: String = got
        .iter()
        .map(|(d, n)| format!("{d}  {}.csv\n", n.trim_end_matches(".toml")))
        .collect();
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
