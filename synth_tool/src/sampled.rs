//! Sampled-data check: poles of the closed loop with the plant and the controller discretized
//! exactly (zero-order hold) at `dt`, mapped back to the s-plane with `ln(z)/dt`.
//!
//! Per modal block: the plant `p' = v, v' = u` and the controller `xi' = F xi + G eta`,
//! `u = K xi + H eta` with `eta = lambda p` sampled; everything held over a period. The discrete
//! block is `x+ = Ad x` with `x = (p, v, xi)`:
//! `p+ = p + dt v + dt^2/2 u`, `v+ = v + dt u`, `xi+ = Phi xi + Gamma lambda p`,
//! `u = K xi + lambda H p`.

use formation_core::linalg::{self, C64};
use formation_core::{Controller, FormationModel};
use nalgebra::DMatrix;

use crate::error::Result;

/// Equivalent continuous-time formation poles `ln(z)/dt` of the sampled closed loop.
pub fn sampled_poles(model: &FormationModel, c: &Controller, dt: f64) -> Result<Vec<C64>> {
    let d = c.discretize(dt)?;
    let (n, q) = (c.dof(), c.order());
    let s = 2 * n + q;
    let mut out = Vec::new();
    for mode in &model.modes {
        let block = |lam: f64, full: bool| {
            let mut a = DMatrix::zeros(s, s);
            // u = K xi + lam H p
            let mut u = DMatrix::zeros(n, s);
            u.view_mut((0, 0), (n, n)).copy_from(&(&c.h * lam));
            if full {
                u.view_mut((0, 2 * n), (n, q)).copy_from(&c.k);
            }
            if full {
                a.view_mut((0, 0), (n, n))
                    .copy_from(&DMatrix::identity(n, n));
                a.view_mut((0, n), (n, n))
                    .copy_from(&(DMatrix::identity(n, n) * dt));
                a.view_mut((n, n), (n, n))
                    .copy_from(&DMatrix::identity(n, n));
                a.view_mut((2 * n, 2 * n), (q, q)).copy_from(&d.phi);
            }
            let top = &u * (0.5 * dt * dt);
            let mid = &u * dt;
            for j in 0..s {
                for i in 0..n {
                    a[(i, j)] += top[(i, j)];
                    a[(n + i, j)] += mid[(i, j)];
                }
            }
            let gp = &d.gamma * lam;
            for i in 0..q {
                for j in 0..n {
                    a[(2 * n + i, j)] += gp[(i, j)];
                }
            }
            a
        };
        let m = if mode.lambda.im == 0.0 {
            block(mode.lambda.re, true)
        } else {
            linalg::realify_parts(&block(mode.lambda.re, true), &block(mode.lambda.im, false))
        };
        let ev = linalg::eigenvalues(&m)?;
        for _ in 0..mode.multiplicity {
            out.extend(ev.iter().map(|z| z.ln() / dt));
        }
    }
    linalg::sort_complex(&mut out);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use formation_core::SensingGraph;

    #[test]
    fn sampled_poles_converge_to_continuous_ones() {
        let w = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0]);
        let g = SensingGraph::new(w, "t").unwrap();
        let model = FormationModel::new(&g).unwrap();
        let c = formation_core::lti::controller_from_tf(
            &[-84.88, -86.5776, -35.6496],
            &[1.0, 10.2, 41.61, 0.0],
            "t",
        )
        .unwrap();
        let cont = model.formation_poles(&c).unwrap();
        let e1 = crate::analysis::max_matching_distance(
            &cont,
            &sampled_poles(&model, &c, 1e-3).unwrap(),
        );
        let e2 = crate::analysis::max_matching_distance(
            &cont,
            &sampled_poles(&model, &c, 1e-4).unwrap(),
        );
        assert!(e2 < e1 && e2 < 1e-2, "{e1} {e2}");
    }
}
