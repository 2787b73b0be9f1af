//! What a peer may ask the daemon to read: `srv/scenario` names a scenario inside the scenario
//! root the daemon was started with (`--scenario-root`, by default the folder of `--scenario`),
//! and nothing else.
//!
//! A name is one path component of letters, digits, `-`, `_` and `.` (not leading, no `..`),
//! with or without `.toml`. It resolves to a regular file inside the root once every symbolic
//! link is followed, of at most [`MAX_FILE_BYTES`]; so is the vehicle file the scenario names.
//! Files are opened without blocking (`O_NONBLOCK`: a FIFO swapped in after the check does not
//! hang the service thread), checked again on the open handle, and read no further than the
//! cap, so `/dev/zero`, a FIFO, `/etc/shadow`, `../../etc/passwd` or a link leading out are all
//! refused before a byte of them is read. The caller learns only that the request was refused;
//! why is in the daemon's log.

use std::io::Read;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

/// Largest scenario or vehicle file the daemon reads for a peer, bytes.
pub const MAX_FILE_BYTES: u64 = 64 * 1024;

/// Longest scenario name, bytes.
pub const MAX_NAME_BYTES: usize = 64;

/// Why a request was refused: for the daemon's log, never for the caller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal(pub String);

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The scenario file a name stands for inside `root`.
///
/// # Errors
/// A name that is not one plain component, or a file that is not a regular file inside `root`.
pub fn scenario_path(root: &Path, name: &str) -> Result<PathBuf, Refusal> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.');
    if name.is_empty()
        || name.len() > MAX_NAME_BYTES
        || name.starts_with('.')
        || name.contains("..")
        || !name.chars().all(ok_char)
    {
        return Err(Refusal(format!("{name:?} is not a scenario name")));
    }
    let file = if name.ends_with(".toml") {
        name.to_string()
    } else {
        format!("{name}.toml")
    };
    inside(root, &root.join(file))
}

/// `path` with every link followed, if it is a regular file inside `root`.
///
/// # Errors
/// A path outside `root`, missing, or not a regular file.
pub fn inside(root: &Path, path: &Path) -> Result<PathBuf, Refusal> {
    let root = root
        .canonicalize()
        .map_err(|e| Refusal(format!("scenario root {}: {e}", root.display())))?;
    let real = path
        .canonicalize()
        .map_err(|e| Refusal(format!("{}: {e}", path.display())))?;
    if !real.starts_with(&root) {
        return Err(Refusal(format!(
            "{} leads to {}, outside the scenario root {}",
            path.display(),
            real.display(),
            root.display()
        )));
    }
    let meta = std::fs::metadata(&real).map_err(|e| Refusal(format!("{}: {e}", real.display())))?;
    if !meta.is_file() {
        return Err(Refusal(format!("{} is not a regular file", real.display())));
    }
    Ok(real)
}

/// The text of a regular file of at most [`MAX_FILE_BYTES`], opened without blocking.
///
/// # Errors
/// A file that cannot be opened, is not regular once open, is too long or is not UTF-8.
pub fn read_capped(path: &Path) -> Result<String, Refusal> {
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| Refusal(format!("{}: {e}", path.display())))?;
    let meta = f
        .metadata()
        .map_err(|e| Refusal(format!("{}: {e}", path.display())))?;
    if !meta.is_file() {
        return Err(Refusal(format!("{} is not a regular file", path.display())));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(Refusal(format!(
            "{} is {} bytes, more than {MAX_FILE_BYTES}",
            path.display(),
            meta.len()
        )));
    }
    let mut text = String::new();
    f.take(MAX_FILE_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| Refusal(format!("{}: {e}", path.display())))?;
    if text.len() as u64 > MAX_FILE_BYTES {
        return Err(Refusal(format!(
            "{} grew past {MAX_FILE_BYTES} bytes",
            path.display()
        )));
    }
    Ok(text)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn names_that_are_not_one_plain_component_are_refused() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        for bad in [
            "",
            "/etc/passwd",
            "../../etc/passwd",
            "..",
            ".hidden",
            "a/b",
            "dlc-1kmh.toml/..",
            "x\0y",
            "dlc 1kmh",
            &"a".repeat(65),
        ] {
            assert!(scenario_path(&root, bad).is_err(), "{bad:?} accepted");
        }
        let p = scenario_path(&root, "dlc-1kmh").unwrap();
        assert!(p.ends_with("dlc-1kmh.toml"));
        assert_eq!(scenario_path(&root, "dlc-1kmh.toml").unwrap(), p);
        assert!(scenario_path(&root, "no-such-scenario").is_err());
    }
}
