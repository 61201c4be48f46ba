#!/usr/bin/env bash
# Kill one agent process of a running flock (a fault to inject).
#
#   scripts/kill-agent.sh [--run <name>] <id>|random [--signal <SIG>]
#
# Default: your one running flock (never another user's), SIGKILL. Kills
# the pid the world knows for that robot. Prints what it did.
set -uo pipefail
. "$(dirname "$0")/_common.sh"

RUN="" TARGET="" SIG="KILL"
while [ $# -gt 0 ]; do
    case "$1" in
        --run) RUN="${2:-}"; shift 2 ;;
        --signal) SIG="${2:-}"; shift 2 ;;
        -h|--help) sed -n '2,7p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        -*) echo "kill-agent.sh: unknown option $1" >&2; exit 2 ;;
        *) TARGET="$1"; shift ;;
    esac
done
[ -n "$TARGET" ] || { echo "kill-agent.sh: which agent? give an id or 'random'" >&2; exit 2; }
SIG="${SIG#SIG}"
kill -l "$SIG" >/dev/null 2>&1 || { echo "kill-agent.sh: unknown signal '$SIG'" >&2; exit 2; }
[ -x "$BIN/world" ] || need_bins
RUN="$(pick_run "$RUN")" || exit 1

if [ "$TARGET" = random ]; then
    live=()
    for id in $("$BIN/world" runs --run "$RUN" --ids); do
        p="$(agent_pid "$RUN" "$id")"
        [ -n "$p" ] && live+=("$id")
    done
    [ ${#live[@]} -gt 0 ] || { echo "kill-agent.sh: run '$RUN' has no live agent" >&2; exit 1; }
    TARGET="${live[RANDOM % ${#live[@]}]}"
fi
case "$TARGET" in (*[!0-9]*|'') echo "kill-agent.sh: '$TARGET' is not a robot id" >&2; exit 2 ;; esac
PID="$(agent_pid "$RUN" "$TARGET")"
[ -n "$PID" ] || { echo "kill-agent.sh: robot $TARGET of run '$RUN' has no live agent" >&2; exit 1; }
kill -s "$SIG" "$PID" || exit 1
echo "killed agent $TARGET of run '$RUN' (pid $PID) with SIG$SIG"
