//! Discrete-time synthesis at the deployment rate (issue 11, part 1): the decision variables
//! are the discrete controller the agents run,
//! `xi_{k+1} = Phi xi_k + Gamma eta_k`, `u_k = K xi_k + H eta_k`,
//! and the certificate covers the sampled loop itself (plant held over each period, exact ZOH,
//! as `formation_core::sampled` and the lockstep runtime).
//!
//! **Sampled modal blocks.** Per Laplacian mode lambda (ARCHITECTURE.md, "Modal blocks"), an
//! actuator lag `tau` (`a' = (u - a)/tau`; `tau = 0`: the ideal double integrator (1)) and
//! state `x = (p, v[, a], xi)`: the plant `w+ = Ad w + Bd u` is the exact ZOH of
//! `p' = v, v' = a, a' = (u - a)/tau` (for `tau = 0`: `p+ = p + dt v + dt^2/2 u`,
//! `v+ = v + dt u`), `eta = lambda p`, `u = K xi + lambda H p` (21), `xi+ = Phi xi + lambda
//! Gamma p` (the discrete (20)):
//! `M_d(lambda) = [[Ad + lambda Bd H Cp, Bd K], [lambda Gamma Cp, Phi]]`, realified as
//! `[[Re, -Im], [Im, Re]]` for complex lambda as `formation_core::closed_loop::modal_block`.
//! It is affine in (Phi, Gamma, K, H), so it is an [`AffineBlock`] like the continuous
//! `M(lambda)`, and its eigenvalues z are the sampled formation poles.
//!
//! **Parameters.** `Phi = I + dt F~`, `Gamma = dt G~` with (F~, G~, K, H) on the continuous
//! [`ParamSpace`] (an affine, one-to-one change of variables: every discrete controller is
//! reached, and the parameters keep the continuous design's scaling instead of the `1/dt`
//! sensitivity of `Phi` near `I`). Integral action: the fixed rows of (38) become
//! `xi_1+ = xi_1 + dt eta` (Phi rows `[I 0]`, Gamma rows `dt I`), the discrete form of (38) and
//! the exact ZOH of it; so `Phi = [[I, 0], [*, Phi~]]` has the eigenvalue 1 n times and the
//! others, `eig(Phi~)`, must lie strictly inside the unit disc (the gamma-average of the
//! controller states must decay, ARCHITECTURE.md), the discrete `non_integrator_abscissa`.
//!
//! **z-plane regions.** The continuous specification `S = {Re s <= sigma, |s| <= r,
//! damping >= zeta}` maps through `z = exp(s dt)`. The disc LMI of `lmi` (CCL (37)/(39),
//! scaled), `s^2 P - (A - cI)^T P (A - cI) > 0`, is exactly the Stein form of the disc
//! `D(c, s)` in the z-plane, so the same SDPs certify z-plane discs. `D(0, exp(sigma dt))` is
//! the exact image of `Re s < sigma`; a second disc `D(c, rho)`, `0 < c - rho`, is kept whose
//! intersection with the first maps into the damping sector and the bandwidth disc. Why its
//! boundary suffices: `ln` (principal branch) is analytic and one-to-one on the half-plane
//! `Re z > 0`, which holds the disc, so it maps the Jordan domain `D1 ∩ D2` conformally onto
//! the domain bounded by the image of its boundary curve (inside the principal strip
//! `|Im ln z| < pi/2`). `Re s = ln|z|/dt` and `|s| = |ln z|/dt` take their maxima over the
//! closed image on its boundary (maximum modulus), and so does the smallest damping
//! `-Re s/|s| = -cos(arg s)` (0 is not in the image because 1 is not in `D1`, and an interior
//! extremum of `arg` could be moved along the angular direction). The boundary is sampled
//! finely and each sample's figure is moved by a Lipschitz bound on the unsampled arc
//! (`|ds/dtheta| = R/(|z| dt)` on a circle of radius R), so the bounds hold for the whole
//! curve.
//!
//! **Synthesis.** Starts: the formation's initial controller and the continuous CCL result
//! (as configured) discretized exactly at `dt`, and pole-placement starts of the continuous
//! refinement. Then a refinement on the sampled poles directly ([`refine_discrete`], like
//! `refine`, pole-based): for a decay target d it minimises the largest normalised violation
//! of `Re s <= -d`, `damping(s) >= zeta`, `|s| <= 0.999 r` over `s = ln(z)/dt` of every
//! sampled formation pole z, and of `ln|eig(Phi~)|/dt <= -0.05`. The result is certified
//! ([`certify_discrete`]): one convex SDP in the P's alone for the two z discs fitted to the
//! poles ([`fit_region`]), re-checked by eigenvalues, Stein solutions as a fallback, as
//! `certify`. Certified decay = `ln(min(radius, c + rho))/dt`; certified damping and
//! bandwidth = the bounds of the image of `D1 ∩ D2`; the measured figures come from the poles.

use std::time::Instant;

use formation_core::config::{GainsMeta, RawZRegion};
use formation_core::linalg::{self, C64};
use formation_core::lti::{Controller, DiscreteController};
use formation_core::{Formation, FormationModel, Gains};
use nalgebra::DMatrix;
use serde::Serialize;

use crate::ccl::{self, Iteration};
use crate::error::{Result, SynthError};
use crate::lmi::{self, AffineBlock, ParamSpace, SdpBackend};
use crate::status::{CertMethod, PerPair, Stage, StopReason};

/// One sampled modal block to build: Laplacian eigenvalue, how often its poles occur, the
/// actuator lag (s, 0 = ideal plant) and a label for reports. A list of these is the set the
/// controller is designed and certified for (graphs x lags x modes).
#[derive(Debug, Clone, PartialEq)]
pub struct SampledMode {
    /// Laplacian eigenvalue (Im > 0 for a conjugate pair).
    pub lambda: C64,
    /// Multiplicity.
    pub multiplicity: usize,
    /// Actuator lag tau, s.
    pub lag: f64,
    /// Label.
    pub label: String,
}

/// The modes of `model` at every lag of `lags`.
pub fn modes(model: &FormationModel, lags: &[f64]) -> Vec<SampledMode> {
    let mut out = Vec::new();
    for &lag in lags {
        for m in &model.modes {
            out.push(SampledMode {
                lambda: m.lambda,
                multiplicity: m.multiplicity,
                lag,
                label: format!(
                    "lambda = {:.6}{:+.6}i (x{}), lag {lag} s",
                    m.lambda.re, m.lambda.im, m.multiplicity
                ),
            });
        }
    }
    out
}

/// The discrete controller of parameters `theta`: `Phi = I + dt F~`, `Gamma = dt G~`, K, H with
/// (F~, G~, K, H) = `space.controller(theta)` (module documentation).
pub fn to_discrete(space: &ParamSpace, theta: &[f64], dt: f64) -> DiscreteController {
    from_delta(&space.controller(theta), dt)
}

/// `Phi = I + dt F~`, `Gamma = dt G~`.
pub fn from_delta(c: &Controller, dt: f64) -> DiscreteController {
    let q = c.order();
    DiscreteController {
        phi: DMatrix::identity(q, q) + &c.f * dt,
        gamma: &c.g * dt,
        k: c.k.clone(),
        h: c.h.clone(),
        dt,
    }
}

/// The delta form (F~, G~, K, H) = ((Phi - I)/dt, Gamma/dt, K, H) of a discrete controller.
pub fn delta_form(d: &DiscreteController) -> Controller {
    let q = d.order();
    Controller {
        f: (&d.phi - DMatrix::identity(q, q)) / d.dt,
        g: &d.gamma / d.dt,
        k: d.k.clone(),
        h: d.h.clone(),
    }
}

/// Parameters of a discrete controller (its fixed integrator rows are ignored).
pub fn theta_of(space: &ParamSpace, d: &DiscreteController) -> Vec<f64> {
    space.theta(&delta_form(d))
}

