#!/usr/bin/env bash
# Regenerates the pictures and the literal summary.json under docs/ from real runs of the
# nodes over DDS (in a private network namespace when root, else loopback-only discovery):
#   docs/sim2/      the paper's Simulation 2 in lockstep (plant_sim + pilot + 4 agent
#                   processes): trajectories.svg, formation_errors.svg, positions.svg,
#                   summary.json (bit-identical run to run, except the wall-clock figures)
#   docs/rotate/    the rotate scenario in real time at 100 Hz (the same files)
# Nothing here is drawn by hand: the figures are plant_sim's own (formation_ros::plot).
#   bash scripts/make_docs.sh
set -euo pipefail
cd "$(dirname "$0")/.."
export OPENBLAS_NUM_THREADS=1
cargo build --release -q -p agent_node -p pilot_node -p plant_sim
work=target/docs-run
rm -rf "$work"
run() { # name, launch arguments...
    local name="$1"; shift
    local cmd=(launch_scripts/run_formation.sh --out "$work/$name" "$@")
    if [ "$(id -u)" = 0 ] && command -v unshare >/dev/null; then
        tests/e2e/run.sh --netns "${cmd[@]}" >/dev/null
    else
        "${cmd[@]}" >/dev/null
    fi
    mkdir -p "docs/$name"
    cp "$work/$name"/{trajectories.svg,formation_errors.svg,positions.svg,summary.json} "docs/$name/"
    echo "make_docs: docs/$name from $*"
}
run sim2 --scenario sim2
run rotate --scenario rotate --realtime
