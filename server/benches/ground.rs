//! The step's cost on a ground against the flat step's, in one sitting: the same moving
//! vehicle stepped on the flat plane and on a ground with a 256 × 256 height map and four
//! friction patches (the ground query for eight wheels and the general contact every sub-step),
//! in interleaved rounds. The map is level and the patches have the road's friction, so that the
//! vehicle does the same thing on both and the difference is the ground's code alone; the same
//! map with 3 mm waves (`bumpy`) adds what a rough ground asks of the tires (their slips leave
//! the tabulated range more often). Prints JSON.
//!
//! `cargo bench -p secv-server --bench ground` (`SECV_GROUND_BENCH_ONLY=1`: the ground variant
//! alone, for a profiler; `=flat`, `=patches`: those alone)

mod common;

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use secv_server::model::ground::{Ground, HeightMap, Patch};
use secv_server::model::{Drive, Inputs};
use secv_server::sim::{Sim, StepConfig};

fn main() {
    let file =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/dlc-1kmh.toml");
    let mut sim = Sim::load(&file, StepConfig::SECV_1KHZ).unwrap_or_else(|e| {
        eprintln!("{e:#}");
        std::process::exit(2)
    });
    for _ in 0..30_000 {
        sim.step();
    }
    let dt = StepConfig::SECV_1KHZ.dt_s();
    let inputs = Inputs {
        drive: [Drive::CurrentA(1.0); 8],
        steer_rad: [0.1, 0.09, 0.05, 0.045, 0.0, 0.0, 0.0, 0.0],
    };
    let mut flat = sim.vehicle().clone();
    // A 256 × 256 map of 2 cm cells around the vehicle, heights of a few millimetres.
    let n = 256;
    let bumpy = 0.0;
    let heights: Vec<f64> = (0..n * n)
        .map(|k| {
            let (i, j) = ((k % n) as f64, (k / n) as f64);
            0.003 * (0.3 * i).sin() * (0.2 * j).cos() * bumpy
        })
        .collect();
    let s = sim.vehicle().state();
    let ground = Ground {
        slope: [0.0, 0.0],
        features: Vec::new(),
        heightmap: Some(HeightMap {
            origin_m: [s.position_m.x - 2.56, s.position_m.y - 2.56],
            cell_m: 0.02,
            nx: n,
            ny: n,
            heights_m: heights,
        }),
        tracks: None,
        patches: (0..4)
            .map(|k| Patch {
                x_min_m: s.position_m.x - 10.0 + f64::from(k),
                x_max_m: s.position_m.x + 10.0,
                y_min_m: -10.0,
                y_max_m: 10.0,
                mu: sim.vehicle().mu(),
            })
            .collect(),
    };
    let variant = |g: Ground| {
        let mut v = sim.vehicle().clone();
        v.put_on_ground(Arc::new(g), dt, 0.2);
        v
    };
    let mut plane_only = variant(Ground {
        slope: [0.05, 0.0],
        ..Ground::flat()
    });
    let _ = bumpy;
    let mut patches_only = variant(Ground {
        patches: ground.patches.clone(),
        ..Ground::flat()
    });
    let mut bumpy_map = variant(Ground {
        heightmap: ground.heightmap.clone().map(|mut m| {
            for (k, h) in m.heights_m.iter_mut().enumerate() {
                let (i, j) = ((k % n) as f64, (k / n) as f64);
                *h = 0.003 * (0.3 * i).sin() * (0.2 * j).cos();
            }
            m
        }),
        ..ground.clone()
    });
    let mut on_ground = variant(ground);
    let round = |v: &mut secv_server::model::Vehicle| {
        let calls = 20_000;
        let t = Instant::now();
        for _ in 0..calls {
            v.step(black_box(&inputs), dt);
        }
        t.elapsed().as_nanos() as f64 / f64::from(calls)
    };
    let (mut best_flat, mut best_ground) = (f64::INFINITY, f64::INFINITY);
    let (mut best_plane, mut best_patches) = (f64::INFINITY, f64::INFINITY);
    let mut best_map = f64::INFINITY;
    let mut ratios = Vec::new();
    // For a profiler: `SECV_GROUND_BENCH_ONLY=1` steps the ground variant alone, many times,
    // and prints nothing (`=flat`: the flat step alone, `=patches`: the patches alone).
    if let Some(only) = std::env::var_os("SECV_GROUND_BENCH_ONLY") {
        let v = match only.to_str() {
            Some("flat") => &mut flat,
            Some("patches") => &mut patches_only,
            _ => &mut on_ground,
        };
        for _ in 0..100 {
            round(v);
        }
        return;
    }
    for _ in 0..31 {
        let a = round(&mut flat);
        let b = round(&mut on_ground);
        best_plane = best_plane.min(round(&mut plane_only));
        best_patches = best_patches.min(round(&mut patches_only));
        best_map = best_map.min(round(&mut bumpy_map));
        best_flat = best_flat.min(a);
        best_ground = best_ground.min(b);
        ratios.push(b / a);
    }
    let mut sorted = ratios.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let cpu = common::cpu_model();
    let out = serde_json::json!({
        "machine": { "cpu": cpu },
        "flat_step_1ms_ns": best_flat,
        "ground_step_1ms_ns": best_ground,
        "ground_over_flat_best": best_ground / best_flat,
        "ground_over_flat_median_round": median,
        "ground_over_flat_by_round": ratios,
        "plane_only_step_1ms_ns": best_plane,
        "patches_only_step_1ms_ns": best_patches,
        "bumpy_map_and_patches_step_1ms_ns": best_map,
        "ground": "256 x 256 level height map (bilinear), 4 friction patches of the road's mu",
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
}
