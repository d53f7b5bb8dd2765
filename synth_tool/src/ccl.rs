//! CCL (El Ghaoui et al. 1997) inside a performance-shaping loop, as section 6 describes.
//!
//! Outer loop: tighten one bound of the region by a step (rho as in the paper; sigma along
//! discs with a damping floor; r; or the damping floor). Inner loop: at most `ccl_steps` CCL
//! steps at the new target, each an SDP minimising (40) subject to (37) and (39) linearised at
//! the previous `(P, Q)`; after every step the nonconvex condition itself is tested (the
//! formation poles of the candidate controller in the target region) and the controller is
//! accepted as soon as it holds. A target that is not reached halves the step (bisection) and
//! restarts from the last accepted controller; solver failures are recorded and treated the
//! same way, never as errors.

use std::time::Instant;

use formation_core::config::{SynthesisSpec, Tighten};
use formation_core::linalg::{self, C64};
use formation_core::{Controller, FormationModel, PoleAnalysis, Region};
use nalgebra::DMatrix;
use serde::Serialize;

use crate::error::{Result, SynthError};
use crate::lmi::{AffineBlock, Lyapunov, ParamSpace, SdpBackend};

/// One accepted (or rejected) shaping iteration, for reports and plots.
#[derive(Debug, Clone, Serialize)]
pub struct Iteration {
    /// Outer iteration index (1-based).
    pub iteration: usize,
    /// `ccl` or `refine`.
    pub stage: String,
    /// Target region `[r, qc, rho]`.
    pub region: [f64; 3],
    /// Accepted?
    pub accepted: bool,
    /// CCL steps used at this target.
    pub ccl_steps: usize,
    /// Dominant pole real part of the controller after this iteration (the accepted one).
    pub dominant_pole_real: f64,
    /// Worst damping.
    pub worst_damping: f64,
    /// Largest modulus.
    pub max_modulus: f64,
    /// Poles `[re, im]`.
    pub poles: Vec<[f64; 2]>,
    /// Seconds since the start.
    pub elapsed: f64,
    /// Solver statuses seen at this target that were not `Solved`.
    pub solver_notes: Vec<String>,
}

/// Counters of a run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Stats {
    /// SDPs solved (any outcome).
    pub sdps: usize,
    /// SDPs that ended other than Solved/AlmostSolved.
    pub sdp_failures: usize,
    /// AlmostSolved outcomes.
    pub sdp_almost: usize,
    /// Interior-point iterations, total.
    pub ip_iterations: u64,
    /// Solver time, s.
    pub solver_seconds: f64,
    /// Outer iterations run.
    pub outer_iterations: usize,
    /// Accepted targets.
    pub accepted: usize,
    /// Variables and cones of one SDP.
    pub sdp_size: (usize, usize),
    /// Wall time, s.
    pub seconds: f64,
}

/// Result of the CCL stage.
#[derive(Debug, Clone)]
pub struct CclResult {
    /// Final controller (design model).
    pub controller: Controller,
    /// Tightest region reached (holds every pole of `controller`).
    pub region: Region,
    /// Its damping floor for `sigma` shaping.
    pub damping_floor: Option<f64>,
    /// History of iterations (the first entry is the initial controller).
    pub history: Vec<Iteration>,
    /// Counters.
    pub stats: Stats,
    /// Why the loop stopped.
    pub stop_reason: String,
    /// Whether the requested target was reached.
    pub target_reached: bool,
}

/// Region family of a shaping mode, parameterised by the tightened quantity `t`.
#[derive(Debug, Clone, Copy)]
pub struct Family {
    mode: Tighten,
    base: Region,
    zeta: f64,
    sigma: f64,
}

impl Family {
    /// Builds the family from the initial region and the schedule.
    pub fn new(mode: Tighten, base: Region, min_damping: Option<f64>) -> Self {
        let zeta = min_damping.unwrap_or_else(|| base.disc_damping());
        Family {
            mode,
            base,
            zeta,
            sigma: base.sigma(),
        }
    }
    /// Value of the tightened quantity for the initial region.
    pub fn start(&self) -> f64 {
        match self.mode {
            Tighten::Rho => self.base.rho(),
            Tighten::R => self.base.r(),
            Tighten::Sigma => self.base.sigma(),
            Tighten::Damping => self.base.disc_damping(),
        }
    }
    /// Direction of tightening: -1 (decrease) or +1 (increase).
    pub fn direction(&self) -> f64 {
        if self.mode == Tighten::Damping {
            1.0
        } else {
            -1.0
        }
    }
    /// Region at value `t`, if valid.
    pub fn region(&self, t: f64) -> Option<Region> {
        let b = &self.base;
        match self.mode {
            Tighten::Rho => Region::new(b.r(), b.qc(), t, "shaping", "rho").ok(),
            Tighten::R => Region::new(t, b.qc(), b.rho(), "shaping", "r").ok(),
            Tighten::Sigma => {
                Region::from_decay_damping(b.r(), t, self.zeta, "shaping", "sigma").ok()
            }
            Tighten::Damping => {
                Region::from_decay_damping(b.r(), self.sigma, t, "shaping", "damping").ok()
            }
        }
    }
    /// Damping floor of the discs (sigma/damping modes).
    pub fn floor(&self, t: f64) -> Option<f64> {
        match self.mode {
            Tighten::Sigma => Some(self.zeta),
            Tighten::Damping => Some(t),
            _ => None,
        }
    }
}

