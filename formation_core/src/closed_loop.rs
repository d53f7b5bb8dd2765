//! Closed loop (26), the reduced formation realization and the modal blocks.
//!
//! * Full closed loop, state `x = (p, v, xi)` stacked by variable:
//!   `A-bar = [[0, I (x) I_n, 0], [L (x) H, 0, I (x) K], [L (x) G, 0, I (x) F]]` (26).
//! * Reduction (ARCHITECTURE.md): with `U` an orthonormal N x (N-1) basis of `{x : gamma x = 0}`,
//!   `L U = U L_r` with `L_r = U^T L U`, and the closed loop restricted to
//!   `{(gamma (x) I) p = 0, (gamma (x) I) v = 0, (gamma (x) I_q) xi = 0}` is (26) with `L_r`:
//!   size `(2n+q)(N-1)`. Its spectrum is the set of formation poles. (Reducing only the 2n
//!   steering modes, as the paper's text suggests, would leave eig(F) in — including F's
//!   integrator at 0 — and no region with sigma < 0 could then hold.)
//! * Modal blocks: with `L = V T V^*` (Schur), A-bar is similar to a block-triangular matrix whose
//!   diagonal blocks are `M(lambda) = [[0, I, 0], [lambda H, 0, K], [lambda G, 0, F]]`; the
//!   formation poles are exactly the union of `eig(M(lambda_k))` over the nonzero Laplacian
//!   eigenvalues. Complex `lambda` is written as the real matrix `[[Re M, -Im M], [Im M, Re M]]`
//!   of twice the size, whose spectrum is the poles of `lambda` and of its conjugate.

use nalgebra::{DMatrix, DVector};

use crate::error::{CoreError, Result};
use crate::graph::SensingGraph;
use crate::linalg::{self, C64};
use crate::lti::Controller;

/// Full closed loop (26) for Laplacian `l` and controller `c`.
pub fn closed_loop_full(l: &DMatrix<f64>, c: &Controller) -> DMatrix<f64> {
    closed_loop_with(l, c)
}

/// (26) with an arbitrary square "Laplacian-like" matrix (used for both L and L_r).
fn closed_loop_with(l: &DMatrix<f64>, c: &Controller) -> DMatrix<f64> {
    let m = l.nrows();
    let (n, q) = (c.dof(), c.order());
    let i = DMatrix::<f64>::identity(m, m);
    let size = (2 * n + q) * m;
    let mut a = DMatrix::zeros(size, size);
    let (pn, vn) = (0, n * m);
    let xn = 2 * n * m;
    a.view_mut((pn, vn), (n * m, n * m))
        .copy_from(&DMatrix::identity(n * m, n * m));
    a.view_mut((vn, pn), (n * m, n * m))
        .copy_from(&l.kronecker(&c.h));
    a.view_mut((vn, xn), (n * m, q * m))
        .copy_from(&i.kronecker(&c.k));
    a.view_mut((xn, pn), (q * m, n * m))
        .copy_from(&l.kronecker(&c.g));
    a.view_mut((xn, xn), (q * m, q * m))
        .copy_from(&i.kronecker(&c.f));
    a
}

/// The graph data that every closed-loop computation needs, computed once.
#[derive(Debug, Clone)]
pub struct FormationModel {
    /// Laplacian L (14).
    pub laplacian: DMatrix<f64>,
    /// gamma (Theorem 1), `gamma L = 0`, `gamma 1 = 1`.
    pub gamma: DVector<f64>,
    /// Orthonormal basis U of `{x : gamma x = 0}`.
    pub basis: DMatrix<f64>,
    /// Reduced Laplacian `L_r = U^T L U` ((N-1) x (N-1)); its eigenvalues are L's nonzero ones.
    pub reduced_laplacian: DMatrix<f64>,
    /// Distinct nonzero Laplacian eigenvalues (one representative per conjugate pair).
    pub modes: Vec<LaplacianMode>,
}

