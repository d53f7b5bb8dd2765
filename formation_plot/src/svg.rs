//! SVG primitives and the line and scatter building blocks (layout policy in the crate docs).
//!
//! Every function appends one or more lines of SVG to a `String`; nothing here can fail.

use crate::frame::Frame;
use crate::numbers::{coord as c, xml_escape};
use crate::ticks::{tick_label, Ticks};

/// Opens an SVG document of `width x height` px: the `<svg>` element, `<title>`, a white
/// background and the title text (16 px bold, centred). Close it with [`svg_close`].
pub fn svg_open(s: &mut String, width: f64, height: f64, title: &str) {
    wl!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {w} {h}" width="{w}" height="{h}" font-family="sans-serif" font-size="12">"#,
        w = c(width),
        h = c(height)
    );
    wl!(s, "<title>{}</title>", xml_escape(title));
    wl!(
        s,
        r##"<rect x="0" y="0" width="{}" height="{}" fill="#ffffff"/>"##,
        c(width),
        c(height)
    );
    text(
        s,
        width / 2.0,
        26.0,
        r#"text-anchor="middle" font-size="16" font-weight="bold""#,
        title,
    );
}

/// Closes the document opened by [`svg_open`].
pub fn svg_close(s: &mut String) {
    wl!(s, "</svg>");
}

/// A `<line>` from `(x1, y1)` to `(x2, y2)` (px) with extra attributes `attrs` (raw SVG).
pub fn line(s: &mut String, x1: f64, y1: f64, x2: f64, y2: f64, attrs: &str) {
    wl!(
        s,
        r#"<line x1="{}" y1="{}" x2="{}" y2="{}" {attrs}/>"#,
        c(x1),
        c(y1),
        c(x2),
        c(y2)
    );
}

/// A `<text>` at `(x, y)` (px) with attributes `attrs` (raw SVG); `body` is escaped.
pub fn text(s: &mut String, x: f64, y: f64, attrs: &str, body: &str) {
    wl!(
        s,
        r#"<text x="{}" y="{}" {attrs}>{}</text>"#,
        c(x),
        c(y),
        xml_escape(body)
    );
}

/// A `<clipPath id="{id}">` of the plot area of `f`; use it as `clip-path="url(#{id})"`.
pub fn clip_rect(s: &mut String, id: &str, f: &Frame) {
    wl!(
        s,
        r#"<defs><clipPath id="{id}"><rect x="{}" y="{}" width="{}" height="{}"/></clipPath></defs>"#,
        c(f.left),
        c(f.top),
        c(f.width),
        c(f.height)
    );
}

