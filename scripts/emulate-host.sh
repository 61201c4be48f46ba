#!/usr/bin/env bash
# A second host on this machine, for trying (and testing) the bridge: a
# network namespace joined to this one by a veth pair, and a private mount
# namespace with its own /dev/shm, /tmp/iceoryx2 and /tmp/flocksim (its
# iceoryx2 and run registry are its own, as on another computer; the rest of
# the file system, /tmp included, is shared, so that binaries, scenarios and
# output folders anywhere are seen from both). Needs root (or CAP_SYS_ADMIN
# and CAP_NET_ADMIN), iproute2, unshare and nsenter.
#
#   scripts/emulate-host.sh up <name>          make it; prints "<this host's address> <its address>"
#   scripts/emulate-host.sh exec <name> <cmd…> run a command there (it replaces this script: same pid)
#   scripts/emulate-host.sh link <name> down|up cut the link between the hosts, or mend it
#   scripts/emulate-host.sh down <name>        kill everything there and remove it
#   scripts/emulate-host.sh check              exit 0 when this machine can emulate hosts
#
# <name>: 1–8 lowercase letters or digits. The addresses are 10.213.X.1 (this
# host) and 10.213.X.2 (the emulated one), X the first free subnet.
# State lives in /run/flocksim-hosts/<name>/.
set -euo pipefail

usage() {
    sed -n '2,17p' "$0" | sed 's/^# \{0,1\}//'
    exit "${1:-2}"
}

STATE_ROOT=/run/flocksim-hosts
die() { echo "emulate-host.sh: $*" >&2; exit "${2:-2}"; }

check() {
    [ "$(id -u)" -eq 0 ] || { echo "not root: network and mount namespaces need root" >&2; return 1; }
    for c in ip unshare nsenter; do
        command -v "$c" >/dev/null || { echo "no '$c' command (iproute2, util-linux)" >&2; return 1; }
    done
    local probe="flkprobe$$"
    ip netns add "$probe" 2>/dev/null || { echo "cannot create a network namespace" >&2; return 1; }
    ip netns del "$probe"
}

name_ok() {
    [[ "$1" =~ ^[a-z0-9]{1,8}$ ]] || die "bad host name '$1': use 1–8 lowercase letters or digits"
}

op="${1:-}"
case "$op" in
    -h|--help|"") usage 0 ;;
    check) check; exit $? ;;
esac
name="${2:-}"
[ -n "$name" ] || usage
name_ok "$name"
ns="flk-$name"
vh="flk${name}a" vg="flk${name}b"
dir="$STATE_ROOT/$name"

case "$op" in
up)
    check || die "this machine cannot emulate a host (see above)" 1
    [ ! -e "$dir" ] || die "host '$name' exists already (scripts/emulate-host.sh down $name)"
    mkdir -p "$dir"
    x=""
    for i in $(seq 1 254); do
        if ! ip -4 addr show | grep -q "inet 10\.213\.$i\."; then x=$i; break; fi
    done
    [ -n "$x" ] || die "no free subnet 10.213.X.0/24 left" 1
    here="10.213.$x.1" there="10.213.$x.2"
    ip netns add "$ns"
    ip link add "$vh" type veth peer name "$vg"
    ip link set "$vg" netns "$ns"
    ip addr add "$here/24" dev "$vh"
    ip link set "$vh" up
    ip netns exec "$ns" ip addr add "$there/24" dev "$vg"
    ip netns exec "$ns" ip link set "$vg" up
    ip netns exec "$ns" ip link set lo up
    # the host's "kernel": a process that holds the private mount namespace
    # (its own tmpfs on /dev/shm and on iceoryx2's and the registry's
    # folders; not on all of /tmp, where a clone of the project, its
    # binaries and a test's folders may be); commands join it with nsenter
    mkdir -p /tmp/iceoryx2 /tmp/flocksim
    ip netns exec "$ns" unshare --mount --propagation private sh -c \
        'mount -t tmpfs none /dev/shm && mount -t tmpfs none /tmp/iceoryx2 && mount -t tmpfs none /tmp/flocksim && exec sleep infinity' \
        </dev/null >/dev/null 2>&1 &
    echo $! >"$dir/pid"
    echo "$here $there" >"$dir/addr"
    # until the mounts are there
    for _ in $(seq 100); do
        if nsenter -t "$(cat "$dir/pid")" -m sh -c 'mountpoint -q /dev/shm && mountpoint -q /tmp/iceoryx2 && mountpoint -q /tmp/flocksim' 2>/dev/null; then
            break
        fi
        sleep 0.02
    done
    cat "$dir/addr"
    ;;
exec)
    [ -e "$dir/pid" ] || die "no host '$name' (scripts/emulate-host.sh up $name)"
    shift 2
    [ $# -gt 0 ] || die "exec: no command given"
    exec nsenter -t "$(cat "$dir/pid")" -m -n -- "$@"
    ;;
link)
    [ -e "$dir/pid" ] || die "no host '$name'"
    case "${3:-}" in
        down) ip link set "$vh" down ;;
        up) ip link set "$vh" up ;;
        *) die "link: say down or up" ;;
    esac
    ;;
down)
    if [ -e "$dir/pid" ]; then
        holder="$(cat "$dir/pid")"
        # every process in the host's network namespace, then its holder
        for p in $(ip netns pids "$ns" 2>/dev/null); do
            [ "$p" = "$holder" ] || kill -9 "$p" 2>/dev/null || true
        done
        kill -9 "$holder" 2>/dev/null || true
    fi
    ip link del "$vh" 2>/dev/null || true
    ip netns del "$ns" 2>/dev/null || true
    rm -rf "$dir"
    ;;
*) echo "emulate-host.sh: unknown command '$op'" >&2; usage ;;
esac
