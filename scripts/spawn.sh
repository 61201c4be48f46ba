#!/usr/bin/env bash
# Start a multi-process flock: one world, the leader (when the scenario has
# one) and one agent process per robot; wait for the run to end; on Ctrl-C
# stop everything it started. Leaves no process and no shared memory behind.
#
#   scripts/spawn.sh <scenario.toml> [--mode lockstep|realtime] --out <dir> [--run <name>]
#                    [--bridge <endpoint> --remote <ids> | --emulate <ids>] [-- <world options>]
#
# --bridge tcp/ADDR:7447 --remote 6-10: the robots 6–10 get their agents on
#   another host: this script starts `bridge world --listen tcp/ADDR:7447`
#   instead of their agents, and prints the command to run on that host
#   (scripts/remote.sh). Ids: a range a-b, a comma list, or a mix (1-3,7).
# --emulate 6-10: the same, the other host emulated on this machine
#   (scripts/emulate-host.sh; needs root), removed at the end.
#
# Environment: FLOCK_PROFILE=release (default) or debug selects the build.
set -uo pipefail
. "$(dirname "$0")/_common.sh"

usage() {
    sed -n '2,16p' "$0" | sed 's/^# \{0,1\}//'
    exit "${1:-2}"
}
bad() { echo "spawn.sh: $*" >&2; exit 2; }

SCEN="" MODE="lockstep" OUT="" RUN="" EXTRA=() BRIDGE="" REMOTE="" EMULATE="" REMOTE_OPT=--remote
while [ $# -gt 0 ]; do
    case "$1" in
        --mode) MODE="${2:-}"; shift 2 || bad "--mode needs a value" ;;
        --mode=*) MODE="${1#*=}"; shift ;;
        --out) OUT="${2:-}"; shift 2 || bad "--out needs a value" ;;
        --out=*) OUT="${1#*=}"; shift ;;
        --run) RUN="${2:-}"; shift 2 || bad "--run needs a value" ;;
        --run=*) RUN="${1#*=}"; shift ;;
        --bridge) BRIDGE="${2:-}"; shift 2 || bad "--bridge needs an endpoint, e.g. tcp/10.0.0.1:7447" ;;
        --bridge=*) BRIDGE="${1#*=}"; shift ;;
        --remote) REMOTE="${2:-}"; shift 2 || bad "--remote needs robot ids, e.g. 6-10" ;;
        --remote=*) REMOTE="${1#*=}"; shift ;;
        --emulate) EMULATE="${2:-}"; shift 2 || bad "--emulate needs robot ids, e.g. 6-10" ;;
        --emulate=*) EMULATE="${1#*=}"; shift ;;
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
# agents on another host: --bridge and --remote together, or --emulate alone
if [ -n "$EMULATE" ]; then
    [ -z "$BRIDGE" ] && [ -z "$REMOTE" ] || bad "--emulate chooses the bridge's endpoint and the remote ids itself: not with --bridge or --remote"
    REMOTE="$EMULATE" REMOTE_OPT=--emulate
    why="$("$ROOT/scripts/emulate-host.sh" check 2>&1)" ||
        bad "--emulate: this machine cannot emulate a second host: $why (run as root, or use --bridge/--remote with a real second host)"
elif [ -n "$REMOTE" ] && [ -z "$BRIDGE" ]; then
    bad "--remote needs --bridge <endpoint> (where this host's bridge listens, e.g. tcp/10.0.0.1:7447), or use --emulate"
elif [ -n "$BRIDGE" ] && [ -z "$REMOTE" ]; then
    bad "--bridge needs --remote <ids> (the robots whose agents run on the other host)"
fi
if [ -n "$REMOTE" ]; then
    REMOTE_IDS="$(expand_ids "$REMOTE" 2>&1)" || bad "$REMOTE_OPT: $REMOTE_IDS"
fi
check_profile

# cargo shows its progress on stderr (the first release build takes about
# 2 minutes on two idle cores; later ones only rebuild what changed); the
# bridge (Zenoh: a bigger build) only when agents run on another host
PKGS=(flock-world flock-agent flock-leader)
[ -n "$REMOTE" ] && PKGS+=(flock-bridge)
if [ ! -x "$BIN/world" ] || [ ! -x "$BIN/agent" ] || [ ! -x "$BIN/leader" ] || { [ -n "$REMOTE" ] && [ ! -x "$BIN/bridge" ]; }; then
    echo "spawn.sh: building the $PROFILE binaries (the first build takes about 2 minutes)…" >&2