/// One distinct nonzero Laplacian eigenvalue (or conjugate pair).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaplacianMode {
    /// The eigenvalue (imaginary part > 0 for a pair, 0 for a real one).
    pub lambda: C64,
    /// Algebraic multiplicity (of each member of the pair).
    pub multiplicity: usize,
}

impl LaplacianMode {
    /// Whether this mode stands for a complex conjugate pair.
    pub fn is_complex(&self) -> bool {
        self.lambda.im != 0.0
    }
    /// Size of the modal block for a controller with `n` axes and order `q`.
    pub fn block_size(&self, n: usize, q: usize) -> usize {
        (2 * n + q) * if self.is_complex() { 2 } else { 1 }
    }
}

impl FormationModel {
    /// Computes the Laplacian, gamma, the reduction basis and the Laplacian modes.
    pub fn new(graph: &SensingGraph) -> Result<Self> {
        let laplacian = graph.laplacian();
        let gamma = graph.gamma()?;
        let basis = linalg::orthogonal_complement(&gamma);
        let reduced_laplacian = basis.transpose() * &laplacian * &basis;
        let ev = linalg::eigenvalues(&reduced_laplacian)?;
        let modes = group_modes(&ev, laplacian.norm());
        Ok(FormationModel {
            laplacian,
            gamma,
            basis,
            reduced_laplacian,
            modes,
        })
    }

    /// Number of agents N.
    pub fn agents(&self) -> usize {
        self.laplacian.nrows()
    }

    /// Full closed loop (26).
    pub fn closed_loop(&self, c: &Controller) -> DMatrix<f64> {
        closed_loop_with(&self.laplacian, c)
    }

    /// Reduced formation realization A_r, size (2n+q)(N-1).
    pub fn reduced(&self, c: &Controller) -> DMatrix<f64> {
        closed_loop_with(&self.reduced_laplacian, c)
    }

    /// Modal block for one mode (real, of size 2n+q or 2(2n+q)).
    pub fn modal_block(&self, mode: &LaplacianMode, c: &Controller) -> DMatrix<f64> {
        modal_block(mode.lambda, c)
    }

    /// All formation poles from the modal blocks (with multiplicity), sorted.
    pub fn formation_poles(&self, c: &Controller) -> Result<Vec<C64>> {
        let mut out = Vec::new();
        for mode in &self.modes {
            let ev = linalg::eigenvalues(&modal_block(mode.lambda, c))?;
            for _ in 0..mode.multiplicity {
                out.extend_from_slice(&ev);
            }
        }
        linalg::sort_complex(&mut out);
        Ok(out)
    }

    /// All formation poles from the reduced realization (one eigenvalue problem), sorted.
    pub fn formation_poles_reduced(&self, c: &Controller) -> Result<Vec<C64>> {
        linalg::eigenvalues(&self.reduced(c))
    }
}

/// `M(lambda)` as a real matrix (realified when lambda is complex).
pub fn modal_block(lambda: C64, c: &Controller) -> DMatrix<f64> {
    let (n, q) = (c.dof(), c.order());
    let s = 2 * n + q;
    let build = |lam: f64, with_ident: bool| {
        let mut m = DMatrix::zeros(s, s);
        if with_ident {
            m.view_mut((0, n), (n, n))
                .copy_from(&DMatrix::identity(n, n));
            m.view_mut((n, 2 * n), (n, q)).copy_from(&c.k);
            m.view_mut((2 * n, 2 * n), (q, q)).copy_from(&c.f);
        }
        m.view_mut((n, 0), (n, n)).copy_from(&(&c.h * lam));
        m.view_mut((2 * n, 0), (q, n)).copy_from(&(&c.g * lam));
        m
    };
    let re = build(lambda.re, true);
    if lambda.im == 0.0 {
        return re;
    }
    linalg::realify_parts(&re, &build(lambda.im, false))
}

