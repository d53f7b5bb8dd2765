//! The pilot: integrates the virtual structure (3)-(6) and produces the one-way steering
//! broadcast `(f^F, tau^F, q^F, omega^F)` that every agent uses for its feedforward (9)-(10).
//!
//! Units: `f^F` in m/s^2 (world frame), `tau^F` in rad/s^2 and `omega^F` in rad/s (world frame,
//! the convention of [`crate::vstruct`]), `q^F` a unit quaternion, scalar last; time in s.
//!
//! Stepping: [`Pilot::step`]`(t_k, ...)` returns the command for the period `[t_k, t_k + dt)`
//! together with the virtual structure's state *at* `t_k`, then advances the virtual structure
//! over the period with `tau^F` held (`omega_{k+1} = omega_k + tau dt`, `q` by
//! [`VirtualStructure::step`], exact in the plane). Time is an input; the pilot reads no clock.
//!
//! Sources of `(f^F, tau^F)`:
//! * **Hold**: both zero.
//! * **Script**: piecewise constant; a segment `[start, end)` is active on the period
//!   `[t, t + dt)` when `start <= t + dt/2 < end` (the period's midpoint: identical to
//!   `start <= t < end` when the boundaries lie on the sample grid, and immune to the rounding of
//!   `t = k dt`). Overlapping active segments add up.
//! * **Steering controller** (Simulation 2): per axis, `f^F_a = G_steer(s) e_a` with
//!   `e = reference - p^s` (a positive error accelerates towards the reference). `G_steer =
//!   num/den` (proper) is realized in controllable canonical form `(A, B, C, D)` —
//!   `den = s^m + a_1 s^{m-1} + ... + a_m` (normalized), `D = b_0`, strictly proper remainder
//!   `r(s) = num - D den = r_1 s^{m-1} + ... + r_m`, `A = companion(-a_m, ..., -a_1)` (last row),
//!   `B = e_m`, `C = (r_m, ..., r_1)` — and discretized exactly with [`lti::zoh`] (the error
//!   `e(t_k)` is held over the period): `f_k = C x_k + D e_k`, `x_{k+1} = Phi x_k + Gamma e_k`.
//!   Only `p^s` enters `e`; `v^s` is accepted for future laws and unused.
//! * **Operator**: the latest command given through [`Pilot::set_operator_command`]; zero until
//!   one arrives.
//!
//! In a formation with `dof < 3` the components of `f^F` beyond `dof` are zero and `tau^F` can
//! only point along z (`dof = 2`) or be zero (`dof = 1`).

use nalgebra::{DMatrix, DVector, Vector3};

use crate::config::{self, Segment};
use crate::error::{CoreError, Result};
use crate::lti;
use crate::vstruct::{Quat, VirtualStructure};

/// The steering broadcast of one time step (the `formation_msgs/msg/SteeringCommand` content):
/// the pilot's output and every agent's steering input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteeringCommand {
    /// Linear acceleration `f^F` (m/s^2, world frame), held on `[t, t + dt)`.
    pub f: Vector3<f64>,
    /// Angular acceleration `tau^F` (rad/s^2, world frame), held on `[t, t + dt)`.
    pub tau: Vector3<f64>,
    /// Orientation `q^F` of the virtual structure at `t` (scalar last).
    pub q: Quat,
    /// Angular velocity `omega^F` of the virtual structure at `t` (rad/s, world frame).
    pub omega: Vector3<f64>,
}

impl Default for SteeringCommand {
    fn default() -> Self {
        SteeringCommand {
            f: Vector3::zeros(),
            tau: Vector3::zeros(),
            q: Quat::IDENTITY,
            omega: Vector3::zeros(),
        }
    }
}

impl SteeringCommand {
    /// Whether every component is finite.
    pub fn is_finite(&self) -> bool {
        self.f.iter().all(|x| x.is_finite())
            && self.tau.iter().all(|x| x.is_finite())
            && self.omega.iter().all(|x| x.is_finite())
            && self.q.is_finite()
    }
}

/// What [`Pilot::step`] returns: the broadcast for `[t, t + dt)`.
pub type SteeringOutput = SteeringCommand;

