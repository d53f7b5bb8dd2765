//! The simulated plant: N double integrators (1) `p_i' = v_i`, `v_i' = u_i + f_i` (m, m/s,
//! m/s^2, world frame), the relative-position sensors and the steering point.
//!
//! * Stepping: exact over one period with `u_i + f_i` held ([`lti::plant_step`]):
//!   `p <- p + v dt + (u + f) dt^2 / 2`, `v <- v + (u + f) dt`. Time is `t_k = k dt` (step
//!   counter times the sample time, so it does not accumulate rounding).
//! * Disturbances `f_i` of the scenario are zero-order held at the *start* of each period: the
//!   step from `t_k` uses `f_i` iff `t_k >= start` (with a slack of `1e-9 dt`, so a switch time
//!   on the sample grid is not missed by the rounding of `k dt`). A period that straddles a
//!   switch time off the grid therefore runs without the disturbance; the next one has it.
//! * Actuator lag ([`Plant::set_actuator_lag`], default none): a robot whose own velocity loop
//!   responds in `tau` seconds applies an acceleration `a_i` that follows the command,
//!   `a_i' = (u_i - a_i) / tau`, and `v_i' = a_i + f_i` (the disturbance is an outside force,
//!   not lagged). Stepped exactly with `u_i`, `f_i` held, `E = e^{-dt/tau}`:
//!   `a <- E a + (1 - E) u`, `v <- v + dt f + dt u + tau (1 - E) (a - u)`,
//!   `p <- p + dt v + dt^2/2 (u + f) + tau (dt - tau (1 - E)) (a - u)` (the old `a`, `v` on the
//!   right). With `tau = 0` the plant is the double integrator above, bit for bit. The lag
//!   state starts at 0 (at rest). This is the plant of `closed_loop::modal_block_lag` and of
//!   the sampled lag loop `sampled::loop_block`.
//! * Sensors: for every graph edge of agent i (i measures j), `delta_ij = p_i - p_j` on the
//!   first `dof` axes, plus optional Gaussian noise `N(0, stddev^2)` per component. The noise
//!   is a pure function of `(seed, k, i, j, axis)` (a [`SplitMix64`] stream keyed by them, then
//!   Box-Muller), so it does not depend on the order in which measurements are requested.
//! * Steering point (Theorem 1): `p^s = sum_i gamma_i p_i`, `v^s = sum_i gamma_i v_i`.

use nalgebra::Vector3;

use crate::config::{Formation, Scenario};
use crate::error::{CoreError, Result};
use crate::lti;

/// SplitMix64 (Steele, Lea, Flood 2014): a tiny, seeded, deterministic 64-bit generator.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

