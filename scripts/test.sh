#!/usr/bin/env bash
# The project's test command (README "Two commands"): every unit, engine,
# command-line and multi-process test of the workspace.
#
#   scripts/test.sh [cargo test options] [-- test-binary options]
#
# Runs every test binary even when one fails (--no-fail-fast), then prints
# one line of totals, "N passed, N failed, N skipped", summed over cargo's
# "test result:" lines. Exit status: cargo's (non-zero when any test failed,
# a test binary crashed or the build failed), and never 0 with a failure
# counted.
set -euo pipefail
cd "$(dirname "$0")/.."

log="$(mktemp "${TMPDIR:-/tmp}/flocksim-test-log-XXXXXX")"
trap 'rm -f "$log"' EXIT

# the test binaries' reports come on stdout: keep a copy to count them;
# cargo's own progress and errors stay on stderr
status=0
cargo test --workspace --all-targets --no-fail-fast "$@" | tee "$log" || status=$?

# "test result: ok. 12 passed; 0 failed; 1 ignored; 0 measured; 0 filtered out; …"
read -r passed failed skipped < <(awk '
    /^test result:/ {
        for (i = 1; i < NF; i++) {
            w = $(i + 1); sub(/[;,.]$/, "", w)
            if (w == "passed") p += $i
            else if (w == "failed") f += $i
            else if (w == "ignored") s += $i
        }
    }
    END { printf "%d %d %d\n", p, f, s }' "$log")

echo
if [ "$status" -ne 0 ] && [ "$failed" -eq 0 ]; then
    echo "test.sh: cargo exited with status $status without a failed test counted: a build error or a test binary that crashed (see above)" >&2
fi
echo "$passed passed, $failed failed, $skipped skipped"

if [ "$status" -ne 0 ]; then
    exit "$status"
elif [ "$failed" -ne 0 ]; then
    exit 1
fi
