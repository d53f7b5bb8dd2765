//! The comparison baseline of the paper's section 7 ("Comparative analysis", Figs. 7 and 9):
//! an observer-based output-feedback consensus protocol after Zhang and Chen (2017), with the
//! state feedback placed at `s = -2` and the observer gain from a Riccati equation with
//! `Q = R = I`, simulated on the same plant, graph, shape, scenario and sample time as the
//! paper's controller ([`crate::sim::simulate`]). Pure: no I/O, no clock.
//!
//! ## Agent model, per axis (m, m/s, m/s^2, world frame)
//! Each axis of each agent (1) is the double integrator `x' = A x + B (u + f)`, `y = C x` with
//! `x = (p, v)`, `A = [[0, 1], [0, 0]]`, `B = [0; 1]`, `C = [1, 0]`. The protocol runs on every
//! axis independently with the same gains (as the paper's SISO controller does).
//!
//! ## Protocol (observer-type, Li et al. 2010 form, as used by Zhang and Chen 2017)
//! Zhang and Chen (2017) show that (bipartite) consensus over a signed digraph is equivalent to
//! ordinary consensus and then apply the existing observer-based output-feedback protocols to
//! it; on the paper's graph every weight is positive, so their protocol *is* the ordinary one.
//! The variant implemented here is the observer-type protocol: each agent runs an observer
//! `v_i in R^2` per axis of its own formation state and
//!
//! ```text
//! v_i' = (A + B K) v_i + c F w_i,     w_i = eta_i - sum_j alpha_ij (C v_i - C v_j)
//! u_i  = K v_i + u_i^F
//! ```
//!
//! with `eta_i = sum_j alpha_ij (delta_ij - delta*_ij)` the same relative measurement (12) that
//! the paper's agents use (formation coordinates), `alpha_ij` the paper's weights (13), and
//! `u_i^F = delta*_i'' + f^F` (9)-(10) the pilot's feedforward, added to `u_i` exactly as in
//! (22). The gains:
//!
//! * `K`: pole placement of `A + B K` at the two poles given, `-2, -2` for the paper
//!   (`K = [-4, -4]`, as the paper's initial controller is placed near `-2`);
//! * `F = P C^T R^-1`, `P` the stabilizing solution of the filter Riccati equation
//!   `A P + P A^T + Q - P C^T R^-1 C P = 0`, `Q = I_2`, `R = 1` (per axis; `Q = I`, `R = I` on
//!   the stacked axes gives the same block-diagonal `P`). For the double integrator
//!   `P = [[sqrt 3, 1], [1, sqrt 3]]`, `F = [sqrt 3; 1]`;
//! * coupling gain `c = 1 / (2 min_k Re lambda_k)` over the nonzero Laplacian eigenvalues: the
//!   smallest value of the bound `c >= 1 / (2 min Re lambda_k)` under which the Riccati design
//!   is stable on any directed graph with a spanning tree (the Riccati design of Zhang, Lewis
//!   and Das 2011; Zhang and Chen's full text was not available when this was written, so the
//!   variant and the gain are a stated choice, not a quotation): with `e_i = v_i - x_i`,
//!   `(A - c lambda F C) P + P (A - c lambda F C)^* = -Q - (2 c Re lambda - 1) P C^T R^-1 C P
//!   < 0`.
//!
//! ## Closed loop and what it implies
//! In formation coordinates `x_i = (p_i - delta*_i, v_i - delta*_i')` the feedforward cancels
//! `delta*_i''`, so `x_i' = A x_i + B (K v_i + f^F + f_i)`, and with `e_i = v_i - x_i`:
//!
//! ```text
//! e' = (I (x) A - c L (x) F C) e - (I (x) B)(1 f^F + f)
//! x' = (I (x) (A + B K)) x + (I (x) B K) e + (I (x) B)(1 f^F + f)
//! ```
//!
//! The poles are `eig(A + B K)` and `eig(A - c lambda_k F C)` for every Laplacian eigenvalue
//! `lambda_k` ([`ZcDesign::formation_poles`] lists those of the nonzero `lambda_k`); the
//! `lambda = 0` mode of `e` is `eig(A) = {0, 0}`, the steering point. With every `v_i(0) = 0`
//! the gamma-average of the observers obeys `(gamma (x) I) v' = (A + B K)(gamma (x) I) v` and
//! stays 0, so the steering point `p^s = (gamma (x) I) p` is a double integrator driven by
//! `f^F + sum_i gamma_i f_i`, as with the paper's controller (Theorem 1): the same pilot
//! steers it. The pilot's feedforward is therefore *not* fed to the observers (it is common to
//! all agents and invisible in relative measurements; feeding `B f^F` to `v_i` would make the
//! gamma-average nonzero and couple steering into the formation). Constant disturbances that
//! differ between agents leave a steady-state formation error: nothing integrates it.
//!
//! ## Signals each agent needs
//! From its sensors, `delta_ij = p_i - p_j` of every neighbour j (as the paper's agents); from
//! the pilot, the steering broadcast (as the paper's agents); **and from every neighbour j over
//! a communication link, that neighbour's observer output `C v_j` (its estimated formation
//! position, `dof` numbers per sample)**. The paper's design needs no agent-to-agent
//! communication; this one does.
//!
//! ## Discretization (sample time `dt`)
//! As everywhere in this crate, exact zero-order hold: `w_i(t_k)` is held over
//! `[t_k, t_k + dt)`, `v_i <- Phi v_i + Gamma w_i` with `Phi = e^{(A + B K) dt}`,
//! `Gamma = int_0^dt e^{(A + B K) s} ds c F`; `u_i(t_k) = K v_i(t_k) + u_i^F` is held by the
//! plant. In the lockstep every agent sends `C v_i(t_k)` before any agent steps (one
//! communication round per sample, no delay) ([`simulate`]).
//!
//! ## Comparison figures
//! [`pair_errors`] gives, for a reference agent r (agent 1 in the paper's figures),
//! `e_rj(t) = (p_r - p_j) - delta*_rj(t)` for every other agent j and the stacked norm
//! `||(e_r1, ..., e_rN)||` (the paper's `||delta^ZC||`); [`error_figures`] its settling time (the
//! last sample at which the error is farther than a band, 2 % of its peak, from its final
//! value), final and peak values (m, s).

