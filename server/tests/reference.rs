//! The fast step against the readable reference step (`server/model/src/reference.rs`) on every
//! shipped scenario, driver and course included.
//!
//! The two compute the same equations but not always the same bits: the fast step uses the
//! model's own sine, cosine and arctangent (within a few units in the last place of libm's),
//! multiplies by precomputed inverses where the reference divides, and sums the eight wheels
//! pairwise where the reference sums them in order. Measured on the 17 shipped scenarios, the
//! two trajectories stay within 5e-15 m of each other and the peaks within 1e-13 relative: the
//! vehicle and its closed-loop driver are stable, and rounding does not grow. The tolerance,
//! 1e-9 m at every tick and 1e-9 relative on the peaks of yaw rate, lateral acceleration and
//! wheel angle, leaves six orders of magnitude for a libm that rounds differently, and catches
//! a changed equation: dropping the wheels' own roll couple (0.6 N·m of 5.9) from the
//! reference alone moved the 3 m circle's trajectory by 2.4e-6 m and its peak lateral
//! acceleration by 5e-3 relative.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use secv_server::sim::{Sim, StepConfig};

#[derive(Debug, Default)]
struct Peaks {
    yaw_rate: f64,
    lateral: f64,
    wheel_angle: f64,
}

fn run(file: &std::path::Path, reference: bool) -> (Vec<[f64; 2]>, Peaks) {
    let mut sim = Sim::load(file, StepConfig::SECV_1KHZ).unwrap();
    sim.use_reference_step(reference);
    let mut path = Vec::with_capacity(sim.duration_ticks() as usize);
    let mut peaks = Peaks::default();
    for _ in 0..sim.duration_ticks() {
        sim.step();
        let v = sim.vehicle();
        let (s, o) = (v.state(), v.outputs());
        path.push([s.position_m.x, s.position_m.y]);
        peaks.yaw_rate = peaks.yaw_rate.max(s.rate_radps.z.abs());
        peaks.lateral = peaks.lateral.max(o.accel_mps2[1].abs());
        peaks.wheel_angle = s
            .steer_rad
            .iter()
            .fold(peaks.wheel_angle, |a, x| a.max(x.abs()));
    }
    assert_eq!(v_health(&sim), (0, 0), "{}", file.display());
    (path, peaks)
}

fn v_health(sim: &Sim) -> (u64, u64) {
    let h = sim.vehicle().health();
    (h.nonfinite_inputs, h.nonfinite_steps)
}

#[test]
fn fast_step_follows_the_reference_step_on_every_shipped_scenario() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        // (A fleet is many of these vehicles: `fleet.rs` checks a lone one against its single run.)
        .filter(|p| {
            secv_schemas::scenario::ScenarioFile::load(p)
                .unwrap()
                .fleet
                .is_empty()
        })
        .collect();
    files.sort();
    assert!(files.len() >= 10);
    for f in &files {
        let ((fast, fp), (slow, rp)) = std::thread::scope(|s| {
            let a = s.spawn(|| run(f, false));
            let b = s.spawn(|| run(f, true));
            (a.join().unwrap(), b.join().unwrap())
        });
        let apart = fast
            .iter()
            .zip(&slow)
            .map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1]))
            .fold(0.0, f64::max);
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-9);
        eprintln!(
            "{}: apart at most {apart:.2e} m; peaks off by {:.1e} (yaw rate), {:.1e} (a_y), {:.1e} (wheel angle)",
            f.file_name().unwrap().to_string_lossy(),
            rel(fp.yaw_rate, rp.yaw_rate),
            rel(fp.lateral, rp.lateral),
            rel(fp.wheel_angle, rp.wheel_angle)
        );
        assert!(
            apart < 1e-9,
            "{}: {apart} m from the reference",
            f.display()
        );
        for (what, a, b) in [
            ("yaw rate", fp.yaw_rate, rp.yaw_rate),
            ("lateral acceleration", fp.lateral, rp.lateral),
            ("wheel angle", fp.wheel_angle, rp.wheel_angle),
        ] {
            assert!(
                rel(a, b) < 1e-9,
                "{}: peak {what} {a} against the reference's {b}",
                f.display()
            );
        }
    }
}
