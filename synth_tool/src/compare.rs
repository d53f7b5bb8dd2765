//! `synth_tool compare`: the paper's comparison with Zhang and Chen (2017) (section 7,
//! "Comparative analysis", Figs. 7 and 9).
//!
//! Both loops run in process on the same plant, graph, shape, scenario (initial state,
//! disturbances, pilot, noise) and sample time:
//!
//! * **ours**: the gains file's controller (20)-(22) through [`formation_core::sim::simulate`],
//!   the discrete loop the nodes run;
//! * **baseline**: the observer-type protocol of [`formation_core::zhang_chen`] (state feedback
//!   at `-2, -2`, Riccati observer gain with `Q = R = I`, coupling `c = 1 / (2 min Re lambda)`)
//!   through [`formation_core::zhang_chen::simulate`].
//!
//! The error of both is the paper's `||delta^ZC|| = ||(e_12, e_13, ..., e_1N)||`,
//! `e_1j = (p_1 - p_j) - delta*_1j` (m); its settling time is the last sample at which it is
//! farther than 2 % of its peak from its final value (s). Outputs in the directory:
//! `compare.json` (`{"ours": {...}, "baseline": {...}}`, each with `settling_time`,
//! `final_error`, `peak_error`, plus the designs), `compare_errors.svg` (Fig. 7 for `sim1`,
//! Fig. 9 for `sim2`: `|e_12|, |e_13|, |e_14|` of ours and `||delta^ZC||` of the baseline
//! against time, linear and logarithmic) and `compare.csv` (the plotted series).

use std::fmt::Write as _;
use std::path::Path;

use formation_core::config::{Formation, Scenario};
use formation_core::zhang_chen::{self, ErrorFigures, PairErrors, ZcDesign, SETTLING_BAND};
use formation_core::{Controller, FormationModel, C64};
use serde_json::{json, Value};

use crate::error::{Result, SynthError};
use formation_plot::{
    clip_rect, draw_axes, draw_grid, line, nice_ticks, num, padded_range, polyline, sci, svg_close,
    svg_open, text, Frame,
};

/// The agent the errors are taken relative to (agent 1 of the paper, 0-based).
pub const REFERENCE_AGENT: usize = 0;

/// Smallest error drawn on the logarithmic panel (m).
const LOG_FLOOR: f64 = 1e-6;

/// Colours of ours' pair errors, then the baseline's.
const PAIR_COLOURS: [&str; 4] = ["#1f3f8f", "#2e8b57", "#b8860b", "#8b008b"];
const BASELINE_COLOUR: &str = "#000000";

/// One side of the comparison: its errors and their figures.
#[derive(Debug, Clone)]
pub struct Side {
    /// Errors relative to [`REFERENCE_AGENT`].
    pub errors: PairErrors,
    /// Figures of the stacked norm.
    pub figures: ErrorFigures,
    /// Figures of each pair `e_1j` (order of `errors.others`).
    pub pair_figures: Vec<ErrorFigures>,
    /// Formation poles per axis (rad/s).
    pub poles: Vec<C64>,
}

/// Both runs of one scenario.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// Scenario name.
    pub scenario: String,
    /// Scenario description.
    pub description: String,
    /// Sample time (s).
    pub dt: f64,
    /// Plant steps.
    pub steps: usize,
    /// The paper's controller.
    pub ours: Side,
    /// Zhang and Chen's protocol.
    pub baseline: Side,
    /// The baseline's gains.
    pub design: ZcDesign,
}

fn side(
    formation: &Formation,
    run: &formation_core::sim::SimResult,
    poles: Vec<C64>,
) -> Result<Side> {
    let errors = zhang_chen::pair_errors(formation, run, REFERENCE_AGENT)?;
    let figures = zhang_chen::error_figures(&errors.t, &errors.stacked, SETTLING_BAND)?;
    let pair_figures = errors
        .pairs
        .iter()
        .map(|e| zhang_chen::error_figures(&errors.t, e, SETTLING_BAND))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    Ok(Side {
        errors,
        figures,
        pair_figures,
        poles,
    })
}

/// Runs `scenario` with the paper's `controller` and with the baseline designed for the
/// formation's graph, at the formation's sample time.
pub fn compare(
    formation: &Formation,
    controller: &Controller,
    scenario: &Scenario,
) -> Result<Comparison> {
    let dt = formation.sample_time;
    let model = FormationModel::new(&formation.graph)?;
    let ours_run = formation_core::sim::simulate(formation, controller, scenario, dt)?;
    let design = ZcDesign::paper(&formation.graph)?;
    let base_run = zhang_chen::simulate(formation, &design, scenario, dt)?;
    let ours = side(formation, &ours_run, model.formation_poles(controller)?)?;
    let baseline = side(formation, &base_run, design.formation_poles(&model)?)?;
    Ok(Comparison {
        scenario: scenario.name.clone(),
        description: scenario.description.clone(),
        dt,
        steps: ours_run.summary.steps,
        ours,
        baseline,
        design,
    })
}

