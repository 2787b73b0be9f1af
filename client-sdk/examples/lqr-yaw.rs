//! LQR yaw control: feedback on side slip and yaw rate through a direct yaw moment, gains from the Riccati equation scheduled with speed.
//!
//! `cargo run -p secv-client --example lqr-yaw -- [--vehicle secv] [--connect tcp/127.0.0.1:7447] [--lockstep]`

mod common;

fn main() -> std::process::ExitCode {
    common::run_controller("lqr-yaw")
}
