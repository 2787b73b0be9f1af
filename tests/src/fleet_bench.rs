//! `secv-bench fleet`, offline: fleets of N SECVs driving the 2 km/h double lane change, each
//! from its own start on a grid, stepped on 1 and on 2 workers; beside them, in the same
//! sitting, one SECV's tick (the same scenario's `Sim::step`) and its model step alone.

use std::time::Instant;

use secv_server::sim::fleet::{Fleet, FleetWorld};
use secv_server::sim::world::world_of_text;
use secv_server::sim::{Sim, StepConfig};

/// The scenario every vehicle drives.
const SCENARIO: &str = "dlc-2kmh.toml";

/// Vehicle-ticks each measurement takes, about (a few seconds of work).
const WORK: u64 = 5_000_000;

/// The scenario text with a fleet of `n` on a grid: columns 4 m apart across (the course
/// shifts each 1.8 m to the left and back, all together), rows 40 m apart along (the course
/// is 20.16 m and its run-up).
pub fn fleet_text(n: usize) -> anyhow::Result<String> {
    let base = std::fs::read_to_string(crate::scenarios_dir().join(SCENARIO))?;
    let mut text = base;
    let across = (n as f64).sqrt().ceil() as usize;
    for i in 0..n {
        let (row, col) = (i / across, i % across);
        text.push_str(&format!(
            "\n[[fleet]]\nid = \"car{i}\"\nstart = [{:.1}, {:.1}, 0.0]\n",
            40.0 * row as f64,
            4.0 * col as f64
        ));
    }
    Ok(text)
}

/// The world of a fleet of `n`.
pub fn fleet_world(n: usize) -> anyhow::Result<FleetWorld> {
    Ok(FleetWorld {
        world: world_of_text(&crate::scenarios_dir().join(SCENARIO), fleet_text(n)?)?,
        vehicles: Vec::new(),
    })
}

fn ticks_for(n: usize) -> u64 {
    (WORK / n as u64).clamp(200, 5_000)
}

/// One SECV's tick and its model step, ns each.
pub fn single() -> anyhow::Result<serde_json::Value> {
    let world = secv_server::sim::world::world_of(&crate::scenarios_dir().join(SCENARIO))?;
    let mut sim = Sim::from_world(&world, StepConfig::SECV_1KHZ)?;
    let ticks = 5_000u64;
    let t = Instant::now();
    for _ in 0..ticks {
        sim.step();
    }
    let tick_ns = t.elapsed().as_nanos() as f64 / ticks as f64;
    let mut vehicle = sim.vehicle().clone();
    let inputs = *sim.last_inputs();
    let dt = StepConfig::SECV_1KHZ.dt_s();
    let t = Instant::now();
    for _ in 0..ticks {
        vehicle.step(&inputs, dt);
    }
    let step_ns = t.elapsed().as_nanos() as f64 / ticks as f64;
    Ok(serde_json::json!({
        "ticks": ticks, "sim_tick_ns": tick_ns, "model_step_ns": step_ns,
        "isa": vehicle.isa().name(),
    }))
}

/// A fleet of `n` on `workers`: its build and its stepping.
pub fn fleet(n: usize, workers: usize) -> anyhow::Result<serde_json::Value> {
    let world = fleet_world(n)?;
    let t = Instant::now();
    let mut fleet = Fleet::from_world(&world, StepConfig::SECV_1KHZ, workers)?;
    let build_s = t.elapsed().as_secs_f64();
    let ticks = ticks_for(n);
    let t = Instant::now();
    for _ in 0..ticks {
        fleet.step();
    }
    let wall = t.elapsed().as_secs_f64();
    let vehicle_ticks = (n as u64 * ticks) as f64;
    let sim_s = ticks as f64 * StepConfig::SECV_1KHZ.dt_s();
    Ok(serde_json::json!({
        "vehicles": n,
        "workers": fleet.workers(),
        "ticks": ticks,
        "build_s": build_s,
        "step_wall_s": wall,
        "ns_per_vehicle_tick_per_core": wall * 1e9 * workers as f64 / vehicle_ticks,
        "ns_per_vehicle_tick_wall": wall * 1e9 / vehicle_ticks,
        "aggregate_realtime_factor": n as f64 * sim_s / wall,
        "aggregate_realtime_factor_with_build": n as f64 * sim_s / (wall + build_s),
        "collisions": fleet.collisions_total(),
    }))
}

