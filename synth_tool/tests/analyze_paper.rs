//! `synth_tool analyze` on the paper's files against the paper's numbers
//! (`shared/reference/paper_case.yaml`).

mod common;

use common::*;

fn f(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("missing {k}"))
}

#[test]
fn paper_gains_43_reproduce_the_papers_figures() {
    let r = reference();
    let v = synth_tool_json(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--gains",
        "config/gains_paper.yaml",
        "--json",
    ]);
    let res = &r["result"];
    // Computed from (43) independently: -0.617 and 0.367 (3 decimals -> tolerance 5e-4).
    assert!(
        (f(&v, "dominant_pole_real") - -0.617).abs() < 5e-4,
        "{}",
        v["dominant_pole_real"]
    );
    assert!(
        (f(&v, "worst_damping") - 0.367).abs() < 5e-4,
        "{}",
        v["worst_damping"]
    );
    // The paper prints two digits (-0.61, 0.37): within 0.01.
    assert!(
        (f(&v, "dominant_pole_real") - res["dominant_pole_real"].as_f64().unwrap()).abs() < 0.01
    );
    assert!((f(&v, "worst_damping") - res["worst_damping"].as_f64().unwrap()).abs() < 0.01);
    assert_eq!(
        v["poles"].as_array().unwrap().len() as u64,
        res["formation_poles_computed"].as_u64().unwrap()
    );
    assert_eq!(v["controller_poles"].as_array().unwrap().len(), 3);
    assert!(f(&v, "max_modulus") > 0.0 && f(&v, "max_modulus") < 28.0);
    // gamma (Theorem 1)
    let gamma: Vec<f64> = r["gamma"]
        .as_sequence()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (a, b) in v["gamma"].as_array().unwrap().iter().zip(gamma) {
        assert!((a.as_f64().unwrap() - b).abs() < 1e-12);
    }
    // the final region of the paper holds every pole
    let regions = v["regions"].as_array().unwrap();
    let gains_region = regions.iter().find(|x| x["source"] == "gains").unwrap();
    assert_eq!(
        gains_region["rho"].as_f64().unwrap(),
        res["region"]["rho"].as_f64().unwrap()
    );
    assert_eq!(gains_region["contains_all"], true);
    // the two formulations agree on the poles
    assert!(f(&v, "formulation_agreement") < 1e-9);
}

#[test]
fn laplacian_eigenvalues_match_the_reference() {
    let v = synth_tool_json(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--gains",
        "config/gains_paper.yaml",
        "--json",
    ]);
    let ev: Vec<(f64, f64)> = v["laplacian_eigenvalues"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
        .collect();
    // reference: 0, 0.622113 -/+ 0.237238i, 2.255774 (6 decimals)
    let want = [
        (0.0, 0.0),
        (0.622113, -0.237238),
        (0.622113, 0.237238),
        (2.255774, 0.0),
    ];
    for (a, b) in ev.iter().zip(want.iter()) {
        assert!(
            (a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6,
            "{ev:?}"
        );
    }
}

#[test]
fn initial_controller_reproduces_fig5_start() {
    let r = reference();
    let v = synth_tool_json(&["analyze", "--config", "config/paper_case.yaml", "--json"]);
    let ic = &r["initial_controller"];
    // computed: -0.129 and 0.093; paper's Fig. 5: -0.13 and 0.10
    assert!(
        (f(&v, "dominant_pole_real") - -0.129).abs() < 5e-4,
        "{}",
        v["dominant_pole_real"]
    );
    assert!(
        (f(&v, "worst_damping") - 0.093).abs() < 5e-4,
        "{}",
        v["worst_damping"]
    );
    assert!(
        (f(&v, "dominant_pole_real") - ic["formation_dominant_pole_real"].as_f64().unwrap()).abs()
            < 0.01
    );
    assert!(
        (f(&v, "worst_damping") - ic["formation_worst_damping"].as_f64().unwrap()).abs() < 0.01
    );
    // it satisfies the paper's initial region (sigma = -0.05) but not the final one
    let reg = &v["regions"].as_array().unwrap()[0];
    assert_eq!(reg["contains_all"], true);
    assert!((reg["sigma"].as_f64().unwrap() - -0.05).abs() < 1e-12);
}

#[test]
fn text_output_names_the_figures() {
    let out = synth_tool(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--gains",
        "config/gains_paper.yaml",
    ]);
    assert!(out.status.success());
    let s = String::from_utf8(out.stdout).unwrap();
    assert!(s.contains("dominant pole real part: -0.6170"), "{s}");
    assert!(s.contains("worst damping: 0.3668"), "{s}");
    assert!(s.contains("formation poles (15)"), "{s}");
}

#[test]
fn sampled_data_check_at_100_hz_stays_close() {
    let v = synth_tool_json(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--gains",
        "config/gains_paper.yaml",
        "--json",
        "--dt",
        "0.01",
    ]);
    let s = &v["sampled"];
    assert_eq!(s["poles"].as_array().unwrap().len(), 15);
    // at 100 Hz the dominant pole moves by well under 0.05 (it is 0.72 rad/s from the origin)
    assert!((s["dominant_pole_real"].as_f64().unwrap() - f(&v, "dominant_pole_real")).abs() < 0.05);
}

#[test]
fn missing_file_is_a_clear_error_with_nonzero_exit() {
    let out = synth_tool(&["analyze", "--config", "config/does_not_exist.yaml"]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("config/does_not_exist.yaml") && e.contains("cannot read"),
        "{e}"
    );
}

#[test]
fn gains_of_wrong_dimension_are_refused_by_the_cli() {
    let d = tempdir("bad-gains-cli");
    let g = d.join("g.yaml");
    std::fs::write(&g, "controller:\n  F: [[0.0]]\n  G: [[1.0, 0.0, 0.0]]\n  K: [[1.0], [1.0], [1.0]]\n  H: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n").unwrap();
    let out = synth_tool(&[
        "analyze",
        "--config",
        "config/paper_case.yaml",
        "--gains",
        g.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("g.yaml") && e.contains("controller.H") && e.contains("dof = 2"),
        "{e}"
    );
}
