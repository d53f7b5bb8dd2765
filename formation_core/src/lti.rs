//! The shared controller (20)-(21), the plant (1), their exact zero-order-hold discretization,
//! and SISO controller construction from a transfer function or from desired closed-loop poles.
//!
//! Controller: `xi' = F xi + G eta`, `u = K xi + H eta`, with `F: q x q`, `G: q x n`,
//! `K: n x q`, `H: n x n`. With integral action (38) the first `n` states integrate `eta`:
//! `F = [[0, 0], [G1, F~]]`, `G = [[I], [G2]]`. Polynomials are coefficient lists in descending
//! powers of `s`.

use nalgebra::{DMatrix, DVector};

use crate::error::{CoreError, Result};
use crate::linalg::{self, C64};

/// The shared dynamic output-feedback controller (F, G, K, H), continuous time.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    /// F (q x q)
    pub f: DMatrix<f64>,
    /// G (q x n)
    pub g: DMatrix<f64>,
    /// K (n x q)
    pub k: DMatrix<f64>,
    /// H (n x n)
    pub h: DMatrix<f64>,
}

impl Controller {
    /// Checks shapes and finiteness. `source` and the field names go into errors.
    pub fn new(
        f: DMatrix<f64>,
        g: DMatrix<f64>,
        k: DMatrix<f64>,
        h: DMatrix<f64>,
        source: &str,
    ) -> Result<Self> {
        let q = f.nrows();
        let n = h.nrows();
        let shape = |m: &DMatrix<f64>| format!("{}x{}", m.nrows(), m.ncols());
        if q == 0 || f.ncols() != q {
            return Err(CoreError::config(
                source,
                "controller.F",
                format!("must be square q x q with q >= 1, got {}", shape(&f)),
            ));
        }
        if n == 0 || h.ncols() != n {
            return Err(CoreError::config(
                source,
                "controller.H",
                format!("must be square n x n with n >= 1, got {}", shape(&h)),
            ));
        }
        if g.shape() != (q, n) {
            return Err(CoreError::config(
                source,
                "controller.G",
                format!("must be {q}x{n} (q x n, from F and H), got {}", shape(&g)),
            ));
        }
        if k.shape() != (n, q) {
            return Err(CoreError::config(
                source,
                "controller.K",
                format!("must be {n}x{q} (n x q, from F and H), got {}", shape(&k)),
            ));
        }
        for (name, m) in [("F", &f), ("G", &g), ("K", &k), ("H", &h)] {
            if let Some(idx) = m.iter().position(|x| !x.is_finite()) {
                let (i, j) = (idx % m.nrows(), idx / m.nrows());
                return Err(CoreError::config(
                    source,
                    format!("controller.{name}[{i}][{j}]"),
                    "is not finite",
                ));
            }
        }
        Ok(Controller { f, g, k, h })
    }

    /// Controller order q.
    pub fn order(&self) -> usize {
        self.f.nrows()
    }

    /// Number of measured axes n.
    pub fn dof(&self) -> usize {
        self.h.nrows()
    }

    /// Whether the structure (38) holds: first n rows of F zero, first n rows of G = I.
    pub fn has_integral_structure(&self) -> bool {
        let n = self.dof();
        if self.order() < n {
            return false;
        }
        let f_ok = self.f.rows(0, n).iter().all(|&x| x == 0.0);
        let g_ok = self.g.rows(0, n) == DMatrix::identity(n, n);
        f_ok && g_ok
    }

    /// The same controller applied independently on each of `axes` axes: `I (x) F`, etc.
    /// (states ordered axis by axis).
    pub fn per_axis(&self, axes: usize) -> Controller {
        let i = DMatrix::identity(axes, axes);
        Controller {
            f: i.kronecker(&self.f),
            g: i.kronecker(&self.g),
            k: i.kronecker(&self.k),
            h: i.kronecker(&self.h),
        }
    }