/// Two fleets of `n` on 2 workers each, stepped at once (four busy threads where the bench
/// machine has two cores: what two simulations side by side do, two tests or two
/// reinforcement-learning environments), from two threads of one process and in two
/// processes (`exe fleet --vehicles n --workers 2 --rounds 1`, this bench's own figure),
/// against one fleet alone in the same sitting: ns per vehicle-tick of each, wall.
pub fn contended(n: usize, exe: &std::path::Path) -> anyhow::Result<serde_json::Value> {
    let world = fleet_world(n)?;
    let ticks = ticks_for(n);
    let time = |mut fleet: Fleet| {
        let t = Instant::now();
        for _ in 0..ticks {
            fleet.step();
        }
        t.elapsed().as_secs_f64() * 1e9 / (n as u64 * ticks) as f64
    };
    let alone = time(Fleet::from_world(&world, StepConfig::SECV_1KHZ, 2)?);
    let (a, b) = (
        Fleet::from_world(&world, StepConfig::SECV_1KHZ, 2)?,
        Fleet::from_world(&world, StepConfig::SECV_1KHZ, 2)?,
    );
    let (ta, tb) = std::thread::scope(|s| {
        let ha = s.spawn(|| time(a));
        let hb = s.spawn(|| time(b));
        (ha.join(), hb.join())
    });
    let (ta, tb) = match (ta, tb) {
        (Ok(ta), Ok(tb)) => (ta, tb),
        _ => anyhow::bail!("a contended fleet's thread panicked"),
    };
    let spawn = || {
        std::process::Command::new(exe)
            .args([
                "fleet",
                "--vehicles",
                &n.to_string(),
                "--workers",
                "2",
                "--rounds",
                "1",
            ])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
    };
    let (pa, pb) = (spawn()?, spawn()?);
    let mut processes = Vec::new();
    for child in [pa, pb] {
        let out = child.wait_with_output()?;
        anyhow::ensure!(
            out.status.success(),
            "a contending process failed: {}",
            out.status
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout)?;
        let ns = v["offline"]["fleets"][0]["samples"][0]["ns_per_vehicle_tick_wall"].as_f64();
        processes
            .push(ns.ok_or_else(|| anyhow::anyhow!("no figure in a contending process's output"))?);
    }
    Ok(serde_json::json!({
        "vehicles": n,
        "workers": 2,
        "ticks": ticks,
        "alone_ns_per_vehicle_tick_wall": alone,
        "processes_ns_per_vehicle_tick_wall": processes,
        "processes_over_twice_alone": processes[0].max(processes[1]) / (2.0 * alone),
        "side_by_side_ns_per_vehicle_tick_wall": [ta, tb],
        // Two fleets sharing the cores fairly each take twice the lone fleet's time.
        "side_by_side_over_twice_alone": (ta.max(tb)) / (2.0 * alone),
    }))
}

