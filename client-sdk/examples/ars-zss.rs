//! Zero-side-slip feed-forward rear steer on axles 3-4, limited by what the road can carry.
//!
//! `cargo run -p secv-client --example ars-zss -- [--vehicle secv] [--connect tcp/127.0.0.1:7447] [--lockstep]`

mod common;

fn main() -> std::process::ExitCode {
    common::run_controller("ars-zss")
}
