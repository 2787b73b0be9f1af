//! The `secv-server` command line of CONTRACT.md.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use secv_schemas::tape::{TapeEnd, TapeRecord};
use secv_schemas::vehicle::VehicleFile;
use secv_schemas::wire::{EventKind, EventMsg};
use secv_server::record::{Extra, RecordConfig, Recorded, Recorder, World};
use secv_server::replay::ReplayOptions;
use secv_server::serve::rt::RtMode;
use secv_server::serve::{ServeConfig, serve as serve_daemon};
use secv_server::sim::{Sim, StepConfig, params_of};

/// The SECV vehicle-dynamics simulator.
#[derive(Parser, Debug)]
#[command(name = "secv-server", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The daemon: the model at a fixed rate, state and commands over Zenoh.
    Serve(Box<ServeArgs>),
    /// Run a scenario offline, as fast as the CPU allows, with its built-in driver.
    Run {
        /// Scenario file.
        scenario: PathBuf,
        /// Write one CSV row per tick here.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Record the run to a Rerun file (open it with the viewer of rerun-sdk 0.36.3).
        #[arg(long)]
        record: Option<PathBuf>,
        /// Stream the run to a running Rerun viewer (rerun+http://HOST:PORT/proxy).
        #[arg(long)]
        rerun_connect: Option<String>,
        /// Write the run's command tape here (replay it with `secv-server replay`).
        #[arg(long)]
        tape: Option<PathBuf>,
        /// Keep the recording's signals at this rate, Hz (default: every tick); the CSV and
        /// the tape keep every tick.
        #[arg(long)]
        record_hz: Option<f64>,
        /// Write one CSV per sensor the scenario fits into this folder (`<name>.csv`, a row
        /// per measurement at the sensor's rate).
        #[arg(long)]
        sensors: Option<PathBuf>,
        /// A fleet scenario's worker threads (default: one per core).
        #[arg(long)]
        workers: Option<usize>,
    },
    /// Rebuild a run from its command tape and run it again as fast as the CPU allows: the same
    /// states (and CSV bytes) as the run that wrote it, or with --vehicle a what-if.
    Replay {
        /// The tape.
        tape: PathBuf,
        /// Write one CSV row per tick here.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Record the replay to a Rerun file.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Stop once the simulation reaches this tick.
        #[arg(long)]
        until_tick: Option<u64>,
        /// Replay the same commands on this vehicle file instead (a what-if: the states are
        /// not expected to match the tape's run).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Write one CSV per sensor the scenario fits into this folder.
        #[arg(long)]
        sensors: Option<PathBuf>,
    },
    /// Export a run to MCAP (for Foxglove and the ROS 2 tools): a tape, replayed (state,
    /// commands, events, diagnostics), or a CSV (state).
    Export {
        /// A tape or a CSV of secv.
        input: PathBuf,
        /// The MCAP file to write.
        #[arg(long)]
        mcap: PathBuf,
    },
    /// Run scenarios and write a validation report against the seed and a measured log (with
    /// several scenarios: one report each in OUT/<name>/ and their comparison in OUT/report.md).
    Validate {
        /// Scenario files.
        #[arg(required = true)]
        scenario: Vec<PathBuf>,
        /// A measured log to compare with (CSV: t_s, speed, yaw rate, wheel angles).
        #[arg(long)]
        measured: Option<PathBuf>,
        /// Folder for report.md, metrics.json and the plots.
        #[arg(long, default_value = "validation")]
        out: PathBuf,
        /// Add to every report the sensitivity table: each figure's change under ±50 % of the
        /// vehicle's parameters, of friction, and under the driver's.
        #[arg(long)]
        sensitivity: bool,
    },
    /// Audit vehicle parameter files.
    Params {
        #[command(subcommand)]
        command: ParamsCommand,
    },
}

