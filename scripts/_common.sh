# Shared by the scripts: where the binaries are, how to find a run.
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PROFILE="${FLOCK_PROFILE:-release}"
BIN="$ROOT/target/$PROFILE"

need_bins() {
    echo "$(basename "$0"): building the $PROFILE binaries (the first build takes about 2 minutes)…" >&2
    build_bins flock-world flock-agent flock-leader
}

# check_profile: FLOCK_PROFILE is release or debug, or exit 2
check_profile() {
    case "$PROFILE" in
        release|debug) ;;
        *) echo "$(basename "$0"): FLOCK_PROFILE must be release or debug, not '$PROFILE'" >&2; exit 2 ;;
    esac
}

# build_bins PACKAGE…: builds the binaries of those packages (e.g.
# flock-world, flock-bridge) in $PROFILE; cargo shows its progress on
# stderr and does nothing when they are up to date. Exits 1 on failure.
build_bins() {
    local flags=() p
    [ "$PROFILE" = release ] && flags=(--release)
    for p in "$@"; do flags+=(-p "$p"); done
    (cd "$ROOT" && cargo build "${flags[@]}" --bins) || {
        echo "$(basename "$0"): build failed" >&2; exit 1; }
}

# expand_ids IDS: robot ids written as a range `a-b`, a comma list `a,b,c`
# or a mix (`1-3,7`) → one line of ids, in order, each once; fails with a
# message naming the bad part.
expand_ids() {
    local spec="$1" part a b i out=()
    [ -n "$spec" ] || { echo "no robot ids given" >&2; return 1; }
    IFS=, read -ra parts <<<"$spec"
    for part in "${parts[@]}"; do
        if [[ "$part" =~ ^([0-9]+)-([0-9]+)$ ]]; then
            a=$((10#${BASH_REMATCH[1]})) b=$((10#${BASH_REMATCH[2]}))
            [ "$a" -le "$b" ] || { echo "bad id range '$part' (its start is above its end)" >&2; return 1; }
            for ((i = a; i <= b; i++)); do out+=("$i"); done
        elif [[ "$part" =~ ^[0-9]+$ ]]; then
            out+=("$((10#$part))")
        else
            echo "bad robot ids '$spec': '$part' is neither an id nor a range a-b" >&2; return 1
        fi
    done
    printf '%s\n' "${out[@]}" | awk '!seen[$0]++' | paste -sd' '
}

# pick_run NAME-OR-EMPTY: prints the run to act on — among the runs this
# user started (the registry records each world's owner): the named one,
# or the only one when none is named — or fails with a message that lists
# what is running.
pick_run() {
    local want="$1" mine all others
    mine="$("$BIN/world" runs --mine 2>/dev/null)"
    all="$("$BIN/world" runs 2>/dev/null)"
    others="$(grep -vxF -f <(printf '%s\n' "$mine") <<<"$all" | grep .)"
    if [ -n "$want" ]; then
        if awk '{print $1}' <<<"$mine" | grep -qxF -- "$want"; then echo "$want"; return 0; fi
        if awk '{print $1}' <<<"$all" | grep -qxF -- "$want"; then
            echo "$(basename "$0"): run '$want' was started by another user; not touching it" >&2
        else
            echo "$(basename "$0"): no live world of run '$want'" >&2
        fi
        return 1
    fi
    case "$(grep -c . <<<"$mine")" in
        0) echo "$(basename "$0"): no flock of yours is running" >&2
           [ -n "$others" ] && { echo "other users' flocks (not touched):" >&2; sed 's/^/  /' <<<"$others" >&2; }
           return 1 ;;
        1) awk '{print $1}' <<<"$mine" ;;
        *) echo "$(basename "$0"): several of your flocks are running; choose one with --run:" >&2
           sed 's/^/  /' <<<"$mine" >&2
           return 1 ;;
    esac
}

# is_proc_of PID RUN WHAT: whether PID is alive, this user's, and its
# command line says `--run RUN` and WHAT (e.g. `--id 3`): the pid the world
# reported is not one a new process reused
is_proc_of() {
    local pid="$1" run="$2" what="$3" cmd
    [ -n "$pid" ] && [ -r "/proc/$pid/cmdline" ] || return 1
    [ "$(stat -c %u "/proc/$pid" 2>/dev/null)" = "$(id -u)" ] || return 1
    cmd=" $(tr '\0' ' ' <"/proc/$pid/cmdline")"
    [[ "$cmd" == *" --run $run "* ]] && [[ "$cmd" == *" $what "* ]]
}

# agent_pid RUN ID: the pid of that robot's agent process, as the run's
# world knows it from the agent's messages, if that process is alive
agent_pid() {
    local p
    p="$("$BIN/world" runs --run "$1" --agent-pid "$2" 2>/dev/null)" || return 0
    is_proc_of "$p" "$1" "--id $2" && echo "$p"
}

leader_pid() {
    local p
    p="$("$BIN/world" runs --run "$1" --leader-pid 2>/dev/null)" || return 0
    is_proc_of "$p" "$1" "--scenario" && echo "$p"
}