/// `M_tau(lambda)`: the modal block with a first-order actuator lag `a' = (u - a) / tau` between
/// the commanded acceleration `u = K xi + lambda H p` and the applied one `a` (a robot whose own
/// velocity loop responds in `tau` seconds). State `(p, v, a, xi)`, size `3n + q` (realified to
/// twice that when lambda is complex); affine in (F, G, K, H) as `M(lambda)` is. `tau == 0` is
/// the ideal double integrator, [`modal_block`] itself.
pub fn modal_block_lag(lambda: C64, c: &Controller, tau: f64) -> DMatrix<f64> {
    if tau == 0.0 {
        return modal_block(lambda, c);
    }
    let (n, q) = (c.dof(), c.order());
    let s = 3 * n + q;
    let build = |lam: f64, with_ident: bool| {
        let mut m = DMatrix::zeros(s, s);
        if with_ident {
            m.view_mut((0, n), (n, n))
                .copy_from(&DMatrix::identity(n, n));
            m.view_mut((n, 2 * n), (n, n))
                .copy_from(&DMatrix::identity(n, n));
            m.view_mut((2 * n, 2 * n), (n, n))
                .copy_from(&(DMatrix::identity(n, n) * (-1.0 / tau)));
            m.view_mut((2 * n, 3 * n), (n, q)).copy_from(&(&c.k / tau));
            m.view_mut((3 * n, 3 * n), (q, q)).copy_from(&c.f);
        }
        m.view_mut((2 * n, 0), (n, n))
            .copy_from(&(&c.h * (lam / tau)));
        m.view_mut((3 * n, 0), (q, n)).copy_from(&(&c.g * lam));
        m
    };
    let re = build(lambda.re, true);
    if lambda.im == 0.0 {
        return re;
    }
    linalg::realify_parts(&re, &build(lambda.im, false))
}

/// Groups eigenvalues into distinct modes: conjugate pairs kept once (Im > 0), repeated values
/// merged (relative tolerance 1e-8), near-real values snapped to real.
pub fn group_modes(ev: &[C64], scale: f64) -> Vec<LaplacianMode> {
    let tol = 1e-8 * scale.max(1.0);
    let mut modes: Vec<LaplacianMode> = Vec::new();
    for z in ev {
        let z = if z.im.abs() <= tol {
            C64::new(z.re, 0.0)
        } else {
            *z
        };
        if z.im < 0.0 {
            continue;
        }
        if let Some(m) = modes.iter_mut().find(|m| (m.lambda - z).norm() <= tol) {
            m.multiplicity += 1;
        } else {
            modes.push(LaplacianMode {
                lambda: z,
                multiplicity: 1,
            });
        }
    }
    modes.sort_by(|a, b| {
        a.lambda
            .re
            .total_cmp(&b.lambda.re)
            .then(a.lambda.im.total_cmp(&b.lambda.im))
    });
    modes
}

