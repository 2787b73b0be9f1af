#!/usr/bin/env bash
# The Python package's benchmark (client-sdk/python/bench.py): lockstep and real-time Python
# controllers against the Rust example, secv.run against secv-server run, and the vectorised
# environment's steps per second. Release build; installs the release wheel into .venv/ (the
# next ops/setup.sh or ops/python.sh puts the tests' dev wheel back). Prints JSON.
set -euo pipefail
cd "$(dirname "$0")/.."
bash ops/setup.sh --no-wheel
cargo build --release --locked -p secv-server -p secv-client --bin secv-server --example tvc
rm -rf target/wheels-release
.venv/bin/maturin build --locked --release -m client-sdk/python/Cargo.toml -o target/wheels-release --quiet
rm -f .venv/secv-wheel.sha256
.venv/bin/python -m pip install -q --disable-pip-version-check --no-input --force-reinstall --no-deps target/wheels-release/secv-*-abi3-*.whl
SECV_SERVER="$PWD/target/release/secv-server" exec .venv/bin/python client-sdk/python/bench.py
