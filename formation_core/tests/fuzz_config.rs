//! Fuzzing the configuration and gains loaders (`Formation::from_yaml_str`,
//! `Gains::from_yaml_str` with `check_dimensions` and `check_fingerprint`) on stable Rust with
//! proptest: arbitrary text, and structure-aware mutations of the valid files in `config/`
//! (line and token edits, and edits of the parsed YAML tree). 10,000 cases per target.
//!
//! Every input must give `Ok` or an error, never a panic, and every error must name the input:
//! its text contains the source name passed in, and a field error names a field.

#[path = "support/yaml_mutate.rs"]
mod mutate;

use std::cell::Cell;
use std::time::Duration;

use formation_core::{CoreError, Formation, Gains};
use mutate::{apply_text, apply_tree, arbitrary_text, fuzz, text_script, tree_script};
use proptest::prelude::*;

const CASES: u32 = 10_000;
/// The source name passed to the loaders; every error must contain it.
const SOURCE: &str = "fuzz-input.yaml";
/// A case slower than this is a resource bug (the valid files load in milliseconds; the
/// margin is for a loaded machine).
const SLOW: Duration = Duration::from_secs(5);

fn config(name: &str) -> String {
    std::fs::read_to_string(format!("{}/../config/{name}", env!("CARGO_MANIFEST_DIR")))
        .unwrap_or_else(|e| panic!("config/{name}: {e}"))
}

/// The valid formation files the mutations start from.
fn formation_seeds() -> Vec<String> {
    [
        "paper_case.yaml",
        "paper_shaping_rho.yaml",
        "formation_3d.yaml",
        "bench_ring50.yaml",
    ]
    .iter()
    .map(|n| config(n))
    .collect()
}

/// The valid gains files: the paper's, and the same controller written by `Gains::to_yaml`
/// with every metadata field set (what `synth_tool synth` writes).
fn gains_seeds() -> Vec<String> {
    let paper = config("gains_paper.yaml");
    let g = Gains::from_yaml_str(&paper, "gains_paper.yaml").unwrap();
    let f = Formation::from_yaml_str(&config("paper_case.yaml"), "paper_case.yaml").unwrap();
    let meta = formation_core::config::GainsMeta {
        source: Some("fuzz seed".into()),
        graph_fingerprint: Some(f.graph.fingerprint()),
        design: Some("per_axis".into()),
        region: Some(formation_core::config::RawRegion {
            r: 28.0,
            qc: -30.0,
            rho: 29.54,
        }),
        z_region: None,
        certified_damping: Some(0.38),
        dominant_pole_real: Some(-0.61),
        worst_damping: Some(0.37),
        max_modulus: Some(14.37),
        certified: Some(true),
        statistics: [("sdps".to_string(), 14.0), ("seconds".to_string(), 1.8)].into(),
        notes: Some("written for the fuzz test".into()),
    };
    vec![
        paper,
        Gains::to_yaml(g.continuous().unwrap(), &meta).unwrap(),
    ]
}

/// Outcome counters, printed so a run shows how deep the inputs got.
#[derive(Default)]
struct Outcomes {
    ok: Cell<u64>,
    parse: Cell<u64>,
    field: Cell<u64>,
}

impl Outcomes {
    fn print(&self, name: &str) {
        eprintln!(
            "fuzz {name}: accepted {}, YAML/serde errors {}, field errors {}",
            self.ok.get(),
            self.parse.get(),
            self.field.get()
        );
    }
}

/// An error of a loader must name its input: the source name, and for a field error a field.
fn check_error(e: &CoreError, source: &str, out: &Outcomes) -> Result<(), TestCaseError> {
    let text = e.to_string();
    prop_assert!(
        text.contains(source),
        "error does not name the input `{}`: {} ({:?})",
        source,
        text,
        e
    );
    match e {
        CoreError::Parse { .. } => out.parse.set(out.parse.get() + 1),
        CoreError::Config { field, .. } => {
            prop_assert!(!field.is_empty(), "field error without a field: {}", text);
            out.field.set(out.field.get() + 1);
        }
        other => prop_assert!(
            false,
            "a loader's error must be a Parse or Config error naming the input, got {:?}",
            other
        ),
    }
    Ok(())
}

