//! Any start (issue 11, part 4): a synthesis whose initial controller misses the initial region.
//!
//! CCL needs, at its start, a controller whose formation poles lie strictly inside a region
//! `D(0, r) ∩ D(qc, rho)` (so that the Stein equations of both discs give the first
//! linearisation point `(P, Q = P^-1)` of (40)) and whose eig(F) apart from the integrator,
//! eig(F~), is stable (every accepted controller must keep it so: ARCHITECTURE.md). When the
//! initial controller misses the configured initial region, the run starts instead from the
//! smallest region of the configured shaping family that holds its poles:
//!
//! * `rho` and `sigma` (and the path legs of `sigma`): `qc` of the initial region kept, the
//!   smallest `rho = max |z - qc|` plus a margin `delta = 1e-4 max(|qc|, r) + 0.3 |dominant|`
//!   ([`START_LOOSEN`]: a start the poles almost touch stalls CCL); `sigma = qc + rho` may be
//!   positive (an unstable formation), so that CCL first has to stabilise;
//! * `r`: `qc`, `rho` kept and the smallest `r = max |z|` when the poles are inside
//!   `D(qc, rho)`; otherwise `rho` too, as for `rho`;
//! * `damping`: the disc of the initial decay `sigma` with the largest damping floor holding the
//!   poles ("the region at the controller's damping"; its floor lowered by the fraction
//!   [`START_LOOSEN`], a wider disc of the same decay, when that one still holds them), when
//!   every pole has `Re z < sigma`; otherwise `rho` at `qc`, as for `rho`.
//!
//! In every family `r` is enlarged to `max |z| (1 + 1e-3)` when a pole lies beyond it. A start
//! region that differs from the initial one only in the tightened quantity is a member of the
//! family: the configured legs run from it. Otherwise (`r` enlarged, or a region off the
//! family) a first leg moves `(r, qc, rho)` on the straight line to the configured initial
//! region ([`crate::ccl::FamilyKind::Approach`], stage `start`, its step the shaping step in
//! units of sigma), and the configured legs follow from there.
//!
//! Where that fails (eig(F~) unstable, which no region repairs since every accepted controller
//! must have it stable; or CCL from the start region does not reach a stable region, `sigma < 0`),
//! the run starts from the refinement's pole-based search for a stabilising controller
//! ([`crate::refine::stabilise`]) and then from the smallest region of that controller as above.
//! `strict` (`--strict-start`, `synthesis.strict_start`) keeps the error of
//! [`crate::ccl::State::new`] instead.

use std::time::Instant;

use formation_core::config::{SynthesisSpec, Tighten};
use formation_core::linalg::C64;
use formation_core::{Controller, FormationModel, PoleAnalysis, Region};
use serde::Serialize;

use crate::ccl::{self, CclResult, Family, FamilyKind, Leg, Progress, State};
use crate::error::{Result, SynthError};
use crate::lmi::{AffineBlock, ParamSpace, SdpBackend};
use crate::status::{Stage, StopReason};

/// How a run started when its initial controller missed the initial region.
#[derive(Debug, Clone, Serialize)]
pub struct StartInfo {
    /// `family` (the configured legs ran from the start region, a member of the family),
    /// `approach` (a first leg from the start region to the initial region), each prefixed by
    /// `pole_search+` when the pole-based search stabilised the controller first.
    pub how: String,
    /// The shaping family (`rho`, `r`, `sigma`, `damping`).
    pub family: String,
    /// Start region `[r, qc, rho]`.
    pub region: [f64; 3],
    /// Its `sigma = qc + rho` (positive: the formation was unstable and CCL stabilised it).
    pub sigma: f64,
    /// Dominant pole real part of the initial controller.
    pub initial_dominant: f64,
    /// Worst damping of the initial controller.
    pub initial_damping: f64,
    /// Largest real part of eig(F~) of the initial controller.
    pub initial_f_abscissa: f64,
    /// Objective evaluations of the pole search (0 when it did not run).
    pub search_evaluations: usize,
    /// Seconds of the pole search.
    pub search_seconds: f64,
    /// Why the pole search ran (empty when it did not).
    pub search_reason: String,
}

