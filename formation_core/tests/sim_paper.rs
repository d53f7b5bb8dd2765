//! The paper's case study (section 7) run through the in-process lockstep simulator, plus the
//! agent's and the pilot's behaviour on their own. Config from `config/paper_case.yaml` and the
//! paper's gains (43) from `config/gains_paper.yaml`. Measured figures are printed (run with
//! `--nocapture` to see them).

use std::time::Instant;

use formation_core::agent::{Agent, SteeringInput};
use formation_core::closed_loop::FormationModel;
use formation_core::config::{Pilot as PilotSpec, Scenario, Segment};
use formation_core::linalg;
use formation_core::lti::zoh;
use formation_core::pilot::{Pilot, SteeringCommand};
use formation_core::sim::{simulate, trajectory_csv, SimResult};
use formation_core::{CoreError, Formation, Gains, C64};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

fn load() -> (Formation, Gains) {
    let dir = env!("CARGO_MANIFEST_DIR");
    let f = std::fs::read_to_string(format!("{dir}/../config/paper_case.yaml")).unwrap();
    let g = std::fs::read_to_string(format!("{dir}/../config/gains_paper.yaml")).unwrap();
    (
        Formation::from_yaml_str(&f, "paper_case.yaml").unwrap(),
        Gains::from_yaml_str(&g, "gains_paper.yaml").unwrap(),
    )
}

fn run(f: &Formation, g: &Gains, sc: &Scenario) -> SimResult {
    let t0 = Instant::now();
    let r = simulate(f, g.continuous().unwrap(), sc, f.sample_time).unwrap();
    println!(
        "{}: {} steps in {:.1} ms; final max formation error {:.3e} m, peak {:.3e} m, \
         steering point {:?} -> {:?}",
        sc.name,
        r.summary.steps,
        t0.elapsed().as_secs_f64() * 1e3,
        r.summary.max_final_formation_error,
        r.summary.peak_formation_error,
        r.summary.initial_steering_point.as_slice(),
        r.summary.final_steering_point.as_slice()
    );
    r
}

fn max_steering_drift(r: &SimResult) -> f64 {
    let p0 = r.records[0].steering_point;
    r.records
        .iter()
        .map(|x| (x.steering_point - p0).norm())
        .fold(0.0, f64::max)
}

/// Simulation 1: out-of-formation start, no disturbance. Targets: final max formation error
/// < 1e-3 m at 20 s; the steering point does not move (Theorem 1), within 1e-9 m at every step.
#[test]
fn sim1_formation_converges_and_steering_point_stays() {
    let (f, g) = load();
    let sc = f.scenario("sim1").unwrap();
    let r = run(&f, &g, sc);
    assert_eq!(r.summary.steps, 2000);
    assert!((r.summary.final_time - 20.0).abs() < 1e-9);
    assert!(
        r.summary.peak_formation_error > 1.0,
        "the start is out of formation"
    );
    assert!(
        r.summary.max_final_formation_error < 1e-3,
        "{}",
        r.summary.max_final_formation_error
    );
    // the steering point starts at gamma p(0) = (1, 0.25)
    let p0 = r.summary.initial_steering_point;
    assert!((p0 - Vector3::new(1.0, 0.25, 0.0)).norm() < 1e-12, "{p0}");
    let drift = max_steering_drift(&r);
    println!("sim1: steering point drift {drift:.3e} m");
    assert!(drift < 1e-9, "{drift}");
}

