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
use crate::lmi::{AffineBlock, FeedthroughBound, Lyapunov, ParamSpace, SdpBackend};
use crate::status::{Stage, StopReason};

/// One accepted (or rejected) shaping iteration, for reports and plots.
#[derive(Debug, Clone, Serialize)]
pub struct Iteration {
    /// Outer iteration index (1-based).
    pub iteration: usize,
    /// `initial`, `start`, `ccl`, `refine` or `refine_z`.
    pub stage: Stage,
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
    /// Accepted targets reached by extrapolating a CCL step.
    pub extrapolated: usize,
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
    pub stop_reason: StopReason,
    /// Whether the requested target was reached.
    pub target_reached: bool,
    /// How the run started when the initial controller missed the initial region (any start,
    /// [`crate::start`]); None for a start inside the initial region.
    pub start: Option<crate::start::StartInfo>,
}

/// What a shaping leg tightens.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FamilyKind {
    /// Decrease rho at fixed r, qc (the paper).
    Rho,
    /// Decrease r at fixed qc, rho.
    R,
    /// Decrease sigma along the discs of damping floor `zeta` (r fixed).
    Sigma,
    /// Raise the damping floor at fixed sigma (r fixed).
    Damping,
    /// Move `(qc, rho)` on the straight line from `from` (t = 0) to `to` (t = 1), r fixed.
    Path {
        /// Start `(qc, rho)`.
        from: (f64, f64),
        /// End `(qc, rho)`.
        to: (f64, f64),
    },
    /// Move `(r, qc, rho)` on the straight line from `from` (t = 0) to `to` (t = 1): the
    /// approach from an any-start region to the configured initial region.
    Approach {
        /// Start `[r, qc, rho]`.
        from: [f64; 3],
        /// End `[r, qc, rho]`.
        to: [f64; 3],
    },
}

/// Region family of a shaping leg, parameterised by the tightened quantity `t`.
#[derive(Debug, Clone, Copy)]
pub struct Family {
    /// The kind.
    pub kind: FamilyKind,
    base: Region,
    zeta: f64,
    sigma: f64,
}

impl Family {
    /// Builds a family from a region and a damping floor (the floor is used by `Sigma`).
    pub fn new(kind: FamilyKind, base: Region, zeta: Option<f64>) -> Self {
        let zeta = zeta.unwrap_or_else(|| base.disc_damping());
        Family {
            kind,
            base,
            zeta,
            sigma: base.sigma(),
        }
    }
    /// Value of the tightened quantity at the base region.
    pub fn start(&self) -> f64 {
        match self.kind {
            FamilyKind::Rho => self.base.rho(),
            FamilyKind::R => self.base.r(),
            FamilyKind::Sigma => self.base.sigma(),
            FamilyKind::Damping => self.base.disc_damping(),
            FamilyKind::Path { .. } | FamilyKind::Approach { .. } => 0.0,
        }
    }
    /// Direction of tightening: -1 (decrease) or +1 (increase).
    pub fn direction(&self) -> f64 {
        match self.kind {
            FamilyKind::Damping | FamilyKind::Path { .. } | FamilyKind::Approach { .. } => 1.0,
            _ => -1.0,
        }
    }
    /// Region at value `t`, if valid.
    pub fn region(&self, t: f64) -> Option<Region> {
        let b = &self.base;
        match self.kind {
            FamilyKind::Rho => Region::new(b.r(), b.qc(), t, "shaping", "rho").ok(),
            FamilyKind::R => Region::new(t, b.qc(), b.rho(), "shaping", "r").ok(),
            FamilyKind::Sigma => {
                Region::from_decay_damping(b.r(), t, self.zeta, "shaping", "sigma").ok()
            }
            FamilyKind::Damping => {
                Region::from_decay_damping(b.r(), self.sigma, t, "shaping", "damping").ok()
            }
            FamilyKind::Path { from, to } => {
                let t = t.clamp(0.0, 1.0);
                Region::new(
                    b.r(),
                    from.0 + t * (to.0 - from.0),
                    from.1 + t * (to.1 - from.1),
                    "shaping",
                    "path",
                )
                .ok()
            }
            FamilyKind::Approach { from, to } => {
                let t = t.clamp(0.0, 1.0);
                let at = |k: usize| from[k] + t * (to[k] - from[k]);
                Region::new(at(0), at(1), at(2), "start", "approach").ok()
            }
        }
    }
    /// Damping floor guaranteed by the family's disc at `t` (when it has one).
    pub fn floor(&self, t: f64) -> Option<f64> {
        match self.kind {
            FamilyKind::Sigma => Some(self.zeta),
            FamilyKind::Damping => Some(t),
            FamilyKind::Path { .. } => self.region(t).map(|r| r.disc_damping()),
            _ => None,
        }
    }
}

