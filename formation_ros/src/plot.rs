//! SVG figures of a run, like the paper's Figs. 6-9 (section 7), built by pure functions from
//! the recorded steps (`formation_core::sim::SimResult`, what `plant_sim` records or
//! `sim::simulate` returns):
//!
//! * `trajectories.svg` (Figs. 6, 8): the agents' paths in the x-y plane (equal scales), a
//!   circle at each start and a square at each end, and the steering point's path, dashed;
//! * `formation_errors.svg` (Figs. 7, 9): `|e_ij|` versus time for every sensing edge;
//! * `positions.svg`: each position coordinate versus time, one panel per axis, with the
//!   steering point dashed.
//!
//! Every data series is one `<path>` with a `class` attribute (`agent`, `edge`, `steering`) and
//! a `data-series` label, so tests and scripts can count them. At most [`MAX_POINTS`] points
//! are drawn per series (evenly strided, the last sample always kept).
//!
//! Ticks, ranges (5 % padding), coordinates (2 decimals) and the SVG primitives are
//! [`formation_plot`]'s, shared with `synth_tool`'s figures: one policy, stated there.

use formation_core::sim::SimResult;
use formation_plot::{
    clip_rect, coord as c, draw_axes, draw_grid, legend_box, nice_ticks, padded_range, series,
    svg_close, svg_open, Frame, LegendItem, PADDING,
};

/// The most points drawn per series.
pub const MAX_POINTS: usize = 1500;

/// File names of the figures, in the order [`figures`] returns them.
pub const FILES: [&str; 3] = ["trajectories.svg", "formation_errors.svg", "positions.svg"];

const PALETTE: [&str; 10] = [
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2",
    "#7f7f7f", "#bcbd22",
];

fn color(i: usize) -> &'static str {
    PALETTE[i % PALETTE.len()]
}

/// `writeln!` into a `String`, which cannot fail.
macro_rules! wl {
    ($dst:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($dst, $($arg)*);
    }};
}

/// The three figures (module documentation) as `(file name, SVG text)`.
pub fn figures(result: &SimResult, title: &str) -> Vec<(&'static str, String)> {
    vec![
        (FILES[0], trajectories(result, title)),
        (FILES[1], formation_errors(result, title)),
        (FILES[2], positions(result, title)),
    ]
}

/// Indices of the samples drawn: every `stride`-th and the last ([`MAX_POINTS`]).
fn sample_indices(len: usize) -> Vec<usize> {
    formation_plot::sample_indices(len, MAX_POINTS)
}