impl StartInfo {
    /// One line for stderr and the gains' notes.
    pub fn describe(&self) -> String {
        format!(
            "any start: the initial controller (dominant pole {:+.4}, damping {:.4}, max Re eig(F~) {:+.4}) misses the initial region; {}started from the smallest region of the `{}` family it satisfies{}: r = {:.4}, qc = {:.4}, rho = {:.4} (sigma = {:+.4}){}",
            self.initial_dominant,
            self.initial_damping,
            self.initial_f_abscissa,
            if self.search_evaluations > 0 {
                format!(
                    "{} so the pole-based search stabilised it first ({} evaluations, {:.2} s), then ",
                    self.search_reason, self.search_evaluations, self.search_seconds
                )
            } else {
                String::new()
            },
            self.family,
            if self.how.ends_with("approach") {
                " (off the family: a straight path leads to the initial region first)"
            } else {
                ""
            },
            self.region[0],
            self.region[1],
            self.region[2],
            self.sigma,
            if self.sigma >= 0.0 {
                "; CCL stabilises first"
            } else {
                ""
            }
        )
    }
}

fn tighten_name(t: Tighten) -> &'static str {
    match t {
        Tighten::Rho => "rho",
        Tighten::R => "r",
        Tighten::Sigma => "sigma",
        Tighten::Damping => "damping",
    }
}

/// Margin (relative to r) by which a start region must hold the poles (the acceptance margin
/// of CCL is 1e-6 r; the Stein equations need the poles strictly inside).
const START_MARGIN: f64 = 1e-5;

/// The start region's margin beyond the poles, as a fraction of the dominant pole's real part
/// (plus `1e-4 max(|qc|, r)`): the Stein matrices of a region that the poles almost touch are
/// nearly singular and stall the first CCL steps (the same effect as in CCL's extrapolation).
/// Measured on the directed ring of 4 (config/any_start/ring4.yaml): 40 SDPs to the target
/// with no such margin, 20 with 0.1, 8 with 0.3.
pub const START_LOOSEN: f64 = 0.3;

fn holds(region: &Region, poles: &[C64]) -> bool {
    poles
        .iter()
        .all(|z| region.margin(*z) > START_MARGIN * region.r())
}

