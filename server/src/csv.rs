//! The CSV export of CONTRACT.md: one row per tick, SI units, a header row.
//!
//! Numbers are written in Rust's shortest round-trip form, so a file holds exactly the values
//! the model computed and two identical runs give identical bytes.

use std::io::{self, Write};

use secv_schemas::vehicle::WHEEL_NAMES;
use secv_schemas::wire::StateMsg;

/// The per-wheel signals, in column order, with their column-name stems.
const WHEEL_SIGNALS: [&str; 7] = ["steer", "omega", "fx", "fy", "fz", "current", "torque"];
const WHEEL_UNITS: [&str; 7] = ["rad", "radps", "n", "n", "n", "a", "nm"];

/// The header row.
pub fn header() -> String {
    let mut cols: Vec<String> = [
        "t_s",
        "x_m",
        "y_m",
        "z_m",
        "roll_rad",
        "pitch_rad",
        "yaw_rad",
        "vx_mps",
        "vy_mps",
        "yaw_rate_radps",
        "ax_mps2",
        "ay_mps2",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for w in WHEEL_NAMES {
        for (sig, unit) in WHEEL_SIGNALS.iter().zip(WHEEL_UNITS) {
            cols.push(format!("{sig}_{w}_{unit}"));
        }
    }
    for w in WHEEL_NAMES {
        cols.push(format!("slip_ratio_{w}"));
        cols.push(format!("slip_angle_{w}_rad"));
        cols.push(format!("travel_{w}_m"));
    }
    cols.push("steering_wheel_rad".into());
    cols.join(",")
}

/// Writes the row of one state message (the offline run and the daemon's recorder both write
/// through here, so their files agree byte for byte).
pub fn write_row(out: &mut impl Write, m: &StateMsg) -> io::Result<()> {
    let t_s = m.sim_time_ns as f64 / 1e9;
    write!(
        out,
        "{},{},{},{},{},{},{},{},{},{},{},{}",
        t_s,
        m.position_m[0],
        m.position_m[1],
        m.position_m[2],
        m.attitude_rad[0],
        m.attitude_rad[1],
        m.attitude_rad[2],
        m.velocity_mps[0],
        m.velocity_mps[1],
        m.rate_radps[2],
        m.accel_mps2[0],
        m.accel_mps2[1]
    )?;
    for w in &m.wheels {
        write!(
            out,
            ",{},{},{},{},{},{},{}",
            w.steer_rad, w.spin_radps, w.fx_n, w.fy_n, w.fz_n, w.current_a, w.torque_nm
        )?;
    }
    for w in &m.wheels {
        write!(out, ",{},{},{}", w.slip_ratio, w.slip_angle_rad, w.travel_m)?;
    }
    writeln!(out, ",{}", m.steering_wheel_rad)
}