/// The clip path and the grid of a panel; its data goes into `<g clip-path="url(#{clip})">`,
/// then [`finish_panel`] draws the axes over it.
fn start_panel(s: &mut String, f: &Frame, clip: &str) {
    let (xt, yt) = panel_ticks(f);
    clip_rect(s, clip, f);
    draw_grid(s, f, &xt, &yt);
    wl!(s, r#"<g clip-path="url(#{clip})">"#);
}

/// Closes the panel's data group and draws its axes.
fn finish_panel(s: &mut String, f: &Frame, xlabel: &str, ylabel: &str) {
    let (xt, yt) = panel_ticks(f);
    wl!(s, "</g>");
    draw_axes(s, f, &xt, &yt, xlabel, ylabel);
}

fn panel_ticks(f: &Frame) -> (formation_plot::Ticks, formation_plot::Ticks) {
    (
        nice_ticks(f.x0, f.x1, 8, false),
        nice_ticks(f.y0, f.y1, 6, false),
    )
}

/// One data series: solid 1.8 px, or dashed 1.5 px (the steering point).
fn line_series(s: &mut String, class: &str, name: &str, col: &str, dashed: bool, d: &str) {
    let attrs = if dashed {
        format!(r#"stroke="{col}" stroke-width="1.5" stroke-dasharray="6 4""#)
    } else {
        format!(r#"stroke="{col}" stroke-width="1.8""#)
    };
    series(s, class, name, d, &attrs);
}

fn item(label: String, colour: &str, dashed: bool) -> LegendItem {
    LegendItem {
        label,
        colour: colour.into(),
        dashed,
    }
}

fn agents(result: &SimResult) -> usize {
    result.records.first().map_or(0, |r| r.p.len())
}

/// Writes [`figures`] into `dir`; returns the file names. Errors name the file.
pub fn write(
    dir: &std::path::Path,
    result: &SimResult,
    title: &str,
) -> crate::Result<Vec<&'static str>> {
    let mut names = Vec::new();
    for (name, svg) in figures(result, title) {
        let path = dir.join(name);
        std::fs::write(&path, svg)
            .map_err(|e| crate::Error::runtime(format!("{}: cannot write: {e}", path.display())))?;
        names.push(name);
    }
    Ok(names)
}

/// `trajectories.svg`: x-y paths (module documentation).
pub fn trajectories(result: &SimResult, title: &str) -> String {
    let n = agents(result);
    let idx = sample_indices(result.records.len());
    let recs = &result.records;
    let xs = recs
        .iter()
        .flat_map(|r| r.p.iter().map(|p| p.x).chain([r.steering_point.x]));
    let ys = recs
        .iter()
        .flat_map(|r| r.p.iter().map(|p| p.y).chain([r.steering_point.y]));
    let (w, h) = (760.0, 640.0);
    let f = Frame::fit_equal(
        [70.0, 40.0, w - 100.0, h - 100.0],
        padded_range(xs),
        padded_range(ys),
    );
    let mut s = String::new();
    svg_open(&mut s, w, h, &format!("{title}: agent trajectories"));
    start_panel(&mut s, &f, "plane");
    for i in 0..n {
        let pts: Vec<_> = idx
            .iter()
            .map(|&k| (recs[k].p[i].x, recs[k].p[i].y))
            .collect();
        line_series(
            &mut s,
            "agent",
            &format!("agent {}", i + 1),
            color(i),
            false,
            &f.path(&pts),
        );
    }
    let pts: Vec<_> = idx
        .iter()
        .map(|&k| (recs[k].steering_point.x, recs[k].steering_point.y))
        .collect();
    line_series(
        &mut s,
        "steering",
        "steering point",
        "#000000",
        true,
        &f.path(&pts),
    );
    if let (Some(first), Some(last)) = (recs.first(), recs.last()) {
        for i in 0..n {
            let (x0, y0) = (f.px(first.p[i].x), f.py(first.p[i].y));
            let (x1, y1) = (f.px(last.p[i].x), f.py(last.p[i].y));
            if x0.is_finite() && y0.is_finite() {
                wl!(
                    s,
                    r##"<circle class="start" cx="{}" cy="{}" r="5" fill="#ffffff" stroke="{}" stroke-width="2"/>"##,
                    c(x0),
                    c(y0),
                    color(i)
                );
            }
            if x1.is_finite() && y1.is_finite() {
                wl!(
                    s,
                    r#"<rect class="end" x="{}" y="{}" width="9" height="9" fill="{}"/>"#,
                    c(x1 - 4.5),
                    c(y1 - 4.5),
                    color(i)
                );
            }
        }
        for (r, class) in [(first, "start"), (last, "end")] {
            let (x, y) = (f.px(r.steering_point.x), f.py(r.steering_point.y));
            if x.is_finite() && y.is_finite() {
                wl!(
                    s,
                    r##"<circle class="steering-{class}" cx="{}" cy="{}" r="3.5" fill="#000000"/>"##,
                    c(x),
                    c(y)
                );
            }
        }
    }
    finish_panel(&mut s, &f, "x (m)", "y (m)");
    let mut items: Vec<LegendItem> = (0..n)
        .map(|i| item(format!("agent {}", i + 1), color(i), false))
        .collect();
    items.push(item("steering point".into(), "#000000", true));
    legend_box(&mut s, &f, &items);
    formation_plot::text(
        &mut s,
        f.left,
        h - 12.0,
        r##"font-size="11" fill="#555555""##,
        "circle: start, square: end",
    );
    svg_close(&mut s);
    s
}

/// `formation_errors.svg`: `|e_ij|` versus time (module documentation).
pub fn formation_errors(result: &SimResult, title: &str) -> String {
    let idx = sample_indices(result.records.len());
    let recs = &result.records;
    let (w, h) = (800.0, 480.0);
    let t = padded_range(recs.iter().map(|r| r.t));
    let ymax = recs
        .iter()
        .flat_map(|r| r.formation_errors.iter().map(|e| e.norm()))
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let f = Frame {
        left: 80.0,
        top: 40.0,
        width: w - 110.0,
        height: h - 100.0,
        x0: t.0.max(0.0).min(t.1),
        x1: recs.last().map_or(1.0, |r| r.t.max(1e-9)),
        y0: 0.0,
        y1: if ymax > 0.0 {
            (1.0 + PADDING) * ymax
        } else {
            1.0
        },
    };
    let mut s = String::new();
    svg_open(&mut s, w, h, &format!("{title}: formation errors"));
    start_panel(&mut s, &f, "errors");
    let mut items = Vec::new();
    for (e, &(i, j)) in result.edges.iter().enumerate() {
        let name = format!("|e_{}{}|", i + 1, j + 1);
        let pts: Vec<_> = idx
            .iter()
            .map(|&k| {
                (
                    recs[k].t,
                    recs[k]
                        .formation_errors
                        .get(e)
                        .map_or(f64::NAN, |v| v.norm()),
                )
            })
            .collect();
        line_series(&mut s, "edge", &name, color(e), false, &f.path(&pts));
        items.push(item(name, color(e), false));
    }
    finish_panel(&mut s, &f, "t (s)", "|e_ij| (m)");
    legend_box(&mut s, &f, &items);
    svg_close(&mut s);
    s
}

/// `positions.svg`: coordinates versus time, one panel per axis (module documentation).
pub fn positions(result: &SimResult, title: &str) -> String {
    let n = agents(result);
    let dof = result.dof.clamp(1, 3);
    let idx = sample_indices(result.records.len());
    let recs = &result.records;
    let (w, ph) = (800.0, 260.0);
    let h = 50.0 + ph * dof as f64;
    let t1 = recs.last().map_or(1.0, |r| r.t.max(1e-9));
    let t0 = recs.first().map_or(0.0, |r| r.t.min(t1));
    let mut s = String::new();
    svg_open(&mut s, w, h, &format!("{title}: positions"));
    for a in 0..dof {
        let axis = ["x", "y", "z"][a];
        let (y0, y1) = padded_range(
            recs.iter()
                .flat_map(|r| r.p.iter().map(|p| p[a]).chain([r.steering_point[a]])),
        );
        let f = Frame {
            left: 80.0,
            top: 40.0 + ph * a as f64,
            width: w - 110.0,
            height: ph - 60.0,
            x0: t0,
            x1: t1,
            y0,
            y1,
        };
        let clip = format!("pos{axis}");
        start_panel(&mut s, &f, &clip);
        for i in 0..n {
            let pts: Vec<_> = idx.iter().map(|&k| (recs[k].t, recs[k].p[i][a])).collect();
            line_series(
                &mut s,
                "agent",
                &format!("agent {} {axis}", i + 1),
                color(i),
                false,
                &f.path(&pts),
            );
        }
        let pts: Vec<_> = idx
            .iter()
            .map(|&k| (recs[k].t, recs[k].steering_point[a]))
            .collect();
        line_series(
            &mut s,
            "steering",
            &format!("steering point {axis}"),
            "#000000",
            true,
            &f.path(&pts),
        );
        finish_panel(&mut s, &f, "t (s)", &format!("p_{axis} (m)"));
        if a == 0 {
            let mut items: Vec<LegendItem> = (0..n)
                .map(|i| item(format!("agent {}", i + 1), color(i), false))
                .collect();
            items.push(item("steering point".into(), "#000000", true));
            legend_box(&mut s, &f, &items);
        }
    }
    svg_close(&mut s);
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::pilot::SteeringCommand;
    use formation_core::sim::{SimSummary, StepRecord};
    use nalgebra::Vector3;

    fn result(steps: usize) -> SimResult {
        let records: Vec<StepRecord> = (0..=steps)
            .map(|k| {
                let t = k as f64 * 0.01;
                let p: Vec<_> = (0..3)
                    .map(|i| Vector3::new(i as f64 + t.cos(), t.sin() - i as f64, 0.0))
                    .collect();
                StepRecord {
                    t,
                    v: vec![Vector3::zeros(); 3],
                    u: vec![Vector3::zeros(); 3],
                    steering_point: (p[0] + p[1] + p[2]) / 3.0,
                    steering_velocity: Vector3::zeros(),
                    steering: SteeringCommand::default(),
                    formation_errors: vec![
                        Vector3::new((-t).exp(), 0.0, 0.0),
                        Vector3::new(0.0, 2.0 * (-t).exp(), 0.0),
                    ],
                    p,
                }
            })
            .collect();
        let last = records.last().unwrap().clone();
        SimResult {
            dof: 2,
            dt: 0.01,
            edges: vec![(0, 1), (1, 2)],
            summary: SimSummary {
                steps,
                final_time: last.t,
                initial_steering_point: records[0].steering_point,
                final_steering_point: last.steering_point,
                max_final_formation_error: 0.0,
                peak_formation_error: 0.0,
            },
            records,
        }
    }

    fn count(svg: &str, needle: &str) -> usize {
        svg.matches(needle).count()
    }

    /// Well-formed XML (formation_plot's checker).
    fn balanced(svg: &str) {
        formation_plot::well_formed(svg).unwrap();
    }

    #[test]
    fn one_path_per_agent_and_edge() {
        let r = result(5000);
        let figs = figures(&r, "test");
        assert_eq!(figs.len(), 3);
        let traj = &figs[0].1;
        balanced(traj);
        assert_eq!(count(traj, r#"<path class="agent""#), 3);
        assert_eq!(count(traj, r#"<path class="steering""#), 1);
        assert_eq!(count(traj, r#"class="start""#), 3);
        assert_eq!(count(traj, r#"class="end""#), 3);
        let err = &figs[1].1;
        balanced(err);
        assert_eq!(count(err, r#"<path class="edge""#), 2);
        assert!(err.contains("|e_12|") && err.contains("|e_23|"));
        let pos = &figs[2].1;
        balanced(pos);
        assert_eq!(count(pos, r#"<path class="agent""#), 3 * 2);
        // decimated: at most MAX_POINTS + 1 vertices per path
        for path in traj.split("<path ").skip(1) {
            let d = path
                .split(" d=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap();
            let vertices = d.matches(['M', 'L']).count();
            assert!(vertices > 100 && vertices <= MAX_POINTS + 1, "{vertices}");
        }
    }

    #[test]
    fn non_finite_values_break_the_line_and_empty_runs_draw() {
        let mut r = result(10);
        r.records[4].p[0].x = f64::NAN;
        let t = trajectories(&r, "nan");
        balanced(&t);
        assert!(!t.contains("NaN") && !t.contains("inf"));
        let empty = SimResult {
            records: Vec::new(),
            ..result(1)
        };
        for (_, svg) in figures(&empty, "empty") {
            balanced(&svg);
        }
    }

    #[test]
    fn sampling_keeps_the_last_sample() {
        assert_eq!(sample_indices(0), Vec::<usize>::new());
        assert_eq!(sample_indices(3), vec![0, 1, 2]);
        let v = sample_indices(6001);
        assert_eq!(*v.last().unwrap(), 6000);
        assert!(v.len() <= MAX_POINTS + 1);
    }
}
