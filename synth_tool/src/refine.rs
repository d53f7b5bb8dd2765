//! Refinement beyond the paper: push the dominant pole left under a damping floor and the
//! bandwidth bound r.
//!
//! A nonsmooth optimisation over (F, G, K, H) on the poles alone, in the spirit of HIFOO: for a
//! decay target `d` it minimises the largest normalised violation of `Re z <= -d`,
//! `damping(z) >= zeta`, `|z| <= 0.98 r` over every formation pole `z`, and of
//! `max Re eig(F~) <= -0.05` (eig(F) apart from the integrator, ARCHITECTURE.md). The
//! minimiser is BFGS on a smooth maximum (log-sum-exp, temperature lowered in rounds) with
//! central-difference gradients; each evaluation is N-1 eigenvalue problems of size 2n+q, cheap
//! at any N. A continuation grows `d` by 15 % after a success and bisects after a failure.
//! Several starts are tried (the CCL result and, for the SISO order-3 integral structure,
//! pole-placement controllers of a few single-agent pole patterns).
//!
//! The result is certified like any other gains: the region `D(0, r) ∩ D(qc, rho)` with the
//! disc through the dominant pole, `qc` far enough left that `sigma = qc + rho` is within 1 % of
//! the dominant real part, proved by the LMIs in the Lyapunov matrices alone (`certify`). The
//! damping floor is a property of the computed poles, reported beside the region.
//!
//! For discs inside the damping sector, `D(-a, s a)` with `s = sqrt(1 - zeta^2)`: a pole
//! `z = x + iy` lies in it iff `zeta^2 a^2 + 2 x a + |z|^2 <= 0`, i.e. `a` in `[a_lo, a_hi]`;
//! `best_disc` gives the decay such discs certify for a set of poles.

use std::time::Instant;

use formation_core::linalg::C64;
use formation_core::{Controller, Region};

use crate::ccl::{self, Iteration};
use crate::error::Result;
use crate::lmi::{AffineBlock, FeedthroughBound, ParamSpace};
use crate::status::{Stage, StopReason};

/// Result of the refinement.
#[derive(Debug, Clone)]
pub struct RefineResult {
    /// Controller and the region it fits (with a safety margin), if better than the start.
    pub accepted: Option<(Controller, Region)>,
    /// Certified sigma before and after.
    pub sigma_before: f64,
    /// After.
    pub sigma_after: f64,
    /// Objective evaluations (each N-1 small eigenvalue problems).
    pub evaluations: usize,
    /// CCL counters of the refinement.
    pub stats: ccl::Stats,
    /// Why it stopped.
    pub stop_reason: StopReason,
    /// History entries (one per restart).
    pub history: Vec<Iteration>,
    /// Seconds.
    pub seconds: f64,
}

/// Interval `[a_lo, a_hi]` of disc parameters holding `z` for floor `zeta`, or None.
fn interval(z: C64, zeta: f64) -> Option<(f64, f64)> {
    let x = z.re;
    let m2 = z.norm_sqr();
    let z2 = zeta * zeta;
    if x >= 0.0 {
        return None;
    }
    let disc = x * x - z2 * m2;
    if disc < 0.0 {
        return None;
    }
    let sq = disc.sqrt();
    if z2 == 0.0 {
        return Some((m2 / (-2.0 * x), f64::INFINITY));
    }
    Some(((-x - sq) / z2, (-x + sq) / z2))
}

/// `[max a_lo, min a_hi]` over the poles: the disc parameters whose disc holds every pole
/// (None when empty or when a pole's damping is below the floor).
pub fn disc_interval(poles: &[C64], zeta: f64) -> Option<(f64, f64)> {
    let mut lo: f64 = 0.0;
    let mut hi = f64::INFINITY;
    for z in poles {
        let (l, h) = interval(*z, zeta)?;
        lo = lo.max(l);
        hi = hi.min(h);
    }
    (lo < hi && hi.is_finite()).then_some((lo, hi))
}

