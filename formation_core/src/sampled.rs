//! The sampled-data formation loop the runtime runs, per modal block, with the commands applied
//! d whole sample periods late: plant and controller discretized exactly (zero-order hold) at
//! `dt`, every quantity held over a period, as `sim::simulate_with` and the lockstep runtime do.
//!
//! Per mode lambda of the Laplacian (ARCHITECTURE.md, "Modal blocks"), per axis block, with
//! state `x = (p, v, xi, u_{k-1}, ..., u_{k-d})`:
//!
//! * `u_k = K xi + lambda H p` (21) with `eta = lambda p`;
//! * `p+ = p + dt v + dt^2/2 a`, `v+ = v + dt a`, with the applied `a = u_{k-d}` (`u_k` when
//!   d = 0);
//! * `xi+ = Phi xi + lambda Gamma p` (the exact discretization of (20));
//! * the delay line shifts: `u_{k-1}+ = u_k`, `u_{k-j}+ = u_{k-j+1}`.
//!
//! Its eigenvalues z are the sampled formation poles; the loop is stable when every |z| < 1.
//! `ln(z)/dt` maps them back to rad/s (meaningful for d = 0; with a delay the block has d n more
//! poles). No clock, no I/O.

//!
//! ## The general loop: fractional delay and actuator lag ([`LoopSpec`], [`loop_block`])
//!
//! The same block over a [`DiscreteController`] `(Phi, Gamma, K, H, dt)` (so directly designed
//! discrete gains and discretized continuous ones go through one code path), for a total
//! command delay `D = d dt + theta` (`0 <= theta < dt`) and a plant that may lag:
//!
//! * plant per axis block: the double integrator `(p, v)`, `p' = v`, `v' = a`, or with a
//!   first-order actuator lag `tau > 0` the state `(p, v, a)`, `a' = (w - a) / tau` (the robot's
//!   applied acceleration `a` follows the command `w`, as
//!   `formation_core::closed_loop::modal_block_lag` in continuous time): `x' = A x + B w`;
//! * over `[t_k, t_k + theta)` the command in force is `w = u_{k-d-1}`, over
//!   `[t_k + theta, t_k + dt)` it is `u_{k-d}`. Exactly (zero-order hold on each piece):
//!   `x+ = Phi_p x + B1 u_{k-d-1} + B0 u_{k-d}` with `Phi_p = e^{A dt}`,
//!   `B1 = e^{A (dt - theta)} int_0^theta e^{A s} ds B`, `B0 = int_0^{dt - theta} e^{A s} ds B`;
//! * the state carries the delay line `u_{k-1}, ..., u_{k-L}` with `L = d + [theta > 0]`.
//!
//! With `theta = 0` and no lag this is the block above.

use nalgebra::DMatrix;

use crate::closed_loop::FormationModel;
use crate::error::{CoreError, Result};
use crate::linalg::{self, C64};
use crate::lti::{self, Controller, DiscreteController};

/// The sampled loop's timing and plant: whole periods of command delay, a fraction of a
/// period more, and the actuator lag.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopSpec {
    /// Whole sample periods of command delay d.
    pub delay_periods: usize,
    /// Fractional delay theta, s, in `[0, dt)`.
    pub fraction: f64,
    /// First-order actuator lag tau, s (0: the ideal double integrator).
    pub lag: f64,
}

/// The plant of one axis block held over a period (module documentation, "The general loop"):
/// `x+ = phi x + b_old u_{k-d-1} + b_new u_{k-d}`, state `(p, v)` or `(p, v, a)` by blocks of n.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldPlant {
    /// `Phi_p = e^{A dt}`.
    pub phi: DMatrix<f64>,
    /// `B1`: the older command's input matrix (zero when theta = 0).
    pub b_old: DMatrix<f64>,
    /// `B0`: the newer command's input matrix.
    pub b_new: DMatrix<f64>,
}

