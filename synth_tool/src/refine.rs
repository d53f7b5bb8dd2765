//! Refinement beyond the paper: best certified decay under a damping floor and the bandwidth
//! bound r.
//!
//! For a damping floor `zeta` the disc family `D(-a, s a)`, `s = sqrt(1 - zeta^2)`, lies in the
//! sector of damping `zeta`, and its decay bound is `sigma = -(1 - s) a`. A pole `z = x + iy`
//! lies in `D(-a, s a)` iff `zeta^2 a^2 + 2 x a + |z|^2 <= 0`, i.e. `a` in
//! `[a_lo(z), a_hi(z)]` (real roots exist iff the pole's damping is >= zeta). All poles fit one
//! disc iff `max a_lo <= min a_hi`, and the best certified decay uses `a = min a_hi`.
//!
//! The refinement is a nonsmooth optimisation over (F, G, K, H) on the poles alone, in the
//! spirit of HIFOO: for a disc parameter `a` it minimises the largest normalised violation of
//! `|z + a| <= s a`, `|z| <= r` and the stability of eig(F) apart from the integrator
//! (Nelder-Mead with restarts: each evaluation is N-1 eigenvalue problems of size 2n+q, cheap at
//! any N), and a continuation grows `a` while that succeeds (bisection on failure). Whatever it
//! finds is then certified by the convex SDP in the P's alone (`certify`).

use std::time::Instant;

use formation_core::linalg::C64;
use formation_core::{Controller, Region};

use crate::ccl::{self, Iteration};
use crate::error::Result;
use crate::lmi::{AffineBlock, ParamSpace};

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
    pub stop_reason: String,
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
    let mut lo: f64 = 0.0;
    let mut hi = f64::INFINITY;
    for z in poles {
        let (l, h) = interval(*z, zeta)?;
        lo = lo.max(l);
        hi = hi.min(h);
    }
    (lo <= hi && hi.is_finite()).then_some(hi)
}

fn nelder_mead(
    f: &mut dyn FnMut(&[f64]) -> f64,
    x0: &[f64],
    scale: &[f64],
    max_evals: usize,
) -> (Vec<f64>, f64) {
    let n = x0.len();
    let mut simplex: Vec<Vec<f64>> = vec![x0.to_vec()];
    for i in 0..n {
        let mut x = x0.to_vec();
        x[i] += scale[i];
        simplex.push(x);
    }
    let mut vals: Vec<f64> = simplex.iter().map(|x| f(x)).collect();
    let mut evals = n + 1;
    while evals < max_evals {
        let mut idx: Vec<usize> = (0..=n).collect();
        idx.sort_by(|&a, &b| vals[a].total_cmp(&vals[b]));
        simplex = idx.iter().map(|&i| simplex[i].clone()).collect();
        vals = idx.iter().map(|&i| vals[i]).collect();
        if (vals[n] - vals[0]).abs() < 1e-10 * (1.0 + vals[0].abs()) {
            break;
        }
        let centroid: Vec<f64> = (0..n)
            .map(|j| simplex[..n].iter().map(|x| x[j]).sum::<f64>() / n as f64)
            .collect();
        let lerp = |t: f64| -> Vec<f64> {
            (0..n)
                .map(|j| centroid[j] + t * (simplex[n][j] - centroid[j]))
                .collect()
        };
        let xr = lerp(-1.0);
        let fr = f(&xr);
        evals += 1;
        if fr < vals[0] {
            let xe = lerp(-2.0);
            let fe = f(&xe);
            evals += 1;
            if fe < fr {
                simplex[n] = xe;
                vals[n] = fe;
            } else {
                simplex[n] = xr;
                vals[n] = fr;
            }
        } else if fr < vals[n - 1] {
            simplex[n] = xr;
            vals[n] = fr;
        } else {
            let xc = if fr < vals[n] { lerp(-0.5) } else { lerp(0.5) };
            let fc = f(&xc);
            evals += 1;
            if fc < vals[n].min(fr) {
                simplex[n] = xc;
                vals[n] = fc;
            } else {
                let best = simplex[0].clone();
                for i in 1..=n {
                    for (x, b) in simplex[i].iter_mut().zip(best.iter()) {
                        *x = b + 0.5 * (*x - b);
                    }
                    vals[i] = f(&simplex[i]);
                }
                evals += n;
            }
        }
    }
    let best = (0..=n)
        .min_by(|&a, &b| vals[a].total_cmp(&vals[b]))
        .expect("nonempty simplex");
    (simplex[best].clone(), vals[best])
}

/// The minimax objective for disc parameter `a`: the largest normalised violation of
/// `|z + a| <= s a` (disc of floor zeta), `|z| <= 0.98 r` and `max Re eig(F~) <= -0.05`
/// (eig(F) apart from the integrator). Negative means every constraint holds with margin.
fn violation(
    space: &ParamSpace,
    blocks: &[AffineBlock],
    theta: &[f64],
    a: f64,
    s: f64,
    r: f64,
) -> f64 {
    let Ok(poles) = ccl::block_poles(blocks, theta) else {
        return f64::INFINITY;
    };
    let mut v = f64::NEG_INFINITY;
    for z in &poles {
        v = v.max(((z + C64::new(a, 0.0)).norm() - s * a) / (s * a));
        v = v.max((z.norm() - 0.98 * r) / r);
    }
    let c = space.controller(theta);
    let fab = formation_core::poles::non_integrator_abscissa(&c).unwrap_or(f64::INFINITY);
    v.max((fab + 0.05) / 10.0)
}

