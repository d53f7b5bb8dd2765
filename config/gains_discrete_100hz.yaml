controller_discrete:
  dt: 0.01
  Phi:
    - [1.0, 0.0, 0.0]
    - [-0.0016135664342296929, 0.7139626342923149, 0.026579868389882067]
    - [-0.0002485357215358807, 0.16176915407583198, 0.9232272973756798]
  Gamma:
    - [0.01]
    - [0.4671146465639853]
    - [-0.5267674734164305]
  K:
    - [-43.21515693894597, 179.36193752558717, -19.755481893436578]
  H:
    - [-341.38621861837413]
design:
  source: synth_tool 0.1.0 --discrete from config/paper_case.yaml (dt = 0.01 s)
  graph_fingerprint: 3628c78be667d96c
  design: per_axis
  z_region:
    dt: 0.01
    radius: 0.9802309349860175
    c: 0.7528451375547726
    rho: 0.22819021173264964
    third:
    - 0.9999999986562738
    - 0.2599452848092674
  certified_damping: 0.33921220551406617
  dominant_pole_real: -1.9969104113234215
  worst_damping: 0.500656217998701
  max_modulus: 27.95616260921183
  certified: true
  statistics:
    certified_decay: -1.9967087133219488
    max_abs_z: 0.9802289578818058
    refine_evaluations: 42087.0
    total_seconds: 2.9926
  notes: 'sampled-loop design; refinement: decay target bracketed in [1.9965, 1.9970]; continuous CCL start: sigma -0.6200 (target 1 reached), 14 SDPs; continuous refinement start: sigma -2.1842'
