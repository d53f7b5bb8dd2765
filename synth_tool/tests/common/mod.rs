//! Helpers shared by synth_tool's integration tests.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// Workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The project's shared folder (beside the repository, or `$FORMATION_SHARED_DIR`). Tests that
/// need it fail loudly when it is missing: the paper's reference numbers are facts they check.
pub fn shared() -> PathBuf {
    let p = std::env::var("FORMATION_SHARED_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|_| root().join("../shared"));
    assert!(
        p.join("reference/paper_case.yaml").exists(),
        "shared reference not found at {} (set FORMATION_SHARED_DIR)",
        p.display()
    );
    p
}

/// The paper's reference numbers.
pub fn reference() -> serde_yaml::Value {
    let text = std::fs::read_to_string(shared().join("reference/paper_case.yaml")).unwrap();
    serde_yaml::from_str(&text).unwrap()
}

/// Runs synth_tool with arguments (paths relative to the workspace root).
pub fn synth_tool(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_synth_tool"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run synth_tool")
}

/// Runs synth_tool and parses its stdout as JSON, asserting success.
pub fn synth_tool_json(args: &[&str]) -> serde_json::Value {
    let out = synth_tool(args);
    assert!(
        out.status.success(),
        "synth_tool {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

/// A fresh temporary directory under target/.
pub fn tempdir(name: &str) -> PathBuf {
    let d = root()
        .join("target/test-tmp")
        .join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `synth_tool synth` with `args` plus `--out`, `--json` and `--quiet` into a fresh
/// directory named `name`; asserts success and returns (gains path, run JSON).
pub fn synth_run(name: &str, args: &[&str]) -> (PathBuf, serde_json::Value) {
    let d = tempdir(name);
    let g = d.join("g.yaml");
    let j = d.join("run.json");
    let mut all: Vec<&str> = vec!["synth"];
    all.extend_from_slice(args);
    all.extend_from_slice(&[
        "--out",
        g.to_str().unwrap(),
        "--json",
        j.to_str().unwrap(),
        "--quiet",
    ]);
    let out = synth_tool(&all);
    assert!(
        out.status.success(),
        "synth_tool {all:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = serde_json::from_str(&std::fs::read_to_string(&j).unwrap()).unwrap();
    (g, run)
}

/// `config/<file>` with each `(from, to)` edit applied (every `from` must occur), written to a
/// fresh temporary directory `name`; returns the directory and the file.
pub fn config_variant(name: &str, file: &str, edits: &[(&str, &str)]) -> (PathBuf, PathBuf) {
    let d = tempdir(name);
    let mut text = std::fs::read_to_string(root().join("config").join(file)).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "config/{file} has no `{from}`");
        text = text.replace(from, to);
    }
    let cfg = d.join("c.yaml");
    std::fs::write(&cfg, text).unwrap();
    (d, cfg)
}
