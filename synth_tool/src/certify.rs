//! Certificate of a fixed controller: one convex SDP in the Lyapunov matrices alone (the
//! controller is data), then an independent eigenvalue check of the inequalities with the P's
//! the solver returned, and the poles themselves.
//!
//! Two regions are certified:
//! * the region `D(0, r) ∩ D(qc, rho)` of section 6: the Stein form of (37) for each disc;
//! * the conic sector of damping `zeta` (Chilali and Gahinet 1996), `theta = arccos(zeta)`:
//!   `P > 0` and `[[sin(theta) (A P + P A^T), cos(theta) (A P - P A^T)], [cos(theta) (P A^T - A P),
//!   sin(theta) (A P + P A^T)]] < 0` for every block `A` prove that every formation pole has
//!   damping `-Re z / |z| > zeta` (and `Re z < 0`). For a fixed controller this LMI is exact
//!   (it holds for some P iff every pole is inside), so the largest certified `zeta` is found by
//!   bisection below the measured worst damping, to [`DAMPING_RESOLUTION`]. The P's come from
//!   an SDP ([`lmi::sector_sdp`]) or, where the solver struggles, from the Lyapunov equation of
//!   the rotated block ([`lmi::sector_lyapunov`]); either way they are re-checked by eigenvalues
//!   ([`lmi::check_sector`]) with a normalised margin of at least [`SECTOR_CHECK_MARGIN`].

use formation_core::linalg::C64;
use formation_core::Region;
use nalgebra::DMatrix;
use serde::Serialize;

use crate::lmi;
use crate::status::{CertMethod, DampingBy, DampingMethod};

/// Verdict of the certificate.
#[derive(Debug, Clone, Serialize)]
pub struct Certificate {
    /// Region certified `[r, qc, rho]`.
    pub region: [f64; 3],
    /// Solver status of the certificate SDP (serialized as its name, `Solved`, ...).
    #[serde(serialize_with = "crate::status::serialize_solver_status")]
    pub sdp_status: clarabel::solver::SolverStatus,
    /// Where the verified P's come from: `sdp`, or `stein` (the Stein equations' solutions,
    /// used when the SDP solver does not converge), or `none`.
    pub method: CertMethod,
    /// Smallest normalised eigenvalue of `P` and of `s^2 P - X^T P X` over all blocks and discs
    /// (positive: the inequalities hold), computed from the returned P's.
    pub min_eigenvalue: f64,
    /// Every pole strictly inside the region (eigenvalues of the blocks).
    pub poles_inside: bool,
    /// Both checks passed.
    pub certified: bool,
    /// Largest damping floor proved by the conic-sector certificate (None: not even stability
    /// could be certified, e.g. an unstable pole).
    pub certified_damping: Option<f64>,
    /// Where the verified sector certificates come from: `sdp`, `lyapunov`, `sdp+lyapunov`
    /// (some blocks from each), or `none`.
    pub damping_method: DampingMethod,
    /// Smallest normalised eigenvalue of the sector LMIs at `certified_damping` (positive).
    pub damping_min_eigenvalue: f64,
    /// Worst damping measured from the poles (not a certificate).
    pub measured_damping: f64,
}

impl Certificate {
    /// The larger of two certified damping floors: the sector's and `disc_floor` (the damping
    /// floor of a certified region's disc, when the design guarantees one), with the name of
    /// the certificate that gives it (`sector` or `disc`). None when neither is certified.
    pub fn best_damping(&self, disc_floor: Option<f64>) -> Option<(f64, DampingBy)> {
        let disc = disc_floor
            .filter(|_| self.certified)
            .map(|z| (z, DampingBy::Disc));
        let sector = self.certified_damping.map(|z| (z, DampingBy::Sector));
        match (sector, disc) {
            (Some(a), Some(b)) => Some(if b.0 > a.0 { b } else { a }),
            (a, b) => a.or(b),
        }
    }
}

/// Resolution of the bisection for the largest certified damping floor.
pub const DAMPING_RESOLUTION: f64 = 1e-3;

/// Smallest normalised eigenvalue ([`lmi::check_sector`]) a sector certificate must show: far
/// above the rounding of the eigenvalue computation (about 1e-15 relative).
pub const SECTOR_CHECK_MARGIN: f64 = 1e-10;

/// Outcome of one sector test: the method and the smallest normalised eigenvalue.
#[derive(Debug, Clone)]
pub struct SectorVerdict {
    /// `sdp`, `lyapunov` or `sdp+lyapunov` (never `none`).
    pub method: DampingMethod,
    /// Smallest normalised eigenvalue of the checked LMIs (>= [`SECTOR_CHECK_MARGIN`]).
    pub min_eigenvalue: f64,
}

