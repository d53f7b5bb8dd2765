controller_discrete:
  dt: 0.01
  Phi:
    - [1.0, 0.0, 0.0]
    - [0.0018142175163321634, 1.1475063632097817, 0.0648875902633558]
    - [0.0005604251597539885, -1.4257091995393092, 0.49059380882965054]
  Gamma:
    - [0.01]
    - [0.0706196108855999]
    - [-0.491221789418561]
  K:
    - [-76.89286273398815, 86.49158810899293, -180.01498344576663]
  H:
    - [-341.64386228404146]
design:
  source: synth_tool 0.1.0 --discrete from config/paper_case.yaml (dt = 0.01 s)
  graph_fingerprint: 3628c78be667d96c
  design: per_axis
  z_region:
    dt: 0.01
    radius: 0.9801867772423423
    c: 0.7533164452523291
    rho: 0.22767951435782546
    third:
    - 0.9999999986562738
    - 0.25991487426504034
  certified_damping: 0.3399811991033497
  dominant_pole_real: -2.0014158030875455
  worst_damping: 0.5002032450505416
  max_modulus: 27.96558676711319
  certified: true
  statistics:
    certified_decay: -2.0012136454501688
    max_abs_z: 0.9801847957219144
    refine_evaluations: 60532.0
    total_seconds: 9.1433
  notes: 'sampled-loop design; refinement: decay target bracketed in [2.0012, 2.0017]; continuous CCL start: sigma -0.6200 (target 1 reached), 14 SDPs; continuous refinement start: sigma -2.1842'
