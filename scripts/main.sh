#!/usr/bin/env bash
# The main job on the paper's case: analysis of the paper's own controllers, CCL synthesis of
# new gains with its report, the refinement beyond the paper, its margins, the discrete design
# at 100 Hz and the single-edge-loss robust design. Outputs in ${OUT:-out}/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# OpenBLAS threads only add system time on the small PSD cones of the SDPs
export OPENBLAS_NUM_THREADS=1
cargo build --release -q -p synth_tool
out=${OUT:-out}
mkdir -p "$out/synthesis" "$out/refined"
tool=./target/release/synth_tool

echo "== paper's initial controller G_r(s) on the paper's graph"
$tool analyze --config config/paper_case.yaml
echo
echo "== paper's gains (43), with the sampled-data check at 100 Hz"
$tool analyze --config config/paper_case.yaml --gains config/gains_paper.yaml --dt 0.01
echo
echo "== CCL synthesis (config/paper_case.yaml: damping-aware discs to sigma = -0.62, floor 0.38)"
$tool synth --config config/paper_case.yaml --out "$out/gains_synth.yaml" \
  --report "$out/synthesis" --json "$out/synthesis/run.json" --quiet
echo
echo "== CCL + refinement (damping >= 0.5, r = 28 kept)"
$tool synth --config config/paper_case.yaml --out "$out/gains_refined.yaml" --refine --min-damping 0.5 \
  --report "$out/refined" --json "$out/refined/run.json" --quiet
echo
echo "== the refined gains' margins: command delay, actuator lag (measured, not certified)"
$tool analyze --config config/paper_case.yaml --gains "$out/gains_refined.yaml" --delay-margin \
  --lag-margin --lag 0.05 | sed -n '/^margins/,$p'
echo
echo "== discrete design at the deployment rate (100 Hz): the sampled loop the agents run, certified"
mkdir -p "$out/discrete"
$tool synth --config config/paper_case.yaml --out "$out/gains_discrete.yaml" --discrete --dt 0.01 \
  --report "$out/discrete" --quiet
echo
echo "== one controller for the paper's graph with any one sensing edge lost (single_edge_loss)"
$tool synth --config config/paper_robust.yaml --out "$out/gains_robust.yaml" --quiet
echo
echo "gains: $out/gains_synth.yaml, $out/gains_refined.yaml, $out/gains_discrete.yaml, $out/gains_robust.yaml; reports: $out/synthesis/report.md, $out/refined/report.md"
echo
echo "== the paper's Simulation 2 over DDS with the synthesised gains (plant_sim, pilot, 4 agents)"
cargo build --release -q -p agent_node -p pilot_node -p plant_sim
run=(launch_scripts/run_formation.sh --scenario sim2 --gains "$out/gains_synth.yaml" --out "$out/sim2")
if [ "$(id -u)" = 0 ] && command -v unshare >/dev/null; then
  # a private network namespace: no DDS packet can leave this machine
  tests/e2e/run.sh --netns "${run[@]}"
else
  # not root: the launch script restricts every participant to loopback
  "${run[@]}"
fi
echo "trajectory and summary: $out/sim2/trajectory.csv, $out/sim2/summary.json"
cat "$out/sim2/summary.json"
