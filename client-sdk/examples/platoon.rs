//! A platoon over Zenoh: the followers of a served convoy, each under the CACC follower of
//! `secv_client::platoon` (controller `platoon-<id>`), from their own, their predecessor's and
//! the leader's states.
//!
//! `secv-server serve --scenario scenarios/convoy-4-dlc-2kmh.toml` then
//! `cargo run -p secv-client --example platoon -- [--connect tcp/127.0.0.1:7447] [--leader lead] [--followers f1,f2,f3]`

use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use secv_client::platoon::{PlatoonGains, PlatoonRun, run_platoon};

#[derive(Parser, Debug)]
struct Args {
    /// Zenoh endpoint of the daemon.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    connect: String,
    /// Zenoh configuration file (JSON5).
    #[arg(long)]
    zenoh_config: Option<std::path::PathBuf>,
    /// The leader's id.
    #[arg(long, default_value = "lead")]
    leader: String,
    /// The followers' ids, front to back.
    #[arg(long, default_value = "f1,f2,f3", value_delimiter = ',')]
    followers: Vec<String>,
    /// Stop once the leader reaches this tick.
    #[arg(long)]
    until_tick: Option<u64>,
}

fn main() -> ExitCode {
    let a = Args::parse();
    let run = PlatoonRun {
        connect: a.connect,
        zenoh_config: a.zenoh_config,
        leader: a.leader,
        followers: a.followers.clone(),
        gains: PlatoonGains::default(),
        until_tick: a.until_tick,
        timeout: Duration::from_secs(10),
    };
    match run_platoon(&run) {
        Ok(r) => {
            println!(
                "{} commands, up to the leader's tick {}",
                r.commands, r.last_tick
            );
            for (k, id) in a.followers.iter().enumerate() {
                println!(
                    "{id}: peak spacing error {:.1} mm, least gap {:.0} mm, drove {:.2} m",
                    1e3 * r.peak_spacing_error_m[k],
                    1e3 * r.min_distance_m[k],
                    r.driven_m[k]
                );
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("platoon: {e}");
            ExitCode::from(2)
        }
    }
}
