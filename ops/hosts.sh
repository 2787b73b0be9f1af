#!/usr/bin/env bash
# The multi-host lab: four network namespaces secv-h1..secv-h4 joined by veth links to one
# bridge in a fifth, secv-sw (addresses 10.77.0.1-4/24; nothing leaves the sandbox), a Zenoh
# router (zenohd of the pinned version, ops/zenohd.sh) in each, and in each a daemon serving its
# quarter of a fleet (serve --own), connected to its own router, so that a state crosses two
# routers from one daemon to another. Needs root (ip netns).
#   ops/hosts.sh probe | up | down   (probe: exit 3 if this machine refuses the lab)
#   ops/hosts.sh cut K SECONDS      take host K's link down for SECONDS, then up again
#   ops/hosts.sh lockstep OUT       the 16-vehicle convoy in lockstep, f1 driven by a lockstep
#                                   controller in secv-h2, once over the four daemons and once in
#                                   one daemon: every vehicle's CSV compared byte for byte
#   ops/hosts.sh realtime OUT [S] [nocut]  the convoy in real time for S seconds (default
#                                   40), the platoon controller in secv-h1, host 3's link cut for
#                                   2 s at S/3 (not with nocut); the daemons' figures and the
#                                   cut's events in OUT
#   ops/hosts.sh restart OUT        host 3's daemon killed in a real-time run and started again:
#                                   the others announce it lost, the new one refuses to join
#   ops/hosts.sh acl OUT            routers and daemons under access control (logins, the routers'
#                                   links by mutual TLS): only the controller granted f1 acts on it
#                                   through two routers
#   ops/hosts.sh check              up, lockstep (1500 ticks), restart, acl, realtime (12 s; every
#                                   daemon's tape replays its CSVs), down: exits 1 if any check fails
#                                   (tests/tests/hosts.rs runs it)
# SECV_LINK_HZ sets the real-time daemons' --link-hz (default 1000; check: 250),
# SECV_ZENOHD the router (default: ops/zenohd.sh's).
# SECV_SERVER, SECV_BENCH and SECV_PLATOON name the binaries (default target/debug/...;
# SECV_PLATOON=none: no controllers). SECV_LAB_PROFILE=release takes them from target/release/
# and the router from `ops/zenohd.sh release` (ops/bench-hosts.sh builds both).
set -euo pipefail
cd "$(dirname "$0")/.."
N=4
SW=secv-sw
NET=10.77.0
SCENARIO=scenarios/convoy-16-dlc-2kmh.toml
# The routers' links to each other under access control (acl): tls or quic.
LAB_PROTO=${SECV_LAB_PROTO:-tls}
target=${CARGO_TARGET_DIR:-$PWD/target}
PROFILE=${SECV_LAB_PROFILE:-debug}
case "$PROFILE" in debug | release) ;; *) echo "ops/hosts.sh: SECV_LAB_PROFILE is debug or release" >&2; exit 2 ;; esac
SERVER=${SECV_SERVER:-$target/$PROFILE/secv-server}
BENCH=${SECV_BENCH:-$target/$PROFILE/secv-bench}
PLATOON=${SECV_PLATOON:-$target/$PROFILE/examples/platoon}
say() { echo "ops/hosts.sh: $*" >&2; }
die() {
  say "FAILED: $*"
  exit 1
}
ns() { echo "secv-h$1"; }
# Vehicles of host K: every fourth of the column, so that each follower's predecessor is on
# another host and its controller's commands and its states all cross routers.
own() {
  local k=$1 ids=() i
  for i in $(seq 0 15); do
    if [ $((i % N + 1)) -eq "$k" ]; then
      if [ "$i" -eq 0 ]; then ids+=(lead); else ids+=("f$i"); fi
    fi
  done
  local IFS=,
  echo "${ids[*]}"
}