    /// Eigenvalues of F (the controller's own poles).
    pub fn poles(&self) -> Result<Vec<C64>> {
        linalg::eigenvalues(&self.f)
    }

    /// Exact zero-order-hold discretization at sample time `dt` (eta held over each period).
    pub fn discretize(&self, dt: f64) -> Result<DiscreteController> {
        let (phi, gam) = zoh(&self.f, &self.g, dt)?;
        Ok(DiscreteController {
            phi,
            gamma: gam,
            k: self.k.clone(),
            h: self.h.clone(),
            dt,
        })
    }

    /// Transfer function of a SISO controller, `(num, den)` descending, den monic.
    pub fn transfer_function(&self) -> Result<(Vec<f64>, Vec<f64>)> {
        if self.dof() != 1 {
            return Err(CoreError::dimension(
                "transfer function",
                "SISO controller (n = 1)",
                format!("n = {}", self.dof()),
            ));
        }
        // den = det(sI - F) via the characteristic polynomial of F from its eigenvalues;
        // num = det(sI - F + G K) - det(sI - F) + H det(sI - F)   (matrix determinant lemma)
        let den = char_poly(&self.f)?;
        let fk = &self.f - &self.g * &self.k;
        let den2 = char_poly(&fk)?;
        let h = self.h[(0, 0)];
        // K (sI - F)^-1 G = (det(sI - F + G K) - det(sI - F)) / det(sI - F)
        let mut num: Vec<f64> = den2.iter().zip(den.iter()).map(|(a, b)| a - b).collect();
        for (x, d) in num.iter_mut().zip(den.iter()) {
            *x += h * d;
        }
        Ok((trim_leading(num), den))
    }
}

fn trim_leading(mut p: Vec<f64>) -> Vec<f64> {
    while p.len() > 1 && p[0].abs() < 1e-13 * p.iter().map(|x| x.abs()).fold(0.0, f64::max) {
        p.remove(0);
    }
    p
}

/// Monic characteristic polynomial det(sI - A), descending coefficients, from eigenvalues.
pub fn char_poly(a: &DMatrix<f64>) -> Result<Vec<f64>> {
    let ev = linalg::eigenvalues(a)?;
    let mut p = vec![C64::new(1.0, 0.0)];
    for l in ev {
        let mut next = vec![C64::new(0.0, 0.0); p.len() + 1];
        for (i, c) in p.iter().enumerate() {
            next[i] += c;
            next[i + 1] -= c * l;
        }
        p = next;
    }
    Ok(p.iter().map(|c| c.re).collect())
}

/// Exact ZOH: `Phi = e^{A dt}`, `Gamma = int_0^dt e^{A s} ds B`, from the exponential of the
/// augmented matrix `[[A, B], [0, 0]] dt`.
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, dt: f64) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(CoreError::numerical(
            "zero-order hold",
            format!("sample time must be finite and > 0, got {dt}"),
        ));
    }
    let (n, m) = (a.nrows(), b.ncols());
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * dt));
    let e = aug.exp();
    if e.iter().any(|x| !x.is_finite()) {
        return Err(CoreError::numerical(
            "zero-order hold",
            "matrix exponential overflowed",
        ));
    }
    Ok((
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    ))
}

/// The controller sampled at `dt`: `xi[k+1] = Phi xi[k] + Gamma eta[k]`, `u[k] = K xi[k] + H eta[k]`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteController {
    /// e^{F dt}
    pub phi: DMatrix<f64>,
    /// int e^{F s} ds G
    pub gamma: DMatrix<f64>,
    /// K
    pub k: DMatrix<f64>,
    /// H
    pub h: DMatrix<f64>,
    /// sample time, s
    pub dt: f64,
}

