controller:
  F:
    - [0.0, 0.0, 0.0]
    - [-1.11, -13.78, 2.03]
    - [-2.75, 2.03, -7.42]
  G:
    - [1.0]
    - [-3.15]
    - [-11.02]
  K:
    - [-7.25, -3.68, -12.45]
  H:
    - [-24.81]
design:
  source: golden
  graph_fingerprint: 3628c78be667d96c
  design: per_axis
  region:
    r: 28.0
    qc: -30.0
    rho: 29.54
