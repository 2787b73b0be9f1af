#!/usr/bin/env bash
# Installs zenohd, the Zenoh router, of the Zenoh version Cargo.lock pins: from crates.io, by
# name and version (`cargo install --locked`, the router's own lock file), never a downloaded
# binary. It goes into $SECV_TOOLS (default ~/.cache/secv/tools), outside the tree, so that a
# second run, or a scratch copy of the tree, installs nothing. Built in cargo's debug profile at
# opt-level 1 (5 min 51 s cold on the 2-core VM, against 3 min 16 s at opt-level 0, whose four
# routers of the lab took 31-44 % of a core each and left the daemons' real time no room); for
# production, the release build of the same crate is the one to install: `ops/zenohd.sh release`
# builds it beside (cargo's release profile; what the lab's benchmark, ops/bench-hosts.sh, runs).
#   ops/zenohd.sh          install (if missing) and print the router's path
#   ops/zenohd.sh release  the same for the release build
set -euo pipefail
cd "$(dirname "$0")/.."
fail() {
  echo "ops/zenohd.sh: $*" >&2
  exit 1
}
version=$(awk '/^name = "zenoh"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)
[ -n "$version" ] || fail "Cargo.lock pins no zenoh"
tools=${SECV_TOOLS:-$HOME/.cache/secv/tools}
# What was built, beside the binary: a change of version or of build flags builds it again.
case "${1:-debug}" in
  debug)
    flavour="zenohd $version dev opt-level 1"
    build=(env CARGO_PROFILE_DEV_OPT_LEVEL=1 cargo install --locked --debug --quiet)
    minutes="about 6 minutes"
    ;;
  release)
    tools=$tools/release
    flavour="zenohd $version release"
    build=(cargo install --locked --quiet)
    minutes="about 20 minutes"
    ;;
  *) fail "usage: ops/zenohd.sh [release]" ;;
esac
bin=$tools/bin/zenohd
if [ ! -x "$bin" ] || ! "$bin" --version 2>/dev/null | grep -q "zenohd v$version " \
  || [ "$(cat "$tools/zenohd.flavour" 2>/dev/null)" != "$flavour" ]; then
  echo "ops/zenohd.sh: building zenohd $version ($flavour) into $tools ($minutes)" >&2
  "${build[@]}" zenohd --version "=$version" --root "$tools" --force \
    || fail "cargo install zenohd $version failed: run it by hand to see why (offline?)"
  echo "$flavour" >"$tools/zenohd.flavour"
fi
echo "$bin"
