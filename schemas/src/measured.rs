//! Measured logs of the vehicle, to validate a run against.
//!
//! A measured log is a CSV file with a header row. Its columns, in any order, with the unit in the
//! name:
//!
//! - time: `t_s` (required; strictly increasing);
//! - speed: `speed_mps` or `speed_kmh` (required);
//! - yaw rate: `yaw_rate_radps` or `yaw_rate_degps` (required);
//! - wheel angles: `steer_<W>_rad` or `steer_<W>_deg` for `W` in `1l 1r 2l 2r 3l 3r 4l 4r`
//!   (optional, each on its own).
//!
//! Other columns are ignored. Rows may come at any rate (GPS at 10 Hz, IMU at 100 Hz); the
//! validation resamples them. Lines starting with `#` are comments. An empty cell or a value that
//! is not a finite number is refused with its line.

use std::path::Path;

use crate::error::LoadError;
use crate::vehicle::{WHEEL_NAMES, WHEELS};

/// A measured log in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredLog {
    /// Time of each row, s.
    pub t_s: Vec<f64>,
    /// Longitudinal speed, m/s.
    pub speed_mps: Vec<f64>,
    /// Yaw rate, rad/s.
    pub yaw_rate_radps: Vec<f64>,
    /// Wheel angles, rad, for the wheels the log has.
    pub steer_rad: [Option<Vec<f64>>; WHEELS],
}

impl MeasuredLog {
    /// Reads a measured log.
    pub fn load(path: &Path) -> Result<Self, LoadError> {
        let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text)
    }

    /// Parses a measured log's text that came from `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Self, LoadError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((hline, header)) = lines.next() else {
            return Err(LoadError::invalid(path, "", "empty file: no header row"));
        };
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let find = |alts: &[(&str, f64)]| -> Option<(usize, f64)> {
            alts.iter()
                .find_map(|(n, scale)| names.iter().position(|c| c == n).map(|i| (i, *scale)))
        };
        let deg = std::f64::consts::PI / 180.0;
        let need = |alts: &[(&str, f64)], what: &str| {
            find(alts).ok_or_else(|| {
                let opts: Vec<&str> = alts.iter().map(|a| a.0).collect();
                LoadError::at_line(
                    path,
                    hline,
                    "header",
                    format!("missing {what} column ({})", opts.join(" or ")),
                )
            })
        };
        let t_col = need(&[("t_s", 1.0)], "time")?;
        let v_col = need(&[("speed_mps", 1.0), ("speed_kmh", 1.0 / 3.6)], "speed")?;
        let r_col = need(
            &[("yaw_rate_radps", 1.0), ("yaw_rate_degps", deg)],
            "yaw rate",
        )?;
        let steer_cols: Vec<Option<(usize, f64)>> = WHEEL_NAMES
            .iter()
            .map(|w| {
                let rad = format!("steer_{w}_rad");
                let dg = format!("steer_{w}_deg");
                find(&[(rad.as_str(), 1.0), (dg.as_str(), deg)])
            })
            .collect();
        let mut log = MeasuredLog {
            t_s: Vec::new(),
            speed_mps: Vec::new(),
            yaw_rate_radps: Vec::new(),
            steer_rad: Default::default(),
        };
        for (w, c) in steer_cols.iter().enumerate() {
            if c.is_some() {
                log.steer_rad[w] = Some(Vec::new());
            }
        }
        for (line, row) in lines {
            let cells: Vec<&str> = row.split(',').map(str::trim).collect();
            if cells.len() != names.len() {
                return Err(LoadError::at_line(
                    path,
                    line,
                    "",
                    format!("expected {} cells, found {}", names.len(), cells.len()),
                ));
            }
            let get = |(col, scale): (usize, f64)| -> Result<f64, LoadError> {
                cells[col]
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .map(|v| v * scale)
                    .ok_or_else(|| {
                        LoadError::at_line(
                            path,
                            line,
                            names[col],
                            format!("`{}` is not a finite number", cells[col]),
                        )
                    })
            };
            let t = get(t_col)?;
            if let Some(prev) = log.t_s.last()
                && t <= *prev
            {
                return Err(LoadError::at_line(
                    path,
                    line,
                    "t_s",
                    format!("time goes backwards or stands still ({t} after {prev})"),
                ));
            }
            log.t_s.push(t);
            log.speed_mps.push(get(v_col)?);
            log.yaw_rate_radps.push(get(r_col)?);
            for (w, c) in steer_cols.iter().enumerate() {
                if let (Some(c), Some(v)) = (c, log.steer_rad[w].as_mut()) {
                    v.push(get(*c)?);
                }
            }
        }
        if log.t_s.len() < 2 {
            return Err(LoadError::invalid(path, "", "needs at least two data rows"));
        }
        Ok(log)
    }
}