use nalgebra::{DMatrix, Matrix2, RowVector2, Vector2, Vector3};

use crate::agent::{reference_offset, Neighbour};
use crate::closed_loop::FormationModel;
use crate::config::{Formation, Scenario};
use crate::error::{CoreError, Result};
use crate::graph::SensingGraph;
use crate::linalg::{self, C64};
use crate::lti::zoh;
use crate::pilot::{Pilot, SteeringCommand};
use crate::plant::Plant;
use crate::sim::{SimResult, StepRecord};
use crate::vstruct::VirtualStructure;

/// The settling band of the comparison: 2 % of the peak error.
pub const SETTLING_BAND: f64 = 0.02;

/// The per-axis agent model `(A, B, C)` of (1): `A = [[0, 1], [0, 0]]`, `B = [0; 1]`,
/// `C = [1, 0]`.
pub fn double_integrator() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    (
        DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
    )
}

/// Monic polynomial with the given roots, descending real coefficients; complex roots must
/// come in conjugate pairs.
fn poly_from_roots(roots: &[C64], what: &str) -> Result<Vec<f64>> {
    let mut p = vec![C64::new(1.0, 0.0)];
    for l in roots {
        if !(l.re.is_finite() && l.im.is_finite()) {
            return Err(CoreError::numerical(what, "poles must be finite"));
        }
        let mut next = vec![C64::new(0.0, 0.0); p.len() + 1];
        for (i, c) in p.iter().enumerate() {
            next[i] += c;
            next[i + 1] -= c * l;
        }
        p = next;
    }
    if p.iter().any(|c| c.im.abs() > 1e-9 * (1.0 + c.re.abs())) {
        return Err(CoreError::numerical(
            what,
            "complex poles must come in conjugate pairs",
        ));
    }
    Ok(p.iter().map(|z| z.re).collect())
}

/// Single-input pole placement (Ackermann): the row `K` with `eig(A + B K) = poles` (the sign
/// convention of (21): `u = K x`). `B` must be one column and `(A, B)` controllable.
pub fn place_poles(a: &DMatrix<f64>, b: &DMatrix<f64>, poles: &[C64]) -> Result<DMatrix<f64>> {
    let what = "pole placement";
    let n = a.nrows();
    if a.ncols() != n || b.nrows() != n || b.ncols() != 1 {
        return Err(CoreError::dimension(
            what,
            format!("A n x n and B n x 1 (n = {n})"),
            format!("A {}x{}, B {}x{}", n, a.ncols(), b.nrows(), b.ncols()),
        ));
    }
    if poles.len() != n {
        return Err(CoreError::dimension(
            what,
            format!("{n} poles"),
            poles.len().to_string(),
        ));
    }
    let phi_coeffs = poly_from_roots(poles, what)?;
    // controllability matrix [B, A B, ..., A^{n-1} B]
    let mut wc = DMatrix::zeros(n, n);
    let mut col = b.clone();
    for j in 0..n {
        wc.set_column(j, &col.column(0));
        col = a * col;
    }
    let wc_inv = wc.clone().try_inverse().ok_or_else(|| {
        CoreError::numerical(what, "(A, B) is not controllable (singular [B, AB, ...])")
    })?;
    // phi(A) by Horner
    let mut phi = DMatrix::zeros(n, n);
    for c in &phi_coeffs {
        phi = &phi * a + DMatrix::identity(n, n) * *c;
    }
    let last = DMatrix::from_fn(1, n, |_, j| wc_inv[(n - 1, j)]);
    Ok(-(last * phi))
}

/// Solves the Lyapunov equation `M^T X + X M = -S` (Kronecker form, small dense sizes).
pub fn lyapunov(m: &DMatrix<f64>, s: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = m.nrows();
    let i = DMatrix::<f64>::identity(n, n);
    let mt = m.transpose();
    let lhs = i.kronecker(&mt) + mt.kronecker(&i);
    let rhs = -DMatrix::from_column_slice(n * n, 1, s.as_slice());
    let sol = lhs.lu().solve(&rhs).ok_or_else(|| {
        CoreError::numerical(
            "Lyapunov equation",
            "singular: M has eigenvalues lambda, mu with lambda + mu = 0",
        )
    })?;
    let x = DMatrix::from_column_slice(n, n, sol.as_slice());
    Ok((&x + x.transpose()) * 0.5)
}

/// Residual `A^T X + X A - X B R^-1 B^T X + Q` of the control algebraic Riccati equation.
pub fn care_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r_inv: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> DMatrix<f64> {
    a.transpose() * x + x * a - x * b * r_inv * b.transpose() * x + q
}

/// Matrix sign function by the scaled Newton iteration `Z <- (mu Z + (mu Z)^-1) / 2`,
/// `mu = |det Z|^(-1/n)`.
fn matrix_sign(h: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let what = "Riccati equation (matrix sign)";
    let n = h.nrows();
    let mut z = h.clone();
    for _ in 0..200 {
        let det = z.determinant().abs();
        let zi = z.clone().try_inverse().ok_or_else(|| {
            CoreError::numerical(
                what,
                "Hamiltonian has eigenvalues on the imaginary axis (no stabilizing solution)",
            )
        })?;
        let mu = if det.is_finite() && det > 0.0 {
            det.powf(-1.0 / n as f64)
        } else {
            1.0
        };
        let next = (&z * mu + zi / mu) * 0.5;
        let diff = (&next - &z).norm();
        z = next;
        if !z.iter().all(|x| x.is_finite()) {
            return Err(CoreError::numerical(what, "iteration diverged"));
        }
        if diff <= 1e-14 * z.norm() {
            return Ok(z);
        }
    }
    Err(CoreError::numerical(
        what,
        "no convergence in 200 iterations",
    ))
}

