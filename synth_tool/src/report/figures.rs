//! The report's two figures, built from plain data ([`PoleFigure`], [`ConvergenceFigure`]) by
//! pure functions on [`formation_plot`]'s primitives:
//!
//! * `poles.svg` (the paper's Fig. 4): the complex plane with the discs `D(0, r)` and
//!   `D(qc, rho)` of the final region (their intersection shaded), the initial region's
//!   `D(qc, rho)` dashed, the damping floor's sector lines, the initial poles (light grey), the
//!   final poles (dark) and the path of every pole over the accepted iterations
//!   ([`super::poles`]); a second panel zooms on the dominant poles.
//! * `convergence.svg` (Fig. 5): the dominant pole's real part with the decay bound
//!   `sigma = qc + rho`, and the worst damping with the damping floor, per accepted iteration.
//!
//! Non-finite values are skipped, never plotted; the output is deterministic.

use formation_core::{Formation, PoleAnalysis};
use formation_plot::{
    clip_rect, coord as c, dots, draw_axes, draw_grid, finite_range, line, nice_ticks, num_d,
    padded_range, polyline, svg_close, svg_open, text, Frame,
};

use super::poles;
use crate::synth::SynthOutput;

const INITIAL_GREY: &str = "#a0a0a0";
const FINAL_DARK: &str = "#1a1a1a";
const REGION_FILL: &str = "#dde7f3";
const SERIES_BLUE: &str = "#1f3f8f";
const FLOOR_RED: &str = "#b22222";

/// Plain data of the pole figure.
#[derive(Debug, Clone, Default)]
pub(super) struct PoleFigure {
    title: String,
    /// Final region `[r, qc, rho]`.
    final_region: [f64; 3],
    /// Initial region `[r, qc, rho]`.
    initial_region: Option<[f64; 3]>,
    damping_floor: Option<f64>,
    initial_poles: Vec<[f64; 2]>,
    final_poles: Vec<[f64; 2]>,
    /// Poles of the accepted iterations, in order.
    frames: Vec<Vec<[f64; 2]>>,
    /// Dominant pole real part, initial and final.
    dominant: [f64; 2],
}

pub(super) fn pole_figure(
    formation: &Formation,
    out: &SynthOutput,
    initial: &PoleAnalysis,
) -> PoleFigure {
    let pairs = |v: &[formation_core::C64]| v.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>();
    let reg = |r: &formation_core::Region| [r.r(), r.qc(), r.rho()];
    PoleFigure {
        title: format!("Formation poles: {}", formation.name),
        final_region: reg(&out.region),
        initial_region: formation
            .region
            .as_ref()
            .map(reg)
            .or_else(|| out.history.first().map(|it| it.region)),
        damping_floor: out.damping_floor,
        initial_poles: pairs(&initial.poles),
        final_poles: pairs(&out.analysis.poles),
        frames: out
            .history
            .iter()
            .filter(|it| it.accepted)
            .map(|it| it.poles.clone())
            .collect(),
        dominant: [initial.dominant_pole_real, out.analysis.dominant_pole_real],
    }
}

fn valid_region(g: &[f64; 3]) -> bool {
    g.iter().all(|v| v.is_finite()) && g[0] > 0.0 && g[2] > 0.0
}

/// `X` marker path data of half-size `h` at each point inside `f`.
fn cross_marks(f: &Frame, pts: &[[f64; 2]], h: f64) -> String {
    let mut d = String::new();
    for p in pts {
        if !(p[0].is_finite() && p[1].is_finite() && f.contains(p[0], p[1])) {
            continue;
        }
        let (x, y) = (f.px(p[0]), f.py(p[1]));
        w!(d, "M{} {}L{} {}", c(x - h), c(y - h), c(x + h), c(y + h));
        w!(d, "M{} {}L{} {}", c(x - h), c(y + h), c(x + h), c(y - h));
    }
    d
}

/// The zoom window on the dominant poles: real part in `[3 min(dominant), small margin]`
/// (so both the initial and the final dominant poles are inside).
fn zoom_x_range(dominant: [f64; 2]) -> (f64, f64) {
    let (lo, hi) = finite_range(dominant).unwrap_or((-1.0, -1.0));
    let x_lo = if lo < 0.0 { 3.0 * lo } else { -1.0 };
    let hi = hi.max(0.0);
    (x_lo, (hi + 0.05 * (hi - x_lo)).max(hi + 0.1))
}

