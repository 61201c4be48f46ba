#!/usr/bin/env bash
# Latency of the control loop against this machine's floor, measured in one
# invocation: first the floor (a bare iceoryx2 ping-pong between two
# processes at the flock's 10 ms cadence, waking on events as the flock
# does, and the overshoot of a bare 10 ms absolute-deadline sleep), then a
# realtime flock of N agent processes for SECONDS, then both side by side.
#
#   scripts/latency.sh N SECONDS [WORLD-ARGS…]
#
# WORLD-ARGS go to `world run` (e.g. `--window all`).
# Keeps the run's folder (latency.json, latency.csv, …) and prints where.
set -uo pipefail
. "$(dirname "$0")/_common.sh"

[ $# -ge 2 ] || { sed -n '2,12p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
N="$1" SECS="$2"; shift 2
case "$N" in (''|*[!0-9]*) echo "latency.sh: N must be a number of agents" >&2; exit 2 ;; esac
awk -v s="$SECS" 'BEGIN { exit !(s > 0) }' || { echo "latency.sh: SECONDS must be > 0" >&2; exit 2; }
[ "$N" -ge 1 ] || { echo "latency.sh: N must be at least 1" >&2; exit 2; }

flags=(); [ "$PROFILE" = release ] && flags=(--release)
(cd "$ROOT" && cargo build "${flags[@]}" -p flock-world -p flock-agent -p flock-leader --bins) || {
    echo "latency.sh: build failed" >&2; exit 1; }

DIR="$(mktemp -d "${TMPDIR:-/tmp}/flock-latency-XXXXXX")"
SCEN="$DIR/lattice-$N.toml"
"$BIN/world" generate --n "$N" --duration "$SECS" --seed 1 --out "$SCEN" >/dev/null || exit 1
FLOOR_SECS=$(awk -v s="$SECS" 'BEGIN { print (s < 10 ? s : 10) }')
echo "latency.sh: measuring the floor for ${FLOOR_SECS} s…" >&2
"$BIN/flockbench" floor --seconds "$FLOOR_SECS" --json "$DIR/floor.json" >/dev/null || exit 1
echo "latency.sh: realtime flock of $N agents for $SECS s…" >&2
"$ROOT/scripts/spawn.sh" "$SCEN" --mode realtime --out "$DIR/run" --run "latency-$$" -- --quiet "$@" || exit 1
"$BIN/flockbench" report "$DIR/run/latency.json" "$DIR/floor.json"
echo "(run folder: $DIR/run)"
