#!/usr/bin/env bash
# The cost of the live view, three ways:
#
#   scripts/view-bench.sh [N] [S] [R]
#       a realtime flock of N agents (default 100) for S seconds (10), R
#       rounds (2) of three runs: without --view; with it and a client of
#       the live stream that never reads (a stalled browser); with it, that
#       client and a headless Chromium drawing the page on the same cores.
#   scripts/view-bench.sh pairs [N] [S] [P]
#       P rounds (default 3) of six realtime runs of N agents (100) for S
#       seconds (15), in turn: A without --view, B with --view and a headless
#       Chromium drawing the page; A, C with --view and a client that never
#       reads; A, D as B with Chromium at nice 19. Prints each run's
#       deadline-miss rate (its own summary.json), the differences to the A
#       just before, their medians, and for C that the run completed every
#       step on time.
#   scripts/view-bench.sh page [N] [S] [R]
#       the page itself at N robots (default 1000): an in-process run of a
#       generated N-robot lattice with --view, opened in headless Chromium
#       through the DevTools protocol (scripts/view_page_bench.py); after a
#       warm-up, S seconds (20) of what the page reports (flockView.stats()):
#       scene draws per second and their time, messages received per second,
#       the browser's frames per second, the renderer's main-thread busy
#       share. R rounds (1). WORLD=<binary> measures another build's page.
#
# Environment: FLOCK_PROFILE=release (default) or debug; VIEW_PORT (18765).
set -uo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
MODE=rounds
case "${1:-}" in pairs|page) MODE="$1"; shift ;; esac
PORT="${VIEW_PORT:-18765}"
BIN="$ROOT/target/${FLOCK_PROFILE:-release}"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/view-bench-XXXXXX")"
CHROME_PID="" WORLD_PID=""
cleanup() {
    [ -n "$CHROME_PID" ] && kill "$CHROME_PID" 2>/dev/null
    [ -n "$WORLD_PID" ] && kill -INT "$WORLD_PID" 2>/dev/null && wait "$WORLD_PID" 2>/dev/null
    rm -rf "$WORK"
}
trap cleanup EXIT

case "${FLOCK_PROFILE:-release}" in release) FLAGS=(--release) ;; *) FLAGS=() ;; esac
(cd "$ROOT" && cargo build -q "${FLAGS[@]}" -p flock-world -p flock-agent -p flock-leader --bins) || exit 1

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

# one realtime run into <out>; <client>: none, stalled, browser (Chromium
# and a stalled client), chromium (Chromium only), nice-chromium (Chromium
# at nice 19); with a client, --view
run_one() { # <out> <client>
    local out="$1" client="$2" stall="" view=()
    [ "$client" != none ] && view=(--view "127.0.0.1:$PORT")
    if [ "$client" = stalled ] || [ "$client" = browser ]; then
        stalled_client &
        stall=$!
    fi
    if [ "$client" = browser ] || [ "$client" = chromium ] || [ "$client" = nice-chromium ]; then
        local nice=0
        [ "$client" = nice-chromium ] && nice=19
        (sleep 3; exec nice -n "$nice" chromium --headless=new --no-sandbox --disable-gpu --disable-dev-shm-usage \
            --no-first-run --user-data-dir="$WORK/chromium" --remote-debugging-port=0 \
            "http://127.0.0.1:$PORT/" >/dev/null 2>&1) &
        CHROME_PID=$!
    fi
    FLOCK_PROFILE="${FLOCK_PROFILE:-release}" "$ROOT/scripts/spawn.sh" "$WORK/flock.toml" \
        --mode realtime --out "$out" --run "vb-$$" -- --quiet "${view[@]}" >/dev/null 2>"$out.log"
    [ -n "$stall" ] && { kill "$stall" 2>/dev/null; wait "$stall" 2>/dev/null; }
    if [ -n "$CHROME_PID" ]; then
        kill "$CHROME_PID" 2>/dev/null
        wait "$CHROME_PID" 2>/dev/null
        CHROME_PID=""
    fi
    printf '%s\n' "$(rate "$out")"
}

rounds() {
    N="${1:-100}" S="${2:-10}" R="${3:-2}"
    "$BIN/world" generate --n "$N" --duration "$S" --out "$WORK/flock.toml" >/dev/null || exit 1
    echo "realtime flock of $N agents, $S s, $(nproc) cores; deadline-miss rate (% of agent-steps)"
    echo
    echo "| round | without --view | --view, a stalled client | --view, Chromium on this machine + a stalled client |"
    echo "|---:|---:|---:|---:|"
    for r in $(seq "$R"); do
        a=$(run_one "$WORK/plain-$r" none)
        b=$(run_one "$WORK/stall-$r" stalled)
        c=$(run_one "$WORK/view-$r" browser)
        echo "| $r | $a % | $b % | $c % |"
    done
}

