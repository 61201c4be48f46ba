#!/usr/bin/env bash
# docs/study.md's chaos runs: scripts/chaos.sh (1 kill/s, restart 0.5 s
# later) for 30 s on a realtime run of each shipped scenario (40 s long,
# chaos from about 2 s on); one line per run.
#
#   docs/study/chaos-runs.sh OUT [BIN]
#
# BIN: the folder of release binaries (default target/release). chaos.sh
# uses the binaries of the repository it is in: with another BIN, copy
# scripts/ next to a target/release link to BIN (as ROOT below).
set -uo pipefail
cd "$(dirname "$0")/../.."
OUT="${1:?usage: chaos-runs.sh OUT [BIN]}"; BIN="$(cd "${2:-target/release}" && pwd)"
mkdir -p "$OUT"
ROOT="$OUT/root"; mkdir -p "$ROOT/target"; cp -r scripts "$ROOT/"; ln -sfn "$BIN" "$ROOT/target/release"
for c in 5 6 7; do
  run="chaos-$c-$$"; scen=$OUT/$run.toml; dir=$OUT/$run
  sed 's/^duration *=.*/duration = 40.0/' scenarios/thesis-ch$c.toml > $scen
  mkdir -p $dir.logs
  $BIN/world run $scen --mode realtime --run $run --out $dir > $dir.logs/world.log 2>&1 &
  world=$!
  sleep 0.5
  if [ "$($BIN/world info $scen --has-leader)" = yes ]; then setsid $BIN/leader --run $run --scenario $scen > $dir.logs/leader.log 2>&1 & disown $!; fi
  for id in $($BIN/world info $scen --ids); do setsid $BIN/agent --run $run --id $id > $dir.logs/agent-$id.log 2>&1 & disown $!; done
  sleep 2.5
  $ROOT/scripts/chaos.sh --run $run --duration 30 --rate 1 --restart-after 0.5 > $dir.logs/chaos.log 2>&1
  wait $world; rc=$?
  python3 - $dir/summary.json $rc $c $dir.logs/chaos.log <<'PY'
import json, sys
s = json.load(open(sys.argv[1])); rc = sys.argv[2]; ev = s.get("events", {})
kills = sum(1 for l in open(sys.argv[4]) if "kill" in l.lower())
print(f"ch. {sys.argv[3]}: exit {rc}, completed {s['completed']}, diverged {s['diverged'] is not None}, "
      f"collisions {s['collisions']}, C min {s['min_connectivity']:.3g}, lost {ev.get('agent_lost',0)}+{ev.get('agent_unresponsive',0)}, "
      f"rejoined {ev.get('agent_rejoined',0)}, misses {(s.get('processes') or {}).get('deadline_misses')}, chaos.log lines with 'kill': {kills}")
PY
  sleep 0.5; pkill -KILL -f -- "--run $run( |$)"; $BIN/world clean --run $run > /dev/null 2>&1
done
