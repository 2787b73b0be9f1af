//! The step's cost on a ground against the flat step's, in one sitting: the same moving
//! vehicle stepped on the flat plane and on a ground with a height map of 2 cm cells and four
//! friction patches (the ground query for eight wheels and the general contact every sub-step),
//! in interleaved rounds. The map is level and the patches have the road's friction, so that the
//! vehicle does the same thing on both and the difference is the ground's code alone; the same
//! map with 3 mm waves (`bumpy`) adds what a rough ground asks of the tires (their slips leave
//! the tabulated range more often).
//!
//! The vehicle drives a circle of about 7.4 m radius at 4.5 m/s (16 km/h: its wheels cross a
//! cell every 4-5 ticks), and the same pair again at the mobility scenarios' 2 km/h
//! (`at_2kmh`); the map (1280 × 1280 samples, 13 MB) and the patches cover the whole circle,
//! and one patch's edge crosses it, so that the wheels meet the map's samples and the patches'
//! edges all the way round. Beside them, the same map in 1 m cells (`coarse_map...`: the query
//! and the contact without the fine map's memory). Prints JSON.
//!
//! `cargo bench -p secv-server --bench ground` (`SECV_GROUND_BENCH_ONLY=1`: the ground variant
//! alone, for a profiler; `=flat`, `=patches`, `=slow`, `=slow-flat`: those alone)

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
    // Each vehicle on the heap, apart from the others and from the bench's own locals (on the
    // stack, where they sat before, the same flat step ran 530 or 857 ns by where the frame put it).
    let mut flat = Box::new(sim.vehicle().clone());
    // A 1280 × 1280 map of 2 cm cells under the whole circle the vehicle drives (x from 1.1 to
    // 15.9 m, y from −1.0 to 13.7 in this scenario and these inputs), level or with waves of a
    // few millimetres.
    let n = 1280;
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
            origin_m: [s.position_m.x - 9.0, s.position_m.y - 4.0],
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
                // The last one's edge (x 1.25 m) cuts the circle.
                y_min_m: -10.0,
                y_max_m: 20.0,
                mu: sim.vehicle().mu(),
            })
            .collect(),
    };
    let variant = |g: Ground| {
        let mut v = Box::new(sim.vehicle().clone());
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
    // The same level map and patches in 1 m cells (27 x 27 samples over the same span, 5.8 KB, in
    // the first-level cache all the time; a wheel crosses a cell every few hundred ticks): the
    // query's arithmetic without the fine map's memory traffic and refills.
    let mut coarse_map = variant(Ground {
        heightmap: ground.heightmap.as_ref().map(|m| HeightMap {
            origin_m: m.origin_m,
            cell_m: 1.0,
            nx: 27,
            ny: 27,
            heights_m: vec![0.0; 27 * 27],
        }),
        ..ground.clone()
    });
    // At the mobility scenarios' speed too: the same vehicles held at 2 km/h by a proportional
    // loop on the drive current (the same few operations for both, outside the step), on the
    // same circle (about 80 s a lap).
    const SLOW_MPS: f64 = 2.0 / 3.6;
    let steer_rad = inputs.steer_rad;
    let slow_inputs = move |v: &secv_server::model::Vehicle| Inputs {
        drive: [Drive::CurrentA((40.0 * (SLOW_MPS - v.speed_mps())).clamp(-3.0, 3.0)); 8],
        steer_rad,
    };
    let slowed = |mut v: Box<secv_server::model::Vehicle>| {
        for _ in 0..10_000 {
            let i = slow_inputs(&v);
            v.step(&i, dt);
        }
        v
    };
    let mut slow_flat = slowed(flat.clone());
    // The circles lie inside the map: a lap and a half of a copy at each speed, checked.
    if let Some(m) = &ground.heightmap {
        let span = m.cell_m * (n - 1) as f64;
        for (mut probe, ticks, slow) in [
            (variant(ground.clone()), 15_000, false),
            (slowed(variant(ground.clone())), 130_000, true),
        ] {
            for _ in 0..ticks {
                let i = if slow { slow_inputs(&probe) } else { inputs };
                probe.step(&i, dt);
                let p = probe.state().position_m;
                let (u, w) = (p.x - m.origin_m[0], p.y - m.origin_m[1]);
                if !(1.0..span - 1.0).contains(&u) || !(1.0..span - 1.0).contains(&w) {
                    eprintln!("the vehicle left the map at ({:.2}, {:.2}) m", p.x, p.y);
                    std::process::exit(1);
                }
            }
        }
    }
    let mut slow_ground = slowed(variant(ground.clone()));
    let mut on_ground = variant(ground);
    // One round: 20 000 calls of `step_once`, ns a call (a generic function, compiled for each
    // closure: no call through a pointer in the timed loop).
    fn timed(mut step_once: impl FnMut()) -> f64 {
        let calls = 20_000;
        let t = Instant::now();
        for _ in 0..calls {
            step_once();
        }
        t.elapsed().as_nanos() as f64 / f64::from(calls)
    }
    let round = |v: &mut secv_server::model::Vehicle| timed(|| v.step(black_box(&inputs), dt));
    let round_slow = |v: &mut secv_server::model::Vehicle| {
        timed(|| {
            let i = slow_inputs(v);
            v.step(black_box(&i), dt)
        })
    };
    let (mut best_slow_flat, mut best_slow_ground) = (f64::INFINITY, f64::INFINITY);
    let mut slow_ratios = Vec::new();
    let (mut best_flat, mut best_ground) = (f64::INFINITY, f64::INFINITY);
    let (mut best_plane, mut best_patches) = (f64::INFINITY, f64::INFINITY);
    let (mut best_map, mut best_coarse) = (f64::INFINITY, f64::INFINITY);
    let mut ratios = Vec::new();
    // For a profiler: `SECV_GROUND_BENCH_ONLY=1` steps the ground variant alone, many times,
    // and prints nothing (`=flat`, `=patches`, `=slow`, `=slow-flat`: those alone).
    if let Some(only) = std::env::var_os("SECV_GROUND_BENCH_ONLY") {
        let (v, slow) = match only.to_str() {
            Some("flat") => (&mut flat, false),
            Some("patches") => (&mut patches_only, false),
            Some("slow-flat") => (&mut slow_flat, true),
            Some("slow") => (&mut slow_ground, true),
            _ => (&mut on_ground, false),
        };
        for _ in 0..100 {
            if slow {
                round_slow(v)
            } else {
                round(v)
            };
        }
        return;
    }
    for _ in 0..31 {
        let a = round(&mut flat);
        let b = round(&mut on_ground);
        best_plane = best_plane.min(round(&mut plane_only));
        best_patches = best_patches.min(round(&mut patches_only));
        best_map = best_map.min(round(&mut bumpy_map));
        best_coarse = best_coarse.min(round(&mut coarse_map));
        best_flat = best_flat.min(a);
        best_ground = best_ground.min(b);
        ratios.push(b / a);
        let (a, b) = (round_slow(&mut slow_flat), round_slow(&mut slow_ground));
        best_slow_flat = best_slow_flat.min(a);
        best_slow_ground = best_slow_ground.min(b);
        slow_ratios.push(b / a);
    }
    let median_of = |r: &[f64]| {
        let mut sorted = r.to_vec();
        sorted.sort_by(f64::total_cmp);
        sorted[sorted.len() / 2]
    };
    let median = median_of(&ratios);
    let s = slow_ground.state();
    if (s.velocity_mps.x - SLOW_MPS).abs() > 0.05 {
        eprintln!(
            "the slow vehicle ran at {:.3} m/s, not 2 km/h",
            s.velocity_mps.x
        );
        std::process::exit(1);
    }
    let cpu = secv_server::serve::rt::cpu_name();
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
        "coarse_map_and_patches_step_1ms_ns": best_coarse,
        "at_2kmh": {
            "flat_step_1ms_ns": best_slow_flat,
            "ground_step_1ms_ns": best_slow_ground,
            "ground_over_flat_best": best_slow_ground / best_slow_flat,
            "ground_over_flat_median_round": median_of(&slow_ratios),
        },
        "ground": "1280 x 1280 level height map of 2 cm cells under the vehicle's circle (bilinear), 4 friction patches of the road's mu",
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
}
