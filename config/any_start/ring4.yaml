# Any start (issue 11 part 4): a directed ring of 4 agents (agent i measures agent i+1, unit
# weights) on which the paper's initial controller G_r(s) leaves some formation mode unstable.
# synth_tool synth starts from the smallest region of the shaping family that holds G_r's
# poles (sigma > 0) and CCL stabilises first; --strict-start refuses it instead.
name: ring4_any_start
dof: 2
weights:
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
  - [1.0, 0.0, 0.0, 0.0]
shape:
  - [2.0, 0.0]
  - [0.0, 2.0]
  - [-2.0, 0.0]
  - [-0.0, -2.0]
sample_time: 0.01
# G_r(s) = -84.88 (s^2 + 1.02 s + 0.42) / (s (s^2 + 10.20 s + 41.61)), per axis
initial_controller:
  transfer_function:
    num: [-84.88, -86.5776, -35.6496]
    den: [1.0, 10.20, 41.61, 0.0]
# the paper's initial region (sigma = -0.05): G_r misses it on this graph
region: {r: 28.0, qc: -30.0, rho: 29.95}
synthesis:
  order: 3
  integral_action: true
  design: per_axis
  formulation: modal
  shaping:
    tighten: rho
    step: 0.1
    min_step: 0.001
    grow: 1.5
    max_iterations: 60
    ccl_steps: 4
    target: 29.9
  check_dt: 0.01