/// Best disc parameter `a` for poles (None when no disc of the family holds them all).
pub fn best_disc(poles: &[C64], zeta: f64) -> Option<f64> {
    disc_interval(poles, zeta).map(|(_, hi)| hi)
}

/// Per-constraint normalised violations for decay target `d`: `Re z <= -d`,
/// `damping(z) >= zeta + 1e-3`, `|z| <= 0.98 r` for every pole, and `max Re eig(F~) <= -0.05`.
/// With `synthesis.max_feedthrough: h`, also `|H| <= 0.999 h` (normalised by h).
/// All negative means every constraint holds with margin.
fn violations(
    space: &ParamSpace,
    blocks: &[AffineBlock],
    theta: &[f64],
    d: f64,
    zeta: f64,
    r: f64,
    bound: Option<&FeedthroughBound>,
) -> Option<Vec<f64>> {
    let poles = ccl::block_poles(blocks, theta).ok()?;
    let mut v = Vec::with_capacity(3 * poles.len() + 1);
    for z in &poles {
        let m = z.norm();
        v.push((z.re + d) / d);
        v.push(zeta + 1e-3 - if m > 0.0 { -z.re / m } else { 0.0 });
        v.push((m - 0.98 * r) / r);
    }
    let c = space.controller(theta);
    let fab = formation_core::poles::non_integrator_abscissa(&c).ok()?;
    v.push((fab + 0.05) / 10.0);
    if let Some(b) = bound {
        v.push((b.excess(theta) + 1e-3 * b.h) / b.h);
    }
    v.iter().all(|x| x.is_finite()).then_some(v)
}

fn max_violation(v: &Option<Vec<f64>>) -> f64 {
    v.as_ref().map_or(f64::INFINITY, |v| {
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
    })
}

/// Smooth maximum `tau log sum exp(v / tau)` (>= max v, within tau ln(len)).
pub(crate) fn soft_max(v: &[f64], tau: f64) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    m + tau * v.iter().map(|x| ((x - m) / tau).exp()).sum::<f64>().ln()
}

/// BFGS with central finite-difference gradients and a backtracking line search on a smooth
/// function; stops after `max_iter` iterations or when `done(x)` holds.
pub(crate) fn bfgs(
    f: &mut dyn FnMut(&[f64]) -> f64,
    x0: &[f64],
    max_iter: usize,
    done: &mut dyn FnMut(&[f64]) -> bool,
) -> Vec<f64> {
    let n = x0.len();
    let grad = |f: &mut dyn FnMut(&[f64]) -> f64, x: &[f64]| -> Vec<f64> {
        let mut g = vec![0.0; n];
        let mut xp = x.to_vec();
        for i in 0..n {
            let h = 1e-6 * x[i].abs().max(1.0);
            xp[i] = x[i] + h;
            let fp = f(&xp);
            xp[i] = x[i] - h;
            let fm = f(&xp);
            xp[i] = x[i];
            g[i] = (fp - fm) / (2.0 * h);
        }
        g
    };
    let mut x = x0.to_vec();
    let mut fx = f(&x);
    let mut g = grad(f, &x);
    let mut hinv = nalgebra::DMatrix::<f64>::identity(n, n);
    for _ in 0..max_iter {
        if done(&x) || !fx.is_finite() || g.iter().any(|v| !v.is_finite()) {
            break;
        }
        let gv = nalgebra::DVector::from_column_slice(&g);
        let mut d = -(&hinv * &gv);
        if d.dot(&gv) >= 0.0 {
            hinv = nalgebra::DMatrix::identity(n, n);
            d = -gv.clone();
        }
        let slope = d.dot(&gv);
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..30 {
            let xt: Vec<f64> = x.iter().zip(d.iter()).map(|(a, b)| a + t * b).collect();
            let ft = f(&xt);
            if ft.is_finite() && ft <= fx + 1e-4 * t * slope {
                accepted = Some((xt, ft));
                break;
            }
            t *= 0.5;
        }
        let Some((xn, fnew)) = accepted else { break };
        let gn = grad(f, &xn);
        let sv = nalgebra::DVector::from_iterator(n, xn.iter().zip(x.iter()).map(|(a, b)| a - b));
        let yv = nalgebra::DVector::from_iterator(n, gn.iter().zip(g.iter()).map(|(a, b)| a - b));
        let sy = sv.dot(&yv);
        if sy > 1e-12 {
            let rho = 1.0 / sy;
            let i = nalgebra::DMatrix::<f64>::identity(n, n);
            let left = &i - &sv * yv.transpose() * rho;
            let right = &i - &yv * sv.transpose() * rho;
            hinv = &left * &hinv * &right + &sv * sv.transpose() * rho;
        }
        let improvement = fx - fnew;
        x = xn;
        fx = fnew;
        g = gn;
        if improvement.abs() < 1e-12 * (1.0 + fx.abs()) {
            break;
        }
    }
    x
}