# probe: whether this machine lets the lab be built (a namespace, a bridge, a veth pair into it);
# exit 3, saying what was refused, if not.
probe() {
  local p=secv-probe why
  ip netns del $p 2>/dev/null || true
  if ! why=$( { ip netns add $p && ip -n $p link add br0 type bridge \
    && ip link add secv-pv netns $p type veth peer name secv-pw netns $p; } 2>&1); then
    ip netns del $p 2>/dev/null || true
    echo "ops/hosts.sh: this machine refuses the lab's namespaces, bridge or veth links: ${why:-not root?}" >&2
    exit 3
  fi
  ip netns del $p
}

down() {
  for k in $(seq 1 $N); do
    ip netns pids "$(ns "$k")" 2>/dev/null | xargs -r kill 2>/dev/null || true
    ip netns del "$(ns "$k")" 2>/dev/null || true
  done
  ip netns del $SW 2>/dev/null || true
}

up() {
  down
  ip netns add $SW
  ip -n $SW link set lo up
  ip -n $SW link add br0 type bridge
  ip -n $SW link set br0 up
  for k in $(seq 1 $N); do
    local h
    h=$(ns "$k")
    ip netns add "$h"
    ip -n "$h" link set lo up
    ip link add "v$k" netns $SW type veth peer name eth0 netns "$h"
    ip -n $SW link set "v$k" master br0 up
    ip -n "$h" addr add "$NET.$k/24" dev eth0
    ip -n "$h" link set eth0 up
  done
}

cut() {
  ip -n $SW link set "v$1" down
  sleep "$2"
  ip -n $SW link set "v$1" up
}

# routers OUT [acl]: zenohd in every namespace, each connected to those before it (with acl: under
# access control, ops/zenoh/router-lab-acl.json5, the routers linked by mutual TLS, the
# certificates and passwords in OUT/certs).
routers() {
  local out=$1 zenohd k j proto=tcp cfg
  zenohd=${SECV_ZENOHD:-$(bash ops/zenohd.sh "$PROFILE")}
  [ "${2:-}" = acl ] && proto=$LAB_PROTO
  for k in $(seq 1 $N); do
    local connect=()
    for j in $(seq 1 $((k - 1))); do connect+=(-e "$proto/$NET.$j:7447"); done
    cfg=ops/zenoh/router-lab.json5
    if [ "${2:-}" = acl ]; then
      cfg=$out/router-h$k.json5
      sed -e "s|CERTS|$out/certs|g" -e "s|ROUTER|router-h$k|g" -e "s|PROTO|$proto|g" \
        -e "s|PASSWORD|$(password "$out" "router-h$k")|" ops/zenoh/router-lab-acl.json5 >"$cfg"
    fi
    ip netns exec "$(ns "$k")" env RUST_LOG=warn "$zenohd" -c "$cfg" \
      --no-multicast-scouting "${connect[@]}" >"$out/router-h$k.log" 2>&1 &
  done
  sleep 1
}

# password OUT USER: USER's password in OUT/certs/users.txt.
password() { awk -F: -v u="$2" '$1 == u { print $2 }' "$1/certs/users.txt"; }

