//! The CSV export of CONTRACT.md: one row per tick, SI units, a header row.
//!
//! Numbers are written in Rust's shortest round-trip form, so a file holds exactly the values
//! the model computed and two identical runs give identical bytes.

use std::io::{self, Write};

use secv_schemas::vehicle::{WHEEL_NAMES, WHEELS};

use crate::sim::Sim;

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

/// Writes the row of the simulation's current tick.
pub fn write_row(out: &mut impl Write, sim: &Sim) -> io::Result<()> {
    let v = sim.vehicle();
    let s = v.state();
    let o = v.outputs();
    write!(
        out,
        "{},{},{},{},{},{},{},{},{},{},{},{}",
        sim.time_s(),
        s.position_m.x,
        s.position_m.y,
        s.position_m.z,
        s.attitude_rad.x,
        s.attitude_rad.y,
        s.attitude_rad.z,
        s.velocity_mps.x,
        s.velocity_mps.y,
        s.rate_radps.z,
        o.accel_mps2[0],
        o.accel_mps2[1]
    )?;
    for w in 0..WHEELS {
        write!(
            out,
            ",{},{},{},{},{},{},{}",
            s.steer_rad[w],
            s.spin_radps[w],
            o.fx_n[w],
            o.fy_n[w],
            o.fz_n[w],
            o.current_a[w],
            o.wheel_torque_nm[w]
        )?;
    }
    for w in 0..WHEELS {
        write!(
            out,
            ",{},{},{}",
            o.slip_ratio[w], o.slip_angle_rad[w], o.travel_m[w]
        )?;
    }
    writeln!(out, ",{}", sim.last_command().steering_wheel_rad)
}