/// Simulation 2: constant, different disturbances from t = 1 s and the steering controller
/// G_steer to (0, 0), 60 s. Targets: formation errors back below 1e-3 m (integral action of the
/// formation controller) and the steering point back within 1e-2 m of (0, 0) (integral action
/// of G_steer).
#[test]
fn sim2_rejects_disturbances() {
    let (f, g) = load();
    let sc = f.scenario("sim2").unwrap();
    assert!((sc.duration - 60.0).abs() < 1e-12);
    let r = run(&f, &g, sc);
    // the disturbances do break the formation and push the steering point ...
    assert!(r.summary.peak_formation_error > 0.5);
    let peak_ps = r
        .records
        .iter()
        .map(|x| x.steering_point.norm())
        .fold(0.0, f64::max);
    println!("sim2: peak |p^s| {peak_ps:.4} m");
    assert!(peak_ps > 0.3);
    // ... not before t = 1 s (disturbances switch on at the first sample t_k >= 1)
    let k1 = r.records.iter().position(|x| x.t >= 1.0 - 1e-12).unwrap();
    assert_eq!(k1, 100);
    assert!(r.records[k1]
        .formation_errors
        .iter()
        .all(|e| e.norm() < 1e-12));
    assert!(r.records[k1 + 1]
        .formation_errors
        .iter()
        .any(|e| e.norm() > 1e-6));
    // and both are rejected
    assert!(
        r.summary.max_final_formation_error < 1e-3,
        "{}",
        r.summary.max_final_formation_error
    );
    let ps = r.summary.final_steering_point;
    assert!(ps.norm() < 1e-2, "{ps}");
    // the steering point moves along a straight line (both axes have the same dynamics and the
    // forces are constant): p^s(t) is parallel to gamma f = (0.2, -1.2)
    let dir = Vector3::new(0.2, -1.2, 0.0).normalize();
    for x in &r.records {
        let off = x.steering_point - dir * x.steering_point.dot(&dir);
        assert!(off.norm() < 1e-9, "{off}");
    }
}

/// Rotation about z by pi/2 (tau^F = +pi/8 for 2 s, -pi/8 for 2 s), 15 s. Target: the relative
/// positions of every pair at the end equal the shape rotated by 90 degrees within 1e-3 m.
#[test]
fn rotate_turns_the_shape_by_a_quarter_turn() {
    let (f, g) = load();
    let sc = f.scenario("rotate").unwrap();
    let r = run(&f, &g, sc);
    let last = r.records.last().unwrap();
    let rz = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let mut worst = 0.0f64;
    for i in 0..4 {
        for j in 0..4 {
            let want = rz * (f.shape[i] - f.shape[j]);
            worst = worst.max((last.p[i] - last.p[j] - want).norm());
        }
    }
    println!("rotate: worst pair error at 15 s {worst:.3e} m");
    assert!(worst < 1e-3, "{worst}");
    assert!(max_steering_drift(&r) < 1e-9);
    // the broadcast orientation at the end is the quarter turn, at rest
    assert!((last.steering.q.rotation() - rz).norm() < 1e-12);
    assert!(last.steering.omega.norm() < 1e-12);
}

/// Per-axis discrete closed loop of the paper's case, state `(p - shape, v, xi)` for one axis:
/// `p+ = p + dt v + dt^2/2 u`, `v+ = v + dt u`, `xi+ = (I (x) Phi) xi + (L (x) Gamma) p~`,
/// `u = (I (x) K) xi + H L p~`. Returns (A_d, A-bar continuous).
fn closed_loops(f: &Formation, g: &Gains, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let c = g.continuous().unwrap();
    let (n, q) = (f.agents(), c.order());
    let l = f.graph.laplacian();
    let h = c.h[(0, 0)];
    let i = DMatrix::<f64>::identity(n, n);
    let ik = linalg::kron(&i, &c.k);
    let (phi, gam) = zoh(&c.f, &c.g, dt).unwrap();
    let sz = 2 * n + q * n;
    let mut ad = DMatrix::<f64>::zeros(sz, sz);
    ad.view_mut((0, 0), (n, n))
        .copy_from(&(&i + &l * (h * dt * dt / 2.0)));
    ad.view_mut((0, n), (n, n)).copy_from(&(&i * dt));
    ad.view_mut((0, 2 * n), (n, q * n))
        .copy_from(&(&ik * (dt * dt / 2.0)));
    ad.view_mut((n, 0), (n, n)).copy_from(&(&l * (h * dt)));
    ad.view_mut((n, n), (n, n)).copy_from(&i);
    ad.view_mut((n, 2 * n), (n, q * n)).copy_from(&(&ik * dt));
    ad.view_mut((2 * n, 0), (q * n, n))
        .copy_from(&linalg::kron(&l, &gam));
    ad.view_mut((2 * n, 2 * n), (q * n, q * n))
        .copy_from(&linalg::kron(&i, &phi));
    let mut ac = DMatrix::<f64>::zeros(sz, sz);
    ac.view_mut((0, n), (n, n)).copy_from(&i);
    ac.view_mut((n, 0), (n, n)).copy_from(&(&l * h));
    ac.view_mut((n, 2 * n), (n, q * n)).copy_from(&ik);
    ac.view_mut((2 * n, 0), (q * n, n))
        .copy_from(&linalg::kron(&l, &c.g));
    ac.view_mut((2 * n, 2 * n), (q * n, q * n))
        .copy_from(&linalg::kron(&i, &c.f));
    (ad, ac)
}