/// The stabilizing solution `X = X^T >= 0` of the control algebraic Riccati equation
/// `A^T X + X A - X B R^-1 B^T X + Q = 0` (`Q` symmetric >= 0, `R` symmetric > 0, `(A, B)`
/// stabilizable, `(Q, A)` detectable): the matrix sign function of the Hamiltonian gives the
/// stable invariant subspace, then Newton-Kleinman steps refine it to rounding. Errors when no
/// stabilizing solution is found (the residual and the closed loop `A - B R^-1 B^T X` are
/// checked).
pub fn care(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    let what = "Riccati equation";
    let n = a.nrows();
    let m = b.ncols();
    if a.ncols() != n || b.nrows() != n || q.shape() != (n, n) || r.shape() != (m, m) {
        return Err(CoreError::dimension(
            what,
            format!("A {n}x{n}, B {n}x{m}, Q {n}x{n}, R {m}x{m}"),
            format!(
                "A {}x{}, B {}x{}, Q {}x{}, R {}x{}",
                a.nrows(),
                a.ncols(),
                b.nrows(),
                b.ncols(),
                q.nrows(),
                q.ncols(),
                r.nrows(),
                r.ncols()
            ),
        ));
    }
    let r_inv = r
        .clone()
        .try_inverse()
        .ok_or_else(|| CoreError::numerical(what, "R is singular"))?;
    let g = b * &r_inv * b.transpose();
    let mut h = DMatrix::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(a);
    h.view_mut((0, n), (n, n)).copy_from(&(-&g));
    h.view_mut((n, 0), (n, n)).copy_from(&(-q));
    h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let w = matrix_sign(&h)?;
    // (W + I) [I; X] = 0  =>  [W12; W22 + I] X = -[W11 + I; W21]
    let mut lhs = DMatrix::zeros(2 * n, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&w.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(w.view((n, n), (n, n)) + DMatrix::<f64>::identity(n, n)));
    let mut rhs = DMatrix::zeros(2 * n, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(w.view((0, 0), (n, n)) + DMatrix::<f64>::identity(n, n))));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-w.view((n, 0), (n, n))));
    let mut x = crate::linalg::svd(&lhs, what)?
        .solve(&rhs, 1e-14)
        .map_err(|e| CoreError::numerical(what, e))?;
    x = (&x + x.transpose()) * 0.5;
    // Newton-Kleinman refinement: (A - G X)^T X+ + X+ (A - G X) = -(Q + X G X)
    let scale = 1.0 + q.norm() + a.norm() * x.norm() + x.norm().powi(2) * g.norm();
    for _ in 0..8 {
        let res = care_residual(a, b, q, &r_inv, &x).norm();
        if res <= 1e-14 * scale {
            break;
        }
        let acl = a - &g * &x;
        let next = lyapunov(&acl, &(q + &x * &g * &x))?;
        if !next.iter().all(|v| v.is_finite()) {
            break;
        }
        x = next;
    }
    let res = care_residual(a, b, q, &r_inv, &x).norm();
    if res.is_nan() || res > 1e-9 * scale {
        return Err(CoreError::numerical(
            what,
            format!("residual {res:.3e} after refinement"),
        ));
    }
    let acl = a - &g * &x;
    let abscissa = linalg::eigenvalues(&acl)?
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max);
    if abscissa.is_nan() || abscissa >= 0.0 {
        return Err(CoreError::numerical(
            what,
            format!("solution is not stabilizing (closed-loop abscissa {abscissa:.3e})"),
        ));
    }
    Ok(x)
}

/// The baseline's gains for one formation graph (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct ZcDesign {
    /// State feedback `K` (1 x 2, per axis): `eig(A + B K)` = [`ZcDesign::feedback_poles`].
    pub k: DMatrix<f64>,
    /// The poles `K` places (rad/s).
    pub feedback_poles: Vec<C64>,
    /// Riccati weight `Q` (2 x 2).
    pub q: DMatrix<f64>,
    /// Riccati weight `R` (1 x 1).
    pub r: DMatrix<f64>,
    /// Stabilizing solution `P` of `A P + P A^T + Q - P C^T R^-1 C P = 0`.
    pub riccati: DMatrix<f64>,
    /// Observer gain `F = P C^T R^-1` (2 x 1).
    pub observer_gain: DMatrix<f64>,
    /// Coupling gain `c = 1 / (2 min_k Re lambda_k)`.
    pub coupling: f64,
    /// `min_k Re lambda_k` over the nonzero Laplacian eigenvalues.
    pub min_re_lambda: f64,
}

impl ZcDesign {
    /// Designs the gains for `graph` with `K` placing `feedback_poles` (two, per axis), the
    /// Riccati weights `q` (2 x 2) and `r` (1 x 1) and the coupling gain at its bound
    /// `1 / (2 min Re lambda_k)`.
    pub fn new(
        graph: &SensingGraph,
        feedback_poles: &[C64],
        q: DMatrix<f64>,
        r: DMatrix<f64>,
    ) -> Result<Self> {
        let (a, b, c) = double_integrator();
        let k = place_poles(&a, &b, feedback_poles)?;
        // filter ARE = control ARE of the dual pair (A^T, C^T)
        let p = care(&a.transpose(), &c.transpose(), &q, &r)?;
        let r_inv = r
            .clone()
            .try_inverse()
            .ok_or_else(|| CoreError::numerical("Riccati equation", "R is singular"))?;
        let f = &p * c.transpose() * r_inv;
        let model = FormationModel::new(graph)?;
        let min_re_lambda = model
            .modes
            .iter()
            .map(|m| m.lambda.re)
            .fold(f64::INFINITY, f64::min);
        if !(min_re_lambda.is_finite() && min_re_lambda > 0.0) {
            return Err(CoreError::numerical(
                "Zhang-Chen coupling gain",
                format!("min Re lambda over the nonzero Laplacian eigenvalues is {min_re_lambda}, not > 0"),
            ));
        }
        Ok(ZcDesign {
            k,
            feedback_poles: feedback_poles.to_vec(),
            q,
            r,
            riccati: p,
            observer_gain: f,
            coupling: 1.0 / (2.0 * min_re_lambda),
            min_re_lambda,
        })
    }