# daemons OUT CLOCK SECONDS [one|acl]: a daemon per host (or, with `one`, the whole fleet in
# host 1; with `acl`, each logged in to its router under access control, daemon-lab-acl.json5).
daemons() {
  local out=$1 clock=$2 secs=$3 k
  if [ "${4:-}" = one ]; then
    ip netns exec "$(ns 1)" env RUST_LOG=info,zenoh=warn "$SERVER" serve --scenario $SCENARIO \
      --clock "$clock" --listen tcp/127.0.0.1:7448 --connect tcp/127.0.0.1:7447 \
      --duration-s "$secs" --csv "$out/one" >"$out/daemon-one.log" 2>&1 &
    return
  fi
  local link=() net=(--listen tcp/127.0.0.1:7448 --connect tcp/127.0.0.1:7447)
  [ "$clock" = realtime ] && link=(--link-hz "${SECV_LINK_HZ:-1000}")
  for k in $(seq 1 $N); do
    if [ "${4:-}" = acl ]; then
      echo "admin-h$k:$(openssl rand -hex 16)" >"$out/certs/daemon-h$k.txt"
      sed -e "s|CERTS|$out/certs|g" -e "s|DAEMON|daemon-h$k|g" \
        -e "s|PASSWORD|$(password "$out" "daemon-h$k")|" ops/zenoh/daemon-lab-acl.json5 \
        >"$out/daemon-h$k.json5"
      net=(--zenoh-config "$out/daemon-h$k.json5" --listen tcp/127.0.0.1:7448
        --connect tcp/127.0.0.1:7446)
    fi
    ip netns exec "$(ns "$k")" env RUST_LOG=info,zenoh=warn "$SERVER" serve --scenario $SCENARIO \
      --own "$(own "$k")" --host "h$k" --clock "$clock" "${net[@]}" --duration-s "$secs" \
      --csv "$out/h$k" --tape "$out/h$k.tape" "${link[@]}" ${SECV_DAEMON_ARGS:-} \
      >"$out/daemon-h$k.log" 2>&1 &
  done
}

# stop_all: every process of every namespace (the daemons end on their own; routers do not).
stop_all() {
  local k
  for k in $(seq 1 $N); do
    ip netns pids "$(ns "$k")" 2>/dev/null | xargs -r kill -INT 2>/dev/null || true
  done
  sleep 1
  for k in $(seq 1 $N); do
    ip netns pids "$(ns "$k")" 2>/dev/null | xargs -r kill 2>/dev/null || true
  done
}

# lockstep OUT [TICKS]
lockstep() {
  local out=$1 ticks=${2:-3000} run
  mkdir -p "$out"
  for run in split one; do
    routers "$out"
    if [ $run = one ]; then daemons "$out" lockstep 1000 one; else daemons "$out" lockstep 1000; fi
    ip netns exec "$(ns 2)" "$BENCH" hosts-drive --connect tcp/127.0.0.1:7447 \
      --zenoh-config ops/zenoh/client-lab.json5 --vehicle f1 \
      --until "$ticks" >"$out/drive-$run.json" || die "the lockstep controller ($run) failed"
    stop_all
  done
  local id bad=0 h
  for i in $(seq 0 15); do
    if [ "$i" -eq 0 ]; then id=lead; else id="f$i"; fi
    h="h$((i % N + 1))"
    if ! cmp -s <(head -n "$((ticks + 1))" "$out/$h/$id.csv") <(head -n "$((ticks + 1))" "$out/one/$id.csv"); then
      say "$id: the split world's CSV ($h) differs from one daemon's in its first $ticks rows"
      bad=1
    fi
  done
  [ $bad = 0 ] || die "lockstep: the split world is not the one daemon's bytes"
  say "lockstep: 16 vehicles' CSVs, $ticks rows each, equal over 4 daemons and in one: $(cat "$out/drive-split.json") against $(cat "$out/drive-one.json")"
}

# realtime OUT SECONDS [nocut]
realtime() {
  local out=$1 secs=${2:-40} cut_link=${3:-cut}
  mkdir -p "$out"
  routers "$out"
  daemons "$out" realtime "$secs"
  if [ "$PLATOON" != none ]; then
    ip netns exec "$(ns 1)" "$PLATOON" --connect tcp/127.0.0.1:7447 \
      --zenoh-config ops/zenoh/client-lab.json5 \
      --followers "$(seq -s, -f 'f%g' 1 15)" >"$out/platoon.log" 2>&1 &
  fi
  # (The daemons start about 1.5 s after they are launched: the start they agree on.)
  local at=$((secs / 3 + 2))
  if [ "$cut_link" = nocut ]; then
    sleep $((secs - 2))
  else
    sleep "$at"
    say "cutting host 3's link for 2 s"
    date -u +"down %H:%M:%S.%N" >"$out/cut.txt"
    cut 3 2
    date -u +"up %H:%M:%S.%N" >>"$out/cut.txt"
    sleep $((secs - at - 2 - 2))
  fi
  ip netns exec "$(ns 1)" "$BENCH" hosts-diag --connect tcp/127.0.0.1:7447 \
    --zenoh-config ops/zenoh/client-lab.json5 --seconds 2 \
    >"$out/diag.json" 2>/dev/null || true
  wait_daemons "$out" "$((secs + 30))"
  stop_all
  grep -h "fleet stopped\|lost\|back\|FAILED\|Error" "$out"/daemon-h*.log >"$out/summary.txt" || true
  cat "$out/summary.txt" >&2
}

