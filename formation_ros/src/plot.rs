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

use std::fmt::Write;

use formation_core::sim::SimResult;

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

/// The three figures (module documentation) as `(file name, SVG text)`.
pub fn figures(result: &SimResult, title: &str) -> Vec<(&'static str, String)> {
    vec![
        (FILES[0], trajectories(result, title)),
        (FILES[1], formation_errors(result, title)),
        (FILES[2], positions(result, title)),
    ]
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn c(v: f64) -> String {
    let r = (v * 10.0).round() / 10.0;
    if r == 0.0 {
        "0".into()
    } else {
        format!("{r}")
    }
}

/// Indices of the samples drawn: every `stride`-th and the last.
fn sample_indices(len: usize) -> Vec<usize> {
    if len == 0 {
        return Vec::new();
    }
    let stride = len.div_ceil(MAX_POINTS).max(1);
    let mut v: Vec<usize> = (0..len).step_by(stride).collect();
    if *v.last().expect("non-empty") != len - 1 {
        v.push(len - 1);
    }
    v
}

fn range(vals: impl IntoIterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = vals
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        (0.0, 1.0)
    } else if hi - lo <= 1e-12 * (1.0 + lo.abs()) {
        let d = (0.1 * lo.abs()).max(0.05);
        (lo - d, hi + d)
    } else {
        let pad = 0.05 * (hi - lo);
        (lo - pad, hi + pad)
    }
}

fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let base = 10f64.powf(raw.log10().floor());
    let m = raw / base;
    base * if m < 1.5 {
        1.0
    } else if m < 3.0 {
        2.0
    } else if m < 7.0 {
        5.0
    } else {
        10.0
    }
}

fn ticks(lo: f64, hi: f64, target: f64) -> (f64, Vec<f64>) {
    let step = nice_step((hi - lo) / target);
    let mut v = Vec::new();
    let mut k = (lo / step).ceil();
    while k * step <= hi + 1e-9 * step && v.len() < 100 {
        v.push(if k == 0.0 { 0.0 } else { k * step });
        k += 1.0;
    }
    (step, v)
}

fn label(v: f64, step: f64) -> String {
    let d = (-(step.log10() + 1e-9).floor()).clamp(0.0, 6.0) as usize;
    format!("{v:.d$}")
}

/// A plot area and its data ranges.
#[derive(Debug, Clone, Copy)]
struct Frame {
    left: f64,
    top: f64,
    width: f64,
    height: f64,
    x: (f64, f64),
    y: (f64, f64),
}

impl Frame {
    fn px(&self, x: f64) -> f64 {
        self.left + (x - self.x.0) / (self.x.1 - self.x.0) * self.width
    }
    fn py(&self, y: f64) -> f64 {
        self.top + (self.y.1 - y) / (self.y.1 - self.y.0) * self.height
    }

    /// The same area with the ranges widened so both axes have the same scale.
    fn equal(mut self) -> Self {
        let k = (self.width / (self.x.1 - self.x.0)).min(self.height / (self.y.1 - self.y.0));
        let (cx, cy) = (0.5 * (self.x.0 + self.x.1), 0.5 * (self.y.0 + self.y.1));
        let (hx, hy) = (0.5 * self.width / k, 0.5 * self.height / k);
        self.x = (cx - hx, cx + hx);
        self.y = (cy - hy, cy + hy);
        self
    }

    fn path(&self, pts: impl IntoIterator<Item = (f64, f64)>) -> String {
        let mut d = String::new();
        let mut pen = false;
        for (x, y) in pts {
            if !(x.is_finite() && y.is_finite()) {
                pen = false;
                continue;
            }
            let _ = write!(
                d,
                "{}{} {}",
                if pen { "L" } else { "M" },
                c(self.px(x)),
                c(self.py(y))
            );
            pen = true;
        }
        d
    }