/// The continuous plant `(A, B)` of `n` axes: the double integrator (`lag == 0`) or the lag
/// plant (`lag > 0`), states by blocks of n.
pub fn plant_matrices(n: usize, lag: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let i = DMatrix::<f64>::identity(n, n);
    let blocks = if lag > 0.0 { 3 } else { 2 };
    let mut a = DMatrix::zeros(blocks * n, blocks * n);
    let mut b = DMatrix::zeros(blocks * n, n);
    a.view_mut((0, n), (n, n)).copy_from(&i);
    if lag > 0.0 {
        a.view_mut((n, 2 * n), (n, n)).copy_from(&i);
        a.view_mut((2 * n, 2 * n), (n, n))
            .copy_from(&(&i * (-1.0 / lag)));
        b.view_mut((2 * n, 0), (n, n)).copy_from(&(&i / lag));
    } else {
        b.view_mut((n, 0), (n, n)).copy_from(&i);
    }
    (a, b)
}

/// [`HeldPlant`] of `n` axes at sample time `dt` with fractional delay `theta` and lag `lag`.
/// The double integrator is written in closed form (`p+ = p + dt v + dt^2/2 w`, ...); the lag
/// plant uses the matrix exponential ([`lti::zoh`]).
pub fn held_plant(n: usize, dt: f64, theta: f64, lag: f64) -> Result<HeldPlant> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(CoreError::numerical(
            "sampled loop",
            format!("sample time must be finite and > 0, got {dt}"),
        ));
    }
    if !(theta.is_finite() && (0.0..dt).contains(&theta)) {
        return Err(CoreError::numerical(
            "sampled loop",
            format!("the fractional delay must be in [0, dt = {dt}) s, got {theta}"),
        ));
    }
    if !(lag.is_finite() && lag >= 0.0) {
        return Err(CoreError::numerical(
            "sampled loop",
            format!("the actuator lag must be finite and >= 0 s, got {lag}"),
        ));
    }
    let i = DMatrix::<f64>::identity(n, n);
    if lag == 0.0 {
        // closed form: Phi(t) = [[I, t I], [0, I]], Gamma(t) = [t^2/2 I; t I]
        let r = dt - theta;
        let mut phi = DMatrix::identity(2 * n, 2 * n);
        phi.view_mut((0, n), (n, n)).copy_from(&(&i * dt));
        let col = |top: f64, bottom: f64| {
            let mut m = DMatrix::zeros(2 * n, n);
            m.view_mut((0, 0), (n, n)).copy_from(&(&i * top));
            m.view_mut((n, 0), (n, n)).copy_from(&(&i * bottom));
            m
        };
        return Ok(HeldPlant {
            phi,
            // Phi(r) Gamma(theta) = [theta^2/2 + r theta; theta]
            b_old: col(0.5 * theta * theta + r * theta, theta),
            b_new: col(0.5 * r * r, r),
        });
    }
    let (a, b) = plant_matrices(n, lag);
    let (phi_r, g_r) = lti::zoh(&a, &b, dt - theta)?;
    if theta == 0.0 {
        return Ok(HeldPlant {
            phi: phi_r,
            b_old: DMatrix::zeros(3 * n, n),
            b_new: g_r,
        });
    }
    let (phi_t, g_t) = lti::zoh(&a, &b, theta)?;
    Ok(HeldPlant {
        phi: &phi_r * phi_t,
        b_old: &phi_r * g_t,
        b_new: g_r,
    })
}