/// Certifies that every eigenvalue of every block has damping above `zeta` (`0 <= zeta < 1`):
/// the SDP's P's for all blocks, re-checked per block; a block whose SDP certificate fails the
/// check gets the Lyapunov-equation candidate, checked the same way. None when some block has
/// no verified certificate.
pub fn certify_sector(mats: &[DMatrix<f64>], zeta: f64) -> Option<SectorVerdict> {
    if !(0.0..1.0).contains(&zeta) {
        return None;
    }
    let (_, ps) = lmi::sector_sdp(mats, zeta, false);
    let mut used_sdp = false;
    let mut used_lyap = false;
    let mut worst = f64::INFINITY;
    for (i, a) in mats.iter().enumerate() {
        let one = std::slice::from_ref(a);
        let from_sdp = ps
            .as_ref()
            .map(|ps| lmi::check_sector(one, zeta, std::slice::from_ref(&ps[i])))
            .filter(|e| *e >= SECTOR_CHECK_MARGIN);
        let e = match from_sdp {
            Some(e) => {
                used_sdp = true;
                e
            }
            None => {
                let x = lmi::sector_lyapunov(a, zeta)?;
                let e = lmi::check_sector(one, zeta, std::slice::from_ref(&x));
                if e < SECTOR_CHECK_MARGIN {
                    return None;
                }
                used_lyap = true;
                e
            }
        };
        worst = worst.min(e);
    }
    let method = match (used_sdp, used_lyap) {
        (true, true) => DampingMethod::SdpLyapunov,
        (false, true) => DampingMethod::Lyapunov,
        _ => DampingMethod::Sdp,
    };
    Some(SectorVerdict {
        method,
        min_eigenvalue: worst,
    })
}

/// Worst damping `-Re z / |z|` of a set of poles (-inf for an empty set is not possible: 1).
pub fn measured_damping(poles: &[C64]) -> f64 {
    poles
        .iter()
        .map(|z| {
            let m = z.norm();
            if m > 0.0 {
                -z.re / m
            } else {
                0.0
            }
        })
        .fold(1.0, f64::min)
}

/// The largest damping floor certified by the sector LMI for the blocks `mats` whose poles
/// are `poles`: first `zeta_m - res` (`zeta_m` the measured worst damping, `res` =
/// [`DAMPING_RESOLUTION`]), else bisection on `[0, zeta_m - res]` down to `res`. Every value
/// returned was certified ([`certify_sector`]) and lies below every pole's damping; None when
/// the poles are not all stable or not even `zeta = 0` (stability) is certified.
pub fn certified_damping(mats: &[DMatrix<f64>], poles: &[C64]) -> Option<(f64, SectorVerdict)> {
    let res = DAMPING_RESOLUTION;
    let zm = measured_damping(poles);
    if zm.is_nan() || zm <= 0.0 {
        return None;
    }
    let below = |z: f64| poles.iter().all(|p| -p.re > z * p.norm());
    let test = |z: f64| below(z).then(|| certify_sector(mats, z)).flatten();
    let hi0 = (zm - res).max(0.0);
    if let Some(v) = test(hi0) {
        return Some((hi0, v));
    }
    let mut lo = (0.0, test(0.0)?);
    let mut hi = hi0;
    while hi - lo.0 > res {
        let mid = 0.5 * (lo.0 + hi);
        match test(mid) {
            Some(v) => lo = (mid, v),
            None => hi = mid,
        }
    }
    Some(lo)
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
    let mut method = if min_eig > 0.0 {
        CertMethod::Sdp
    } else {
        CertMethod::None
    };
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
                method = CertMethod::Stein;
            }
        }
    }
    let poles_inside = poles.iter().all(|z| region.contains(*z));
    let sector = certified_damping(mats, poles);
    Certificate {
        region: [region.r(), region.qc(), region.rho()],
        sdp_status: status,
        method,
        min_eigenvalue: min_eig,
        poles_inside,
        certified: min_eig > 0.0 && poles_inside,
        certified_damping: sector.as_ref().map(|s| s.0),
        damping_method: sector.as_ref().map_or(DampingMethod::None, |s| s.1.method),
        damping_min_eigenvalue: sector.as_ref().map_or(f64::NAN, |s| s.1.min_eigenvalue),
        measured_damping: measured_damping(poles),
    }
}

/// The modal blocks `M(lambda_k)` of a controller on a formation (the matrices whose spectra
/// are the formation poles), for certificates of given gains.
pub fn modal_matrices(
    model: &formation_core::FormationModel,
    c: &formation_core::Controller,
) -> Vec<DMatrix<f64>> {
    model
        .modes
        .iter()
        .map(|m| formation_core::closed_loop::modal_block(m.lambda, c))
        .collect()
}

/// The certified damping of given gains on a formation ([`certified_damping`] on their modal
/// blocks and formation poles): the figure `synth_tool analyze` prints.
pub fn gains_certified_damping(
    model: &formation_core::FormationModel,
    c: &formation_core::Controller,
) -> Option<(f64, SectorVerdict)> {
    let mats = modal_matrices(model, c);
    let poles = model.formation_poles(c).ok()?;
    certified_damping(&mats, &poles)
}