/// Initial Lyapunov matrices from the Stein equations of a controller inside a region.
pub fn initial_lyapunov(
    blocks: &[AffineBlock],
    theta: &[f64],
    region: &Region,
) -> Option<Lyapunov> {
    let mut p = Vec::new();
    let mut q = Vec::new();
    for b in blocks {
        let a = b.eval(theta);
        let p1 = linalg::stein_disc(&a, 0.0, region.r())?;
        let p2 = linalg::stein_disc(&a, region.qc(), region.rho())?;
        if linalg::min_sym_eigenvalue(&p1) <= 0.0 || linalg::min_sym_eigenvalue(&p2) <= 0.0 {
            return None;
        }
        let q1 = p1.clone().try_inverse()?;
        let q2 = p2.clone().try_inverse()?;
        p.push([p1, p2]);
        q.push([q1, q2]);
    }
    Some(Lyapunov { p, q })
}

/// Poles of a controller from the blocks (union of their spectra).
pub fn block_poles(blocks: &[AffineBlock], theta: &[f64]) -> Result<Vec<C64>> {
    let mut out = Vec::new();
    for b in blocks {
        out.extend(linalg::eigenvalues(&b.eval(theta))?);
    }
    linalg::sort_complex(&mut out);
    Ok(out)
}

fn pairs(v: &[C64]) -> Vec<[f64; 2]> {
    v.iter().map(|z| [z.re, z.im]).collect()
}

/// The smallest region of the same `r`, `qc` that holds `poles`: a message for users whose
/// initial controller misses the initial region.
pub fn smallest_region_message(poles: &[C64], region: &Region) -> String {
    let maxmod = poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let rho = poles
        .iter()
        .map(|z| (z - C64::new(region.qc(), 0.0)).norm())
        .fold(0.0, f64::max);
    let dom = poles.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
    format!(
        "the initial controller's formation poles are not all in the initial region D(0, {}) ∩ D({}, {}): \
         dominant pole real part {dom:.4}, largest modulus {maxmod:.4}. The smallest region it does satisfy with \
         qc = {} has rho = {:.4} (sigma = {:.4}) and needs r > {maxmod:.4}{}",
        region.r(),
        region.qc(),
        region.rho(),
        region.qc(),
        rho,
        region.qc() + rho,
        if dom >= 0.0 { "; the formation is unstable with this controller, so no region with sigma < 0 holds it" } else { "" }
    )
}

/// Progress callback: one line per outer iteration.
pub type Progress<'a> = &'a mut dyn FnMut(&Iteration);

