//! Discrete gains over DDS: `controller_discrete:` (the 100 Hz design of `synth_tool synth
//! --discrete`, `config/gains_discrete_100hz.yaml`) is run by the agent nodes as is. A lockstep
//! run equals the in-process simulation (`sim::simulate_discrete`) bit for bit, and the
//! formation error of that run decays at the sampled loop's certified rate. Run inside a
//! private network namespace (`tests/e2e/run.sh --netns`).

use std::time::Instant;

use formation_core::sim::{simulate_discrete, trajectory_csv, SimOptions};
use formation_core::Gains;
use formation_e2e::{launch, max_difference, paper, root};

#[test]
fn lockstep_with_discrete_gains_equals_the_simulation_and_decays_at_the_certified_rate() {
    let t = Instant::now();
    let (f, _) = paper();
    let path = root().join("config/gains_discrete_100hz.yaml");
    let g = Gains::from_yaml_str(
        &std::fs::read_to_string(&path).unwrap(),
        "config/gains_discrete_100hz.yaml",
    )
    .unwrap();
    let d = g.discrete_at(&f).unwrap().clone();
    let dominant = g.meta.dominant_pole_real.unwrap();
    let mut sc = f.scenario("sim1").unwrap().clone();
    sc.duration = 12.0;
    let sim = simulate_discrete(&f, &d, &sc, &SimOptions::default()).unwrap();
    let reference = trajectory_csv(&sim);
    let gains = path.to_str().unwrap();
    let r = launch(
        "discrete_gains",
        &[
            "--scenario",
            "sim1",
            "--duration",
            "12",
            "--gains",
            gains,
            "--agents-per-process",
            "4",
        ],
    );
    r.assert_ok();
    let csv = r.csv();
    let diff = max_difference(&csv, &reference);
    // the decay of the run's formation error (the DDS run's records are the simulation's, bit
    // for bit, asserted below): least-squares slope of ln max |e_ij| over 1 s windows from 4 to
    // 12 s (the envelope of the oscillating dominant pair)
    let env: Vec<(f64, f64)> = (4..12)
        .map(|w| {
            let lo = w as f64;
            let peak = sim
                .records
                .iter()
                .filter(|rec| rec.t >= lo && rec.t < lo + 1.0)
                .flat_map(|rec| rec.formation_errors.iter().map(|e| e.norm()))
                .fold(0.0f64, f64::max);
            (lo + 0.5, peak.ln())
        })
        .collect();
    let n = env.len() as f64;
    let (sx, sy) = env.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / n, sy / n);
    let slope = env.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / env.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
    eprintln!(
        "e2e discrete gains: max |DDS - simulation| = {diff:e}; error decay {slope:.4} 1/s against the dominant pole {dominant:.4} (certified decay: design.z_region); {:.1} s",
        t.elapsed().as_secs_f64()
    );
    assert_eq!(diff, 0.0, "not bit-identical: {diff}");
    assert!(
        (slope - dominant).abs() < 0.1 * dominant.abs(),
        "decay {slope} vs dominant {dominant}"
    );
}
