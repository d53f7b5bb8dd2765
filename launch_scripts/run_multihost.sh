#!/usr/bin/env bash
# One formation over three "hosts": network namespaces joined by veth pairs and a bridge, all
# inside one outer private network namespace that has no route anywhere else (no packet can
# leave this machine). Host A runs plant_sim and the pilot, host B the first half of the
# agents, host C the rest; the participants discover each other by multicast over the bridge,
# as on a lab's LAN. The run itself is launch_scripts/run_formation.sh (every option of it is
# accepted, the same outputs in --out DIR) with --network and each node started in its
# host's namespace; everything is torn down at the end.
#
#   launch_scripts/run_multihost.sh [--cut HOST:AT:FOR] [run_formation.sh options...]
#
#   hosts      A 10.231.0.1/24 (plant_sim, pilot), B 10.231.0.2/24 (agents 1..ceil(N/2)),
#              C 10.231.0.3/24 (the others); interface eth0 in each, bridge br0 in the outer
#              namespace, a 224.0.0.0/4 route on eth0 (an agent process with
#              --agents-per-process > 1 runs on the host of its first agent)
#   --cut H:AT:FOR  sets host H's link down AT seconds of wall time after the nodes start, for
#              FOR seconds (`ip link set DEV down`, then up), e.g. --cut C:10:2; the times it
#              happened are written to <out>/logs/link_events (epoch seconds)
#
# Needs root (unshare -n, ip, nsenter from util-linux and iproute2). Exit status: that of
# run_formation.sh (0 when plant_sim completed the run).
set -uo pipefail

# --- the wrapper run_formation.sh starts every node with (--wrap): NAME COMMAND...
if [ "${MULTIHOST_WRAP:-}" = 1 ]; then
    name="$1"; shift
    case "$name" in
        plant_sim|pilot) host=A ;;
        agent_*|agents_*)
            first="${name#agent_}"; first="${first#s_}"; first="${first%%-*}"
            if [ "$first" -le "$MULTIHOST_SPLIT" ]; then host=B; else host=C; fi ;;
        *) echo "run_multihost: no host for node \`$name\`" >&2; exit 2 ;;
    esac
    pid_var="MULTIHOST_PID_$host"
    echo "run_multihost: node $name on host $host" >&2
    exec nsenter --net="/proc/${!pid_var}/ns/net" -- "$@"
fi

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
SELF="$ROOT/launch_scripts/$(basename "${BASH_SOURCE[0]}")"
die() { echo "run_multihost: $*" >&2; exit 2; }

CUT=""
ARGS=()
CONFIG="$ROOT/config/paper_case.yaml"
OUT=""
SCENARIO=sim2
while [ $# -gt 0 ]; do
    case "$1" in
        --cut) CUT="${2:?--cut needs HOST:AT:FOR}"; shift 2 ;;
        --config) CONFIG="${2:?--config needs a file}"; ARGS+=("$1" "$2"); shift 2 ;;
        --out) OUT="${2:?--out needs a directory}"; shift 2 ;;
        --scenario) SCENARIO="${2:?--scenario needs a name}"; ARGS+=("$1" "$2"); shift 2 ;;
        --network|--wrap) die "$1 is set by run_multihost.sh itself" ;;
        -h|--help) sed -n '2,22p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        *) ARGS+=("$1"); shift ;;
    esac
done
if [ -n "$CUT" ]; then
    [[ "$CUT" =~ ^([ABC]):([0-9]+([.][0-9]+)?):([0-9]+([.][0-9]+)?)$ ]] \
        || die "--cut must be HOST:AT:FOR with HOST one of A, B, C and seconds, got \`$CUT\`"
fi
OUT="${OUT:-$ROOT/out/multihost_$SCENARIO}"

if [ "${MULTIHOST_OUTER:-}" != 1 ]; then
    [ "$(id -u)" = 0 ] || die "the hosts are network namespaces: run as root"
    for tool in unshare nsenter ip; do
        command -v "$tool" >/dev/null || die "$tool not found (apt-get install util-linux iproute2)"
    done
    # build before entering the namespaces (cargo may need the network for nothing, but be sure)
    for b in plant_sim pilot_node agent_node; do
        if [ ! -x "${FORMATION_BIN_DIR:-$ROOT/target/release}/$b" ]; then
            (cd "$ROOT" && OPENBLAS_NUM_THREADS=1 cargo build --release -q -p agent_node -p pilot_node -p plant_sim) \
                || die "building the nodes failed"
            break
        fi
    done
    cut_args=(); [ -n "$CUT" ] && cut_args=(--cut "$CUT")
    exec env MULTIHOST_OUTER=1 unshare -n "$SELF" "${cut_args[@]}" --out "$OUT" "${ARGS[@]}"
