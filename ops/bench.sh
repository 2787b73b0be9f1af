#!/usr/bin/env bash
# The timing benchmark of issue 4: bare 1 kHz loop, the daemon with one client answering every
# state, and a raw Zenoh ping-pong, one after the other; prints JSON. Release build.
#   ops/bench.sh [--seconds 60] [--rt auto|on|off]
set -euo pipefail
cd "$(dirname "$0")/.."
bash ops/setup.sh
cargo build --release --locked -p secv-tests --bin secv-bench
exec target/release/secv-bench "$@"
