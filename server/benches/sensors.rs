//! What the sensors cost a tick, in one sitting: the simulation of `sine-with-dwell-mu03` stepped
//! with its sensors and the same simulation without them (interleaved rounds from the same
//! state, best of each), and the sensors' own sampling alone. The model's step is not touched
//! by them (the step bench measures it). Prints JSON.
//!
//! `cargo bench --profile dev -p secv-server --bench sensors`

use std::hint::black_box;
use std::time::Instant;

use secv_server::sim::{Sim, StepConfig};

fn main() {
    let file = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios/sine-with-dwell-mu03.toml");
    let mut with = Sim::load(&file, StepConfig::SECV_1KHZ).unwrap_or_else(|e| {
        eprintln!("{e:#}");
        std::process::exit(2)
    });
    // Into the manoeuvre: at speed, the sine about to start.
    for _ in 0..4_500 {
        with.step();
    }
    let mut without = with.clone();
    let _ = without.fit_sensors(&file, None);
    // The sampling alone goes on from where the simulation is, its time running on across the
    // rounds so that every sensor keeps sampling at its rate.
    let mut truth = with.truth();
    let mut sensors = with.sensors().cloned();
    let ticks = 2_000u32;
    let round = |base: &Sim| {
        let mut s = base.clone();
        let t = Instant::now();
        for _ in 0..ticks {
            black_box(s.step());
        }
        t.elapsed().as_nanos() as f64 / f64::from(ticks)
    };
    let (mut best_with, mut best_without, mut best_sampling) =
        (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    for _ in 0..21 {
        best_without = best_without.min(round(&without));
        best_with = best_with.min(round(&with));
        if let Some(s) = sensors.as_mut() {
            let start = Instant::now();
            for k in 0..ticks {
                truth.t_ns += 1_000_000;
                truth.rate_radps[2] = 0.1 * f64::from(k % 7);
                black_box(s.tick(black_box(&truth)));
            }
            best_sampling = best_sampling.min(start.elapsed().as_nanos() as f64 / f64::from(ticks));
        }
    }
    let out = serde_json::json!({
        "machine": { "cpu": secv_server::serve::rt::cpu_name() },
        "scenario": "sine-with-dwell-mu03, from t = 4.5 s, 2000-tick rounds",
        "tick_without_sensors_ns": best_without,
        "tick_with_sensors_ns": best_with,
        "with_over_without": best_with / best_without,
        "sensors_sampling_alone_ns_per_tick": best_sampling,
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
}
