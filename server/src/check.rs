//! `secv-server params check`: an audit of a vehicle file a vehicle engineer would do by hand —
//! units, ranges, the inertias against the body's size, static loads and deflections, natural
//! frequencies — printed as a report.

use std::fmt::Write;

use secv_schemas::vehicle::{VehicleFile, WHEEL_NAMES, WHEELS};

use crate::model::Params;
use crate::model::params::GRAVITY_MPS2;

/// A finding of the audit.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    /// The key concerned.
    pub key: &'static str,
    /// What is wrong.
    pub message: String,
}

/// The audit's text and the findings that flag a value as implausible.
#[derive(Debug, Clone)]
pub struct Audit {
    /// The printed report.
    pub report: String,
    /// Implausible values (the file still loads).
    pub flags: Vec<Finding>,
}

/// Audits a vehicle file that has loaded (its values have passed the loader's range checks).
pub fn audit(v: &VehicleFile, p: &Params) -> Audit {
    let mut r = String::new();
    let mut flags = Vec::new();
    let g = GRAVITY_MPS2;
    let _ = writeln!(r, "vehicle: {} ({})", v.name, v.path.display());
    let _ = writeln!(
        r,
        "mass: total {:.3} kg, sprung {:.3} kg, unsprung {:.3} kg",
        p.total_kg,
        p.sprung_kg,
        p.total_kg - p.sprung_kg
    );

    // Radius of gyration against the largest any mass inside the body could have: all of it at
    // the corners of the face it turns in, at half that face's diagonal.
    let [l, w, h] = p.body_size_m;
    let checks: [(&'static str, &str, f64, f64, f64); 3] = [
        (
            "mass.roll_inertia_kgm2",
            "roll",
            v.mass.roll_inertia_kgm2,
            w,
            h,
        ),
        (
            "mass.pitch_inertia_kgm2",
            "pitch",
            v.mass.pitch_inertia_kgm2,
            l,
            h,
        ),
        (
            "mass.yaw_inertia_kgm2",
            "yaw",
            v.mass.yaw_inertia_kgm2,
            l,
            w,
        ),
    ];
    let _ = writeln!(
        r,
        "sprung-mass inertia (body {:.3} x {:.3} x {:.3} m):",
        l, w, h
    );
    for (key, axis, i, a, b) in checks {
        let k = (i / p.sprung_kg).sqrt();
        let k_max = 0.5 * a.hypot(b);
        let k_box = ((a * a + b * b) / 12.0).sqrt();
        let verdict = if k > k_max {
            flags.push(Finding {
                key,
                message: format!(
                    "{axis} radius of gyration {k:.3} m exceeds {k_max:.3} m, the most any mass inside the body can have; a uniform box gives {:.3} kg·m²",
                    p.sprung_kg * k_box * k_box
                ),
            });
            "IMPOSSIBLE"
        } else if k > 1.2 * k_box {
            "high (above a uniform box)"
        } else {
            "plausible"
        };
        let _ = writeln!(
            r,
            "  {axis:5} I = {i:10.4} kg·m², radius of gyration {k:.3} m (uniform box {k_box:.3} m, corners {k_max:.3} m): {verdict}"
        );
    }

    let loads = p.static_wheel_loads_n();
    let total: f64 = loads.iter().sum();
    let _ = writeln!(
        r,
        "static wheel loads (sum {:.2} N = {:.4} · m·g):",
        total,
        total / (p.total_kg * g)
    );
    for wi in 0..WHEELS {
        let spring = (loads[wi] - p.unsprung_kg[wi] * g) / p.spring_n_per_m[wi];
        let tire = loads[wi] / p.tire_k_n_per_m;
        let _ = writeln!(
            r,
            "  {}: {:6.2} N, spring deflection {:5.2} mm, tire deflection {:4.2} mm",
            WHEEL_NAMES[wi],
            loads[wi],
            spring * 1e3,
            tire * 1e3
        );
        if spring > p.bump_travel_m + p.rebound_travel_m {
            flags.push(Finding {
                key: "suspension.spring_n_per_mm",
                message: format!(
                    "wheel {} sinks {:.1} mm under its static load, more than its travel",
                    WHEEL_NAMES[wi],
                    spring * 1e3
                ),
            });
        }
    }

    // Natural frequencies: body heave on springs and tires in series, roll and pitch on the
    // springs, wheel hop between spring and tire.
    let k_s: f64 = p.spring_n_per_m.iter().sum::<f64>() / WHEELS as f64;
    let k_series = 1.0 / (1.0 / k_s + 1.0 / p.tire_k_n_per_m);
    let heave = (WHEELS as f64 * k_series / p.sprung_kg).sqrt();
    let roll_k: f64 = (0..WHEELS)
        .map(|i| p.spring_n_per_m[i] * p.wheel_y_m[i].powi(2))
        .sum();
    let pitch_k: f64 = (0..WHEELS)
        .map(|i| p.spring_n_per_m[i] * p.wheel_x_m[i].powi(2))
        .sum();
    let roll = (roll_k / v.mass.roll_inertia_kgm2).sqrt();
    let pitch = (pitch_k / v.mass.pitch_inertia_kgm2).sqrt();
    let hop = ((k_s + p.tire_k_n_per_m) / p.unsprung_kg[0]).sqrt();
    let c: f64 = p.damper_n_s_per_m.iter().sum::<f64>();
    let zeta = c / (2.0 * (WHEELS as f64 * k_s * p.sprung_kg).sqrt());
    let hz = |w: f64| w / std::f64::consts::TAU;
    let _ = writeln!(r, "natural frequencies:");
    let _ = writeln!(
        r,
        "  body heave {:.2} Hz (damping ratio {:.2})",
        hz(heave),
        zeta
    );
    let _ = writeln!(
        r,
        "  body roll  {:.2} Hz, body pitch {:.2} Hz",
        hz(roll),
        hz(pitch)
    );
    let _ = writeln!(r, "  wheel hop  {:.2} Hz", hz(hop));
    if roll < 1.0 * std::f64::consts::TAU || pitch < 1.0 * std::f64::consts::TAU {
        let _ = writeln!(
            r,
            "  (roll or pitch below 1 Hz on 3.34 N/mm springs points at the inertias above)"
        );
    }

    let m = &p.motor;
    let v_noload = m.no_load_speed_radps / p.gear_ratio * p.tire_radius_m;
    let _ = writeln!(r, "motor (derived from the datasheet):");
    let _ = writeln!(
        r,
        "  stall current {:.2} A, terminal resistance {:.4} Ω, torque constant {:.2} mN·m/A",
        m.stall_current_a,
        m.resistance_ohm,
        m.torque_constant_nm_per_a * 1e3
    );
    let _ = writeln!(
        r,
        "  torque at nominal current {:.1} mN·m (datasheet {:.1} mN·m)",
        m.torque_nm(v.motor.nominal_current_a, 1e3) * 1e3,
        v.motor.nominal_torque_mnm
    );
    let _ = writeln!(
        r,
        "  vehicle no-load speed {:.2} m/s = {:.1} km/h (gear {:.1}, radius {:.1} mm)",
        v_noload,
        v_noload * 3.6,
        p.gear_ratio,
        p.tire_radius_m * 1e3
    );
    let traction = WHEELS as f64
        * m.torque_constant_nm_per_a
        * (m.max_current_a - m.no_load_current_a)
        * p.gear_ratio
        / p.tire_radius_m;
    let _ = writeln!(
        r,
        "  tractive force at maximum current {:.1} N = {:.2} g",
        traction,
        traction / (p.total_kg * g)
    );
    if flags.is_empty() {
        let _ = writeln!(r, "verdict: no implausible values");
    } else {
        let _ = writeln!(r, "verdict: {} implausible value(s):", flags.len());
        for f in &flags {
            let _ = writeln!(r, "  {}: {}", f.key, f.message);
        }
    }
    Audit { report: r, flags }
}
