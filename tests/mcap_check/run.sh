#!/usr/bin/env bash
# Independent check of plant_sim's MCAP recording and figures after a real DDS run.
#
#   tests/mcap_check/run.sh
#
# 1. venv at ${VENV:-<workspace>/target/venv-mcap} with the PyPI readers mcap ${MCAP_VERSION}
#    and mcap-ros2-support ${MCAP_ROS2_VERSION} (installed only when missing);
# 2. the node binaries (cargo build --release) and a lockstep run of sim1 for ${DURATION:-5} s
#    over DDS, all nodes inside a private network namespace (tests/e2e/run.sh --netns
#    launch_scripts/run_formation.sh), output in $OUT;
# 3. tests/mcap_check/check_mcap.py: schemas, channels, counts, times, every message decoded
#    and compared with trajectory.csv to 1e-12, the SVG figures parsed. Its last line is the
#    verdict ("mcap_check: N passed, M failed"); exit status 1 on any failure;
# 4. the same run with a split recording (plant_sim --record-split 2: run_0.mcap, run_1.mcap,
#    run_2.mcap, each file complete and holding its 2 s of log time), checked the same way.
set -uo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="${VENV:-$ROOT/target/venv-mcap}"
OUT="${MCAP_CHECK_OUT:-$ROOT/target/mcap-check/sim1}"
MCAP_VERSION="${MCAP_VERSION:-1.6.0}"
MCAP_ROS2_VERSION="${MCAP_ROS2_VERSION:-0.6.0}"
DURATION="${DURATION:-5}"

die() { echo "mcap_check: $*" >&2; echo "mcap_check: 0 passed, 1 failed"; exit 1; }

# ---- 1. Python environment -------------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
    echo "mcap_check: creating venv $VENV"
    python3 -m venv "$VENV" || die "python3 -m venv $VENV failed (apt-get install python3-venv?)"
fi
have="$("$VENV/bin/python" -c 'import importlib.metadata as m; print(m.version("mcap"), m.version("mcap-ros2-support"))' 2>/dev/null || true)"
if [ "$have" != "$MCAP_VERSION $MCAP_ROS2_VERSION" ]; then
    echo "mcap_check: installing mcap==$MCAP_VERSION mcap-ros2-support==$MCAP_ROS2_VERSION into $VENV"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check \
        "mcap==$MCAP_VERSION" "mcap-ros2-support==$MCAP_ROS2_VERSION" \
        || die "pip install mcap mcap-ros2-support failed"
fi

# ---- 2. a DDS run in a private network namespace ---------------------------------------------
cd "$ROOT" || die "cannot cd to $ROOT"
if [ -z "${FORMATION_BIN_DIR:-}" ]; then   # scripts/test.sh has built them and says where
    OPENBLAS_NUM_THREADS=1 cargo build --release -q -p agent_node -p pilot_node -p plant_sim \
        || die "building the node binaries failed"
fi
rm -rf "$OUT" && mkdir -p "$OUT" || die "cannot create $OUT"
echo "mcap_check: lockstep sim1 for $DURATION s over DDS (private network namespace) -> $OUT"
tests/e2e/run.sh --netns launch_scripts/run_formation.sh --scenario sim1 --duration "$DURATION" \
    --out "$OUT" >"$OUT/launch.log" 2>&1 \
    || { tail -n 20 "$OUT/launch.log" >&2; die "the run failed; see $OUT/launch.log"; }

# ---- 3. independent reader -------------------------------------------------------------------
"$VENV/bin/python" "$ROOT/tests/mcap_check/check_mcap.py" --dir "$OUT" || exit 1

# ---- 4. a split recording --------------------------------------------------------------------
SPLIT_OUT="$OUT-split"
rm -rf "$SPLIT_OUT" && mkdir -p "$SPLIT_OUT" || die "cannot create $SPLIT_OUT"
echo "mcap_check: the same run recorded in files of 2 s (--record-split 2) -> $SPLIT_OUT"
tests/e2e/run.sh --netns launch_scripts/run_formation.sh --scenario sim1 --duration "$DURATION" \
    --plant-args "--record-split 2" --out "$SPLIT_OUT" >"$SPLIT_OUT/launch.log" 2>&1 \
    || { tail -n 20 "$SPLIT_OUT/launch.log" >&2; die "the split run failed; see $SPLIT_OUT/launch.log"; }
cmp -s "$OUT/trajectory.csv" "$SPLIT_OUT/trajectory.csv" \
    || die "the split run's trajectory.csv differs from the first run's"
"$VENV/bin/python" "$ROOT/tests/mcap_check/check_mcap.py" --dir "$SPLIT_OUT" --split 2
