//! The attack and soak harness at full size (see `secv_tests::attack`): prints JSON.
//!
//! `cargo run --release -p secv-tests --bin secv-attack -- [--inputs N] [--messages N]
//!  [--churn N] [--hours H] [--churn-every-s S] [--seed N]`
//! (defaults: a million decoder inputs, 100 000 wire messages, 10 000 token joins and leaves,
//! 10 simulated hours with a controller joining every simulated minute).

use secv_tests::attack;
use secv_tests::bench::{arg, machine};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed = arg(&args, "--seed", 0x5ec5_a77a_u64);
    let decoders = attack::decoders(arg(&args, "--inputs", 1_000_000), seed);
    let wire = attack::wire_and_churn(
        arg(&args, "--messages", 100_000),
        arg(&args, "--churn", 10_000),
        17561,
        seed,
    );
    let soak = attack::soak(
        arg(&args, "--hours", 10.0),
        arg(&args, "--churn-every-s", 60.0),
        17562,
    );
    let out = serde_json::json!({
        "machine": machine(),
        "decoders": decoders,
        "wire": wire,
        "soak": soak,
    });
    println!("{}", serde_json::to_string_pretty(&out).unwrap_or_default());
}
