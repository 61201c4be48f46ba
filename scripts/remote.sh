#!/usr/bin/env bash
# The other host's half of a flock split over two hosts (the world's host
# runs `scripts/spawn.sh … --bridge <endpoint> --remote <ids>`, which prints
# this command): this host's bridge (`bridge remote`) and one agent per
# robot of <ids>; waits until the bridge ends (the run is over), then stops
# the agents; on Ctrl-C or SIGTERM stops everything it started. Leaves no
# process behind.
#
#   scripts/remote.sh --run <name> --connect <endpoint> --ids <ids> [--logs <dir>] [--no-build] [-- <bridge options>]
#
# <ids>: a range a-b, a comma list, or a mix (1-3,7). <bridge options>: those
# of `bridge remote --help` (--mode, --lease-ms, --zenoh-config, …).
# --logs <dir>: the bridge's and each agent's output in files there
# (default: on this script's stderr). --no-build: use the binaries as built.
# The agents run with --wait: they outlive a bridge that dies, and serve the
# next one (restart this script's bridge by hand: `bridge remote …`).
#
# Environment: FLOCK_PROFILE=release (default) or debug selects the build.
set -uo pipefail
. "$(dirname "$0")/_common.sh"

usage() {
    sed -n '2,18p' "$0" | sed 's/^# \{0,1\}//'
    exit "${1:-2}"
}
bad() { echo "remote.sh: $*" >&2; exit 2; }

RUN="" CONNECT="" IDS_SPEC="" LOGS="" BUILD=1 BRIDGE_OPTS=()
while [ $# -gt 0 ]; do
    case "$1" in
        --run) RUN="${2:-}"; shift 2 || bad "--run needs a value" ;;
        --run=*) RUN="${1#*=}"; shift ;;
        --connect) CONNECT="${2:-}"; shift 2 || bad "--connect needs an endpoint, e.g. tcp/10.0.0.1:7447" ;;
        --connect=*) CONNECT="${1#*=}"; shift ;;
        --ids) IDS_SPEC="${2:-}"; shift 2 || bad "--ids needs robot ids, e.g. 6-10" ;;
        --ids=*) IDS_SPEC="${1#*=}"; shift ;;
        --logs) LOGS="${2:-}"; shift 2 || bad "--logs needs a folder" ;;
        --logs=*) LOGS="${1#*=}"; shift ;;
        --no-build) BUILD=0; shift ;;
        -h|--help) usage 0 ;;
        --) shift; BRIDGE_OPTS=("$@"); break ;;
        *) echo "remote.sh: unknown argument $1" >&2; usage ;;
    esac
done
[ -n "$RUN" ] || bad "--run <name> is required (the run name spawn.sh printed)"
[ -n "$CONNECT" ] || bad "--connect <endpoint> is required (where the world's bridge listens, e.g. tcp/10.0.0.1:7447)"
IDS="$(expand_ids "$IDS_SPEC" 2>&1)" || bad "--ids: $IDS"
check_profile
if [ $BUILD -eq 1 ]; then
    if [ ! -x "$BIN/agent" ] || [ ! -x "$BIN/bridge" ]; then
        echo "remote.sh: building the $PROFILE binaries (the first build takes a few minutes)…" >&2
    fi
    build_bins flock-agent flock-bridge flock-world
fi
for b in agent bridge; do
    [ -x "$BIN/$b" ] || bad "no $BIN/$b (build it: cargo build -p flock-$b, or leave out --no-build)"
done
[ -z "$LOGS" ] || mkdir -p "$LOGS" || bad "cannot make the folder $LOGS"

# start NAME CMD…: CMD in the background, in a session of its own (Ctrl-C
# reaches this script, which stops them in order; setsid execs in place:
# $! is the process's own pid), its output in NAME.log or on stderr
DETACH=(); command -v setsid >/dev/null 2>&1 && DETACH=(setsid)
start() {
    local name="$1"; shift
    if [ -n "$LOGS" ]; then
        "${DETACH[@]}" "$@" >>"$LOGS/$name.log" 2>&1 &
    else
        "${DETACH[@]}" "$@" >&2 &
    fi
}

BRIDGE_PID="" AGENT_PIDS=()
stop_all() {
    local p
    for p in "${AGENT_PIDS[@]}" $BRIDGE_PID; do kill -TERM "$p" 2>/dev/null; done
    local deadline=$((SECONDS + 3))
    while [ $SECONDS -lt $deadline ]; do
        local alive=0
        for p in "${AGENT_PIDS[@]}" $BRIDGE_PID; do kill -0 "$p" 2>/dev/null && alive=1 && break; done
        [ $alive -eq 0 ] && break
        sleep 0.1
    done
    for p in "${AGENT_PIDS[@]}" $BRIDGE_PID; do kill -KILL "$p" 2>/dev/null; done
    wait 2>/dev/null
    # what killed processes left in this host's shared memory
    [ -x "$BIN/world" ] && "$BIN/world" clean --run "$RUN" >/dev/null 2>&1
}
STOPPING=0
on_signal() {
    STOPPING=1
    echo "remote.sh: stopping the bridge and the agents of run '$RUN'" >&2
    [ -n "$BRIDGE_PID" ] && kill -TERM "$BRIDGE_PID" 2>/dev/null
}
trap on_signal INT TERM

echo "remote.sh: run '$RUN': bridge connecting to $CONNECT, agents $IDS" >&2
start bridge-remote "$BIN/bridge" remote --run "$RUN" --connect "$CONNECT" "${BRIDGE_OPTS[@]}"
BRIDGE_PID=$!
for id in $IDS; do
    start "agent-$id" "$BIN/agent" --run "$RUN" --id "$id" --wait
    AGENT_PIDS+=($!)
done

# wait for the bridge: it ends when the run is over (a trapped signal
# interrupts `wait`: wait again)
rc=0
while :; do
    wait "$BRIDGE_PID"; rc=$?
    kill -0 "$BRIDGE_PID" 2>/dev/null || break
done
stop_all
if [ $STOPPING -eq 1 ]; then
    echo "remote.sh: stopped" >&2
    exit 0
fi
[ $rc -eq 0 ] && echo "remote.sh: the run is over" >&2
exit $rc
