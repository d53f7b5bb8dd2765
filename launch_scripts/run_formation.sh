#!/usr/bin/env bash
# Starts plant_sim, pilot_node and the agents of one formation run, waits for the run to end,
# stops everything it started, and leaves in the output directory:
#   logs/<node>.log    one log per process (stderr + stdout)
#   trajectory.csv     every step (t,agent,p...,v...,u...), written by plant_sim
#   run.mcap           every message plant_sim published and received (ROS 2 CDR, ros2msg
#                      schemas, simulated time): `ros2 bag info DIR/run.mcap`, Foxglove
#   trajectories.svg   agent paths in the x-y plane and the steering point (paper Figs. 6, 8)
#   formation_errors.svg  |e_ij| versus time for every sensing edge (paper Figs. 7, 9)
#   positions.svg      positions versus time
#   summary.json       final formation error, steering point, steps per second, counters,
#                      the recording's size and write time, the list of files
#
#   launch_scripts/run_formation.sh [--config C] [--gains G] [--scenario S] [--duration T]
#       [--agents-per-process K] [--out DIR] [--realtime] [--network] [--bin-dir DIR]
#       [--respawn [--respawn-delay S]] [--namespace /NS] [--no-clock] [--wrap CMD]
#       [--plant-args "..."] [--pilot-args "..."] [--agent-args "..."] [--secure KEYSTORE]
#       [--rt-priority P]
#
# --rt-priority P runs every node under SCHED_FIFO at priority P (1-99; each node's
# `--rt-priority`, formation_ros::sched): what a real-time run on a loaded machine wants (README,
# "Many agents"). It needs root or an rtprio limit of at least P; a node refused it exits at once.
# --secure KEYSTORE: DDS Security (SROS2), ROS_SECURITY_ENABLE=true, ROS_SECURITY_STRATEGY=Enforce,
# ROS_SECURITY_KEYSTORE=KEYSTORE, and each process its enclave /formation/<name> (logs' names:
# plant_sim, pilot, agent_<i> or agents_<a>-<b>): scripts/make_keystore.sh KEYSTORE --agents N
# --agents-per-process K makes them.
# --namespace /NS puts every node of the formation in the namespace /NS (`--ros-args -r
# __ns:=/NS` on each): its topics become /NS/agent_<i>/..., /NS/formation/..., its frames
# NS/agent_<i>, NS/formation, so several formations share one ROS domain; /clock, /tf,
# /rosout and /diagnostics stay global. --no-clock: plant_sim does not publish /clock (only
# one plant_sim of a domain may). --wrap CMD starts every node as `CMD <name> <command...>`
# (launch_scripts/run_multihost.sh puts each node in its host's network namespace this way);
# the wrapper must exec the command (as nsenter does) or pass SIGTERM on to it: the script
# signals the process it started, and a wrapper that ignores it leaves its node running.
#
# --respawn (ROS 2 launch's `respawn`): an agent process or the pilot that dies is started
# again after --respawn-delay seconds (default 1), with the same arguments, its log appended,
# and the others keep running (at most 20 times per node). Without it (the default) a node
# that dies stops the whole formation, fail-stop, naming the node. logs/pids lists the
# running processes (`name pid`), rewritten at every (re)start.
#
# Defaults: the paper's case (config/paper_case.yaml, config/gains_paper.yaml, scenario sim2),
# lockstep, one process per agent, out/<scenario>. Unless the caller set
# ROS_AUTOMATIC_DISCOVERY_RANGE or ROS_LOCALHOST_ONLY, DDS is restricted to the loopback
# interface (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST); --network opts into the real network.
# ROS_DOMAIN_ID is passed through. Exit status 0 when plant_sim completed the run; 1 when a node
# failed (named in the message); 130 on Ctrl-C. Everything started is stopped in every case.
set -uo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CONFIG="$ROOT/config/paper_case.yaml"
GAINS="$ROOT/config/gains_paper.yaml"
SCENARIO=sim2
DURATION=""
K=1
OUT=""
REALTIME=0
NETWORK=0
BIN="${FORMATION_BIN_DIR:-$ROOT/target/release}"
PLANT_ARGS=""
PILOT_ARGS=""
AGENT_ARGS=""
RESPAWN=0
RESPAWN_DELAY=1
MAX_RESPAWNS=20
NAMESPACE=""
NO_CLOCK=0
WRAP=""
SECURE=""
RT_PRIORITY=0