#[derive(clap::Args, Debug)]
struct ServeArgs {
    /// Scenario file (default: dlc-1kmh.toml, built into the program).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// The folder whose scenarios `srv/scenario` may load, by name (default: the folder of
    /// --scenario). Peers name a scenario in it; they never give a path.
    #[arg(long)]
    scenario_root: Option<PathBuf>,
    /// Vehicle id: the `<id>` of `secv/<id>/...`.
    #[arg(long, default_value = "secv")]
    vehicle_id: String,
    /// Tick rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    rate_hz: f64,
    /// Clock: fixed rate against the wall clock, or advance only when told.
    #[arg(long, value_enum, default_value = "realtime")]
    clock: ClockArg,
    /// Real-time scheduling (SCHED_FIFO, mlockall, CPU affinity).
    #[arg(long, value_enum, default_value = "auto")]
    rt: RtMode,
    /// Zenoh endpoint to listen on (one). Beyond loopback it needs a --zenoh-config that
    /// authenticates peers, or --insecure.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    listen: String,
    /// Listen beyond loopback without authentication (a closed lab network): anyone who
    /// reaches the endpoint can command the daemon.
    #[arg(long)]
    insecure: bool,
    /// Zenoh configuration file (JSON5); `--listen` still applies.
    #[arg(long)]
    zenoh_config: Option<PathBuf>,
    /// Record the run to a Rerun file (open it with the viewer of rerun-sdk 0.36.3).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Stream the run to a running Rerun viewer (rerun+http://HOST:PORT/proxy), as well as to
    /// `--record` when both are given.
    #[arg(long)]
    rerun_connect: Option<String>,
    /// Write one CSV row per tick here.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Write the command tape here: the world and every input the tick applied (replay it
    /// with `secv-server replay`).
    #[arg(long)]
    tape: Option<PathBuf>,
    /// Keep the recording's signals at this rate, Hz (default: every tick); events, the CSV
    /// and the tape keep every tick.
    #[arg(long)]
    record_hz: Option<f64>,
    /// Write one CSV per sensor the scenario fits into this folder (`<name>.csv`).
    #[arg(long)]
    sensors: Option<PathBuf>,
    /// Stop after this much simulated time, s.
    #[arg(long)]
    duration_s: Option<f64>,
    /// Command watchdog, ms.
    #[arg(long, default_value_t = 100.0)]
    watchdog_ms: f64,
    /// Spin this many µs before each deadline instead of sleeping (less jitter, more CPU).
    #[arg(long, default_value_t = 0)]
    spin_us: u64,
    /// Lockstep: how long a member may keep the others (or a srv/step) waiting before it
    /// leaves lockstep, ms.
    #[arg(long, default_value_t = 1000.0)]
    lockstep_silence_ms: f64,
    /// A fleet's state rate per vehicle, Hz (default 100; a single vehicle publishes every
    /// tick).
    #[arg(long)]
    state_hz: Option<f64>,
    /// Serve only these vehicles of a fleet scenario (ids, comma-separated): the others are
    /// stepped by other daemons of the same world, whose states this one reads.
    #[arg(long, value_delimiter = ',')]
    own: Vec<String>,
    /// This daemon's name among the world's (default: the first id of --own).
    #[arg(long)]
    host: Option<String>,
    /// Connect to this Zenoh endpoint (a router, another daemon; repeatable), besides those of
    /// --zenoh-config.
    #[arg(long)]
    connect: Vec<String>,
    /// With --own in real time: send this daemon's states to the others at this rate, Hz
    /// (default: every tick).
    #[arg(long)]
    link_hz: Option<f64>,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum ClockArg {
    Realtime,
    Lockstep,
}

#[derive(Subcommand, Debug)]
enum ParamsCommand {
    /// Audit a vehicle file: units, ranges, physical plausibility.
    Check {
        /// Vehicle file.
        file: PathBuf,
    },
}

fn main() -> ExitCode {
    secv_server::serve::log::init();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = match cli.command {
        Some(Command::Run {
            scenario,
            csv,
            record,
            rerun_connect,
            tape,
            record_hz,
            sensors,
            workers,
        }) => run(
            &scenario,
            workers,
            &RecordConfig {
                csv,
                rrd: record,
                rerun_connect,
                no_rrd_footer: false,
                tape,
                record_hz,
                sensors,
            },
        ),
        Some(Command::Replay {
            tape,
            csv,
            record,
            until_tick,
            vehicle,
            sensors,
        }) => replay(&ReplayOptions {
            tape,
            record: RecordConfig {
                csv,
                rrd: record,
                sensors,
                ..RecordConfig::default()
            },
            until_tick,
            vehicle,
        }),
        Some(Command::Export { input, mcap }) => secv_server::export::export_mcap(&input, &mcap)
            .map(|summary| {
                println!("{}", serde_json::to_string(&summary).unwrap_or_default());
                ExitCode::SUCCESS
            }),
        Some(Command::Validate {
            scenario,
            measured,
            out,
            sensitivity,
        }) => validate(&scenario, measured.as_deref(), &out, sensitivity),
        Some(Command::Params {
            command: ParamsCommand::Check { file },
        }) => check(&file),
        Some(Command::Serve(a)) => serve(*a),
        None => serve(ServeArgs {
            scenario: None,
            scenario_root: None,
            vehicle_id: "secv".into(),
            rate_hz: 1000.0,
            clock: ClockArg::Realtime,
            rt: RtMode::Auto,
            listen: "tcp/127.0.0.1:7447".into(),
            insecure: false,
            zenoh_config: None,
            record: Some(PathBuf::from("secv.rrd")),
            rerun_connect: None,
            csv: None,
            tape: Some(PathBuf::from("secv.tape")),
            record_hz: None,
            sensors: None,
            duration_s: None,
            watchdog_ms: 100.0,
            spin_us: 0,
            lockstep_silence_ms: 1000.0,
            state_hz: None,
            own: Vec::new(),
            host: None,
            connect: Vec::new(),
            link_hz: None,
        }),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("secv-server: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// `run` of a fleet scenario: `--csv` names a folder (`<id>.csv` in it).
fn run_fleet(
    scenario: &Path,
    workers: Option<usize>,
    record: &RecordConfig,
) -> anyhow::Result<ExitCode> {
    for (flag, given) in [
        ("--rerun-connect", record.rerun_connect.is_some()),
        ("--tape", record.tape.is_some()),
        ("--sensors", record.sensors.is_some()),
    ] {
        if given {
            anyhow::bail!(
                "{flag}: not recorded for a fleet yet ({} has [[fleet]]); --csv DIR writes DIR/<id>.csv, --record F.rrd the Rerun recording",
                scenario.display()
            );
        }
    }
    let workers = match workers {
        Some(0) => anyhow::bail!("--workers: at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let s = secv_server::fleet_run::run(
        scenario,
        &secv_server::fleet_run::FleetRecord {
            csv_dir: record.csv.clone(),
            rrd: record.rrd.clone(),
            record_hz: record.record_hz,
        },
        workers,
    )?;
    for (t, a, b) in &s.first_collisions {
        println!("collision at {t:.3} s: {a} and {b}");
    }
    println!(
        "{}: {} vehicles on {} workers, {:.3} s simulated in {:.3} s ({:.0}x real time, {:.0}x per vehicle summed; built in {:.3} s), {} collisions, {} cones struck",
        scenario.display(),
        s.vehicles,
        s.workers,
        s.sim_s,
        s.wall_s,
        s.sim_s / s.wall_s.max(1e-9),
        s.vehicles as f64 * s.sim_s / s.wall_s.max(1e-9),
        s.build_s,
        s.collisions,
        s.cones_struck
    );
    Ok(ExitCode::SUCCESS)
}

fn serve(a: ServeArgs) -> anyhow::Result<ExitCode> {
    let cfg = ServeConfig {
        scenario_root: a.scenario_root,
        scenario: a.scenario,
        vehicle_id: a.vehicle_id,
        rate_hz: a.rate_hz,
        clock: match a.clock {
            ClockArg::Realtime => secv_schemas::wire::ClockMode::Realtime,
            ClockArg::Lockstep => secv_schemas::wire::ClockMode::Lockstep,
        },
        rt: a.rt,
        listen: a.listen,
        zenoh_config: a.zenoh_config,
        record: RecordConfig {
            csv: a.csv,
            rrd: a.record,
            rerun_connect: a.rerun_connect,
            no_rrd_footer: true,
            tape: a.tape,
            record_hz: a.record_hz,
            sensors: a.sensors,
        },
        duration_s: a.duration_s,
        watchdog_ms: a.watchdog_ms,
        spin_us: a.spin_us,
        lockstep_silence_ms: a.lockstep_silence_ms,
        insecure: a.insecure,
        state_hz: a.state_hz,
        own: a.own,
        host: a.host,
        connect: a.connect,
        link_hz: a.link_hz,
    };
    let fleet = match &cfg.scenario {
        Some(p) => !secv_schemas::scenario::ScenarioFile::load(p)?
            .fleet
            .is_empty(),
        None => false,
    };
    if fleet {
        let s = secv_server::serve::serve_fleet(&cfg)?;
        tracing::info!(
            ticks = s.ticks,
            vehicles = s.vehicles,
            lateness_p50_us = s.lateness.p50_ns as f64 / 1e3,
            lateness_p99_us = s.lateness.p99_ns as f64 / 1e3,
            overruns = s.overruns,
            states_published = s.states_published,
            vehicle_states_put = s.vehicle_states_put,
            states_dropped = s.states_dropped,
            collisions = s.collisions,
            rejected = s.rejected,
            tape_dropped = s.tape_dropped,
            record_dropped = s.record_dropped,
            remote_rejected = s.remote_rejected,
            remote_age_p99_us = s.remote_age.p99_ns as f64 / 1e3,
            remote_age_ticks_p99 = s.remote_age_ticks.p99_ns / 1_000_000,
            "fleet stopped"
        );
        return Ok(ExitCode::SUCCESS);
    }
    if cfg.state_hz.is_some() {
        anyhow::bail!("--state-hz: a single vehicle publishes every tick; it sets a fleet's rate");
    }
    if !cfg.own.is_empty() || cfg.host.is_some() {
        anyhow::bail!("--own, --host: a single vehicle's scenario is not split over daemons");
    }
    let _ = serve_daemon(&cfg)?;
    Ok(ExitCode::SUCCESS)
}

fn run(scenario: &Path, workers: Option<usize>, record: &RecordConfig) -> anyhow::Result<ExitCode> {
    let source = secv_server::record::tape::world_of(scenario)?;
    let (parsed, _, _) = secv_server::sim::world::parse_world(&source)?;
    if !parsed.fleet.is_empty() {
        return run_fleet(scenario, workers, record);
    }
    if workers.is_some() {
        anyhow::bail!("--workers: {} has no [[fleet]]", scenario.display());
    }
    let mut sim = Sim::from_world(&source, StepConfig::SECV_1KHZ)?;
    let mut out = if record.any() {
        let world = World::of(&sim, &scenario.display().to_string());
        let header = secv_server::record::tape::header(
            "run",
            source,
            StepConfig::SECV_1KHZ,
            secv_server::sim::DEFAULT_WATCHDOG_S,
        );
        Some(Recorder::create(
            record,
            &world,
            &format!("secv run {}", scenario.display()),
            Some(&header),
        )?)
    } else {
        None
    };
    let every = StepConfig::SECV_1KHZ.rate_hz.round() as u64;
    let started = std::time::Instant::now();
    let ticks = sim.duration_ticks();
    let mut distance_m = 0.0;
    let event = |tick: u64, kind: EventKind| {
        Extra::Event(EventMsg {
            schema: secv_schemas::SCHEMA_VERSION,
            tick,
            kind,
        })
    };
    if let Some(r) = out.as_mut() {
        r.extra(&event(
            0,
            EventKind::ScenarioStart {
                scenario: scenario.display().to_string(),
            },
        ))?;
    }
    for _ in 0..ticks {
        let ev = sim.step();
        distance_m += sim.vehicle().speed_mps() * sim.config().dt_s();
        if let Some(r) = out.as_mut() {
            let tick = sim.tick();
            for cone in ev.cones_hit.iter().flatten() {
                r.extra(&event(tick, EventKind::ConeHit { cone: *cone }))?;
            }
            if ev.scenario_end {
                r.extra(&event(tick, EventKind::ScenarioEnd))?;
            }
            r.push(&Recorded {
                state: sim.state_msg(),
                late_ns: 0,
                overruns: 0,
                sensors: sim.published(),
            })?;
            if tick.is_multiple_of(every) {
                r.tape(&TapeRecord::Progress { tick })?;
            }
        }
    }
    if let Some(r) = out.as_mut() {
        r.tape(&TapeRecord::Progress { tick: sim.tick() })?;
    }
    if let Some(r) = out {
        r.finish()?;
    }
    let wall = started.elapsed().as_secs_f64();
    let health = sim.vehicle().health();
    println!(
        "{}: {:.3} s simulated in {:.3} s ({:.0}x real time), {:.2} m driven, mean speed {:.3} km/h, non-finite inputs {}, undone steps {}",
        scenario.display(),
        sim.time_s(),
        wall,
        sim.time_s() / wall.max(1e-9),
        distance_m,
        distance_m / sim.time_s().max(1e-9) * 3.6,
        health.nonfinite_inputs,
        health.nonfinite_steps
    );
    Ok(ExitCode::SUCCESS)
}

fn replay(o: &ReplayOptions) -> anyhow::Result<ExitCode> {
    let started = std::time::Instant::now();
    let r = secv_server::replay::replay(o)?;
    if let TapeEnd::Truncated { at } = r.end {
        eprintln!(
            "secv-server replay: {}: the tape ends inside a record at byte {at} (its writer was killed); replayed up to its last whole record",
            o.tape.display()
        );
    } else if !r.ended_cleanly && o.until_tick.is_none() {
        eprintln!(
            "secv-server replay: {}: the tape has no end mark (its writer was killed); replayed what it holds",
            o.tape.display()
        );
    }
    println!(
        "{}: {} records, {} commands, {} world(s), {} ticks in {:.3} s, ended at tick {}; watchdog changes {} on the tape, {} in the replay{}{}",
        o.tape.display(),
        r.records,
        r.commands,
        r.worlds,
        r.ticks,
        started.elapsed().as_secs_f64(),
        r.last_tick,
        r.watchdog_changes.0,
        r.watchdog_changes.1,
        if r.refused > 0 {
            format!("; {} commands refused (the replay diverged)", r.refused)
        } else {
            String::new()
        },
        if r.what_if {
            "; a what-if on another vehicle: the states are not the tape's run"
        } else {
            ""
        }
    );
    Ok(ExitCode::SUCCESS)
}

fn validate(
    scenarios: &[PathBuf],
    measured: Option<&Path>,
    out: &Path,
    sensitivity: bool,
) -> anyhow::Result<ExitCode> {
    let several = scenarios.len() > 1;
    let mut all = Vec::new();
    for scenario in scenarios {
        let s = secv_schemas::scenario::ScenarioFile::load(scenario)?;
        let dir = if several {
            out.join(scenario.file_stem().unwrap_or_default())
        } else {
            out.to_path_buf()
        };
        if !s.fleet.is_empty() {
            // A fleet's report is its convoy's: the platoon controller on every follower.
            let world = secv_server::sim::fleet::fleet_world_of(scenario)?;
            let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
            let f = secv_server::platoon::write(&world, &dir, workers)?;
            println!(
                "{}: {} vehicles, {} collisions, string stable: {}, peak spacing errors {:.1} mm (first follower) .. {:.1} mm (last); report in {}",
                scenario.display(),
                f.vehicles,
                f.collisions,
                f.string_stable,
                f.followers
                    .first()
                    .map_or(0.0, |x| 1e3 * x.peak_spacing_error_m),
                f.followers
                    .last()
                    .map_or(0.0, |x| 1e3 * x.peak_spacing_error_m),
                dir.join("report.md").display()
            );
            continue;
        }
        let vehicle = s.load_vehicle()?;
        let params = params_of(&vehicle)?;
        let log = match measured {
            Some(p) => Some((p, secv_schemas::measured::MeasuredLog::load(p)?)),
            None => None,
        };
        let m = secv_server::validate::validate(
            &s,
            params,
            log,
            &dir,
            sensitivity.then_some(&vehicle),
        )?;
        println!(
            "{}: mean speed {:.3} km/h, peak yaw rate {:.3} deg/s, peak wheel angle 1l {:.3} deg, cones struck {}; report in {}",
            scenario.display(),
            m.run.mean_speed_kmh,
            m.run.peak_yaw_rate_deg_s,
            m.run.peak_wheel_angle_1l_deg,
            m.run.cones_struck,
            dir.join("report.md").display()
        );
        all.push(m);
    }
    if several {
        let file = out.join("report.md");
        std::fs::write(&file, secv_server::validate::comparison(&all))
            .map_err(|e| anyhow::anyhow!("{}: cannot write: {e}", file.display()))?;
        println!(
            "comparison of {} scenarios in {}",
            all.len(),
            file.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn check(file: &Path) -> anyhow::Result<ExitCode> {
    let v = VehicleFile::load(file)?;
    let p = params_of(&v)?;
    let audit = secv_server::check::audit(&v, &p);
    print!("{}", audit.report);
    // Like a linter: 0 when nothing is flagged, 1 when the file loads but holds implausible
    // values, 2 (from the error path) when it cannot describe a vehicle.
    Ok(if audit.flags.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}