    /// The paper's baseline: `K` places `-2, -2`, `Q = I`, `R = I`.
    pub fn paper(graph: &SensingGraph) -> Result<Self> {
        ZcDesign::new(
            graph,
            &[C64::new(-2.0, 0.0), C64::new(-2.0, 0.0)],
            DMatrix::identity(2, 2),
            DMatrix::identity(1, 1),
        )
    }

    /// `A + B K` (2 x 2).
    pub fn feedback_matrix(&self) -> DMatrix<f64> {
        let (a, b, _) = double_integrator();
        a + b * &self.k
    }

    /// The observer-error block `A - c lambda F C` of one Laplacian eigenvalue, as a real
    /// matrix (realified, 4 x 4, when `lambda` is complex).
    pub fn observer_block(&self, lambda: C64) -> DMatrix<f64> {
        let (a, _, c) = double_integrator();
        let fc = &self.observer_gain * c * self.coupling;
        let re = &a - &fc * lambda.re;
        if lambda.im == 0.0 {
            return re;
        }
        let im = -&fc * lambda.im;
        linalg::realify_parts(&re, &im)
    }

    /// The formation poles per axis (rad/s, sorted): `eig(A + B K)` and `eig(A - c lambda_k F C)`
    /// for every nonzero Laplacian eigenvalue `lambda_k` (with multiplicity; `4 (N - 1)` in all).
    pub fn formation_poles(&self, model: &FormationModel) -> Result<Vec<C64>> {
        let fb = linalg::eigenvalues(&self.feedback_matrix())?;
        let mut out = Vec::new();
        for mode in &model.modes {
            let obs = linalg::eigenvalues(&self.observer_block(mode.lambda))?;
            let copies = if mode.is_complex() { 2 } else { 1 };
            for _ in 0..mode.multiplicity {
                for _ in 0..copies {
                    out.extend_from_slice(&fb);
                }
                out.extend_from_slice(&obs);
            }
        }
        linalg::sort_complex(&mut out);
        Ok(out)
    }

    /// The continuous closed loop of the whole formation on one axis, state
    /// `(x_1, ..., x_N, v_1, ..., v_N)` (formation coordinates, each 2), size `4 N`:
    /// `x' = (I (x) A) x + (I (x) B K) v`,
    /// `v' = (L (x) c F C) x + (I (x) (A + B K) - L (x) c F C) v`.
    pub fn closed_loop(&self, laplacian: &DMatrix<f64>) -> DMatrix<f64> {
        let (a, b, c) = double_integrator();
        let n = laplacian.nrows();
        let i = DMatrix::<f64>::identity(n, n);
        let lfc = laplacian.kronecker(&(&self.observer_gain * c * self.coupling));
        let mut m = DMatrix::zeros(4 * n, 4 * n);
        m.view_mut((0, 0), (2 * n, 2 * n))
            .copy_from(&i.kronecker(&a));
        m.view_mut((0, 2 * n), (2 * n, 2 * n))
            .copy_from(&i.kronecker(&(&b * &self.k)));
        m.view_mut((2 * n, 0), (2 * n, 2 * n)).copy_from(&lfc);
        m.view_mut((2 * n, 2 * n), (2 * n, 2 * n))
            .copy_from(&(i.kronecker(&self.feedback_matrix()) - &lfc));
        m
    }

    /// The observer sampled at `dt` (exact ZOH of `(A + B K, c F)` with `w_i` held):
    /// `(Phi, Gamma)`.
    pub fn discretize(&self, dt: f64) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        zoh(
            &self.feedback_matrix(),
            &(&self.observer_gain * self.coupling),
            dt,
        )
    }

    /// The sampled-data closed loop on one axis over one period `dt` (plant and observer exact
    /// ZOH, as [`simulate`] runs it), state `(x_1, ..., x_N, v_1, ..., v_N)`:
    /// `x+ = (I (x) A_d) x + (I (x) B_d K) v`,
    /// `v+ = (L (x) Gamma C) x + (I (x) Phi - L (x) Gamma C) v`.
    pub fn sampled_closed_loop(&self, laplacian: &DMatrix<f64>, dt: f64) -> Result<DMatrix<f64>> {
        let (a, b, c) = double_integrator();
        let (ad, bd) = zoh(&a, &b, dt)?;
        let (phi, gam) = self.discretize(dt)?;
        let n = laplacian.nrows();
        let i = DMatrix::<f64>::identity(n, n);
        let lgc = laplacian.kronecker(&(&gam * c));
        let mut m = DMatrix::zeros(4 * n, 4 * n);
        m.view_mut((0, 0), (2 * n, 2 * n))
            .copy_from(&i.kronecker(&ad));
        m.view_mut((0, 2 * n), (2 * n, 2 * n))
            .copy_from(&i.kronecker(&(bd * &self.k)));
        m.view_mut((2 * n, 0), (2 * n, 2 * n)).copy_from(&lgc);
        m.view_mut((2 * n, 2 * n), (2 * n, 2 * n))
            .copy_from(&(i.kronecker(&phi) - &lgc));
        Ok(m)
    }
}

/// One agent of the baseline: its observers (one per axis), neighbours and sampled gains.
#[derive(Debug, Clone, PartialEq)]
pub struct ZcAgent {
    index: usize,
    dof: usize,
    shape: Vector3<f64>,
    neighbours: Vec<Neighbour>,
    phi: Matrix2<f64>,
    gamma: Vector2<f64>,
    k: RowVector2<f64>,
    v: [Vector2<f64>; 3],
}

impl ZcAgent {
    /// Agent `index` (0-based) of `formation` with the baseline gains `design` sampled at `dt`
    /// (s). Observers start at 0.
    pub fn from_formation(
        formation: &Formation,
        index: usize,
        design: &ZcDesign,
        dt: f64,
    ) -> Result<Self> {
        let n = formation.agents();
        if index >= n {
            return Err(CoreError::dimension(
                "agent index",
                format!("agent 1..={n}"),
                format!("agent {}", index + 1),
            ));
        }
        let (phi, gam) = design.discretize(dt)?;
        let neighbours = formation
            .graph
            .neighbours(index)
            .into_iter()
            .map(|(j, w)| Neighbour {
                index: j,
                weight: w,
                shape: formation.shape[j],
            })
            .collect();
        Ok(ZcAgent {
            index,
            dof: formation.dof,
            shape: formation.shape[index],
            neighbours,
            phi: Matrix2::from_fn(|i, j| phi[(i, j)]),
            gamma: Vector2::new(gam[(0, 0)], gam[(1, 0)]),
            k: RowVector2::new(design.k[(0, 0)], design.k[(0, 1)]),
            v: [Vector2::zeros(); 3],
        })
    }

