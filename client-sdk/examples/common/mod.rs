//! What every example shares: the connection flags of CONTRACT.md and the loop that runs a
//! shipped controller until interrupted, waiting out daemon restarts.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use secv_client::control;
use secv_client::{Config, Vehicle};

/// Connection flags of every example.
#[derive(Parser, Debug)]
pub struct CommonArgs {
    /// Vehicle id (the `<id>` of `secv/<id>/...`).
    #[arg(long, default_value = "secv")]
    pub vehicle: String,
    /// Zenoh endpoint of the daemon.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    pub connect: String,
    /// Zenoh configuration file (JSON5).
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Take part in lockstep (the daemon waits for this controller).
    #[arg(long)]
    pub lockstep: bool,
}

impl CommonArgs {
    /// The SDK configuration for a controller named `name`.
    pub fn config(&self, name: &str) -> Config {
        let mut c = Config::new(name);
        c.connect = self.connect.clone();
        c.zenoh_config = self.zenoh_config.clone();
        c.lockstep = self.lockstep;
        c.period_ticks = control::CONTROL_PERIOD_TICKS;
        c
    }
}

/// Runs the shipped controller `name` until interrupted.
pub fn run_controller(name: &str) -> ExitCode {
    let args = CommonArgs::parse();
    match try_run(name, &args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e}");
            ExitCode::from(2)
        }
    }
}

fn try_run(name: &str, args: &CommonArgs) -> Result<(), secv_client::Error> {
    let v = Vehicle::connect(&args.config(name), &args.vehicle)?;
    eprintln!("{name}: waiting for the daemon on {} ...", args.connect);
    v.wait_for_server(Duration::from_secs(3600))?;
    let summary = v.params()?.summary;
    let mut ctl = control::by_name(name, &summary)
        .ok_or(secv_client::Error::Refused(format!("no controller {name}")))?;
    eprintln!(
        "{name}: running at {} Hz{}",
        summary.rate_hz / f64::from(control::CONTROL_PERIOD_TICKS),
        if args.lockstep { " in lockstep" } else { "" }
    );
    loop {
        // `run` returns when states stop coming (the daemon stopped or restarted); Zenoh
        // reconnects by itself, so wait for the daemon and carry on.
        let n = control::run(&v, ctl.as_mut(), Duration::from_secs(2), |_| false)?;
        eprintln!("{name}: no state for 2 s after {n} answers; waiting for the daemon");
        v.wait_for_server(Duration::from_secs(3600))?;
    }
}