usage() { sed -n '2,47p' "$0" | sed 's/^# \{0,1\}//'; }
die() { echo "run_formation: $*" >&2; exit 2; }
while [ $# -gt 0 ]; do
    case "$1" in
        --config) CONFIG="${2:?--config needs a file}"; shift 2 ;;
        --gains) GAINS="${2:?--gains needs a file}"; shift 2 ;;
        --scenario) SCENARIO="${2:?--scenario needs a name}"; shift 2 ;;
        --duration) DURATION="${2:?--duration needs seconds}"; shift 2 ;;
        --agents-per-process) K="${2:?--agents-per-process needs a number}"; shift 2 ;;
        --out) OUT="${2:?--out needs a directory}"; shift 2 ;;
        --realtime) REALTIME=1; shift ;;
        --network) NETWORK=1; shift ;;
        --bin-dir) BIN="${2:?--bin-dir needs a directory}"; shift 2 ;;
        --respawn) RESPAWN=1; shift ;;
        --respawn-delay) RESPAWN_DELAY="${2:?--respawn-delay needs seconds}"; shift 2 ;;
        --namespace) NAMESPACE="${2:?--namespace needs a namespace (/name)}"; shift 2 ;;
        --no-clock) NO_CLOCK=1; shift ;;
        --wrap) WRAP="${2:?--wrap needs a command}"; shift 2 ;;
        --plant-args) PLANT_ARGS="${2?}"; shift 2 ;;
        --pilot-args) PILOT_ARGS="${2?}"; shift 2 ;;
        --agent-args) AGENT_ARGS="${2?}"; shift 2 ;;
        --secure) SECURE="${2:?--secure needs a keystore directory}"; shift 2 ;;
        --rt-priority) RT_PRIORITY="${2:?--rt-priority needs a priority (1-99)}"; shift 2 ;;
        -h|--help) usage; exit 0 ;;
        *) die "unknown argument \`$1\` (see --help)" ;;
    esac
done
[[ "$RT_PRIORITY" =~ ^([0-9]|[1-9][0-9])$ ]] || die "--rt-priority must be a SCHED_FIFO priority 1-99 (0: the default scheduler), got \`$RT_PRIORITY\`"
[[ "$K" =~ ^[1-9][0-9]*$ ]] || die "--agents-per-process must be a positive integer, got \`$K\`"
[[ "$RESPAWN_DELAY" =~ ^[0-9]+([.][0-9]+)?$ ]] || die "--respawn-delay must be a number of seconds, got \`$RESPAWN_DELAY\`"
if [ -n "$NAMESPACE" ]; then
    [[ "$NAMESPACE" =~ ^(/[A-Za-z_][A-Za-z0-9_]*)+$ ]] \
        || die "--namespace must be an absolute ROS 2 namespace (/name or /a/b; letters, digits, _), got \`$NAMESPACE\`"
fi
[ -f "$CONFIG" ] || die "formation file \`$CONFIG\` not found"
[ -f "$GAINS" ] || die "gains file \`$GAINS\` not found"
for b in plant_sim pilot_node agent_node; do
    if [ ! -x "$BIN/$b" ] && [ -z "${FORMATION_BIN_DIR:-}" ] && command -v cargo >/dev/null; then
        echo "run_formation: building the nodes (cargo build --release)" >&2
        (cd "$ROOT" && OPENBLAS_NUM_THREADS=1 cargo build --release -q -p agent_node -p pilot_node -p plant_sim) \
            || die "building the nodes failed"
    fi
    [ -x "$BIN/$b" ] || die "$BIN/$b not found: build with \`cargo build --release -p agent_node -p pilot_node -p plant_sim\`"