impl DiscreteController {
    /// Checks shapes, finiteness and `dt > 0` of a controller given directly in discrete time
    /// (a `controller_discrete:` gains file). `source` and the field names go into errors.
    pub fn new(
        phi: DMatrix<f64>,
        gamma: DMatrix<f64>,
        k: DMatrix<f64>,
        h: DMatrix<f64>,
        dt: f64,
        source: &str,
    ) -> Result<Self> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(CoreError::config(
                source,
                "controller_discrete.dt",
                format!("must be finite and > 0, got {dt}"),
            ));
        }
        // the shapes and values are those of a continuous controller's (F, G, K, H)
        let c = Controller::new(phi, gamma, k, h, source).map_err(|e| match e {
            CoreError::Config { file, field, msg } => CoreError::Config {
                file,
                field: field
                    .replacen("controller.F", "controller_discrete.Phi", 1)
                    .replacen("controller.G", "controller_discrete.Gamma", 1)
                    .replacen("controller.", "controller_discrete.", 1),
                msg,
            },
            other => other,
        })?;
        Ok(DiscreteController {
            phi: c.f,
            gamma: c.g,
            k: c.k,
            h: c.h,
            dt,
        })
    }

    /// Controller order q.
    pub fn order(&self) -> usize {
        self.phi.nrows()
    }

    /// Number of measured axes n.
    pub fn dof(&self) -> usize {
        self.h.nrows()
    }

    /// The same controller on each of `axes` axes (`I (x) Phi`, ...), as
    /// [`Controller::per_axis`]; `per_axis` of `c.discretize(dt)` equals
    /// `c.per_axis(axes).discretize(dt)` up to the rounding of the matrix exponential.
    pub fn per_axis(&self, axes: usize) -> DiscreteController {
        let i = DMatrix::identity(axes, axes);
        DiscreteController {
            phi: i.kronecker(&self.phi),
            gamma: i.kronecker(&self.gamma),
            k: i.kronecker(&self.k),
            h: i.kronecker(&self.h),
            dt: self.dt,
        }
    }

    /// Eigenvalues of Phi (the controller's own poles, z-plane).
    pub fn poles(&self) -> Result<Vec<C64>> {
        linalg::eigenvalues(&self.phi)
    }

    /// Whether the discrete integral structure holds: the first n rows of Phi are `[I 0]` and
    /// the first n rows of Gamma are `dt I` (`xi_1+ = xi_1 + dt eta`, the discrete form of (38),
    /// which is also the exact ZOH of (38)).
    pub fn has_integral_structure(&self) -> bool {
        let (n, q) = (self.dof(), self.order());
        if q < n {
            return false;
        }
        let tol = 1e-12;
        (0..n).all(|i| {
            (0..q).all(|j| (self.phi[(i, j)] - if i == j { 1.0 } else { 0.0 }).abs() <= tol)
                && (0..n).all(|j| {
                    (self.gamma[(i, j)] - if i == j { self.dt } else { 0.0 }).abs()
                        <= tol * self.dt.max(1.0)
                })
        })
    }

    /// Output (21) for the current state and input.
    pub fn output(&self, xi: &DVector<f64>, eta: &DVector<f64>) -> DVector<f64> {
        &self.k * xi + &self.h * eta
    }
    /// State update over one period.
    pub fn update(&self, xi: &DVector<f64>, eta: &DVector<f64>) -> DVector<f64> {
        &self.phi * xi + &self.gamma * eta
    }
}

/// The controller as a gains file gives it: continuous (`controller:`, discretized at the
/// formation's sample time by whoever runs it) or already discrete (`controller_discrete:`,
/// run as is at its own `dt`).
#[derive(Debug, Clone, PartialEq)]
pub enum ControlLaw {
    /// (F, G, K, H), continuous time.
    Continuous(Controller),
    /// (Phi, Gamma, K, H) at its design period.
    Discrete(DiscreteController),
}

impl ControlLaw {
    /// Number of measured axes n.
    pub fn dof(&self) -> usize {
        match self {
            ControlLaw::Continuous(c) => c.dof(),
            ControlLaw::Discrete(d) => d.dof(),
        }
    }