/// Runs the refinement from `start` (whose poles lie in `region`) with damping floor `zeta`,
/// keeping `region.r()` and, when given, `|H| <= max_feedthrough`.
#[allow(clippy::too_many_arguments)]
pub fn refine(
    space: &ParamSpace,
    blocks: &[AffineBlock],
    start: &Controller,
    region: Region,
    zeta: f64,
    max_iterations: usize,
    max_feedthrough: Option<f64>,
    progress: ccl::Progress<'_>,
    t0: Instant,
) -> Result<RefineResult> {
    let bound = max_feedthrough.map(|h| FeedthroughBound::new(space, h));
    let bound = bound.as_ref();
    let t1 = Instant::now();
    let r = region.r();
    let theta0 = space.theta(start);
    let poles0 = ccl::block_poles(blocks, &theta0)?;
    let dom0 = poles0
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max);
    let sigma_before = region.sigma();
    let mut evals = 0usize;
    // minimise the smooth maximum of the violations at decay target d from theta
    let search = |th0: &[f64], d: f64, evals: &mut usize| -> (Vec<f64>, f64) {
        let exact = |x: &[f64]| max_violation(&violations(space, blocks, x, d, zeta, r, bound));
        let mut x = th0.to_vec();
        let mut best = (x.clone(), exact(&x));
        for tau in [0.05, 0.02, 0.008, 0.003] {
            let mut count = 0usize;
            let mut f = |xx: &[f64]| {
                count += 1;
                violations(space, blocks, xx, d, zeta, r, bound)
                    .map_or(f64::INFINITY, |v| soft_max(&v, tau))
            };
            let mut done = |xx: &[f64]| exact(xx) < -0.005;
            x = bfgs(&mut f, &x, 200, &mut done);
            *evals += count;
            let mv = exact(&x);
            if mv < best.1 {
                best = (x.clone(), mv);
            }
            if best.1 < -0.005 {
                break;
            }
        }
        best
    };
    // starts
    let mut starts = vec![theta0.clone()];
    if space.n == 1 && space.q == 3 && space.integral {
        for pattern in [
            [1.0, 1.0, 1.0, 1.0, 1.0],
            [1.0, 1.5, 2.0, 2.5, 3.0],
            [1.0, 2.0, 4.0, 8.0, 16.0],
        ] {
            let poles: Vec<C64> = pattern
                .iter()
                .enumerate()
                .map(|(k, p)| C64::new(-2.0 * p * (1.0 + 0.01 * k as f64), 0.0))
                .collect();
            if let Ok(c) = formation_core::lti::controller_from_poles(&poles, true, "refine") {
                starts.push(space.theta(&c));
            }
        }
    }
    // the first decay target: what the CCL result already has
    let mut d = (-dom0).max(1e-3);
    let mut theta = theta0.clone();
    let mut accepted_d: Option<f64> = None;
    let mut fail_hi: Option<f64> = None;
    let mut history = Vec::new();
    for k in 0..max_iterations.max(1) {
        let (th, v) = if accepted_d.is_none() {
            // until the floor holds, try every start at this target and keep the best
            let mut best: Option<(Vec<f64>, f64)> = None;
            for st in &starts {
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
        if ok {
            theta = th;
        }
        let poles = ccl::block_poles(blocks, &theta)?;
        let c = space.controller(&theta);
        let pa = formation_core::PoleAnalysis::new(poles.clone(), &c)?;
        let it = Iteration {
            iteration: k + 1,
            stage: Stage::Refine,
            region: [r, f64::NAN, f64::NAN],
            accepted: ok,
            ccl_steps: 0,
            dominant_pole_real: pa.dominant_pole_real,
            worst_damping: pa.worst_damping,
            max_modulus: pa.max_modulus,
            poles: poles.iter().map(|z| [z.re, z.im]).collect(),
            elapsed: t0.elapsed().as_secs_f64(),
            solver_notes: vec![format!("decay target {d:.4}, violation {v:.3e}")],
        };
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
            if (hi - lo) / lo < 2e-3 {
                break;
            }
        }
        if accepted_d.is_none() && d < 1e-3 {
            break;
        }
    }
    let accepted = accepted_d.and_then(|_| {
        let c = space.controller(&theta);
        let poles = ccl::block_poles(blocks, &theta).ok()?;
        // The disc D(qc, rho) through the dominant pole: sigma(qc) = qc + max |z - qc| tends to
        // the dominant real part as |qc| grows (the disc flattens into a half-plane); pick the
        // smallest |qc| (best conditioned LMI) whose sigma is within 1 % of it, capped at 100 r;
        // rho backs off by 1e-3 |dominant| so that a certificate with margin exists.
        let dom = poles.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        let ymax2 = poles.iter().map(|z| z.im * z.im).fold(0.0, f64::max);
        let qc = -(ymax2 / (0.02 * dom.abs().max(1e-6))).clamp(1.07 * r, 100.0 * r);
        let rho = poles
            .iter()
            .map(|z| (z - C64::new(qc, 0.0)).norm())
            .fold(0.0, f64::max)
            + 1e-3 * dom.abs();
        let reg = Region::new(r, qc, rho, "refine", "region").ok()?;
        (reg.sigma() < sigma_before).then_some((c, reg))
    });
    let sigma_after = accepted
        .as_ref()
        .map_or(sigma_before, |(_, reg)| reg.sigma());
    let stop_reason = match (accepted_d, fail_hi) {
        (Some(lo), Some(hi)) => StopReason::DecayBracketed { lo, hi },
        (Some(_), None) => StopReason::StillImproving,
        _ => StopReason::NoController { zeta },
    };
    Ok(RefineResult {
        accepted,
        sigma_before,
        sigma_after,
        evaluations: evals,
        stats: ccl::Stats::default(),
        stop_reason,
        history,
        seconds: t1.elapsed().as_secs_f64(),
    })
}