/// The offline figures for each N, on each of `workers` (1 and 2, as the bench runs it), with the
/// single vehicle's beside them:
/// `rounds` rounds, each measuring every configuration once in turn (a machine whose speed
/// drifts drifts for all of them alike), and each figure's median over the rounds.
pub fn offline(
    sizes: &[usize],
    workers: &[usize],
    rounds: usize,
) -> anyhow::Result<serde_json::Value> {
    let rounds = rounds.max(1);
    let mut singles = Vec::new();
    let mut rows: Vec<Vec<serde_json::Value>> = vec![Vec::new(); workers.len() * sizes.len()];
    // A round first that is not counted: the first measurements of a run were up to twice
    // as slow as the rest on the 2-core VM (clocks, page faults, caches).
    single()?;
    for &n in sizes {
        fleet(n, workers.iter().copied().max().unwrap_or(1))?;
    }
    for _ in 0..rounds {
        singles.push(single()?);
        for (k, &n) in sizes.iter().enumerate() {
            for (w, &on) in workers.iter().enumerate() {
                rows[workers.len() * k + w].push(fleet(n, on)?);
            }
        }
    }
    let median = |samples: &[serde_json::Value], key: &str| -> f64 {
        let mut v: Vec<f64> = samples.iter().filter_map(|s| s[key].as_f64()).collect();
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let sim_tick_ns = median(&singles, "sim_tick_ns");
    let model_step_ns = median(&singles, "model_step_ns");
    let fleets: Vec<serde_json::Value> = rows
        .iter()
        .map(|samples| {
            let per_core = median(samples, "ns_per_vehicle_tick_per_core");
            serde_json::json!({
                "vehicles": samples[0]["vehicles"],
                "workers": samples[0]["workers"],
                "ticks": samples[0]["ticks"],
                "ns_per_vehicle_tick_per_core": per_core,
                "ns_per_vehicle_tick_wall": median(samples, "ns_per_vehicle_tick_wall"),
                "aggregate_realtime_factor": median(samples, "aggregate_realtime_factor"),
                "aggregate_realtime_factor_with_build": median(samples, "aggregate_realtime_factor_with_build"),
                "build_s": median(samples, "build_s"),
                "per_vehicle_tick_over_single_tick": per_core / sim_tick_ns,
                "per_vehicle_tick_over_model_step": per_core / model_step_ns,
                "samples": samples,
            })
        })
        .collect();
    Ok(serde_json::json!({
        "scenario": SCENARIO,
        "rounds": rounds,
        "single": {
            "sim_tick_ns": sim_tick_ns,
            "model_step_ns": model_step_ns,
            "samples": singles,
        },
        "fleets": fleets,
    }))
}

/// A fleet of `n` stepped in real time at 1 kHz for `seconds` on 2 workers, on the daemon's
/// absolute-deadline schedule (this thread under SCHED_FIFO when granted), every vehicle's
/// state message built at 100 Hz as a publisher would take it: the tick's lateness and
/// overruns, and the CPU time per vehicle-tick. No network: what stepping and reading out a
/// fleet leave of the period.
pub fn realtime(n: usize, seconds: u64) -> anyhow::Result<serde_json::Value> {
    use secv_server::serve::clock::{Histogram, Schedule, now_ns};
    const PERIOD_NS: u64 = 1_000_000;
    let world = fleet_world(n)?;
    let mut fleet = Fleet::from_world(&world, StepConfig::SECV_1KHZ, 2)?;
    // As the daemon sets them (serve/fleet.rs): a worker parks between ticks.
    fleet.set_worker_spin_ns(0);
    let rt = secv_server::serve::rt::make_realtime().is_ok()
        && fleet
            .make_workers_realtime(secv_server::serve::rt::FIFO_PRIORITY)
            .is_ok();
    let lateness = Histogram::new(PERIOD_NS);
    let busy = Histogram::new(PERIOD_NS);
    let mut schedule = Schedule::new(PERIOD_NS);
    let (mut overruns, mut skipped, mut states) = (0u64, 0u64, 0u64);
    let ticks = seconds * 1000;
    let cpu0 = cpu_ns();
    for tick in 0..ticks {
        let start = schedule.wait(0);
        lateness.record(start.late_ns);
        overruns += u64::from(start.overrun);
        skipped += start.skipped;
        let t0 = now_ns();
        fleet.step();
        if tick.is_multiple_of(10) {
            for s in fleet.sims() {
                std::hint::black_box(s.state_msg());
                states += 1;
            }
        }
        busy.record(now_ns() - t0);
    }
    let cpu = cpu_ns() - cpu0;
    let l = lateness.percentiles();
    let b = busy.percentiles();
    Ok(serde_json::json!({
        "vehicles": n, "seconds": seconds, "sched_fifo": rt,
        "lateness_p50_ns": l.p50_ns, "lateness_p99_ns": l.p99_ns, "lateness_max_ns": l.max_ns,
        "overruns": overruns, "skipped": skipped,
        "tick_work_p50_ns": b.p50_ns, "tick_work_p99_ns": b.p99_ns, "tick_work_max_ns": b.max_ns,
        "states_built": states,
        "cpu_ns_per_vehicle_tick": cpu as f64 / (n as f64 * ticks as f64),
        "holds_1khz": l.p99_ns < PERIOD_NS,
    }))
}

/// The process's CPU time, ns (both workers').
fn cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The fleet daemon in real time: `secv-server serve` of a fleet of `n` (in this process, on
/// `port`), every vehicle's state at `state_hz`, and a subscriber in another process (`me
/// fleet-sub`) counting what it receives per vehicle for `seconds`, on `secv/fleet/states` or
/// on every vehicle's own key (`listen`).
pub fn served(
    n: usize,
    seconds: u64,
    state_hz: f64,
    port: u16,
    listen: Listen,
    me: &std::path::Path,
) -> anyhow::Result<serde_json::Value> {
    use secv_server::serve::{ServeConfig, Stopper};
    let dir = std::env::temp_dir().join(format!("secv-bench-fleet-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let file = dir.join(format!("fleet-{n}.toml"));
    let vehicle = crate::scenarios_dir().join("vehicles/secv-corrected.toml");
    let text = fleet_text(n)?.replace(
        "vehicle = \"vehicles/secv-corrected.toml\"",
        &format!("vehicle = \"{}\"", vehicle.display()),
    );
    std::fs::write(&file, text)?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut cfg = ServeConfig::defaults(file.clone());
    cfg.listen = endpoint.clone();
    cfg.state_hz = Some(state_hz);
    // The subscriber's warm-up (connecting, declaring) and the span it counts.
    cfg.duration_s = Some(seconds as f64 + 4.0);
    let stopper = Stopper::polled();
    let stop = stopper.clone();
    let cpu0 = cpu_ns();
    let daemon = std::thread::spawn(move || secv_server::serve::fleet::serve_fleet(&cfg, &stop));
    let out = std::process::Command::new(me)
        .args([
            "fleet-sub",
            "--endpoint",
            &endpoint,
            "--seconds",
            &seconds.to_string(),
            "--listen",
            listen.name(),
        ])
        .output()?;
    stopper.stop("the bench is done");
    let summary = daemon
        .join()
        .map_err(|_| anyhow::anyhow!("the fleet daemon panicked"))??;
    // The daemon's whole process: the tick, its workers, the publisher and Zenoh's threads.
    let cpu = cpu_ns() - cpu0;
    let _ = std::fs::remove_dir_all(&dir);
    anyhow::ensure!(
        out.status.success(),
        "fleet-sub: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sub: serde_json::Value = serde_json::from_slice(&out.stdout)?;
    let expected = n as f64 * seconds as f64 * state_hz;
    let received = sub["states"].as_f64().unwrap_or(0.0);
    Ok(serde_json::json!({
        "vehicles": n, "seconds": seconds, "state_hz": state_hz,
        "lateness_p50_ns": summary.lateness.p50_ns, "lateness_p99_ns": summary.lateness.p99_ns,
        "lateness_max_ns": summary.lateness.max_ns, "overruns": summary.overruns,
        "ticks": summary.ticks,
        "daemon_cpu_ns_per_vehicle_tick": cpu as f64 / (n as f64 * summary.ticks.max(1) as f64),
        "states_published": summary.states_published, "states_dropped": summary.states_dropped,
        "subscriber": sub,
        "received_share": received / expected,
        "holds": summary.lateness.p99_ns < 1_000_000 && received >= 0.999 * expected,
    }))
}

/// What the bench's subscriber listens to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Listen {
    /// `secv/fleet/states`: every vehicle's state in one message per period.
    FleetKey,
    /// `secv/*/state`: each vehicle's own messages.
    EachVehicle,
}

impl Listen {
    /// As the command line names it.
    pub fn name(self) -> &'static str {
        match self {
            Listen::FleetKey => "fleet",
            Listen::EachVehicle => "each",
        }
    }

    /// From the command line's name.
    pub fn of(name: &str) -> anyhow::Result<Listen> {
        match name {
            "fleet" => Ok(Listen::FleetKey),
            "each" => Ok(Listen::EachVehicle),
            other => {
                anyhow::bail!("--listen {other}: fleet (secv/fleet/states) or each (secv/*/state)")
            }
        }
    }
}

/// `secv-bench fleet-sub`: subscribes to the states of every vehicle on `endpoint` (`listen`
/// says how), waits for the first, then counts for `seconds`: the states, the vehicles heard,
/// the fewest and most of one, and on the fleet key the batches that failed to decode.
pub fn subscriber(
    endpoint: &str,
    seconds: u64,
    listen: Listen,
) -> anyhow::Result<serde_json::Value> {
    use std::collections::HashMap;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    use std::sync::{Arc, Mutex};
    use zenoh::Wait;
    let c = crate::client("bench-sub", endpoint, false);
    let session = zenoh::open(c.zenoh()?)
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let counts: Arc<Mutex<HashMap<String, u64>>> = Arc::default();
    let undecoded = Arc::new(AtomicU64::new(0));
    let counting = Arc::new(AtomicBool::new(false));
    let heard = Arc::new(AtomicBool::new(false));
    let (c2, on, bad, first) = (
        counts.clone(),
        counting.clone(),
        undecoded.clone(),
        heard.clone(),
    );
    let key = match listen {
        Listen::FleetKey => secv_schemas::keys::VehicleId::fleet_states(),
        Listen::EachVehicle => "secv/*/state".to_string(),
    };
    let _sub = session
        .declare_subscriber(key)
        .callback(move |s| {
            first.store(true, Ordering::Relaxed);
            if !on.load(Ordering::Relaxed) {
                return;
            }
            let mut counts = c2.lock().unwrap_or_else(|p| p.into_inner());
            match listen {
                Listen::FleetKey => {
                    match secv_schemas::wire::decode::<secv_schemas::wire::FleetStatesMsg>(
                        &s.payload().to_bytes(),
                    ) {
                        Ok(m) if m.ids.len() == m.states.len() => {
                            for id in &m.ids {
                                if let Some(n) = counts.get_mut(id.as_str()) {
                                    *n += 1;
                                } else {
                                    counts.insert(id.clone(), 1);
                                }
                            }
                        }
                        _ => {
                            bad.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
                Listen::EachVehicle => {
                    let id = s.key_expr().as_str().split('/').nth(1).unwrap_or("");
                    if let Some(n) = counts.get_mut(id) {
                        *n += 1;
                    } else {
                        counts.insert(id.to_string(), 1);
                    }
                }
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    // The first state heard (a daemon of a thousand vehicles takes seconds to declare them),
    // a second more, then count.
    let give_up = std::time::Instant::now() + std::time::Duration::from_secs(120);
    while !heard.load(Ordering::Relaxed) {
        anyhow::ensure!(
            std::time::Instant::now() < give_up,
            "no state heard in 120 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    std::thread::sleep(std::time::Duration::from_secs(1));
    counting.store(true, Ordering::Relaxed);
    std::thread::sleep(std::time::Duration::from_secs(seconds));
    counting.store(false, Ordering::Relaxed);
    let c = counts.lock().unwrap_or_else(|p| p.into_inner()).clone();
    let total: u64 = c.values().sum();
    Ok(serde_json::json!({
        "listen": key_name(listen), "states": total, "vehicles_heard": c.len(),
        "fewest": c.values().min().copied().unwrap_or(0),
        "most": c.values().max().copied().unwrap_or(0),
        "undecoded": undecoded.load(Ordering::Relaxed),
    }))
}

fn key_name(listen: Listen) -> String {
    match listen {
        Listen::FleetKey => secv_schemas::keys::VehicleId::fleet_states(),
        Listen::EachVehicle => "secv/*/state".to_string(),
    }
}
