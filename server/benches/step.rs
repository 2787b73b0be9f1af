//! The model's cost: one 1 ms step of the full 23-DOF vehicle, a 60 s manoeuvre and a 600 s
//! straight as `secv-server run` does them (driver, powertrain, course, cone checks; no CSV),
//! and the run's real-time factor over the step's, all in one sitting. Prints JSON.
//!
//! `cargo bench -p secv-server --bench step`

use std::hint::black_box;
use std::time::Instant;

use secv_server::model::{Drive, Inputs, StepIsa};
use secv_server::sim::{Sim, StepConfig};

fn scenarios() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

/// Best of `rounds` timings of `f`, in ns per call of `n` calls.
fn best_ns(rounds: usize, n: u64, mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let t = Instant::now();
        for _ in 0..n {
            f();
        }
        best = best.min(t.elapsed().as_nanos() as f64 / n as f64);
    }
    best
}

fn main() {
    // A moving, turning vehicle: the DLC after 30 s, then the model alone with fixed inputs.
    let mut sim = Sim::load(&scenarios().join("dlc-1kmh.toml"), StepConfig::SECV_1KHZ)
        .unwrap_or_else(|e| {
            eprintln!("{e:#}");
            std::process::exit(2)
        });
    for _ in 0..30_000 {
        sim.step();
    }
    let mut vehicle = sim.vehicle().clone();
    let inputs = Inputs {
        drive: [Drive::CurrentA(1.0); 8],
        steer_rad: [0.1, 0.09, 0.05, 0.045, 0.0, 0.0, 0.0, 0.0],
    };
    let dt = StepConfig::SECV_1KHZ.dt_s();
    let model_ns = best_ns(5, 200_000, || vehicle.step(black_box(&inputs), dt));
    // The same by wheel torque commands, which the step turns into currents first.
    let mut by_torque = sim.vehicle().clone();
    let torque_inputs = Inputs {
        drive: [Drive::WheelTorqueNm(0.1); 8],
        ..inputs
    };
    let torque_ns = best_ns(5, 200_000, || by_torque.step(black_box(&torque_inputs), dt));
    // The same step in each instruction set the CPU has (the figures above use the widest).
    let mut per_isa = serde_json::Map::new();
    for isa in StepIsa::available() {
        let mut v = sim.vehicle().clone();
        v.use_isa(isa);
        let ns = best_ns(5, 100_000, || v.step(black_box(&inputs), dt));
        per_isa.insert(isa.name().to_string(), serde_json::json!(ns));
    }
    let mut sim2 = sim.clone();
    let tick_ns = best_ns(5, 50_000, || {
        black_box(sim2.step());
    });

    let run_start = Instant::now();
    let mut run = Sim::load(&scenarios().join("dlc-1kmh.toml"), StepConfig::SECV_1KHZ)
        .unwrap_or_else(|e| {
            eprintln!("{e:#}");
            std::process::exit(2)
        });
    let build_s = run_start.elapsed().as_secs_f64();
    let t = Instant::now();
    for _ in 0..60_000 {
        run.step();
    }
    let run_s = t.elapsed().as_secs_f64();
    // The whole `run` of a 600 s scenario against the step measured above: what the shell
    // around the model (driver, powertrain, path search, cone checks) costs on top of it.
    let text = "vehicle = \"vehicles/secv.toml\"\nduration_s = 600.0\n[road]\nmu = 0.8\n[maneuver]\nkind = \"straight\"\nlength_m = 400.0\n[driver]\nspeed_kmh = 2.0\n";
    let load = || -> anyhow::Result<_> {
        let s = secv_schemas::scenario::ScenarioFile::parse(
            &scenarios().join("straight-600s.toml"),
            text,
        )?;
        let p = secv_server::sim::params_of(&s.load_vehicle()?)?;
        Ok((s, p))
    };
    let straight = load().unwrap_or_else(|e| {
        eprintln!("{e:#}");
        std::process::exit(2)
    });
    // Three rounds, each a whole run beside a fresh measure of the step, so that a noisy
    // neighbour on a shared VM slows both alike; the best of each is kept, and every round's
    // own ratio is printed too.
    let built = Sim::new(&straight.0, straight.1.clone(), StepConfig::SECV_1KHZ);
    let ticks = built.duration_ticks();
    let mut long_s = f64::INFINITY;
    let mut round_step_ns = f64::INFINITY;
    let mut rounds = Vec::new();
    for _ in 0..3 {
        let mut long = built.clone();
        let t = Instant::now();
        for _ in 0..ticks {
            black_box(long.step());
        }
        let run = t.elapsed().as_secs_f64();
        let mut v = sim.vehicle().clone();
        let step = best_ns(3, 100_000, || v.step(black_box(&inputs), dt));
        rounds.push((600.0 / run) / (1e6 / step));
        long_s = long_s.min(run);
        round_step_ns = round_step_ns.min(step);
    }
    let long_factor = 600.0 / long_s;
    // The shell's parts one by one, on the straight's vehicle half-way: where a `run` tick's
    // time beyond the step goes.
    let shell = {
        let mut half = Sim::new(&straight.0, straight.1.clone(), StepConfig::SECV_1KHZ);
        for _ in 0..ticks / 2 {
            half.step();
        }
        let v = half.vehicle().clone();
        let t_s = half.time_s();
        let mut driver = half.driver().clone();
        let cmd = *half.last_command();
        let mut powertrain = secv_server::sim::driver::Powertrain::new(
            secv_server::sim::driver::SpeedGains::from_scenario(&straight.0.driver),
            straight.0.driver.powertrain,
        );
        let geometry = v.params().steering;
        let mode = secv_server::sim::params::steering_mode(cmd.mode);
        let mut sim3 = half.clone();
        let tick = best_ns(5, 50_000, || {
            black_box(sim3.step());
        });
        let driver_ns = best_ns(5, 200_000, || {
            black_box(driver.command(black_box(t_s), &v, dt));
        });
        let powertrain_ns = best_ns(5, 200_000, || {
            black_box(powertrain.inputs(black_box(&cmd), &v, dt));
        });
        let angles_ns = best_ns(5, 200_000, || {
            black_box(geometry.wheel_angles(mode, black_box(cmd.steering_wheel_rad)));
        });
        let inverse_ns = best_ns(5, 200_000, || {
            black_box(geometry.steering_wheel_for(mode, black_box(0.01)));
        });
        let path = driver.path().clone();
        let s = v.state();
        let pos = [s.position_m.x, s.position_m.y];
        let (seg, _) = path.nearest(pos, None, 40);
        let nearest_ns = best_ns(5, 200_000, || {
            black_box(path.nearest(black_box(pos), Some(seg), 40));
        });
        let mut arbiter = half.arbiter().clone();
        let mut composed = *half.last_inputs();
        let tick_now = half.tick();
        let arbiter_ns = best_ns(5, 200_000, || {
            black_box(arbiter.check(black_box(tick_now)));
            arbiter.compose(black_box(&mut composed), v.params());
        });
        let mut v2 = v.clone();
        let inputs = *half.last_inputs();
        let step_ns = best_ns(5, 200_000, || v2.step(black_box(&inputs), dt));
        serde_json::json!({
            "tick_ns": tick,
            "model_step_ns": step_ns,
            "driver_command_ns": driver_ns,
            "path_nearest_ns": nearest_ns,
            "steering_wheel_for_ns": inverse_ns,
            "powertrain_inputs_ns": powertrain_ns,
            "wheel_angles_ns": angles_ns,
            "arbiter_check_and_compose_ns": arbiter_ns,
        })
    };
    let cpu = secv_server::serve::rt::cpu_name();
    let out = serde_json::json!({
        "machine": { "cpu": cpu, "cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0) },
        "substeps_per_tick": StepConfig::SECV_1KHZ.substeps,
        "step_isa": vehicle.isa().name(),
        "model_step_1ms_ns": model_ns,
        "model_real_time_factor": 1e6 / model_ns,
        "model_step_1ms_torque_commands_ns": torque_ns,
        "model_step_1ms_ns_by_isa": per_isa,
        "sim_tick_ns": tick_ns,
        "sim_real_time_factor": 1e6 / tick_ns,
        "run_60s_dlc_s": run_s,
        "run_60s_dlc_real_time_factor": 60.0 / run_s,
        "scenario_build_s": build_s,
        "run_600s_straight_s": long_s,
        "run_600s_straight_real_time_factor": long_factor,
        "run_over_step_real_time_factor": long_factor / (1e6 / model_ns.min(round_step_ns)),
        "run_over_step_by_round": rounds,
        "straight_shell_parts_ns": shell,
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
}