fn pole_list(p: &[C64]) -> Value {
    Value::Array(p.iter().map(|z| json!([z.re, z.im])).collect())
}

fn dominant(p: &[C64]) -> f64 {
    p.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max)
}

fn rows(m: &nalgebra::DMatrix<f64>) -> Value {
    json!(formation_core::linalg::to_rows(m))
}

fn figures_json(f: &ErrorFigures) -> Value {
    json!({
        "settling_time": f.settling_time,
        "final_error": f.final_error,
        "peak_error": f.peak_error,
    })
}

fn side_json(s: &Side) -> serde_json::Map<String, Value> {
    let mut m = serde_json::Map::new();
    m.insert("settling_time".into(), json!(s.figures.settling_time));
    m.insert("final_error".into(), json!(s.figures.final_error));
    m.insert("peak_error".into(), json!(s.figures.peak_error));
    let r = s.errors.reference + 1;
    let pairs: serde_json::Map<String, Value> = s
        .errors
        .others
        .iter()
        .zip(&s.pair_figures)
        .map(|(j, f)| (format!("delta_{r}{}", j + 1), figures_json(f)))
        .collect();
    m.insert("pairs".into(), Value::Object(pairs));
    m.insert("dominant_pole_real".into(), json!(dominant(&s.poles)));
    m.insert("formation_poles_per_axis".into(), pole_list(&s.poles));
    m
}

/// `compare.json`: `{"ours": {...}, "baseline": {...}}` with `settling_time` (s),
/// `final_error` and `peak_error` (m) on each side, the per-pair figures, the poles, the
/// baseline's gains, and what was run. `config` and `gains` are the input paths as given.
pub fn to_json(c: &Comparison, config: &str, gains: &str) -> Value {
    let mut ours = side_json(&c.ours);
    ours.insert(
        "controller".into(),
        json!("the gains file's (F, G, K, H), (20)-(22) with the pilot's feedforward, in-process lockstep (formation_core::sim::simulate)"),
    );
    ours.insert("signals".into(), json!("relative positions delta_ij of its graph neighbours (sensed) and the pilot's one-way broadcast; no agent-to-agent communication"));
    let d = &c.design;
    let mut base = side_json(&c.baseline);
    base.insert("protocol".into(), json!("Zhang and Chen (2017) observer-based output feedback, observer-type form: v_i' = (A + B K) v_i + c F (eta_i - sum_j alpha_ij (C v_i - C v_j)), u_i = K v_i + u_i^F, per axis, v_i(0) = 0"));
    base.insert("state_feedback_K".into(), rows(&d.k));
    base.insert("feedback_poles".into(), pole_list(&d.feedback_poles));
    base.insert("riccati_Q".into(), rows(&d.q));
    base.insert("riccati_R".into(), rows(&d.r));
    base.insert("riccati_P".into(), rows(&d.riccati));
    base.insert("observer_gain_F".into(), rows(&d.observer_gain));
    base.insert("coupling_gain".into(), json!(d.coupling));
    base.insert(
        "coupling_rule".into(),
        json!("c = 1 / (2 min_k Re lambda_k), nonzero Laplacian eigenvalues"),
    );
    base.insert("min_re_lambda".into(), json!(d.min_re_lambda));
    base.insert("signals".into(), json!("relative positions delta_ij of its graph neighbours (sensed), the pilot's one-way broadcast, and each neighbour's observer output C v_j (communicated, dof numbers per neighbour per sample)"));
    json!({
        "scenario": c.scenario,
        "description": c.description,
        "config": config,
        "gains": gains,
        "sample_time": c.dt,
        "steps": c.steps,
        "duration": c.dt * c.steps as f64,
        "error": format!("||(e_1j)_j||, e_1j = (p_1 - p_j) - delta*_1j over every other agent j (m); settling_time = last sample farther than {} % of the peak from the final value (s)", SETTLING_BAND * 100.0),
        "ours": Value::Object(ours),
        "baseline": Value::Object(base),
        "files": ["compare.json", "compare_errors.svg", "compare.csv"],
    })
}

/// `compare.csv`: `t` (s), ours' `|e_1j|` for every other agent j, ours' stacked norm and the
/// baseline's stacked norm (m), one row per sample.
pub fn to_csv(c: &Comparison) -> String {
    let r = c.ours.errors.reference + 1;
    let mut out = String::from("t");
    for j in &c.ours.errors.others {
        let _ = write!(out, ",ours_e{r}{}", j + 1);
    }
    out.push_str(",ours_norm,baseline_norm\n");
    for k in 0..c.ours.errors.t.len() {
        let _ = write!(out, "{:?}", c.ours.errors.t[k]);
        for p in &c.ours.errors.pairs {
            let _ = write!(out, ",{:?}", p[k]);
        }
        let _ = writeln!(
            out,
            ",{:?},{:?}",
            c.ours.errors.stacked[k], c.baseline.errors.stacked[k]
        );
    }
    out
}

