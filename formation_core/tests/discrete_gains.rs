//! `controller_discrete:` gains (issue 11 part 1): parsed, written back bit for bit, run as is by
//! the in-process simulation, bit-identical to the continuous gains they discretize, and refused
//! (naming both periods and both files) at another sample time.

use formation_core::config::GainsMeta;
use formation_core::sim::{simulate, simulate_discrete, SimOptions};
use formation_core::{ControlLaw, Formation, Gains};

fn config(name: &str) -> String {
    std::fs::read_to_string(format!("{}/../config/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn paper() -> (Formation, Gains) {
    (
        Formation::from_yaml_str(&config("paper_case.yaml"), "paper_case.yaml").unwrap(),
        Gains::from_yaml_str(&config("gains_paper.yaml"), "gains_paper.yaml").unwrap(),
    )
}

/// The discretized paper gains, through the gains file format.
fn discrete_gains(f: &Formation, g: &Gains, dt: f64) -> Gains {
    let d = g.continuous().unwrap().discretize(dt).unwrap();
    let text = Gains::to_yaml_discrete(&d, &GainsMeta::default()).unwrap();
    assert!(text.starts_with("controller_discrete:\n"), "{text}");
    let back = Gains::from_yaml_str(&text, "discrete.yaml").unwrap();
    assert_eq!(back.law, ControlLaw::Discrete(d), "round trip bit for bit");
    back.check_dimensions(f).unwrap();
    back
}

#[test]
fn discrete_gains_equal_to_the_discretized_controller_give_bit_identical_runs() {
    let (f, g) = paper();
    let dg = discrete_gains(&f, &g, f.sample_time);
    let d = dg.discrete_at(&f).unwrap();
    for name in ["sim1", "sim2"] {
        let sc = f.scenario(name).unwrap();
        let a = simulate(&f, g.continuous().unwrap(), sc, f.sample_time).unwrap();
        let b = simulate_discrete(&f, &d, sc, &SimOptions::default()).unwrap();
        assert_eq!(a.records.len(), b.records.len());
        for (ra, rb) in a.records.iter().zip(&b.records) {
            let bits = |r: &formation_core::sim::StepRecord| {
                r.p.iter()
                    .chain(&r.v)
                    .chain(&r.u)
                    .flat_map(|x| x.iter().map(|c| c.to_bits()).collect::<Vec<_>>())
                    .collect::<Vec<_>>()
            };
            assert_eq!(bits(ra), bits(rb), "{name} at t = {}", ra.t);
        }
        assert_eq!(a.summary, b.summary);
    }
    // the continuous gains go through the same path
    assert_eq!(
        g.discrete_at(&f).unwrap(),
        g.continuous().unwrap().discretize(f.sample_time).unwrap()
    );
}

#[test]
fn a_discrete_controller_for_another_period_is_refused_naming_both_values_and_files() {
    let (f, g) = paper();
    let dg = discrete_gains(&f, &g, 0.05);
    let e = dg.discrete_at(&f).unwrap_err().to_string();
    for want in [
        "discrete.yaml",
        "paper_case.yaml",
        "0.05",
        "0.01",
        "controller_discrete.dt",
    ] {
        assert!(e.contains(want), "{want} missing from: {e}");
    }
    // and the continuous-only accessor names the file too
    let e = dg.continuous().unwrap_err().to_string();
    assert!(
        e.contains("discrete.yaml") && e.contains("controller_discrete"),
        "{e}"
    );
}

#[test]
fn a_gains_file_needs_exactly_one_controller() {
    let c = config("gains_paper.yaml");
    let d = Gains::to_yaml_discrete(
        &Gains::from_yaml_str(&c, "g")
            .unwrap()
            .continuous()
            .unwrap()
            .discretize(0.01)
            .unwrap(),
        &GainsMeta::default(),
    )
    .unwrap();
    // both: the discrete block appended to the continuous file (its own `design:` dropped)
    let both = format!(
        "{}{}",
        d.split("design:").next().unwrap(),
        c.lines()
            .filter(|l| !l.starts_with('#'))
            .collect::<Vec<_>>()
            .join("\n")
    );
    let e = Gains::from_yaml_str(&both, "both.yaml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("both.yaml") && e.contains("exactly one"), "{e}");
    let e = Gains::from_yaml_str("design: {notes: x}\n", "none.yaml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("none.yaml") && e.contains("controller_discrete"),
        "{e}"
    );
    // bad values name the discrete field
    let bad = d.replacen("dt: 0.01", "dt: -1.0", 1);
    let e = Gains::from_yaml_str(&bad, "bad.yaml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.yaml") && e.contains("controller_discrete.dt"),
        "{e}"
    );
    let bad = d.replacen("  Gamma:\n", "  Gamma:\n    - [1.0]\n", 1);
    let e = Gains::from_yaml_str(&bad, "bad.yaml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bad.yaml") && e.contains("controller_discrete.Gamma"),
        "{e}"
    );
}

#[test]
fn synthesis_domain_is_continuous_by_default_and_validated() {
    use formation_core::config::Domain;
    let text = config("paper_case.yaml");
    let f = Formation::from_yaml_str(&text, "p.yaml").unwrap();
    assert_eq!(f.synthesis.unwrap().domain, Domain::Continuous);
    let disc = text.replacen("  order: 3\n", "  order: 3\n  domain: discrete\n", 1);
    let f = Formation::from_yaml_str(&disc, "p.yaml").unwrap();
    assert_eq!(f.synthesis.unwrap().domain, Domain::Discrete);
    let bad = text.replacen("  order: 3\n", "  order: 3\n  domain: sampled\n", 1);
    let e = Formation::from_yaml_str(&bad, "p.yaml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("p.yaml") && e.contains("synthesis.domain"),
        "{e}"
    );
}