/// Dominant sampled-data formation pole `ln(z)/dt` (the eigenvalues z = 1 of the steering
/// double integrator and of F's integrator in the gamma-average mode left out), one axis.
fn sampled_dominant(f: &Formation, g: &Gains, dt: f64) -> C64 {
    let (ad, _) = closed_loops(f, g, dt);
    // z = 1 is a triple, defective eigenvalue (a Jordan block): its computed copies scatter by
    // ~eps^(1/3) around 1, so they are recognised in the s-plane, |ln z / dt| < 0.05 rad/s.
    let s: Vec<C64> = linalg::eigenvalues(&ad)
        .unwrap()
        .iter()
        .map(|z| z.ln() / dt)
        .collect();
    assert_eq!(s.iter().filter(|x| x.norm() < 0.05).count(), 3, "{s:?}");
    s.into_iter()
        .filter(|x| x.norm() >= 0.05)
        .max_by(|a, b| {
            a.re.partial_cmp(&b.re)
                .unwrap()
                .then(a.im.partial_cmp(&b.im).unwrap())
        })
        .unwrap()
}

/// Sim 1 against the models, tolerances stated per check:
/// (a) the lockstep run equals the exact discrete closed loop x+ = A_d x to rounding (1e-9 m);
/// (b) it follows the continuous-time closed loop (26), x(t) = e^{A-bar t} x(0), loosely: every
///     formation error within 5 % of the largest initial one (ZOH effects, O(dt));
/// (c) the sampled-data dominant pole tends to the continuous one, -0.617 +/- 0.373j, at first
///     order in dt (|shift| < 0.03 at 10 ms, < 0.004 at 1 ms);
/// (d) the envelope of |e(t)| decays at roughly the dominant rate: least-squares slope of
///     ln |e| over [10, 38] s within 0.05 of -0.617 (nearby poles -0.685 +/- 0.166j and
///     -0.723 +/- 0.663j bias the estimate; 40 s run).
#[test]
fn sim1_matches_the_discrete_and_continuous_closed_loop() {
    let (f, g) = load();
    let mut sc = f.scenario("sim1").unwrap().clone();
    sc.duration = 40.0;
    let dt = f.sample_time;
    let r = run(&f, &g, &sc);
    let (ad, ac) = closed_loops(&f, &g, dt);
    let n = f.agents();
    let (mut dev_d, mut dev_c, mut e0) = (0.0f64, 0.0f64, 0.0f64);
    for ax in 0..2 {
        let mut x = DVector::<f64>::zeros(ad.nrows());
        for a in 0..n {
            x[a] = sc.initial_positions[a][ax] - f.shape[a][ax];
            x[n + a] = sc.initial_velocities[a][ax];
        }
        let x0 = x.clone();
        for (k, rec) in r.records.iter().enumerate() {
            for a in 0..n {
                dev_d = dev_d
                    .max((rec.p[a][ax] - f.shape[a][ax] - x[a]).abs())
                    .max((rec.v[a][ax] - x[n + a]).abs());
            }
            if k % 10 == 0 {
                let xc = (&ac * rec.t).exp() * &x0;
                for (ei, &(i, j)) in r.edges.iter().enumerate() {
                    let e = xc[i] - xc[j];
                    if k == 0 {
                        e0 = e0.max(e.abs());
                    }
                    dev_c = dev_c.max((rec.formation_errors[ei][ax] - e).abs());
                }
            }
            x = &ad * x;
        }
    }
    println!("sim1 vs discrete closed loop: {dev_d:.3e} m; vs continuous: {dev_c:.3e} m (initial max edge error {e0} m)");
    assert!(dev_d < 1e-9, "{dev_d}");
    assert!(dev_c < 0.05 * e0, "{dev_c}");

    let cont = FormationModel::new(&f.graph)
        .unwrap()
        .formation_poles(g.continuous().unwrap())
        .unwrap()
        .into_iter()
        .max_by(|a, b| {
            a.re.partial_cmp(&b.re)
                .unwrap()
                .then(a.im.partial_cmp(&b.im).unwrap())
        })
        .unwrap();
    assert!((cont - C64::new(-0.6170, 0.3728)).norm() < 1e-3, "{cont}");
    let s10 = sampled_dominant(&f, &g, 0.01);
    let s1 = sampled_dominant(&f, &g, 0.001);
    println!(
        "dominant pole: continuous {cont:.4}, sampled 10 ms {s10:.4}, 1 ms {s1:.4}; shifts {:.4}, {:.4}",
        (s10 - cont).norm(),
        (s1 - cont).norm()
    );
    assert!((s10 - cont).norm() < 0.03);
    assert!((s1 - cont).norm() < 0.004);

    let en: Vec<(f64, f64)> = r
        .records
        .iter()
        .map(|x| {
            let e2: f64 = x.formation_errors.iter().map(|e| e.norm_squared()).sum();
            (x.t, e2.sqrt().ln())
        })
        .filter(|(t, _)| (10.0..=38.0).contains(t))
        .collect();
    let m = en.len() as f64;
    let (mt, my) = (
        en.iter().map(|x| x.0).sum::<f64>() / m,
        en.iter().map(|x| x.1).sum::<f64>() / m,
    );
    let sxy: f64 = en.iter().map(|(t, y)| (t - mt) * (y - my)).sum();
    let sxx: f64 = en.iter().map(|(t, _)| (t - mt).powi(2)).sum();
    let slope = sxy / sxx;
    println!("sim1: envelope decay rate (LS slope of ln|e| on [10, 38] s) {slope:.4} 1/s");
    assert!((slope - -0.617).abs() < 0.05, "{slope}");
}

