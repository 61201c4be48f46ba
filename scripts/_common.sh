# Shared by the scripts: where the binaries are, how to find a run.
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PROFILE="${FLOCK_PROFILE:-release}"
BIN="$ROOT/target/$PROFILE"

need_bins() {
    local flags=()
    [ "$PROFILE" = release ] && flags=(--release)
    echo "$(basename "$0"): building the $PROFILE binaries (the first build takes about 2 minutes)…" >&2
    (cd "$ROOT" && cargo build "${flags[@]}" -p flock-world -p flock-agent -p flock-leader --bins) || {
        echo "$(basename "$0"): build failed" >&2; exit 1; }
}

# pick_run NAME-OR-EMPTY: prints the run to act on (the only live one when
# none is named), or fails with a message.
pick_run() {
    local want="$1" runs
    runs="$("$BIN/world" runs 2>/dev/null | awk '{print $1}')"
    if [ -n "$want" ]; then
        grep -qx -- "$want" <<<"$runs" || { echo "$(basename "$0"): no live world of run '$want'" >&2; return 1; }
        echo "$want"; return 0
    fi
    case "$(grep -c . <<<"$runs")" in
        0) echo "$(basename "$0"): no flock is running" >&2; return 1 ;;
        1) echo "$runs" ;;
        *) echo "$(basename "$0"): several flocks are running ($(tr '\n' ' ' <<<"$runs")); choose one with --run" >&2; return 1 ;;
    esac
}

# agent_pid RUN ID: the pid of that robot's agent process, if alive
agent_pid() {
    pgrep -f -- "/agent --run $1 --id $2( |\$)" | head -n 1
}

leader_pid() {
    pgrep -f -- "/leader --run $1( |\$)" | head -n 1
}