    fn axes(&self, s: &mut String, xlabel: &str, ylabel: &str, clip: &str) {
        let (xs, xt) = ticks(self.x.0, self.x.1, 8.0);
        let (ys, yt) = ticks(self.y.0, self.y.1, 6.0);
        let _ = writeln!(s, r##"<g stroke="#e6e6e6" stroke-width="1">"##);
        for &x in &xt {
            let _ = writeln!(
                s,
                r#"<line x1="{0}" y1="{1}" x2="{0}" y2="{2}"/>"#,
                c(self.px(x)),
                c(self.top),
                c(self.top + self.height)
            );
        }
        for &y in &yt {
            let _ = writeln!(
                s,
                r#"<line x1="{1}" y1="{0}" x2="{2}" y2="{0}"/>"#,
                c(self.py(y)),
                c(self.left),
                c(self.left + self.width)
            );
        }
        let _ = writeln!(s, "</g>");
        let _ = writeln!(
            s,
            r##"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#000000"/>"##,
            c(self.left),
            c(self.top),
            c(self.width),
            c(self.height)
        );
        let _ = writeln!(s, r#"<g font-size="11">"#);
        for &x in &xt {
            let _ = writeln!(
                s,
                r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
                c(self.px(x)),
                c(self.top + self.height + 16.0),
                label(x, xs)
            );
        }
        for &y in &yt {
            let _ = writeln!(
                s,
                r#"<text x="{}" y="{}" text-anchor="end">{}</text>"#,
                c(self.left - 6.0),
                c(self.py(y) + 4.0),
                label(y, ys)
            );
        }
        let _ = writeln!(s, "</g>");
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
            c(self.left + self.width / 2.0),
            c(self.top + self.height + 34.0),
            xml_escape(xlabel)
        );
        let (x, y) = (self.left - 46.0, self.top + self.height / 2.0);
        let _ = writeln!(
            s,
            r#"<text x="{0}" y="{1}" text-anchor="middle" transform="rotate(-90 {0} {1})">{2}</text>"#,
            c(x),
            c(y),
            xml_escape(ylabel)
        );
        let _ = writeln!(
            s,
            r#"<defs><clipPath id="{clip}"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath></defs>"#,
            c(self.left),
            c(self.top),
            c(self.width),
            c(self.height)
        );
    }
}

fn open(s: &mut String, w: f64, h: f64, title: &str) {
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {w} {h}" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(s, "<title>{}</title>", xml_escape(title));
    let _ = writeln!(
        s,
        r##"<rect x="0" y="0" width="{w}" height="{h}" fill="#ffffff"/>"##
    );
    let _ = writeln!(
        s,
        r#"<text x="{}" y="24" text-anchor="middle" font-size="15" font-weight="bold">{}</text>"#,
        c(w / 2.0),
        xml_escape(title)
    );
}

/// A legend box at the top right of `f`: `(label, colour, dashed)`.
fn legend(s: &mut String, f: &Frame, items: &[(String, &str, bool)]) {
    let h = 16.0 * items.len() as f64 + 8.0;
    let (x, y) = (f.left + f.width - 130.0, f.top + 8.0);
    let _ = writeln!(
        s,
        r##"<g class="legend"><rect x="{}" y="{}" width="122" height="{}" fill="#ffffff" fill-opacity="0.85" stroke="#999999"/>"##,
        c(x),
        c(y),
        c(h)
    );
    for (k, (text, col, dashed)) in items.iter().enumerate() {
        let yy = y + 14.0 + 16.0 * k as f64;
        let _ = writeln!(
            s,
            r#"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="{col}" stroke-width="2"{}/>"#,
            c(x + 8.0),
            c(yy - 4.0),
            c(x + 30.0),
            c(yy - 4.0),
            if *dashed {
                r#" stroke-dasharray="6 4""#
            } else {
                ""
            }
        );
        let _ = writeln!(
            s,
            r#"<text x="{}" y="{}">{}</text>"#,
            c(x + 36.0),
            c(yy),
            xml_escape(text)
        );
    }
    let _ = writeln!(s, "</g>");
}

fn series(s: &mut String, class: &str, name: &str, col: &str, dashed: bool, d: &str) {
    let _ = writeln!(
        s,
        r#"<path class="{class}" data-series="{}" d="{d}" fill="none" stroke="{col}" stroke-width="{}"{}/>"#,
        xml_escape(name),
        if dashed { "1.5" } else { "1.8" },
        if dashed {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        }
    );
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
    let f = Frame {
        left: 70.0,
        top: 40.0,
        width: w - 100.0,
        height: h - 100.0,
        x: range(xs),
        y: range(ys),
    }
    .equal();
    let mut s = String::new();
    open(&mut s, w, h, &format!("{title}: agent trajectories"));
    f.axes(&mut s, "x (m)", "y (m)", "plane");
    let _ = writeln!(s, r#"<g clip-path="url(#plane)">"#);
    for i in 0..n {
        let d = f.path(idx.iter().map(|&k| (recs[k].p[i].x, recs[k].p[i].y)));
        series(
            &mut s,
            "agent",
            &format!("agent {}", i + 1),
            color(i),
            false,
            &d,
        );
    }
    let d = f.path(
        idx.iter()
            .map(|&k| (recs[k].steering_point.x, recs[k].steering_point.y)),
    );
    series(&mut s, "steering", "steering point", "#000000", true, &d);
    if let (Some(first), Some(last)) = (recs.first(), recs.last()) {
        for i in 0..n {
            let (x0, y0) = (f.px(first.p[i].x), f.py(first.p[i].y));
            let (x1, y1) = (f.px(last.p[i].x), f.py(last.p[i].y));
            if x0.is_finite() && y0.is_finite() {
                let _ = writeln!(
                    s,
                    r##"<circle class="start" cx="{}" cy="{}" r="5" fill="#ffffff" stroke="{}" stroke-width="2"/>"##,
                    c(x0),
                    c(y0),
                    color(i)
                );
            }
            if x1.is_finite() && y1.is_finite() {
                let _ = writeln!(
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
                let _ = writeln!(
                    s,
                    r##"<circle class="steering-{class}" cx="{}" cy="{}" r="3.5" fill="#000000"/>"##,
                    c(x),
                    c(y)
                );
            }
        }
    }
    let _ = writeln!(s, "</g>");
    let mut items: Vec<(String, &str, bool)> = (0..n)
        .map(|i| (format!("agent {}", i + 1), color(i), false))
        .collect();
    items.push(("steering point".into(), "#000000", true));
    legend(&mut s, &f, &items);
    let _ = writeln!(
        s,
        r##"<text x="{}" y="{}" font-size="11" fill="#555555">circle: start, square: end</text>"##,
        c(f.left),
        c(h - 12.0)
    );
    let _ = writeln!(s, "</svg>");
    s
}

/// `formation_errors.svg`: `|e_ij|` versus time (module documentation).
pub fn formation_errors(result: &SimResult, title: &str) -> String {
    let idx = sample_indices(result.records.len());
    let recs = &result.records;
    let (w, h) = (800.0, 480.0);
    let t = range(recs.iter().map(|r| r.t));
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
        x: (
            t.0.max(0.0).min(t.1),
            recs.last().map_or(1.0, |r| r.t.max(1e-9)),
        ),
        y: (0.0, if ymax > 0.0 { 1.05 * ymax } else { 1.0 }),
    };
    let mut s = String::new();
    open(&mut s, w, h, &format!("{title}: formation errors"));
    f.axes(&mut s, "t (s)", "|e_ij| (m)", "errors");
    let _ = writeln!(s, r#"<g clip-path="url(#errors)">"#);
    let mut items = Vec::new();
    for (e, &(i, j)) in result.edges.iter().enumerate() {
        let name = format!("|e_{}{}|", i + 1, j + 1);
        let d = f.path(idx.iter().map(|&k| {
            (
                recs[k].t,
                recs[k]
                    .formation_errors
                    .get(e)
                    .map_or(f64::NAN, |v| v.norm()),
            )
        }));
        series(&mut s, "edge", &name, color(e), false, &d);
        items.push((name, color(e), false));
    }
    let _ = writeln!(s, "</g>");
    legend(&mut s, &f, &items);
    let _ = writeln!(s, "</svg>");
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
    open(&mut s, w, h, &format!("{title}: positions"));
    for a in 0..dof {
        let axis = ["x", "y", "z"][a];
        let f = Frame {
            left: 80.0,
            top: 40.0 + ph * a as f64,
            width: w - 110.0,
            height: ph - 60.0,
            x: (t0, t1),
            y: range(
                recs.iter()
                    .flat_map(|r| r.p.iter().map(|p| p[a]).chain([r.steering_point[a]])),
            ),
        };
        let clip = format!("pos{axis}");
        f.axes(&mut s, "t (s)", &format!("p_{axis} (m)"), &clip);
        let _ = writeln!(s, r#"<g clip-path="url(#{clip})">"#);
        for i in 0..n {
            let d = f.path(idx.iter().map(|&k| (recs[k].t, recs[k].p[i][a])));
            series(
                &mut s,
                "agent",
                &format!("agent {} {axis}", i + 1),
                color(i),
                false,
                &d,
            );
        }
        let d = f.path(idx.iter().map(|&k| (recs[k].t, recs[k].steering_point[a])));
        series(
            &mut s,
            "steering",
            &format!("steering point {axis}"),
            "#000000",
            true,
            &d,
        );
        let _ = writeln!(s, "</g>");
        if a == 0 {
            let mut items: Vec<(String, &str, bool)> = (0..n)
                .map(|i| (format!("agent {}", i + 1), color(i), false))
                .collect();
            items.push(("steering point".into(), "#000000", true));
            legend(&mut s, &f, &items);
        }
    }
    let _ = writeln!(s, "</svg>");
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

    /// Every opened element is closed (a small well-formedness check).
    fn balanced(svg: &str) {
        let mut stack: Vec<&str> = Vec::new();
        let mut rest = svg;
        while let Some(i) = rest.find('<') {
            let tail = &rest[i + 1..];
            let end = tail.find('>').expect("unterminated tag");
            let tag = &tail[..end];
            if let Some(name) = tag.strip_prefix('/') {
                assert_eq!(stack.pop(), Some(name.trim()), "mismatched </{name}>");
            } else if !tag.ends_with('/') {
                stack.push(tag.split_whitespace().next().unwrap());
            }
            rest = &tail[end + 1..];
        }
        assert!(stack.is_empty(), "unclosed {stack:?}");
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