/// Samples kept for drawing: every `stride`-th and the last.
fn decimate(t: &[f64], y: &[f64], max_points: usize) -> Vec<(f64, f64)> {
    let stride = t.len().div_ceil(max_points.max(1)).max(1);
    let mut pts: Vec<(f64, f64)> = t
        .iter()
        .zip(y)
        .step_by(stride)
        .map(|(a, b)| (*a, *b))
        .collect();
    if let (Some(&lt), Some(&ly)) = (t.last(), y.last()) {
        if pts.last().map(|p| p.0) != Some(lt) {
            pts.push((lt, ly));
        }
    }
    pts
}

struct Curve {
    label: String,
    attrs: String,
    pts: Vec<(f64, f64)>,
}

fn panel(
    s: &mut String,
    f: &Frame,
    id: &str,
    title: &str,
    ylabel: &str,
    curves: &[Curve],
    log: bool,
) {
    let tx = nice_ticks(f.x0, f.x1, 10, false);
    let ty = nice_ticks(f.y0, f.y1, 6, log);
    text(
        s,
        f.left,
        f.top - 8.0,
        r#"font-size="12" font-weight="bold""#,
        title,
    );
    clip_rect(s, &format!("{id}-area"), f);
    draw_grid(s, f, &tx, &ty);
    let _ = writeln!(s, r#"<g clip-path="url(#{id}-area)">"#);
    for cv in curves {
        polyline(s, &f.path(&cv.pts), &cv.attrs);
    }
    let _ = writeln!(s, "</g>");
    draw_axes(s, f, &tx, &ty, "t (s)", ylabel);
}

/// `compare_errors.svg`: the paper's Fig. 7 (`sim1`) or Fig. 9 (`sim2`): ours' `|e_1j|` and
/// the baseline's `||delta^ZC||` against time, on a linear panel and on a log10 panel (values
/// below 1e-6 m drawn at 1e-6 m). Pure string building, deterministic.
pub fn render_svg(c: &Comparison, formation_name: &str) -> String {
    let fig = match c.scenario.as_str() {
        "sim1" => " (the paper's Fig. 7)",
        "sim2" => " (the paper's Fig. 9)",
        _ => "",
    };
    let title = format!(
        "{formation_name}, {}{fig}: ours vs Zhang and Chen (2017)",
        c.scenario
    );
    let e = &c.ours.errors;
    let r = e.reference + 1;
    let mut curves: Vec<Curve> = e
        .others
        .iter()
        .zip(&e.pairs)
        .enumerate()
        .map(|(k, (j, p))| Curve {
            label: format!("ours |δ{r}{} − δ*{r}{}|", j + 1, j + 1),
            attrs: format!(
                r#"stroke="{}" stroke-width="1.6""#,
                PAIR_COLOURS[k % PAIR_COLOURS.len()]
            ),
            pts: decimate(&e.t, p, 1500),
        })
        .collect();
    curves.push(Curve {
        label: "Zhang–Chen ‖δ^ZC‖".into(),
        attrs: format!(r#"stroke="{BASELINE_COLOUR}" stroke-width="1.8" stroke-dasharray="7 4""#),
        pts: decimate(&c.baseline.errors.t, &c.baseline.errors.stacked, 1500),
    });
    let log_curves: Vec<Curve> = curves
        .iter()
        .map(|cv| Curve {
            label: cv.label.clone(),
            attrs: cv.attrs.clone(),
            pts: cv
                .pts
                .iter()
                .map(|&(t, y)| (t, y.max(LOG_FLOOR).log10()))
                .collect(),
        })
        .collect();
    let t_end = e.t.last().copied().unwrap_or(1.0).max(e.t[0] + 1e-9);
    let (_, ymax) = padded_range(curves.iter().flat_map(|cv| cv.pts.iter().map(|p| p.1)));
    let (l0, l1) = padded_range(log_curves.iter().flat_map(|cv| cv.pts.iter().map(|p| p.1)));
    let mut s = String::new();
    svg_open(&mut s, 900.0, 712.0, &title);
    // legend
    let mut lx = 90.0;
    let ly = 52.0;
    for cv in &curves {
        line(&mut s, lx, ly - 4.0, lx + 28.0, ly - 4.0, &cv.attrs);
        text(&mut s, lx + 34.0, ly, r#"font-size="11""#, &cv.label);
        lx += 34.0 + 7.0 * cv.label.chars().count() as f64 + 24.0;
    }
    let top = Frame {
        left: 90.0,
        top: 90.0,
        width: 780.0,
        height: 240.0,
        x0: 0.0_f64.min(e.t[0]),
        x1: t_end,
        y0: 0.0,
        y1: ymax.max(1e-9),
    };
    let bottom = Frame {
        top: 400.0,
        y0: l0.floor(),
        y1: l1.ceil().max(l0.floor() + 1.0),
        ..top
    };
    panel(
        &mut s,
        &top,
        "lin",
        "Formation error (m)",
        "error (m)",
        &curves,
        false,
    );
    panel(
        &mut s,
        &bottom,
        "log",
        "Same, log10 scale (floor 1e-6 m)",
        "log10 error (m)",
        &log_curves,
        true,
    );
    let figs = format!(
        "settling (2 % of peak): ours {} s, baseline {} s; final error: ours {} m, baseline {} m",
        num(c.ours.figures.settling_time, 2),
        num(c.baseline.figures.settling_time, 2),
        sci(c.ours.figures.final_error, 2),
        sci(c.baseline.figures.final_error, 2)
    );
    text(
        &mut s,
        450.0,
        700.0,
        r##"text-anchor="middle" font-size="11" fill="#303030""##,
        &figs,
    );
    svg_close(&mut s);
    s
}

/// Writes `compare.json`, `compare_errors.svg` and `compare.csv` into `dir` (created if
/// missing). Only I/O can fail, reported as [`SynthError::Io`] naming the file, with the I/O
/// error as its source.
pub fn write(dir: &Path, c: &Comparison, json: &Value, formation_name: &str) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| SynthError::io(dir, "cannot create the output directory", e))?;
    let put = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| SynthError::io(&p, "cannot write", e))
    };
    let text = serde_json::to_string_pretty(json).map_err(|e| SynthError::Json {
        path: dir.join("compare.json").display().to_string(),
        source: e,
    })?;
    put("compare.json", &text)?;
    put("compare_errors.svg", &render_svg(c, formation_name))?;
    put("compare.csv", &to_csv(c))?;
    Ok(())
}

