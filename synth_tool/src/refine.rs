//! Refinement beyond the paper: best certified decay under a damping floor and the bandwidth
//! bound r.
//!
//! For a damping floor `zeta` the disc family `D(-a, s a)`, `s = sqrt(1 - zeta^2)`, lies in the
//! sector of damping `zeta`, and its decay bound is `sigma = -(1 - s) a`. A pole `z = x + iy`
//! lies in `D(-a, s a)` iff `zeta^2 a^2 + 2 x a + |z|^2 <= 0`, i.e. `a` in
//! `[a_lo(z), a_hi(z)]` (real roots exist iff the pole's damping is >= zeta). All poles fit one
//! disc iff `max a_lo <= min a_hi`, and the best certified decay uses `a = min a_hi`. The
//! refinement maximises `min a_hi` over (F, G, K, H) by a nonsmooth pattern search (Nelder-Mead
//! with restarts) on the poles alone — cheap at any N — with penalties keeping every pole's
//! modulus below `r`, the disc feasible and eig(F) apart from the integrator stable. Whatever
//! it finds is then certified by the convex SDP in the P's alone (`certify`).

use std::time::Instant;

use formation_core::linalg::C64;
use formation_core::{Controller, PoleAnalysis, Region};

use crate::ccl::{block_poles, Iteration};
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
    /// Objective evaluations.
    pub evaluations: usize,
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

struct Objective<'a> {
    space: &'a ParamSpace,
    blocks: &'a [AffineBlock],
    r: f64,
    zeta: f64,
    evals: usize,
}

impl Objective<'_> {
    /// Smaller is better: `-min a_hi` plus penalties.
    fn value(&mut self, theta: &[f64]) -> f64 {
        self.evals += 1;
        let Ok(poles) = block_poles(self.blocks, theta) else {
            return f64::INFINITY;
        };
        let c = self.space.controller(theta);
        let fab = formation_core::poles::non_integrator_abscissa(&c).unwrap_or(f64::INFINITY);
        let z2 = self.zeta * self.zeta;
        let mut lo: f64 = 0.0;
        let mut hi = f64::INFINITY;
        let mut pen = 0.0;
        let rmax = 0.97 * self.r;
        for z in &poles {
            let m = z.norm();
            if m > rmax {
                pen += (m - rmax) * 10.0;
            }
            let x = z.re;
            // damping shortfall and instability
            let d = if m > 0.0 { -x / m } else { 0.0 };
            if d < self.zeta + 1e-3 {
                pen += (self.zeta + 1e-3 - d) * 100.0 * (1.0 + m);
                continue;
            }
            let disc = (x * x - z2 * m * m).max(0.0).sqrt();
            let l = (-x - disc) / z2;
            let h = (-x + disc) / z2;
            lo = lo.max(l);
            hi = hi.min(h);
        }
        if fab > -0.05 {
            pen += (fab + 0.05) * 100.0;
        }
        if !hi.is_finite() {
            return 1e9 + pen;
        }
        if lo > 0.98 * hi {
            pen += (lo - 0.98 * hi) * 10.0;
        }
        let sigma = -(1.0 - (1.0 - z2).sqrt()) * hi;
        sigma + pen
    }
}

/// Nelder-Mead on `f` from `x0` with initial scale `scale`, `max_evals` evaluations.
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

/// Runs the refinement from `start` for bandwidth `r` and damping floor `zeta`.
pub fn refine(
    space: &ParamSpace,
    blocks: &[AffineBlock],
    start: &Controller,
    r: f64,
    zeta: f64,
    max_iterations: usize,
    first_index: usize,
    t0: Instant,
) -> Result<RefineResult> {
    let t1 = Instant::now();
    let mut obj = Objective {
        space,
        blocks,
        r,
        zeta,
        evals: 0,
    };
    let theta0 = space.theta(start);
    let poles0 = block_poles(blocks, &theta0)?;
    let s = (1.0 - zeta * zeta).sqrt();
    let sigma_before = best_disc(&poles0, zeta).map_or(f64::INFINITY, |a| -(1.0 - s) * a);
    let mut best = theta0.clone();
    let mut best_val = obj.value(&best);
    let mut history = Vec::new();
    let restarts = (max_iterations / 50).max(1);
    let mut scale_factor = 0.3;
    for k in 0..restarts {
        let scale: Vec<f64> = best
            .iter()
            .map(|x| scale_factor * x.abs().max(0.1))
            .collect();
        let (x, v) = nelder_mead(&mut |th| obj.value(th), &best, &scale, 4000);
        if v < best_val - 1e-9 {
            best = x;
            best_val = v;
        } else {
            scale_factor *= 0.6;
        }
        let poles = block_poles(blocks, &best)?;
        let c = space.controller(&best);
        let pa = PoleAnalysis::new(poles.clone(), &c)?;
        let a = best_disc(&poles, zeta).unwrap_or(f64::NAN);
        history.push(Iteration {
            iteration: first_index + k,
            stage: "refine".into(),
            region: [r, -a, s * a],
            accepted: true,
            ccl_steps: 0,
            dominant_pole_real: pa.dominant_pole_real,
            worst_damping: pa.worst_damping,
            max_modulus: pa.max_modulus,
            poles: poles.iter().map(|z| [z.re, z.im]).collect(),
            elapsed: t0.elapsed().as_secs_f64(),
            solver_notes: vec![],
        });
        if scale_factor < 1e-4 {
            break;
        }
    }
    let poles = block_poles(blocks, &best)?;
    let c = space.controller(&best);
    let fab = formation_core::poles::non_integrator_abscissa(&c)?;
    let max_mod = poles.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let accepted = match best_disc(&poles, zeta) {
        Some(a) if fab < 0.0 && max_mod < r => {
            // back off the disc slightly so every pole is strictly inside: a in (lo, hi)
            let lo = poles
                .iter()
                .filter_map(|z| interval(*z, zeta))
                .map(|x| x.0)
                .fold(0.0, f64::max);
            let a_cert = a - 1e-6 * (a - lo).max(0.0) - 1e-9 * a;
            let sigma = -(1.0 - s) * a_cert;
            if sigma < sigma_before {
                Region::new(r, -a_cert, s * a_cert, "refine", "region")
                    .ok()
                    .map(|reg| (c.clone(), reg))
            } else {
                None
            }
        }
        _ => None,
    };
    let sigma_after = accepted
        .as_ref()
        .map_or(sigma_before, |(_, reg)| reg.sigma());
    Ok(RefineResult {
        accepted,
        sigma_before,
        sigma_after,
        evaluations: obj.evals,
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