    /// Controller order q.
    pub fn order(&self) -> usize {
        match self {
            ControlLaw::Continuous(c) => c.order(),
            ControlLaw::Discrete(d) => d.order(),
        }
    }

    /// The discrete controller run at sample time `dt`: a continuous law discretized exactly
    /// (ZOH), a discrete law as is when its period is `dt` (relative difference at most 1e-9),
    /// and otherwise an error naming both periods and `source` (the gains file): a discrete
    /// design is only valid at the period it was designed for.
    pub fn at_sample_time(&self, dt: f64, source: &str) -> Result<DiscreteController> {
        match self {
            ControlLaw::Continuous(c) => c.discretize(dt),
            ControlLaw::Discrete(d) => {
                if (d.dt - dt).abs() <= 1e-9 * dt.abs().max(d.dt.abs()) {
                    Ok(d.clone())
                } else {
                    Err(CoreError::config(
                        source,
                        "controller_discrete.dt",
                        format!(
                            "the discrete controller was designed for dt = {} s but the formation's sample_time is {dt} s: redesign it (synth_tool synth --discrete --dt {dt}) or run the formation at {} s",
                            d.dt, d.dt
                        ),
                    ))
                }
            }
        }
    }
}

/// One agent's double integrator (1), stepped exactly over `dt` with `u + f` held constant.
pub fn plant_step(p: &mut [f64], v: &mut [f64], accel: &[f64], dt: f64) {
    for k in 0..p.len() {
        p[k] += v[k] * dt + 0.5 * accel[k] * dt * dt;
        v[k] += accel[k] * dt;
    }
}

fn poly_eval(p: &[f64], s: f64) -> f64 {
    p.iter().fold(0.0, |acc, c| acc * s + c)
}

/// SISO controller in the integral-action form (38) (or a plain realization when `den` has no
/// root at 0) from a proper transfer function `num/den`. The non-integrator part is put in real
/// modal form (distinct poles) with balanced input/output scaling, so that the CCL starts from a
/// well-conditioned realization.
pub fn controller_from_tf(num: &[f64], den: &[f64], source: &str) -> Result<Controller> {
    let field = "initial_controller.transfer_function";
    if den.is_empty() || den[0] == 0.0 {
        return Err(CoreError::config(
            source,
            format!("{field}.den"),
            "leading coefficient must be nonzero",
        ));
    }
    if num.iter().chain(den.iter()).any(|x| !x.is_finite()) {
        return Err(CoreError::config(
            source,
            field,
            "coefficients must be finite",
        ));
    }
    let lead = den[0];
    let den: Vec<f64> = den.iter().map(|x| x / lead).collect();
    let num: Vec<f64> = trim_leading(num.iter().map(|x| x / lead).collect());
    let q = den.len() - 1;
    if q == 0 {
        return Err(CoreError::config(
            source,
            format!("{field}.den"),
            "controller must have order >= 1",
        ));
    }
    if num.len() > den.len() {
        return Err(CoreError::config(
            source,
            format!("{field}.num"),
            "transfer function is improper (numerator degree > denominator degree)",
        ));
    }
    let mut nump = vec![0.0; den.len() - num.len()];
    nump.extend(num);
    let h = nump[0]; // den monic, same length
    let integral = den[q] == 0.0;
    if integral {
        // den = s d(s)
        let d: Vec<f64> = den[..q].to_vec();
        if q >= 2 && d[q - 1] == 0.0 {
            return Err(CoreError::config(source, format!("{field}.den"), "double integrator in the controller is not supported (root at 0 of multiplicity > 1)"));
        }
        let d0 = poly_eval(&d, 0.0);
        let c = poly_eval(&nump, 0.0) / d0;
        // r(s) s = num - h s d - c d   (degree <= q, divisible by s)
        let mut sd = d.clone();
        sd.push(0.0);
        let mut dd = vec![0.0; sd.len() - d.len()];
        dd.extend(d.iter());
        let rs: Vec<f64> = (0..=q).map(|i| nump[i] - h * sd[i] - c * dd[i]).collect();
        let r: Vec<f64> = rs[..q].to_vec(); // divide by s (last coefficient ~ 0)
        let (af, bf, cf) = if q >= 2 {
            modal_realization(&d, &r[1..])?
        } else {
            (
                DMatrix::zeros(0, 0),
                DMatrix::zeros(0, 1),
                DMatrix::zeros(1, 0),
            )
        };
        let mut f = DMatrix::zeros(q, q);
        let mut g = DMatrix::zeros(q, 1);
        let mut k = DMatrix::zeros(1, q);
        g[(0, 0)] = 1.0;
        k[(0, 0)] = c;
        if q >= 2 {
            f.view_mut((1, 1), (q - 1, q - 1)).copy_from(&af);
            g.view_mut((1, 0), (q - 1, 1)).copy_from(&bf);
            k.view_mut((0, 1), (1, q - 1)).copy_from(&cf);
        }
        Controller::new(f, g, k, DMatrix::from_element(1, 1, h), source)
    } else {
        // strictly proper part: num - h den, degree < q
        let r: Vec<f64> = (1..=q).map(|i| nump[i] - h * den[i]).collect();
        let (a, b, c) = modal_realization(&den, &r)?;
        Controller::new(a, b, c, DMatrix::from_element(1, 1, h), source)
    }
}

