#!/usr/bin/env bash
# The multi-host lab's benchmark (issue 24) as a user would run the lab: the daemons, the platoon
# controller and the routers all release builds (ops/hosts.sh and its test in CI run the debug
# ones, which cost the lab's two cores several times the CPU). Prints secv-bench hosts' JSON.
# Needs root (ip netns).
#   ops/bench-hosts.sh [--ticks 3000] [--seconds 30] [--link-hz 250]
set -euo pipefail
cd "$(dirname "$0")/.."
bash ops/setup.sh
cargo build --release --locked -p secv-server --bin secv-server -p secv-tests --bin secv-bench \
  -p secv-client --example platoon
bash ops/zenohd.sh release >/dev/null
SECV_LAB_PROFILE=release exec target/release/secv-bench hosts "$@"
