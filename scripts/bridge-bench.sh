#!/usr/bin/env bash
# The bridge's benchmark (issue 15), in one invocation: a flock with its
# agents on this host against the same flock with its agents on a second,
# emulated host (scripts/emulate-host.sh) behind the two Zenoh bridges.
#
#   sudo scripts/bridge-bench.sh [OPTIONS]
#
#   lockstep   steps/s, all N agents here, then all N on the second host;
#              R pairs (one host, two hosts, alternated), medians and the
#              median of the pairs' two-host/one-host ratios
#   realtime   10 ms period: round trip p50/p99 (latency.json, run) and the
#              share of steps with a deadline miss, same pairing; for the
#              two-host runs the hops' p50/p99 too
#   largest    the largest flock that holds the 10 ms period with its agents
#              half here, half on the second host (N increasing, stopping at
#              the first that fails), and the same with all of them here.
#              Holds: completed, at most --miss-limit % of steps with a
#              deadline miss, no agent lost or unresponsive
#
# Options:
#   --ns LIST            N of the lockstep and realtime pairs [default: 10,100]
#   --steps S            lockstep steps per run [default: 500]
#   --seconds S          realtime seconds per run (10 ms steps) [default: 5]
#   --reps R             pairs per N [default: 3]
#   --search LIST        N of the largest-flock search [default: 10,20,40,60,80,100,150,200]
#   --search-seconds S   realtime seconds per search run [default: 5]
#   --miss-limit PCT     most steps with a miss that still holds, % [default: 1]
#   --window W           the world's dispatch window in every run (`world run
#                        --window`: all, or a count) [default: the world's own]
#   --only WHAT          lockstep, realtime or largest (repeatable; default: all three)
#   --out FILE           the raw figures, one CSV row per run [default: /tmp/bridge-bench-<time>.csv]
#   --keep               keep the work folder (every run's output) and say where
#   -h, --help           this text
#
# Needs root (network and mount namespaces: `scripts/emulate-host.sh check`)
# and jq. Builds the release binaries once. Takes the emulated host down and
# kills every process it started when it ends, also on Ctrl-C.
set -uo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="$ROOT/target/release"
EMU="$ROOT/scripts/emulate-host.sh"
ME="bridge-bench.sh"

usage() { sed -n '2,37p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-2}"; }
die() { echo "$ME: $1" >&2; exit "${2:-2}"; }

NS="10,100" STEPS=500 SECS=5 REPS=3 SEARCH="10,20,40,60,80,100,150,200" SEARCH_SECS=5
MISS_LIMIT=1 OUT="" KEEP=0 ONLY="" WINDOW=""
while [ $# -gt 0 ]; do
    case "$1" in
        -h|--help) usage 0 ;;
        --ns) NS="${2:-}"; shift ;;
        --steps) STEPS="${2:-}"; shift ;;
        --seconds) SECS="${2:-}"; shift ;;
        --reps) REPS="${2:-}"; shift ;;
        --search) SEARCH="${2:-}"; shift ;;
        --search-seconds) SEARCH_SECS="${2:-}"; shift ;;
        --miss-limit) MISS_LIMIT="${2:-}"; shift ;;
        --only) case "${2:-}" in lockstep|realtime|largest) ONLY="$ONLY ${2}" ;;
                    *) die "--only: say lockstep, realtime or largest" ;; esac; shift ;;
        --window) WINDOW="${2:-}"; shift ;;
        --out) OUT="${2:-}"; shift ;;
        --keep) KEEP=1 ;;
        *) echo "$ME: unknown option '$1'" >&2; usage ;;
    esac
    shift