/// One leg of a shaping plan.
#[derive(Debug, Clone, Copy)]
pub struct Leg {
    /// The family.
    pub family: Family,
    /// Stop value of the tightened quantity (None: go until the step is too small).
    pub target: Option<f64>,
    /// Initial step.
    pub step: f64,
    /// Smallest step.
    pub min_step: f64,
}

/// The legs for a shaping specification starting from `region0`:
/// * `rho`, `r`, `damping`: one leg of that family;
/// * `sigma` with floor `zeta`: when the start region's disc already has damping >= zeta, one
///   sigma leg; otherwise first a path leg from the start region to the disc of decay `target`
///   and damping `zeta` (a target is then required), the step measured in units of sigma.
pub fn plan(sh: &formation_core::config::Shaping, region0: Region) -> Result<Vec<Leg>> {
    let kind = match sh.tighten {
        Tighten::Rho => FamilyKind::Rho,
        Tighten::R => FamilyKind::R,
        Tighten::Damping => FamilyKind::Damping,
        Tighten::Sigma => FamilyKind::Sigma,
    };
    if kind != FamilyKind::Sigma {
        return Ok(vec![Leg {
            family: Family::new(kind, region0, sh.min_damping),
            target: sh.target,
            step: sh.step,
            min_step: sh.min_step,
        }]);
    }
    let zeta = sh.min_damping.unwrap_or_else(|| region0.disc_damping());
    if region0.disc_damping() >= zeta - 1e-12 {
        return Ok(vec![Leg {
            family: Family::new(FamilyKind::Sigma, region0, Some(zeta)),
            target: sh.target,
            step: sh.step,
            min_step: sh.min_step,
        }]);
    }
    let target = sh.target.ok_or_else(|| {
        SynthError::Spec(format!(
            "shaping `sigma` with min_damping {zeta} starts from a region whose disc has damping {:.4}: give `shaping.target` (the decay sigma to reach) so the path from the initial region to that disc is defined",
            region0.disc_damping()
        ))
    })?;
    let to = Region::from_decay_damping(region0.r(), target, zeta, "synthesis", "shaping.target")?;
    Ok(vec![path_leg(region0, to, sh.step, sh.min_step)])
}