    /// Index (0-based).
    pub fn index(&self) -> usize {
        self.index
    }

    /// The neighbours (graph order).
    pub fn neighbours(&self) -> &[Neighbour] {
        &self.neighbours
    }

    /// Observer states `v_i` per axis (estimated formation position and velocity, m and m/s).
    pub fn state(&self) -> &[Vector2<f64>; 3] {
        &self.v
    }

    /// What this agent sends its neighbours' observers at this sample: `C v_i` per axis (m,
    /// zero beyond dof).
    pub fn output(&self) -> Vector3<f64> {
        let mut y = Vector3::zeros();
        for a in 0..self.dof {
            y[a] = self.v[a][0];
        }
        y
    }

    fn find<'a>(
        &self,
        list: &'a [(usize, Vector3<f64>)],
        j: usize,
        what: &str,
    ) -> Result<&'a Vector3<f64>> {
        let mut hits = list.iter().filter(|(k, _)| *k == j);
        let first = hits.next().ok_or_else(|| {
            CoreError::dimension(
                format!("{what} of agent {}", self.index + 1),
                "one value from each neighbour",
                format!("none from agent {}", j + 1),
            )
        })?;
        if hits.next().is_some() {
            return Err(CoreError::dimension(
                format!("{what} of agent {}", self.index + 1),
                "one value from each neighbour",
                format!("two from agent {}", j + 1),
            ));
        }
        if first.1.iter().any(|x| !x.is_finite()) {
            return Err(CoreError::numerical(
                format!("{what} of agent {}", self.index + 1),
                format!("value from agent {} is not finite", j + 1),
            ));
        }
        Ok(&first.1)
    }

    /// One sample: `u_i(t_k) = K v_i + u_i^F` (m/s^2, held on `[t_k, t_k + dt)`) from the
    /// measurements `(j, delta_ij)`, the neighbours' observer outputs `(j, C v_j(t_k))` and the
    /// pilot's broadcast; then `v_i <- Phi v_i + Gamma w_i`. A missing, duplicate or non-finite
    /// value is an error and leaves the state untouched; values from non-neighbours are ignored.
    pub fn step(
        &mut self,
        measurements: &[(usize, Vector3<f64>)],
        neighbour_outputs: &[(usize, Vector3<f64>)],
        steering: &SteeringCommand,
    ) -> Result<Vector3<f64>> {
        if !steering.is_finite() || steering.q.norm() == 0.0 {
            return Err(CoreError::numerical(
                format!("steering input of agent {}", self.index + 1),
                "not finite or zero quaternion",
            ));
        }
        let rot = steering.q.rotation();
        let own = self.output();
        let mut w = Vector3::zeros();
        for nb in &self.neighbours {
            let d = self.find(measurements, nb.index, "measurements")?;
            let y = self.find(neighbour_outputs, nb.index, "neighbour observer outputs")?;
            let eta = d - reference_offset(&rot, &self.shape, &nb.shape);
            w += (eta - (own - y)) * nb.weight;
        }
        let vs = VirtualStructure {
            q: steering.q,
            omega: steering.omega,
        };
        let uff = vs.reference(&self.shape, &steering.tau).acceleration + steering.f;
        let mut u = Vector3::zeros();
        for a in 0..self.dof {
            u[a] = (self.k * self.v[a])[0] + uff[a];
            self.v[a] = self.phi * self.v[a] + self.gamma * w[a];
        }
        Ok(u)
    }
}

/// Runs `scenario` of `formation` with the baseline `design` at sample time `dt` (s), in the
/// lockstep order of [`crate::sim::simulate`] with one communication round per sample: at
/// `t_k` the plant produces the measurements and the steering point, the pilot its command,
/// every agent publishes `C v_i(t_k)`, then every agent computes `u_i(t_k)` and the plant
/// advances. Same plant, pilot, disturbances, noise and records (formation errors per edge) as
/// the paper's controller gets.
pub fn simulate(
    formation: &Formation,
    design: &ZcDesign,
    scenario: &Scenario,
    dt: f64,
) -> Result<SimResult> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(CoreError::numerical(
            "baseline simulation",
            format!("sample time must be finite and > 0, got {dt}"),
        ));
    }
    let n = formation.agents();
    let dof = formation.dof;
    let mut plant = Plant::new(formation, scenario, dt)?;
    let mut pilot = Pilot::new(&scenario.pilot, dof, dt)?;
    let mut agents = (0..n)
        .map(|i| ZcAgent::from_formation(formation, i, design, dt))
        .collect::<Result<Vec<_>>>()?;
    let edges = formation.graph.edges();
    let steps = ((scenario.duration / dt).round() as usize).max(1);
    let mut records = Vec::with_capacity(steps + 1);
    for k in 0..=steps {
        let t = plant.time();
        let (ps, vs) = plant.steering_point();
        let cmd = pilot.step(t, Some((ps, vs)));
        let sent: Vec<(usize, Vector3<f64>)> =
            agents.iter().map(|a| (a.index(), a.output())).collect();
        let u = agents
            .iter_mut()
            .enumerate()
            .map(|(i, a)| a.step(&plant.measurements(i), &sent, &cmd))
            .collect::<Result<Vec<_>>>()?;
        let p = plant.positions();
        let formation_errors = crate::sim::formation_errors(formation, p, &cmd);
        records.push(StepRecord {
            t,
            p: p.to_vec(),
            v: plant.velocities().to_vec(),
            u: u.clone(),
            steering_point: ps,
            steering_velocity: vs,
            steering: cmd,
            formation_errors,
        });
        if k < steps {
            plant.step(&u)?;
        }
    }
    Ok(SimResult::from_records(dof, dt, edges.to_vec(), records))
}

