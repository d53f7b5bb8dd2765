# The paper's case study (section 7), one controller for the graph and every single-edge loss (issue 11 part 3): four agents in the plane, sensing graph (41)/(42).
# Units SI; positions in the inertial `world` frame (REP-103). Agents are numbered from 1 in
# every message; rows here are agents 1..N in order.
name: paper_robust
dof: 2
# alpha[i][j] > 0 iff agent i measures p_i - p_j (42), with the paper's weights
weights:
  - [0.0, 0.5, 0.0, 0.0]
  - [0.0, 0.0, 0.5, 1.0]
  - [0.5, 0.0, 0.0, 0.0]
  - [0.0, 1.0, 0.0, 0.0]
# desired offsets from the steering point (gamma = 0.25 [1 1 1 1]: the centre), metres
shape:
  - [1.0, 1.0]
  - [-1.0, 1.0]
  - [-1.0, -1.0]
  - [1.0, -1.0]
sample_time: 0.01
# G_r(s) of the paper's case is unstable on this set, so the synthesis starts from the paper's
# designed controller (43) (config/gains_paper.yaml), stable on every plant of the set
initial_controller:
  state_space:
    F:
      - [0.0, 0.0, 0.0]
      - [-1.11, -13.78, 2.03]
      - [-2.75, 2.03, -7.42]
    G:
      - [1.00]
      - [-3.15]
      - [-11.02]
    K:
      - [-7.25, -3.68, -12.45]
    H:
      - [-24.81]
# initial region of the paper: sigma = qc + rho = -0.05
region: {r: 28.0, qc: -30.0, rho: 29.95}
synthesis:
  order: 3
  integral_action: true
  design: per_axis
  formulation: modal
  # the main graph and every graph without one of its sensing edges that keeps a spanning tree
  robust: single_edge_loss
  shaping:
    tighten: sigma
    min_damping: 0.38
    target: -0.45
    step: 0.05
    min_step: 0.002
    grow: 1.25
    max_iterations: 200
    ccl_steps: 4
  refine:
    enabled: true
    min_damping: 0.37
  check_dt: 0.01
scenarios:
  sim1:
    description: "Simulation 1: out-of-formation start, no disturbance, steering point fixed"
    duration: 20.0
    initial_positions:
      - [2.5, -0.5]
      - [-2.0, 2.5]
      - [0.5, -2.5]
      - [3.0, 1.5]
  sim2:
    description: "Simulation 2: start in formation, constant disturbances from t = 1 s, steering controller to (0, 0)"
    duration: 60.0
    disturbances:
      start: 1.0
      accelerations:
        - [-2.4, -2.0]
        - [-2.0, 0.6]
        - [3.0, 2.6]
        - [2.2, -6.0]
    pilot:
      steering_controller:
        # G_steer(s) = 10 (s + 0.2)(s + 0.1) / (s (s + 2)), both axes
        num: [10.0, 3.0, 0.2]
        den: [1.0, 2.0, 0.0]
        reference: [0.0, 0.0]
  rotate:
    description: "The formation turns 90 degrees about z (tau^F = +pi/8 for 2 s, then -pi/8 for 2 s) and keeps its shape"
    duration: 15.0
    pilot:
      script:
        - {start: 0.0, end: 2.0, angular: [0.0, 0.0, 0.39269908169872414]}
        - {start: 2.0, end: 4.0, angular: [0.0, 0.0, -0.39269908169872414]}
