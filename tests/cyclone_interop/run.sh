#!/usr/bin/env bash
# Interop with Eclipse Cyclone DDS, the DDS of a stock ROS 2 with rmw_cyclonedds_cpp: a
# participant that shares no code with RustDDS (the `cyclonedds` Python binding, whose wheel
# bundles libddsc) declares the ROS 2 types by their DDS names on the `rt/` topics with the QoS
# of formation_ros/src/qos.rs (cyclone_check.py), and
#   check 1  decodes every topic of a real-time run of plant_sim + pilot_node + 4 agents
#            (/clock, /formation/steering, /formation/steering_point, /agent_<i>/cmd_accel,
#            /agent_<i>/odom, /agent_<i>/relative_position/agent_<j>, /tf) and finds the values the
#            nodes computed (trajectory.csv), bit for bit where they are recorded;
#   check 2  replaces pilot_node: it answers /formation/steering_point with SteeringCommand
#            (f^F of a PD law towards p^F = (3, -2), identity attitude, zero angular terms),
#            in real time and in lockstep, and the agents must end in the shape around p^F.
# The verdicts are check_results.py's. Everything runs in a private network namespace
# (tests/e2e/run.sh --netns: root, `unshare -n`, only lo, multicast on it), Cyclone bound to lo.
#
#   tests/cyclone_interop/run.sh     creates target/venv-cyclone (pip: cyclonedds, venv.sh) when
#                                    missing (with mcap, mcap-ros2-support for check 1's read of
#                                    plant_sim's run.mcap), builds the nodes, runs both checks; outputs and
#                                    logs in target/cyclone-interop/; exit status is the verdict
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
HERE="$ROOT/tests/cyclone_interop"
# shellcheck source=tests/cyclone_interop/venv.sh
source "$HERE/venv.sh" # cyclone_venv, CYCLONEDDS_PIN
VENV="${CYCLONE_VENV:-$ROOT/target/venv-cyclone}"
OUT="$ROOT/target/cyclone-interop"
CONFIG="$ROOT/config/paper_case.yaml"
TARGET="3,-2"    # p^F of check 2, m
TOLERANCE=0.01   # m: max |p_i - (p^F + d_i)| at the end of check 2
STEER_SECONDS=12 # simulated length of check 2 (dominant formation pole -0.62 1/s)
die() { echo "cyclone_interop: $*" >&2; echo "cyclone_interop: 0 passed, 1 failed"; exit 1; }

if [ "${1:-}" != --inside ]; then
    # check 1 reads plant_sim's run.mcap with the readers (and pins) of tests/mcap_check
    cyclone_venv "$VENV" mcap==1.6.0 mcap-ros2-support==0.6.0 || die "setting up the venv $VENV failed"
    if [ -z "${FORMATION_BIN_DIR:-}" ]; then
        (cd "$ROOT" && OPENBLAS_NUM_THREADS=1 cargo build --release -q -p agent_node -p pilot_node -p plant_sim) \
            || die "building the nodes failed"
    fi
    start=$SECONDS
    status=0
    env -u ROS_DOMAIN_ID "$ROOT/tests/e2e/run.sh" --netns bash "$0" --inside || status=$?
    echo "cyclone_interop: $((SECONDS - start)) s in the namespace; outputs in $OUT" >&2
    # the verdict line: every check of the three verdict.json (a missing one counts as failed)
    "$VENV/bin/python" - "$OUT" "$status" <<'EOF'
import glob, json, sys
vs = [json.load(open(f)) for f in sorted(glob.glob(sys.argv[1] + "/*/verdict.json"))]
failed = sum(len(v["failures"]) for v in vs) + (3 - len(vs))
if failed == 0 and sys.argv[2] != "0":
    failed = 1
print(f"cyclone_interop: {sum(v['passed'] for v in vs)} passed, {failed} failed")
EOF
    exit $status
fi

