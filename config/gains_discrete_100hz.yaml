controller_discrete:
  dt: 0.01
  Phi:
    - [1.0, 0.0, 0.0]
    - [0.0007634538289851575, 1.0602103488342676, 0.09870561821870666]
    - [0.00014449379594741343, -0.43145559410711926, 0.5786111823393654]
  Gamma:
    - [0.01]
    - [0.18565974848676017]
    - [-0.6881410442881472]
  K:
    - [-47.47799124293882, 62.16241060772622, -119.52895366311141]
  H:
    - [-340.1910106613647]
design:
  source: synth_tool 0.1.0 --discrete from config/paper_case.yaml (dt = 0.01 s)
  graph_fingerprint: 3628c78be667d96c
  design: per_axis
  z_region:
    dt: 0.01
    radius: 0.980270088474486
    c: 0.7523912111991029
    rho: 0.22867553210471409
    third:
    - 0.9999999986562738
    - 0.25937037686650716
  certified_damping: 0.3385312644667776
  dominant_pole_real: -1.992915770907985
  worst_damping: 0.501210516129044
  max_modulus: 27.95499930563215
  certified: true
  statistics:
    certified_decay: -1.992714480418709
    max_abs_z: 0.9802681152860147
    refine_evaluations: 33404.0
    total_seconds: 7.688
  notes: 'sampled-loop design; refinement: decay target bracketed in [1.9913, 1.9934]; continuous CCL start: sigma -0.6200 (target 1 reached), 14 SDPs; continuous refinement start: sigma -2.1842'
