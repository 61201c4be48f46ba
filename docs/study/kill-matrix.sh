#!/usr/bin/env bash
# The kill matrix of docs/study.md: realtime ch. 5, 6 and 7 runs (20 s, the
# shipped files, the default lost policy) with one agent killed (SIGKILL) at
# 1, 3, 6 or 10 s, or three agents (2, 5, 8) at once, without and with a
# restart 0.5 s later. One try per cell; prints a Markdown table.
#
#   docs/study/kill-matrix.sh OUT [BIN]
#
# OUT: a folder for the runs (one sub-folder per cell). BIN: the folder of
# the release binaries world, agent, leader (default target/release; build
# them with `cargo build --release --bins`).
set -uo pipefail
cd "$(dirname "$0")/../.."
OUT="${1:?usage: kill-matrix.sh OUT [BIN]}"
BIN="${2:-target/release}"
mkdir -p "$OUT"

# waits until the run's simulated time (metrics.csv's last row) reaches $2 s
wait_sim_time() {
    local dir="$1" t="$2" world="$3"
    for _ in $(seq 1 600); do
        kill -0 "$world" 2>/dev/null || return 1
        local last
        last="$(tail -n 1 "$dir/metrics.csv" 2>/dev/null | cut -d, -f1)"
        if [ -n "$last" ] && awk -v a="$last" -v b="$t" 'BEGIN { exit !(a + 0 >= b + 0) }' 2>/dev/null; then
            return 0
        fi
        sleep 0.05
    done
    return 1
}

# one cell: scenario $1, kill time $2, ids "$3", restart yes/no $4
cell() {
    local c="$1" at="$2" ids="$3" restart="$4"
    local run="km-$c-${at}s-${ids// /_}-$restart-$$"
    local dir="$OUT/$run" scen="$OUT/$run.toml"
    # the shipped file, 20 s
    sed 's/^duration *=.*/duration = 20.0/' "scenarios/thesis-ch$c.toml" >"$scen"
    mkdir -p "$dir.logs"
    "$BIN/world" run "$scen" --mode realtime --run "$run" --out "$dir" >"$dir.logs/world.log" 2>&1 &
    local world=$!
    sleep 0.5
    declare -A pid=()
    if [ "$("$BIN/world" info "$scen" --has-leader)" = yes ]; then
        setsid "$BIN/leader" --run "$run" --scenario "$scen" >"$dir.logs/leader.log" 2>&1 &
        disown $!
    fi
    for id in $("$BIN/world" info "$scen" --ids); do
        setsid "$BIN/agent" --run "$run" --id "$id" >"$dir.logs/agent-$id.log" 2>&1 &
        pid[$id]=$!
        disown $!
    done
    if wait_sim_time "$dir" "$at" "$world"; then
        for id in $ids; do kill -KILL "${pid[$id]}" 2>/dev/null; done
        if [ "$restart" = yes ]; then
            sleep 0.5
            for id in $ids; do
                setsid "$BIN/agent" --run "$run" --id "$id" >>"$dir.logs/agent-$id.log" 2>&1 &
                disown $!
            done
        fi
    fi
    wait "$world"
    local rc=$?
    local s="$dir/summary.json"
    python3 - "$s" "$rc" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
rc = sys.argv[2]
ev = s.get("events", {})
lost = sum(v for k, v in ev.items() if k.endswith("_lost") or k.endswith("_unresponsive"))
back = sum(v for k, v in ev.items() if k.endswith("_rejoined"))
state = "completed" if rc == "0" and s["completed"] and not s["diverged"] else f"exit {rc}" + (", diverged" if s["diverged"] else "")
p = s.get("processes") or {}
print(f"{state}, C min {s['min_connectivity']:.3g}, {s['collisions']} collisions, "
      f"{lost} lost / {back} back, {p.get('deadline_misses', '?')} misses")
EOF
    # the agents and the leader end with the world; make sure
    sleep 0.5
    pkill -KILL -f -- "--run $run( |$)" 2>/dev/null
    "$BIN/world" clean --run "$run" >/dev/null 2>&1
}

echo "| scenario | kill at | one agent (id) | one agent, restarted 0.5 s later | three agents (2, 5, 8) | three agents, restarted |"
echo "|---|--:|---|---|---|---|"
declare -A one=([1]=1 [3]=4 [6]=7 [10]=10)
for c in 5 6 7; do
    for at in 1 3 6 10; do
        id="${one[$at]}"
        a="$(cell "$c" "$at" "$id" no)"
        b="$(cell "$c" "$at" "$id" yes)"
        d="$(cell "$c" "$at" "2 5 8" no)"
        e="$(cell "$c" "$at" "2 5 8" yes)"
        echo "| ch. $c | $at s | (id $id) $a | $b | $d | $e |"
    done
done