/// Formation errors relative to one agent, over a run (the quantities of Figs. 7 and 9).
#[derive(Debug, Clone, PartialEq)]
pub struct PairErrors {
    /// The reference agent r (0-based; agent 1 of the paper is 0).
    pub reference: usize,
    /// The other agents j (0-based), in increasing order.
    pub others: Vec<usize>,
    /// Sample times t_k (s).
    pub t: Vec<f64>,
    /// `|e_rj(t_k)|` per other agent (outer index as `others`), m.
    pub pairs: Vec<Vec<f64>>,
    /// `||(e_rj)_j||(t_k)`, the stacked norm over every other agent, m.
    pub stacked: Vec<f64>,
}

/// `e_rj(t_k) = (p_r - p_j) - R(q^F(t_k)) (delta-bar_r - delta-bar_j)` (first `dof` axes) for
/// every agent `j != reference`, from a run's records (module documentation).
pub fn pair_errors(
    formation: &Formation,
    result: &SimResult,
    reference: usize,
) -> Result<PairErrors> {
    let n = formation.agents();
    if reference >= n {
        return Err(CoreError::dimension(
            "reference agent",
            format!("agent 1..={n}"),
            format!("agent {}", reference + 1),
        ));
    }
    let others: Vec<usize> = (0..n).filter(|&j| j != reference).collect();
    let mut pairs = vec![Vec::with_capacity(result.records.len()); others.len()];
    let mut stacked = Vec::with_capacity(result.records.len());
    let mut t = Vec::with_capacity(result.records.len());
    for rec in &result.records {
        if rec.p.len() != n {
            return Err(CoreError::dimension(
                "run records",
                format!("{n} agents"),
                rec.p.len().to_string(),
            ));
        }
        let rot = rec.steering.q.rotation();
        let mut sq = 0.0;
        for (slot, &j) in others.iter().enumerate() {
            let mut e = rec.p[reference]
                - rec.p[j]
                - reference_offset(&rot, &formation.shape[reference], &formation.shape[j]);
            for a in formation.dof..3 {
                e[a] = 0.0;
            }
            let norm = e.norm();
            sq += norm * norm;
            pairs[slot].push(norm);
        }
        stacked.push(sq.sqrt());
        t.push(rec.t);
    }
    Ok(PairErrors {
        reference,
        others,
        t,
        pairs,
        stacked,
    })
}

/// Settling time, final and peak value of an error signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorFigures {
    /// The last sample time at which `|e(t) - e(t_K)| > band * max e` (s); the first sample
    /// time when the signal never leaves the band.
    pub settling_time: f64,
    /// `e(t_K)` (m).
    pub final_error: f64,
    /// `max_k e(t_k)` (m).
    pub peak_error: f64,
}