/// Result of the pole-based search for a stabilising controller ([`stabilise`]).
#[derive(Debug, Clone)]
pub struct Stabilised {
    /// Best controller found (stabilising when `stable`).
    pub controller: Controller,
    /// Every formation pole with `Re z < -0.01 s` and `max Re eig(F~) < -0.05`, `s` the scale
    /// of the start (see [`stabilise`]).
    pub stable: bool,
    /// Largest normalised violation at the end (negative: `stable`).
    pub violation: f64,
    /// Objective evaluations.
    pub evaluations: usize,
    /// Seconds.
    pub seconds: f64,
}

/// Normalised violations of stability: `Re z / s + 0.01` for every formation pole,
/// `(|z| - 0.98 r) / r` (the bandwidth bound), and `(max Re eig(F~) + 0.05) / s`.
fn stability_violations(
    space: &ParamSpace,
    blocks: &[AffineBlock],
    theta: &[f64],
    s: f64,
    r: f64,
) -> Option<Vec<f64>> {
    let poles = ccl::block_poles(blocks, theta).ok()?;
    let mut v = Vec::with_capacity(2 * poles.len() + 1);
    for z in &poles {
        v.push(z.re / s + 0.01);
        v.push((z.norm() - 0.98 * r) / r);
    }
    let fab = formation_core::poles::non_integrator_abscissa(&space.controller(theta)).ok()?;
    v.push((fab + 0.05) / s);
    v.iter().all(|x| x.is_finite()).then_some(v)
}