fn check_formation(text: &str, out: &Outcomes) -> Result<(), TestCaseError> {
    match Formation::from_yaml_str(text, SOURCE) {
        Ok(f) => {
            out.ok.set(out.ok.get() + 1);
            prop_assert_eq!(&f.source, SOURCE);
            prop_assert!(f.agents() >= 2);
            // what the nodes do next with a formation: look a scenario up
            let e = f.scenario("no-such-scenario").unwrap_err();
            prop_assert!(e.to_string().contains(SOURCE), "{}", e);
            Ok(())
        }
        Err(e) => check_error(&e, SOURCE, out),
    }
}

/// The gains loader as the nodes use it: parse, then check against the paper's formation.
fn check_gains(text: &str, formation: &Formation, out: &Outcomes) -> Result<(), TestCaseError> {
    let g = match Gains::from_yaml_str(text, SOURCE) {
        Ok(g) => g,
        Err(e) => return check_error(&e, SOURCE, out),
    };
    prop_assert_eq!(&g.source, SOURCE);
    match g
        .check_dimensions(formation)
        .and_then(|_| g.check_fingerprint(formation))
    {
        Ok(()) => {
            out.ok.set(out.ok.get() + 1);
            Ok(())
        }
        Err(e) => check_error(&e, SOURCE, out),
    }
}

fn slow_check(name: &str, slowest: Duration) {
    assert!(
        slowest < SLOW,
        "fuzz {name}: a case took {slowest:?} (limit {SLOW:?})"
    );
}

#[test]
fn formation_loader_arbitrary_text() {
    let out = Outcomes::default();
    let (_, slowest) = fuzz("formation/arbitrary", CASES, arbitrary_text(), |t| {
        check_formation(&t, &out)
    });
    out.print("formation/arbitrary");
    slow_check("formation/arbitrary", slowest);
}

#[test]
fn formation_loader_text_mutations() {
    let seeds = formation_seeds();
    let out = Outcomes::default();
    let strategy = (0..seeds.len(), text_script());
    let (_, slowest) = fuzz("formation/text", CASES, strategy, |(s, script)| {
        check_formation(&apply_text(&seeds[s], &script), &out)
    });
    out.print("formation/text");
    slow_check("formation/text", slowest);
    assert!(out.field.get() > 1000, "too few inputs reach validation");
}

#[test]
fn formation_loader_tree_mutations() {
    let seeds = formation_seeds();
    let out = Outcomes::default();
    let strategy = (0..seeds.len(), tree_script());
    let (_, slowest) = fuzz("formation/tree", CASES, strategy, |(s, script)| {
        check_formation(&apply_tree(&seeds[s], &script), &out)
    });
    out.print("formation/tree");
    slow_check("formation/tree", slowest);
    assert!(out.field.get() > 1000, "too few inputs reach validation");
}

#[test]
fn gains_loader_arbitrary_text() {
    let paper = Formation::from_yaml_str(&config("paper_case.yaml"), "paper_case.yaml").unwrap();
    let out = Outcomes::default();
    let (_, slowest) = fuzz("gains/arbitrary", CASES, arbitrary_text(), |t| {
        check_gains(&t, &paper, &out)
    });
    out.print("gains/arbitrary");
    slow_check("gains/arbitrary", slowest);
}

#[test]
fn gains_loader_text_mutations() {
    let paper = Formation::from_yaml_str(&config("paper_case.yaml"), "paper_case.yaml").unwrap();
    let seeds = gains_seeds();
    let out = Outcomes::default();
    let strategy = (0..seeds.len(), text_script());
    let (_, slowest) = fuzz("gains/text", CASES, strategy, |(s, script)| {
        check_gains(&apply_text(&seeds[s], &script), &paper, &out)
    });
    out.print("gains/text");
    slow_check("gains/text", slowest);
    assert!(out.field.get() > 500, "too few inputs reach validation");
}

#[test]
fn gains_loader_tree_mutations() {
    let paper = Formation::from_yaml_str(&config("paper_case.yaml"), "paper_case.yaml").unwrap();
    let seeds = gains_seeds();
    let out = Outcomes::default();
    let strategy = (0..seeds.len(), tree_script());
    let (_, slowest) = fuzz("gains/tree", CASES, strategy, |(s, script)| {
        check_gains(&apply_tree(&seeds[s], &script), &paper, &out)
    });
    out.print("gains/tree");
    slow_check("gains/tree", slowest);
    assert!(out.field.get() > 500, "too few inputs reach validation");
}