/// The sampled block of mode `lambda` of the loop `spec` with the discrete controller `c`
/// (module documentation, "The general loop"): state `(x_p, xi, u_{k-1}, ..., u_{k-L})`, real
/// (realified when lambda is complex). Its eigenvalues z are the loop's poles of that mode.
pub fn loop_block(lambda: C64, c: &DiscreteController, spec: &LoopSpec) -> Result<DMatrix<f64>> {
    let n = c.h.nrows();
    let q = c.phi.nrows();
    let plant = held_plant(n, c.dt, spec.fraction, spec.lag)?;
    let np = plant.phi.nrows();
    let d = spec.delay_periods;
    let frac = spec.fraction > 0.0;
    let slots = d + usize::from(frac);
    let s = np + q;
    let size = s + slots * n;
    let block = |lam: f64, full: bool| {
        // u_k = K xi + lam H p, as a row block over the state
        let mut u = DMatrix::zeros(n, size);
        u.view_mut((0, 0), (n, n)).copy_from(&(&c.h * lam));
        if full {
            u.view_mut((0, np), (n, q)).copy_from(&c.k);
        }
        // u_{k-j} as a row block: u itself for j = 0, else slot j of the delay line
        let select = |j: usize| {
            if j == 0 {
                u.clone()
            } else {
                let mut sel = DMatrix::zeros(n, size);
                if full {
                    sel.view_mut((0, s + (j - 1) * n), (n, n))
                        .copy_from(&DMatrix::identity(n, n));
                }
                sel
            }
        };
        let mut a = DMatrix::zeros(size, size);
        if full {
            a.view_mut((0, 0), (np, np)).copy_from(&plant.phi);
            a.view_mut((np, np), (q, q)).copy_from(&c.phi);
            for j in 1..slots {
                a.view_mut((s + j * n, s + (j - 1) * n), (n, n))
                    .copy_from(&DMatrix::identity(n, n));
            }
        }
        let mut rows = a.rows_mut(0, np);
        rows += &plant.b_new * select(d);
        if frac {
            rows += &plant.b_old * select(d + 1);
        }
        let gp = &c.gamma * lam;
        let mut xi_rows = a.view_mut((np, 0), (q, n));
        xi_rows += &gp;
        if slots > 0 {
            let mut first = a.rows_mut(s, n);
            first += &u;
        }
        a
    };
    Ok(if lambda.im == 0.0 {
        block(lambda.re, true)
    } else {
        linalg::realify_parts(&block(lambda.re, true), &block(lambda.im, false))
    })
}

/// The poles z of the loop `spec` over every mode (with multiplicity), sorted.
pub fn loop_poles_z(
    model: &FormationModel,
    c: &DiscreteController,
    spec: &LoopSpec,
) -> Result<Vec<C64>> {
    let mut out = Vec::new();
    for mode in &model.modes {
        let ev = linalg::eigenvalues(&loop_block(mode.lambda, c, spec)?)?;
        for _ in 0..mode.multiplicity {
            out.extend_from_slice(&ev);
        }
    }
    linalg::sort_complex(&mut out);
    Ok(out)
}

/// The continuous formation poles with the actuator lag `lag` (the eigenvalues of
/// `closed_loop::modal_block_lag` over every mode, with multiplicity), sorted.
pub fn lag_poles(model: &FormationModel, c: &Controller, lag: f64) -> Result<Vec<C64>> {
    let mut out = Vec::new();
    for mode in &model.modes {
        let ev = linalg::eigenvalues(&crate::closed_loop::modal_block_lag(mode.lambda, c, lag))?;
        for _ in 0..mode.multiplicity {
            out.extend_from_slice(&ev);
        }
    }
    linalg::sort_complex(&mut out);
    Ok(out)
}

/// The sampled block of mode `lambda` with a command delay of `d` periods (real, realified
/// when lambda is complex): [`loop_block`] of `c` discretized at `dt`.
pub fn delayed_block(lambda: C64, c: &Controller, dt: f64, d: usize) -> Result<DMatrix<f64>> {
    loop_block(
        lambda,
        &c.discretize(dt)?,
        &LoopSpec {
            delay_periods: d,
            ..LoopSpec::default()
        },
    )
}

