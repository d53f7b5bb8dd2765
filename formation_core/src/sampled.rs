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

use nalgebra::DMatrix;

use crate::closed_loop::FormationModel;
use crate::error::Result;
use crate::linalg::{self, C64};
use crate::lti::{Controller, DiscreteController};

/// The sampled block of mode `lambda` with a command delay of `d` periods (real, realified
/// when lambda is complex).
pub fn delayed_block(lambda: C64, c: &Controller, dt: f64, d: usize) -> Result<DMatrix<f64>> {
    Ok(delayed_block_discrete(lambda, &c.discretize(dt)?, d))
}

/// [`delayed_block`] of a discrete controller (Phi, Gamma, K, H) run at its period `disc.dt`
/// (a `controller_discrete:` design).
pub fn delayed_block_discrete(lambda: C64, disc: &DiscreteController, d: usize) -> DMatrix<f64> {
    let dt = disc.dt;
    let c = disc;
    let (n, q) = (c.dof(), c.order());
    let s = 2 * n + q;
    let size = s + d * n;
    let block = |lam: f64, full: bool| {
        let mut a = DMatrix::zeros(size, size);
        // u_k = K xi + lam H p, as a row block over the state
        let mut u = DMatrix::zeros(n, size);
        u.view_mut((0, 0), (n, n)).copy_from(&(&c.h * lam));
        if full {
            u.view_mut((0, 2 * n), (n, q)).copy_from(&c.k);
        }
        // the applied acceleration: u_k itself, or the oldest slot of the delay line
        let applied = if d == 0 {
            u.clone()
        } else {
            let mut sel = DMatrix::zeros(n, size);
            if full {
                sel.view_mut((0, s + (d - 1) * n), (n, n))
                    .copy_from(&DMatrix::identity(n, n));
            }
            sel
        };
        if full {
            a.view_mut((0, 0), (n, n))
                .copy_from(&DMatrix::identity(n, n));
            a.view_mut((0, n), (n, n))
                .copy_from(&(DMatrix::identity(n, n) * dt));
            a.view_mut((n, n), (n, n))
                .copy_from(&DMatrix::identity(n, n));
            a.view_mut((2 * n, 2 * n), (q, q)).copy_from(&disc.phi);
            for j in 1..d {
                a.view_mut((s + j * n, s + (j - 1) * n), (n, n))
                    .copy_from(&DMatrix::identity(n, n));
            }
        }
        for col in 0..size {
            for i in 0..n {
                a[(i, col)] += 0.5 * dt * dt * applied[(i, col)];
                a[(n + i, col)] += dt * applied[(i, col)];
            }
        }
        let gp = &disc.gamma * lam;
        for i in 0..q {
            for j in 0..n {
                a[(2 * n + i, j)] += gp[(i, j)];
            }
        }
        if d > 0 {
            for col in 0..size {
                for i in 0..n {
                    a[(s + i, col)] += u[(i, col)];
                }
            }
        }
        a
    };
    if lambda.im == 0.0 {
        block(lambda.re, true)
    } else {
        linalg::realify_parts(&block(lambda.re, true), &block(lambda.im, false))
    }
}

/// The sampled formation poles z of a discrete controller with a delay of d periods.
pub fn sampled_poles_z_discrete(
    model: &FormationModel,
    c: &DiscreteController,
    d: usize,
) -> Result<Vec<C64>> {
    let mut out = Vec::new();
    for mode in &model.modes {
        let ev = linalg::eigenvalues(&delayed_block_discrete(mode.lambda, c, d))?;
        for _ in 0..mode.multiplicity {
            out.extend_from_slice(&ev);
        }
    }
    linalg::sort_complex(&mut out);
    Ok(out)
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
