#!/usr/bin/env bash
# Start a multi-process flock: one world, the leader (when the scenario has
# one) and one agent process per robot; wait for the run to end; on Ctrl-C
# stop everything it started. Leaves no process and no shared memory behind.
#
#   scripts/spawn.sh <scenario.toml> [--mode lockstep|realtime] --out <dir> [--run <name>] [-- <world options>]
#
# Environment: FLOCK_PROFILE=release (default) or debug selects the build.
set -uo pipefail

usage() {
    sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'
    exit "${1:-2}"
}

SCEN="" MODE="lockstep" OUT="" RUN="" EXTRA=()
while [ $# -gt 0 ]; do
    case "$1" in
        --mode) MODE="${2:-}"; shift 2 ;;
        --mode=*) MODE="${1#*=}"; shift ;;
        --out) OUT="${2:-}"; shift 2 ;;
        --out=*) OUT="${1#*=}"; shift ;;
        --run) RUN="${2:-}"; shift 2 ;;
        --run=*) RUN="${1#*=}"; shift ;;
        -h|--help) usage 0 ;;
        --) shift; EXTRA=("$@"); break ;;
        -*) echo "spawn.sh: unknown option $1" >&2; usage ;;
        *) if [ -z "$SCEN" ]; then SCEN="$1"; shift; else echo "spawn.sh: unexpected argument $1" >&2; usage; fi ;;
    esac
done
[ -n "$SCEN" ] || { echo "spawn.sh: no scenario given" >&2; usage; }
[ -n "$OUT" ] || { echo "spawn.sh: --out <dir> is required" >&2; usage; }
[ -f "$SCEN" ] || { echo "spawn.sh: no such scenario file: $SCEN" >&2; exit 2; }
case "$MODE" in lockstep|realtime) ;; *) echo "spawn.sh: --mode must be lockstep or realtime, not '$MODE'" >&2; exit 2 ;; esac

ROOT="$(cd "$(dirname "$0")/.." && pwd)"
PROFILE="${FLOCK_PROFILE:-release}"
case "$PROFILE" in
    release) BUILD_FLAGS=(--release) ;;
    debug) BUILD_FLAGS=() ;;
    *) echo "spawn.sh: FLOCK_PROFILE must be release or debug" >&2; exit 2 ;;
esac
BIN="$ROOT/target/$PROFILE"
# cargo shows its progress on stderr (the first release build takes about
# 2 minutes on two idle cores; later ones only rebuild what changed)
if [ ! -x "$BIN/world" ] || [ ! -x "$BIN/agent" ] || [ ! -x "$BIN/leader" ]; then
    echo "spawn.sh: building the $PROFILE binaries (the first build takes about 2 minutes)…" >&2
fi
(cd "$ROOT" && cargo build "${BUILD_FLAGS[@]}" -p flock-world -p flock-agent -p flock-leader --bins) || {
    echo "spawn.sh: build failed" >&2; exit 1; }

# what the scenario holds (this also validates it: a bad file stops here)
IDS="$("$BIN/world" info "$SCEN" --ids)" || exit 2
HAS_LEADER="$("$BIN/world" info "$SCEN" --has-leader)" || exit 2
[ -n "$RUN" ] || RUN="$("$BIN/world" info "$SCEN" --run-name)"
N=$(wc -w <<<"$IDS")

WORLD_PID="" CHILD_PIDS=() STOPPING=0
stop_children() {
    # the processes end by themselves when the world tells them; give them
    # a moment, then make sure
    local deadline=$((SECONDS + 5))
    while [ $SECONDS -lt $deadline ]; do
        local alive=0
        for p in "${CHILD_PIDS[@]}"; do kill -0 "$p" 2>/dev/null && alive=1 && break; done
        [ $alive -eq 0 ] && break
        sleep 0.1
    done
    for p in "${CHILD_PIDS[@]}"; do kill -TERM "$p" 2>/dev/null; done
    sleep 0.3
    for p in "${CHILD_PIDS[@]}"; do kill -KILL "$p" 2>/dev/null; done
    "$BIN/world" clean --run "$RUN" >/dev/null 2>&1
}
on_signal() {
    STOPPING=1
    echo "spawn.sh: stopping run '$RUN'" >&2
    [ -n "$WORLD_PID" ] && kill -INT "$WORLD_PID" 2>/dev/null
}
trap on_signal INT TERM

echo "spawn.sh: run '$RUN' ($MODE): world, ${N} agents$([ "$HAS_LEADER" = yes ] && echo ", leader") → $OUT" >&2
"$BIN/world" run "$SCEN" --mode "$MODE" --run "$RUN" --out "$OUT" "${EXTRA[@]}" &
WORLD_PID=$!
# Start the agents only once the world accepted the run: it claims the run
# name in the registry (with its own pid) only after it has locked and
# checked the output folder. A world that refuses (a non-empty folder, a
# run name in use, too little space…) exits instead: then nothing else is
# started and nothing is written into that folder.
RECORD="${FLOCK_RUNTIME_DIR:-/tmp/flocksim}/$RUN/world.json"
accepted=0
for _ in $(seq 1 1200); do   # at most 60 s
    kill -0 "$WORLD_PID" 2>/dev/null || break
    if grep -qE "\"pid\": *$WORLD_PID([^0-9]|\$)" "$RECORD" 2>/dev/null; then accepted=1; break; fi
    sleep 0.05
done
if [ $accepted -eq 0 ]; then
    if kill -0 "$WORLD_PID" 2>/dev/null; then
        echo "spawn.sh: the world (pid $WORLD_PID) did not claim run '$RUN' within 60 s; stopping it" >&2
        kill -TERM "$WORLD_PID" 2>/dev/null
    fi
    wait "$WORLD_PID"; rc=$?
    [ $rc -eq 0 ] && rc=1
    echo "spawn.sh: the world did not start (exit $rc); no agent was started and nothing was written into $OUT" >&2
    exit $rc
fi
LOGS="$OUT/logs"
mkdir -p "$LOGS"
# the agents and the leader get a session of their own: Ctrl-C in this
# terminal reaches the world and this script only, the world finishes its
# step and tells them to exit (instead of each stopping on its own, mid-step,
# and the world logging their misses). setsid execs in place here (a
# background job is no process-group leader), so $! is the process's own pid.
DETACH=(); command -v setsid >/dev/null 2>&1 && DETACH=(setsid)
if [ "$HAS_LEADER" = yes ]; then
    "${DETACH[@]}" "$BIN/leader" --run "$RUN" --scenario "$SCEN" >"$LOGS/leader.log" 2>&1 &
    CHILD_PIDS+=($!); disown $!
fi
for id in $IDS; do
    "${DETACH[@]}" "$BIN/agent" --run "$RUN" --id "$id" >"$LOGS/agent-$id.log" 2>&1 &
    CHILD_PIDS+=($!); disown $!
done

# wait for the world (a trapped signal interrupts `wait`: wait again)
rc=0
while :; do
    wait "$WORLD_PID"; rc=$?
    kill -0 "$WORLD_PID" 2>/dev/null || break
done
stop_children
# process logs that say nothing are not worth keeping
find "$LOGS" -type f -empty -delete 2>/dev/null
rmdir "$LOGS" 2>/dev/null
if [ $STOPPING -eq 1 ] && [ $rc -eq 0 ]; then
    echo "spawn.sh: stopped; the output up to the last step is in $OUT" >&2
fi
exit $rc
