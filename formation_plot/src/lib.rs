//! # formation_plot
//!
//! The SVG figure code of the project, in one place: `synth_tool`'s synthesis report (the
//! paper's Figs. 4 and 5) and comparison figure (Figs. 7 and 9), and `formation_ros::plot`'s
//! run figures (Figs. 6-9). Pure string building with no dependency and no I/O: the same
//! data always gives the same bytes (every number has a fixed precision; nothing depends on
//! hash order or the clock).
//!
//! * [`numbers`] — number formatting ([`num`], [`short`], [`sci`], [`coord`]) and [`xml_escape`];
//! * [`ticks`] — data ranges ([`finite_range`], [`padded_range`]) and "nice" axis ticks
//!   ([`nice_ticks`], [`tick_label`]);
//! * [`frame`] — the data-to-pixel map of a plot area ([`Frame`], equal scales with
//!   [`Frame::fit_equal`]);
//! * [`svg`] — SVG primitives (document, line, text, clip path, grid and axes) and the line and
//!   scatter building blocks ([`path_data`], [`polyline`], [`series`], [`dots`], [`legend_box`],
//!   [`sample_indices`]);
//! * [`check`] — a small well-formedness checker of the SVG text, for tests.
//!
//! ## The policy every figure follows
//!
//! * **Coordinates** are pixels written with 2 decimals ([`coord`]); `-0.00` is written `0.00`.
//! * **Non-finite values** are never drawn: a line breaks at them ([`path_data`]), a marker is
//!   left out, a range ignores them.
//! * **Axis ranges** from data are the finite data padded by [`PADDING`] = 5 % of the span on
//!   each side (matplotlib's default margin); a single value `v` gets `v ± max(0.1 |v|, 0.05)`,
//!   no finite value `[0, 1]` ([`padded_range`]).
//! * **Ticks** are the multiples of a step 1, 2 or 5 times a power of ten (Heckbert's "nice
//!   numbers") inside the axis range, with a tolerance of `1e-9` step at both ends: for a
//!   target of `n` ticks, the step is the nice number nearest to `span / n`, which gives between
//!   `0.6 n` and `1.5 n` intervals. At most [`MAX_TICKS`] ticks, whatever the input. Tick
//!   labels have as many decimals as the step needs (0 to 6, [`tick_label`]).
//! * **Layout**: title 16 px bold centred at the top, axis frame 1 px black drawn over the
//!   data, tick marks 5 px outside it, tick labels 11 px, grid `#e8e8e8` under the data, the
//!   data clipped to the plot area.
//!
//! Before this crate the two copies had drifted (6 % padding and up to 1000 ticks in
//! `synth_tool`, 5 % and up to 100 ticks in `formation_ros`, 1 or 2 decimals); the policy
//! above is now the only one.

#![deny(missing_docs)]

/// `write!` into a `String`, which cannot fail.
macro_rules! w {
    ($dst:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = write!($dst, $($arg)*);
    }};
}

/// `writeln!` into a `String`, which cannot fail.
macro_rules! wl {
    ($dst:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($dst, $($arg)*);
    }};
}

pub mod check;
pub mod frame;
pub mod numbers;
pub mod svg;
pub mod ticks;

pub use check::well_formed;
pub use frame::Frame;
pub use numbers::{coord, num, num_d, sci, short, xml_escape};
pub use svg::{
    clip_rect, dots, draw_axes, draw_grid, legend_box, line, path_data, polyline, sample_indices,
    series, svg_close, svg_open, text, LegendItem,
};
pub use ticks::{
    finite_range, nice_step, nice_ticks, padded_range, tick_label, Ticks, MAX_TICKS, PADDING,
};