/// Checks that `c` fits a formation with `dof` axes: either a full n-DOF controller (`n = dof`)
/// or a per-axis SISO one (`n = 1`). Returns which.
pub fn check_controller_dof(c: &Controller, dof: usize, source: &str) -> Result<bool> {
    match c.dof() {
        n if n == dof => Ok(false),
        1 => Ok(true),
        n => Err(CoreError::config(
            source,
            "controller.H",
            format!("controller has n = {n} axes but the formation has dof = {dof}; use a SISO (1x1 H) per-axis controller or an n = {dof} one"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::tests::arb_graph;
    use proptest::prelude::*;

    fn ctrl(seed: &[f64]) -> Controller {
        let f = DMatrix::from_row_slice(
            3,
            3,
            &[
                0.0,
                0.0,
                0.0,
                seed[0],
                -3.0 + seed[1],
                1.0,
                seed[2],
                -1.0,
                -2.0,
            ],
        );
        let g = DMatrix::from_row_slice(3, 1, &[1.0, seed[3], seed[4]]);
        let k = DMatrix::from_row_slice(1, 3, &[seed[5], seed[6], seed[7]]);
        let h = DMatrix::from_row_slice(1, 1, &[seed[8]]);
        Controller::new(f, g, k, h, "prop").unwrap()
    }

    #[test]
    fn lag_block_poles_are_the_roots_of_the_lagged_characteristic_polynomial() {
        // SISO: s^2 (tau s + 1) den(s) - lambda num(s) = 0, for real and complex lambda
        let (num, den) = ([-84.88, -86.5776, -35.6496], [1.0, 10.2, 41.61, 0.0]);
        let c = crate::lti::controller_from_tf(&num, &den, "t").unwrap();
        let horner = |p: &[f64], z: C64| p.iter().fold(C64::new(0.0, 0.0), |acc, &k| acc * z + k);
        for lambda in [C64::new(1.0, 0.0), C64::new(1.5, 0.866)] {
            for tau in [0.05, 0.1] {
                let m = modal_block_lag(lambda, &c, tau);
                assert_eq!(m.nrows(), if lambda.im == 0.0 { 6 } else { 12 });
                let ev = linalg::eigenvalues(&m).unwrap();
                for z in &ev {
                    // realified blocks also hold the conjugate mode's poles
                    let lam = if z.im * lambda.im >= 0.0 || lambda.im == 0.0 {
                        [lambda, lambda.conj()]
                    } else {
                        [lambda.conj(), lambda]
                    };
                    let res = lam
                        .iter()
                        .map(|l| {
                            (z * z * (z * tau + 1.0) * horner(&den, *z) - l * horner(&num, *z))
                                .norm()
                        })
                        .fold(f64::INFINITY, f64::min);
                    let scale = 1.0 + z.norm().powi(6);
                    assert!(
                        res / scale < 1e-9,
                        "lambda {lambda} tau {tau} pole {z}: {res}"
                    );
                }
            }
            // tau = 0 is the ideal block
            assert_eq!(modal_block_lag(lambda, &c, 0.0), modal_block(lambda, &c));
        }
    }

    fn same_multiset(a: &[C64], b: &[C64], tol: f64) -> bool {
        if a.len() != b.len() {
            return false;
        }
        let mut used = vec![false; b.len()];
        for x in a {
            let best = b
                .iter()
                .enumerate()
                .filter(|(i, _)| !used[*i])
                .min_by(|(_, p), (_, q)| (*p - x).norm().total_cmp(&(*q - x).norm()));
            match best {
                Some((i, y)) if (y - x).norm() <= tol * (1.0 + x.norm()) => used[i] = true,
                _ => return false,
            }
        }
        true
    }

    #[test]
    fn full_closed_loop_is_formation_poles_plus_steering_and_f() {
        let w = crate::graph::tests::paper_weights();
        let g = SensingGraph::new(w, "t").unwrap();
        let m = FormationModel::new(&g).unwrap();
        let c = ctrl(&[0.5, 0.2, -0.3, -1.0, 0.4, -2.0, 0.7, -0.5, -3.0]);
        let mut want = m.formation_poles(&c).unwrap();
        want.extend([C64::new(0.0, 0.0), C64::new(0.0, 0.0)]);
        want.extend(c.poles().unwrap());
        let got = linalg::eigenvalues(&m.closed_loop(&c)).unwrap();
        // the eigenvalue 0 is triple and defective (steering double integrator + F's
        // integrator): rounding moves it by ~ eps^(1/3) = 6e-6, hence the tolerance 1e-4.
        assert!(same_multiset(&got, &want, 1e-4), "{got:?}\n{want:?}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn reduced_spectrum_equals_union_of_modal_blocks(
            w in arb_graph(),
            seed in proptest::collection::vec(-1.5f64..1.5, 9usize),
        ) {
            let g = SensingGraph::new(w, "prop").unwrap();
            let m = FormationModel::new(&g).unwrap();
            let c = ctrl(seed.as_slice());
            let a = m.formation_poles(&c).unwrap();
            let b = m.formation_poles_reduced(&c).unwrap();
            prop_assert_eq!(a.len(), (2 + 3) * (g.len() - 1));
            prop_assert!(same_multiset(&a, &b, 1e-6), "modal {:?}\nreduced {:?}", a, b);
        }
    }
}
