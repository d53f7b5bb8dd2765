//! `synthesis.actuator_lags`, `max_feedthrough`, `graphs`, `robust` (issue 11 parts 2-3): valid
//! files parse, and every bad value is refused with an error naming the file and the field.

use formation_core::config::Robust;
use formation_core::Formation;

fn paper_text() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/paper_case.yaml"
    ))
    .unwrap()
}

/// The paper's file with `extra` lines added to its `synthesis:` section.
fn with(extra: &str) -> String {
    paper_text().replace(
        "  formulation: modal\n",
        &format!("  formulation: modal\n{extra}"),
    )
}

fn err(text: &str) -> String {
    Formation::from_yaml_str(text, "bad.yaml")
        .expect_err("must be rejected")
        .to_string()
}

fn has(e: &str, parts: &[&str]) {
    for p in parts {
        assert!(e.contains(p), "error `{e}` lacks `{p}`");
    }
}

#[test]
fn defaults_are_todays_model() {
    let f = Formation::from_yaml_str(&paper_text(), "p.yaml").unwrap();
    let s = f.synthesis.unwrap();
    assert_eq!(s.actuator_lags, vec![0.0]);
    assert_eq!(s.max_feedthrough, None);
    assert!(s.graphs.is_empty());
    assert_eq!(s.robust, Robust::None);
}

#[test]
fn valid_set_keys_parse() {
    let t = with(
        "  actuator_lags: [0.0, 0.05, 0.1]\n  max_feedthrough: 30\n  robust: single_edge_loss\n  graphs:\n    - [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0]]\n",
    );
    let s = Formation::from_yaml_str(&t, "p.yaml")
        .unwrap()
        .synthesis
        .unwrap();
    assert_eq!(s.actuator_lags, vec![0.0, 0.05, 0.1]);
    assert_eq!(s.max_feedthrough, Some(30.0));
    assert_eq!(s.robust, Robust::SingleEdgeLoss);
    assert_eq!(s.graphs.len(), 1);
    assert_eq!(s.graphs[0].edges().len(), 4);
    // the shipped configs parse
    for name in ["paper_lags.yaml", "paper_robust.yaml"] {
        let text =
            std::fs::read_to_string(format!("{}/../config/{name}", env!("CARGO_MANIFEST_DIR")))
                .unwrap();
        Formation::from_yaml_str(&text, name).unwrap();
    }
}

#[test]
fn bad_lags_are_refused() {
    has(
        &err(&with("  actuator_lags: [0.0, -0.05]\n")),
        &["bad.yaml", "synthesis.actuator_lags[1]", ">= 0", "-0.05"],
    );
    has(
        &err(&with("  actuator_lags: [.inf]\n")),
        &["bad.yaml", "synthesis.actuator_lags[0]", "finite"],
    );
    has(
        &err(&with("  actuator_lags: []\n")),
        &["bad.yaml", "synthesis.actuator_lags", "empty"],
    );
    has(
        &err(&with("  actuator_lags: 0.1\n")),
        &["bad.yaml", "actuator_lags"],
    );
}

#[test]
fn bad_feedthrough_bound_is_refused() {
    for v in ["0", "-3", ".nan"] {
        has(
            &err(&with(&format!("  max_feedthrough: {v}\n"))),
            &["bad.yaml", "synthesis.max_feedthrough", "> 0"],
        );
    }
}

#[test]
fn wrong_size_or_treeless_graph_is_refused() {
    has(
        &err(&with(
            "  graphs:\n    - [[0, 1, 0], [0, 0, 1], [1, 0, 0]]\n",
        )),
        &[
            "bad.yaml",
            "synthesis.graphs[0]",
            "expected 4 rows, got 3",
            "N = 4",
        ],
    );
    has(
        &err(&with(
            "  graphs:\n    - [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0]]\n",
        )),
        &[
            "bad.yaml",
            "synthesis.graphs[0][3]",
            "expected 4 entries, got 3",
        ],
    );
    has(
        &err(&with(
            "  graphs:\n    - [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0]]\n    - [[0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]]\n",
        )),
        &["bad.yaml", "synthesis.graphs[1][1][0]", "negative"],
    );
    // two separate pairs: no directed spanning tree
    has(
        &err(&with(
            "  graphs:\n    - [[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, 0, 1], [0, 0, 1, 0]]\n",
        )),
        &["bad.yaml", "synthesis.graphs[0]", "spanning tree"],
    );
}

#[test]
fn unknown_robust_value_is_refused() {
    has(
        &err(&with("  robust: double_edge_loss\n")),
        &[
            "bad.yaml",
            "synthesis.robust",
            "`double_edge_loss`",
            "single_edge_loss",
        ],
    );
}
