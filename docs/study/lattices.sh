#!/usr/bin/env bash
# The generated lattices of docs/study.md: leader and obstacle lattices of
# 49, 100 and 1000 robots (and with 3 obstacles), 20 s in-process; prints a
# Markdown table of what each run's summary.json says.
#
#   docs/study/lattices.sh OUT [WORLD]
set -uo pipefail
cd "$(dirname "$0")/../.."
OUT="${1:?usage: lattices.sh OUT [WORLD]}"
W="${2:-target/release/world}"
mkdir -p "$OUT"
one() {
    local alg="$1" n="$2" extra="$3" name="$1-$2${3:+-obst}"
    "$W" generate --n "$n" --seed 1 --algorithm "$alg" $extra --out "$OUT/$name.toml" >/dev/null
    "$W" run "$OUT/$name.toml" --in-process --log-format bincode --log-every 10 \
        --out "$OUT/$name" --force >/dev/null 2>"$OUT/$name.err"
    local rc=$?
    python3 - "$OUT/$name/summary.json" "$rc" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
state = "completed" if sys.argv[2] == "0" and s["completed"] else f"exit {sys.argv[2]}" + (", diverged" if s["diverged"] else "")
print(f"{state}, {s['collisions']} collisions, C min {s['min_connectivity']:.3g}", end="")
PY
}
echo "| lattice | N = 49 | N = 100 | N = 1000 |"
echo "|---|---|---|---|"
for row in "leader:" "obstacle:" "obstacle:--obstacles 3"; do
    alg="${row%%:*}" extra="${row#*:}"
    printf "| %s%s |" "$alg" "${extra:+ + 3 obstacles}"
    for n in 49 100 1000; do printf " %s |" "$(one "$alg" "$n" "$extra")"; done
    echo
done
