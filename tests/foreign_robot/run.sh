#!/usr/bin/env bash
# The formation on robots that are not ours: robot_sim.py (N velocity-tracking bases written
# against Cyclone DDS, the `cyclonedds` Python binding) closes the loop with
# `agent_node --sensing poses --output velocity|unicycle` and `pilot_node --steering-point
# poses`, in real time, with no plant_sim (README.md beside this file).
#
#   check 0   robot_sim alone, driven over Cyclone by drive_check.py (holonomic, unicycle):
#             pose rate and stamps, kinematics, command timeout
#   per kinematics (holonomic + --output velocity + Twist, unicycle + --output unicycle +
#   TwistStamped, look-ahead 0.2 m for agents and pilot; the holonomic rotate run senses
#   odometry, every other run poses):
#     sim1    from sim1's start, formation error < $SIM1_TOL m at t = $SIM1_AT s
#     rotate  the rotate scenario's 90 degree turn: the shape holds (peak < $ROTATE_TOL m)
#     offset  from sim2's formation moved by $OFFSET, the steering controller of sim2 brings
#             p^s back to (0, 0): |p^s| < $OFFSET_TOL m at t = $OFFSET_AT s
# Everything runs in a private network namespace (tests/e2e/run.sh --netns: root,
# `unshare -n`, only lo, multicast on it), Cyclone bound to lo: no traffic leaves loopback.
#
#   tests/foreign_robot/run.sh    sets up target/venv-cyclone (tests/cyclone_interop/venv.sh),
#                                 builds agent_node and pilot_node, runs every check; outputs
#                                 and logs in target/foreign-robot/; prints
#                                 `foreign_robot: P passed, F failed`; exit status is the verdict
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
HERE="$ROOT/tests/foreign_robot"
# shellcheck source=tests/cyclone_interop/venv.sh
source "$ROOT/tests/cyclone_interop/venv.sh"
VENV="${CYCLONE_VENV:-$ROOT/target/venv-cyclone}"
YAML_PIN=pyyaml==6.0.2 # robot_sim reads the formation YAML
OUT="$ROOT/target/foreign-robot"
CONFIG="$ROOT/config/paper_case.yaml"
GAINS="$ROOT/config/gains_paper.yaml"
SIM1_SECONDS=21   # robot_sim's run from sim1's start
SIM1_AT=20        # s: the formation error is checked here ...
SIM1_TOL=0.05     # m: ... against the issue's 5 cm
ROTATE_SECONDS=10 # the turn takes 4 s; the rest is its settling
ROTATE_TOL=0.15   # m: peak formation error during and after the turn (README.md: why)
ROTATE_END_TOL=0.05 # m: in the turned shape at the end
OFFSET="0.4,-0.3" # m: where sim2's in-formation start is moved to (0.5 m)
OFFSET_SECONDS=30
OFFSET_AT=30      # s
OFFSET_TOL=0.03   # m: |p^s| at OFFSET_AT (README.md: why)
LOOKAHEAD=0.2     # m: agent_node --output unicycle's look-ahead point (the one in the shape)
NEEDED_CHECKS=8   # verdict files expected: 2 drive + 3 runs x 2 kinematics
die() { echo "foreign_robot: $*" >&2; echo "foreign_robot: 0 passed, 1 failed"; exit 1; }

if [ "${1:-}" != --inside ]; then
    cyclone_venv "$VENV" "$YAML_PIN" || die "setting up the venv $VENV failed"
    if [ -z "${FORMATION_BIN_DIR:-}" ]; then
        (cd "$ROOT" && OPENBLAS_NUM_THREADS=1 cargo build --release -q -p agent_node -p pilot_node) \
            || die "building the nodes failed"
    fi
    start=$SECONDS
    status=0
    env -u ROS_DOMAIN_ID "$ROOT/tests/e2e/run.sh" --netns bash "$0" --inside || status=$?
    echo "foreign_robot: $((SECONDS - start)) s in the namespace; outputs in $OUT" >&2
    "$VENV/bin/python" - "$OUT" "$status" "$NEEDED_CHECKS" <<'EOF'
import glob, json, sys
vs = [json.load(open(f)) for f in sorted(glob.glob(sys.argv[1] + "/*/verdict.json"))]
failed = sum(len(v["failures"]) for v in vs) + max(0, int(sys.argv[3]) - len(vs))
if failed == 0 and sys.argv[2] != "0":
    failed = 1
print(f"foreign_robot: {sum(v['passed'] for v in vs)} passed, {failed} failed")
EOF
    exit $status
fi

# ---- inside the private network namespace ---------------------------------------------------
shift
die() { echo "foreign_robot: $*" >&2; exit 1; }
cd "$ROOT"
BIN="${FORMATION_BIN_DIR:-$ROOT/target/release}"
PY="$VENV/bin/python"
export CYCLONEDDS_URI='<CycloneDDS><Domain Id="any"><General><Interfaces><NetworkInterface name="lo" multicast="true"/></Interfaces><AllowMulticast>true</AllowMulticast></General></Domain></CycloneDDS>'
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
rm -rf "$OUT"
mkdir -p "$OUT"
PIDS=()
cleanup() {
    local p
    for p in "${PIDS[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
    for p in "${PIDS[@]}"; do wait "$p" 2>/dev/null || true; done
}
trap cleanup EXIT
status=0