/// Two runs with identical inputs are bit-identical (records and CSV); with sensor noise, the
/// same seed reproduces the run and another seed changes it.
#[test]
fn simulation_is_deterministic() {
    let (f, g) = load();
    let sc = f.scenario("sim2").unwrap();
    let a = simulate(&f, g.continuous().unwrap(), sc, f.sample_time).unwrap();
    let b = simulate(&f, g.continuous().unwrap(), sc, f.sample_time).unwrap();
    assert_eq!(a, b);
    for (x, y) in a.records.iter().zip(&b.records) {
        for (p, q) in x.p.iter().chain(&x.u).zip(y.p.iter().chain(&y.u)) {
            for k in 0..3 {
                assert_eq!(p[k].to_bits(), q[k].to_bits());
            }
        }
    }
    assert_eq!(trajectory_csv(&a), trajectory_csv(&b));

    let mut noisy = f.scenario("sim1").unwrap().clone();
    noisy.sensor_noise = Some((0.01, 7));
    let n1 = simulate(&f, g.continuous().unwrap(), &noisy, f.sample_time).unwrap();
    let n2 = simulate(&f, g.continuous().unwrap(), &noisy, f.sample_time).unwrap();
    assert_eq!(trajectory_csv(&n1), trajectory_csv(&n2));
    noisy.sensor_noise = Some((0.01, 8));
    let n3 = simulate(&f, g.continuous().unwrap(), &noisy, f.sample_time).unwrap();
    assert_ne!(trajectory_csv(&n1), trajectory_csv(&n3));
    // the formation still converges, to the noise level
    println!(
        "sim1 with 1 cm sensor noise: final max formation error {:.3e} m, steering point drift {:.3e} m",
        n1.summary.max_final_formation_error,
        max_steering_drift(&n1)
    );
    assert!(n1.summary.max_final_formation_error < 0.1);
}

