//! `synth_tool synth --report DIR` on the paper's case: the three files of the report, both
//! figures well-formed SVG with the paper's Fig. 4 and Fig. 5 content, the Markdown sections;
//! and an I/O failure reported with its cause (the error chain).

mod common;

use common::*;

#[test]
fn the_report_has_its_figures_and_sections() {
    let d = tempdir("report");
    let rep = d.join("rep");
    let g = d.join("g.yaml");
    let out = synth_tool(&[
        "synth",
        "--config",
        "config/paper_case.yaml",
        "--out",
        g.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let poles = std::fs::read_to_string(rep.join("poles.svg")).unwrap();
    let conv = std::fs::read_to_string(rep.join("convergence.svg")).unwrap();
    for svg in [&poles, &conv] {
        formation_plot::well_formed(svg).unwrap();
        assert!(svg.starts_with("<svg ") && !svg.contains("NaN"));
    }
    // Fig. 4: both panels, the final discs in each, the pole paths, the axis labels
    assert!(
        poles.contains(">Full view</text>") && poles.contains(">Zoom on the dominant poles</text>")
    );
    assert!(poles.contains("Re (rad/s)") && poles.contains("Im (rad/s)"));
    assert!(poles.matches("<path d=\"M").count() > 4, "no pole paths");
    // Fig. 5: two panels with the damping floor of the file (0.38)
    assert!(conv.contains(">Dominant pole real part</text>"));
    assert!(conv.contains("damping floor ζ = 0.380"));
    let md = std::fs::read_to_string(rep.join("report.md")).unwrap();
    for section in [
        "# Synthesis report: ",
        "## Formation",
        "## Initial and final controller",
        "## Certificate",
        "## Sampled-data check",
        "## CCL statistics",
        "## Refinement",
        "## Final controller",
        "## Final formation poles (Im ≥ 0)",
        "## Initial formation poles (Im ≥ 0)",
        "## Figures",
        "![Formation poles and pole regions](poles.svg)",
        "(convergence.svg)",
    ] {
        assert!(md.contains(section), "report.md lacks {section:?}");
    }
    assert!(md.contains("- **certified: yes**"), "{md}");
}

#[test]
fn a_write_failure_names_the_file_and_its_cause() {
    let d = tempdir("report-io");
    let rep = d.join("rep");
    // poles.svg is a directory: the report cannot write it
    std::fs::create_dir_all(rep.join("poles.svg")).unwrap();
    let g = d.join("g.yaml");
    let out = synth_tool(&[
        "synth",
        "--config",
        "config/paper_case.yaml",
        "--out",
        g.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    let want = format!("{}: cannot write: ", rep.join("poles.svg").display());
    let line = err
        .lines()
        .find(|l| l.starts_with("synth_tool: error: "))
        .unwrap_or_else(|| panic!("no error line in {err}"));
    // the message, then the I/O error's own text (the source, printed by main's `{:#}`)
    let rest = line
        .strip_prefix("synth_tool: error: ")
        .and_then(|l| l.strip_prefix(&want))
        .unwrap_or_else(|| panic!("{line:?} does not start with {want:?}"));
    assert!(rest.contains("os error"), "{line}");
}