/// Exact ZOH of the plant of one axis block, n axes: `(Ad, Bd)` of `(p, v)` (`lag == 0`) or
/// `(p, v, a)` with `a' = (u - a)/lag`.
pub fn plant_zoh(n: usize, lag: f64, dt: f64) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    let i = DMatrix::<f64>::identity(n, n);
    if lag == 0.0 {
        let mut ad = DMatrix::zeros(2 * n, 2 * n);
        ad.view_mut((0, 0), (n, n)).copy_from(&i);
        ad.view_mut((0, n), (n, n)).copy_from(&(&i * dt));
        ad.view_mut((n, n), (n, n)).copy_from(&i);
        let mut bd = DMatrix::zeros(2 * n, n);
        bd.view_mut((0, 0), (n, n))
            .copy_from(&(&i * (0.5 * dt * dt)));
        bd.view_mut((n, 0), (n, n)).copy_from(&(&i * dt));
        return Ok((ad, bd));
    }
    if !(lag.is_finite() && lag > 0.0) {
        return Err(SynthError::Spec(format!(
            "actuator lag must be finite and >= 0, got {lag}"
        )));
    }
    let mut a = DMatrix::zeros(3 * n, 3 * n);
    a.view_mut((0, n), (n, n)).copy_from(&i);
    a.view_mut((n, 2 * n), (n, n)).copy_from(&i);
    a.view_mut((2 * n, 2 * n), (n, n))
        .copy_from(&(&i * (-1.0 / lag)));
    let mut b = DMatrix::zeros(3 * n, n);
    b.view_mut((2 * n, 0), (n, n)).copy_from(&(&i / lag));
    Ok(formation_core::lti::zoh(&a, &b, dt)?)
}

/// The sampled modal block `M_d(lambda)` of a discrete controller with actuator lag `lag`
/// (module documentation), real (realified for complex lambda). Its eigenvalues are the
/// sampled formation poles z of that mode.
pub fn sampled_block(lambda: C64, d: &DiscreteController, lag: f64) -> Result<DMatrix<f64>> {
    let (n, q) = (d.dof(), d.order());
    let (ad, bd) = plant_zoh(n, lag, d.dt)?;
    let mp = ad.nrows();
    let size = mp + q;
    let build = |lam: f64, full: bool| {
        let mut m = DMatrix::zeros(size, size);
        if full {
            m.view_mut((0, 0), (mp, mp)).copy_from(&ad);
            m.view_mut((0, mp), (mp, q)).copy_from(&(&bd * &d.k));
            m.view_mut((mp, mp), (q, q)).copy_from(&d.phi);
        }
        let bh = &bd * (&d.h * lam);
        for i in 0..mp {
            for j in 0..n {
                m[(i, j)] += bh[(i, j)];
            }
        }
        let gp = &d.gamma * lam;
        for i in 0..q {
            for j in 0..n {
                m[(mp + i, j)] += gp[(i, j)];
            }
        }
        m
    };
    let re = build(lambda.re, true);
    Ok(if lambda.im == 0.0 {
        re
    } else {
        linalg::realify_parts(&re, &build(lambda.im, false))
    })
}

/// The sampled modal blocks of `modes` as affine functions of the parameters of `space`
/// (delta form at period `dt`).
pub fn sampled_blocks(
    modes: &[SampledMode],
    space: &ParamSpace,
    dt: f64,
) -> Result<Vec<AffineBlock>> {
    let mut out = Vec::with_capacity(modes.len());
    for m in modes {
        let f = |th: &[f64]| sampled_block(m.lambda, &to_discrete(space, th, dt), m.lag);
        let zero = vec![0.0; space.len()];
        let a0 = f(&zero)?;
        let mut ai = Vec::with_capacity(space.len());
        for k in 0..space.len() {
            let mut e = zero.clone();
            e[k] = 1.0;
            // the block is affine in theta: the difference is parameter k's linear term
            ai.push(f(&e)? - &a0);
        }
        out.push(AffineBlock {
            a0,
            ai,
            label: m.label.clone(),
        });
    }
    Ok(out)
}

/// Sampled poles z of the blocks at `theta`, with multiplicities.
pub fn block_poles_z(
    blocks: &[AffineBlock],
    modes: &[SampledMode],
    theta: &[f64],
) -> Result<Vec<C64>> {
    let mut out = Vec::new();
    for (b, m) in blocks.iter().zip(modes) {
        let ev = linalg::eigenvalues(&b.eval(theta))?;
        for _ in 0..m.multiplicity {
            out.extend_from_slice(&ev);
        }
    }
    linalg::sort_complex(&mut out);
    Ok(out)
}

/// `ln(z)/dt` of every pole (rad/s), sorted.
pub fn to_s(z: &[C64], dt: f64) -> Vec<C64> {
    let mut s: Vec<C64> = z.iter().map(|z| z.ln() / dt).collect();
    linalg::sort_complex(&mut s);
    s
}

/// The eigenvalues of Phi apart from the integrator(s): `eig(Phi~)` under the discrete
/// integral structure, else all of `eig(Phi)`. Returns the largest modulus (0 when Phi has only
/// the integrators). Must be < 1.
pub fn non_integrator_radius(d: &DiscreteController) -> Result<f64> {
    let (n, q) = (d.dof(), d.order());
    let ev = if d.has_integral_structure() {
        if q == n {
            return Ok(0.0);
        }
        linalg::eigenvalues(&d.phi.view((n, n), (q - n, q - n)).into_owned())?
    } else {
        linalg::eigenvalues(&d.phi)?
    };
    Ok(ev.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

// ------------------------------------------------------------------------------- z regions

/// A z-plane region `D(0, radius) ∩ D(c, rho)` at period `dt`: the sampled loop's poles are
/// certified inside it by the Stein LMIs of its two discs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ZRegion {
    /// Period, s.
    pub dt: f64,
    /// Radius of `D(0, radius)`.
    pub radius: f64,
    /// Centre of the second disc.
    pub c: f64,
    /// Radius of the second disc.
    pub rho: f64,
    /// An optional third disc `D(c3, rho3)` (same conditions): the region is the intersection
    /// of all the discs, each certified with `D(0, radius)` in its own Lyapunov pair. The
    /// fitted regions use the second disc for the damping floor and the third for the
    /// bandwidth.
    pub third: Option<(f64, f64)>,
}

/// Bounds of the image `ln(z)/dt` of a z region (module documentation: boundary sampling with
/// a Lipschitz margin, so they hold for the whole region).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ImageBounds {
    /// Upper bound of `Re s` (the certified decay when negative).
    pub max_real: f64,
    /// Lower bound of the damping `-Re s/|s|`.
    pub min_damping: f64,
    /// Upper bound of `|s|`.
    pub max_modulus: f64,
}

impl ZRegion {
    /// Checks `0 < c - rho`, `radius < 1`, finite values.
    pub fn new(dt: f64, radius: f64, c: f64, rho: f64) -> Result<Self> {
        let ok = [dt, radius, c, rho].iter().all(|x| x.is_finite())
            && dt > 0.0
            && radius > 0.0
            && radius < 1.0
            && rho > 0.0
            && c - rho > 0.0;
        if !ok {
            return Err(SynthError::Spec(format!(
                "invalid z region: dt {dt}, D(0, {radius}) ∩ D({c}, {rho}) (need 0 < radius < 1, 0 < c - rho)"
            )));
        }
        Ok(ZRegion {
            dt,
            radius,
            c,
            rho,
            third: None,
        })
    }

    /// With a third disc `D(c3, rho3)` (`0 < c3 - rho3`).
    pub fn with_third(mut self, c3: f64, rho3: f64) -> Result<Self> {
        ZRegion::new(self.dt, self.radius, c3, rho3)?;
        self.third = Some((c3, rho3));
        Ok(self)
    }

