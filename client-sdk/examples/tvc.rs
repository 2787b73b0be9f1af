//! Torque vectoring: a PID on the yaw-rate error gives a yaw moment, spread as left/right current differences over the four axles.
//!
//! `cargo run -p secv-client --example tvc -- [--vehicle secv] [--connect tcp/127.0.0.1:7447] [--lockstep]`

mod common;

fn main() -> std::process::ExitCode {
    common::run_controller("tvc")
}