/// Controllable canonical realization `(A, B, C, D)` of a proper SISO transfer function
/// `num/den` (descending powers of s): see the module documentation. `A` is `m x m`, `B` is
/// `m x 1`, `C` is `1 x m` with `m = deg den`; a zero-order `den` gives empty matrices.
pub fn realize_tf(
    num: &[f64],
    den: &[f64],
) -> Result<(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, f64)> {
    let what = "steering controller realization";
    if den.is_empty() || den[0] == 0.0 || !den[0].is_finite() {
        return Err(CoreError::numerical(
            what,
            "the denominator's leading coefficient must be finite and nonzero",
        ));
    }
    if num.iter().chain(den.iter()).any(|x| !x.is_finite()) {
        return Err(CoreError::numerical(what, "coefficients must be finite"));
    }
    if num.len() > den.len() {
        return Err(CoreError::numerical(
            what,
            format!(
                "transfer function is improper: numerator has {} coefficients, denominator {}",
                num.len(),
                den.len()
            ),
        ));
    }
    let lead = den[0];
    let a: Vec<f64> = den.iter().map(|x| x / lead).collect();
    let m = a.len() - 1;
    let mut b = vec![0.0; a.len() - num.len()];
    b.extend(num.iter().map(|x| x / lead));
    let d = b[0];
    // r_i = b_i - D a_i, i = 1..m (strictly proper remainder, descending)
    let r: Vec<f64> = (1..=m).map(|i| b[i] - d * a[i]).collect();
    let mut am = DMatrix::zeros(m, m);
    for i in 0..m.saturating_sub(1) {
        am[(i, i + 1)] = 1.0;
    }
    for j in 0..m {
        am[(m - 1, j)] = -a[m - j];
    }
    let mut bm = DMatrix::zeros(m, 1);
    if m > 0 {
        bm[(m - 1, 0)] = 1.0;
    }
    let cm = DMatrix::from_fn(1, m, |_, j| r[m - 1 - j]);
    Ok((am, bm, cm, d))
}

/// The steering controller of Simulation 2: one copy of the discretized `G_steer(s)` per axis,
/// acting on `e = reference - p^s` and producing `f^F` (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct SteeringController {
    dof: usize,
    reference: Vector3<f64>,
    phi: DMatrix<f64>,
    gamma: DVector<f64>,
    c: DMatrix<f64>,
    d: f64,
    states: Vec<DVector<f64>>,
}

impl SteeringController {
    /// Realizes and discretizes `num/den` at sample time `dt` for `dof` axes, with the steering
    /// point's `reference` (m; components beyond `dof` ignored).
    pub fn new(
        num: &[f64],
        den: &[f64],
        reference: Vector3<f64>,
        dof: usize,
        dt: f64,
    ) -> Result<Self> {
        check_dof(dof)?;
        if reference.iter().any(|x| !x.is_finite()) {
            return Err(CoreError::numerical(
                "steering controller",
                "reference must be finite",
            ));
        }
        let (a, b, c, d) = realize_tf(num, den)?;
        let m = a.nrows();
        let (phi, gamma) = if m > 0 {
            lti::zoh(&a, &b, dt)?
        } else {
            if !(dt.is_finite() && dt > 0.0) {
                return Err(CoreError::numerical(
                    "zero-order hold",
                    format!("sample time must be finite and > 0, got {dt}"),
                ));
            }
            (DMatrix::zeros(0, 0), DMatrix::zeros(0, 1))
        };
        let mut reference = reference;
        for k in dof..3 {
            reference[k] = 0.0;
        }
        Ok(SteeringController {
            dof,
            reference,
            phi,
            gamma: gamma.column(0).into_owned(),
            c,
            d,
            states: vec![DVector::zeros(m); dof],
        })
    }

    /// The reference of the steering point (m).
    pub fn reference(&self) -> Vector3<f64> {
        self.reference
    }

    /// Controller state of axis `axis` (length `m = deg den`).
    pub fn state(&self, axis: usize) -> &DVector<f64> {
        &self.states[axis]
    }

    /// `f^F(t_k)` for the steering point `p^s(t_k)` (m), then the state update over one period
    /// with `e(t_k) = reference - p^s(t_k)` held.
    pub fn step(&mut self, steering_point: &Vector3<f64>) -> Vector3<f64> {
        let mut f = Vector3::zeros();
        for (a, x) in self.states.iter_mut().enumerate() {
            let e = self.reference[a] - steering_point[a];
            f[a] = (&self.c * &*x)[(0, 0)] + self.d * e;
            *x = &self.phi * &*x + &self.gamma * e;
        }
        f
    }

    /// The output for a zero error without changing the state (`f = C x`): what the controller
    /// commands while no steering point has been received yet.
    pub fn output_without_error(&self) -> Vector3<f64> {
        let mut f = Vector3::zeros();
        for (a, x) in self.states.iter().enumerate() {
            f[a] = (&self.c * x)[(0, 0)];
        }
        f
    }