/// [`ErrorFigures`] of the samples `e(t_k)` (same length as `t`, at least one sample; `band`
/// is a fraction of the peak, [`SETTLING_BAND`] in the comparison).
pub fn error_figures(t: &[f64], e: &[f64], band: f64) -> Result<ErrorFigures> {
    if t.is_empty() || t.len() != e.len() {
        return Err(CoreError::dimension(
            "error figures",
            "as many error samples as times, at least one",
            format!("{} times, {} samples", t.len(), e.len()),
        ));
    }
    if e.iter().chain(t).any(|x| !x.is_finite()) {
        return Err(CoreError::numerical(
            "error figures",
            "non-finite sample (the run diverged)",
        ));
    }
    let final_error = *e.last().expect("non-empty");
    let peak_error = e.iter().copied().fold(0.0, f64::max);
    let tol = band * peak_error;
    let settling_time = t
        .iter()
        .zip(e)
        .filter(|(_, x)| (**x - final_error).abs() > tol)
        .map(|(t, _)| *t)
        .next_back()
        .unwrap_or(t[0]);
    Ok(ErrorFigures {
        settling_time,
        final_error,
        peak_error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Pilot as PilotSpec;

    fn paper() -> Formation {
        let text = include_str!("../../config/paper_case.yaml");
        Formation::from_yaml_str(text, "paper_case.yaml").unwrap()
    }

    #[test]
    fn pole_placement_puts_the_double_integrator_at_minus_two() {
        let (a, b, _) = double_integrator();
        let two = [C64::new(-2.0, 0.0), C64::new(-2.0, 0.0)];
        let k = place_poles(&a, &b, &two).unwrap();
        assert!(
            (k[(0, 0)] + 4.0).abs() < 1e-14 && (k[(0, 1)] + 4.0).abs() < 1e-14,
            "{k}"
        );
        // complex pair, and the characteristic polynomial of A + B K
        let pair = [C64::new(-1.0, 2.0), C64::new(-1.0, -2.0)];
        let k = place_poles(&a, &b, &pair).unwrap();
        let ev = linalg::eigenvalues(&(&a + &b * &k)).unwrap();
        assert!(
            (ev[0] - pair[1]).norm() < 1e-12 && (ev[1] - pair[0]).norm() < 1e-12,
            "{ev:?}"
        );
        assert!(place_poles(&a, &b, &[C64::new(-1.0, 1.0), C64::new(-2.0, 0.0)]).is_err());
        assert!(place_poles(&a, &b, &two[..1]).is_err());
    }

    #[test]
    fn riccati_solutions_satisfy_their_equations() {
        // filter ARE of the double integrator with Q = R = I: P = [[sqrt 3, 1], [1, sqrt 3]]
        let (a, _, c) = double_integrator();
        let q = DMatrix::identity(2, 2);
        let r = DMatrix::identity(1, 1);
        let p = care(&a.transpose(), &c.transpose(), &q, &r).unwrap();
        let s3 = 3f64.sqrt();
        let want = DMatrix::from_row_slice(2, 2, &[s3, 1.0, 1.0, s3]);
        assert!((&p - &want).norm() < 1e-12, "{p}");
        let res = &a * &p + &p * a.transpose() + &q - &p * c.transpose() * &c * &p;
        assert!(res.norm() < 1e-9, "residual {}", res.norm());
        // a less friendly case: unstable, coupled, 3 states, 2 inputs
        let a3 = DMatrix::from_row_slice(3, 3, &[0.5, 1.0, 0.0, -2.0, 0.3, 1.0, 0.0, 4.0, -1.0]);
        let b3 = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 0.0, 0.2, 1.0]);
        let q3 = DMatrix::from_row_slice(3, 3, &[2.0, 0.5, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0, 3.0]);
        let r3 = DMatrix::from_row_slice(2, 2, &[1.0, 0.1, 0.1, 0.5]);
        let x = care(&a3, &b3, &q3, &r3).unwrap();
        let r_inv = r3.clone().try_inverse().unwrap();
        let res = care_residual(&a3, &b3, &q3, &r_inv, &x);
        assert!(
            res.norm() < 1e-9 * (1.0 + x.norm()),
            "residual {}",
            res.norm()
        );
        assert!(linalg::min_sym_eigenvalue(&x) > 0.0);
        let acl = &a3 - &b3 * &r_inv * b3.transpose() * &x;
        assert!(linalg::eigenvalues(&acl)
            .unwrap()
            .iter()
            .all(|z| z.re < 0.0));
        // no stabilizing solution: an unobservable, undamped mode on the imaginary axis
        let osc = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -1.0, 0.0]);
        let zero_b = DMatrix::zeros(2, 1);
        assert!(care(&osc, &zero_b, &DMatrix::zeros(2, 2), &r).is_err());
    }

    #[test]
    fn paper_design_gains_and_coupling() {
        let f = paper();
        let d = ZcDesign::paper(&f.graph).unwrap();
        let s3 = 3f64.sqrt();
        assert!(
            (d.observer_gain[(0, 0)] - s3).abs() < 1e-12
                && (d.observer_gain[(1, 0)] - 1.0).abs() < 1e-12
        );
        // the coupling sits on the bound c = 1 / (2 min Re lambda) of the nonzero eigenvalues of L
        let ev = linalg::eigenvalues(&f.graph.laplacian()).unwrap();
        let min_re = ev
            .iter()
            .filter(|z| z.norm() > 1e-9)
            .map(|z| z.re)
            .fold(f64::INFINITY, f64::min);
        assert!((d.min_re_lambda - min_re).abs() < 1e-10, "{ev:?}");
        assert!((d.coupling * 2.0 * min_re - 1.0).abs() < 1e-10);
        assert!(linalg::eigenvalues(&d.feedback_matrix())
            .unwrap()
            .iter()
            .all(|z| (z - C64::new(-2.0, 0.0)).norm() < 1e-7));
    }

    #[test]
    fn baseline_modal_poles_are_stable_and_match_the_full_closed_loop() {
        let f = paper();
        let d = ZcDesign::paper(&f.graph).unwrap();
        let model = FormationModel::new(&f.graph).unwrap();
        let poles = d.formation_poles(&model).unwrap();
        let n = f.agents();
        assert_eq!(poles.len(), 4 * (n - 1));
        let abscissa = poles.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        assert!(abscissa < -0.1, "{poles:?}");
        // Riccati bound: every observer block is Lyapunov-stable with P, margin -Q
        for mode in &model.modes {
            let blk = d.observer_block(mode.lambda);
            assert!(linalg::eigenvalues(&blk)
                .unwrap()
                .iter()
                .all(|z| z.re < 0.0));
        }
        // full closed loop (4N): the formation poles plus eig(A + B K) of the lambda = 0 mode
        // (-2, -2) and the steering point's double integrator (0, 0)
        let mut want = poles.clone();
        want.extend_from_slice(&[C64::new(-2.0, 0.0), C64::new(-2.0, 0.0)]);
        want.extend_from_slice(&[C64::new(0.0, 0.0), C64::new(0.0, 0.0)]);
        linalg::sort_complex(&mut want);
        let got = linalg::eigenvalues(&d.closed_loop(&f.graph.laplacian())).unwrap();
        assert_eq!(got.len(), want.len());
        // greedy matching; double roots (-2, 0) are defective: error ~ sqrt(eps)
        let mut used = vec![false; got.len()];
        for w in &want {
            let (idx, dist) = got
                .iter()
                .enumerate()
                .filter(|(i, _)| !used[*i])
                .map(|(i, z)| (i, (z - w).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            assert!(dist < 1e-6, "pole {w} not in the full closed loop: {got:?}");
            used[idx] = true;
        }
        // sampled at 100 Hz: all but the steering point's two unit eigenvalues inside |z| < 1,
        // and near e^{s dt}
        let dt = 0.01;
        let zs =
            linalg::eigenvalues(&d.sampled_closed_loop(&f.graph.laplacian(), dt).unwrap()).unwrap();
        // (the double root at z = 1 splits by ~sqrt(eps))
        let at_one = zs.iter().filter(|z| (*z - 1.0).norm() < 1e-6).count();
        assert_eq!(at_one, 2, "{zs:?}");
        let radius = zs
            .iter()
            .filter(|z| (*z - 1.0).norm() >= 1e-6)
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        assert!(radius < 1.0 - 1e-3, "{zs:?}");
        // the slowest sampled mode decays as the slowest continuous one (the hold of the
        // exchanged observer outputs moves the clustered poles near -2 by O(dt), not this one)
        let sampled_decay = radius.ln() / dt;
        println!("continuous abscissa {abscissa:.4}, sampled {sampled_decay:.4}; poles {poles:?}");
        assert!(
            (sampled_decay - abscissa).abs() < 0.02,
            "{sampled_decay} vs {abscissa}"
        );
    }

    #[test]
    fn lockstep_equals_the_sampled_closed_loop() {
        // sim1 (pilot holds, no disturbance): per axis the run is X+ = M X from x = formation
        // coordinates, v = 0
        let f = paper();
        let d = ZcDesign::paper(&f.graph).unwrap();
        let sc = f.scenario("sim1").unwrap().clone();
        assert_eq!(sc.pilot, PilotSpec::Hold);
        let dt = f.sample_time;
        let res = simulate(&f, &d, &sc, dt).unwrap();
        let m = d.sampled_closed_loop(&f.graph.laplacian(), dt).unwrap();
        let n = f.agents();
        for axis in 0..2 {
            let mut x = DMatrix::zeros(4 * n, 1);
            for i in 0..n {
                x[2 * i] = sc.initial_positions[i][axis] - f.shape[i][axis];
                x[2 * i + 1] = sc.initial_velocities[i][axis];
            }
            for rec in &res.records {
                for i in 0..n {
                    let p = rec.p[i][axis] - f.shape[i][axis];
                    assert!(
                        (p - x[2 * i]).abs() < 1e-10,
                        "t = {}: {p} vs {}",
                        rec.t,
                        x[2 * i]
                    );
                }
                x = &m * x;
            }
        }
        // the steering point stays where it started (Theorem 1's analogue with v(0) = 0)
        let ps0 = res.records[0].steering_point;
        for rec in &res.records {
            assert!((rec.steering_point - ps0).norm() < 1e-9, "{}", rec.t);
        }
    }

    #[test]
    fn steady_state_error_under_sim2_is_the_closed_loops_static_gain() {
        // In steady state the pilot's integral steering cancels the gamma-average of the
        // disturbances (f^F = -gamma f), so agent i feels f_i - gamma f; the sampled loop's
        // fixed points are the continuous loop's (module docs), so the final pair errors of
        // the lockstep run must equal the solution of M X = -E (f - 1 gamma f) per axis.
        let f = paper();
        let d = ZcDesign::paper(&f.graph).unwrap();
        let sc = f.scenario("sim2").unwrap().clone();
        let res = simulate(&f, &d, &sc, f.sample_time).unwrap();
        let errs = pair_errors(&f, &res, 0).unwrap();
        let n = f.agents();
        let gamma = f.graph.gamma().unwrap();
        let dist = &sc.disturbances.as_ref().unwrap().1;
        let m = d.closed_loop(&f.graph.laplacian());
        let mut want = vec![nalgebra::Vector3::<f64>::zeros(); n];
        for axis in 0..2 {
            let mean: f64 = (0..n).map(|i| gamma[i] * dist[i][axis]).sum();
            let mut rhs = DMatrix::zeros(4 * n, 1);
            for i in 0..n {
                rhs[2 * i + 1] = -(dist[i][axis] - mean);
            }
            let x = m.clone().svd(true, true).solve(&rhs, 1e-10).unwrap();
            assert!((&m * &x - &rhs).norm() < 1e-9, "not in the range of M");
            for i in 0..n {
                want[i][axis] = x[2 * i];
            }
        }
        for (slot, &j) in errs.others.iter().enumerate() {
            let e = (want[0] - want[j]).norm();
            let got = *errs.pairs[slot].last().unwrap();
            assert!(
                (got - e).abs() < 1e-6 * (1.0 + e),
                "e_1{}: {got} vs {e}",
                j + 1
            );
        }
        let stacked = *errs.stacked.last().unwrap();
        println!("baseline steady-state error under sim2: {stacked:.4} m");
        assert!(stacked > 1.0);
    }

    #[test]
    fn in_formation_without_disturbance_stays_in_formation() {
        let f = paper();
        let d = ZcDesign::paper(&f.graph).unwrap();
        let mut sc = f.scenario("sim2").unwrap().clone();
        sc.disturbances = None;
        sc.duration = 5.0;
        let res = simulate(&f, &d, &sc, f.sample_time).unwrap();
        assert!(
            res.summary.peak_formation_error < 1e-12,
            "{:?}",
            res.summary
        );
    }

    #[test]
    fn agent_rejects_missing_or_bad_inputs() {
        let f = paper();
        let d = ZcDesign::paper(&f.graph).unwrap();
        let mut a = ZcAgent::from_formation(&f, 1, &d, 0.01).unwrap();
        let s = SteeringCommand::default();
        // agent 2 at (-1, 1) measures agents 3 (-1, -1) and 4 (1, -1): in formation
        let meas = vec![
            (2, Vector3::new(0.0, 2.0, 0.0)),
            (3, Vector3::new(-2.0, 2.0, 0.0)),
        ];
        let outs = vec![(2, Vector3::zeros()), (3, Vector3::zeros())];
        let e = a.step(&meas[..1], &outs, &s).unwrap_err().to_string();
        assert!(
            e.contains("measurements of agent 2") && e.contains("agent 4"),
            "{e}"
        );
        let e = a.step(&meas, &outs[..1], &s).unwrap_err().to_string();
        assert!(
            e.contains("observer outputs") && e.contains("agent 4"),
            "{e}"
        );
        let bad = vec![(2, Vector3::new(f64::NAN, 0.0, 0.0)), meas[1]];
        assert!(a.step(&bad, &outs, &s).is_err());
        assert_eq!(a.state(), &[Vector2::zeros(); 3]);
        // in formation with zero observers: no command, no observer motion
        let u = a.step(&meas, &outs, &s).unwrap();
        assert!(u.norm() < 1e-15 && a.output().norm() < 1e-15);
        assert!(ZcAgent::from_formation(&f, 4, &d, 0.01).is_err());
    }

    #[test]
    fn error_figures_by_hand() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0];
        let e = [0.0, 1.0, 0.5, 0.21, 0.2];
        let fig = error_figures(&t, &e, 0.02).unwrap();
        assert_eq!(fig.peak_error, 1.0);
        assert_eq!(fig.final_error, 0.2);
        // |0.21 - 0.2| = 0.01 <= 0.02: settled from t = 3; |0.5 - 0.2| > 0.02 at t = 2
        assert_eq!(fig.settling_time, 2.0);
        let flat = error_figures(&t, &[0.0; 5], 0.02).unwrap();
        assert_eq!(flat.settling_time, 0.0);
        assert!(error_figures(&t, &e[..3], 0.02).is_err());
        assert!(error_figures(&t, &[0.0, f64::NAN, 0.0, 0.0, 0.0], 0.02).is_err());
    }
}
