#!/usr/bin/env bash
# Start-up under a flood of malformed RTPS: N short real-time runs of the paper's case (sim1,
# 2 s), each with junk.py started 50 ms before the nodes and aimed (every other datagram) at
# 127.0.0.1:7400, 7401, 7410 and 7411, the ports of the participant that binds first, at
# 15 000 datagrams/s for 6 s. A run "stalls" when plant_sim's start-up timeout (15 s) passes
# before every node answered step 0. Prints one line per run and a summary table; exit status 1
# if any run stalled. In a private network namespace (tests/e2e/run.sh --netns: root,
# `unshare -n`, only lo), like tests/fault_inject/run.sh, whose venv it uses.
#
# This is the scenario that found RustDDS patch 8 (vendor/README.md): before it, 3 of 40 and
# 1 of 40 start-ups stalled on this machine, the participant at 7410/7411 never discovering
# anyone. Not part of the test command (about 6 s per run, and a stall was a 1-in-10 event);
# the deterministic guard is the RustDDS unit test named there.
#
#   tests/fault_inject/startup_flood.sh [N]     N runs (default 20); outputs in
#                                                target/startup-flood/ (stalled runs kept)
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
N="${1:-20}"
case "$N" in '' | *[!0-9]*) echo "startup_flood: N must be a whole number, not \`$N\`" >&2; exit 2 ;; esac
VENV="${CYCLONE_VENV:-$ROOT/target/venv-cyclone}"
OUT="$ROOT/target/startup-flood"
BIN="${FORMATION_BIN_DIR:-$ROOT/target/release}"
if [ "${2:-}" != --inside ]; then
    [ -x "$VENV/bin/python" ] || { echo "startup_flood: no $VENV: run tests/fault_inject/run.sh once" >&2; exit 2; }
    if [ -z "${FORMATION_BIN_DIR:-}" ]; then
        (cd "$ROOT" && cargo build --release -q -p agent_node -p pilot_node -p plant_sim)
    fi
    exec env -u ROS_DOMAIN_ID FORMATION_BIN_DIR="$BIN" "$ROOT/tests/e2e/run.sh" --netns bash "$0" "$N" --inside
fi

cd "$ROOT"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
rm -rf "$OUT"
mkdir -p "$OUT"
stalled=0
for k in $(seq 1 "$N"); do
    R="$OUT/run$k"
    mkdir -p "$R"
    "$VENV/bin/python" tests/fault_inject/junk.py --summary "$R/junk.json" --seconds 6 --max 300000 \
        --rate 15000 --ports 7400,7401,7410,7411 >"$R/junk.log" 2>&1 &
    junk=$!
    sleep 0.05
    rc=0
    launch_scripts/run_formation.sh --config config/paper_case.yaml --scenario sim1 --duration 2 \
        --realtime --bin-dir "$BIN" --out "$R/run" --plant-args "--startup-timeout 15" \
        >"$R/launch.out" 2>"$R/launch.log" || rc=$?
    wait "$junk" || true
    if [ $rc -ne 0 ]; then
        echo "run $k: the launch script exited $rc ($R/launch.log)"
        stalled=$((stalled + 1))
    elif grep -q "starting anyway" "$R/run/logs/plant_sim.log"; then
        echo "run $k: STALLED: not every node answered step 0 within 15 s ($R/run/logs)"
        grep -h "stopping; stats" "$R"/run/logs/agent_*.log | sed 's/^.*\]: /  /' | cut -c1-140
        stalled=$((stalled + 1))
    else
        t=$(grep -h "every node answered step 0" "$R/run/logs/plant_sim.log" | head -1 |
            sed 's/^\[[A-Z]*\] \[\([0-9.]*\)\].*/\1/')
        t0=$(head -1 "$R/run/logs/plant_sim.log" | sed 's/^\[[A-Z]*\] \[\([0-9.]*\)\].*/\1/')
        echo "run $k: started, every node answered step 0 $(python3 -c "print(f'{$t - $t0:.2f}')") s after plant_sim"
        rm -rf "$R"
    fi
done
echo
echo "| start-ups | stalled (> 15 s) |"
echo "|---|---|"
echo "| $N | $stalled |"
[ $stalled -eq 0 ]
