controller:
  F:
    - [0.0, 0.0, 0.0]
    - [-0.9093685487107714, -13.837245991997941, 2.343126758782251]
    - [-3.7093315865476906, 2.128451307730212, -7.240109895890894]
  G:
    - [1.0]
    - [-3.437463700890063]
    - [-11.760063861328565]
  K:
    - [-9.002693199990732, -3.238009235673318, -10.95610425397113]
  H:
    - [-25.467581573273865]
design:
  source: synth_tool 0.1.0 from config/swarm100.yaml (modal formulation)
  graph_fingerprint: b5b534f714192b21
  design: per_axis
  region:
    r: 28.0
    qc: -30.0
    rho: 29.5
  dominant_pole_real: -0.6173961008918513
  worst_damping: 0.23237896453629095
  max_modulus: 14.522243004877692
  certified: true
  statistics:
    accepted_iterations: 6.0
    ccl_seconds: 1.0448
    extrapolated_iterations: 0.0
    interior_point_iterations: 113.0
    outer_iterations: 7.0
    sdp_almost_solved: 0.0
    sdp_cones: 24.0
    sdp_failures: 0.0
    sdp_variables: 372.0
    sdps: 6.0
    solver_seconds: 1.0435
    total_seconds: 1.1029
  notes: 'ccl stopped: target 29.5 reached'