#[test]
fn csv_has_the_dof_columns_and_one_row_per_agent_and_sample() {
    let (f, g) = load();
    let mut sc = f.scenario("sim1").unwrap().clone();
    sc.duration = 0.05;
    let r = simulate(&f, g.continuous().unwrap(), &sc, f.sample_time).unwrap();
    let csv = trajectory_csv(&r);
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "t,agent,px,py,vx,vy,ux,uy");
    assert_eq!(lines.len(), 1 + 6 * 4);
    assert_eq!(
        lines[1],
        "0.0,1,2.5,-0.5,0.0,0.0,".to_string()
            + &{
                let u = r.records[0].u[0];
                format!("{:?},{:?}", u.x, u.y)
            }
    );
    assert!(lines[4].starts_with("0.0,4,3.0,1.5,"));
    for l in &lines[1..] {
        assert_eq!(l.split(',').count(), 8);
        assert!(l.split(',').all(|x| x.parse::<f64>().is_ok()));
    }
}

fn steering_at_rest() -> SteeringInput {
    SteeringCommand::default()
}

/// The agent refuses an incomplete set, an unknown or duplicate neighbour and non-finite values
/// (and a non-finite broadcast), each without touching its state.
#[test]
fn agent_rejects_bad_measurements_and_keeps_its_state() {
    let (f, g) = load();
    // agent 2 (index 1) measures agents 3 and 4
    let mut a = Agent::from_formation(&f, 1, g.continuous().unwrap(), f.sample_time).unwrap();
    let fresh = a.clone();
    let d23 = Vector3::new(0.1, 0.2, 0.0);
    let d24 = Vector3::new(-2.3, 0.4, 0.0);
    let s = steering_at_rest();
    let good = [(2, d23), (3, d24)];
    let cases: Vec<(Vec<(usize, Vector3<f64>)>, &str)> = vec![
        (vec![(2, d23)], "none from agent [4]"),
        (vec![], "none from agent [3, 4]"),
        (
            vec![(2, d23), (3, d24), (0, d23)],
            "unknown neighbour agent 1",
        ),
        (vec![(2, d23), (1, d24)], "unknown neighbour agent 2"),
        (vec![(2, d23), (2, d23)], "two measurements of agent 3"),
        (
            vec![(2, d23), (3, Vector3::new(f64::NAN, 0.0, 0.0))],
            "not finite",
        ),
        (
            vec![(2, Vector3::new(0.0, f64::INFINITY, 0.0)), (3, d24)],
            "not finite",
        ),
    ];
    for (m, want) in &cases {
        let e = a.step(m, &s).unwrap_err();
        assert!(
            matches!(e, CoreError::Dimension { .. } | CoreError::Numerical { .. }),
            "{e:?}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains(want) && msg.contains("agent 2"),
            "`{msg}` lacks `{want}`"
        );
        assert_eq!(a, fresh, "state touched by {m:?}");
    }
    let bad_s = SteeringCommand {
        omega: Vector3::new(0.0, 0.0, f64::NAN),
        ..s
    };
    assert!(a.step(&good, &bad_s).is_err());
    assert_eq!(a, fresh);
    // any order is accepted and gives the same output as a fresh agent
    let mut b = fresh.clone();
    let u1 = a.step(&[(3, d24), (2, d23)], &s).unwrap();
    let u2 = b.step(&good, &s).unwrap();
    assert_eq!(u1, u2);
    assert_ne!(a.state(), fresh.state());
    a.reset();
    assert_eq!(a, fresh);
}