/// A path leg from `from` to `to` whose step moves sigma by about `sigma_step`.
pub fn path_leg(from: Region, to: Region, sigma_step: f64, sigma_min_step: f64) -> Leg {
    let span = (to.sigma() - from.sigma()).abs().max(1e-9);
    let family = Family::new(
        FamilyKind::Path {
            from: (from.qc(), from.rho()),
            to: (to.qc(), to.rho()),
        },
        from,
        None,
    );
    Leg {
        family,
        target: Some(1.0),
        step: (sigma_step / span).min(1.0),
        min_step: (sigma_min_step / span).min(1.0),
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

/// A start region for a controller whose poles are `poles` (benchmarks, tests): a generous
/// bandwidth bound `r = 3 max|z|` (its LMI stays inactive) and the least flat decay
/// disc through every pole that certifies half the initial decay: `qc = -1.07 r` (the paper's
/// ratio) moved left by factors 1.5 until `sigma = qc + rho <= dom / 2`. Returns the region and
/// the number of moves (0 = the paper's ratio), or None for an unstable formation.
pub fn start_region(poles: &[C64]) -> Option<(Region, usize)> {
    let maxmod = poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let dom = poles.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
    if dom.is_nan() || dom >= 0.0 {
        return None;
    }
    let r = (3.0 * maxmod).max(1.0);
    let through = |qc: f64| {
        poles
            .iter()
            .map(|z| (z - C64::new(qc, 0.0)).norm())
            .fold(0.0, f64::max)
            + 0.01 * dom.abs()
    };
    let mut qc = -1.07 * r;
    let mut moves = 0;
    while qc + through(qc) > 0.5 * dom {
        if moves > 40 {
            return None;
        }
        qc *= 1.5;
        moves += 1;
    }
    Region::new(r, qc, through(qc), "start region", "region")
        .ok()
        .map(|g| (g, moves))
}

/// Progress callback: one line per outer iteration.
pub type Progress<'a> = &'a mut dyn FnMut(&Iteration);

/// State carried through the legs of a run.
pub struct State<'a> {
    space: &'a ParamSpace,
    blocks: &'a [AffineBlock],
    theta: Vec<f64>,
    lin: Lyapunov,
    region: Region,
    floor: Option<f64>,
    poles: Vec<C64>,
    force_r: bool,
    /// History so far.
    pub history: Vec<Iteration>,
    /// Counters so far.
    pub stats: Stats,
    t0: Instant,
}

impl<'a> State<'a> {
    /// Starts from `initial` in `region0` (its poles must lie inside).
    pub fn new(
        space: &'a ParamSpace,
        blocks: &'a [AffineBlock],
        initial: &Controller,
        region0: Region,
        t0: Instant,
    ) -> Result<Self> {
        let theta = space.theta(initial);
        let poles = block_poles(blocks, &theta)?;
        if !poles.iter().all(|z| region0.contains(*z)) {
            return Err(SynthError::Spec(smallest_region_message(&poles, &region0)));
        }
        let lin = initial_lyapunov(blocks, &theta, &region0).ok_or_else(|| {
            SynthError::Spec(
                "no Stein certificate for the initial controller (a pole on a region boundary)"
                    .into(),
            )
        })?;
        let c0 = space.controller(&theta);
        let pa0 = PoleAnalysis::new(poles.clone(), &c0)?;
        let history = vec![Iteration {
            iteration: 0,
            stage: Stage::Initial,
            region: [region0.r(), region0.qc(), region0.rho()],
            accepted: true,
            ccl_steps: 0,
            dominant_pole_real: pa0.dominant_pole_real,
            worst_damping: pa0.worst_damping,
            max_modulus: pa0.max_modulus,
            poles: pairs(&poles),
            elapsed: 0.0,
            solver_notes: vec![],
        }];
        Ok(State {
            space,
            blocks,
            theta,
            lin,
            region: region0,
            floor: None,
            poles,
            force_r: false,
            history,
            stats: Stats::default(),
            t0,
        })
    }

    /// Current controller.
    pub fn controller(&self) -> Controller {
        self.space.controller(&self.theta)
    }

    /// Current region (holds every pole of the current controller).
    pub fn region(&self) -> Region {
        self.region
    }

    /// Current poles.
    pub fn poles(&self) -> &[C64] {
        &self.poles
    }

    /// Runs one leg. Returns (stop reason, target reached).
    pub fn run_leg(
        &mut self,
        leg: &Leg,
        spec: &SynthesisSpec,
        stage: Stage,
        backend: &mut dyn SdpBackend,
        progress: Progress<'_>,
    ) -> Result<(StopReason, bool)> {
        let sh = &spec.shaping;
        let family = &leg.family;
        let dir = family.direction();
        let mut t = family.start();
        let mut step = leg.step;
        let first = self.history.len();
        // `synthesis.max_feedthrough`: a constraint of every SDP and of every acceptance
        let bound = spec
            .max_feedthrough
            .map(|h| FeedthroughBound::new(self.space, h));
        let feed_ok = |th: &[f64]| bound.as_ref().is_none_or(|b| b.excess(th) <= 0.0);
        for k in 0..sh.max_iterations {
            let outer = first + k;
            self.stats.outer_iterations += 1;
            if let Some(target) = leg.target {
                if (t - target) * dir >= -1e-12 {
                    return Ok((StopReason::TargetReached { target }, true));
                }
            }
            let mut next = t + dir * step;
            if let Some(target) = leg.target {
                if (next - target) * dir > 0.0 {
                    next = target;
                }
            }
            let Some(cand_region) = family.region(next) else {
                return Ok((StopReason::InvalidRegion { at: next }, false));
            };
            let mut lin_k = self.lin.clone();
            let mut theta_k = self.theta.clone();
            let mut accepted: Option<(Vec<f64>, Lyapunov, Vec<C64>)> = None;
            let mut notes = Vec::new();
            let mut used = 0;
            for _ in 0..sh.ccl_steps {
                used += 1;
                let maxmod = self.poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
                let use_r = self.force_r || maxmod > 0.5 * cand_region.r();
                let active = active_blocks(self.blocks, &theta_k, &cand_region);
                let out = if active.len() == self.blocks.len() {
                    backend.ccl_step_bounded(
                        self.blocks,
                        &cand_region,
                        &lin_k,
                        spec.lmi_margin,
                        use_r,
                        bound.as_ref(),
                    )
                } else {
                    let sub: Vec<AffineBlock> =
                        active.iter().map(|&i| self.blocks[i].clone()).collect();
                    let sub_lin = Lyapunov {
                        p: active.iter().map(|&i| lin_k.p[i].clone()).collect(),
                        q: active.iter().map(|&i| lin_k.q[i].clone()).collect(),
                    };
                    let mut out = backend.ccl_step_bounded(
                        &sub,
                        &cand_region,
                        &sub_lin,
                        spec.lmi_margin,
                        use_r,
                        bound.as_ref(),
                    );
                    // the inactive blocks keep their linearization point
                    out.lyap = out.lyap.map(|ly| {
                        let mut full = lin_k.clone();
                        for (j, &i) in active.iter().enumerate() {
                            full.p[i] = ly.p[j].clone();
                            full.q[i] = ly.q[j].clone();
                        }
                        full
                    });
                    out
                };
                self.stats.sdps += 1;
                self.stats.ip_iterations += u64::from(out.iterations);
                self.stats.solver_seconds += out.solve_time;
                self.stats.sdp_size = self.stats.sdp_size.max(out.size);
                if !out.usable() {
                    self.stats.sdp_failures += 1;
                    notes.push(format!("{:?}", out.status));
                    break;
                }
                if matches!(out.status, clarabel::solver::SolverStatus::AlmostSolved) {
                    self.stats.sdp_almost += 1;
                    notes.push("AlmostSolved".into());
                }
                let ly = out.lyap.expect("usable outcome has Lyapunov matrices");
                let poles = match block_poles(self.blocks, &out.theta) {
                    Ok(p) => p,
                    Err(e) => {
                        notes.push(format!("eigenvalues failed: {e}"));
                        break;
                    }
                };
                let cand = self.space.controller(&out.theta);
                let f_ok = formation_core::poles::non_integrator_abscissa(&cand)
                    .map(|a| a < 0.0)
                    .unwrap_or(false);
                // The nonconvex condition itself: the candidate's poles strictly in the target
                // region (margin 1e-6 r, so that a certificate with margin exists).
                let inside = all_inside(&cand_region, &poles);
                if inside && f_ok && feed_ok(&out.theta) {
                    accepted = Some((out.theta, ly, poles));
                    break;
                }
                if sh.extrapolate {
                    if let Some(hit) =
                        self.extrapolate(&theta_k, &out.theta, &cand_region, &feed_ok)
                    {
                        self.stats.extrapolated += 1;
                        accepted = Some(hit);
                        break;
                    }
                }
                if !use_r
                    && poles
                        .iter()
                        .any(|z| z.norm() >= cand_region.r() * (1.0 - 1e-6))
                {
                    // the bandwidth disc became active: keep it in every SDP from now on
                    self.force_r = true;
                }
                lin_k = ly;
                theta_k = out.theta;
            }
            let elapsed = self.t0.elapsed().as_secs_f64();
            match accepted {
                Some((th, ly, poles)) => {
                    self.theta = th;
                    self.lin = ly;
                    self.poles = poles;
                    t = next;
                    self.region = cand_region;
                    self.floor = family.floor(t);
                    self.stats.accepted += 1;
                    step *= sh.grow;
                    let c = self.space.controller(&self.theta);
                    let pa = PoleAnalysis::new(self.poles.clone(), &c)?;
                    let it = Iteration {
                        iteration: outer,
                        stage,
                        region: [self.region.r(), self.region.qc(), self.region.rho()],
                        accepted: true,
                        ccl_steps: used,
                        dominant_pole_real: pa.dominant_pole_real,
                        worst_damping: pa.worst_damping,
                        max_modulus: pa.max_modulus,
                        poles: pairs(&self.poles),
                        elapsed,
                        solver_notes: notes,
                    };
                    progress(&it);
                    self.history.push(it);
                }
                None => {
                    let last = self
                        .history
                        .last()
                        .expect("history has the initial entry")
                        .clone();
                    let it = Iteration {
                        iteration: outer,
                        stage,
                        region: [cand_region.r(), cand_region.qc(), cand_region.rho()],
                        accepted: false,
                        ccl_steps: used,
                        solver_notes: notes,
                        elapsed,
                        ..last
                    };
                    progress(&it);
                    self.history.push(it);
                    step *= 0.5;
                    if step < leg.min_step {
                        return Ok((
                            StopReason::StepTooSmall {
                                min_step: leg.min_step,
                            },
                            false,
                        ));
                    }
                }
            }
        }
        Ok((StopReason::IterationLimit, false))
    }

    /// Extrapolation along the CCL step. From one CCL step to the next the poles move almost
    /// linearly and by a small, steady amount (about 0.007 of region margin per SDP on the
    /// paper's case), so `theta + a (theta - theta_prev)` for `a = 1, 2, 4, 8` is tested with
    /// the nonconvex condition itself (every pole strictly in `region`, eig(F) stable) and the
    /// first that passes is accepted. Its linearization point for the next CCL step is the
    /// Stein certificate pair (`P`, `Q = P^-1`) of the previous, looser region: the accepted
    /// poles lie just inside `region`, so `region`'s own Stein matrices are nearly singular
    /// and stall the next SDP.
    fn extrapolate(
        &self,
        prev: &[f64],
        cur: &[f64],
        region: &Region,
        feed_ok: &dyn Fn(&[f64]) -> bool,
    ) -> Option<(Vec<f64>, Lyapunov, Vec<C64>)> {
        for a in [1.0, 2.0, 4.0, 8.0] {
            let th: Vec<f64> = cur.iter().zip(prev).map(|(c, p)| c + a * (c - p)).collect();
            if !feed_ok(&th) {
                // further along the line |H| only grows past the bound (convexity)
                return None;
            }
            let Ok(poles) = block_poles(self.blocks, &th) else {
                return None;
            };
            if !all_inside(region, &poles) {
                continue;
            }
            let f_ok = formation_core::poles::non_integrator_abscissa(&self.space.controller(&th))
                .map(|x| x < 0.0)
                .unwrap_or(false);
            if !f_ok {
                return None;
            }
            let ly = initial_lyapunov(self.blocks, &th, &self.region)?;
            return Some((th, ly, poles));
        }
        None
    }

    /// Damping floor of the current region's disc, when the leg that produced it has one.
    pub fn floor(&self) -> Option<f64> {
        self.floor
    }

    /// Seconds since the start.
    pub fn elapsed(&self) -> f64 {
        self.t0.elapsed().as_secs_f64()
    }
}

/// Blocks in one SDP when there are more (constraint generation): the modes whose poles are
/// closest to leaving the target region. The candidate is still tested on every pole, and a
/// block it moves out of the region is in the next SDP; the certificate covers every block.
pub const ACTIVE_BLOCKS: usize = 8;

/// Indices of the blocks of the next SDP: all of them when there are at most
/// [`ACTIVE_BLOCKS`]; otherwise every block with a pole outside `region` (or within the
/// acceptance margin of its boundary) and at least the [`ACTIVE_BLOCKS`] with the smallest
/// margin at `theta`, in block order.
fn active_blocks(blocks: &[AffineBlock], theta: &[f64], region: &Region) -> Vec<usize> {
    if blocks.len() <= ACTIVE_BLOCKS {
        return (0..blocks.len()).collect();
    }
    let mut margins = Vec::with_capacity(blocks.len());
    for (i, b) in blocks.iter().enumerate() {
        // a block whose eigenvalues fail is kept in (as if outside)
        let m = linalg::eigenvalues(&b.eval(theta)).map_or(f64::NEG_INFINITY, |ev| {
            ev.iter()
                .map(|z| region.margin(*z))
                .fold(f64::INFINITY, f64::min)
        });
        margins.push((m, i));
    }
    margins.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let outside = margins
        .iter()
        .filter(|(m, _)| *m <= ACCEPT_MARGIN * region.r())
        .count();
    let mut active: Vec<usize> = margins
        .iter()
        .take(outside.max(ACTIVE_BLOCKS))
        .map(|&(_, i)| i)
        .collect();
    active.sort_unstable();
    active
}

/// Margin (relative to r) by which accepted poles must lie inside a target region.
const ACCEPT_MARGIN: f64 = 1e-6;

fn all_inside(region: &Region, poles: &[C64]) -> bool {
    let scale = region.r();
    poles
        .iter()
        .all(|z| region.margin(*z) > ACCEPT_MARGIN * scale)
}

/// Runs the CCL + performance-shaping loop from `initial` in `region0` as configured.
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
    let _ = model;
    let t0 = Instant::now();
    let mut state = State::new(space, blocks, initial, region0, t0)?;
    let legs = plan(&spec.shaping, region0)?;
    let mut stop_reason = StopReason::NoLegs;
    let mut target_reached = true;
    for leg in &legs {
        let (why, reached) = state.run_leg(leg, spec, Stage::Ccl, backend, progress)?;
        stop_reason = why;
        target_reached &= reached || leg.target.is_none();
        if !reached {
            break;
        }
    }
    if spec.shaping.target.is_none() {
        target_reached = false;
    }
    state.stats.seconds = t0.elapsed().as_secs_f64();
    Ok(CclResult {
        controller: state.controller(),
        region: state.region,
        damping_floor: state.floor,
        history: state.history,
        stats: state.stats,
        stop_reason,
        target_reached,
        start: None,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1×1 block with the constant pole `p` (no parameters).
    fn pole_block(p: f64) -> AffineBlock {
        AffineBlock {
            a0: DMatrix::from_element(1, 1, p),
            ai: vec![DMatrix::zeros(1, 1)],
            label: format!("{p}"),
        }
    }

    #[test]
    fn active_blocks_are_all_when_few_and_the_nearest_to_the_boundary_when_many() {
        let region = Region::new(10.0, -5.0, 4.5, "t", "region").unwrap(); // sigma -0.5
        let few: Vec<_> = (0..ACTIVE_BLOCKS)
            .map(|k| pole_block(-1.0 - k as f64))
            .collect();
        assert_eq!(
            active_blocks(&few, &[0.0], &region),
            (0..ACTIVE_BLOCKS).collect::<Vec<_>>()
        );
        // poles -1, -1.5, ..., -7.5: the margin shrinks towards both ends of the disc
        // [-9.5, -0.5]; block 0 (-1) and the last ones (-7, -7.5) are the nearest
        let many: Vec<_> = (0..14).map(|k| pole_block(-1.0 - 0.5 * k as f64)).collect();
        let act = active_blocks(&many, &[0.0], &region);
        assert_eq!(act.len(), ACTIVE_BLOCKS);
        let margin = |i: usize| region.margin(C64::new(-1.0 - 0.5 * i as f64, 0.0));
        let worst_left_out = (0..14)
            .filter(|i| !act.contains(i))
            .map(margin)
            .fold(f64::INFINITY, f64::min);
        assert!(act.iter().all(|&i| margin(i) <= worst_left_out));
        assert!(act.windows(2).all(|w| w[0] < w[1]), "block order kept");
        // every block outside the region is in, even beyond ACTIVE_BLOCKS
        let outside: Vec<_> = (0..12).map(|k| pole_block(0.1 * k as f64)).collect();
        assert_eq!(active_blocks(&outside, &[0.0], &region).len(), 12);
    }
}
