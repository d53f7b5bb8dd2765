//! `synth_tool analyze --delay-margin --lag-margin --lag T` (synth_tool::margins) against
//! independent measurements: the issue's continuous lag figures of the paper's gains (43), and
//! the in-process simulation with the same actuator lag (formation_core::sim, `actuator_lag`).

mod common;

use common::{root, synth_tool, synth_tool_json, tempdir};
use formation_core::sim::{simulate_with, SimOptions};
use formation_core::{Formation, Gains};

/// The decay rate of a run's formation errors: least-squares slope of ln(rms error over 4 s
/// windows) over `[from, to)` s (windows longer than the dominant oscillation's period).
fn fitted_decay(r: &formation_core::sim::SimResult, from: f64, to: f64) -> f64 {
    let mut pts = Vec::new();
    let mut t0 = from;
    while t0 + 4.0 <= to + 1e-9 {
        let sq: Vec<f64> = r
            .records
            .iter()
            .filter(|x| x.t >= t0 && x.t < t0 + 4.0)
            .map(|x| {
                x.formation_errors
                    .iter()
                    .map(|e| e.norm_squared())
                    .sum::<f64>()
            })
            .collect();
        let rms = (sq.iter().sum::<f64>() / sq.len() as f64).sqrt();
        pts.push((t0 + 2.0, rms.ln()));
        t0 += 4.0;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / pts.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>()
}

/// The paper's gains (43) at tau = 0.1 s: the issue measured the continuous dominant pole
/// -0.33 at damping 0.088. The margins bracket the lags and the steering loop is reported.
#[test]
fn papers_gains_lag_figures_agree_with_the_issue() {
    let v = synth_tool_json(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--gains",
        "config/gains_paper.yaml",
        "--lag-margin",
        "--lag",
        "0.1",
        "--json",
    ]);
    let loops = v["margins"]["loops"].as_array().unwrap();
    assert_eq!(loops[0]["name"], "formation");
    let c = &loops[0]["lags"][0]["continuous"];
    let (dom, damp) = (
        c["dominant"].as_f64().unwrap(),
        c["worst_damping"].as_f64().unwrap(),
    );
    assert!((dom - (-0.33)).abs() < 0.005, "{dom}");
    assert!((damp - 0.088).abs() < 0.0005, "{damp}");
    let margin = loops[0]["lag_margin_continuous"]["value"].as_f64().unwrap();
    assert!(
        margin > 0.1,
        "stable at 0.1 s, so the margin is beyond: {margin}"
    );
    assert!(
        loops
            .iter()
            .any(|l| l["name"].as_str().unwrap().starts_with("steering")),
        "sim2's steering loop is analysed"
    );
}

/// sim1 run in process with `gains` and the actuator lag `tau`, 45 s.
fn run_sim1(f: &Formation, gains: &Gains, tau: f64) -> formation_core::sim::SimResult {
    let mut sc = f.scenario("sim1").unwrap().clone();
    sc.duration = 45.0;
    simulate_with(
        f,
        gains.continuous().unwrap(),
        &sc,
        f.sample_time,
        &SimOptions {
            actuator_lag: tau,
            ..SimOptions::default()
        },
    )
    .unwrap()
}

/// The sampled dominant ln(z)/dt at lag 0 and at `tau` from `analyze --lag tau --json`.
fn predicted(gains: &str, tau: f64) -> (f64, f64) {
    let v = synth_tool_json(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--gains",
        gains,
        "--lag",
        &tau.to_string(),
        "--json",
    ]);
    let formation = &v["margins"]["loops"][0];
    (
        formation["sampled"]["dominant"].as_f64().unwrap(),
        formation["lags"][0]["sampled"]["dominant"]
            .as_f64()
            .unwrap(),
    )
}

/// The in-process simulation with an actuator lag decays as the sampled lag loop's dominant
/// pole says, and slower than without the lag: the rms formation error of sim1 over 4 s
/// windows from 20 to 44 s (after the faster modes, before the rounding floor of metre-scale
/// positions), within 3 % of the dominant ln(z)/dt. Default synthesis at tau = 0.05 s (the lag
/// moves its dominant pole little) and the paper's gains (43) at tau = 0.1 s (from -0.59 to
/// -0.34).
#[test]
fn simulation_with_lag_decays_at_the_sampled_lag_pole() {
    let dir = tempdir("margins-lag-sim");
    let g = dir.join("g.yaml");
    let out = synth_tool(&[
        "synth",
        "--config",
        "config/paper_case.yaml",
        "--out",
        g.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let f = Formation::from_yaml_str(
        &std::fs::read_to_string(root().join("config/paper_case.yaml")).unwrap(),
        "paper_case.yaml",
    )
    .unwrap();
    for (path, tau) in [
        (g.to_str().unwrap().to_string(), 0.05),
        ("config/gains_paper.yaml".to_string(), 0.1),
    ] {
        let gains =
            Gains::from_yaml_str(&std::fs::read_to_string(root().join(&path)).unwrap(), &path)
                .unwrap();
        let (p0, p) = predicted(&path, tau);
        let fit = fitted_decay(&run_sim1(&f, &gains, tau), 20.0, 44.0);
        let fit0 = fitted_decay(&run_sim1(&f, &gains, 0.0), 20.0, 44.0);
        println!(
            "{path}: tau = {tau} s: fitted decay {fit:.4} 1/s, sampled dominant {p:.4}; tau = 0: fitted {fit0:.4}, sampled dominant {p0:.4}"
        );
        assert!((fit - p).abs() < 0.03 * p.abs(), "{fit} vs {p}");
        assert!((fit0 - p0).abs() < 0.03 * p0.abs(), "{fit0} vs {p0}");
        assert!(p > p0, "the lag moves the dominant pole right: {p} vs {p0}");
        assert!(fit > fit0, "and the run settles slower: {fit} vs {fit0}");
    }
}

/// Bad input: a negative lag is refused with a clear message and a non-zero exit.
#[test]
fn negative_lag_is_refused() {
    let out = synth_tool(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--lag=-0.1",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--lag must be finite and >= 0"), "{err}");
}
