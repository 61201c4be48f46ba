#!/usr/bin/env bash
# Random kills and restarts of the agents (and optionally the leader) of a
# running flock, at a chosen rate for a chosen time. Prints what it does.
#
#   scripts/chaos.sh [--run <name>] [--rate <kills per second>] [--duration <s>]
#                    [--restart-after <s>] [--leader] [--signal <SIG>] [--seed <n>]
#
# Defaults: your one running flock (never another user's), 1 kill/s for 10 s, restart 0.5 s
# after each kill, agents only, SIGKILL. Restarted processes end with the
# world, like the ones spawn.sh started.
set -uo pipefail
. "$(dirname "$0")/_common.sh"

RUN="" RATE=1 DURATION=10 RESTART=0.5 LEADER=0 SIG=KILL SEED=""
while [ $# -gt 0 ]; do
    case "$1" in
        --run) RUN="${2:-}"; shift 2 ;;
        --rate) RATE="${2:-}"; shift 2 ;;
        --duration) DURATION="${2:-}"; shift 2 ;;
        --restart-after) RESTART="${2:-}"; shift 2 ;;
        --leader) LEADER=1; shift ;;
        --signal) SIG="${2:-}"; shift 2 ;;
        --seed) SEED="${2:-}"; shift 2 ;;
        -h|--help) sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) echo "chaos.sh: unknown argument $1" >&2; exit 2 ;;
    esac
done
SIG="${SIG#SIG}"
kill -l "$SIG" >/dev/null 2>&1 || { echo "chaos.sh: unknown signal '$SIG'" >&2; exit 2; }
awk -v r="$RATE" 'BEGIN { exit !(r > 0) }' || { echo "chaos.sh: --rate must be > 0" >&2; exit 2; }
[ -n "$SEED" ] && RANDOM="$SEED"
[ -x "$BIN/world" ] || need_bins
RUN="$(pick_run "$RUN")" || exit 1
IDS=($("$BIN/world" runs --run "$RUN" --ids))
SCEN="$("$BIN/world" runs --run "$RUN" --scenario)"
HAS_LEADER="$("$BIN/world" runs --run "$RUN" --has-leader)"
PERIOD="$(awk -v r="$RATE" 'BEGIN { printf "%.3f", 1 / r }')"
echo "chaos.sh: run '$RUN', ${#IDS[@]} agents, one kill every ${PERIOD} s for ${DURATION} s"

kills=0 restarts=0 i=0
start="$(date +%s.%N)"
end=$(awk -v d="$DURATION" -v s="$start" 'BEGIN { printf "%.3f", s + d }')
# one kill at each start + i·period (an absolute schedule: the work of an
# iteration does not slow the rate down)
while awk -v e="$end" -v n="$(date +%s.%N)" 'BEGIN { exit !(n < e) }'; do
    "$BIN/world" runs --run "$RUN" >/dev/null 2>&1 || { echo "chaos.sh: the world of run '$RUN' has ended"; break; }
    if [ $LEADER -eq 1 ] && [ "$HAS_LEADER" = yes ] && [ $((RANDOM % (${#IDS[@]} + 1))) -eq 0 ]; then
        p="$(leader_pid "$RUN")"
        if [ -n "$p" ]; then
            kill -s "$SIG" "$p" && kills=$((kills + 1)) && echo "$(date +%T.%3N) killed the leader (pid $p)"
            ( sleep "$RESTART"
              "$BIN/leader" --run "$RUN" --scenario "$SCEN" --wait-world 5 >/dev/null 2>&1 &
              echo "$(date +%T.%3N) restarted the leader (pid $!)" ) &
            restarts=$((restarts + 1))
        fi
    else
        id="${IDS[RANDOM % ${#IDS[@]}]}"
        p="$(agent_pid "$RUN" "$id")"
        if [ -n "$p" ]; then
            kill -s "$SIG" "$p" && kills=$((kills + 1)) && echo "$(date +%T.%3N) killed agent $id (pid $p)"
            ( sleep "$RESTART"
              "$BIN/agent" --run "$RUN" --id "$id" --wait-world 5 >/dev/null 2>&1 &
              echo "$(date +%T.%3N) restarted agent $id (pid $!)" ) &
            restarts=$((restarts + 1))
        fi
    fi
    i=$((i + 1))
    pause=$(awk -v s="$start" -v p="$PERIOD" -v i="$i" -v n="$(date +%s.%N)" 'BEGIN { d = s + i * p - n; printf "%.3f", (d > 0 ? d : 0) }')
    sleep "$pause"
done
wait
echo "chaos.sh: $kills kills, $restarts restarts"