/// Realization of `r(s)/d(s)` (d monic of degree m, r of length m, descending) in real modal
/// form when d's roots are distinct, companion form otherwise; B/C balanced per mode.
fn modal_realization(d: &[f64], r: &[f64]) -> Result<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    let m = d.len() - 1;
    // controllable canonical: x' = A x + B u, A last row = -[d_m, ..., d_1], y = C x
    let mut a = DMatrix::zeros(m, m);
    for i in 0..m.saturating_sub(1) {
        a[(i, i + 1)] = 1.0;
    }
    for j in 0..m {
        a[(m - 1, j)] = -d[m - j];
    }
    let mut b = DMatrix::zeros(m, 1);
    b[(m - 1, 0)] = 1.0;
    let c = DMatrix::from_fn(1, m, |_, j| r[m - 1 - j]);
    let ev = linalg::eigenvalues(&a)?;
    let scale = ev.iter().map(|z| z.norm()).fold(1.0, f64::max);
    let distinct = ev
        .iter()
        .enumerate()
        .all(|(i, x)| ev.iter().skip(i + 1).all(|y| (x - y).norm() > 1e-6 * scale));
    if !distinct {
        return Ok((a, b, c));
    }
    // Eigenvectors of the companion matrix: v(l) = (1, l, ..., l^{m-1}).
    let mut t = DMatrix::zeros(m, m);
    let mut col = 0;
    for l in ev.iter().filter(|z| z.im >= 0.0) {
        let v: Vec<C64> = (0..m).map(|k| l.powu(k as u32)).collect();
        if l.im.abs() <= 1e-12 * scale {
            for k in 0..m {
                t[(k, col)] = v[k].re;
            }
            col += 1;
        } else {
            for k in 0..m {
                t[(k, col)] = v[k].re;
                t[(k, col + 1)] = v[k].im;
            }
            col += 2;
        }
    }
    let ti = t
        .clone()
        .try_inverse()
        .ok_or_else(|| CoreError::numerical("modal realization", "singular modal basis"))?;
    let mut am = &ti * &a * &t;
    let mut bm = &ti * &b;
    let mut cm = &c * &t;
    // Balance each mode (1x1 or 2x2 block).
    let mut i = 0;
    while i < m {
        let w = if i + 1 < m && am[(i + 1, i)].abs() > 1e-12 * scale {
            2
        } else {
            1
        };
        let bn = bm.rows(i, w).norm();
        let cn = cm.columns(i, w).norm();
        if bn > 0.0 && cn > 0.0 {
            let s = (bn / cn).sqrt();
            // x = S x~: B~ = B / s, C~ = C s
            for k in i..i + w {
                bm[(k, 0)] /= s;
                cm[(0, k)] *= s;
            }
        }
        i += w;
    }
    // clean round-off below the block structure
    for v in am.iter_mut() {
        if v.abs() < 1e-12 * scale {
            *v = 0.0;
        }
    }
    Ok((am, bm, cm))
}

