//! Discrete-time synthesis at the deployment rate (issue 11 part 1), on the paper's case: the
//! sampled loop's certificate, the measured figures, and the in-process lockstep simulation
//! with the designed `controller_discrete:` reproducing the certified decay.

use formation_core::sim::{simulate_discrete, SimOptions};
use formation_core::{Formation, Gains};
use synth_tool::discrete::{self, DiscreteOptions, DiscreteOutput};

fn paper() -> Formation {
    let dir = env!("CARGO_MANIFEST_DIR");
    let text = std::fs::read_to_string(format!("{dir}/../config/paper_case.yaml")).unwrap();
    Formation::from_yaml_str(&text, "paper_case.yaml").unwrap()
}

fn design(f: &Formation, dt: f64) -> DiscreteOutput {
    let mut backend = synth_tool::lmi::Clarabel::default();
    let opts = DiscreteOptions {
        dt: Some(dt),
        ..Default::default()
    };
    discrete::synthesize_discrete(f, &opts, &mut backend, &mut |_| {}).unwrap()
}

/// Slope of ln(envelope) of sim1's largest formation error over [t0, t1]: the envelope is the
/// largest error from t on (oscillations removed), fitted by least squares.
fn fitted_decay(f: &Formation, out: &DiscreteOutput, t0: f64, t1: f64) -> f64 {
    // through the gains file: what the nodes load
    let text = discrete::gains_yaml(f, out).unwrap();
    let g = Gains::from_yaml_str(&text, "designed.yaml").unwrap();
    let mut f = f.clone();
    f.sample_time = out.controller.dt;
    let d = g.discrete_at(&f).unwrap();
    let sc = f.scenario("sim1").unwrap();
    let r = simulate_discrete(&f, &d, sc, &SimOptions::default()).unwrap();
    let e: Vec<(f64, f64)> = r
        .records
        .iter()
        .map(|rec| {
            let m = rec
                .formation_errors
                .iter()
                .map(|x| x.norm())
                .fold(0.0, f64::max);
            (rec.t, m)
        })
        .collect();
    let mut env = vec![0.0; e.len()];
    let mut run = 0.0f64;
    for k in (0..e.len()).rev() {
        run = run.max(e[k].1);
        env[k] = run;
    }
    let pts: Vec<(f64, f64)> = e
        .iter()
        .zip(&env)
        .filter(|((t, _), _)| *t >= t0 && *t <= t1)
        .map(|((t, _), v)| (*t, v.ln()))
        .collect();
    let n = pts.len() as f64;
    let (sx, sy) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let (sxy, sxx) = pts.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + (p.0 - mx) * (p.1 - my), a.1 + (p.0 - mx) * (p.0 - mx))
    });
    sxy / sxx
}

#[test]
fn the_sampled_loop_is_certified_at_100_hz_and_the_simulation_decays_as_certified() {
    let f = paper();
    let out = design(&f, 0.01);
    let c = &out.certificate;
    let (dom, damp, maxm) = out.measured;
    println!(
        "100 Hz: certified decay {:.4} ({} / {}), certified damping {:.4}, certified |ln z/dt| <= {:.3}; measured {dom:.4}, {damp:.4}, {maxm:.3}; max |z| {:.6}; |eig(Phi~)| {:.6}; {:.2} s",
        c.decay, c.method, c.sdp_status, c.image.min_damping, c.image.max_modulus, out.max_abs_z, out.phi_radius, out.seconds
    );
    assert!(c.certified, "{c:?}");
    // the certificate bounds the measured figures, and is close to them for the decay
    assert!(c.decay >= dom && c.decay - dom < 5e-3, "{} {dom}", c.decay);
    assert!(c.image.min_damping <= damp && c.image.max_modulus >= maxm);
    // targets of the issue: decay -2.0 certified, damping >= 0.5 measured, |ln z/dt| <= 28
    assert!(c.decay <= -2.0, "{}", c.decay);
    assert!(damp >= 0.5, "{damp}");
    assert!(maxm <= 28.0, "{maxm}");
    assert!(out.phi_radius < 1.0 && out.controller.has_integral_structure());
    // the damping floor certified by the inner discs
    assert!(c.image.min_damping > 0.3, "{:?}", c.image);
    // the lockstep run decays at the dominant rate (the envelope from 4 s to 12 s)
    let fit = fitted_decay(&f, &out, 4.0, 12.0);
    println!("sim1 formation-error envelope decay {fit:.4} 1/s against dominant {dom:.4}");
    assert!((fit - dom).abs() < 0.05 * dom.abs(), "{fit} vs {dom}");
    assert!(fit <= c.decay + 0.05 * dom.abs());
}

#[test]
fn the_sampled_loop_at_20_hz_is_certified_and_stable() {
    // today's refined continuous gains are unstable at 20 Hz (dominant +2.6, README)
    let f = paper();
    let out = design(&f, 0.05);
    let c = &out.certificate;
    let (dom, damp, maxm) = out.measured;
    println!(
        "20 Hz: certified decay {:.4}, certified damping {:.4}, certified |ln z/dt| <= {:.3}; measured {dom:.4}, {damp:.4}, {maxm:.3}; {:.2} s",
        c.decay, c.image.min_damping, c.image.max_modulus, out.seconds
    );
    assert!(c.certified, "{c:?}");
    // ahead of the uncertified Nelder-Mead figure at 20 Hz (-0.95)
    assert!(c.decay <= -0.98, "{}", c.decay);
    assert!(damp >= 0.5 && maxm <= 28.0);
    let fit = fitted_decay(&f, &out, 4.0, 15.0);
    println!("sim1 formation-error envelope decay {fit:.4} 1/s against dominant {dom:.4}");
    assert!((fit - dom).abs() < 0.05 * dom.abs(), "{fit} vs {dom}");
}
