//! On split friction the shipped torque-vectoring controller holds the heading that full
//! throttle would lose: the left wheels on mu 0.2, the right on 0.8, steering straight.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use secv_client::control::{self, Controller, Tvc};
use secv_schemas::scenario::ScenarioFile;
use secv_server::serve::vehicle_summary;
use secv_server::sim::arbiter::External;
use secv_server::sim::{Sim, StepConfig, params_of};
use secv_tests::scenarios_dir;

/// Heading change over `split-mu-throttle.toml`, deg, with or without a controller stepped
/// every `CONTROL_PERIOD_TICKS` as `control::run` steps it.
fn heading_change(ctl: Option<&mut dyn Controller>) -> f64 {
    let file = scenarios_dir().join("split-mu-throttle.toml");
    let mut sim = Sim::load(&file, StepConfig::SECV_1KHZ).unwrap();
    let yaw0 = sim.vehicle().state().attitude_rad.z;
    let mut ctl = ctl;
    for k in 0..sim.duration_ticks() {
        let due = k.is_multiple_of(u64::from(control::CONTROL_PERIOD_TICKS));
        if let Some(c) = ctl.as_mut().filter(|_| due)
            && let Some(w) = c.update(&sim.state_msg()).wheels
        {
            sim.accept(0, &External::Wheels(w));
        }
        sim.step();
    }
    (sim.vehicle().state().attitude_rad.z - yaw0).to_degrees()
}

#[test]
fn torque_vectoring_at_least_halves_the_split_mu_heading_change() {
    let s = ScenarioFile::load(&scenarios_dir().join("split-mu-throttle.toml")).unwrap();
    let p = params_of(&s.load_vehicle().unwrap()).unwrap();
    let summary = vehicle_summary(&p, s.road.mu, 1000.0);
    let open = heading_change(None);
    let mut tvc = Tvc::new("tvc", &summary);
    let held = heading_change(Some(&mut tvc));
    eprintln!(
        "split mu, full throttle, 3 s: heading change {open:.3} deg alone, {held:.3} deg with tvc"
    );
    // Toward the low-friction side (left, positive yaw) alone.
    assert!(open > 0.0, "yawed {open:.3} deg");
    assert!(
        held.abs() <= 0.5 * open.abs(),
        "tvc: {held:.3} deg against {open:.3}"
    );
}