    /// Every disc `(centre, radius)`: `D(0, radius)`, `D(c, rho)`, the third.
    pub fn all_discs(&self) -> Vec<(f64, f64)> {
        let mut v = vec![(0.0, self.radius), (self.c, self.rho)];
        v.extend(self.third);
        v
    }

    /// The certificate's disc pairs: `[D(0, radius), D(c, rho)]` and, with a third disc,
    /// `[D(0, radius), D(c3, rho3)]`.
    pub fn pairs(&self) -> Vec<[(f64, f64); 2]> {
        let mut v = vec![[(0.0, self.radius), (self.c, self.rho)]];
        v.extend(self.third.map(|t| [(0.0, self.radius), t]));
        v
    }

    /// From a gains file's `design.z_region`.
    pub fn from_raw(r: &RawZRegion) -> Result<Self> {
        let z = ZRegion::new(r.dt, r.radius, r.c, r.rho)?;
        match r.third {
            Some([c3, rho3]) => z.with_third(c3, rho3),
            None => Ok(z),
        }
    }

    /// For a gains file.
    pub fn to_raw(&self) -> RawZRegion {
        RawZRegion {
            dt: self.dt,
            radius: self.radius,
            c: self.c,
            rho: self.rho,
            third: self.third.map(|(c, r)| [c, r]),
        }
    }

    /// Strictly inside every disc.
    pub fn contains(&self, z: C64) -> bool {
        self.all_discs()
            .iter()
            .all(|&(c, r)| (z - C64::new(c, 0.0)).norm() < r)
    }

    /// The certified decay: `max Re ln(z)/dt` over the region is at most
    /// `ln(min(radius, c + rho, c3 + rho3))/dt` (every disc is centred on the positive axis).
    pub fn certified_decay(&self) -> f64 {
        self.all_discs()
            .iter()
            .map(|&(c, r)| c + r)
            .fold(f64::INFINITY, f64::min)
            .ln()
            / self.dt
    }

    /// `D(0, radius) ∩ D(c, rho) [∩ D(c3, rho3)]`.
    pub fn describe(&self) -> String {
        self.all_discs()
            .iter()
            .map(|(c, r)| format!("D({c:.6}, {r:.6})"))
            .collect::<Vec<_>>()
            .join(" ∩ ")
    }

    /// Bounds of the image of the region with `samples` points on each circle (the vacuous
    /// `+inf`, `-inf`, `+inf` when the discs do not meet).
    pub fn image_bounds(&self, samples: usize) -> ImageBounds {
        let mut b = ImageBounds {
            max_real: f64::NEG_INFINITY,
            min_damping: f64::INFINITY,
            max_modulus: 0.0,
        };
        let h = std::f64::consts::TAU / samples as f64;
        let discs = self.all_discs();
        let mut count = 0usize;
        for (i, &(c, r)) in discs.iter().enumerate() {
            for k in 0..samples {
                let t = h * k as f64;
                let z = C64::new(c + r * t.cos(), r * t.sin());
                // the part of this circle on the region's boundary (inside the other discs,
                // with one step of slack so that the arc's ends are covered)
                let on_boundary = discs
                    .iter()
                    .enumerate()
                    .all(|(j, &(oc, or))| j == i || (z - C64::new(oc, 0.0)).norm() <= or + h * r);
                if !on_boundary {
                    continue;
                }
                count += 1;
                let zmin = z.norm() - h * r;
                if zmin <= 0.0 {
                    b.min_damping = f64::NEG_INFINITY;
                    b.max_real = f64::INFINITY;
                    b.max_modulus = f64::INFINITY;
                    return b;
                }
                let s = z.ln() / self.dt;
                // |s - s_k| on the unsampled arc next to the sample
                let e = h * r / (zmin * self.dt);
                let sm = s.norm();
                b.max_real = b.max_real.max(s.re + e);
                b.max_modulus = b.max_modulus.max(sm + e);
                let damp = if sm > e {
                    -s.re / sm - e / (sm - e)
                } else {
                    -1.0
                };
                b.min_damping = b.min_damping.min(damp);
            }
        }
        if count == 0 {
            // the discs do not meet: nothing to bound (and nothing a certificate could hold)
            return ImageBounds {
                max_real: f64::INFINITY,
                min_damping: f64::NEG_INFINITY,
                max_modulus: f64::INFINITY,
            };
        }
        b
    }
}

/// Samples per circle for the reported bounds (the Lipschitz margin is about
/// `2 pi R/(samples |z| dt |s|)`: 6e-4 in damping for the paper's case at 100 Hz).
pub const FINE_SAMPLES: usize = 1 << 16;
const COARSE_SAMPLES: usize = 2048;