fi
build_bins "${PKGS[@]}"

# what the scenario holds (this also validates it: a bad file stops here)
IDS="$("$BIN/world" info "$SCEN" --ids)" || exit 2
HAS_LEADER="$("$BIN/world" info "$SCEN" --has-leader)" || exit 2
[ -n "$RUN" ] || RUN="$("$BIN/world" info "$SCEN" --run-name)"
N=$(wc -w <<<"$IDS")
LOCAL_IDS="$IDS"
if [ -n "$REMOTE" ]; then
    for id in $REMOTE_IDS; do
        grep -qw -- "$id" <<<"$IDS" || bad "$REMOTE_OPT: robot $id is not in $SCEN (its ids: $IDS)"
    done
    LOCAL_IDS="$(for id in $IDS; do grep -qw -- "$id" <<<"$REMOTE_IDS" || echo "$id"; done | paste -sd' ')"
fi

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
    [ -n "$WORLD_PID" ] || { echo "spawn.sh: interrupted before the world started" >&2; exit 130; }
    echo "spawn.sh: stopping run '$RUN'" >&2
    [ -n "$WORLD_PID" ] && kill -INT "$WORLD_PID" 2>/dev/null
}
trap on_signal INT TERM

# the emulated second host: made now, removed whatever happens (the end of
# the run, Ctrl-C, a failure), with everything that runs in it
HOST=""
if [ -n "$EMULATE" ]; then
    HOST="s$(($$ % 10000000))"
    trap '"$ROOT/scripts/emulate-host.sh" down "$HOST" 2>/dev/null' EXIT
    addrs="$("$ROOT/scripts/emulate-host.sh" up "$HOST")" || { echo "spawn.sh: could not emulate a second host" >&2; exit 1; }
    read -r HERE THERE <<<"$addrs"
    BRIDGE="tcp/$HERE:7447"
    echo "spawn.sh: emulated host '$HOST' at $THERE (this host: $HERE); robots $REMOTE_IDS run there" >&2
fi

NL=$(wc -w <<<"$LOCAL_IDS")
if [ -n "$REMOTE" ]; then
    echo "spawn.sh: run '$RUN' ($MODE): world, bridge on $BRIDGE, ${NL} agents here, $((N - NL)) on the other host$([ "$HAS_LEADER" = yes ] && echo ", leader") → $OUT" >&2
else
    echo "spawn.sh: run '$RUN' ($MODE): world, ${N} agents$([ "$HAS_LEADER" = yes ] && echo ", leader") → $OUT" >&2
fi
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
for id in $LOCAL_IDS; do
    "${DETACH[@]}" "$BIN/agent" --run "$RUN" --id "$id" >"$LOGS/agent-$id.log" 2>&1 &
    CHILD_PIDS+=($!); disown $!
done
if [ -n "$REMOTE" ]; then
    # this host's bridge stands in, on the world's services, for the robots
    # whose agents say hello on the other host
    "${DETACH[@]}" "$BIN/bridge" world --run "$RUN" --listen "$BRIDGE" >"$LOGS/bridge-world.log" 2>&1 &
    CHILD_PIDS+=($!); disown $!
    ids_arg="$(tr ' ' ',' <<<"$REMOTE_IDS")"
    if [ -n "$HOST" ]; then
        # its own registry (its own /tmp): not this host's FLOCK_RUNTIME_DIR
        "${DETACH[@]}" env -u FLOCK_RUNTIME_DIR "$ROOT/scripts/emulate-host.sh" exec "$HOST" \
            "$ROOT/scripts/remote.sh" --run "$RUN" --connect "$BRIDGE" --ids "$ids_arg" --no-build \
            >"$LOGS/remote.log" 2>&1 &
        CHILD_PIDS+=($!); disown $!
    else
        connect="$BRIDGE"
        [[ "$connect" =~ ^([a-z]+)/(0\.0\.0\.0|\[::\]):([0-9]+)$ ]] &&
            connect="${BASH_REMATCH[1]}/<this host's address>:${BASH_REMATCH[3]}"
        prof=""; [ "$PROFILE" = release ] || prof="FLOCK_PROFILE=$PROFILE "
        echo "spawn.sh: now, on the other host (same sources; the world waits for the agents for its --startup-timeout, 60 s by default):" >&2
        echo "  ${prof}scripts/remote.sh --run $RUN --connect $connect --ids $ids_arg" >&2
    fi
fi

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
