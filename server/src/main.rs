//! The `secv-server` command line of CONTRACT.md.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use secv_schemas::vehicle::VehicleFile;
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
    /// Run a scenario offline, as fast as the CPU allows, with its built-in driver.
    Run {
        /// Scenario file.
        scenario: PathBuf,
        /// Write one CSV row per tick here.
        #[arg(long)]
        csv: Option<PathBuf>,
    },
    /// Audit vehicle parameter files.
    Params {
        #[command(subcommand)]
        command: ParamsCommand,
    },
}

#[derive(Subcommand, Debug)]
enum ParamsCommand {
    /// Audit a vehicle file: units, ranges, physical plausibility.
    Check {
        /// Vehicle file.
        file: PathBuf,
    },
}

/// The scenario the program runs when given no arguments.
const DEFAULT_SCENARIO: &str = "scenarios/dlc-1kmh.toml";

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = match cli.command {
        Some(Command::Run { scenario, csv }) => run(&scenario, csv.as_deref()),
        Some(Command::Params {
            command: ParamsCommand::Check { file },
        }) => check(&file),
        None => run(Path::new(DEFAULT_SCENARIO), Some(Path::new("secv.csv"))),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("secv-server: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(scenario: &Path, csv: Option<&Path>) -> anyhow::Result<ExitCode> {
    let mut sim = Sim::load(scenario, StepConfig::SECV_1KHZ)?;
    let mut out = match csv {
        Some(p) => {
            let f = std::fs::File::create(p)
                .with_context(|| format!("{}: cannot create", p.display()))?;
            let mut w = std::io::BufWriter::new(f);
            writeln!(w, "{}", secv_server::csv::header())?;
            Some(w)
        }
        None => None,
    };
    let started = std::time::Instant::now();
    let ticks = sim.duration_ticks();
    let mut distance_m = 0.0;
    for _ in 0..ticks {
        sim.step();
        distance_m += sim.vehicle().speed_mps() * sim.config().dt_s();
        if let Some(w) = out.as_mut() {
            secv_server::csv::write_row(w, &sim)?;
        }
    }
    if let Some(mut w) = out {
        w.flush()?;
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