/// The z region of the continuous specification: `D(0, exp(sigma dt))` and the disc
/// `D(c, rho)` of largest `rho` (c on a grid of `(0, 1)`, rho by bisection) such that the image
/// of their intersection has damping >= zeta and modulus <= r ([`ZRegion::image_bounds`]).
/// The family for the shaping loop, parameterised by sigma and zeta. None when no disc fits.
pub fn z_region_for(sigma: f64, zeta: f64, r: f64, dt: f64) -> Option<ZRegion> {
    let radius = (sigma * dt).exp();
    if !(radius < 1.0 && radius > 0.0) {
        return None;
    }
    let fits = |c: f64, rho: f64| {
        ZRegion::new(dt, radius, c, rho).ok().is_some_and(|z| {
            let b = z.image_bounds(COARSE_SAMPLES);
            b.min_damping >= zeta && b.max_modulus <= r
        })
    };
    let mut best: Option<(f64, f64)> = None;
    for k in 1..200 {
        let c = k as f64 / 200.0;
        // rho in (0, c): bisection on the largest rho that fits
        let (mut lo, mut hi) = (0.0, c);
        if !fits(c, 1e-6 * c) {
            continue;
        }
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if fits(c, mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        if lo > 0.0 && best.is_none_or(|(_, r0)| lo > r0) {
            best = Some((c, lo));
        }
    }
    best.and_then(|(c, rho)| ZRegion::new(dt, radius, c, rho).ok())
}

/// The region certified for a set of sampled poles: `D(0, radius)` just outside the largest
/// modulus (`radius = max|z| + 1e-4 (1 - max|z|)`, so the certified decay is within about
/// `1e-4 |ln max|z||/dt` of the measured one) and the disc `D(c, rho)` through the poles
/// (`rho = max|z - c| + 1e-4 (1 - max|z|)`) whose intersection with it has the largest
/// certified damping (c on a grid, then refined), and a third disc through the poles whose
/// intersection with `D(0, radius)` has the smallest bandwidth bound, kept when it tightens
/// the region's. None when the poles are not all inside the unit disc and the right
/// half-plane. (`r` is the specification's bandwidth, for the caller's verdict.)
pub fn fit_region(poles: &[C64], dt: f64, r: f64) -> Option<ZRegion> {
    let maxmod = poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
    if maxmod.is_nan() || maxmod >= 1.0 || poles.iter().any(|z| z.re <= 0.0) {
        return None;
    }
    let pad = 1e-4 * (1.0 - maxmod);
    let radius = maxmod + pad;
    let disc = |c: f64| {
        let rho = poles
            .iter()
            .map(|z| (z - C64::new(c, 0.0)).norm())
            .fold(0.0, f64::max)
            + pad;
        ZRegion::new(dt, radius, c, rho).ok()
    };
    let damping = |c: f64, samples: usize| {
        disc(c).map_or(f64::NEG_INFINITY, |z| z.image_bounds(samples).min_damping)
    };
    let bandwidth = |c: f64, samples: usize| {
        disc(c).map_or(f64::NEG_INFINITY, |z| -z.image_bounds(samples).max_modulus)
    };
    let c2 = best_centre(&damping)?;
    let c3 = best_centre(&bandwidth)?;
    let z2 = disc(c2)?;
    let z3 = disc(c3)?;
    let both = z2.with_third(z3.c, z3.rho).ok()?;
    // the third disc only when it tightens the bandwidth bound of the intersection
    let b2 = z2.image_bounds(COARSE_SAMPLES).max_modulus;
    let b23 = both.image_bounds(COARSE_SAMPLES).max_modulus;
    let _ = r;
    Some(if b23 < b2 { both } else { z2 })
}

/// The centre in (0, 1) maximising `score` (grid of 400, then golden section).
fn best_centre(score: &dyn Fn(f64, usize) -> f64) -> Option<f64> {
    let mut best = (f64::NEG_INFINITY, f64::NAN);
    for k in 1..400 {
        let c = k as f64 / 400.0;
        let s = score(c, COARSE_SAMPLES);
        if s > best.0 {
            best = (s, c);
        }
    }
    if !best.1.is_finite() {
        return None;
    }
    // golden-section refinement of c around the best grid point
    let (mut a, mut b) = (best.1 - 1.0 / 400.0, best.1 + 1.0 / 400.0);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..30 {
        let x1 = b - g * (b - a);
        let x2 = a + g * (b - a);
        if score(x1, COARSE_SAMPLES) >= score(x2, COARSE_SAMPLES) {
            b = x2;
        } else {
            a = x1;
        }
    }
    let c = 0.5 * (a + b);
    Some(if score(c, COARSE_SAMPLES) >= best.0 {
        c
    } else {
        best.1
    })
}

// ------------------------------------------------------------------------------ certificate

/// Verdict of the sampled-loop certificate.
#[derive(Debug, Clone, Serialize)]
pub struct DiscreteCertificate {
    /// The z region.
    pub region: ZRegion,
    /// Solver status of the certificate SDP, one per disc pair (printed `Solved+Solved`).
    pub sdp_status: PerPair<clarabel::solver::SolverStatus>,
    /// `sdp`, `stein` or `none` (as `certify::Certificate`), one per disc pair (printed
    /// `sdp+stein`).
    pub method: PerPair<CertMethod>,
    /// Smallest normalised eigenvalue of `P` and of the Stein forms (positive: they hold).
    pub min_eigenvalue: f64,
    /// Every sampled pole strictly inside the region.
    pub poles_inside: bool,
    /// Both checks passed.
    pub certified: bool,
    /// Certified decay `ln(min(radius, c + rho))/dt` (1/s).
    pub decay: f64,
    /// Certified damping floor and bandwidth of the region's image.
    pub image: ImageBounds,
}

/// Certifies that every eigenvalue of every sampled block lies in `region`: the SDP in the P's
/// alone for its two discs (`lmi::certificate_sdp_discs`), checked by eigenvalues
/// (`lmi::check_certificate_discs`), the Stein solutions as a fallback.
pub fn certify_discrete(
    mats: &[DMatrix<f64>],
    region: &ZRegion,
    poles: &[C64],
) -> DiscreteCertificate {
    let mut statuses = Vec::new();
    let mut methods = Vec::new();
    let mut worst = f64::INFINITY;
    for discs in region.pairs() {
        let (st, m, e) = certify_pair(mats, &discs);
        statuses.push(st);
        methods.push(m);
        worst = worst.min(e);
    }
    let (status, method, min_eig) = (PerPair(statuses), PerPair(methods), worst);
    let poles_inside = poles.iter().all(|z| region.contains(*z));
    DiscreteCertificate {
        region: *region,
        sdp_status: status,
        certified: min_eig > 0.0 && poles_inside && !method.0.contains(&CertMethod::None),
        method,
        min_eigenvalue: min_eig,
        poles_inside,
        decay: region.certified_decay(),
        image: region.image_bounds(FINE_SAMPLES),
    }
}

/// One disc pair: (SDP status, `sdp`/`stein`/`none`, smallest normalised eigenvalue).
fn certify_pair(
    mats: &[DMatrix<f64>],
    discs: &[(f64, f64); 2],
) -> (clarabel::solver::SolverStatus, CertMethod, f64) {
    let mut status = clarabel::solver::SolverStatus::Unsolved;
    let mut min_eig = f64::NEG_INFINITY;
    for margin in [1e-6, 1e-7, 1e-8] {
        let (st, ps) = lmi::certificate_sdp_discs(mats, discs, margin, false);
        status = st;
        min_eig = ps.as_ref().map_or(f64::NEG_INFINITY, |ps| {
            lmi::check_certificate_discs(mats, discs, ps)
        });
        if min_eig > 0.0 {
            return (status, CertMethod::Sdp, min_eig);
        }
    }
    // the Stein equations' solutions are certificates too, through the same eigenvalue check
    let ps: Option<Vec<[DMatrix<f64>; 2]>> = mats
        .iter()
        .map(|a| {
            Some([
                lmi::stein_solution(a, discs[0].0, discs[0].1)?,
                lmi::stein_solution(a, discs[1].0, discs[1].1)?,
            ])
        })
        .collect();
    if let Some(ps) = ps {
        let e = lmi::check_certificate_discs(mats, discs, &ps);
        if e > 0.0 {
            return (status, CertMethod::Stein, e);
        }
    }
    (status, CertMethod::None, min_eig)
}

// ------------------------------------------------------------------------------- refinement

/// Result of the refinement on the sampled poles.
#[derive(Debug, Clone)]
pub struct DiscreteRefine {
    /// Parameters reached (the best start when no target was met).
    pub theta: Vec<f64>,
    /// Largest decay target met with every constraint (None: none was).
    pub decay_met: Option<f64>,
    /// Objective evaluations.
    pub evaluations: usize,
    /// Why it stopped.
    pub stop_reason: StopReason,
    /// One entry per decay target tried.
    pub history: Vec<Iteration>,
}

/// Per-constraint normalised violations for decay target `d`, on `s = ln(z)/dt` of every
/// sampled pole: `Re s <= -d`, `damping >= zeta + 1e-4`, `|s| <= 0.999 r`, and
/// `ln|eig(Phi~)|/dt <= -0.05`. All negative: every constraint holds with margin.
#[allow(clippy::too_many_arguments)]
fn violations(
    space: &ParamSpace,
    blocks: &[AffineBlock],
    theta: &[f64],
    d: f64,
    zeta: f64,
    r: f64,
    dt: f64,
) -> Option<Vec<f64>> {
    let mut v = Vec::new();
    for b in blocks {
        for z in linalg::eigenvalues(&b.eval(theta)).ok()? {
            let s = z.ln() / dt;
            let m = s.norm();
            v.push((s.re + d) / d);
            v.push(zeta + 1e-4 - if m > 0.0 { -s.re / m } else { 0.0 });
            v.push((m - BANDWIDTH_FRACTION * r) / r);
        }
    }
    let rad = non_integrator_radius(&to_discrete(space, theta, dt)).ok()?;
    v.push((rad.ln() / dt + 0.05) / 10.0);
    v.iter().all(|x| x.is_finite()).then_some(v)
}

/// Bandwidth kept by the refinement, relative to r: `|ln z/dt| <= 0.999 r` (the specification
/// is `|s| <= r`; the continuous refinement keeps 0.98 r, which costs the sampled design about
/// 0.03 1/s of decay on the paper's case).
pub const BANDWIDTH_FRACTION: f64 = 0.999;

fn max_violation(v: &Option<Vec<f64>>) -> f64 {
    v.as_ref().map_or(f64::INFINITY, |v| {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    })
}

/// Pushes the dominant `Re ln(z)/dt` of the sampled loop left under the damping floor `zeta`
/// and the bandwidth `0.999 r`, from the best of `starts` (module documentation; the same
/// continuation as `refine`: +15 % after a success, bisection after a failure).
#[allow(clippy::too_many_arguments)]
pub fn refine_discrete(
    space: &ParamSpace,
    blocks: &[AffineBlock],
    modes: &[SampledMode],
    starts: &[Vec<f64>],
    dt: f64,
    zeta: f64,
    r: f64,
    max_iterations: usize,
    progress: ccl::Progress<'_>,
    t0: Instant,
) -> Result<DiscreteRefine> {
    let mut evals = 0usize;
    let search = |th0: &[f64], d: f64, evals: &mut usize| -> (Vec<f64>, f64) {
        // BFGS on theta scaled by its magnitudes (K and H are hundreds, Phi~ tens)
        let scale: Vec<f64> = th0.iter().map(|x| x.abs().max(1.0)).collect();
        let unscale =
            |y: &[f64]| -> Vec<f64> { y.iter().zip(&scale).map(|(a, b)| a * b).collect() };
        let exact =
            |y: &[f64]| max_violation(&violations(space, blocks, &unscale(y), d, zeta, r, dt));
        let th0: Vec<f64> = th0.iter().zip(&scale).map(|(a, b)| a / b).collect();
        let mut x = th0.to_vec();
        let mut best = (x.clone(), exact(&x));
        // two more temperatures than `refine`: the sampled optimum is sharper
        for tau in [0.05, 0.02, 0.008, 0.003, 0.001, 0.0003] {
            let mut count = 0usize;
            let mut f = |xx: &[f64]| {
                count += 1;
                violations(space, blocks, &unscale(xx), d, zeta, r, dt)
                    .map_or(f64::INFINITY, |v| crate::refine::soft_max(&v, tau))
            };
            let mut done = |xx: &[f64]| exact(xx) < -0.005;
            x = crate::refine::bfgs(&mut f, &x, 200, &mut done);
            *evals += count;
            let mv = exact(&x);
            if mv < best.1 {
                best = (x.clone(), mv);
            }
            if best.1 < -0.005 {
                break;
            }
        }
        // the smoothed BFGS stalls on the nonsmooth maximum where several constraints are
        // active together (decay, damping and bandwidth at the optimum): a Nelder-Mead polish
        // on the exact maximum violation from its best point, when it has not passed
        if best.1 >= -1e-4 {
            let mut f = |xx: &[f64]| exact(xx);
            let (x, fx) = nelder_mead(&mut f, &best.0, 0.02, 3000);
            *evals += 3000;
            if fx < best.1 {
                best = (x, fx);
            }
        }
        (unscale(&best.0), best.1)
    };
    if starts.is_empty() {
        return Err(SynthError::Spec("discrete refinement: no start".into()));
    }
    // first target: the best start's dominant decay (or a small one when it is unstable)
    let dom = |th: &[f64]| -> f64 {
        block_poles_z(blocks, modes, th)
            .map(|z| {
                z.iter()
                    .map(|z| z.ln().re / dt)
                    .fold(f64::NEG_INFINITY, f64::max)
            })
            .unwrap_or(f64::INFINITY)
    };
    let mut d = starts
        .iter()
        .map(|s| -dom(s))
        .fold(f64::NEG_INFINITY, f64::max)
        .max(0.05);
    let mut theta = starts[0].clone();
    let mut accepted_d: Option<f64> = None;
    let mut fail_hi: Option<f64> = None;
    let mut history = Vec::new();
    for k in 0..max_iterations.max(1) {
        let (th, v) = if accepted_d.is_none() {
            let mut best: Option<(Vec<f64>, f64)> = None;
            for st in starts {
                let cand = search(st, d, &mut evals);
                if best.as_ref().is_none_or(|b| cand.1 < b.1) {
                    best = Some(cand);
                }
            }
            best.expect("at least one start")
        } else {
            search(&theta, d, &mut evals)
        };
        let ok = v < -1e-4;
        if ok || accepted_d.is_none() && k == 0 {
            theta = th;
        }
        let s = to_s(&block_poles_z(blocks, modes, &theta)?, dt);
        let it = iteration(
            k + 1,
            Stage::RefineZ,
            r,
            ok,
            &s,
            t0,
            format!("decay target {d:.4}, violation {v:.3e}"),
        );
        progress(&it);
        history.push(it);
        if ok {
            accepted_d = Some(d);
            d = match fail_hi {
                Some(hi) => 0.5 * (d + hi),
                None => d * 1.15,
            };
        } else {
            fail_hi = Some(d);
            match accepted_d {
                Some(lo) => d = 0.5 * (lo + d),
                None => d *= 0.8,
            }
        }
        if let (Some(lo), Some(hi)) = (accepted_d, fail_hi) {
            if (hi - lo) / lo < 5e-4 {
                break;
            }
        }
        if accepted_d.is_none() && d < 1e-3 {
            break;
        }
    }
    let stop_reason = match (accepted_d, fail_hi) {
        (Some(lo), Some(hi)) => StopReason::DecayBracketed { lo, hi },
        (Some(_), None) => StopReason::StillImproving,
        _ => StopReason::NoSampledController { zeta },
    };
    Ok(DiscreteRefine {
        theta,
        decay_met: accepted_d,
        evaluations: evals,
        stop_reason,
        history,
    })
}

/// Nelder-Mead (standard coefficients 1, 2, 1/2, 1/2) minimising `f` from `x0` with an initial
/// simplex of relative step `step`, at most `max_evals` evaluations. Returns the best point.
fn nelder_mead(
    f: &mut dyn FnMut(&[f64]) -> f64,
    x0: &[f64],
    step: f64,
    max_evals: usize,
) -> (Vec<f64>, f64) {
    let n = x0.len();
    let mut pts: Vec<(Vec<f64>, f64)> = Vec::with_capacity(n + 1);
    pts.push((x0.to_vec(), f(x0)));
    for i in 0..n {
        let mut x = x0.to_vec();
        x[i] += step * x[i].abs().max(1.0);
        let fx = f(&x);
        pts.push((x, fx));
    }
    let mut evals = n + 1;
    let lin = |a: &[f64], b: &[f64], t: f64| -> Vec<f64> {
        a.iter().zip(b).map(|(x, y)| x + t * (y - x)).collect()
    };
    while evals < max_evals {
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
        let worst = pts[n].clone();
        let mut c = vec![0.0; n];
        for (x, _) in &pts[..n] {
            for (ci, xi) in c.iter_mut().zip(x) {
                *ci += xi / n as f64;
            }
        }
        // reflection, expansion, contraction, shrink
        let xr = lin(&c, &worst.0, -1.0);
        let fr = f(&xr);
        evals += 1;
        if fr < pts[0].1 {
            let xe = lin(&c, &worst.0, -2.0);
            let fe = f(&xe);
            evals += 1;
            pts[n] = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < pts[n - 1].1 {
            pts[n] = (xr, fr);
        } else {
            let xc = lin(&c, &worst.0, 0.5);
            let fc = f(&xc);
            evals += 1;
            if fc < worst.1 {
                pts[n] = (xc, fc);
            } else {
                let best = pts[0].0.clone();
                for p in pts.iter_mut().skip(1) {
                    p.0 = lin(&best, &p.0, 0.5);
                    p.1 = f(&p.0);
                }
                evals += n;
            }
        }
        let spread = pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max)
            - pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        if spread.abs() < 1e-12 {
            break;
        }
    }
    pts.sort_by(|a, b| a.1.total_cmp(&b.1));
    let b = pts.swap_remove(0);
    (b.0, b.1)
}

fn iteration(
    k: usize,
    stage: Stage,
    r: f64,
    accepted: bool,
    s: &[C64],
    t0: Instant,
    note: String,
) -> Iteration {
    let (dom, damp, maxm) = figures(s);
    Iteration {
        iteration: k,
        stage,
        region: [r, f64::NAN, f64::NAN],
        accepted,
        ccl_steps: 0,
        dominant_pole_real: dom,
        worst_damping: damp,
        max_modulus: maxm,
        poles: s.iter().map(|z| [z.re, z.im]).collect(),
        elapsed: t0.elapsed().as_secs_f64(),
        solver_notes: vec![note],
    }
}

/// (dominant real part, worst damping, largest modulus) of s-plane poles.
pub fn figures(s: &[C64]) -> (f64, f64, f64) {
    let dom = s.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
    let damp = s
        .iter()
        .map(|z| {
            if z.norm() > 0.0 {
                -z.re / z.norm()
            } else {
                0.0
            }
        })
        .fold(f64::INFINITY, f64::min);
    let maxm = s.iter().map(|z| z.norm()).fold(0.0, f64::max);
    (dom, damp, maxm)
}

// ---------------------------------------------------------------------------------- driver

/// Options of a discrete synthesis.
#[derive(Debug, Clone)]
pub struct DiscreteOptions {
    /// Design period, s (default: the formation's `sample_time`).
    pub dt: Option<f64>,
    /// Damping floor of the refinement (default: `synthesis.refine.min_damping`, else 0.5).
    pub min_damping: Option<f64>,
    /// Actuator lags the controller is designed and certified for (default `[0]`).
    pub lags: Vec<f64>,
    /// Run the continuous CCL first and use its result (discretized) as a start.
    pub ccl_start: bool,
}

impl Default for DiscreteOptions {
    fn default() -> Self {
        DiscreteOptions {
            dt: None,
            min_damping: None,
            lags: vec![0.0],
            ccl_start: true,
        }
    }
}

/// Everything a discrete synthesis produces.
#[derive(Debug, Clone)]
pub struct DiscreteOutput {
    /// The controller (design model: SISO for per-axis designs).
    pub controller: DiscreteController,
    /// Sampled formation poles z, with multiplicity.
    pub poles_z: Vec<C64>,
    /// The same as `ln(z)/dt`, rad/s.
    pub poles_s: Vec<C64>,
    /// Measured (dominant Re ln(z)/dt, worst damping, largest |ln z/dt|).
    pub measured: (f64, f64, f64),
    /// Largest |z|.
    pub max_abs_z: f64,
    /// eig(Phi).
    pub phi_eigenvalues: Vec<C64>,
    /// Largest |eig(Phi~)| (must be < 1).
    pub phi_radius: f64,
    /// The sampled-loop certificate.
    pub certificate: DiscreteCertificate,
    /// Refinement record.
    pub refine: DiscreteRefine,
    /// Damping floor asked of the refinement.
    pub min_damping: f64,
    /// Bandwidth r of the specification.
    pub r: f64,
    /// Lags designed for.
    pub lags: Vec<f64>,
    /// Notes on the starts (continuous CCL outcome).
    pub notes: Vec<String>,
    /// Wall time, s.
    pub seconds: f64,
}

/// Runs the discrete synthesis of `formation.synthesis` (module documentation).
pub fn synthesize_discrete(
    formation: &Formation,
    opts: &DiscreteOptions,
    backend: &mut dyn SdpBackend,
    progress: ccl::Progress<'_>,
) -> Result<DiscreteOutput> {
    let t0 = Instant::now();
    let spec = formation.synthesis.clone().ok_or_else(|| {
        SynthError::Spec(format!("{}: no `synthesis:` section", formation.source))
    })?;
    let initial = formation.initial_controller.clone().ok_or_else(|| {
        SynthError::Spec(format!("{}: no `initial_controller:`", formation.source))
    })?;
    let region0 = formation
        .region
        .ok_or_else(|| SynthError::Spec(format!("{}: no `region:`", formation.source)))?;
    let dt = opts.dt.unwrap_or(formation.sample_time);
    if !(dt.is_finite() && dt > 0.0) {
        return Err(SynthError::Spec(format!("--dt must be > 0, got {dt}")));
    }
    let zeta = opts
        .min_damping
        .or(spec.refine.as_ref().map(|r| r.min_damping))
        .unwrap_or(0.5);
    let n = lmi::design_dof(spec.design, formation.dof);
    let model = FormationModel::new(&formation.graph)?;
    let space = ParamSpace::new(n, initial.order(), spec.integral_action);
    // the set of plants of `synthesis.actuator_lags`, `graphs` and `robust` (crate::robust),
    // each distinct (lambda, lag) once; with none of those keys, the formation's modes at the
    // lags of `opts` (default the ideal plant)
    let set = crate::robust::BlockSet::from_formation(formation)?;
    let lags = if set.is_plain() {
        opts.lags.clone()
    } else {
        set.lags.clone()
    };
    let smodes: Vec<SampledMode> = if set.is_plain() {
        modes(&model, &lags)
    } else {
        set.specs
            .iter()
            .map(|b| SampledMode {
                lambda: b.lambda,
                multiplicity: b.multiplicity,
                lag: b.lag,
                label: b.label(&set),
            })
            .collect()
    };
    let blocks = sampled_blocks(&smodes, &space, dt)?;
    let mut notes = Vec::new();
    let max_it = spec
        .refine
        .as_ref()
        .map_or(spec.shaping.max_iterations, |r| r.max_iterations);
    let mut starts = vec![theta_of(&space, &initial.discretize(dt)?)];
    if opts.ccl_start {
        let cblocks = lmi::blocks(&model, &space, spec.formulation);
        match ccl::run_ccl(
            &model, &space, &cblocks, &spec, &initial, region0, backend, progress,
        ) {
            Ok(res) => {
                notes.push(format!(
                    "continuous CCL start: sigma {:.4} ({}), {} SDPs",
                    res.region.sigma(),
                    res.stop_reason,
                    res.stats.sdps
                ));
                starts.push(theta_of(&space, &res.controller.discretize(dt)?));
                // and the continuous refinement of it (pole-based, no SDP): the sampled loop
                // of the refined gains is the closest start to the discrete optimum at high
                // rates (it is unstable at low ones, and then loses to the others)
                let rr = crate::refine::refine(
                    &space,
                    &cblocks,
                    &res.controller,
                    res.region,
                    zeta,
                    max_it,
                    None,
                    progress,
                    t0,
                )?;
                if let Some((c, reg)) = rr.accepted {
                    notes.push(format!(
                        "continuous refinement start: sigma {:.4}",
                        reg.sigma()
                    ));
                    starts.push(theta_of(&space, &c.discretize(dt)?));
                }
            }
            Err(e) => notes.push(format!("continuous CCL start not used: {e}")),
        }
    }
    if n == 1 && initial.order() == 3 && spec.integral_action {
        for pattern in [[1.0, 1.5, 2.0, 2.5, 3.0], [1.0, 2.0, 4.0, 8.0, 16.0]] {
            let poles: Vec<C64> = pattern
                .iter()
                .enumerate()
                .map(|(k, p)| C64::new(-2.0 * p * (1.0 + 0.01 * k as f64), 0.0))
                .collect();
            if let Ok(c) = formation_core::lti::controller_from_poles(&poles, true, "refine") {
                starts.push(theta_of(&space, &c.discretize(dt)?));
            }
        }
    }
    let rr = refine_discrete(
        &space,
        &blocks,
        &smodes,
        &starts,
        dt,
        zeta,
        region0.r(),
        max_it,
        progress,
        t0,
    )?;
    let controller = to_discrete(&space, &rr.theta, dt);
    let poles_z = block_poles_z(&blocks, &smodes, &rr.theta)?;
    let poles_s = to_s(&poles_z, dt);
    let mats: Vec<DMatrix<f64>> = blocks.iter().map(|b| b.eval(&rr.theta)).collect();
    let block_z: Vec<C64> = mats
        .iter()
        .map(linalg::eigenvalues)
        .collect::<std::result::Result<Vec<_>, _>>()?
        .concat();
    let region = fit_region(&block_z, dt, region0.r()).ok_or_else(|| {
        SynthError::Spec(format!(
            "the sampled loop at dt = {dt} s is not stable (max |z| = {:.6}): no z region to certify",
            block_z.iter().map(|z| z.norm()).fold(0.0, f64::max)
        ))
    })?;
    let certificate = certify_discrete(&mats, &region, &block_z);
    let phi_radius = non_integrator_radius(&controller)?;
    Ok(DiscreteOutput {
        max_abs_z: poles_z.iter().map(|z| z.norm()).fold(0.0, f64::max),
        phi_eigenvalues: controller.poles()?,
        phi_radius,
        measured: figures(&poles_s),
        controller,
        poles_z,
        poles_s,
        certificate,
        refine: rr,
        min_damping: zeta,
        r: region0.r(),
        lags,
        notes,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// The gains file of a discrete design: `controller_discrete: {dt, Phi, Gamma, K, H}` and
/// `design:` metadata with the certified z region, the certified damping floor of its image
/// and the measured figures (`ln(z)/dt`).
pub fn gains_yaml(formation: &Formation, out: &DiscreteOutput) -> Result<String> {
    let mut stats = std::collections::BTreeMap::new();
    stats.insert("refine_evaluations".into(), out.refine.evaluations as f64);
    stats.insert("total_seconds".into(), (out.seconds * 1e4).round() / 1e4);
    stats.insert("certified_decay".into(), out.certificate.decay);
    stats.insert("max_abs_z".into(), out.max_abs_z);
    let cert = &out.certificate;
    let meta = GainsMeta {
        source: Some(format!(
            "synth_tool {} --discrete from {} (dt = {} s)",
            env!("CARGO_PKG_VERSION"),
            formation.source,
            out.controller.dt
        )),
        graph_fingerprint: Some(formation.graph.fingerprint()),
        design: Some(if out.controller.dof() == 1 && formation.dof > 1 {
            "per_axis".into()
        } else {
            "full".into()
        }),
        region: None,
        z_region: Some(cert.region.to_raw()),
        certified_damping: cert.certified.then_some(cert.image.min_damping),
        dominant_pole_real: Some(out.measured.0),
        worst_damping: Some(out.measured.1),
        max_modulus: Some(out.measured.2),
        certified: Some(cert.certified),
        statistics: stats,
        notes: Some(format!(
            "sampled-loop design; refinement: {}; {}",
            out.refine.stop_reason,
            out.notes.join("; ")
        )),
    };
    Ok(Gains::to_yaml_discrete(&out.controller, &meta)?)
}

/// One-line summary of a discrete design.
pub fn summary(out: &DiscreteOutput) -> String {
    let c = &out.certificate;
    format!(
        "discrete design at dt = {} s: certified decay {:.4} 1/s ({}), certified damping {:.3} and |ln z/dt| <= {:.2}; measured dominant {:.4}, damping {:.4}, max |ln z/dt| {:.2}, max |z| {:.6}, |eig(Phi~)| <= {:.6}; {:.2} s",
        out.controller.dt,
        c.decay,
        if c.certified { format!("certified by {}", c.method) } else { "NOT certified".into() },
        c.image.min_damping,
        c.image.max_modulus,
        out.measured.0,
        out.measured.1,
        out.measured.2,
        out.max_abs_z,
        out.phi_radius,
        out.seconds
    )
}

/// Markdown section of a discrete design for the report (certified and measured figures
/// separately).
pub fn markdown_section(out: &DiscreteOutput) -> String {
    use std::fmt::Write;
    let c = &out.certificate;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## Discrete-time design (dt = {} s)\n",
        out.controller.dt
    );
    let _ = writeln!(
        s,
        "Decision variables (Phi, Gamma, K, H) of the sampled loop; lags {:?} s; damping floor asked {}, bandwidth {}.\n",
        out.lags, out.min_damping, out.r
    );
    let _ = writeln!(s, "| figure | certified | measured |\n|---|---|---|");
    let _ = writeln!(
        s,
        "| dominant Re ln(z)/dt (1/s) | {:.4} | {:.4} |",
        c.decay, out.measured.0
    );
    let _ = writeln!(
        s,
        "| damping | {:.4} | {:.4} |",
        c.image.min_damping, out.measured.1
    );
    let _ = writeln!(
        s,
        "| max abs(ln z / dt) (rad/s) | {:.3} | {:.3} |",
        c.image.max_modulus, out.measured.2
    );
    let _ = writeln!(
        s,
        "\nz region {}: certificate {} ({}, min eigenvalue {:.3e}); max |z| {:.6}; |eig(Phi~)| <= {:.6}; {:.2} s.",
        c.region.describe(),
        if c.certified { "passed" } else { "FAILED" },
        c.method,
        c.min_eigenvalue,
        out.max_abs_z,
        out.phi_radius,
        out.seconds
    );
    s
}

// -------------------------------------------------------------------------------- analysis

/// Analysis of a discrete controller on a formation (`synth_tool analyze` with
/// `controller_discrete:` gains).
#[derive(Debug, Clone, Serialize)]
pub struct DiscreteAnalysis {
    /// Period, s.
    pub dt: f64,
    /// Sampled poles z `[re, im]`.
    pub poles_z: Vec<[f64; 2]>,
    /// The same as ln(z)/dt, rad/s.
    pub poles_s: Vec<[f64; 2]>,
    /// Largest |z|.
    pub max_abs_z: f64,
    /// Stable (every |z| < 1).
    pub stable: bool,
    /// Dominant Re ln(z)/dt.
    pub dominant_pole_real: f64,
    /// Worst damping of ln(z)/dt.
    pub worst_damping: f64,
    /// Largest |ln z/dt|.
    pub max_modulus: f64,
    /// eig(Phi) `[re, im]`.
    pub phi_eigenvalues: Vec<[f64; 2]>,
    /// Largest |eig(Phi~)|.
    pub phi_radius: f64,
    /// Whether the integrator rows `[I 0]`, `dt I` hold.
    pub integral_structure: bool,
    /// Every pole inside the z region of the gains (when they carry one).
    pub in_region: Option<bool>,
    /// Re-computed certificate for that region.
    pub certificate: Option<DiscreteCertificate>,
}

/// Poles and verdicts of a discrete controller; with `region`, re-certifies the sampled loop.
pub fn analyze_discrete(
    formation: &Formation,
    d: &DiscreteController,
    region: Option<&ZRegion>,
) -> Result<DiscreteAnalysis> {
    let model = FormationModel::new(&formation.graph)?;
    let smodes = modes(&model, &[0.0]);
    let mut mats = Vec::new();
    let mut z = Vec::new();
    let mut zb = Vec::new();
    for m in &smodes {
        let b = sampled_block(m.lambda, d, m.lag)?;
        let ev = linalg::eigenvalues(&b)?;
        for _ in 0..m.multiplicity {
            z.extend_from_slice(&ev);
        }
        zb.extend_from_slice(&ev);
        mats.push(b);
    }
    linalg::sort_complex(&mut z);
    let s = to_s(&z, d.dt);
    let (dom, damp, maxm) = figures(&s);
    let max_abs_z = z.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let pairs = |v: &[C64]| v.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>();
    Ok(DiscreteAnalysis {
        dt: d.dt,
        poles_z: pairs(&z),
        poles_s: pairs(&s),
        max_abs_z,
        stable: max_abs_z < 1.0,
        dominant_pole_real: dom,
        worst_damping: damp,
        max_modulus: maxm,
        phi_eigenvalues: pairs(&d.poles()?),
        phi_radius: non_integrator_radius(d)?,
        integral_structure: d.has_integral_structure(),
        in_region: region.map(|r| zb.iter().all(|z| r.contains(*z))),
        certificate: region.map(|r| certify_discrete(&mats, r, &zb)),
    })
}

/// Text form of [`DiscreteAnalysis`].
pub fn analysis_text(a: &DiscreteAnalysis) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "discrete controller, dt = {} s: sampled loop {} (max |z| = {:.6})",
        a.dt,
        if a.stable { "stable" } else { "UNSTABLE" },
        a.max_abs_z
    );
    let _ = writeln!(
        s,
        "  ln(z)/dt: dominant {:.4} 1/s, worst damping {:.4}, max modulus {:.3} rad/s",
        a.dominant_pole_real, a.worst_damping, a.max_modulus
    );
    let _ = writeln!(
        s,
        "  eig(Phi): {} (integrator rows {}; |eig(Phi~)| <= {:.6})",
        a.phi_eigenvalues
            .iter()
            .map(|p| format!("{:.6}{:+.6}i", p[0], p[1]))
            .collect::<Vec<_>>()
            .join(", "),
        if a.integral_structure {
            "[I 0], dt I"
        } else {
            "free"
        },
        a.phi_radius
    );
    let _ = writeln!(s, "  poles z -> ln(z)/dt (rad/s):");
    for (z, p) in a.poles_z.iter().zip(&a.poles_s) {
        let _ = writeln!(
            s,
            "    {:.8}{:+.8}i  ->  {:.4}{:+.4}i",
            z[0], z[1], p[0], p[1]
        );
    }
    if let Some(c) = &a.certificate {
        let _ = writeln!(
            s,
            "  z region of the gains {}: poles inside {}, certificate {} ({}); certified decay {:.4} 1/s, certified damping {:.4}, |ln z/dt| <= {:.3}",
            c.region.describe(),
            c.poles_inside,
            if c.certified { "passed" } else { "FAILED" },
            c.method,
            c.decay,
            c.image.min_damping,
            c.image.max_modulus
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> (Formation, Gains) {
        let dir = env!("CARGO_MANIFEST_DIR");
        let f = std::fs::read_to_string(format!("{dir}/../config/paper_case.yaml")).unwrap();
        let g = std::fs::read_to_string(format!("{dir}/../config/gains_paper.yaml")).unwrap();
        (
            Formation::from_yaml_str(&f, "paper_case.yaml").unwrap(),
            Gains::from_yaml_str(&g, "gains_paper.yaml").unwrap(),
        )
    }

    /// Without a lag the sampled block is `formation_core::sampled::delayed_block` with no delay
    /// (one definition of the sampled loop), and the affine blocks evaluate to it.
    #[test]
    fn sampled_blocks_are_the_runtime_loop_and_affine() {
        let (f, g) = paper();
        let c = g.continuous().unwrap();
        let model = FormationModel::new(&f.graph).unwrap();
        let dt = 0.01;
        let d = c.discretize(dt).unwrap();
        let space = ParamSpace::new(1, 3, true);
        let sm = modes(&model, &[0.0, 0.05]);
        let blocks = sampled_blocks(&sm, &space, dt).unwrap();
        let th = theta_of(&space, &d);
        for (m, b) in sm.iter().zip(&blocks) {
            let direct = sampled_block(m.lambda, &d, m.lag).unwrap();
            let affine = b.eval(&th);
            assert!((&direct - &affine).amax() < 1e-9, "{}", m.label);
            if m.lag == 0.0 {
                let rt = formation_core::sampled::delayed_block(m.lambda, c, dt, 0).unwrap();
                assert!((&direct - &rt).amax() < 1e-12, "{}", m.label);
            }
        }
        // the integrator rows are fixed exactly
        let back = to_discrete(&space, &th, dt);
        assert!(back.has_integral_structure());
        assert_eq!(back.phi[(0, 0)], 1.0);
        assert_eq!(back.gamma[(0, 0)], dt);
    }

    /// The lag block's poles tend to the ideal block's as tau -> 0, and a lag-block pole z
    /// satisfies the sampled characteristic equation of the lagged plant (checked against
    /// the continuous lag block at a small dt: ln(z)/dt near its poles).
    #[test]
    fn lag_block_matches_the_continuous_lag_block_at_small_dt() {
        let (f, g) = paper();
        let c = g.continuous().unwrap();
        let model = FormationModel::new(&f.graph).unwrap();
        let lam = model.modes[0].lambda;
        let dt = 1e-4;
        let d = c.discretize(dt).unwrap();
        let zs = linalg::eigenvalues(&sampled_block(lam, &d, 0.1).unwrap()).unwrap();
        let s = to_s(&zs, dt);
        let cont = linalg::eigenvalues(&formation_core::closed_loop::modal_block_lag(lam, c, 0.1))
            .unwrap();
        let e = crate::analysis::max_matching_distance(&cont, &s);
        assert!(e < 0.05, "{e}");
    }

    #[test]
    fn z_region_family_maps_inside_the_specification() {
        let dt = 0.01;
        let z = z_region_for(-2.0, 0.5, 28.0, dt).expect("a disc fits");
        let b = z.image_bounds(FINE_SAMPLES);
        assert!(b.max_real <= -2.0 + 1e-9, "{b:?}");
        assert!(b.min_damping >= 0.5 - 1e-9, "{b:?}");
        assert!(b.max_modulus <= 28.0 + 1e-9, "{b:?}");
        // independent check: random interior points map inside the specification
        let mut seed = 1u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut inside = 0;
        for _ in 0..20000 {
            let zz = C64::new(
                z.c + z.rho * (2.0 * rnd() - 1.0),
                z.rho * (2.0 * rnd() - 1.0),
            );
            if !z.contains(zz) {
                continue;
            }
            inside += 1;
            let s = zz.ln() / dt;
            assert!(
                s.re <= -2.0 && -s.re / s.norm() >= 0.5 && s.norm() <= 28.0,
                "{zz} -> {s}"
            );
        }
        assert!(inside > 1000);
        // an impossible specification has no disc
        assert!(z_region_for(-30.0, 0.5, 28.0, dt).is_none());
    }

    #[test]
    fn fitted_region_holds_the_poles_and_bounds_their_figures() {
        let dt = 0.01;
        let s = [
            C64::new(-2.0, 3.0),
            C64::new(-2.0, -3.0),
            C64::new(-10.0, 5.0),
            C64::new(-10.0, -5.0),
            C64::new(-20.0, 0.0),
        ];
        let z: Vec<C64> = s.iter().map(|s| (s * dt).exp()).collect();
        let reg = fit_region(&z, dt, 28.0).unwrap();
        assert!(z.iter().all(|p| reg.contains(*p)));
        let b = reg.image_bounds(FINE_SAMPLES);
        let (dom, damp, maxm) = figures(&s);
        assert!(reg.certified_decay() >= dom && reg.certified_decay() < dom + 0.01);
        assert!(b.min_damping <= damp && b.max_modulus >= maxm, "{b:?}");
        assert!(b.min_damping > 0.0, "{b:?}");
    }

    #[test]
    fn discrete_certificate_accepts_inside_and_rejects_outside() {
        let (f, g) = paper();
        let model = FormationModel::new(&f.graph).unwrap();
        let d = g.continuous().unwrap().discretize(0.01).unwrap();
        let mats: Vec<_> = model
            .modes
            .iter()
            .map(|m| sampled_block(m.lambda, &d, 0.0).unwrap())
            .collect();
        let z: Vec<C64> = mats
            .iter()
            .flat_map(|m| linalg::eigenvalues(m).unwrap())
            .collect();
        let reg = fit_region(&z, 0.01, 28.0).unwrap();
        let cert = certify_discrete(&mats, &reg, &z);
        assert!(cert.certified, "{cert:?}");
        // README: the paper's gains at 100 Hz have dominant ln(z)/dt -0.594
        assert!((cert.decay + 0.594).abs() < 2e-3, "{}", cert.decay);
        // a disc that misses the dominant pole: refused
        let maxmod = z.iter().map(|z| z.norm()).fold(0.0, f64::max);
        let tight = ZRegion::new(0.01, maxmod - 1e-4, reg.c, reg.rho).unwrap();
        let cert = certify_discrete(&mats, &tight, &z);
        assert!(!cert.certified && !cert.poles_inside, "{cert:?}");
    }
}
