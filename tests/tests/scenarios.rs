//! Every scenario shipped in `scenarios/` loads with its vehicle and drives its first seconds
//! with a finite state and no neutralised values.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use secv_server::sim::{Sim, StepConfig};

#[test]
fn every_shipped_scenario_loads_and_runs() {
    let files = secv_tests::shipped_scenarios();
    assert!(
        files.len() >= 4,
        "expected the shipped scenarios, found {files:?}"
    );
    for f in files {
        let mut sim = Sim::load(&f, StepConfig::SECV_1KHZ)
            .unwrap_or_else(|e| panic!("{}: {e:#}", f.display()));
        for _ in 0..sim.duration_ticks().min(3000) {
            sim.step();
        }
        let v = sim.vehicle();
        assert_eq!(v.health().nonfinite_steps, 0, "{}", f.display());
        assert_eq!(v.health().nonfinite_inputs, 0, "{}", f.display());
        let s = v.state();
        assert!(
            s.position_m.iter().all(|x| x.is_finite()),
            "{}",
            f.display()
        );
        assert!(
            s.position_m.z > 0.1 && s.position_m.z < 0.3,
            "{}: body at {} m",
            f.display(),
            s.position_m.z
        );
    }
}