/// A few lines for the terminal.
pub fn summary(c: &Comparison) -> String {
    let row = |name: &str, s: &Side| {
        format!(
            "{name:<9} settling {:>7.2} s   final {:>10.3e} m   peak {:>8.4} m   dominant pole {:+.3}",
            s.figures.settling_time,
            s.figures.final_error,
            s.figures.peak_error,
            dominant(&s.poles)
        )
    };
    format!(
        "{} ({} steps of {} s), error ||(e_1j)_j||:\n{}\n{}\nbaseline: K = [{}, {}], F = [{:.4}, {:.4}], c = {:.4} (min Re lambda = {:.4})\n",
        c.scenario,
        c.steps,
        c.dt,
        row("ours", &c.ours),
        row("baseline", &c.baseline),
        c.design.k[(0, 0)],
        c.design.k[(0, 1)],
        c.design.observer_gain[(0, 0)],
        c.design.observer_gain[(1, 0)],
        c.design.coupling,
        c.design.min_re_lambda
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::Gains;

    fn paper_comparison(scenario: &str) -> (Formation, Comparison) {
        let f = Formation::from_yaml_str(
            include_str!("../../config/paper_case.yaml"),
            "paper_case.yaml",
        )
        .unwrap();
        let g = Gains::from_yaml_str(
            include_str!("../../config/gains_paper.yaml"),
            "gains_paper.yaml",
        )
        .unwrap();
        let sc = f.scenario(scenario).unwrap().clone();
        let c = compare(&f, g.continuous().unwrap(), &sc).unwrap();
        (f, c)
    }

    #[test]
    fn figure_is_well_formed_and_deterministic() {
        let (f, c) = paper_comparison("sim1");
        let a = render_svg(&c, &f.name);
        formation_plot::well_formed(&a).unwrap();
        assert_eq!(a, render_svg(&c, &f.name));
        assert!(a.contains("Fig. 7") && !a.contains("NaN"));
        let j = to_json(&c, "c.yaml", "g.yaml");
        for side in ["ours", "baseline"] {
            for k in ["settling_time", "final_error", "peak_error"] {
                assert!(j[side][k].as_f64().unwrap().is_finite(), "{side}.{k}");
            }
        }
        let csv = to_csv(&c);
        assert_eq!(csv.lines().count(), c.steps + 2);
    }

    #[test]
    fn decimation_keeps_the_ends() {
        let t: Vec<f64> = (0..10).map(f64::from).collect();
        let pts = decimate(&t, &t, 4);
        assert_eq!(pts.first(), Some(&(0.0, 0.0)));
        assert_eq!(pts.last(), Some(&(9.0, 9.0)));
        assert!(pts.len() <= 5);
        assert_eq!(decimate(&t, &t, 100).len(), 10);
    }
}