/// Light grid lines (`#e8e8e8`) at the ticks; draw it before the data.
pub fn draw_grid(s: &mut String, f: &Frame, xt: &Ticks, yt: &Ticks) {
    wl!(s, r##"<g stroke="#e8e8e8" stroke-width="1">"##);
    for &x in &xt.values {
        line(s, f.px(x), f.top, f.px(x), f.bottom(), "");
    }
    for &y in &yt.values {
        line(s, f.left, f.py(y), f.right(), f.py(y), "");
    }
    wl!(s, "</g>");
}

/// The frame of the plot area, tick marks (5 px outside), tick labels ([`tick_label`], 11 px)
/// and the axis labels (none when empty; the y label rotated); draw it after the data.
pub fn draw_axes(s: &mut String, f: &Frame, xt: &Ticks, yt: &Ticks, xlabel: &str, ylabel: &str) {
    wl!(
        s,
        r##"<rect x="{}" y="{}" width="{}" height="{}" fill="none" stroke="#000000" stroke-width="1"/>"##,
        c(f.left),
        c(f.top),
        c(f.width),
        c(f.height)
    );
    wl!(s, r##"<g stroke="#000000" stroke-width="1">"##);
    for &x in &xt.values {
        line(s, f.px(x), f.bottom(), f.px(x), f.bottom() + 5.0, "");
    }
    for &y in &yt.values {
        line(s, f.left - 5.0, f.py(y), f.left, f.py(y), "");
    }
    wl!(s, "</g>");
    wl!(s, r#"<g font-size="11">"#);
    for &x in &xt.values {
        text(
            s,
            f.px(x),
            f.bottom() + 17.0,
            r#"text-anchor="middle""#,
            &tick_label(x, xt.step),
        );
    }
    for &y in &yt.values {
        text(
            s,
            f.left - 8.0,
            f.py(y) + 4.0,
            r#"text-anchor="end""#,
            &tick_label(y, yt.step),
        );
    }
    wl!(s, "</g>");
    if !xlabel.is_empty() {
        text(
            s,
            f.left + f.width / 2.0,
            f.bottom() + 34.0,
            r#"text-anchor="middle""#,
            xlabel,
        );
    }
    if !ylabel.is_empty() {
        let (x, y) = (f.left - 44.0, f.top + f.height / 2.0);
        wl!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle" transform="rotate(-90 {} {})">{}</text>"#,
            c(x),
            c(y),
            c(x),
            c(y),
            xml_escape(ylabel)
        );
    }
}

/// SVG path data through the points mapped to pixels by `map`, one subpath per run of finite
/// points; points whose pixel coordinates round to the previous point's are skipped. Empty
/// when nothing is drawable (a single point gives a lone `M`).
pub fn path_data(pts: &[(f64, f64)], map: impl Fn(f64, f64) -> (f64, f64)) -> String {
    let mut d = String::new();
    let mut prev: Option<(String, String)> = None;
    for &(x, y) in pts {
        if !(x.is_finite() && y.is_finite()) {
            prev = None;
            continue;
        }
        let (px, py) = map(x, y);
        if !(px.is_finite() && py.is_finite()) {
            prev = None;
            continue;
        }
        let p = (c(px), c(py));
        match &prev {
            Some(q) if *q == p => continue,
            Some(_) => w!(d, "L{} {}", p.0, p.1),
            None => w!(d, "M{} {}", p.0, p.1),
        }
        prev = Some(p);
    }
    d
}

/// A line of the plot: `<path d="{d}" fill="none" {attrs}/>`; nothing when `d` is empty.
pub fn polyline(s: &mut String, d: &str, attrs: &str) {
    if !d.is_empty() {
        wl!(s, r#"<path d="{d}" fill="none" {attrs}/>"#);
    }
}

/// A labelled data series: `<path class="{class}" data-series="{label}" d="{d}" fill="none"
/// {attrs}/>`, written even when `d` is empty, so tests and scripts can count the series of a
/// figure by class (`label` is escaped).
pub fn series(s: &mut String, class: &str, label: &str, d: &str, attrs: &str) {
    wl!(
        s,
        r#"<path class="{class}" data-series="{}" d="{d}" fill="none" {attrs}/>"#,
        xml_escape(label)
    );
}

/// Scatter markers: a `<circle>` of radius `r` (px) filled with `fill` at every finite data
/// point of `pts` in frame `f` (points outside the frame are left to the clip path).
pub fn dots(s: &mut String, f: &Frame, pts: &[(f64, f64)], r: f64, fill: &str) {
    for &(x, y) in pts {
        let (px, py) = (f.px(x), f.py(y));
        if px.is_finite() && py.is_finite() {
            wl!(
                s,
                r#"<circle cx="{}" cy="{}" r="{}" fill="{fill}"/>"#,
                c(px),
                c(py),
                crate::numbers::short(r)
            );
        }
    }
}

/// One entry of a [`legend_box`].
#[derive(Debug, Clone, PartialEq)]
pub struct LegendItem {
    /// Text (escaped when written).
    pub label: String,
    /// Stroke colour of the swatch.
    pub colour: String,
    /// Dashed swatch.
    pub dashed: bool,
}

/// A legend box (`<g class="legend">`, 122 px wide, white at 85 % opacity) at the top right of
/// `f`, one 2 px line swatch and label per item.
pub fn legend_box(s: &mut String, f: &Frame, items: &[LegendItem]) {
    let h = 16.0 * items.len() as f64 + 8.0;
    let (x, y) = (f.right() - 130.0, f.top + 8.0);
    wl!(
        s,
        r##"<g class="legend"><rect x="{}" y="{}" width="122" height="{}" fill="#ffffff" fill-opacity="0.85" stroke="#999999"/>"##,
        c(x),
        c(y),
        c(h)
    );
    for (k, it) in items.iter().enumerate() {
        let yy = y + 14.0 + 16.0 * k as f64;
        let dash = if it.dashed {
            r#" stroke-dasharray="6 4""#
        } else {
            ""
        };
        line(
            s,
            x + 8.0,
            yy - 4.0,
            x + 30.0,
            yy - 4.0,
            &format!(
                r#"stroke="{}" stroke-width="2"{dash}"#,
                xml_escape(&it.colour)
            ),
        );
        text(s, x + 36.0, yy, "", &it.label);
    }
    wl!(s, "</g>");
}

/// Indices of the samples of a series of `len` drawn with at most about `max_points` points:
/// every `ceil(len / max_points)`-th, and always the last (so at most `max_points + 1`).
pub fn sample_indices(len: usize, max_points: usize) -> Vec<usize> {
    if len == 0 {
        return Vec::new();
    }
    let stride = len.div_ceil(max_points.max(1)).max(1);
    let mut v: Vec<usize> = (0..len).step_by(stride).collect();
    if v.last() != Some(&(len - 1)) {
        v.push(len - 1);
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::well_formed;
    use crate::ticks::nice_ticks;

    fn frame() -> Frame {
        Frame {
            left: 60.0,
            top: 40.0,
            width: 300.0,
            height: 200.0,
            x0: 0.0,
            x1: 10.0,
            y0: -1.0,
            y1: 1.0,
        }
    }

    #[test]
    fn path_data_breaks_at_gaps_and_skips_repeats() {
        let id = |x: f64, y: f64| (x, y);
        let pts = [
            (0.0, 0.0),
            (1.0, 1.0),
            (1.001, 1.001),
            (f64::NAN, 0.0),
            (2.0, 2.0),
            (3.0, 3.5),
        ];
        assert_eq!(
            path_data(&pts, id),
            "M0.00 0.00L1.00 1.00M2.00 2.00L3.00 3.50"
        );
        assert_eq!(path_data(&[], id), "");
        assert_eq!(path_data(&[(f64::INFINITY, 1.0)], id), "");
        // a degenerate frame maps to non-finite pixels: nothing is drawn
        let mut f = frame();
        f.x1 = f.x0;
        assert_eq!(f.path(&[(0.0, 0.0), (1.0, 0.5)]), "");
    }

    #[test]
    fn a_whole_figure_is_well_formed() {
        let f = frame();
        let (xt, yt) = (
            nice_ticks(f.x0, f.x1, 8, false),
            nice_ticks(f.y0, f.y1, 6, false),
        );
        let mut s = String::new();
        svg_open(&mut s, 400.0, 300.0, "a <title> & \"quotes\"");
        clip_rect(&mut s, "area", &f);
        draw_grid(&mut s, &f, &xt, &yt);
        wl!(s, r#"<g clip-path="url(#area)">"#);
        let pts: Vec<(f64, f64)> = (0..50)
            .map(|k| (k as f64 * 0.2, (k as f64).sin()))
            .collect();
        polyline(&mut s, &f.path(&pts), r##"stroke="#1f3f8f""##);
        polyline(&mut s, "", r##"stroke="#1f3f8f""##);
        series(
            &mut s,
            "agent",
            "agent <1>",
            &f.path(&pts),
            r##"stroke="#000000""##,
        );
        dots(&mut s, &f, &[(1.0, 0.5), (f64::NAN, 0.0)], 2.5, "#b22222");
        wl!(s, "</g>");
        draw_axes(&mut s, &f, &xt, &yt, "t (s)", "e < 1 (m)");
        legend_box(
            &mut s,
            &f,
            &[LegendItem {
                label: "a & b".into(),
                colour: "#000000".into(),
                dashed: true,
            }],
        );
        svg_close(&mut s);
        let elements = well_formed(&s).unwrap();
        assert!(elements > 40, "{elements}");
        assert!(s.contains("a &lt;title&gt; &amp; &quot;quotes&quot;"));
        assert_eq!(s.matches("<path d=\"M").count(), 1);
        assert_eq!(
            s.matches(r#"<path class="agent" data-series="agent &lt;1&gt;""#)
                .count(),
            1
        );
        assert_eq!(s.matches("<circle").count(), 1);
        assert!(s.contains(r#"r="2.5""#));
        assert_eq!(s.matches(">t (s)</text>").count(), 1);
        assert_eq!(s.matches("stroke-dasharray=\"6 4\"").count(), 1);
        // tick marks: one per tick on each axis
        let marks = s
            .split(r##"<g stroke="#000000" stroke-width="1">"##)
            .nth(1)
            .unwrap();
        let marks = marks.split("</g>").next().unwrap();
        assert_eq!(
            marks.matches("<line").count(),
            xt.values.len() + yt.values.len()
        );
        assert!(!s.contains("NaN") && !s.contains("inf"));
    }

    #[test]
    fn sampling_keeps_the_last_sample() {
        assert_eq!(sample_indices(0, 10), Vec::<usize>::new());
        assert_eq!(sample_indices(3, 10), vec![0, 1, 2]);
        let v = sample_indices(6001, 1500);
        assert_eq!(*v.last().unwrap(), 6000);
        assert!(v.len() <= 1501);
        assert_eq!(sample_indices(5, 0), vec![0, 4]);
    }
}