/// Markdown lines for the report's "Certificate" section (`report.rs` should append them after
/// "certified: ..."): the damping certified by the conic sector, the measured worst damping, and
/// which certificate gives the gains' `design.certified_damping` (`disc_floor`: the certified
/// region's disc floor, when the design has one).
pub fn markdown_section(cert: &Certificate, disc_floor: Option<f64>) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "- certified damping, conic sector LMI (Chilali and Gahinet 1996): {}\n",
        cert.certified_damping
            .map_or("none".to_string(), |z| format!(
                "{z:.4} ({} certificate, smallest normalised eigenvalue {:.2e})",
                cert.damping_method, cert.damping_min_eigenvalue
            ))
    ));
    s.push_str(&format!(
        "- measured worst damping (poles, not a certificate): {:.4}\n",
        cert.measured_damping
    ));
    s.push_str(&format!(
        "- gains' `design.certified_damping`: {}\n",
        cert.best_damping(disc_floor)
            .map_or("none".to_string(), |(z, by)| format!(
                "{z:.4} (by the {})",
                if by == DampingBy::Disc {
                    "region's disc"
                } else {
                    "conic sector"
                }
            ))
    ));
    s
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

#[cfg(test)]
mod sector_tests {
    use super::*;

    /// A non-normal 4x4 block with the eigenvalues -1 +/- 2i (damping 1/sqrt 5 = 0.4472) and
    /// -3 +/- 1i (0.9487), similar to a block-diagonal one by a fixed non-orthogonal matrix.
    fn block() -> DMatrix<f64> {
        let d = DMatrix::from_row_slice(
            4,
            4,
            &[
                -1.0, 2.0, 0.0, 0.0, -2.0, -1.0, 0.0, 0.0, 0.0, 0.0, -3.0, 1.0, 0.0, 0.0, -1.0,
                -3.0,
            ],
        );
        let t = DMatrix::from_row_slice(
            4,
            4,
            &[
                1.0, 3.0, 0.0, -2.0, 0.0, 1.0, 5.0, 0.0, 0.5, 0.0, 1.0, 4.0, 0.0, -1.0, 0.0, 1.0,
            ],
        );
        let ti = t.clone().try_inverse().unwrap();
        &t * d * ti
    }

    #[test]
    fn sector_certifies_just_below_the_worst_damping_and_refuses_above() {
        let a = block();
        let poles = formation_core::linalg::eigenvalues(&a).unwrap();
        let zm = measured_damping(&poles);
        assert!((zm - 1.0 / 5f64.sqrt()).abs() < 1e-9, "{zm}");
        let mats = std::slice::from_ref(&a);
        // the SDP alone certifies 0.44 (its P re-checked by eigenvalues)
        let (st, ps) = lmi::sector_sdp(mats, 0.44, false);
        let ps = ps.unwrap_or_else(|| panic!("{st:?}"));
        let e = lmi::check_sector(mats, 0.44, &ps);
        assert!(e >= SECTOR_CHECK_MARGIN, "sdp check {e:e}");
        // the Lyapunov candidate alone too, and it fails above the worst damping
        let x = lmi::sector_lyapunov(&a, 0.44).unwrap();
        assert!(lmi::check_sector(mats, 0.44, std::slice::from_ref(&x)) >= SECTOR_CHECK_MARGIN);
        let x = lmi::sector_lyapunov(&a, 0.45).unwrap();
        assert!(lmi::check_sector(mats, 0.45, std::slice::from_ref(&x)) < 0.0);
        assert!(certify_sector(mats, 0.44).is_some());
        assert!(certify_sector(mats, 0.45).is_none());
        assert!(certify_sector(mats, 0.4473).is_none());
        // the largest certified floor: within the resolution below 0.4472, never above
        let (z, v) = certified_damping(mats, &poles).unwrap();
        assert!(
            z < zm && z >= zm - 2.0 * DAMPING_RESOLUTION,
            "{z} vs {zm} ({v:?})"
        );
        assert_eq!(v.method, DampingMethod::Sdp, "{v:?}");
    }

    #[test]
    fn an_unstable_block_has_no_certified_damping_and_a_wrong_p_is_refused() {
        let a = DMatrix::from_row_slice(2, 2, &[0.1, 2.0, -2.0, 0.1]);
        let poles = formation_core::linalg::eigenvalues(&a).unwrap();
        assert!(certified_damping(std::slice::from_ref(&a), &poles).is_none());
        assert!(certify_sector(std::slice::from_ref(&a), 0.0).is_none());
        // a stable block with a P that is not a certificate (identity for a non-normal block)
        let b = block();
        let eye = DMatrix::identity(4, 4);
        assert!(lmi::check_sector(std::slice::from_ref(&b), 0.44, &[eye]) < 0.0);
    }
}
