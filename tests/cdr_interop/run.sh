#!/usr/bin/env bash
# CDR interop check of formation_msgs against rosbags (ROS 2 Jazzy type store).
#
#   tests/cdr_interop/run.sh
#
# 1. venv at ${VENV:-<workspace>/target/venv-interop} with rosbags ${ROSBAGS_VERSION} (created and
#    installed only when missing, so repeated runs cost no network and about a second);
# 2. Rust export: samples serialized with RustDDS's CDR adapter -> $OUT/rust/*.bin, definitions;
# 3. Python compare: same samples built and serialized by rosbags, bytes compared, Rust bytes
#    decoded by rosbags, definitions parsed and checked against Jazzy -> $OUT/rosbags/*.bin;
# 4. Rust verify: rosbags bytes decoded by RustDDS and compared with the samples;
# 5. summary: every failure, then "cdr_interop: N passed, M failed"; exit status 1 on any failure.
set -uo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="${VENV:-$ROOT/target/venv-interop}"
OUT="${CDR_INTEROP_OUT:-$ROOT/target/cdr-interop}"
ROSBAGS_VERSION="${ROSBAGS_VERSION:-0.11.9}"
CHECK="$ROOT/tests/cdr_interop/check_cdr.py"

die() { echo "cdr_interop: $*" >&2; echo "cdr_interop: 0 passed, 1 failed"; exit 1; }

# ---- 1. Python environment -------------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
    echo "cdr_interop: creating venv $VENV"
    python3 -m venv "$VENV" || die "python3 -m venv $VENV failed (apt-get install python3-venv?)"
fi
have="$("$VENV/bin/python" -c 'import importlib.metadata as m; print(m.version("rosbags"))' 2>/dev/null || true)"
if [ "$have" != "$ROSBAGS_VERSION" ]; then
    echo "cdr_interop: installing rosbags==$ROSBAGS_VERSION into $VENV"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check "rosbags==$ROSBAGS_VERSION" \
        || die "pip install rosbags==$ROSBAGS_VERSION failed"
fi

rm -rf "$OUT" && mkdir -p "$OUT" || die "cannot create $OUT"
cd "$ROOT" || die "cannot cd to $ROOT"

# ---- 2. Rust export --------------------------------------------------------------------------
# (formation_msgs' test cdr_interop, selected from the workspace: the workspace's feature set, so
# the test command's one build serves it; `-p formation_msgs` resolves other features, rebuilds)
echo "cdr_interop: Rust export (RustDDS CDR) -> $OUT"
CDR_INTEROP_DIR="$OUT" CDR_INTEROP_PHASE=export \
    cargo test --release --quiet --workspace --test cdr_interop \
    || die "the Rust test (export phase) failed; see above"

# ---- 3. Python compare -----------------------------------------------------------------------
echo "cdr_interop: rosbags compare"
"$VENV/bin/python" "$CHECK" compare --dir "$OUT"
compare_status=$?
[ -f "$OUT/results_python.json" ] || die "check_cdr.py compare crashed (exit $compare_status); see above"

# ---- 4. Rust verify (decode rosbags' bytes with RustDDS) -------------------------------------
echo "cdr_interop: RustDDS decodes rosbags bytes"
CDR_INTEROP_DIR="$OUT" CDR_INTEROP_PHASE=verify \
    cargo test --release --quiet --workspace --test cdr_interop interop_exchange
verify_status=$?

# ---- 5. Summary (its last line is the verdict) -------------------------------------------------
if [ "$compare_status" -ne 0 ] || [ "$verify_status" -ne 0 ]; then
    echo "cdr_interop: mismatches found (compare exit $compare_status, verify exit $verify_status); files in $OUT" >&2
fi
"$VENV/bin/python" "$CHECK" summary --dir "$OUT"
summary_status=$?
if [ "$summary_status" -ne 0 ] || [ "$compare_status" -ne 0 ] || [ "$verify_status" -ne 0 ]; then
    exit 1
fi
