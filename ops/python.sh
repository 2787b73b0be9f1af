#!/usr/bin/env bash
# The Python package `secv`: builds its abi3 wheel with maturin in the profile `wheel-dev` (see
# Cargo.toml: its dependencies unoptimised, since the wheel's features are not the workspace's and
# it shares no artifact with the test build) into the workspace's target directory, installs it
# into the project's environment `.venv/` (made by ops/setup.sh) when it changed, and runs its
# tests with that environment's pytest.
# Part of ops/test.sh; ops/setup.sh runs it with --install-only.
#   ops/python.sh [pytest arguments]
#   ops/python.sh --install-only
# SECV_WHEEL names a wheel to install instead of building one.
set -euo pipefail
cd "$(dirname "$0")/.."
. ops/lib.sh
venv=$PWD/.venv
[ -x "$venv/bin/maturin" ] || { echo "ops/python.sh: no $venv/bin/maturin: run ops/setup.sh first" >&2; exit 1; }
if [ -n "${SECV_WHEEL:-}" ]; then
  # A wheel already built from the same files (ops/check-setup.sh's scratch copy installs the
  # one its tree built).
  [ -f "$SECV_WHEEL" ] || { echo "ops/python.sh: SECV_WHEEL=$SECV_WHEEL is not a file" >&2; exit 1; }
  whl=$SECV_WHEEL
else
  rm -rf target/wheels
  # The interpreter maturin finds on PATH only labels the build: the wheel is abi3, for every
  # CPython from 3.9.
  "$venv/bin/maturin" build --locked --profile wheel-dev -m client-sdk/python/Cargo.toml -o target/wheels --quiet
  whl=$(ls target/wheels/secv-*-abi3-*.whl)
fi
# The wheel's files' names and contents, not its bytes (which hold the build's timestamps), less
# the software bill of materials maturin writes with a new random serial number every build (and
# RECORD, which lists its hash): an unchanged tree installs nothing.
sum=$("$venv/bin/python" -c '
import hashlib, sys, zipfile
z = zipfile.ZipFile(sys.argv[1])
h = hashlib.sha256()
for name in sorted(z.namelist()):
    if "/sboms/" in name or name.endswith("/RECORD"):
        continue
    h.update(name.encode() + b"\0" + z.read(name))
print(h.hexdigest())' "$whl")
if [ "$sum" != "$(cat "$venv/secv-wheel.sha256" 2>/dev/null || true)" ]; then
  "$venv/bin/python" -m pip install -q --disable-pip-version-check --no-input --force-reinstall --no-deps "$whl"
  echo "$sum" > "$venv/secv-wheel.sha256"
fi
[ "${1:-}" = "--install-only" ] && exit 0
# What the tests start: the daemon, and the Rust TVC example they compare against.
use_test_daemon
# From the tests' folder, so that `import secv` finds the installed package, not the sources.
cd client-sdk/python/tests
exec "$venv/bin/python" -m pytest -q -p no:cacheprovider . "$@"