fi

# --- inside the outer namespace: only lo so far
links=$(ip -o link show | awk -F': ' '{print $2}' | tr '\n' ' ')
[ "$links" = "lo " ] || die "not in a fresh private network namespace (interfaces: $links)"
ip link set lo up
HOLDERS=()
teardown() {
    local p
    for p in "${HOLDERS[@]}"; do kill "$p" 2>/dev/null; done
    for p in "${HOLDERS[@]}"; do wait "$p" 2>/dev/null; done
}
trap teardown EXIT
ip link add br0 type bridge || die "cannot create the bridge"
# flood multicast to every port (no IGMP querier here, so snooping would drop discovery)
ip link set br0 type bridge mcast_snooping 0 2>/dev/null || true
ip link set br0 up
n=1
for h in A B C; do
    unshare -n sleep infinity &
    pid=$!
    HOLDERS+=("$pid")
    # wait until the holder is in its own namespace
    for _ in $(seq 100); do
        [ "$(readlink "/proc/$pid/ns/net")" != "$(readlink /proc/self/ns/net)" ] && break
        sleep 0.01
    done
    export "MULTIHOST_PID_$h=$pid"
    ip link add "ve$h" type veth peer name "eth$h" || die "cannot create the veth pair of host $h"
    ip link set "eth$h" netns "$pid"
    ip link set "ve$h" master br0 up
    in_host=(nsenter --net="/proc/$pid/ns/net" --)
    "${in_host[@]}" ip link set lo up
    "${in_host[@]}" ip link set "eth$h" name eth0
    "${in_host[@]}" ip addr add "10.231.0.$n/24" dev eth0
    "${in_host[@]}" ip link set eth0 up multicast on
    "${in_host[@]}" ip route add 224.0.0.0/4 dev eth0
    n=$((n + 1))
done
# agents per host: B hosts 1..ceil(N/2)
N=$(awk '/^weights:/{w=1;next} w&&/^[[:space:]]*-/{n++;next} w&&/^[^[:space:]#]/{exit} END{print n+0}' "$CONFIG")
[ "$N" -gt 0 ] || die "cannot count the agents of $CONFIG"
export MULTIHOST_SPLIT=$(( (N + 1) / 2 ))
echo "run_multihost: hosts A 10.231.0.1 (plant_sim, pilot), B 10.231.0.2 (agents 1..$MULTIHOST_SPLIT), C 10.231.0.3 (agents $((MULTIHOST_SPLIT + 1))..$N), bridge br0" >&2
mkdir -p "$OUT/logs"
rm -f "$OUT/logs/link_events"
if [ -n "$CUT" ]; then
    IFS=: read -r cut_host cut_at cut_for <<<"$CUT"
    (
        sleep "$cut_at"
        ip link set "ve$cut_host" down
        echo "down $cut_host $(date +%s.%N)" >>"$OUT/logs/link_events"
        echo "run_multihost: host $cut_host's link down" >&2
        sleep "$cut_for"
        ip link set "ve$cut_host" up
        echo "up $cut_host $(date +%s.%N)" >>"$OUT/logs/link_events"
        echo "run_multihost: host $cut_host's link up" >&2
    ) &
    CUTTER=$!
fi
echo "start $(date +%s.%N)" >>"$OUT/logs/link_events"
env -u ROS_AUTOMATIC_DISCOVERY_RANGE -u ROS_LOCALHOST_ONLY MULTIHOST_WRAP=1 \
    "$ROOT/launch_scripts/run_formation.sh" --network --wrap "$SELF" --out "$OUT" "${ARGS[@]}"
status=$?
[ -n "${CUTTER:-}" ] && { kill "$CUTTER" 2>/dev/null; wait "$CUTTER" 2>/dev/null; }
exit $status
