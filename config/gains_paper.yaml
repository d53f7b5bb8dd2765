# The paper's designed controller (43), per axis (SISO), used on both axes.
controller:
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
design:
  source: "paper, eq. (43), after 82 performance-shaping iterations"
  design: per_axis
  region: {r: 28.0, qc: -30.0, rho: 29.54}