/// Pole-based search for a stabilising controller, the refinement's machinery with the decay
/// target replaced by stability: BFGS on the smooth maximum (log-sum-exp, temperatures
/// lowered in rounds) of [`stability_violations`], i.e. it minimises the largest real part of
/// the formation poles and of eig(F~) (scaled by `s = max(1, max |z|)` at `start`) while
/// keeping `|z| <= 0.98 r`, and stops as soon as every formation pole has `Re z < -0.01 s` and
/// `max Re eig(F~) < -0.05`. Starts: `start`, then (SISO order 3 with integral structure)
/// the refinement's pole-placement controllers. The result is data: `stable` says whether it
/// succeeded.
pub fn stabilise(
    space: &ParamSpace,
    blocks: &[AffineBlock],
    start: &Controller,
    r: f64,
) -> Result<Stabilised> {
    let t1 = Instant::now();
    let theta0 = space.theta(start);
    let poles0 = ccl::block_poles(blocks, &theta0)?;
    let s = poles0.iter().map(|z| z.norm()).fold(1.0, f64::max);
    let r = r.max(1.05 * poles0.iter().map(|z| z.norm()).fold(0.0, f64::max));
    let exact = |x: &[f64]| max_violation(&stability_violations(space, blocks, x, s, r));
    let mut starts = vec![theta0.clone()];
    if space.n == 1 && space.q == 3 && space.integral {
        for pattern in [[1.0, 1.5, 2.0, 2.5, 3.0], [1.0, 1.0, 1.0, 1.0, 1.0]] {
            let poles: Vec<C64> = pattern
                .iter()
                .enumerate()
                .map(|(k, p)| C64::new(-0.5 * p * (1.0 + 0.01 * k as f64), 0.0))
                .collect();
            if let Ok(c) = formation_core::lti::controller_from_poles(&poles, true, "stabilise") {
                starts.push(space.theta(&c));
            }
        }
    }
    let mut evals = 0usize;
    let mut best = (theta0.clone(), exact(&theta0));
    for st in &starts {
        let mut x = st.clone();
        for tau in [0.05, 0.02, 0.008, 0.003] {
            let mut count = 0usize;
            let mut f = |xx: &[f64]| {
                count += 1;
                stability_violations(space, blocks, xx, s, r)
                    .map_or(f64::INFINITY, |v| soft_max(&v, tau))
            };
            let mut done = |xx: &[f64]| exact(xx) < 0.0;
            x = bfgs(&mut f, &x, 300, &mut done);
            evals += count;
            let mv = exact(&x);
            if mv < best.1 {
                best = (x.clone(), mv);
            }
            if best.1 < 0.0 {
                break;
            }
        }
        if best.1 < 0.0 {
            break;
        }
    }
    Ok(Stabilised {
        controller: space.controller(&best.0),
        stable: best.1 < 0.0,
        violation: best.1,
        evaluations: evals,
        seconds: t1.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_disc_of_a_real_pole_touches_it() {
        // a real pole at -2 with zeta = 0.5: the best disc's right end is -2
        let a = best_disc(&[C64::new(-2.0, 0.0)], 0.5).unwrap();
        let s = (1.0f64 - 0.25).sqrt();
        assert!((-(1.0 - s) * a + 2.0).abs() < 1e-12);
        // a pole with damping below the floor has no disc
        assert!(best_disc(&[C64::new(-1.0, 3.0)], 0.5).is_none());
    }
}