done
[ -n "$ONLY" ] || ONLY=" lockstep realtime largest"
want() { [[ "$ONLY" == *" $1"* ]]; }
is_list() { [[ "$1" =~ ^[0-9]+(,[0-9]+)*$ ]]; }
is_int() { [[ "$1" =~ ^[1-9][0-9]*$ ]]; }
is_pos() { awk -v s="$1" 'BEGIN { exit !(s + 0 == s && s > 0) }'; }
is_list "$NS" || die "--ns: a comma-separated list of agent counts, e.g. 10,100"
is_list "$SEARCH" || die "--search: a comma-separated list of agent counts, e.g. 10,20,40"
for n in ${NS//,/ } ${SEARCH//,/ }; do [ "$n" -ge 2 ] || die "agent counts must be at least 2 (got $n)"; done
is_int "$STEPS" || die "--steps: a whole number of steps > 0"
is_int "$REPS" || die "--reps: a whole number > 0"
is_pos "$SECS" || die "--seconds: a number of seconds > 0"
is_pos "$SEARCH_SECS" || die "--search-seconds: a number of seconds > 0"
awk -v s="$MISS_LIMIT" 'BEGIN { exit !(s + 0 == s && s >= 0 && s <= 100) }' \
    || die "--miss-limit: a percentage, 0 to 100"
[ -z "$WINDOW" ] || [ "$WINDOW" = all ] || is_int "$WINDOW" || die "--window: all, or a count > 0"
WINDOW_ARGS=()
[ -z "$WINDOW" ] || WINDOW_ARGS=(--window "$WINDOW")

# --- can this machine run it at all? -----------------------------------
if ! why="$("$EMU" check 2>&1)"; then
    die "cannot run: this machine cannot emulate a second host (${why:-emulate-host.sh check failed}); run it as root where network namespaces can be made" 1
fi
command -v jq >/dev/null || die "cannot run: it reads summary.json and latency.json with jq, and there is no jq" 1

echo "$ME: building the release binaries (world, agent, leader, bridge)…" >&2
(cd "$ROOT" && cargo build --release -q -p flock-world -p flock-agent -p flock-leader -p flock-bridge) \
    || die "build failed" 1

# --- what it made, taken down on exit ---------------------------------
WORK="$(mktemp -d "${TMPDIR:-/tmp}/flock-bridge-bench-XXXXXX")"
[ -n "$OUT" ] || OUT="${TMPDIR:-/tmp}/bridge-bench-$(date -u +%Y%m%dT%H%M%S).csv"
HOST="bb$(($$ % 100000))"
HOST_UP=0
PIDS=()
RUNS=()

stop_pids() {
    local p alive=()
    for p in "$@"; do kill -0 "$p" 2>/dev/null && { kill -TERM "$p" 2>/dev/null; alive+=("$p"); }; done
    [ ${#alive[@]} -gt 0 ] || return 0
    for _ in $(seq 30); do
        local left=0
        for p in "${alive[@]}"; do kill -0 "$p" 2>/dev/null && left=1; done
        [ "$left" = 0 ] && break
        sleep 0.1
    done
    for p in "${alive[@]}"; do kill -KILL "$p" 2>/dev/null; done
    for p in "${alive[@]}"; do wait "$p" 2>/dev/null; done
}

cleanup() {
    trap - EXIT INT TERM
    stop_pids "${PIDS[@]}"
    [ "$HOST_UP" = 1 ] && "$EMU" down "$HOST"
    local r
    for r in "${RUNS[@]}"; do "$BIN/world" clean --run "$r" >/dev/null 2>&1; done
    if [ "$KEEP" = 1 ]; then
        echo "$ME: kept the runs' folders in $WORK" >&2
    else
        rm -rf "$WORK"
    fi
}
trap cleanup EXIT
trap 'echo "$ME: interrupted; cleaning up" >&2; exit 130' INT TERM

read -r HERE THERE < <("$EMU" up "$HOST") || die "emulate-host.sh up $HOST failed" 1
HOST_UP=1
[ -n "${THERE:-}" ] || die "emulate-host.sh up $HOST printed no addresses" 1

PORT=17447
SEGS="world_to_bridge bridges_round_trip bridge_to_agent agent_to_bridge bridge_to_world"
{
    printf 'bench,placement,n,rep,exit,completed,steps,wall_s,steps_per_s,startup_s,rt_p50_us,rt_p99_us,miss_steps_pct,deadline_misses,lost'
    for s in $SEGS; do printf ',%s_p50_us,%s_p99_us' "$s" "$s"; done
    printf '\n'
} >"$OUT" || die "cannot write --out $OUT" 1

# track PID: a process of the current run (run_flock's `mine`), stopped on exit
track() { mine+=("$1"); PIDS+=("$1"); }

# run_flock BENCH MODE N PLACEMENT REP SIM_SECONDS: one flock, its agents
# here (one), on the second host (two) or the higher half there (split);
# appends its CSV row and sets ROW to it.
run_flock() {
    local bench="$1" mode="$2" n="$3" place="$4" rep="$5" secs="$6"
    local tag="$bench-$place-$n-$rep" run="bb$$-${#RUNS[@]}"
    local dir="$WORK/$tag" scen="$WORK/lattice-$n-$secs.toml"
    RUNS+=("$run")
    mkdir -p "$dir"
    [ -e "$scen" ] || "$BIN/world" generate --n "$n" --duration "$secs" --seed 1 --out "$scen" >/dev/null \
        || die "world generate --n $n failed" 1
    local first_remote=$((n + 1))
    case "$place" in two) first_remote=1 ;; split) first_remote=$((n / 2 + 1)) ;; esac
    local mine=()
    "$BIN/world" run "$scen" --mode "$mode" --run "$run" --quiet --force --startup-timeout 120 \
        "${WINDOW_ARGS[@]}" --out "$dir/out" >"$dir/world.log" 2>&1 &
    local world=$!
    track "$world"
    if [ "$first_remote" -le "$n" ]; then
        # the bridges once the world is registered and has had 2 s to make
        # its services: before f96579a, `bridge world` gave a robot up for
        # good when the world's services for it were not there within 2 s
        # of its hello (1-2 of 100 robots under load); kept so that older
        # bridges can be measured too
        local t=0
        while ! "$BIN/world" runs --run "$run" >/dev/null 2>&1 && kill -0 "$world" 2>/dev/null \
            && [ "$t" -lt 600 ]; do sleep 0.1; t=$((t + 1)); done
        sleep 2
        PORT=$((PORT + 1))
        "$BIN/bridge" world --run "$run" --listen "tcp/$HERE:$PORT" >"$dir/bridge-world.log" 2>&1 &
        track $!
        "$EMU" exec "$HOST" "$BIN/bridge" remote --run "$run" --connect "tcp/$HERE:$PORT" \
            >"$dir/bridge-remote.log" 2>&1 &
        track $!
    fi
    local i
    for i in $(seq 1 "$n"); do
        if [ "$i" -lt "$first_remote" ]; then
            "$BIN/agent" --run "$run" --id "$i" --wait-world 120 >>"$dir/agents.log" 2>&1 &
        else
            "$EMU" exec "$HOST" "$BIN/agent" --run "$run" --id "$i" --wait-world 120 \
                >>"$dir/agents.log" 2>&1 &
        fi
        track $!
    done
    # the world: at most its startup, its steps at 1 step/s… bounded anyway
    local limit=$((600 + ${secs%.*} * 2)) t=0
    while kill -0 "$world" 2>/dev/null && [ "$t" -lt $((limit * 10)) ]; do sleep 0.1; t=$((t + 1)); done
    kill -0 "$world" 2>/dev/null && echo "$ME: $tag: the world ran over ${limit} s; stopped" >&2
    local code=0
    if kill -0 "$world" 2>/dev/null; then stop_pids "$world"; code=124; else wait "$world"; code=$?; fi
    # the others end with the world; those that do not within 20 s are stopped
    t=0
    while [ "$t" -lt 200 ]; do
        local left=0 p
        for p in "${mine[@]}"; do kill -0 "$p" 2>/dev/null && { left=1; break; }; done
        [ "$left" = 0 ] && break
        sleep 0.1; t=$((t + 1))
    done
    stop_pids "${mine[@]}"
    PIDS=()
    ROW="$(row "$bench" "$place" "$n" "$rep" "$code" "$dir/out")"
    echo "$ROW" >>"$OUT"
    [ "$code" = 0 ] || echo "$ME: $tag: world exit $code (see $dir/world.log)" >&2
}

# row BENCH PLACE N REP EXIT OUTDIR: the run's CSV row from its summary and latency report
row() {
    local sum="$6/summary.json" lat="$6/latency.json"
    [ -s "$sum" ] || sum=/dev/null
    [ -s "$lat" ] || lat=/dev/null
    jq -nr --arg b "$1" --arg p "$2" --arg n "$3" --arg r "$4" --arg e "$5" --arg segs "$SEGS" \
        --slurpfile s "$sum" --slurpfile l "$lat" '
        ($s[0] // {}) as $s | ($l[0] // {}) as $l | ($s.processes // {}) as $pr |
        def num: if . == null then "" else (. * 1000 | round / 1000 | tostring) end;
        [$b, $p, $n, $r, $e,
         ($s.completed // false | tostring),
         ($s.steps_logged | num), ($s.wall_seconds | num),
         (if ($s.wall_seconds // 0) > 0 then $s.steps_logged / $s.wall_seconds else null end | num),
         ($pr.startup_seconds | num),
         ($l.run.round_trip.p50_us | num), ($l.run.round_trip.p99_us | num),
         (if ($l.steps // 0) > 0 then 100 * ($l.steps - $l.steps_meeting_deadline) / $l.steps
          else null end | num),
         ($pr.deadline_misses | num),
         ((($s.events // {}) | (.agent_lost // 0) + (.agent_unresponsive // 0))
          + (($pr.never_controlled // []) | length) | tostring)]
        + [($segs | split(" "))[] as $g | ($l.run[$g].p50_us | num), ($l.run[$g].p99_us | num)]
        | join(",")'
}

# --- the tables ---------------------------------------------------------
# col NAME: the column's index in the CSV
col() { head -1 "$OUT" | tr , '\n' | grep -nx "$1" | cut -d: -f1; }
# med BENCH PLACE N COLUMN: the median of that column over the reps
med() {
    local c; c="$(col "$4")"
    awk -F, -v b="$1" -v p="$2" -v n="$3" -v c="$c" '$1 == b && $2 == p && $3 == n && $c != "" { print $c }' "$OUT" \
        | sort -g | awk '{ v[NR] = $1 } END { if (NR == 0) print "-"; else if (NR % 2) print v[(NR + 1) / 2]; else print (v[NR / 2] + v[NR / 2 + 1]) / 2 }'
}
# ratio BENCH N COLUMN: the median over the pairs of two-host / one-host
ratio() {
    local c; c="$(col "$3")"
    awk -F, -v b="$1" -v n="$2" -v c="$c" '$1 == b && $3 == n && $c != "" { v[$2, $4] = $c; r[$4] = 1 }
        END { for (k in r) if ((("one", k) in v) && (("two", k) in v) && v["one", k] > 0) print v["two", k] / v["one", k] }' "$OUT" \
        | sort -g | awk '{ v[NR] = $1 } END { if (NR == 0) print "-"; else if (NR % 2) printf "%.3f\n", v[(NR + 1) / 2]; else printf "%.3f\n", (v[NR / 2] + v[NR / 2 + 1]) / 2 }'
}
failed_runs() { awk -F, -v b="$1" -v p="$2" -v n="$3" '$1 == b && $2 == p && $3 == n && ($5 != 0 || $6 != "true")' "$OUT" | wc -l; }

loadavg() { cut -d' ' -f1-3 /proc/loadavg; }
echo "machine: $(nproc) cores, $(uname -r); emulated host $HOST at $THERE (this host $HERE)"
echo "load average before: $(loadavg)"
echo "raw figures: $OUT"
echo "dispatch window: ${WINDOW:-as world run chooses (4 in realtime runs of up to 100 agents, all otherwise)}"

if want lockstep; then
    for n in ${NS//,/ }; do
        for r in $(seq 1 "$REPS"); do
            echo "$ME: lockstep N=$n pair $r/$REPS…" >&2
            run_flock lockstep lockstep "$n" one "$r" "$(awk -v s="$STEPS" 'BEGIN { print s * 0.01 }')"
            run_flock lockstep lockstep "$n" two "$r" "$(awk -v s="$STEPS" 'BEGIN { print s * 0.01 }')"
        done
    done
fi
if want realtime; then
    for n in ${NS//,/ }; do
        for r in $(seq 1 "$REPS"); do
            echo "$ME: realtime N=$n pair $r/$REPS…" >&2
            run_flock realtime realtime "$n" one "$r" "$SECS"
            run_flock realtime realtime "$n" two "$r" "$SECS"
        done
    done
fi
# holds: the last row completed, missed at most MISS_LIMIT % of steps, lost none
holds() {
    awk -F, -v lim="$MISS_LIMIT" -v mc="$(col miss_steps_pct)" -v lc="$(col lost)" \
        'END { exit !($5 == 0 && $6 == "true" && $mc != "" && $mc <= lim && $lc == 0) }' <<<"$ROW"
}
declare -A LARGEST
if want largest; then
    for place in split one; do
        LARGEST[$place]="none"
        for n in ${SEARCH//,/ }; do
            echo "$ME: largest flock, $place, N=$n…" >&2
            run_flock largest realtime "$n" "$place" 1 "$SEARCH_SECS"
            if holds; then LARGEST[$place]="$n"; else break; fi
        done
    done
fi
echo "load average after: $(loadavg)"
echo

f() { printf '%s' "${1:--}"; }
if want lockstep; then
    echo "lockstep, $STEPS steps per run, medians of $REPS pairs (one host, then all agents on the second host)"
    printf '%5s %16s %17s %20s %10s %10s %8s\n' N "one host steps/s" "two hosts steps/s" "two/one (pair med.)" "rt p50 µs" "two p50 µs" failed
    for n in ${NS//,/ }; do
        printf '%5s %16.0f %17.0f %20s %10s %10s %8s\n' "$n" "$(med lockstep one "$n" steps_per_s)" \
            "$(med lockstep two "$n" steps_per_s)" "$(ratio lockstep "$n" steps_per_s)" \
            "$(med lockstep one "$n" rt_p50_us)" "$(med lockstep two "$n" rt_p50_us)" \
            "$(( $(failed_runs lockstep one "$n") + $(failed_runs lockstep two "$n") ))"
    done 2>/dev/null
    echo
fi
if want realtime; then
    echo "realtime, 10 ms period, $SECS s per run, medians of $REPS pairs (round trip: latency.json's run figures)"
    printf '%5s %-10s %11s %11s %16s %8s %6s\n' N agents "rt p50 µs" "rt p99 µs" "steps w/ miss %" lost failed
    for n in ${NS//,/ }; do
        for place in one two; do
            printf '%5s %-10s %11s %11s %16s %8s %6s\n' "$n" "$( [ $place = one ] && echo "one host" || echo "2nd host")" \
                "$(med realtime $place "$n" rt_p50_us)" "$(med realtime $place "$n" rt_p99_us)" \
                "$(med realtime $place "$n" miss_steps_pct)" "$(med realtime $place "$n" lost)" \
                "$(failed_runs realtime $place "$n")"
        done
        printf '%5s %-10s %11s %11s   (median over the pairs of two-host / one-host)\n' "$n" "ratio" \
            "$(ratio realtime "$n" rt_p50_us)" "$(ratio realtime "$n" rt_p99_us)"
    done
    echo
    echo "realtime, all agents on the second host: the hops (latency.json's run figures, medians of $REPS)"
    printf '%5s' N; for s in $SEGS; do printf ' %27s' "$s p50/p99 µs"; done; printf '\n'
    for n in ${NS//,/ }; do
        printf '%5s' "$n"
        for s in $SEGS; do printf ' %27s' "$(med realtime two "$n" "${s}_p50_us") / $(med realtime two "$n" "${s}_p99_us")"; done
        printf '\n'
    done
    echo
fi
if want largest; then
    echo "largest flock that holds a 10 ms period ($SEARCH_SECS s per run; holds: completed, ≤ $MISS_LIMIT % of steps with a deadline miss, no agent lost or unresponsive)"
    printf '%-26s %5s %11s %11s %16s %5s %6s\n' agents N "rt p50 µs" "rt p99 µs" "steps w/ miss %" lost holds
    for place in split one; do
        awk -F, -v p="$place" -v lim="$MISS_LIMIT" -v mc="$(col miss_steps_pct)" -v lc="$(col lost)" \
            -v c50="$(col rt_p50_us)" -v c99="$(col rt_p99_us)" '
            $1 == "largest" && $2 == p {
                ok = ($5 == 0 && $6 == "true" && $mc != "" && $mc <= lim && $lc == 0) ? "yes" : "no"
                printf "%-26s %5s %11s %11s %16s %5s %6s\n", (p == "split" ? "half here, half 2nd host" : "all on one host"), $3, $c50, $c99, ($mc == "" ? "-" : $mc), $lc, ok
            }' "$OUT"
    done
    echo "largest that holds: split over two hosts $(f "${LARGEST[split]:-}"), all on one host $(f "${LARGEST[one]:-}") (of ${SEARCH//,/, })"
fi
