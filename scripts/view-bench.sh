#!/usr/bin/env bash
# The cost of the live view to a realtime flock: N agents (default 100) for
# S seconds (default 10), R times (default 2) each without and with --view,
# in turn: without --view; with it and a client of the live stream that
# never reads (a stalled browser); with it, that client, and a headless
# Chromium drawing the page on the same 2 cores. Prints the deadline-miss
# rates side by side.
#
#   scripts/view-bench.sh [N] [S] [R]
#
# Environment: FLOCK_PROFILE=release (default) or debug; VIEW_PORT (18765).
set -uo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
N="${1:-100}" S="${2:-10}" R="${3:-2}"
PORT="${VIEW_PORT:-18765}"
BIN="$ROOT/target/${FLOCK_PROFILE:-release}"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/view-bench-XXXXXX")"
CHROME_PID=""
cleanup() {
    [ -n "$CHROME_PID" ] && kill "$CHROME_PID" 2>/dev/null
    rm -rf "$WORK"
}
trap cleanup EXIT

case "${FLOCK_PROFILE:-release}" in release) FLAGS=(--release) ;; *) FLAGS=() ;; esac
(cd "$ROOT" && cargo build -q "${FLAGS[@]}" -p flock-world -p flock-agent -p flock-leader --bins) || exit 1
"$BIN/world" generate --n "$N" --duration "$S" --out "$WORK/flock.toml" >/dev/null || exit 1

# the rate of one run: deadline_miss_rate of its summary, in percent
rate() {
    python3 -c "import json,sys; p=json.load(open(sys.argv[1]))['processes']; print('%.3f' % (100*p['deadline_miss_rate']))" "$1/summary.json"
}

# a client that asks for the live stream and never reads, once the world serves
stalled_client() {
    for _ in $(seq 100); do
        if { exec 7<>"/dev/tcp/127.0.0.1/$PORT"; } 2>/dev/null; then
            printf 'GET /live HTTP/1.1\r\nHost: x\r\n\r\n' >&7
            sleep "$((S + 30))"
            return
        fi
        sleep 0.2
    done
}

run_one() { # <out> <browser: yes/no> [world options]
    local out="$1" browser="$2"
    shift 2
    if [ $# -gt 0 ]; then
        stalled_client &
        local stall=$!
    fi
    if [ "$browser" = yes ]; then
        (sleep 3; exec chromium --headless=new --no-sandbox --disable-gpu --disable-dev-shm-usage \
            --no-first-run --user-data-dir="$WORK/chromium" --remote-debugging-port=0 \
            "http://127.0.0.1:$PORT/" >/dev/null 2>&1) &
        CHROME_PID=$!
    fi
    FLOCK_PROFILE="${FLOCK_PROFILE:-release}" "$ROOT/scripts/spawn.sh" "$WORK/flock.toml" \
        --mode realtime --out "$out" --run "vb-$$" -- --quiet "$@" >/dev/null 2>"$out.log"
    [ $# -gt 0 ] && { kill "$stall" 2>/dev/null; wait "$stall" 2>/dev/null; }
    if [ -n "$CHROME_PID" ]; then
        kill "$CHROME_PID" 2>/dev/null
        wait "$CHROME_PID" 2>/dev/null
        CHROME_PID=""
    fi
    printf '%s\n' "$(rate "$out")"
}

echo "realtime flock of $N agents, $S s, $(nproc) cores; deadline-miss rate (% of agent-steps)"
echo
echo "| round | without --view | --view, a stalled client | --view, Chromium on this machine + a stalled client |"
echo "|---:|---:|---:|---:|"
for r in $(seq "$R"); do
    a=$(run_one "$WORK/plain-$r" no)
    b=$(run_one "$WORK/stall-$r" no --view "127.0.0.1:$PORT")
    c=$(run_one "$WORK/view-$r" yes --view "127.0.0.1:$PORT")
    echo "| $r | $a % | $b % | $c % |"
done
