//! Any start (issue 11, part 4): an initial controller that misses the initial region, even one
//! that leaves the formation unstable, starts from the smallest region of the shaping family
//! that holds it (CCL stabilises first) or, when eig(F~) is unstable, from the pole-based
//! search's stabilising controller; `--strict-start` keeps the error. Every result is checked
//! independently: the written gains are analysed again, their poles must lie in the certified
//! region, and the certificate must hold.

mod common;

use common::*;

fn run(name: &str, cfg: &str, extra: &[&str]) -> (std::process::Output, std::path::PathBuf) {
    let d = tempdir(name);
    let g = d.join("g.yaml");
    let j = d.join("run.json");
    let mut args = vec![
        "synth",
        "--config",
        cfg,
        "--out",
        g.to_str().unwrap(),
        "--json",
        j.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    (synth_tool(&args), d)
}

/// The written gains analysed on their own: dominant pole, damping, eig(F~) abscissa, and
/// whether every pole is in the gains' region.
fn analyse(cfg: &str, gains: &std::path::Path) -> serde_json::Value {
    synth_tool_json(&[
        "analyze",
        "--config",
        cfg,
        "--gains",
        gains.to_str().unwrap(),
        "--json",
    ])
}

#[test]
fn an_unstable_start_on_a_ring_is_stabilised_then_shaped_and_certified() {
    let cfg = "config/any_start/ring4.yaml";
    // G_r(s) leaves the directed ring of 4 unstable: the paper's initial region misses it
    let init = synth_tool_json(&["analyze", "--config", cfg, "--json"]);
    assert!(init["dominant_pole_real"].as_f64().unwrap() > 0.0);
    assert_eq!(init["regions"][0]["contains_all"], false);

    // --strict-start: today's error, naming the smallest region
    let (out, _) = run("any-start-strict", cfg, &["--strict-start"]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("smallest region") && e.contains("unstable"),
        "{e}"
    );

    // default: the start region is printed (one line, even with --quiet) and CCL goes on
    let (out, d) = run("any-start-ring4", cfg, &[]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{e}");
    let line = e
        .lines()
        .find(|l| l.contains("any start"))
        .unwrap_or_else(|| panic!("no start line in {e}"));
    assert!(
        line.contains("`rho` family") && line.contains("CCL stabilises first"),
        "{line}"
    );
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run.json")).unwrap()).unwrap();
    let start = &run["start"];
    assert_eq!(start["how"], "family", "{start}");
    assert!(
        start["sigma"].as_f64().unwrap() > 0.0,
        "an unstable start region: {start}"
    );
    assert_eq!(start["region"][1].as_f64().unwrap(), -30.0, "qc kept");
    assert_eq!(run["history"][0]["stage"], "start");
    // the target of the file (rho = 29.9, sigma = -0.1) is reached and certified
    assert_eq!(run["target_reached"], true, "{}", run["ccl_stop_reason"]);
    assert!(run["sigma"].as_f64().unwrap() <= -0.1 + 1e-9);
    assert_eq!(
        run["certificate"]["certified"], true,
        "{}",
        run["certificate"]
    );
    let cd = run["certificate"]["certified_damping"].as_f64().unwrap();
    assert!(cd > 0.0 && cd < run["worst_damping"].as_f64().unwrap());
    let a = analyse(cfg, &d.join("g.yaml"));
    assert!(a["dominant_pole_real"].as_f64().unwrap() <= -0.1);
    assert!(a["controller_non_integrator_abscissa"].as_f64().unwrap() < 0.0);
    assert_eq!(a["regions"][0]["contains_all"], true, "gains' own region");
}

#[test]
fn an_unstable_controller_state_goes_through_the_pole_search() {
    // eig(F~) unstable (s^2 - s + 41.61): no region repairs it, the pole search stabilises
    // first; the paper's rho shaping then runs as configured (to rho = 29.9 here, sigma -0.1)
    let (_, cfg) = config_variant(
        "any-start-search-cfg",
        "paper_shaping_rho.yaml",
        &[
            (
                "den: [1.0, 10.20, 41.61, 0.0]",
                "den: [1.0, -1.0, 41.61, 0.0]",
            ),
            ("target: 29.38", "target: 29.9"),
        ],
    );
    let cfg = cfg.to_str().unwrap();
    let init = synth_tool_json(&["analyze", "--config", cfg, "--json"]);
    assert!(init["controller_non_integrator_abscissa"].as_f64().unwrap() > 0.0);
    let (out, d) = run("any-start-search", cfg, &[]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{e}");
    assert!(e.contains("pole-based search stabilised it first"), "{e}");
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("run.json")).unwrap()).unwrap();
    assert!(
        run["start"]["how"]
            .as_str()
            .unwrap()
            .starts_with("pole_search+"),
        "{}",
        run["start"]
    );
    assert!(run["start"]["search_evaluations"].as_u64().unwrap() > 0);
    assert_eq!(run["target_reached"], true, "{}", run["ccl_stop_reason"]);
    assert!(run["sigma"].as_f64().unwrap() <= -0.1 + 1e-9);
    assert_eq!(
        run["certificate"]["certified"], true,
        "{}",
        run["certificate"]
    );
    let a = analyse(cfg, &d.join("g.yaml"));
    assert!(a["dominant_pole_real"].as_f64().unwrap() <= -0.1);
    assert!(a["controller_non_integrator_abscissa"].as_f64().unwrap() < 0.0);
    assert_eq!(a["regions"][0]["contains_all"], true);
}