# ---- inside the private network namespace ---------------------------------------------------
# (the caller prints the verdict line)
die() { echo "cyclone_interop: $*" >&2; exit 1; }
cd "$ROOT"
BIN="${FORMATION_BIN_DIR:-$ROOT/target/release}"
PY="$VENV/bin/python"
# Cyclone: loopback only, multicast on it (the namespace's lo has it; Cyclone does not use
# multicast on a loopback interface unless told)
export CYCLONEDDS_URI='<CycloneDDS><Domain Id="any"><General><Interfaces><NetworkInterface name="lo" multicast="true"/></Interfaces><AllowMulticast>true</AllowMulticast></General></Domain></CycloneDDS>'
# the Rust nodes: loopback only, as launch_scripts/run_formation.sh sets it
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
rm -rf "$OUT"
PIDS=()
cleanup() {
    local p
    for p in "${PIDS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${PIDS[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap cleanup EXIT

# starts cyclone_check.py MODE with DIR's files, waits until its DDS entities exist
cyclone() { # dir, mode, args...
    local dir="$1" mode="$2"; shift 2
    mkdir -p "$dir/run/logs"
    "$PY" "$HERE/cyclone_check.py" "$mode" --config "$CONFIG" --samples "$dir/cyclone_samples.jsonl" \
        --summary "$dir/cyclone_summary.json" --ready "$dir/ready" --stop "$dir/stop" --seconds 90 "$@" \
        >"$dir/run/logs/cyclone.log" 2>&1 &
    CY=$!
    PIDS+=("$CY")
    local i
    for i in $(seq 100); do
        [ -f "$dir/ready" ] && return 0
        kill -0 "$CY" 2>/dev/null || break
        sleep 0.1
    done
    cat "$dir/run/logs/cyclone.log" >&2
    die "cyclone_check.py $mode did not start"
}

finish_cyclone() { # dir
    touch "$1/stop"
    wait "$CY" || { cat "$1/run/logs/cyclone.log" >&2; die "cyclone_check.py failed"; }
}

status=0
# check 1: pilot_node and the agents in real time, Cyclone listening
D="$OUT/observed"
cyclone "$D" observe
launch_scripts/run_formation.sh --config "$CONFIG" --scenario sim2 --duration 3 --realtime \
    --bin-dir "$BIN" --out "$D/run" >/dev/null 2>"$D/launch.log" \
    || { cat "$D/launch.log" >&2; die "check 1: the launch script failed"; }
finish_cyclone "$D"
"$PY" "$HERE/check_results.py" observed "$D" "$CONFIG" || status=1

# check 2: no pilot_node; Cyclone steers, in real time and in lockstep
for mode in realtime lockstep; do
    D="$OUT/steered_$mode"
    if [ $mode = realtime ]; then flag=(--realtime); cyflag=(); else flag=(); cyflag=(--lockstep); fi
    cyclone "$D" steer --target "$TARGET" "${cyflag[@]}"
    "$BIN/agent_node" --config "$CONFIG" --agents all "${flag[@]}" >"$D/run/logs/agents.log" 2>&1 &
    AG=$!
    PIDS+=("$AG")
    "$BIN/plant_sim" --config "$CONFIG" --scenario sim1 --duration "$STEER_SECONDS" "${flag[@]}" \
        --startup-timeout 20 --out "$D/run" >"$D/run/logs/plant_sim.log" 2>&1 \
        || { tail -n 5 "$D/run/logs/plant_sim.log" "$D/run/logs/agents.log" >&2; die "check 2 ($mode): plant_sim failed"; }
    kill -TERM "$AG"
    wait "$AG" || die "check 2 ($mode): agent_node failed (log $D/run/logs/agents.log)"
    finish_cyclone "$D"
    "$PY" "$HERE/check_results.py" steered "$D" "$CONFIG" "$TARGET" "$TOLERANCE" || status=1
done
exit $status
