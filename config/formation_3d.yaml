# A 3-DOF formation: the paper's graph and weights, a regular tetrahedron as the shape (centroid
# at the steering point, gamma = 1/4 each). Use it with the paper's SISO gains (43), applied on
# every axis: launch_scripts/run_formation.sh --config config/formation_3d.yaml --scenario tumble
# Rotations about axes other than z are what only a 3-DOF formation allows.
name: tetra_3dof
dof: 3
weights:
  - [0.0, 0.5, 0.0, 0.0]
  - [0.0, 0.0, 0.5, 1.0]
  - [0.5, 0.0, 0.0, 0.0]
  - [0.0, 1.0, 0.0, 0.0]
shape:
  - [1.0, 1.0, 1.0]
  - [-1.0, -1.0, 1.0]
  - [-1.0, 1.0, -1.0]
  - [1.0, -1.0, -1.0]
sample_time: 0.01
scenarios:
  converge:
    duration: 20.0
    initial_positions:
      - [2.5, -0.5, 0.3]
      - [-2.0, 2.5, 1.7]
      - [0.5, -2.5, -2.0]
      - [3.0, 1.5, 0.5]
    initial_velocities:
      - [0.0, 0.2, 0.0]
      - [0.0, 0.0, -0.3]
      - [0.1, 0.0, 0.0]
      - [0.0, 0.0, 0.0]
  skew_axis:
    description: "1.2 rad about (1, 2, -1)/sqrt(6): tau = +0.3 rad/s^2 for 2 s, then -0.3 for 2 s"
    duration: 15.0
    pilot:
      script:
        - {start: 0.0, end: 2.0, angular: [0.12247448713915890, 0.24494897427831780, -0.12247448713915890]}
        - {start: 2.0, end: 4.0, angular: [-0.12247448713915890, -0.24494897427831780, 0.12247448713915890]}
  tumble:
    description: "tau about x, then about (0, 2, 1), then back: omega not parallel to tau; at rest after 4 s"
    duration: 15.0
    pilot:
      script:
        - {start: 0.0, end: 1.0, angular: [0.4, 0.0, 0.0]}
        - {start: 1.0, end: 2.0, angular: [0.0, 0.4, 0.2]}
        - {start: 2.0, end: 3.0, angular: [-0.4, 0.0, 0.0]}
        - {start: 3.0, end: 4.0, angular: [0.0, -0.4, -0.2]}
