//! Active rear steer by LQR: axles 3-4 steer against side slip and yaw-rate error.
//!
//! `cargo run -p secv-client --example ars-lqr -- [--vehicle secv] [--connect tcp/127.0.0.1:7447] [--lockstep]`

mod common;

fn main() -> std::process::ExitCode {
    common::run_controller("ars-lqr")
}
