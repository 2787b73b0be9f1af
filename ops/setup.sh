#!/usr/bin/env bash
# Installs what secv needs on a fresh machine, and nothing by hand: the Rust toolchain's
# components used by CI (rustfmt, clippy). Safe to run again.
set -euo pipefail
if ! command -v cargo >/dev/null 2>&1; then
  echo "ops/setup.sh: cargo is not installed; install the Rust toolchain (rustup) first" >&2
  exit 1
fi
if command -v rustup >/dev/null 2>&1; then
  rustup component add rustfmt clippy >/dev/null 2>&1 || echo "ops/setup.sh: rustfmt/clippy not added (offline?)" >&2
fi
cargo fetch --locked