    /// Zeroes every state.
    pub fn reset(&mut self) {
        for x in &mut self.states {
            x.fill(0.0);
        }
    }

    /// Number of axes.
    pub fn dof(&self) -> usize {
        self.dof
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Source {
    Hold,
    Script(Vec<Segment>),
    Steering(SteeringController),
    Operator,
}

/// The pilot: source of `(f^F, tau^F)` plus the virtual structure it integrates.
#[derive(Debug, Clone, PartialEq)]
pub struct Pilot {
    source: Source,
    dof: usize,
    dt: f64,
    vs: VirtualStructure,
    operator: (Vector3<f64>, Vector3<f64>),
    last_steering_point: Option<Vector3<f64>>,
    missed_steering_points: u64,
}

fn check_dof(dof: usize) -> Result<()> {
    if !(1..=3).contains(&dof) {
        return Err(CoreError::dimension("dof", "1, 2 or 3", dof.to_string()));
    }
    Ok(())
}

/// Whether `tau` is allowed in a `dof`-DOF formation (about z only in the plane, none in 1-D).
fn tau_allowed(tau: &Vector3<f64>, dof: usize) -> bool {
    match dof {
        1 => tau.iter().all(|&x| x == 0.0),
        2 => tau.x == 0.0 && tau.y == 0.0,
        _ => true,
    }
}

impl Pilot {
    /// A pilot for the scenario's pilot description, `dof` axes, sample time `dt` (s). The
    /// virtual structure starts at the identity orientation, at rest.
    pub fn new(pilot: &config::Pilot, dof: usize, dt: f64) -> Result<Self> {
        check_dof(dof)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(CoreError::numerical(
                "pilot",
                format!("sample time must be finite and > 0, got {dt}"),
            ));
        }
        let source = match pilot {
            config::Pilot::Hold => Source::Hold,
            config::Pilot::Script(segs) => {
                for (k, s) in segs.iter().enumerate() {
                    let finite = s.start.is_finite()
                        && s.end.is_finite()
                        && s.linear.iter().all(|x| x.is_finite())
                        && s.angular.iter().all(|x| x.is_finite());
                    if !finite || !tau_allowed(&s.angular, dof) {
                        return Err(CoreError::dimension(
                            format!("pilot script segment {k}"),
                            format!("finite values and tau^F allowed for dof = {dof}"),
                            format!("tau^F = {:?}", s.angular.as_slice()),
                        ));
                    }
                }
                Source::Script(segs.clone())
            }
            config::Pilot::Steering {
                num,
                den,
                reference,
            } => Source::Steering(SteeringController::new(num, den, *reference, dof, dt)?),
            config::Pilot::Operator => Source::Operator,
        };
        Ok(Pilot {
            source,
            dof,
            dt,
            vs: VirtualStructure::default(),
            operator: (Vector3::zeros(), Vector3::zeros()),
            last_steering_point: None,
            missed_steering_points: 0,
        })
    }

    /// Sample time, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The virtual structure's current state (at the next time to be stepped).
    pub fn virtual_structure(&self) -> &VirtualStructure {
        &self.vs
    }

    /// The steering controller, when the source is one.
    pub fn steering_controller(&self) -> Option<&SteeringController> {
        match &self.source {
            Source::Steering(s) => Some(s),
            _ => None,
        }
    }

    /// Number of steps of a steering-controller pilot that had no valid (present and finite)
    /// steering point and reused the last one (or a zero error before the first).
    pub fn missed_steering_points(&self) -> u64 {
        self.missed_steering_points
    }

    /// Sets the operator's command `(f^F, tau^F)`, used from the next step on by an
    /// operator pilot (stored but unused by other sources). Rejected, keeping the previous
    /// command, when not finite or when `tau^F` is not allowed for the dof (about z only for
    /// dof 2, none for dof 1); components of `f^F` beyond dof are dropped.
    pub fn set_operator_command(&mut self, f: Vector3<f64>, tau: Vector3<f64>) -> Result<()> {
        if f.iter().chain(tau.iter()).any(|x| !x.is_finite()) {
            return Err(CoreError::numerical(
                "operator command",
                format!(
                    "not finite: f = {:?}, tau = {:?}",
                    f.as_slice(),
                    tau.as_slice()
                ),
            ));
        }
        if !tau_allowed(&tau, self.dof) {
            return Err(CoreError::dimension(
                "operator command tau^F",
                if self.dof == 2 {
                    "rotation about z only (dof 2)".to_string()
                } else {
                    "no rotation (dof 1)".to_string()
                },
                format!("{:?}", tau.as_slice()),
            ));
        }
        let mut f = f;
        for k in self.dof..3 {
            f[k] = 0.0;
        }
        self.operator = (f, tau);
        Ok(())
    }

    /// The command for `[t, t + dt)` (s) and the virtual structure's state at `t`; then the
    /// virtual structure advances by `dt`. `steering_point` is `(p^s, v^s)` at `t` (m, m/s);
    /// a steering-controller pilot given `None` or a non-finite value reuses the last valid
    /// `p^s` (zero-order hold; a zero error before the first one) and counts the miss.
    pub fn step(
        &mut self,
        t: f64,
        steering_point: Option<(Vector3<f64>, Vector3<f64>)>,
    ) -> SteeringOutput {
        let (f, tau) = match &mut self.source {
            Source::Hold => (Vector3::zeros(), Vector3::zeros()),
            Source::Script(segs) => {
                let mid = t + 0.5 * self.dt;
                let mut f = Vector3::zeros();
                let mut tau = Vector3::zeros();
                for s in segs.iter() {
                    if s.start <= mid && mid < s.end {
                        f += s.linear;
                        tau += s.angular;
                    }
                }
                (f, tau)
            }
            Source::Steering(sc) => {
                let valid = steering_point
                    .map(|(p, _)| p)
                    .filter(|p| p.iter().all(|x| x.is_finite()));
                if let Some(p) = valid {
                    self.last_steering_point = Some(p);
                } else {
                    self.missed_steering_points += 1;
                }
                let f = match self.last_steering_point {
                    Some(p) => sc.step(&p),
                    None => sc.output_without_error(),
                };
                (f, Vector3::zeros())
            }
            Source::Operator => self.operator,
        };
        let mut f = f;
        for k in self.dof..3 {
            f[k] = 0.0;
        }
        let out = SteeringCommand {
            f,
            tau,
            q: self.vs.q,
            omega: self.vs.omega,
        };
        self.vs = self.vs.step(&tau, self.dt);
        out
    }

    /// Back to the start: identity orientation at rest, steering controller states zero, no
    /// operator command, no steering point received.
    pub fn reset(&mut self) {
        self.vs = VirtualStructure::default();
        self.operator = (Vector3::zeros(), Vector3::zeros());
        self.last_steering_point = None;
        self.missed_steering_points = 0;
        if let Source::Steering(sc) = &mut self.source {
            sc.reset();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn realization_reproduces_the_transfer_function() {
        // G(s) = 10 (s + 0.2)(s + 0.1) / (s (s + 2)); C (sI - A)^-1 B + D at s = 1.3 and 0.7j
        let (a, b, c, d) = realize_tf(&[10.0, 3.0, 0.2], &[1.0, 2.0, 0.0]).unwrap();
        for s in [1.3f64, -0.45, 4.0] {
            let g =
                (&c * (DMatrix::identity(2, 2) * s - &a).try_inverse().unwrap() * &b)[(0, 0)] + d;
            let want = 10.0 * (s + 0.2) * (s + 0.1) / (s * (s + 2.0));
            assert!(
                (g - want).abs() < 1e-12 * want.abs().max(1.0),
                "{g} vs {want}"
            );
        }
        // improper is refused
        assert!(realize_tf(&[1.0, 0.0, 0.0], &[1.0, 1.0]).is_err());
        // pure gain: no state
        let (a, _, _, d) = realize_tf(&[3.0], &[2.0]).unwrap();
        assert_eq!((a.nrows(), d), (0, 1.5));
    }

    #[test]
    fn operator_command_is_checked_against_dof() {
        let mut p = Pilot::new(&config::Pilot::Operator, 2, 0.01).unwrap();
        assert_eq!(p.step(0.0, None).f, Vector3::zeros());
        assert!(p
            .set_operator_command(Vector3::zeros(), Vector3::new(0.1, 0.0, 0.0))
            .is_err());
        assert!(p
            .set_operator_command(Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros())
            .is_err());
        p.set_operator_command(Vector3::new(1.0, 2.0, 3.0), Vector3::new(0.0, 0.0, 0.5))
            .unwrap();
        let out = p.step(0.01, None);
        assert_eq!(out.f, Vector3::new(1.0, 2.0, 0.0));
        assert_eq!(out.tau, Vector3::new(0.0, 0.0, 0.5));
        // the broadcast carries the state at t; the next one has integrated tau over dt
        assert_eq!(out.omega, Vector3::zeros());
        assert!((p.step(0.02, None).omega.z - 0.005).abs() < 1e-15);
    }
}