done
OUT="${OUT:-$ROOT/out/$SCENARIO}"
mkdir -p "$OUT/logs" || die "cannot create $OUT/logs"
rm -f "$OUT/logs/pids" "$OUT/trajectory.csv" "$OUT/summary.json" "$OUT/run.mcap" "$OUT"/run_*.mcap "$OUT/trajectories.svg" \
    "$OUT/formation_errors.svg" "$OUT/positions.svg" "$OUT"/logs/*.log

if [ "$NETWORK" = 0 ] && [ -z "${ROS_AUTOMATIC_DISCOVERY_RANGE:-}" ] && [ -z "${ROS_LOCALHOST_ONLY:-}" ]; then
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
fi

# number of agents: rows of `weights:` in the formation file
N=$(awk '/^weights:/{w=1;next} w&&/^[[:space:]]*-/{n++;next} w&&/^[^[:space:]#]/{exit} END{print n+0}' "$CONFIG")
[ "$N" -gt 0 ] || die "cannot count the agents of $CONFIG (no \`weights:\` rows)"
NPROC=$(( (N + K - 1) / K ))
if [ "${ROS_AUTOMATIC_DISCOVERY_RANGE:-}" = LOCALHOST ] || [ "${ROS_LOCALHOST_ONLY:-}" = 1 ]; then
    if ! ip link show lo 2>/dev/null | grep -q MULTICAST && [ $((NPROC + 2)) -gt 12 ]; then
        die "$((NPROC + 2)) DDS participants, but loopback-only discovery without multicast on lo finds at most 12 per host: use --agents-per-process $(( (N + 9) / 10 )) or more"
    fi
fi

if [ -n "$SECURE" ]; then
    [ -d "$SECURE/enclaves" ] || die "--secure $SECURE: not a keystore (no enclaves/; make one with scripts/make_keystore.sh $SECURE --agents $N --agents-per-process $K)"
    SECURE="$(cd "$SECURE" && pwd)"
    export ROS_SECURITY_ENABLE=true ROS_SECURITY_STRATEGY=Enforce ROS_SECURITY_KEYSTORE="$SECURE"
fi
common=(--config "$CONFIG")
[ "$RT_PRIORITY" != 0 ] && common+=(--rt-priority "$RT_PRIORITY")
mode=()
[ "$REALTIME" = 1 ] && mode=(--realtime)
# the ROS arguments come last: after the --*-args, which may open their own --ros-args
ros=()
[ -n "$NAMESPACE" ] && ros=(--ros-args -r "__ns:=$NAMESPACE")
declare -A NAME=()
declare -A CMD=()
declare -A RESPAWNS=()
PIDS=()

write_pids() {
    local pid
    : >"$OUT/logs/pids.tmp"
    for pid in "${PIDS[@]}"; do echo "${NAME[$pid]} $pid" >>"$OUT/logs/pids.tmp"; done
    mv "$OUT/logs/pids.tmp" "$OUT/logs/pids"
}

start() { # name, command...
    local name="$1"; shift
    [ -n "$SECURE" ] && set -- env "ROS_SECURITY_ENCLAVE_OVERRIDE=/formation/$name" "$@"
    [ -n "$WRAP" ] && set -- "$WRAP" "$name" "$@"
    CMD[$name]="$(printf '%q ' "$@")"
    "$@" >>"$OUT/logs/$name.log" 2>&1 &
    local pid=$!
    NAME[$pid]="$name"
    PIDS+=("$pid")
    write_pids
}

respawn() { # name
    local name="$1"
    RESPAWNS[$name]=$(( ${RESPAWNS[$name]:-0} + 1 ))
    echo "run_formation: === respawn $(( RESPAWNS[$name] )) of $name after ${RESPAWN_DELAY} s ===" >>"$OUT/logs/$name.log"
    # exec: the background subshell becomes the node, so $! is the node (stop_all signals it)
    eval "exec ${CMD[$name]}" >>"$OUT/logs/$name.log" 2>&1 &
    local pid=$!
    NAME[$pid]="$name"
    PIDS+=("$pid")
    write_pids
}

stop_all() { # signal everything still running, then wait (SIGKILL after 5 s)
    local pid
    for pid in "${PIDS[@]}"; do kill -TERM "$pid" 2>/dev/null; done
    local deadline=$((SECONDS + 5))
    for pid in "${PIDS[@]}"; do
        while kill -0 "$pid" 2>/dev/null && [ $SECONDS -lt $deadline ]; do sleep 0.05; done
        if kill -0 "$pid" 2>/dev/null; then
            echo "run_formation: ${NAME[$pid]} did not stop, killing it" >&2
            kill -KILL "$pid" 2>/dev/null
        fi
        wait "$pid" 2>/dev/null
    done
}

on_signal() {
    echo "run_formation: interrupted, stopping every node" >&2
    trap - INT TERM
    stop_all
    exit 130
}
trap on_signal INT TERM

# agents, K per process
a=1
while [ $a -le "$N" ]; do
    b=$(( a + K - 1 )); [ $b -gt "$N" ] && b=$N
    if [ $a -eq $b ]; then sel=(--agent "$a"); name="agent_$a"; else sel=(--agents "$a..$b"); name="agents_$a-$b"; fi
    # shellcheck disable=SC2086
    start "$name" "$BIN/agent_node" "${common[@]}" --gains "$GAINS" "${sel[@]}" "${mode[@]}" $AGENT_ARGS "${ros[@]}"
    a=$(( b + 1 ))
done
# shellcheck disable=SC2086
start pilot "$BIN/pilot_node" "${common[@]}" --scenario "$SCENARIO" "${mode[@]}" $PILOT_ARGS "${ros[@]}"
plant_extra=(--out "$OUT")
[ -n "$DURATION" ] && plant_extra+=(--duration "$DURATION")
[ "$NO_CLOCK" = 1 ] && plant_extra+=(--publish-clock false)
# shellcheck disable=SC2086
start plant_sim "$BIN/plant_sim" "${common[@]}" --scenario "$SCENARIO" "${plant_extra[@]}" "${mode[@]}" $PLANT_ARGS "${ros[@]}"
PLANT=$!
echo "run_formation: ${NAMESPACE:+namespace $NAMESPACE, }scenario $SCENARIO, $N agents in $NPROC agent process(es), ${ROS_AUTOMATIC_DISCOVERY_RANGE:+discovery $ROS_AUTOMATIC_DISCOVERY_RANGE, }domain ${ROS_DOMAIN_ID:-0}, logs in $OUT/logs" >&2

status=0
while :; do
    wait -n -p done_pid "${PIDS[@]}"
    rc=$?
    [ -z "${done_pid:-}" ] && continue
    # forget the finished process
    left=(); for p in "${PIDS[@]}"; do [ "$p" != "$done_pid" ] && left+=("$p"); done
    if [ "$done_pid" = "$PLANT" ]; then
        PIDS=("${left[@]}")
        if [ $rc -ne 0 ]; then
            echo "run_formation: plant_sim failed (exit status $rc); its log: $OUT/logs/plant_sim.log" >&2
            tail -n 5 "$OUT/logs/plant_sim.log" >&2
            status=1
        fi
        break
    fi
    name="${NAME[$done_pid]}"
    PIDS=("${left[@]}")
    if [ "$RESPAWN" = 1 ] && [ "${RESPAWNS[$name]:-0}" -lt "$MAX_RESPAWNS" ]; then
        echo "run_formation: node $name exited (status $rc); respawning it in ${RESPAWN_DELAY} s" >&2
        write_pids
        sleep "$RESPAWN_DELAY"
        respawn "$name"
        continue
    fi
    echo "run_formation: node $name exited (status $rc) before the run ended; its log: $OUT/logs/$name.log" >&2
    tail -n 5 "$OUT/logs/$name.log" >&2
    status=1
    break
done
trap - INT TERM
stop_all
# the agents and the pilot must have stopped cleanly too
if [ $status -eq 0 ]; then
    echo "run_formation: done; $OUT/trajectory.csv, $OUT/run.mcap, $OUT/*.svg, $OUT/summary.json" >&2
    cat "$OUT/summary.json"
fi
exit $status
