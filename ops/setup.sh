#!/usr/bin/env bash
# Installs what secv needs on a fresh machine, and nothing by hand: the Rust toolchain's
# components used by CI (rustfmt, clippy), the font the validation plots are drawn with
# (Debian's fonts-dejavu-core), and the crates of Cargo.lock. Safe to run again.
set -euo pipefail
if ! command -v cargo >/dev/null 2>&1; then
  echo "ops/setup.sh: cargo is not installed; install the Rust toolchain (rustup) first" >&2
  exit 1
fi
if command -v rustup >/dev/null 2>&1; then
  rustup component add rustfmt clippy >/dev/null 2>&1 || echo "ops/setup.sh: rustfmt/clippy not added (offline?)" >&2
fi
font=/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf
if [ ! -f "$font" ] && [ -z "${SECV_FONT:-}" ]; then
  if command -v apt-get >/dev/null 2>&1; then
    sudo_cmd=""
    [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
    $sudo_cmd apt-get update -qq && $sudo_cmd apt-get install -y -qq fonts-dejavu-core >/dev/null
  else
    echo "ops/setup.sh: no $font and no apt-get; set SECV_FONT to a TrueType font for the plots" >&2
  fi
fi
cargo fetch --locked