/// The smallest region of the family `tighten` (fixed parameters those of `region0`) that holds
/// `poles` (see the module documentation), and whether it is a member of the family (the
/// configured legs can run from it) rather than a region off it. None for non-finite poles.
pub fn family_start_region(
    tighten: Tighten,
    region0: &Region,
    poles: &[C64],
) -> Option<(Region, bool)> {
    if poles
        .iter()
        .any(|z| !(z.re.is_finite() && z.im.is_finite()))
    {
        return None;
    }
    let (r0, qc0, rho0) = (region0.r(), region0.qc(), region0.rho());
    let maxmod = poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let dom = poles.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
    let r_s = if maxmod < r0 * (1.0 - 2.0 * START_MARGIN) {
        r0
    } else {
        maxmod * (1.0 + 1e-3)
    };
    let same_r = r_s == r0;
    let tiny = 1e-4 * qc0.abs().max(r_s);
    let delta = tiny + START_LOOSEN * dom.abs();
    let at_qc = || {
        let rho = poles
            .iter()
            .map(|z| (z - C64::new(qc0, 0.0)).norm())
            .fold(0.0, f64::max)
            + delta;
        Region::new(r_s, qc0, rho, "start", "region").ok()
    };
    let checked =
        |g: Option<Region>, member: bool| g.filter(|g| holds(g, poles)).map(|g| (g, member));
    match tighten {
        Tighten::Rho | Tighten::Sigma => checked(at_qc(), same_r),
        Tighten::R => {
            let inside_disc = poles
                .iter()
                .all(|z| (z - C64::new(qc0, 0.0)).norm() < rho0 - tiny);
            if inside_disc {
                let r = maxmod * (1.0 + 1e-3) + tiny;
                checked(Region::new(r, qc0, rho0, "start", "region").ok(), true)
            } else {
                checked(at_qc(), false)
            }
        }
        Tighten::Damping => {
            let sigma0 = region0.sigma();
            let disc = |t: f64| Region::from_decay_damping(r_s, sigma0, t, "start", "region").ok();
            let ok = |t: f64| disc(t).is_some_and(|g| holds(&g, poles));
            let t0 = region0.disc_damping();
            let mut lo = 1e-6;
            if dom < sigma0 && ok(lo) {
                let mut hi = t0;
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if ok(mid) {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                // a looser disc of the family (smaller floor, same decay) when it still holds
                // the poles: see START_LOOSEN
                let loose = (1.0 - START_LOOSEN) * lo;
                checked(disc(if ok(loose) { loose } else { lo }), same_r)
            } else {
                checked(at_qc(), false)
            }
        }
    }
}

/// The legs from a start region: the configured ones from it when it is a member of the
/// family, otherwise the straight approach to `region0` followed by the configured ones.
/// Returns the legs and whether the first is the approach.
fn start_legs(
    spec: &SynthesisSpec,
    start: Region,
    member: bool,
    region0: Region,
) -> Result<(Vec<Leg>, bool)> {
    if member {
        if let Ok(legs) = ccl::plan(&spec.shaping, start) {
            return Ok((legs, false));
        }
    }
    let span = (region0.sigma() - start.sigma()).abs().max(1e-9);
    let family = Family::new(
        FamilyKind::Approach {
            from: [start.r(), start.qc(), start.rho()],
            to: [region0.r(), region0.qc(), region0.rho()],
        },
        start,
        None,
    );
    let approach = Leg {
        family,
        target: Some(1.0),
        step: (spec.shaping.step / span).min(1.0),
        min_step: (spec.shaping.min_step / span).min(1.0),
    };
    let mut legs = vec![approach];
    legs.extend(ccl::plan(&spec.shaping, region0)?);
    Ok((legs, true))
}

/// Runs the legs of one attempt from `state`; returns the stop reason and whether every leg
/// reached its target.
fn run_legs(
    state: &mut State<'_>,
    spec: &SynthesisSpec,
    legs: &[Leg],
    first_is_approach: bool,
    backend: &mut dyn SdpBackend,
    progress: Progress<'_>,
) -> Result<(StopReason, bool)> {
    let mut stop_reason = StopReason::NoLegs;
    let mut target_reached = true;
    for (k, leg) in legs.iter().enumerate() {
        let stage = if k == 0 && first_is_approach {
            Stage::Start
        } else {
            Stage::Ccl
        };
        let (why, reached) = state.run_leg(leg, spec, stage, backend, progress)?;
        stop_reason = why;
        target_reached &= reached || leg.target.is_none();
        if !reached {
            break;
        }
    }
    if spec.shaping.target.is_none() {
        target_reached = false;
    }
    Ok((stop_reason, target_reached))
}

fn add_stats(a: &mut ccl::Stats, b: &ccl::Stats) {
    a.sdps += b.sdps;
    a.sdp_failures += b.sdp_failures;
    a.sdp_almost += b.sdp_almost;
    a.ip_iterations += b.ip_iterations;
    a.solver_seconds += b.solver_seconds;
    a.outer_iterations += b.outer_iterations;
    a.accepted += b.accepted;
    a.extrapolated += b.extrapolated;
    a.sdp_size = a.sdp_size.max(b.sdp_size);
}

/// Runs CCL and the shaping from `initial` in `region0` like [`ccl::run_ccl`], with any start:
/// an initial controller that misses `region0` starts from the smallest region of the
/// configured family that holds its poles (or from the pole-based search's stabilising
/// controller), see the module documentation. `strict` keeps the error instead. The start is
/// recorded in [`CclResult::start`] and in the first history entry (stage `start`, its note the
/// [`StartInfo::describe`] line), which is also passed to `progress` before the first leg.
#[allow(clippy::too_many_arguments)]
pub fn run_ccl_start(
    model: &FormationModel,
    space: &ParamSpace,
    blocks: &[AffineBlock],
    spec: &SynthesisSpec,
    initial: &Controller,
    region0: Region,
    strict: bool,
    backend: &mut dyn SdpBackend,
    progress: Progress<'_>,
) -> Result<CclResult> {
    let t0 = Instant::now();
    let theta = space.theta(initial);
    let poles = ccl::block_poles(blocks, &theta)?;
    if strict || poles.iter().all(|z| region0.contains(*z)) {
        return ccl::run_ccl(
            model, space, blocks, spec, initial, region0, backend, progress,
        );
    }
    let c0 = space.controller(&theta);
    let pa0 = PoleAnalysis::new(poles.clone(), &c0)?;
    let fab0 = formation_core::poles::non_integrator_abscissa(&c0)?;
    let tighten = spec.shaping.tighten;
    let mut info = StartInfo {
        how: String::new(),
        family: tighten_name(tighten).into(),
        region: [f64::NAN; 3],
        sigma: f64::NAN,
        initial_dominant: pa0.dominant_pole_real,
        initial_damping: pa0.worst_damping,
        initial_f_abscissa: fab0,
        search_evaluations: 0,
        search_seconds: 0.0,
        search_reason: String::new(),
    };
    let mut history: Vec<ccl::Iteration> = Vec::new();
    let mut stats = ccl::Stats::default();
    let mut controller = c0.clone();
    // first the initial controller itself (unless eig(F~) is unstable), then the pole search's
    let mut searched = false;
    loop {
        let cpoles = ccl::block_poles(blocks, &space.theta(&controller))?;
        let fab = formation_core::poles::non_integrator_abscissa(&controller)?;
        let start = if fab >= 0.0 {
            None
        } else if cpoles.iter().all(|z| region0.contains(*z)) {
            Some((region0, true))
        } else {
            family_start_region(tighten, &region0, &cpoles)
        };
        let state = start.and_then(|(g, member)| {
            State::new(space, blocks, &controller, g, t0)
                .ok()
                .map(|st| (st, g, member))
        });
        let reason = match state {
            Some((mut state, g, member)) => {
                let (legs, approach) = start_legs(spec, g, member, region0)?;
                info.how = format!(
                    "{}{}",
                    if searched { "pole_search+" } else { "" },
                    if approach { "approach" } else { "family" }
                );
                info.region = [g.r(), g.qc(), g.rho()];
                info.sigma = g.sigma();
                // the announcement: the first history entry, stage `start`
                state.history[0].stage = Stage::Start;
                state.history[0].solver_notes = vec![info.describe()];
                progress(&state.history[0]);
                let (why, reached) =
                    run_legs(&mut state, spec, &legs, approach, backend, progress)?;
                let offset = history.len();
                history.extend(state.history.drain(..).map(|mut it| {
                    it.iteration += offset;
                    it
                }));
                add_stats(&mut stats, &state.stats);
                if state.region().sigma() < 0.0 || searched {
                    stats.seconds = t0.elapsed().as_secs_f64();
                    return Ok(CclResult {
                        controller: state.controller(),
                        region: state.region(),
                        damping_floor: state.floor(),
                        history,
                        stats,
                        stop_reason: why,
                        target_reached: reached,
                        start: Some(info),
                    });
                }
                format!(
                    "CCL from the start region did not reach a stable region (it stopped at sigma = {:+.4}: {why}),",
                    state.region().sigma()
                )
            }
            None if fab >= 0.0 => format!(
                "eig(F~) is unstable (max real part {fab:+.4}) and no region repairs it (every accepted controller must have it stable),"
            ),
            None => "no start region has a Stein certificate,".to_string(),
        };
        if searched {
            return Err(SynthError::Spec(format!(
                "any start: {reason} even after the pole-based search for a stabilising controller ({} evaluations); {}",
                info.search_evaluations,
                ccl::smallest_region_message(&poles, &region0)
            )));
        }
        let st = crate::refine::stabilise(space, blocks, &c0, region0.r())?;
        info.search_evaluations = st.evaluations;
        info.search_seconds = st.seconds;
        info.search_reason = reason;
        searched = true;
        if !st.stable {
            return Err(SynthError::Spec(format!(
                "any start: {} and the pole-based search found no stabilising controller (largest normalised violation {:.3e} after {} evaluations); {}",
                info.search_reason.trim_end_matches(','),
                st.violation,
                st.evaluations,
                ccl::smallest_region_message(&poles, &region0)
            )));
        }
        controller = st.controller;
    }
}

/// Markdown section for the report (`report.rs` should call it after the region table when
/// `out.ccl.start` is Some): how the run started.
pub fn markdown_section(start: &StartInfo) -> String {
    let mut s = String::new();
    s.push_str("## Start\n\n");
    s.push_str(&format!("- {}\n", start.describe()));
    s.push_str(&format!("- start: {}\n\n", start.how));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn region0() -> Region {
        Region::new(28.0, -30.0, 29.95, "t", "region").unwrap()
    }

    /// An unstable pair +0.5 +/- 2i and a stable real pole -3.
    fn unstable() -> Vec<C64> {
        vec![C64::new(0.5, 2.0), C64::new(0.5, -2.0), C64::new(-3.0, 0.0)]
    }

    #[test]
    fn rho_and_sigma_start_at_the_initial_qc_with_the_smallest_rho() {
        let poles = unstable();
        let need = (C64::new(0.5, 2.0) - C64::new(-30.0, 0.0)).norm();
        for t in [Tighten::Rho, Tighten::Sigma] {
            let (g, member) = family_start_region(t, &region0(), &poles).unwrap();
            assert!(member, "r unchanged: a member of the family");
            assert_eq!((g.r(), g.qc()), (28.0, -30.0));
            // plus the margin 1e-4 * 30 + 0.3 * |dominant 0.5|
            assert!((g.rho() - (need + 0.003 + 0.15)).abs() < 1e-9, "{g:?}");
            assert!(g.sigma() > 0.0, "unstable poles: sigma > 0");
            assert!(poles.iter().all(|z| g.contains(*z)));
        }
        // a pole beyond r enlarges r: off the family
        let far = vec![C64::new(-1.0, 30.0), C64::new(-1.0, -30.0)];
        let (g, member) = family_start_region(Tighten::Rho, &region0(), &far).unwrap();
        assert!(!member && g.r() > 30.0 && far.iter().all(|z| g.contains(*z)));
    }

    #[test]
    fn r_keeps_the_disc_when_it_can_and_damping_keeps_the_decay() {
        // inside D(-30, 29.95) but beyond r = 28: only r grows, a member of the r family
        let poles = vec![C64::new(-20.0, 22.0), C64::new(-20.0, -22.0)];
        let (g, member) = family_start_region(Tighten::R, &region0(), &poles).unwrap();
        assert!(
            member && g.rho() == 29.95 && g.r() > 29.7 && g.r() < 29.8,
            "{g:?}"
        );
        // damping family: every pole left of sigma0 = -0.05, damping 0.2 below the disc's
        let reg = Region::from_decay_damping(28.0, -0.5, 0.6, "t", "r").unwrap();
        let poles = vec![
            C64::new(-1.0, 4.899),
            C64::new(-1.0, -4.899),
            C64::new(-2.0, 0.0),
        ];
        let (g, member) = family_start_region(Tighten::Damping, &reg, &poles).unwrap();
        assert!(member, "{g:?}");
        assert!((g.sigma() - reg.sigma()).abs() < 1e-9, "decay kept: {g:?}");
        assert!(g.disc_damping() < 0.2 && g.disc_damping() > 0.05, "{g:?}");
        assert!(poles.iter().all(|z| g.contains(*z)));
        // an unstable pole: no disc of the damping family, the region at qc instead
        let (g, member) = family_start_region(Tighten::Damping, &reg, &unstable()).unwrap();
        assert!(!member && g.qc() == reg.qc() && g.sigma() > 0.0, "{g:?}");
    }
}