/// Runs the refinement from `start` (whose poles lie in `region`) with damping floor `zeta`,
/// keeping `region.r()`: continuation on the disc parameter `a` (decay `-(1-s) a`), each
/// stage a Nelder-Mead minimisation (with restarts) of the minimax violation, growing `a` by
/// 15 % after a success and bisecting after a failure.
pub fn refine(
    space: &ParamSpace,
    blocks: &[AffineBlock],
    start: &Controller,
    region: Region,
    zeta: f64,
    max_iterations: usize,
    progress: ccl::Progress<'_>,
    t0: Instant,
) -> Result<RefineResult> {
    let t1 = Instant::now();
    let s = (1.0 - zeta * zeta).sqrt();
    let r = region.r();
    let theta0 = space.theta(start);
    let poles0 = ccl::block_poles(blocks, &theta0)?;
    let sigma_before = best_disc(&poles0, zeta).map_or(f64::INFINITY, |a| -(1.0 - s) * a);
    let maxmod = poles0.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let mut evals = 0usize;
    let minimise = |theta: &[f64], a: f64, evals: &mut usize| -> (Vec<f64>, f64) {
        let mut best = theta.to_vec();
        let mut best_v = violation(space, blocks, &best, a, s, r);
        let mut scale_factor = 0.2;
        for _ in 0..4 {
            let scale: Vec<f64> = best
                .iter()
                .map(|x| scale_factor * x.abs().max(0.05))
                .collect();
            let mut count = 0usize;
            let (x, v) = nelder_mead(
                &mut |th| {
                    count += 1;
                    violation(space, blocks, th, a, s, r)
                },
                &best,
                &scale,
                3000,
            );
            *evals += count;
            if v < best_v - 1e-9 {
                best = x;
                best_v = v;
            } else {
                scale_factor *= 0.5;
            }
            if best_v < -0.02 {
                break;
            }
        }
        (best, best_v)
    };
    // start: the current best disc; when the poles fit no disc of this floor yet, first find
    // one (phase 1: the disc parameter joins the search, as ln a)
    let mut theta = theta0.clone();
    let mut a = match best_disc(&poles0, zeta) {
        Some(a) => a,
        None => {
            let mut x0 = theta0.clone();
            x0.push((maxmod / (1.0 + s)).max(1e-3).ln());
            let n = theta0.len();
            let mut scale: Vec<f64> = theta0.iter().map(|x| 0.2 * x.abs().max(0.05)).collect();
            scale.push(0.3);
            let mut best = x0;
            for _ in 0..6 {
                let (x, v) = nelder_mead(
                    &mut |xa| {
                        evals += 1;
                        violation(space, blocks, &xa[..n], xa[n].exp(), s, r)
                    },
                    &best,
                    &scale,
                    4000,
                );
                best = x;
                if v < -0.01 {
                    break;
                }
            }
            theta = best[..n].to_vec();
            best[n].exp()
        }
    };
    let mut accepted_a: Option<f64> = None;
    let mut history = Vec::new();
    let mut fail_hi: Option<f64> = None;
    for k in 0..max_iterations.max(1) {
        let (th, v) = minimise(&theta, a, &mut evals);
        let ok = v < -1e-4;
        let poles = ccl::block_poles(blocks, if ok { &th } else { &theta })?;
        let c = space.controller(if ok { &th } else { &theta });
        let pa = formation_core::PoleAnalysis::new(poles.clone(), &c)?;
        let it = Iteration {
            iteration: k + 1,
            stage: "refine".into(),
            region: [r, -a, s * a],
            accepted: ok,
            ccl_steps: 0,
            dominant_pole_real: pa.dominant_pole_real,
            worst_damping: pa.worst_damping,
            max_modulus: pa.max_modulus,
            poles: poles.iter().map(|z| [z.re, z.im]).collect(),
            elapsed: t0.elapsed().as_secs_f64(),
            solver_notes: vec![format!("violation {v:.3e}")],
        };
        progress(&it);
        history.push(it);
        if ok {
            theta = th;
            accepted_a = Some(a);
            a = match fail_hi {
                Some(hi) => 0.5 * (a + hi),
                None => a * 1.15,
            };
        } else {
            fail_hi = Some(a);
            match accepted_a {
                Some(lo) => a = 0.5 * (lo + a),
                None => a *= 0.9,
            }
        }
        if let (Some(lo), Some(hi)) = (accepted_a, fail_hi) {
            if (hi - lo) / lo < 2e-3 {
                break;
            }
        }
    }
    let accepted = accepted_a.and_then(|a| {
        let sigma = -(1.0 - s) * a;
        (sigma < sigma_before)
            .then(|| {
                Region::new(r, -a, s * a, "refine", "region")
                    .ok()
                    .map(|reg| (space.controller(&theta), reg))
            })
            .flatten()
    });
    let sigma_after = accepted
        .as_ref()
        .map_or(sigma_before, |(_, reg)| reg.sigma());
    let stop_reason = match (accepted_a, fail_hi) {
        (Some(lo), Some(hi)) => format!("disc parameter bracketed in [{lo:.4}, {hi:.4}]"),
        (Some(_), None) => "iteration limit reached while still improving".into(),
        _ => "no disc of the requested damping floor was reached".into(),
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