pairs() {
    N="${1:-100}" S="${2:-15}" P="${3:-3}"
    "$BIN/world" generate --n "$N" --duration "$S" --out "$WORK/flock.toml" >/dev/null || exit 1
    echo "realtime flock of $N agents (generated lattice), $S s per run, $(nproc) cores, load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
    echo "deadline-miss rate (% of agent-steps, each run's summary.json); each arm run right after its own A without --view:"
    echo "B --view + headless Chromium, C --view + a client that never reads, D --view + headless Chromium at nice 19"
    echo
    echo "| round | A | B (browser) | B − A | A | C (stalled) | C − A | A | D (browser, nice 19) | D − A | C: completed, steps, wall s |"
    echo "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"
    local all=()
    for r in $(seq "$P"); do
        a1=$(run_one "$WORK/a1-$r" none)
        b=$(run_one "$WORK/b-$r" chromium)
        a2=$(run_one "$WORK/a2-$r" none)
        c=$(run_one "$WORK/c-$r" stalled)
        a3=$(run_one "$WORK/a3-$r" none)
        d=$(run_one "$WORK/d-$r" nice-chromium)
        cs=$(python3 -c "import json,sys; s=json.load(open(sys.argv[1])); print('%s, %s, %.1f' % (s['completed'], s['steps_logged'], s['wall_seconds']))" "$WORK/c-$r/summary.json")
        all+=("$a1 $b $a2 $c $a3 $d")
        python3 -c "import sys; a1,b,a2,c,a3,d=map(float,sys.argv[1:7]); print('| %s | %.3f %% | %.3f %% | %+.3f | %.3f %% | %.3f %% | %+.3f | %.3f %% | %.3f %% | %+.3f | %s |' % (sys.argv[7],a1,b,b-a1,a2,c,c-a2,a3,d,d-a3,sys.argv[8]))" $a1 $b $a2 $c $a3 $d "$r" "$cs"
    done
    python3 - "${all[@]}" <<'EOF'
import statistics as st, sys
rows = [list(map(float, x.split())) for x in sys.argv[1:]]
a = [r[i] for r in rows for i in (0, 2, 4)]
def arm(name, i):
    x = [r[i] for r in rows]
    d = [r[i] - r[i - 1] for r in rows]
    return "%s %.3f %% (pair differences %s: median %+.3f points)" % (
        name, st.median(x), ", ".join("%+.3f" % v for v in d), st.median(d))
print()
print("medians: A %.3f %% (all %d runs); %s; %s; %s" % (
    st.median(a), len(a), arm("B", 1), arm("C", 3), arm("D", 5)))
EOF
}

page() {
    N="${1:-1000}" S="${2:-20}" R="${3:-1}"
    local world="${WORLD:-$BIN/world}"
    # long enough for the measurement at any speed: stopped once measured
    "$BIN/world" generate --n "$N" --duration 5000 --out "$WORK/page.toml" >/dev/null || exit 1
    echo "the live view of an in-process $N-robot lattice in headless Chromium (1280×800), $S s measured after 3 s, $(nproc) cores, load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
    echo
    echo "| round | messages/s | kB per message | scene draws/s | draw ms mean / p95 / max | browser frames/s | main thread busy | responsive |"
    echo "|---:|---:|---:|---:|---:|---:|---:|---|"
    for r in $(seq "$R"); do
        "$world" run --in-process "$WORK/page.toml" --out "$WORK/page-$r" --log-format compact \
            --log-every 1000 --quiet --view "127.0.0.1:$PORT" 2>"$WORK/page-$r.log" &
        WORLD_PID=$!
        json=$(python3 "$ROOT/scripts/view_page_bench.py" "http://127.0.0.1:$PORT/" --seconds "$S" \
            --profile "$WORK/chromium-page" --min-robots "$N") || { echo "the page benchmark failed" >&2; exit 1; }
        kill -INT "$WORLD_PID" 2>/dev/null
        wait "$WORLD_PID" 2>/dev/null
        WORLD_PID=""
        python3 - "$r" "$json" <<'EOF'
import json, sys
s = json.loads(sys.argv[2])
d = s["draw_ms"]
ok = s["frames_per_s"] >= 20 and d["p95"] < 30 and s["draws_per_s"] >= 0.9 * s["messages_per_s"]
print("| %s | %.1f | %.0f | %.1f | %.1f / %.1f / %.1f | %.1f | %.0f %% | %s |" % (
    sys.argv[1], s["messages_per_s"], s["bytes"] / max(1, s["messages"]) / 1000, s["draws_per_s"],
    d["mean"], d["p95"], d["max"], s["frames_per_s"], 100 * s["main_thread_busy"],
    "yes" if ok else "no"))
EOF
    done
    echo
    echo "responsive: ≥ 20 browser frames/s, scene draw p95 < 30 ms, and a draw for (nearly) every message"
}

"$MODE" "$@"
