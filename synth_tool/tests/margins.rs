//! `synth_tool analyze --delay-margin --lag-margin --lag T` (synth_tool::margins) against
//! independent measurements: the issue's continuous lag figures of the paper's gains (43), and
//! the in-process simulation with the same actuator lag (formation_core::sim, `actuator_lag`).

mod common;

use common::{root, synth_tool, synth_tool_json, tempdir};
use formation_core::sim::{simulate_with, SimOptions};
use formation_core::{Formation, Gains};

/// The decay rate of a run's formation error: least-squares slope of ln(peak error per 1 s
/// window) over `[from, to)` s.
fn fitted_decay(r: &formation_core::sim::SimResult, from: f64, to: f64) -> f64 {
    let mut pts = Vec::new();
    let mut t0 = from;
    while t0 + 1.0 <= to + 1e-9 {
        let peak = r
            .records
            .iter()
            .filter(|x| x.t >= t0 && x.t < t0 + 1.0)
            .map(formation_core::sim::max_error)
            .fold(0.0, f64::max);
        pts.push((t0 + 0.5, peak.ln()));
        t0 += 1.0;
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
    assert!(margin > 0.1, "stable at 0.1 s, so the margin is beyond: {margin}");
    assert!(
        loops
            .iter()
            .any(|l| l["name"].as_str().unwrap().starts_with("steering")),
        "sim2's steering loop is analysed"
    );
}

/// The in-process simulation with an actuator lag decays as the sampled lag loop's dominant
/// pole says (default synthesis, tau = 0.05 s, sim1), and slower than without the lag.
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
    let v = synth_tool_json(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--gains",
        g.to_str().unwrap(),
        "--lag",
        "0.05",
        "--json",
    ]);
    let formation = &v["margins"]["loops"][0];
    let predicted = formation["lags"][0]["sampled"]["dominant"].as_f64().unwrap();
    let predicted0 = formation["sampled"]["dominant"].as_f64().unwrap();
    let f = Formation::from_yaml_str(
        &std::fs::read_to_string(root().join("config/paper_case.yaml")).unwrap(),
        "paper_case.yaml",
    )
    .unwrap();
    let gains = Gains::from_yaml_str(&std::fs::read_to_string(&g).unwrap(), "g.yaml").unwrap();
    let mut sc = f.scenario("sim1").unwrap().clone();
    sc.duration = 30.0;
    let run = |tau: f64| {
        simulate_with(
            &f,
            &gains.controller,
            &sc,
            f.sample_time,
            &SimOptions {
                actuator_lag: tau,
                ..SimOptions::default()
            },
        )
        .unwrap()
    };
    let (lag, ideal) = (run(0.05), run(0.0));
    let (fit, fit0) = (fitted_decay(&lag, 10.0, 30.0), fitted_decay(&ideal, 10.0, 30.0));
    println!(
        "tau = 0.05 s: fitted decay {fit:.4} 1/s, sampled dominant {predicted:.4}; tau = 0: fitted {fit0:.4}, sampled dominant {predicted0:.4}"
    );
    assert!((fit - predicted).abs() < 0.05 * predicted.abs(), "{fit} vs {predicted}");
    assert!((fit0 - predicted0).abs() < 0.05 * predicted0.abs(), "{fit0} vs {predicted0}");
    assert!(fit > fit0, "the lag slows the decay: {fit} vs {fit0}");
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