/// Draws one complex-plane panel (`id` keeps the clip ids of the panels apart).
fn draw_plane(
    s: &mut String,
    fig: &PoleFigure,
    f: &Frame,
    id: &str,
    mark: f64,
    zoom: Option<&Frame>,
) {
    let tx = nice_ticks(f.x0, f.x1, ((f.width / 45.0) as usize).max(3), false);
    let ty = nice_ticks(f.y0, f.y1, ((f.height / 60.0) as usize).max(2), false);
    clip_rect(s, &format!("{id}-area"), f);
    wl!(s, r#"<g clip-path="url(#{id}-area)">"#);
    let g = fig.final_region;
    if valid_region(&g) {
        // the region: D(qc, rho) clipped by D(0, r)
        wl!(
            s,
            r#"<defs><clipPath id="{id}-disc"><circle cx="{}" cy="{}" r="{}"/></clipPath></defs>"#,
            c(f.px(0.0)),
            c(f.py(0.0)),
            c(g[0] * f.sx())
        );
        wl!(
            s,
            r#"<circle cx="{}" cy="{}" r="{}" fill="{REGION_FILL}" stroke="none" clip-path="url(#{id}-disc)"/>"#,
            c(f.px(g[1])),
            c(f.py(0.0)),
            c(g[2] * f.sx())
        );
    }
    draw_grid(s, f, &tx, &ty);
    let axis = r##"stroke="#808080" stroke-width="0.8""##;
    line(s, f.px(0.0), f.top, f.px(0.0), f.bottom(), axis);
    line(s, f.left, f.py(0.0), f.right(), f.py(0.0), axis);
    if let Some(z) = fig
        .damping_floor
        .filter(|z| z.is_finite() && (0.0..1.0).contains(z))
    {
        let len = 4.0 * (f.x1 - f.x0).abs().max((f.y1 - f.y0).abs());
        let (x, y) = (-z * len, (1.0 - z * z).sqrt() * len);
        let attrs = format!(r#"stroke="{FLOOR_RED}" stroke-width="1" stroke-dasharray="2 3""#);
        line(s, f.px(0.0), f.py(0.0), f.px(x), f.py(y), &attrs);
        line(s, f.px(0.0), f.py(0.0), f.px(x), f.py(-y), &attrs);
    }
    if let Some(g0) = fig.initial_region.filter(valid_region) {
        let dashed = r##"fill="none" stroke="#505050" stroke-width="1.1" stroke-dasharray="6 4""##;
        wl!(
            s,
            r#"<circle cx="{}" cy="{}" r="{}" {dashed}/>"#,
            c(f.px(g0[1])),
            c(f.py(0.0)),
            c(g0[2] * f.sx())
        );
        if (g0[0] - g[0]).abs() > 1e-9 * g[0].abs().max(1.0) {
            wl!(
                s,
                r#"<circle cx="{}" cy="{}" r="{}" {dashed}/>"#,
                c(f.px(0.0)),
                c(f.py(0.0)),
                c(g0[0] * f.sx())
            );
        }
    }
    if valid_region(&g) {
        let solid = r##"fill="none" stroke="#000000" stroke-width="1.3""##;
        for (cx, rad) in [(0.0, g[0]), (g[1], g[2])] {
            wl!(
                s,
                r#"<circle cx="{}" cy="{}" r="{}" {solid}/>"#,
                c(f.px(cx)),
                c(f.py(0.0)),
                c(rad * f.sx())
            );
        }
    }
    if let Some(z) = zoom {
        wl!(
            s,
            r##"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#404040" stroke-width="0.8" stroke-dasharray="3 2"/>"##,
            c(f.px(z.x0)),
            c(f.py(z.y1)),
            c((z.x1 - z.x0) * f.sx()),
            c((z.y1 - z.y0) * f.sx())
        );
    }
    // pole paths over the accepted iterations
    let mut paths = String::new();
    for t in poles::pole_tracks(&fig.frames) {
        let pts: Vec<(f64, f64)> = t.iter().map(|p| (p[0], p[1])).collect();
        let d = f.path(&pts);
        if d.contains('L') {
            wl!(paths, r#"<path d="{d}"/>"#);
        }
    }
    if !paths.is_empty() {
        wl!(
            s,
            r##"<g fill="none" stroke="#000000" stroke-width="0.7" stroke-linejoin="round">"##
        );
        s.push_str(&paths);
        wl!(s, "</g>");
    }
    for (pts, colour) in [
        (&fig.initial_poles, INITIAL_GREY),
        (&fig.final_poles, FINAL_DARK),
    ] {
        let d = cross_marks(f, pts, mark);
        if !d.is_empty() {
            wl!(
                s,
                r#"<path d="{d}" fill="none" stroke="{colour}" stroke-width="1.8"/>"#
            );
        }
    }
    wl!(s, "</g>");
    draw_axes(s, f, &tx, &ty, "Re (rad/s)", "Im (rad/s)");
}

/// Renders the pole figure (the paper's Fig. 4) as an 800 x 600 SVG.
pub(super) fn render_poles_svg(fig: &PoleFigure) -> String {
    let mut s = String::new();
    svg_open(&mut s, 800.0, 600.0, &fig.title);
    // full view: every circle and every pole
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    for g in std::iter::once(fig.final_region)
        .chain(fig.initial_region)
        .filter(valid_region)
    {
        xs.extend([-g[0], g[0], g[1] - g[2], g[1] + g[2]]);
        ys.extend([g[0], g[2]]);
    }
    for p in fig
        .initial_poles
        .iter()
        .chain(&fig.final_poles)
        .chain(fig.frames.iter().flatten())
    {
        if p[0].is_finite() && p[1].is_finite() {
            xs.push(p[0]);
            ys.push(p[1].abs());
        }
    }
    let (x0, x1) = finite_range(xs).unwrap_or((-1.0, 1.0));
    let ymax = finite_range(ys).map_or(1.0, |r| r.1.max(1e-6));
    let pad = 0.04 * (x1 - x0).max(2.0 * ymax);
    let main = Frame::fit_equal(
        [70.0, 52.0, 440.0, 300.0],
        (x0 - pad, x1 + pad),
        (-ymax - pad, ymax + pad),
    );
    let zx = zoom_x_range(fig.dominant);
    let zoom = Frame::fit_equal([600.0, 52.0, 180.0, 478.0], zx, (0.0, 0.0));
    text(
        &mut s,
        main.left,
        main.top - 8.0,
        r#"font-size="12""#,
        "Full view",
    );
    text(
        &mut s,
        zoom.left,
        zoom.top - 8.0,
        r#"font-size="12""#,
        "Zoom on the dominant poles",
    );
    draw_plane(&mut s, fig, &main, "main", 3.0, Some(&zoom));
    draw_plane(&mut s, fig, &zoom, "zoom", 4.0, None);

    // legend
    let (lx, mut ly) = (72.0, 412.0);
    let mut item = |s: &mut String, swatch: &str, label: &str| {
        wl!(
            s,
            r#"<g transform="translate({} {})">{swatch}</g>"#,
            c(lx),
            c(ly)
        );
        text(s, lx + 34.0, ly + 4.0, "", label);
        ly += 20.0;
    };
    item(
        &mut s,
        r##"<line x1="0" y1="0" x2="26" y2="0" stroke="#000000" stroke-width="1.3"/>"##,
        "final discs D(0, r), D(qc, ρ)",
    );
    item(
        &mut s,
        &format!(
            r##"<rect x="0" y="-6" width="26" height="12" fill="{REGION_FILL}" stroke="none"/>"##
        ),
        "final region (intersection)",
    );
    item(
        &mut s,
        r##"<line x1="0" y1="0" x2="26" y2="0" stroke="#505050" stroke-width="1.1" stroke-dasharray="6 4"/>"##,
        "initial disc D(qc, ρ)",
    );
    let mark = |colour: &str| {
        format!(
            r#"<path d="M9 -4L17 4M9 4L17 -4" fill="none" stroke="{colour}" stroke-width="1.8"/>"#
        )
    };
    item(&mut s, &mark(INITIAL_GREY), "initial poles");
    item(&mut s, &mark(FINAL_DARK), "final poles");
    item(
        &mut s,
        r##"<line x1="0" y1="0" x2="26" y2="0" stroke="#000000" stroke-width="0.7"/>"##,
        &format!("pole paths ({} iterations)", fig.frames.len()),
    );
    if let Some(z) = fig.damping_floor {
        item(
            &mut s,
            &format!(
                r#"<line x1="0" y1="0" x2="26" y2="0" stroke="{FLOOR_RED}" stroke-dasharray="2 3"/>"#
            ),
            &format!("damping floor ζ = {}", num_d(z, 3)),
        );
    }

    // region summary
    let (tx, mut ty) = (345.0, 412.0);
    let mut line_t = |s: &mut String, body: &str, bold: bool| {
        let attrs = if bold {
            r#"font-size="11" font-weight="bold""#
        } else {
            r#"font-size="11""#
        };
        text(s, tx, ty + 4.0, attrs, body);
        ty += 16.0;
    };
    let g = fig.final_region;
    line_t(&mut s, "Final region (rad/s)", true);
    line_t(
        &mut s,
        &format!(
            "r = {}, qc = {}, ρ = {}",
            num_d(g[0], 2),
            num_d(g[1], 2),
            num_d(g[2], 3)
        ),
        false,
    );
    line_t(
        &mut s,
        &format!("σ = qc + ρ = {}", num_d(g[1] + g[2], 3)),
        false,
    );
    if let Some(g0) = fig.initial_region {
        line_t(&mut s, "Initial region (rad/s)", true);
        line_t(
            &mut s,
            &format!(
                "r = {}, qc = {}, ρ = {}",
                num_d(g0[0], 2),
                num_d(g0[1], 2),
                num_d(g0[2], 3)
            ),
            false,
        );
        line_t(
            &mut s,
            &format!("σ = qc + ρ = {}", num_d(g0[1] + g0[2], 3)),
            false,
        );
    }
    line_t(&mut s, "Dominant pole real part (rad/s)", true);
    line_t(
        &mut s,
        &format!(
            "{} → {}",
            num_d(fig.dominant[0], 3),
            num_d(fig.dominant[1], 3)
        ),
        false,
    );
    svg_close(&mut s);
    s
}

// ------------------------------------------------------------------------------ Fig. 5

/// Plain data of the convergence figure (accepted iterations only).
#[derive(Debug, Clone, Default)]
pub(super) struct ConvergenceFigure {
    title: String,
    /// Iteration indices.
    k: Vec<f64>,
    dominant: Vec<f64>,
    /// Decay bound of the iteration's region.
    sigma: Vec<f64>,
    damping: Vec<f64>,
    damping_floor: Option<f64>,
    /// Index of the first refinement iteration.
    refine_start: Option<f64>,
}

pub(super) fn convergence_figure(formation: &Formation, out: &SynthOutput) -> ConvergenceFigure {
    let acc: Vec<_> = out.history.iter().filter(|it| it.accepted).collect();
    ConvergenceFigure {
        title: format!("Convergence of the shaping iterations: {}", formation.name),
        k: acc.iter().map(|it| it.iteration as f64).collect(),
        dominant: acc.iter().map(|it| it.dominant_pole_real).collect(),
        sigma: acc.iter().map(|it| it.region[1] + it.region[2]).collect(),
        damping: acc.iter().map(|it| it.worst_damping).collect(),
        damping_floor: out.damping_floor,
        refine_start: acc
            .iter()
            .find(|it| it.stage == crate::status::Stage::Refine)
            .map(|it| it.iteration as f64),
    }
}

/// One line series of a panel: values and SVG stroke attributes.
struct Series<'a> {
    values: &'a [f64],
    attrs: String,
    colour: &'a str,
    label: String,
}

fn draw_series_panel(
    s: &mut String,
    fig: &ConvergenceFigure,
    f: &Frame,
    id: &str,
    title: &str,
    ylabel: &str,
    series: &[Series<'_>],
) {
    let tx = nice_ticks(f.x0, f.x1, 10, true);
    let ty = nice_ticks(f.y0, f.y1, 6, false);
    text(
        s,
        f.left,
        f.top - 8.0,
        r#"font-size="12" font-weight="bold""#,
        title,
    );
    // legend, right-aligned above the panel
    let mut lx = f.right() - 180.0 * series.len() as f64;
    for se in series {
        line(s, lx, f.top - 12.0, lx + 26.0, f.top - 12.0, &se.attrs);
        text(s, lx + 32.0, f.top - 8.0, r#"font-size="11""#, &se.label);
        lx += 180.0;
    }
    clip_rect(s, &format!("{id}-area"), f);
    draw_grid(s, f, &tx, &ty);
    wl!(s, r#"<g clip-path="url(#{id}-area)">"#);
    if let Some(k) = fig.refine_start.filter(|k| k.is_finite()) {
        line(
            s,
            f.px(k),
            f.top,
            f.px(k),
            f.bottom(),
            r##"stroke="#707070" stroke-width="1" stroke-dasharray="4 3""##,
        );
        text(
            s,
            f.px(k) + 4.0,
            f.top + 14.0,
            r##"font-size="11" fill="#505050""##,
            "refine",
        );
    }
    let few = fig.k.len() <= 40;
    for se in series {
        let pts: Vec<(f64, f64)> = fig
            .k
            .iter()
            .copied()
            .zip(se.values.iter().copied())
            .collect();
        let d = f.path(&pts);
        if d.contains('L') {
            polyline(s, &d, &se.attrs);
        }
        if few || !d.contains('L') {
            dots(s, f, &pts, 2.5, se.colour);
        }
    }
    wl!(s, "</g>");
    draw_axes(s, f, &tx, &ty, "", ylabel);
}

/// Renders the convergence figure (the paper's Fig. 5) as an 800 x 600 SVG.
pub(super) fn render_convergence_svg(fig: &ConvergenceFigure) -> String {
    let mut s = String::new();
    svg_open(&mut s, 800.0, 600.0, &fig.title);
    let (k0, k1) = match finite_range(fig.k.iter().copied()) {
        Some((a, b)) if b > a => (a, b),
        Some((a, _)) => (a - 1.0, a + 1.0),
        None => (0.0, 1.0),
    };
    let top_vals = fig.dominant.iter().chain(&fig.sigma).copied();
    let (a0, a1) = padded_range(top_vals);
    let bottom_vals = fig.damping.iter().copied().chain(fig.damping_floor);
    let (b0, b1) = padded_range(bottom_vals);
    let top = Frame {
        left: 80.0,
        top: 70.0,
        width: 690.0,
        height: 210.0,
        x0: k0,
        x1: k1,
        y0: a0,
        y1: a1,
    };
    let bottom = Frame {
        top: 345.0,
        y0: b0,
        y1: b1,
        ..top
    };
    let floor_vals: Vec<f64> = fig
        .damping_floor
        .map(|z| vec![z; fig.k.len()])
        .unwrap_or_default();
    draw_series_panel(
        &mut s,
        fig,
        &top,
        "top",
        "Dominant pole real part",
        "Re (rad/s)",
        &[
            Series {
                values: &fig.dominant,
                attrs: format!(r#"stroke="{SERIES_BLUE}" stroke-width="1.6""#),
                colour: SERIES_BLUE,
                label: "dominant pole real part".into(),
            },
            Series {
                values: &fig.sigma,
                attrs: r##"stroke="#505050" stroke-width="1.4" stroke-dasharray="6 4""##.into(),
                colour: "#505050",
                label: "bound σ = qc + ρ".into(),
            },
        ],
    );
    let mut bottom_series = vec![Series {
        values: &fig.damping,
        attrs: format!(r#"stroke="{SERIES_BLUE}" stroke-width="1.6""#),
        colour: SERIES_BLUE,
        label: "worst damping".into(),
    }];
    if let Some(z) = fig.damping_floor {
        bottom_series.push(Series {
            values: &floor_vals,
            attrs: format!(r#"stroke="{FLOOR_RED}" stroke-width="1.4" stroke-dasharray="6 4""#),
            colour: FLOOR_RED,
            label: format!("damping floor ζ = {}", num_d(z, 3)),
        });
    }
    draw_series_panel(
        &mut s,
        fig,
        &bottom,
        "bottom",
        "Worst damping cos θ",
        "cos θ",
        &bottom_series,
    );
    text(
        &mut s,
        bottom.left + bottom.width / 2.0,
        bottom.bottom() + 36.0,
        r#"text-anchor="middle""#,
        "iteration k (accepted iterations)",
    );
    svg_close(&mut s);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Well-formed XML (formation_plot's checker), an SVG root, and no non-finite number.
    fn check_svg(svg: &str) {
        assert!(svg.starts_with("<svg "), "{}", &svg[..40.min(svg.len())]);
        assert!(svg.trim_end().ends_with("</svg>"));
        formation_plot::well_formed(svg).unwrap();
        assert!(
            !svg.contains("NaN") && !svg.contains("inf"),
            "non-finite number in the SVG"
        );
    }

    fn figure() -> PoleFigure {
        let a = vec![
            [-0.13, 1.37],
            [-0.13, -1.37],
            [-7.6, 0.0],
            [-0.6, 0.4],
            [-0.6, -0.4],
        ];
        let b = vec![
            [-0.5, 1.3],
            [-0.5, -1.3],
            [-7.7, 0.0],
            [-0.8, 0.5],
            [-0.8, -0.5],
        ];
        let z = vec![
            [-1.05, 1.2],
            [-1.05, -1.2],
            [-7.7, 0.0],
            [-1.1, 0.6],
            [-1.1, -0.6],
        ];
        PoleFigure {
            title: "test <&>".into(),
            final_region: [28.0, -30.0, 28.95],
            initial_region: Some([28.0, -30.0, 29.95]),
            damping_floor: None,
            initial_poles: a.clone(),
            final_poles: z.clone(),
            frames: vec![a, b, z],
            dominant: [-0.13, -1.05],
        }
    }

    #[test]
    fn zoom_window_holds_both_dominant_poles() {
        let z = zoom_x_range([-0.13, -1.05]);
        assert!((z.0 + 3.15).abs() < 1e-12 && z.1 >= 0.1, "{z:?}");
        let z = zoom_x_range([f64::NAN, f64::NAN]);
        assert!(z.0 < 0.0 && z.1 > 0.0);
    }

    #[test]
    fn poles_figure_is_well_formed_and_deterministic() {
        let fig = figure();
        let svg = render_poles_svg(&fig);
        check_svg(&svg);
        assert_eq!(svg, render_poles_svg(&fig));
        // two final circles and the dashed initial one, in both panels, plus the clip discs
        assert_eq!(
            svg.matches(r##"stroke="#000000" stroke-width="1.3""##)
                .count(),
            2 * 2 + 1
        );
        assert_eq!(svg.matches("stroke-dasharray=\"6 4\"").count(), 2 + 1);
        assert!(svg.matches("<circle").count() >= 6);
        assert!(svg.contains("test &lt;&amp;&gt;"));
        assert!(svg.contains("<path d=\"M"));
        assert!(svg.contains("Re (rad/s)") && svg.contains("Im (rad/s)"));
    }

    #[test]
    fn degenerate_pole_figures_do_not_panic() {
        let mut fig = figure();
        fig.frames.truncate(1);
        fig.damping_floor = Some(0.5);
        check_svg(&render_poles_svg(&fig));
        let fig = PoleFigure {
            final_region: [f64::NAN, -1.0, 1.0],
            initial_region: None,
            initial_poles: vec![[f64::NAN, 0.0]],
            final_poles: vec![],
            frames: vec![vec![], vec![[f64::INFINITY, 1.0]]],
            dominant: [f64::NAN, f64::NAN],
            ..PoleFigure::default()
        };
        check_svg(&render_poles_svg(&fig));
        check_svg(&render_poles_svg(&PoleFigure::default()));
    }

    #[test]
    fn convergence_figure_is_well_formed() {
        let fig = ConvergenceFigure {
            title: "conv".into(),
            k: vec![0.0, 1.0, 2.0, 3.0],
            dominant: vec![-0.13, -0.2, f64::NAN, -0.5],
            sigma: vec![-0.05, -0.1, -0.15, -0.2],
            damping: vec![0.1, 0.2, 0.3, 0.35],
            damping_floor: Some(0.3),
            refine_start: Some(3.0),
        };
        let svg = render_convergence_svg(&fig);
        check_svg(&svg);
        assert_eq!(svg, render_convergence_svg(&fig));
        assert!(svg.contains(">refine</text>"));
        assert!(svg.contains("damping floor"));
        // a single iteration, and nothing at all
        let one = ConvergenceFigure {
            k: vec![0.0],
            dominant: vec![-0.13],
            sigma: vec![-0.05],
            damping: vec![f64::NAN],
            ..ConvergenceFigure::default()
        };
        let svg = render_convergence_svg(&one);
        check_svg(&svg);
        assert!(svg.contains("r=\"2.5\""));
        check_svg(&render_convergence_svg(&ConvergenceFigure::default()));
    }
}