/// Pole placement for the single agent: the unique strictly proper SISO controller that puts
/// the closed-loop poles of `1/s^2` (with `u = C(s) e`, positive feedback of `e = p`, as in (21))
/// at `poles`. With integral action the controller has order 3 and 5 poles are needed; without,
/// order 2 and 4 poles. Complex poles must come in conjugate pairs.
pub fn controller_from_poles(poles: &[C64], integral: bool, source: &str) -> Result<Controller> {
    let field = "initial_controller.poles";
    let q = if integral { 3 } else { 2 };
    if poles.len() != q + 2 {
        return Err(CoreError::config(
            source,
            field,
            format!(
                "a strictly proper order-{q} controller {} on the double integrator is fixed by exactly {} closed-loop poles, got {}",
                if integral { "with integral action" } else { "without integral action" },
                q + 2,
                poles.len()
            ),
        ));
    }
    // characteristic polynomial (descending, monic, degree q+2)
    let mut p = vec![C64::new(1.0, 0.0)];
    for l in poles {
        if !(l.re.is_finite() && l.im.is_finite()) {
            return Err(CoreError::config(source, field, "poles must be finite"));
        }
        let mut next = vec![C64::new(0.0, 0.0); p.len() + 1];
        for (i, c) in p.iter().enumerate() {
            next[i] += c;
            next[i + 1] -= c * l;
        }
        p = next;
    }
    if p.iter().any(|c| c.im.abs() > 1e-9 * (1.0 + c.re.abs())) {
        return Err(CoreError::config(
            source,
            field,
            "complex poles must come in conjugate pairs",
        ));
    }
    let c: Vec<f64> = p.iter().map(|z| z.re).collect();
    // c(s) = s^2 den(s) - num(s), den monic of degree q, num of degree q - 1 (strictly proper).
    // c[0] s^{q+2} + ... + c[q+2]: s^2 den fills c[0..=q], -num fills c[3..=q+2].
    let (den, num) = if integral {
        // q = 3, den = s (s^2 + d1 s + d0): c = [1, d1, d0, -n2, -n1, -n0]
        (vec![1.0, c[1], c[2], 0.0], vec![-c[3], -c[4], -c[5]])
    } else {
        // q = 2, den = s^2 + d1 s + d0: c = [1, d1, d0, -n1, -n0]
        (vec![1.0, c[1], c[2]], vec![-c[3], -c[4]])
    };
    controller_from_tf(&num, &den, source)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    pub(crate) fn paper_initial() -> Controller {
        controller_from_tf(
            &[-84.88, -86.5776, -35.6496],
            &[1.0, 10.20, 41.61, 0.0],
            "test",
        )
        .unwrap()
    }

    #[test]
    fn tf_realization_has_integral_structure_and_same_tf() {
        let c = paper_initial();
        assert!(c.has_integral_structure());
        let (num, den) = c.transfer_function().unwrap();
        let want_num = [-84.88, -86.5776, -35.6496];
        let want_den = [1.0, 10.20, 41.61, 0.0];
        assert_eq!(num.len(), 3, "{num:?}");
        for (a, b) in num.iter().zip(want_num) {
            assert!((a - b).abs() < 1e-9 * b.abs().max(1.0), "{num:?}");
        }
        for (a, b) in den.iter().zip(want_den) {
            assert!((a - b).abs() < 1e-10, "{den:?}");
        }
    }

    #[test]
    fn pole_placement_gives_the_papers_initial_controller() {
        let poles: Vec<C64> = [-2.0, -2.02, -2.04, -2.06, -2.08]
            .iter()
            .map(|&x| C64::new(x, 0.0))
            .collect();
        let c = controller_from_poles(&poles, true, "test").unwrap();
        let (num, den) = c.transfer_function().unwrap();
        // paper: G_r(s) = -84.88 (s^2 + 1.02 s + 0.42) / (s (s^2 + 10.20 s + 41.61)); each printed
        // figure must agree to half a unit of its last printed digit.
        assert!((num[0] - -84.88).abs() <= 0.005, "{num:?}");
        assert!((num[1] / num[0] - 1.02).abs() <= 0.005, "{num:?}");
        assert!((num[2] / num[0] - 0.42).abs() <= 0.005, "{num:?}");
        assert!(
            (den[1] - 10.20).abs() <= 0.005 && (den[2] - 41.61).abs() <= 0.005,
            "{den:?}"
        );
        assert_eq!(den[3], 0.0);
        // and the single-agent closed loop has the requested poles. Five poles 0.02 apart are
        // ill-conditioned (a relative coefficient error e moves them by ~ e * 1e9), so 1e-5.
        let m = crate::closed_loop::modal_block(C64::new(1.0, 0.0), &c);
        let ev = linalg::eigenvalues(&m).unwrap();
        for (z, want) in ev.iter().zip(poles.iter().rev()) {
            assert!((z - want).norm() < 1e-5, "{ev:?}");
        }
    }

    #[test]
    fn controller_validation_names_fields() {
        let e = Controller::new(
            DMatrix::zeros(3, 3),
            DMatrix::zeros(2, 1),
            DMatrix::zeros(1, 3),
            DMatrix::zeros(1, 1),
            "g.yaml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("g.yaml") && e.contains("controller.G") && e.contains("3x1"),
            "{e}"
        );
        let mut f = DMatrix::zeros(3, 3);
        f[(1, 2)] = f64::INFINITY;
        let e = Controller::new(
            f,
            DMatrix::zeros(3, 1),
            DMatrix::zeros(1, 3),
            DMatrix::zeros(1, 1),
            "g.yaml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("controller.F[1][2]") && e.contains("not finite"),
            "{e}"
        );
    }

    #[test]
    fn plant_step_is_exact_for_constant_acceleration() {
        let (mut p, mut v) = (vec![1.0], vec![-0.5]);
        for _ in 0..10 {
            plant_step(&mut p, &mut v, &[0.3], 0.1);
        }
        assert!((p[0] - (1.0 - 0.5 + 0.5 * 0.3)).abs() < 1e-14);
        assert!((v[0] - (-0.5 + 0.3)).abs() < 1e-14);
    }

    proptest! {
        #[test]
        fn discretization_converges_to_continuous_and_is_a_semigroup(dt in 1e-4f64..0.05) {
            let c = paper_initial();
            let d = c.discretize(dt).unwrap();
            let d2 = c.discretize(2.0 * dt).unwrap();
            // semigroup: Phi(2dt) = Phi(dt)^2, Gamma(2dt) = Phi Gamma + Gamma (1e-10 relative)
            prop_assert!((&d2.phi - &d.phi * &d.phi).norm() < 1e-10 * d2.phi.norm());
            prop_assert!((&d2.gamma - (&d.phi * &d.gamma + &d.gamma)).norm() < 1e-10 * d2.gamma.norm().max(1.0));
            // first-order limit: (Phi - I)/dt -> F, Gamma/dt -> G with error O(dt)
            let q = c.order();
            let fe = (&d.phi - DMatrix::identity(q, q)) / dt - &c.f;
            let ge = &d.gamma / dt - &c.g;
            prop_assert!(fe.norm() <= 2.0 * dt * (c.f.norm().powi(2)));
            prop_assert!(ge.norm() <= 2.0 * dt * c.f.norm() * c.g.norm());
        }
    }
}
