#!/usr/bin/env bash
# End-to-end tests of the ROS 2 nodes over DDS, isolated from every network.
#
#   tests/e2e/run.sh                 build the nodes, then run the e2e suite
#                                    (cargo test --release -p formation_e2e; extra arguments are
#                                    passed to the test harness, e.g. a test name filter)
#   tests/e2e/run.sh --netns CMD...  run CMD in a private network namespace: `unshare -n` (needs
#                                    root), then `lo` up with multicast and a 224.0.0.0/4 route
#                                    on it, so DDS discovery works on loopback and no packet can
#                                    reach any other address. The Rust tests start every DDS
#                                    process through this.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
die() { echo "e2e: $*" >&2; exit 1; }

if [ "${1:-}" = --netns ]; then
    shift
    [ $# -gt 0 ] || die "--netns needs a command"
    if [ "${FORMATION_E2E_IN_NETNS:-}" != 1 ]; then
        command -v unshare >/dev/null || die "unshare not found (apt-get install util-linux)"
        command -v ip >/dev/null || die "ip not found (apt-get install iproute2)"
        [ "$(id -u)" = 0 ] || die "a private network namespace needs root (unshare -n)"
        exec env FORMATION_E2E_IN_NETNS=1 unshare -n "$0" --netns "$@"
    fi
    # refuse to run anywhere but in a namespace whose only interface is lo
    links=$(ip -o link show | awk -F': ' '{print $2}' | tr '\n' ' ')
    [ "$links" = "lo " ] || die "not in a private network namespace (interfaces: $links)"
    ip link set lo up
    ip link set lo multicast on
    ip route add 224.0.0.0/4 dev lo 2>/dev/null || true
    exec "$@"
fi

cd "$ROOT"
export OPENBLAS_NUM_THREADS=1
cargo build --release -q --workspace --all-targets   # what formation_e2e::bins() builds
exec cargo test --release -q -p formation_e2e -- --nocapture --test-threads=2 "$@"