/// The sampled formation poles z (every mode, with multiplicity) with a delay of d periods.
pub fn sampled_poles_z(
    model: &FormationModel,
    c: &Controller,
    dt: f64,
    d: usize,
) -> Result<Vec<C64>> {
    let mut out = Vec::new();
    for mode in &model.modes {
        let ev = linalg::eigenvalues(&delayed_block(mode.lambda, c, dt, d)?)?;
        for _ in 0..mode.multiplicity {
            out.extend_from_slice(&ev);
        }
    }
    linalg::sort_complex(&mut out);
    Ok(out)
}

/// The spectral radius max |z| of the sampled formation loop with a delay of d periods.
pub fn spectral_radius(model: &FormationModel, c: &Controller, dt: f64, d: usize) -> Result<f64> {
    Ok(sampled_poles_z(model, c, dt, d)?
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max))
}

/// The delay margin in whole periods: the largest d <= `max` such that the loop is stable for
/// every delay 0..=d, or `None` when it is not stable even without delay.
pub fn delay_margin(
    model: &FormationModel,
    c: &Controller,
    dt: f64,
    max: usize,
) -> Result<Option<usize>> {
    let mut margin = None;
    for d in 0..=max {
        if spectral_radius(model, c, dt, d)? < 1.0 {
            margin = Some(d);
        } else {
            break;
        }
    }
    Ok(margin)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Formation, Gains};
    use crate::sim::{simulate_with, SimOptions};

    fn load() -> (Formation, Gains) {
        let dir = env!("CARGO_MANIFEST_DIR");
        let f = std::fs::read_to_string(format!("{dir}/../config/paper_case.yaml")).unwrap();
        let g = std::fs::read_to_string(format!("{dir}/../config/gains_paper.yaml")).unwrap();
        (
            Formation::from_yaml_str(&f, "paper_case.yaml").unwrap(),
            Gains::from_yaml_str(&g, "gains_paper.yaml").unwrap(),
        )
    }

    /// Without delay the sampled poles are exp(s dt) of poles near the continuous ones: the
    /// dominant ln(z)/dt of the paper's gains at 100 Hz is -0.594 (README, sampled check).
    #[test]
    fn no_delay_gives_the_sampled_check() {
        let (f, g) = load();
        let model = FormationModel::new(&f.graph).unwrap();
        let z = sampled_poles_z(&model, g.continuous().unwrap(), 0.01, 0).unwrap();
        assert_eq!(z.len(), 15);
        let dominant = z
            .iter()
            .map(|z| z.ln().re / 0.01)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!((dominant - (-0.594)).abs() < 1e-3, "{dominant}");
    }

    /// The margin predicts the simulation: with the largest stable delay the formation error of
    /// sim1 decays; one period more and it grows.
    #[test]
    fn the_delay_margin_predicts_the_simulation() {
        let (f, g) = load();
        let model = FormationModel::new(&f.graph).unwrap();
        let dt = f.sample_time;
        let d = delay_margin(&model, g.continuous().unwrap(), dt, 50)
            .unwrap()
            .expect("stable without delay");
        assert!(d < 50, "a finite margin");
        let sc = f.scenario("sim1").unwrap();
        let run = |delay: usize| {
            let mut sc = sc.clone();
            sc.duration = 40.0;
            let r = simulate_with(
                &f,
                g.continuous().unwrap(),
                &sc,
                dt,
                &SimOptions {
                    command_delay_steps: delay,
                    ..SimOptions::default()
                },
            )
            .unwrap();
            r.summary.max_final_formation_error
        };
        let (stable, unstable) = (run(d), run(d + 1));
        println!(
            "delay margin {d} periods ({} s): radius {:.5} at d, {:.5} at d + 1; sim1 40 s final formation error {stable:.3e} m at d, {unstable:.3e} m at d + 1",
            d as f64 * dt,
            spectral_radius(&model, g.continuous().unwrap(), dt, d).unwrap(),
            spectral_radius(&model, g.continuous().unwrap(), dt, d + 1).unwrap()
        );
        assert!(stable < 0.1, "{stable}");
        assert!(unstable > 1.0, "{unstable}");
    }
}