# wait_daemons OUT SECONDS: until every daemon's log says it stopped.
wait_daemons() {
  local out=$1 limit=$2 t=0 k done_
  while [ $t -lt "$limit" ]; do
    done_=0
    for k in $(seq 1 $N); do grep -q "fleet stopped" "$out/daemon-h$k.log" 2>/dev/null && done_=$((done_ + 1)); done
    [ $done_ = $N ] && return 0
    sleep 1
    t=$((t + 1))
  done
  die "the daemons did not stop within $limit s"
}

# restart OUT: the convoy in real time (no controllers, 10 s); host 3's daemon killed at 4 s and
# started again at 5 s: the others announce host 3 lost, and the new daemon refuses to join the
# running world, saying why, and exits non-zero.
restart() {
  local out=$1 k pid rc=0
  mkdir -p "$out"
  routers "$out"
  daemons "$out" realtime 10
  sleep 5.5
  pid=$(ip netns pids "$(ns 3)" | while read -r p; do
    grep -qa "secv-server" "/proc/$p/cmdline" 2>/dev/null && echo "$p"; done | head -1)
  [ -n "$pid" ] || die "restart: no daemon in host 3"
  kill -9 "$pid"
  sleep 1
  ip netns exec "$(ns 3)" env RUST_LOG=info,zenoh=warn "$SERVER" serve --scenario $SCENARIO \
    --own "$(own 3)" --host h3 --listen tcp/127.0.0.1:7448 --connect tcp/127.0.0.1:7447 \
    --duration-s 10 --link-hz "${SECV_LINK_HZ:-1000}" >"$out/daemon-h3-again.log" 2>&1 || rc=$?
  [ $rc != 0 ] || die "restart: host 3's new daemon joined a running world"
  grep -q "cannot join a world after its start" "$out/daemon-h3-again.log" \
    || die "restart: host 3's new daemon did not say why it cannot join"
  for k in 1 2 4; do
    grep -q "daemon of the world is lost.*host=h3" "$out/daemon-h$k.log" \
      || die "restart: host $k did not announce host 3 lost"
  done
  stop_all
  say "restart: host 3's daemon, killed and started again, refused: $(grep -o 'the world is already running[^;]*' "$out/daemon-h3-again.log" | head -1)"
}

