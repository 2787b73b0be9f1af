//! TruckSim-style tire tables: force (or moment) against slip at several loads, as CSV.
//!
//! The first row is a header: the slip column's name (`slip_ratio` for Fx, `slip_angle_deg` for Fy
//! and Mz), then one column per vertical load, named by the load in newtons (`20`, `45`, `90`).
//! Each following row holds one slip value and the force (N, or N·m for Mz) at each load. Slip
//! increases strictly from row to row and must cover both signs; loads increase from left to
//! right. Lines starting with `#` are comments.

use std::path::Path;

use crate::error::LoadError;

/// One table: `values[row * loads.len() + col]` is the force at `slips[row]` and `loads_n[col]`.
#[derive(Debug, Clone, PartialEq)]
pub struct TireTable {
    /// Name of the slip column as written in the header.
    pub slip_name: String,
    /// Slip values (ratio, or degrees), increasing.
    pub slips: Vec<f64>,
    /// Vertical loads, N, increasing.
    pub loads_n: Vec<f64>,
    /// Forces, row-major over slips then loads.
    pub values: Vec<f64>,
}

impl TireTable {
    /// Reads a table whose slip column must be called `slip_name`.
    pub fn load(path: &Path, slip_name: &str) -> Result<Self, LoadError> {
        let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(path, &text, slip_name)
    }

    /// Parses table text that came from `path`.
    pub fn parse(path: &Path, text: &str, slip_name: &str) -> Result<Self, LoadError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((hline, header)) = lines.next() else {
            return Err(LoadError::invalid(path, "", "empty table: no header row"));
        };
        let cells: Vec<&str> = header.split(',').map(str::trim).collect();
        if cells[0] != slip_name {
            return Err(LoadError::at_line(
                path,
                hline,
                "header",
                format!("first column must be `{slip_name}`, found `{}`", cells[0]),
            ));
        }
        if cells.len() < 2 {
            return Err(LoadError::at_line(
                path,
                hline,
                "header",
                "needs at least one load column",
            ));
        }
        let mut loads_n = Vec::with_capacity(cells.len() - 1);
        for c in &cells[1..] {
            let v: f64 = c.parse().map_err(|_| {
                LoadError::at_line(
                    path,
                    hline,
                    "header",
                    format!("load column `{c}` is not a number of newtons"),
                )
            })?;
            if !(v.is_finite() && v > 0.0) || loads_n.last().is_some_and(|l| v <= *l) {
                return Err(LoadError::at_line(
                    path,
                    hline,
                    "header",
                    "loads must be positive and increasing",
                ));
            }
            loads_n.push(v);
        }
        let mut slips = Vec::new();
        let mut values = Vec::new();
        for (line, row) in lines {
            let cells: Vec<&str> = row.split(',').map(str::trim).collect();
            if cells.len() != loads_n.len() + 1 {
                return Err(LoadError::at_line(
                    path,
                    line,
                    "",
                    format!(
                        "expected {} cells, found {}",
                        loads_n.len() + 1,
                        cells.len()
                    ),
                ));
            }
            let mut nums = cells
                .iter()
                .map(|c| c.parse::<f64>().ok().filter(|v| v.is_finite()));
            let slip = nums
                .next()
                .flatten()
                .ok_or_else(|| LoadError::at_line(path, line, slip_name, "not a finite number"))?;
            if slips.last().is_some_and(|s| slip <= *s) {
                return Err(LoadError::at_line(
                    path,
                    line,
                    slip_name,
                    "slip must increase from row to row",
                ));
            }
            slips.push(slip);
            for (col, v) in nums.enumerate() {
                let v = v.ok_or_else(|| {
                    LoadError::at_line(
                        path,
                        line,
                        format!("load column {}", col + 1),
                        "not a finite number",
                    )
                })?;
                values.push(v);
            }
        }
        if slips.len() < 3 || slips[0] >= 0.0 || slips[slips.len() - 1] <= 0.0 {
            return Err(LoadError::invalid(
                path,
                slip_name,
                "needs at least 3 rows spanning negative and positive slip",
            ));
        }
        Ok(TireTable {
            slip_name: slip_name.to_string(),
            slips,
            loads_n,
            values,
        })
    }

    /// Writes the table in the format that [`TireTable::parse`] reads.
    pub fn to_csv(&self) -> String {
        let mut s = self.slip_name.clone();
        for l in &self.loads_n {
            s.push_str(&format!(",{l}"));
        }
        s.push('\n');
        for (r, slip) in self.slips.iter().enumerate() {
            s.push_str(&format!("{slip}"));
            for c in 0..self.loads_n.len() {
                s.push_str(&format!(",{}", self.values[r * self.loads_n.len() + c]));
            }
            s.push('\n');
        }
        s
    }
}
