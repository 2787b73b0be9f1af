#!/usr/bin/env bash
# Installs what secv needs on a fresh machine, from the project's own files and nothing by hand:
#   - the Rust toolchain's components CI uses (rustfmt, clippy), through rustup;
#   - Debian's fonts-dejavu-core (the validation plots' font) and openssl (the mTLS test's
#     certificates, ops/make-test-certs.sh), through apt-get when they are missing;
#   - the project's Python environment `.venv/` at the repository root, from the pinned and
#     hashed ops/requirements.txt: the Rerun viewer and command line (rerun-sdk of the rerun
#     crate's version), mcap, numpy, gymnasium, pytest and maturin. Nothing is installed into
#     the system's Python; pip's download cache (outside the clone) makes a rebuild cheap;
#   - zenohd, the Zenoh router of Cargo.lock's Zenoh version (ops/zenohd.sh, outside the tree);
#   - the crates of Cargo.lock (cargo fetch);
#   - the `secv` wheel, built from this tree in the tests' profile, installed into `.venv/`.
# Every step succeeds or prints one line naming what failed and what to do, and exits 1.
# A second run installs nothing: `.venv/` is rebuilt only when ops/requirements.txt changes
# (its hash is kept in .venv/requirements.sha256), the wheel only when it changed.
#   ops/setup.sh              everything
#   ops/setup.sh --no-wheel   all but the secv wheel
# SECV_PYTHON names the Python the environment is made from (default: python3 on PATH).
set -euo pipefail
cd "$(dirname "$0")/.."
fail() {
  echo "ops/setup.sh: $*" >&2
  exit 1
}
wheel=1
for a in "$@"; do
  case "$a" in
    --no-wheel) wheel=0 ;;
    *) fail "unknown argument $a (ops/setup.sh [--no-wheel])" ;;
  esac
done

# The Rust toolchain.
command -v cargo >/dev/null 2>&1 || fail "cargo is not installed: install the Rust toolchain (https://rustup.rs) first"
if ! cargo fmt --version >/dev/null 2>&1 || ! cargo clippy --version >/dev/null 2>&1; then
  command -v rustup >/dev/null 2>&1 \
    || fail "cargo fmt or cargo clippy is missing and there is no rustup to add them: install the rustfmt and clippy components"
  rustup component add rustfmt clippy >/dev/null \
    || fail "rustup component add rustfmt clippy failed: run it by hand to see why (offline?)"
fi

# Debian's packages, when missing.
apt_install() {
  command -v apt-get >/dev/null 2>&1 || fail "$2 is missing and there is no apt-get: install $1 with this system's package manager"
  local sudo_cmd=""
  [ "$(id -u)" -ne 0 ] && sudo_cmd="sudo"
  { $sudo_cmd apt-get update -qq && $sudo_cmd apt-get install -y -qq "$1" >/dev/null; } \
    || fail "apt-get install $1 failed: install it by hand ($2 is needed)"
}
font=/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf
if [ ! -f "$font" ] && [ -z "${SECV_FONT:-}" ]; then
  apt_install fonts-dejavu-core "the plots' font $font (or set SECV_FONT to a TrueType font)"
fi
command -v openssl >/dev/null 2>&1 || apt_install openssl "openssl (the mTLS test's certificates)"

# The project's Python environment.
py=${SECV_PYTHON:-python3}
command -v "$py" >/dev/null 2>&1 || fail "no $py on PATH: install CPython 3.11 or newer (numpy 2.4 needs it), or set SECV_PYTHON"
"$py" -c 'import sys; sys.exit(sys.version_info < (3, 11))' 2>/dev/null \
  || fail "$py is $("$py" -c 'import sys; print(sys.version.split()[0])' 2>/dev/null || echo 'unusable'): the pinned packages need CPython 3.11 or newer (set SECV_PYTHON)"
venv=.venv
want=$(sha256sum ops/requirements.txt | cut -d' ' -f1)
have=$(cat "$venv/requirements.sha256" 2>/dev/null || true)
if [ "$want" != "$have" ] || ! "$venv/bin/python" -c '' 2>/dev/null; then
  "$py" -c 'import venv, ensurepip' 2>/dev/null \
    || fail "$py has no venv/ensurepip module: install Debian's python3-venv (apt-get install python3-venv)"
  # Made afresh, so that the environment holds exactly what the requirements say.
  rm -rf "$venv"
  "$py" -m venv "$venv" || fail "$py -m venv $venv failed"
  echo "ops/setup.sh: installing ops/requirements.txt into $venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check --no-input \
    --require-hashes --only-binary :all: -r ops/requirements.txt \
    || fail "pip install -r ops/requirements.txt into $venv failed (see pip's message above; offline?)"
  # The viewer's usage statistics stay off on machines that run the tests.
  "$venv/bin/rerun" analytics disable >/dev/null || fail "$venv/bin/rerun analytics disable failed"
  echo "$want" > "$venv/requirements.sha256"
fi

# The Zenoh router of the pinned Zenoh version, for the tests of a world split over hosts.
bash ops/zenohd.sh >/dev/null || fail "zenohd did not install (ops/zenohd.sh)"

cargo fetch --locked >/dev/null 2>&1 || fail "cargo fetch --locked failed: run it by hand to see why (offline, or Cargo.lock out of date?)"

if [ "$wheel" = 1 ]; then
  bash ops/python.sh --install-only || fail "the secv wheel did not build or install (ops/python.sh --install-only)"
fi
