#!/usr/bin/env bash
# The main job: analyse the paper's case (initial controller and the paper's gains (43)).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# OpenBLAS threads only add system time on the small PSD cones of the SDPs
export OPENBLAS_NUM_THREADS=1
cargo build --release -q -p synth_tool
out=${OUT:-out}
mkdir -p "$out"
echo "== paper's initial controller G_r(s) on the paper's graph"
./target/release/synth_tool analyze --config config/paper_case.yaml
echo
echo "== paper's gains (43)"
./target/release/synth_tool analyze --config config/paper_case.yaml --gains config/gains_paper.yaml --dt 0.01
echo
mkdir -p "$out/synthesis"
echo "== CCL synthesis of the paper's case (shaping from config/paper_case.yaml), report in $out/synthesis"
./target/release/synth_tool synth --config config/paper_case.yaml --out "$out/gains_synth.yaml" --report "$out/synthesis" --json "$out/synthesis/run.json"
echo
./target/release/synth_tool analyze --config config/paper_case.yaml --gains "$out/gains_synth.yaml"
