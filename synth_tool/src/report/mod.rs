//! Synthesis report: `report.md` and two hand-written SVG figures, the paper's Figs. 4 and 5.
//!
//! Split by concern:
//!
//! * pole tracking (which pole of one iteration continues which of the previous one) in
//!   [`poles`];
//! * `poles.svg` (Fig. 4) and `convergence.svg` (Fig. 5), from plain figure data, in
//!   [`figures`];
//! * `report.md` in [`markdown`].
//!
//! Number formatting, axis ticks, frames and SVG primitives are [`formation_plot`]'s, shared
//! with `formation_ros::plot` (one padding and tick policy, stated there). The output is
//! deterministic: every number is written with a fixed precision and nothing depends on hash
//! order or the clock. Non-finite values are skipped, never plotted.

use std::path::Path;

use formation_core::{Formation, PoleAnalysis};

use crate::error::{Result, SynthError};
use crate::synth::SynthOutput;

/// `write!` into a `String`, which cannot fail.
macro_rules! w {
    ($dst:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = write!($dst, $($arg)*);
    }};
}

/// `writeln!` into a `String`, which cannot fail.
macro_rules! wl {
    ($dst:expr) => {{
        $dst.push('\n');
    }};
    ($dst:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($dst, $($arg)*);
    }};
}

mod figures;
mod markdown;
mod poles;

/// The figure primitives under the paths they had before [`formation_plot`] (`crate::report::num`
/// and so on), for code written against them; new code uses `formation_plot` directly.
#[allow(unused_imports)]
pub(crate) use formation_plot::{
    clip_rect, coord as c, draw_axes, draw_grid, finite_range, line, nice_ticks, num, num_d,
    padded_range, path_data, svg_open, text, xml_escape, Frame, Ticks,
};

/// Writes `report.md`, `poles.svg` and `convergence.svg` into `dir` (created if missing).
///
/// `initial` is the pole analysis of the initial controller. Only I/O can fail, reported as
/// [`SynthError::Io`] naming the file, with the I/O error as its source.
pub fn write_report(
    dir: &Path,
    formation: &Formation,
    out: &SynthOutput,
    initial: &PoleAnalysis,
) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| SynthError::io(dir, "cannot create the report directory", e))?;
    let poles = figures::render_poles_svg(&figures::pole_figure(formation, out, initial));
    write_file(&dir.join("poles.svg"), &poles)?;
    let conv = figures::render_convergence_svg(&figures::convergence_figure(formation, out));
    write_file(&dir.join("convergence.svg"), &conv)?;
    write_file(
        &dir.join("report.md"),
        &markdown::render_markdown(formation, out, initial),
    )?;
    Ok(())
}

fn write_file(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| SynthError::io(path, "cannot write", e))
}