/// G_steer(s) = 10 (s + 0.2)(s + 0.1) / (s (s + 2)) = 0.1/s + (10 s + 2.9)/(s + 2): for a constant
/// error e = 1 m its output is f(t) = 0.1 t + 1.45 + 8.55 e^{-2t} exactly at the samples (ZOH is
/// exact for a constant input): a ramp (integrator, DC gain infinite) of slope 0.1 m/s^2 per m
/// and per second. Tolerance 1e-9.
#[test]
fn steering_controller_integrates_a_constant_error() {
    let spec = PilotSpec::Steering {
        num: vec![10.0, 3.0, 0.2],
        den: vec![1.0, 2.0, 0.0],
        reference: Vector3::new(0.0, 0.0, 0.0),
    };
    let dt = 0.01;
    let mut p = Pilot::new(&spec, 2, dt).unwrap();
    // p^s = (-1, 2): e = (1, -2); v^s does not enter
    let ps = Vector3::new(-1.0, 2.0, 0.0);
    let mut worst = 0.0f64;
    for k in 0..3000 {
        let t = k as f64 * dt;
        let out = p.step(t, Some((ps, Vector3::new(5.0, 5.0, 0.0))));
        let want = 0.1 * t + 1.45 + 8.55 * (-2.0 * t).exp();
        worst = worst
            .max((out.f.x - want).abs())
            .max((out.f.y + 2.0 * want).abs());
        assert_eq!(out.f.z, 0.0);
        assert_eq!(out.tau, Vector3::zeros());
    }
    println!(
        "steering controller step response: worst deviation from the analytic ramp {worst:.3e}"
    );
    assert!(worst < 1e-9, "{worst}");
    // a missing steering point holds the last one
    let before = p.clone();
    let a = p.step(30.0, None);
    let mut q = before.clone();
    let b = q.step(30.0, Some((ps, Vector3::zeros())));
    assert_eq!(a.f, b.f);
    assert_eq!(p.missed_steering_points(), 1);
    // a pilot that never received one commands nothing
    let mut fresh = Pilot::new(&spec, 2, dt).unwrap();
    assert_eq!(fresh.step(0.0, None).f, Vector3::zeros());
}

/// The scripted rotation of `rotate`: omega^F back to 0 and the angle pi/2 about z after 4 s,
/// unchanged afterwards (tolerance 1e-12).
#[test]
fn scripted_rotation_ends_at_rest_after_a_quarter_turn() {
    let (f, _) = load();
    let sc = f.scenario("rotate").unwrap();
    let dt = f.sample_time;
    let mut p = Pilot::new(&sc.pilot, 2, dt).unwrap();
    let mut peak_omega = 0.0f64;
    let mut out = p.step(0.0, None);
    for k in 1..=1500 {
        out = p.step(k as f64 * dt, None);
        peak_omega = peak_omega.max(out.omega.z);
        if k == 400 {
            let angle = 2.0 * out.q.z.atan2(out.q.w);
            assert!(
                (angle - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
                "{angle}"
            );
            assert!(out.omega.norm() < 1e-12, "{}", out.omega);
        }
    }
    assert!((peak_omega - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
    let angle = 2.0 * out.q.z.atan2(out.q.w);
    assert!(
        (angle - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
        "{angle}"
    );
    assert!(out.omega.norm() < 1e-12 && out.tau == Vector3::zeros());
    assert!(out.q.x == 0.0 && out.q.y == 0.0);
    // segment boundaries are judged at the period's midpoint: a time stamp a hair before the
    // boundary still belongs to the next period's segment
    let seg = PilotSpec::Script(vec![Segment {
        start: 1.0,
        end: 2.0,
        linear: Vector3::new(1.0, 0.0, 0.0),
        angular: Vector3::zeros(),
    }]);
    let mut p = Pilot::new(&seg, 2, 0.01).unwrap();
    assert_eq!(p.step(0.99, None).f.x, 0.0);
    assert_eq!(p.step(1.0 - 1e-12, None).f.x, 1.0);
    assert_eq!(p.step(1.99, None).f.x, 1.0);
    assert_eq!(p.step(2.0 - 1e-12, None).f.x, 0.0);
}