# acl OUT: the convoy in real time behind routers under access control (ops/zenoh/router-lab-acl.json5:
# daemons and controllers log in to their router, the routers link by mutual TLS), and in host 1,
# two routers away from f1's daemon (host 2): a session with no password, ctl-f2 (granted f2 only)
# under its own name and under ctl-f1's, then ctl-f1 (granted f1) all command f1; only ctl-f1's
# commands may act (secv-bench hosts-acl says which acted, and fails otherwise).
acl() {
  local out=$1 k name names=()
  mkdir -p "$out/clients" "$out/certs"
  for k in $(seq 1 $N); do names+=("router-h$k=IP:$NET.$k"); done
  bash ops/make-test-certs.sh -d "$out/certs" "${names[@]}" >/dev/null
  (
    umask 077
    for name in observer ctl-f1 ctl-f2 $(seq -f 'router-h%g' 1 $N) $(seq -f 'daemon-h%g' 1 $N); do
      echo "$name:$(openssl rand -hex 16)"
    done >"$out/certs/users.txt"
  )
  for name in observer ctl-f1 ctl-f2; do
    sed -e "s|NAME|$name|g" -e "s|PASSWORD|$(password "$out" "$name")|" \
      ops/zenoh/client-lab-acl.json5 >"$out/clients/$name.json5"
  done
  # The stranger: a client that does not log in.
  sed -e '/auth:/d' ops/zenoh/client-lab-acl.json5 >"$out/clients/stranger.json5"
  routers "$out" acl
  daemons "$out" realtime 30 acl
  ip netns exec "$(ns 1)" "$BENCH" hosts-acl --connect tcp/127.0.0.1:7446 \
    --configs "$out/clients" --vehicle f1 --granted ctl-f1 --intruder ctl-f2 \
    >"$out/acl.json" 2>"$out/acl.log" || { cat "$out/acl.log" >&2; stop_all; die "acl: $(tail -1 "$out/acl.log")"; }
  stop_all
  # Of the four sessions that announced themselves on f1's keys, only ctl-f1's token reached its daemon.
  local joined
  joined=$(grep "controller joined" "$out/daemon-h2.log" | grep -o 'controller=[^ ]*' | tr '\n' ' ')
  [ "$joined" = "controller=ctl-f1 " ] || die "acl: host 2's daemon saw controllers join: '$joined' (only ctl-f1 may)"
  say "acl: only ctl-f1's commands acted on f1 through two routers: $(cat "$out/acl.json")"
}

check() {
  local out
  out=$(mktemp -d "${TMPDIR:-/tmp}/secv-hosts.XXXXXX")
  trap 'stop_all; down' EXIT
  # (Four daemons, four routers and a controller share this machine's CPUs: states at 250 Hz.)
  export SECV_LINK_HZ=${SECV_LINK_HZ:-250}
  up
  lockstep "$out/lockstep" 1500
  SECV_PLATOON=none restart "$out/restart"
  acl "$out/acl"
  realtime "$out/realtime" 12
  local k
  for k in $(seq 1 $N); do
    local rows want=$((12 * 1000 + 1)) f
    for f in "$out/realtime/h$k"/*.csv; do
      rows=$(wc -l <"$f")
      [ "$rows" = $want ] || die "$f: $rows lines, not $want (a tick's row lost)"
    done
  done
  # Each daemon's tape (its inputs, and the others' bodies as it met them, through the cut)
  # replays its CSVs byte for byte.
  for k in $(seq 1 $N); do
    "$SERVER" replay "$out/realtime/h$k.tape" --csv "$out/realtime/replay-h$k" >/dev/null \
      || die "h$k: its tape does not replay"
    for f in "$out/realtime/h$k"/*.csv; do
      cmp -s "$f" "$out/realtime/replay-h$k/$(basename "$f")" \
        || die "h$k: the replay of its tape differs from $f"
    done
  done
  for k in 1 2 4; do
    grep -q "daemon of the world is lost.*host=h3" "$out/realtime/daemon-h$k.log" \
      || die "host $k did not announce host 3 lost"
    grep -q "daemon of the world is back.*host=h3" "$out/realtime/daemon-h$k.log" \
      || die "host $k did not see host 3 back"
  done
  # (Its CSVs are most of a gigabyte: kept only when a check fails.)
  rm -rf "$out"
  say "check passed"
}

case "${1:-}" in
  probe) probe ;;
  up) up ;;
  down) down ;;
  cut) cut "$2" "$3" ;;
  lockstep) trap 'stop_all' EXIT; lockstep "$2" "${3:-3000}" ;;
  realtime) trap 'stop_all' EXIT; realtime "$2" "${3:-40}" "${4:-cut}" ;;
  restart) trap 'stop_all' EXIT; restart "$2" ;;
  acl) trap 'stop_all' EXIT; acl "$2" ;;
  check) check ;;
  *) die "usage: ops/hosts.sh probe|up|down|cut K S|lockstep OUT [TICKS]|restart OUT|acl OUT|realtime OUT [S] [nocut]|check" ;;
esac
