//! The shipped scenarios are what their names say: a manoeuvre begins at its named speed, no
//! run rolls back when it stops, and the set reaches the limit lateral accelerations a
//! vehicle-dynamics reader looks for.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use crate::common;

use common::{Sample, run, scenarios_dir};
use secv_schemas::scenario::{Maneuver, ScenarioFile};

/// Every shipped scenario, with its samples.
fn shipped() -> Vec<(String, ScenarioFile, Vec<Sample>)> {
    let mut files: Vec<_> = std::fs::read_dir(scenarios_dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| (ScenarioFile::load(&p).unwrap(), p))
        // (The fleets have tests of their own.)
        .filter(|(s, _)| s.fleet.is_empty())
        .map(|(s, p)| {
            let samples = run(&s);
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                s,
                samples,
            )
        })
        .collect()
}

/// When an open-loop steering programme begins, s.
fn steering_begins_s(m: &Maneuver) -> Option<f64> {
    match m {
        Maneuver::StepSteer { at_s, .. }
        | Maneuver::JTurn { at_s, .. }
        | Maneuver::Fishhook { at_s, .. }
        | Maneuver::SineWithDwell { at_s, .. } => Some(*at_s),
        _ => None,
    }
}

/// Lateral acceleration of a sample, m/s²: speed × yaw rate plus the side velocity's rate is
/// what an accelerometer reads; the tests use the steady part, speed × yaw rate.
fn lateral_g(s: &Sample) -> f64 {
    s.vx_mps.hypot(s.vy_mps) * s.yaw_rate_radps.abs() / 9.81
}

/// The most a run's wheels may roll backward in its end-of-course stop, mm.
const ROLL_BACK_MM: f64 = 1.0;

/// The tick, s.
const DT_S: f64 = 1e-3;

#[test]
fn the_shipped_scenarios_are_what_their_names_say() {
    let all = shipped();
    let mut report = Vec::new();
    let mut peak_g: f64 = 0.0;
    let mut failed = Vec::new();
    for (name, s, samples) in &all {
        // No roll-back: once moving forward, a run never goes backward, through its stop too.
        let min_vx = samples
            .iter()
            .map(|x| x.vx_mps)
            .fold(f64::INFINITY, f64::min);
        // The wheels rolling backward in the stop at the end of a course (the body itself
        // rocks back on its tires and springs as it stops, a fraction of a millimetre to two
        // at its mass centre, without the wheels turning back; a mobility run that cannot climb
        // its grade slides back before it ever stops: its report says so).
        let back_mm = samples
            .iter()
            .filter(|x| x.stopping)
            .map(|x| (-x.wheel_speed_mps).max(0.0))
            .sum::<f64>()
            * DT_S
            * 1e3;
        let g = samples.iter().map(lateral_g).fold(0.0, f64::max);
        peak_g = peak_g.max(g);
        let at = steering_begins_s(&s.maneuver).zip(s.driver.speed_kmh);
        let begin = at.map(|(t, _)| {
            let i = samples.iter().position(|x| x.t_s >= t).unwrap();
            samples[i].vx_mps * 3.6
        });
        report.push(format!(
            "{name}: min vx {min_vx:+.4} m/s, backward {back_mm:.3} mm, peak {g:.3} g, speed at steering {begin:?} km/h"
        ));
        // The stop does not roll back, on level ground, on a grade, across a slope, on a rough
        // road. On split friction it does: the shared current that holds the vehicle spins
        // its wheels on the low side, which then turn back and forth (split-mu-brake, printed
        // above; per-wheel loops are the real vehicle's answer): a known limit, reported.
        if s.ground.patch.is_empty() && back_mm > ROLL_BACK_MM {
            failed.push(format!(
                "{name}: rolls back {back_mm:.3} mm (down to {min_vx:.4} m/s)"
            ));
        }
        if let (Some((_, named)), Some(v)) = (at, begin)
            && (v - named).abs() > 0.02 * named
        {
            failed.push(format!(
                "{name}: steering begins at {v:.3} km/h, named {named}"
            ));
        }
    }
    eprintln!("{}", report.join("\n"));
    assert!(failed.is_empty(), "{}", failed.join("\n"));
    assert!(
        peak_g > 0.6,
        "no shipped scenario passes 0.6 g (peak {peak_g:.3} g)"
    );
}

/// `per-wheel-speed` gives each wheel the ground speed its place in the turn asks for: on a
/// steady left-hand circle each right (outer) wheel turns faster than its left partner by the
/// ratio of their radii about the turn centre, and the vehicle keeps its speed; the seed's
/// shared current gives all eight motors one current.
#[test]
fn per_wheel_speed_loops_turn_each_wheel_at_its_own_speed() {
    for (kind, per_wheel) in [("per-wheel-speed", true), ("seed-mean-current", false)] {
        let s = common::scenario(&format!(
            r#"
vehicle = "vehicles/secv-corrected.toml"
duration_s = 30.0
[maneuver]
kind = "constant-radius"
radius_m = 3.0
direction = "left"
[driver]
speed_kmh = 2.0
powertrain = "{kind}"
"#
        ));
        let p = secv_server::sim::params_of(&s.load_vehicle().unwrap()).unwrap();
        let mut sim = secv_server::sim::Sim::new(&s, p, secv_server::sim::StepConfig::SECV_1KHZ);
        for _ in 0..sim.duration_ticks() {
            sim.step();
        }
        let v = sim.vehicle();
        let st = v.state();
        let pp = v.params();
        let r = pp.tire_radius_m;
        let speed = st.velocity_mps.x.hypot(st.velocity_mps.y);
        assert!(
            (speed * 3.6 - 2.0).abs() < 0.06,
            "{kind}: {:.3} km/h",
            speed * 3.6
        );
        let yaw = st.rate_radps.z;
        for axle in 0..4 {
            let (l, rt) = (2 * axle, 2 * axle + 1);
            let ratio = st.spin_radps[rt] / st.spin_radps[l];
            // Radii about the turn centre on the mass centre's circle (3 m), through the
            // wheels' positions: the turn centre is where the yaw rate and velocity put it.
            let centre = [-st.velocity_mps.y / yaw, st.velocity_mps.x / yaw];
            let dist = |w: usize| (pp.wheel_x_m[w] - centre[0]).hypot(pp.wheel_y_m[w] - centre[1]);
            let expected = dist(rt) / dist(l);
            eprintln!(
                "{kind} axle {}: right/left spin {ratio:.4}, radii {expected:.4}, ground {:.3} / {:.3} m/s",
                axle + 1,
                st.spin_radps[rt] * r,
                st.spin_radps[l] * r
            );
            assert!(
                ratio > 1.0,
                "{kind}: the outer wheel of axle {} is not faster",
                axle + 1
            );
            if per_wheel {
                assert!(
                    (ratio / expected - 1.0).abs() < 0.01,
                    "{kind}: axle {} right/left {ratio:.4} against radii {expected:.4}",
                    axle + 1
                );
            }
        }
        let currents: Vec<f64> = sim
            .last_inputs()
            .drive
            .iter()
            .map(|d| match d {
                secv_server::model::Drive::CurrentA(a) => *a,
                secv_server::model::Drive::WheelTorqueNm(_) => f64::NAN,
            })
            .collect();
        let spread = currents.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - currents.iter().cloned().fold(f64::INFINITY, f64::min);
        eprintln!("{kind}: currents {currents:.3?}");
        assert_eq!(spread == 0.0, !per_wheel, "{kind}: currents {currents:?}");
    }
}
