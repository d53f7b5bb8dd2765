#!/usr/bin/env bash
# The main job: analyse the paper's case (initial controller and the paper's gains (43)).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build --release -q -p synth_tool
out=${OUT:-out}
mkdir -p "$out"
echo "== paper's initial controller G_r(s) on the paper's graph"
./target/release/synth_tool analyze --config config/paper_case.yaml
echo
echo "== paper's gains (43)"
./target/release/synth_tool analyze --config config/paper_case.yaml --gains config/gains_paper.yaml --dt 0.01