/// The SplitMix64 output function (a bijective 64-bit mixer).
pub fn mix64(z: u64) -> u64 {
    let mut z = z;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl SplitMix64 {
    /// Generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix64(self.state)
    }

    /// Uniform in `(0, 1]` (53 bits; never 0, so its logarithm is finite).
    pub fn next_f64(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal sample by Box-Muller (the cosine branch): `sqrt(-2 ln u1) cos(2 pi u2)`.
    pub fn next_gaussian(&mut self) -> f64 {
        let u1 = self.next_f64();
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// Noise sample of step `k`, edge `(i, j)`, axis `axis`, standard normal: a pure function.
pub fn sensor_noise(seed: u64, k: u64, i: usize, j: usize, axis: usize) -> f64 {
    let key = mix64(seed ^ mix64(k ^ mix64(((i as u64) << 40) ^ ((j as u64) << 8) ^ axis as u64)));
    SplitMix64::new(key).next_gaussian()
}

/// The N double integrators with their sensors (module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    dof: usize,
    dt: f64,
    k: u64,
    p: Vec<Vector3<f64>>,
    v: Vec<Vector3<f64>>,
    neighbours: Vec<Vec<usize>>,
    gamma: Vec<f64>,
    disturbance: Option<(f64, Vec<Vector3<f64>>)>,
    noise: Option<(f64, u64)>,
    lag: Option<ActuatorLag>,
}

/// The exact one-period map of the lag state (module documentation), precomputed.
#[derive(Debug, Clone, PartialEq)]
struct ActuatorLag {
    tau: f64,
    /// `E = e^{-dt/tau}`
    e: f64,
    /// `tau (1 - E)`: the velocity's coefficient of `(a - u)`
    cv: f64,
    /// `tau (dt - tau (1 - E))`: the position's coefficient of `(a - u)`
    cp: f64,
    /// applied accelerations a_i (m/s^2)
    a: Vec<Vector3<f64>>,
}

impl Plant {
    /// The plant of `scenario` (initial state, disturbances, noise) for `formation`'s graph and
    /// dof, sampled at `dt` (s). Time starts at 0.
    pub fn new(formation: &Formation, scenario: &Scenario, dt: f64) -> Result<Self> {
        let n = formation.agents();
        let dof = formation.dof;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(CoreError::numerical(
                "plant",
                format!("sample time must be finite and > 0, got {dt}"),
            ));
        }
        let check = |what: &str, v: &[Vector3<f64>]| -> Result<Vec<Vector3<f64>>> {
            if v.len() != n {
                return Err(CoreError::dimension(
                    format!("scenario `{}` {what}", scenario.name),
                    format!("{n} agents"),
                    v.len().to_string(),
                ));
            }
            if v.iter().flat_map(|x| x.iter()).any(|x| !x.is_finite()) {
                return Err(CoreError::numerical(
                    format!("scenario `{}` {what}", scenario.name),
                    "not finite",
                ));
            }
            Ok(v.iter().map(|x| truncate(x, dof)).collect())
        };
        let p = check("initial positions", &scenario.initial_positions)?;
        let v = check("initial velocities", &scenario.initial_velocities)?;
        let disturbance = match &scenario.disturbances {
            Some((start, f)) => {
                if !start.is_finite() {
                    return Err(CoreError::numerical(
                        format!("scenario `{}` disturbances", scenario.name),
                        "start must be finite",
                    ));
                }
                Some((*start, check("disturbances", f)?))
            }
            None => None,
        };
        if let Some((sd, _)) = scenario.sensor_noise {
            if !(sd.is_finite() && sd >= 0.0) {
                return Err(CoreError::numerical(
                    format!("scenario `{}` sensor noise", scenario.name),
                    "stddev must be finite and >= 0",
                ));
            }
        }
        let gamma = formation.graph.gamma()?.iter().copied().collect();
        let neighbours = (0..n)
            .map(|i| {
                formation
                    .graph
                    .neighbours(i)
                    .into_iter()
                    .map(|(j, _)| j)
                    .collect()
            })
            .collect();
        Ok(Plant {
            dof,
            dt,
            k: 0,
            p,
            v,
            neighbours,
            gamma,
            disturbance,
            noise: scenario.sensor_noise,
            lag: None,
        })
    }

    /// Gives every agent the first-order actuator lag `tau` (s, module documentation), its
    /// applied accelerations starting at 0; `tau = 0` removes it (the ideal double integrator,
    /// bit for bit). Refused (plant untouched) when `tau` is negative or not finite.
    pub fn set_actuator_lag(&mut self, tau: f64) -> Result<()> {
        if !(tau.is_finite() && tau >= 0.0) {
            return Err(CoreError::numerical(
                "plant actuator lag",
                format!("must be finite and >= 0 s, got {tau}"),
            ));
        }
        self.lag = if tau == 0.0 {
            None
        } else {
            let x = self.dt / tau;
            // 1 - E without cancellation
            let one_minus_e = -(-x).exp_m1();
            Some(ActuatorLag {
                tau,
                e: (-x).exp(),
                cv: tau * one_minus_e,
                cp: tau * (self.dt - tau * one_minus_e),
                a: vec![Vector3::zeros(); self.p.len()],
            })
        };
        Ok(())
    }

    /// The actuator lag tau (s; 0 without).
    pub fn actuator_lag(&self) -> f64 {
        self.lag.as_ref().map_or(0.0, |l| l.tau)
    }

    /// The applied accelerations a_i of the lag state (m/s^2), when the plant has a lag.
    pub fn applied_accelerations(&self) -> Option<&[Vector3<f64>]> {
        self.lag.as_ref().map(|l| l.a.as_slice())
    }

    /// Number of agents N.
    pub fn agents(&self) -> usize {
        self.p.len()
    }

    /// Number of axes.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// Sample time, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Steps taken, k.
    pub fn step_index(&self) -> u64 {
        self.k
    }

    /// Current time `t_k = k dt`, s.
    pub fn time(&self) -> f64 {
        self.k as f64 * self.dt
    }

    /// True positions p_i (m, zero beyond dof).
    pub fn positions(&self) -> &[Vector3<f64>] {
        &self.p
    }

    /// True velocities v_i (m/s, zero beyond dof).
    pub fn velocities(&self) -> &[Vector3<f64>] {
        &self.v
    }

    /// The steering vector gamma (Theorem 1).
    pub fn gamma(&self) -> &[f64] {
        &self.gamma
    }

    /// The disturbance `f_i` applied during the period starting now (m/s^2).
    pub fn disturbance(&self, i: usize) -> Vector3<f64> {
        match &self.disturbance {
            Some((start, f)) if self.time() >= start - 1e-9 * self.dt => f[i],
            _ => Vector3::zeros(),
        }
    }

    /// The sensor readings of agent `i` now: `(j, delta_ij)` for every neighbour j, in
    /// increasing j (m, zero beyond dof, noisy if the scenario says so).
    pub fn measurements(&self, i: usize) -> Vec<(usize, Vector3<f64>)> {
        self.neighbours[i]
            .iter()
            .map(|&j| {
                let mut d = self.p[i] - self.p[j];
                if let Some((sd, seed)) = self.noise {
                    if sd > 0.0 {
                        for a in 0..self.dof {
                            d[a] += sd * sensor_noise(seed, self.k, i, j, a);
                        }
                    }
                }
                (j, d)
            })
            .collect()
    }

    /// Steering point `(p^s, v^s) = (sum gamma_i p_i, sum gamma_i v_i)` (m, m/s).
    pub fn steering_point(&self) -> (Vector3<f64>, Vector3<f64>) {
        let mut ps = Vector3::zeros();
        let mut vs = Vector3::zeros();
        for i in 0..self.agents() {
            ps += self.p[i] * self.gamma[i];
            vs += self.v[i] * self.gamma[i];
        }
        (ps, vs)
    }

    /// Advances by one period with the commands `u` (m/s^2, one per agent, components beyond
    /// dof ignored) and the disturbances held. Rejected, state untouched, when the count is
    /// wrong or a value is not finite.
    pub fn step(&mut self, u: &[Vector3<f64>]) -> Result<()> {
        if u.len() != self.agents() {
            return Err(CoreError::dimension(
                "plant commands",
                format!("{} agents", self.agents()),
                u.len().to_string(),
            ));
        }
        if let Some(i) = u
            .iter()
            .position(|x| x.iter().take(self.dof).any(|c| !c.is_finite()))
        {
            return Err(CoreError::numerical(
                "plant commands",
                format!("command of agent {} is not finite", i + 1),
            ));
        }
        let dof = self.dof;
        let fs: Vec<Vector3<f64>> = (0..u.len()).map(|i| self.disturbance(i)).collect();
        if let Some(lag) = &mut self.lag {
            let dt = self.dt;
            for (i, (ui, f)) in u.iter().zip(fs).enumerate() {
                let (p, v, a) = (&mut self.p[i], &mut self.v[i], &mut lag.a[i]);
                for c in 0..dof {
                    let w = ui[c] + f[c];
                    let gap = a[c] - ui[c];
                    p[c] += dt * v[c] + 0.5 * dt * dt * w + lag.cp * gap;
                    v[c] += dt * w + lag.cv * gap;
                    a[c] = lag.e * a[c] + (1.0 - lag.e) * ui[c];
                }
            }
            self.k += 1;
            return Ok(());
        }
        for (i, (ui, fi)) in u.iter().zip(fs).enumerate() {
            let a = ui + fi;
            let (p, v) = (&mut self.p[i], &mut self.v[i]);
            lti::plant_step(
                &mut p.as_mut_slice()[..dof],
                &mut v.as_mut_slice()[..dof],
                &a.as_slice()[..dof],
                self.dt,
            );
        }
        self.k += 1;
        Ok(())
    }
}

/// The brake applied to an agent whose command has timed out (ARCHITECTURE.md, "Fault
/// policies"): an acceleration opposing the velocity `v` (m/s), of magnitude `max` (m/s^2) or
/// less, so that the velocity does not reverse within one period `dt` (s): `-min(max, |v|/dt)
/// v/|v|`, and zero at rest. A double integrator given zero acceleration keeps its velocity;
/// this brings it to rest in `|v| / max` seconds. Non-finite or non-positive `max` or `dt` give
/// zero.
pub fn brake_acceleration(v: &Vector3<f64>, max: f64, dt: f64) -> Vector3<f64> {
    let speed = v.norm();
    if !(speed > 0.0 && speed.is_finite() && max > 0.0 && max.is_finite() && dt > 0.0) {
        return Vector3::zeros();
    }
    -v * (max.min(speed / dt) / speed)
}

fn truncate(v: &Vector3<f64>, dof: usize) -> Vector3<f64> {
    let mut out = *v;
    for k in dof..3 {
        out[k] = 0.0;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_generator_has_unit_moments_and_is_reproducible() {
        let mut g = SplitMix64::new(42);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| g.next_gaussian()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        // standard errors: mean 1/sqrt(n) = 0.0022, variance sqrt(2/n) = 0.0032; 5 sigma
        assert!(mean.abs() < 0.011, "{mean}");
        assert!((var - 1.0).abs() < 0.016, "{var}");
        let tail = xs.iter().filter(|x| x.abs() > 2.0).count() as f64 / n as f64;
        assert!((tail - 0.0455).abs() < 0.003, "{tail}");
        let mut h = SplitMix64::new(42);
        assert_eq!(h.next_gaussian().to_bits(), xs[0].to_bits());
        // the keyed noise is a function of its key
        assert_eq!(sensor_noise(7, 3, 1, 2, 0), sensor_noise(7, 3, 1, 2, 0));
        assert_ne!(sensor_noise(7, 3, 1, 2, 0), sensor_noise(7, 3, 2, 1, 0));
        assert_ne!(sensor_noise(7, 3, 1, 2, 0), sensor_noise(8, 3, 1, 2, 0));
    }

    #[test]
    fn brake_opposes_the_velocity_bounded_and_stops_at_rest() {
        let dt = 0.01;
        // fast: the bound
        let a = brake_acceleration(&Vector3::new(3.0, -4.0, 0.0), 2.0, dt);
        assert!((a - Vector3::new(-1.2, 1.6, 0.0)).norm() < 1e-15, "{a}");
        // slow: exactly what stops it within one period
        let v = Vector3::new(0.006, 0.008, 0.0);
        let a = brake_acceleration(&v, 2.0, dt);
        assert!((v + a * dt).norm() < 1e-15, "{a}");
        assert_eq!(
            brake_acceleration(&Vector3::zeros(), 2.0, dt),
            Vector3::zeros()
        );
        assert_eq!(brake_acceleration(&v, f64::NAN, dt), Vector3::zeros());
        assert_eq!(brake_acceleration(&v, 0.0, dt), Vector3::zeros());
        // a braked double integrator comes to rest within |v|/max + dt and stays there
        let (mut p, mut vel) = ([0.0, 0.0], [1.5, 0.0]);
        for _ in 0..200 {
            let a = brake_acceleration(&Vector3::new(vel[0], vel[1], 0.0), 2.0, dt);
            lti::plant_step(&mut p, &mut vel, &[a.x, a.y], dt);
        }
        assert!(vel[0].abs() < 1e-12 && vel[1] == 0.0, "{vel:?}");
        // stopping distance v^2 / (2 max) = 0.5625 m, plus at most one period's travel
        assert!(p[0] > 0.5 && p[0] < 0.5625 + 1.5 * dt, "{p:?}");
    }

    fn paper() -> Formation {
        let dir = env!("CARGO_MANIFEST_DIR");
        let f = std::fs::read_to_string(format!("{dir}/../config/paper_case.yaml")).unwrap();
        Formation::from_yaml_str(&f, "paper_case.yaml").unwrap()
    }

    /// The lag plant's one-step map is the exponential of the augmented system
    /// `(p, v, a, u, f)' = [[0, 1, 0, 0, 0], [0, 0, 1, 0, 1], [0, 0, -1/tau, 1/tau, 0], 0, 0]`
    /// over dt, per axis, with the disturbance switched on (sim2) and a nonzero lag state.
    #[test]
    fn lag_step_is_the_exponential_of_the_augmented_system() {
        use nalgebra::{DMatrix, DVector};
        let f = paper();
        let mut sc = f.scenario("sim2").unwrap().clone();
        if let Some((start, _)) = &mut sc.disturbances {
            *start = 0.0;
        }
        let dt = 0.01;
        let tau = 0.05;
        let mut plant = Plant::new(&f, &sc, dt).unwrap();
        plant.set_actuator_lag(tau).unwrap();
        assert_eq!(plant.actuator_lag(), tau);
        let mut m = DMatrix::zeros(5, 5);
        m[(0, 1)] = 1.0;
        m[(1, 2)] = 1.0;
        m[(1, 4)] = 1.0;
        m[(2, 2)] = -1.0 / tau;
        m[(2, 3)] = 1.0 / tau;
        let e = (m * dt).exp();
        let n = plant.agents();
        for k in 0..5 {
            let u: Vec<Vector3<f64>> = (0..n)
                .map(|i| Vector3::new(1.0 + i as f64 - k as f64, 0.5 * k as f64 - 2.0, 0.0))
                .collect();
            let before = plant.clone();
            plant.step(&u).unwrap();
            for (i, ui) in u.iter().enumerate() {
                let fi = before.disturbance(i);
                assert!(fi.norm() > 0.0);
                for a in 0..2 {
                    let x = DVector::from_vec(vec![
                        before.p[i][a],
                        before.v[i][a],
                        before.applied_accelerations().unwrap()[i][a],
                        ui[a],
                        fi[a],
                    ]);
                    let y = &e * x;
                    let got = [
                        plant.p[i][a],
                        plant.v[i][a],
                        plant.applied_accelerations().unwrap()[i][a],
                    ];
                    for r in 0..3 {
                        assert!(
                            (got[r] - y[r]).abs() < 1e-12 * (1.0 + y[r].abs()),
                            "step {k} agent {i} axis {a} state {r}: {} vs {}",
                            got[r],
                            y[r]
                        );
                    }
                }
            }
        }
        // a zero lag is the double integrator, bit for bit; a negative one is refused
        let mut a = Plant::new(&f, &sc, dt).unwrap();
        let b = a.clone();
        a.set_actuator_lag(0.0).unwrap();
        assert_eq!(a, b);
        assert!(a.set_actuator_lag(-1.0).is_err());
        assert!(a.set_actuator_lag(f64::NAN).is_err());
    }

    #[test]
    fn splitmix_reference_values() {
        // first outputs of SplitMix64 seeded with 0 (reference implementation)
        let mut g = SplitMix64::new(0);
        assert_eq!(g.next_u64(), 0xe220_a839_7b1d_cdaf);
        assert_eq!(g.next_u64(), 0x6e78_9e6a_a1b9_65f4);
    }
}
