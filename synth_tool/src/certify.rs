//! Certificate of a fixed controller: one convex SDP in the Lyapunov matrices alone (the
//! controller is data), then an independent eigenvalue check of the inequalities with the P's
//! the solver returned, and the poles themselves.

use formation_core::linalg::C64;
use formation_core::Region;
use nalgebra::DMatrix;
use serde::Serialize;

use crate::lmi;

/// Verdict of the certificate.
#[derive(Debug, Clone, Serialize)]
pub struct Certificate {
    /// Region certified `[r, qc, rho]`.
    pub region: [f64; 3],
    /// Solver status of the certificate SDP.
    pub sdp_status: String,
    /// Where the verified P's come from: `sdp`, or `stein` (the Stein equations' solutions,
    /// used when the SDP solver does not converge), or `none`.
    pub method: String,
    /// Smallest normalised eigenvalue of `P` and of `s^2 P - X^T P X` over all blocks and discs
    /// (positive: the inequalities hold), computed from the returned P's.
    pub min_eigenvalue: f64,
    /// Every pole strictly inside the region (eigenvalues of the blocks).
    pub poles_inside: bool,
    /// Both checks passed.
    pub certified: bool,
}

/// Certifies that every eigenvalue of every block lies in `region`.
pub fn certify(mats: &[DMatrix<f64>], region: &Region, poles: &[C64]) -> Certificate {
    // Solve with a margin well above the solver's tolerance so the returned P's satisfy the
    // strict inequalities exactly; retry with a smaller one for poles very near the boundary.
    let mut status = clarabel::solver::SolverStatus::Unsolved;
    let mut min_eig = f64::NEG_INFINITY;
    for margin in [1e-6, 1e-7, 1e-8] {
        let (st, ps) = lmi::certificate_sdp(mats, region, margin, false);
        status = st;
        min_eig = ps.as_ref().map_or(f64::NEG_INFINITY, |ps| {
            lmi::check_certificate(mats, region, ps)
        });
        if min_eig > 0.0 {
            break;
        }
    }
    let mut method = if min_eig > 0.0 { "sdp" } else { "none" };
    if min_eig <= 0.0 {
        // the SDP did not give verified P's (ill-conditioned blocks): the Stein equations'
        // solutions are certificates too, and go through the same eigenvalue check
        let ps: Option<Vec<[DMatrix<f64>; 2]>> = mats
            .iter()
            .map(|a| {
                Some([
                    lmi::stein_solution(a, 0.0, region.r())?,
                    lmi::stein_solution(a, region.qc(), region.rho())?,
                ])
            })
            .collect();
        if let Some(ps) = ps {
            let e = lmi::check_certificate(mats, region, &ps);
            if e > 0.0 {
                min_eig = e;
                method = "stein";
            }
        }
    }
    let poles_inside = poles.iter().all(|z| region.contains(*z));
    Certificate {
        region: [region.r(), region.qc(), region.rho()],
        sdp_status: format!("{status:?}"),
        method: method.into(),
        min_eigenvalue: min_eig,
        poles_inside,
        certified: min_eig > 0.0 && poles_inside,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn certificate_accepts_inside_and_rejects_outside() {
        // eigenvalues -1 +/- 2i: |z| = 2.236
        let a = DMatrix::from_row_slice(2, 2, &[-1.0, 2.0, -2.0, -1.0]);
        let poles = formation_core::linalg::eigenvalues(&a).unwrap();
        let inside = Region::new(3.0, -2.0, 2.5, "t", "r").unwrap();
        let c = certify(std::slice::from_ref(&a), &inside, &poles);
        assert!(c.certified, "{c:?}");
        // r = 2 excludes |z| = 2.236: the SDP must fail or the eigen check must catch it
        let outside = Region::new(2.0, -2.0, 2.5, "t", "r").unwrap();
        let c = certify(std::slice::from_ref(&a), &outside, &poles);
        assert!(!c.certified, "{c:?}");
        assert!(!c.poles_inside);
    }
}