/// Runs the CCL + performance-shaping loop from `initial` in `region0`.
pub fn run_ccl(
    model: &FormationModel,
    space: &ParamSpace,
    blocks: &[AffineBlock],
    spec: &SynthesisSpec,
    initial: &Controller,
    region0: Region,
    backend: &mut dyn SdpBackend,
    progress: Progress<'_>,
) -> Result<CclResult> {
    let t0 = Instant::now();
    let _ = model;
    let sh = &spec.shaping;
    let family = Family::new(sh.tighten, region0, sh.min_damping);
    let mut theta = space.theta(initial);
    let poles0 = block_poles(blocks, &theta)?;
    if !poles0.iter().all(|z| region0.contains(*z)) {
        return Err(SynthError::Spec(smallest_region_message(&poles0, &region0)));
    }
    let mut t = family.start();
    let mut region = family.region(t).unwrap_or(region0);
    if !poles0.iter().all(|z| region.contains(*z)) {
        // the family's first member (e.g. a damping disc) is tighter than the initial region
        return Err(SynthError::Spec(format!(
            "the shaping family `{:?}` with damping floor {:.3} starts at a region the initial controller misses: {}",
            sh.tighten,
            family.zeta,
            smallest_region_message(&poles0, &region)
        )));
    }
    let mut lin = initial_lyapunov(blocks, &theta, &region).ok_or_else(|| {
        SynthError::Spec(
            "no Stein certificate for the initial controller (a pole on a region boundary)".into(),
        )
    })?;
    let mut stats = Stats::default();
    let c0 = space.controller(&theta);
    let pa0 = PoleAnalysis::new(poles0.clone(), &c0)?;
    let mut history = vec![Iteration {
        iteration: 0,
        stage: "initial".into(),
        region: [region.r(), region.qc(), region.rho()],
        accepted: true,
        ccl_steps: 0,
        dominant_pole_real: pa0.dominant_pole_real,
        worst_damping: pa0.worst_damping,
        max_modulus: pa0.max_modulus,
        poles: pairs(&poles0),
        elapsed: 0.0,
        solver_notes: vec![],
    }];
    let dir = family.direction();
    let mut step = sh.step;
    let mut stop_reason = String::from("iteration limit reached");
    let mut target_reached = false;
    for outer in 1..=sh.max_iterations {
        stats.outer_iterations = outer;
        if let Some(target) = sh.target {
            if (t - target) * dir >= 0.0 {
                stop_reason = format!("target {target} reached");
                target_reached = true;
                break;
            }
        }
        let mut next = t + dir * step;
        if let Some(target) = sh.target {
            if (next - target) * dir > 0.0 {
                next = target;
            }
        }
        let Some(cand_region) = family.region(next) else {
            stop_reason = format!("next region at {next} is not valid");
            break;
        };
        let mut lin_k = lin.clone();
        let mut accepted: Option<(Vec<f64>, Lyapunov, Vec<C64>, f64)> = None;
        let mut notes = Vec::new();
        let mut used = 0;
        for _ in 0..sh.ccl_steps {
            used += 1;
            let out = backend.ccl_step(blocks, &cand_region, &lin_k, spec.lmi_margin);
            stats.sdps += 1;
            stats.ip_iterations += u64::from(out.iterations);
            stats.solver_seconds += out.solve_time;
            stats.sdp_size = out.size;
            if !out.usable() {
                stats.sdp_failures += 1;
                notes.push(format!("{:?}", out.status));
                break;
            }
            if matches!(out.status, clarabel::solver::SolverStatus::AlmostSolved) {
                stats.sdp_almost += 1;
                notes.push("AlmostSolved".into());
            }
            let ly = out.lyap.expect("usable outcome has Lyapunov matrices");
            let poles = match block_poles(blocks, &out.theta) {
                Ok(p) => p,
                Err(e) => {
                    notes.push(format!("eigenvalues failed: {e}"));
                    break;
                }
            };
            let cand = space.controller(&out.theta);
            let f_ok = formation_core::poles::non_integrator_abscissa(&cand)
                .map(|a| a < 0.0)
                .unwrap_or(false);
            // The nonconvex condition itself: the candidate's poles strictly in the target region
            // (with a margin of 1e-6 r so that a certificate with margin exists).
            let scale = cand_region.r();
            let inside = poles.iter().all(|z| cand_region.margin(*z) > 1e-6 * scale);
            if inside && f_ok {
                accepted = Some((out.theta, ly, poles, next));
                break;
            }
            lin_k = ly;
        }
        let elapsed = t0.elapsed().as_secs_f64();
        match accepted {
            Some((th, ly, poles, ta)) => {
                theta = th;
                lin = ly;
                // the region reported is the tightest member that holds the poles
                t = ta;
                region = family.region(t).unwrap_or(cand_region);
                stats.accepted += 1;
                step *= sh.grow;
                let c = space.controller(&theta);
                let pa = PoleAnalysis::new(poles.clone(), &c)?;
                let it = Iteration {
                    iteration: outer,
                    stage: "ccl".into(),
                    region: [region.r(), region.qc(), region.rho()],
                    accepted: true,
                    ccl_steps: used,
                    dominant_pole_real: pa.dominant_pole_real,
                    worst_damping: pa.worst_damping,
                    max_modulus: pa.max_modulus,
                    poles: pairs(&poles),
                    elapsed,
                    solver_notes: notes,
                };
                progress(&it);
                history.push(it);
            }
            None => {
                let last = history
                    .last()
                    .expect("history has the initial entry")
                    .clone();
                let it = Iteration {
                    iteration: outer,
                    stage: "ccl".into(),
                    region: [cand_region.r(), cand_region.qc(), cand_region.rho()],
                    accepted: false,
                    ccl_steps: used,
                    solver_notes: notes,
                    elapsed,
                    ..last
                };
                progress(&it);
                history.push(it);
                step *= 0.5;
                if step < sh.min_step {
                    stop_reason = format!(
                        "step below min_step {} (the next tighter target was not reached)",
                        sh.min_step
                    );
                    break;
                }
            }
        }
    }
    stats.seconds = t0.elapsed().as_secs_f64();
    Ok(CclResult {
        controller: space.controller(&theta),
        region,
        damping_floor: family.floor(t),
        history,
        stats,
        stop_reason,
        target_reached,
    })
}

/// Realified blocks of a controller (for certificates): the blocks evaluated at `c`.
pub fn block_matrices(
    blocks: &[AffineBlock],
    space: &ParamSpace,
    c: &Controller,
) -> Vec<DMatrix<f64>> {
    let th = space.theta(c);
    blocks.iter().map(|b| b.eval(&th)).collect()
}