# check 0: robot_sim alone
for kin in holonomic unicycle; do
    D="$OUT/drive_$kin"
    mkdir -p "$D"
    "$PY" "$HERE/robot_sim.py" --config "$CONFIG" --kinematics "$kin" --duration 30 \
        --csv "$D/robots.csv" --summary "$D/robots.json" --ready "$D/ready" --stop "$D/stop" \
        >"$D/robot_sim.log" 2>&1 &
    RS=$!
    PIDS+=("$RS")
    for _ in $(seq 100); do [ -f "$D/ready" ] && break; sleep 0.1; done
    [ -f "$D/ready" ] || { cat "$D/robot_sim.log" >&2; die "robot_sim.py did not start"; }
    "$PY" "$HERE/drive_check.py" --kinematics "$kin" --seconds 5 --out "$D/drive.json" \
        >"$D/drive_check.log" 2>&1 || { cat "$D/drive_check.log" >&2; status=1; }
    touch "$D/stop"
    wait "$RS" || { cat "$D/robot_sim.log" >&2; die "robot_sim.py failed"; }
    "$PY" "$HERE/verdict.py" drive "$D" || status=1
done

# one closed-loop run: NAME KINEMATICS OUTPUT SENSING ROBOT_SCENARIO OFFSET PILOT_SCENARIO
# SECONDS, then the verdict's arguments. Unicycles take geometry_msgs/TwistStamped (as Jazzy's
# diff_drive_controller), holonomic bases geometry_msgs/Twist; SENSING (poses or odometry) is
# both the agents' --sensing and the pilot's --steering-point.
run_loop() {
    local name="$1" kin="$2" output="$3" sensing="$4" rscen="$5" offset="$6" pscen="$7" secs="$8"
    shift 8
    local D="$OUT/$name"
    mkdir -p "$D"
    local l=0 agent_flags=() robot_flags=()
    if [ "$output" = unicycle ]; then
        l=$LOOKAHEAD
        agent_flags+=(--cmd-vel-stamped)
        robot_flags+=(--cmd-stamped)
    fi
    [ "$sensing" = odometry ] && robot_flags+=(--odometry)
    "$BIN/agent_node" --config "$CONFIG" --gains "$GAINS" --agents 1..4 --sensing "$sensing" \
        --output "$output" --lookahead "$LOOKAHEAD" "${agent_flags[@]}" >"$D/agents.log" 2>&1 &
    local AG=$!
    PIDS+=("$AG")
    "$BIN/pilot_node" --config "$CONFIG" --scenario "$pscen" --steering-point "$sensing" \
        --lookahead "$l" >"$D/pilot.log" 2>&1 &
    local PI=$!
    PIDS+=("$PI")
    "$PY" "$HERE/robot_sim.py" --config "$CONFIG" --scenario "$rscen" --offset "$offset" \
        --kinematics "$kin" --duration "$secs" --observe-steering "${robot_flags[@]}" \
        --csv "$D/robots.csv" --summary "$D/robots.json" >"$D/robot_sim.log" 2>&1 \
        || { cat "$D/robot_sim.log" >&2; die "$name: robot_sim.py failed"; }
    kill -TERM "$AG" "$PI" 2>/dev/null || true
    wait "$AG" || { tail -n 5 "$D/agents.log" >&2; echo "foreign_robot: $name: agent_node failed" >&2; status=1; }
    wait "$PI" || { tail -n 5 "$D/pilot.log" >&2; echo "foreign_robot: $name: pilot_node failed" >&2; status=1; }
    echo "$name:"
    "$PY" "$HERE/verdict.py" formation "$D" --config "$CONFIG" --duration "$secs" \
        --lookahead "$l" "$@" || status=1
}

# the holonomic rotate run senses odometry (agents and pilot); every other run poses
for pair in holonomic:velocity:odometry unicycle:unicycle:poses; do
    IFS=: read -r kin output rot_sensing <<<"$pair"
    run_loop "sim1_$output" "$kin" "$output" poses sim1 0,0 sim1 "$SIM1_SECONDS" \
        --kind sim1 --at "$SIM1_AT" --tol "$SIM1_TOL"
    run_loop "rotate_$output" "$kin" "$output" "$rot_sensing" rotate 0,0 rotate "$ROTATE_SECONDS" \
        --kind rotate --tol "$ROTATE_TOL" --final-tol "$ROTATE_END_TOL" --skip 0
    run_loop "offset_$output" "$kin" "$output" poses sim2 "$OFFSET" sim2 "$OFFSET_SECONDS" \
        --kind offset --offset "$OFFSET" --at "$OFFSET_AT" --tol "$OFFSET_TOL"
done
exit $status
