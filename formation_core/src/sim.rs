//! In-process lockstep simulation of the whole closed loop: plant (1) with sensors, pilot
//! (3)-(6) and N agents (12), (20)-(22), in the order the DDS lockstep uses (ARCHITECTURE.md,
//! "Lockstep"). At each `t_k = k dt`:
//!
//! 1. the plant produces every agent's measurements `delta_ij(t_k)` and the steering point
//!    `(p^s, v^s)(t_k)`;
//! 2. the pilot produces its command for `[t_k, t_k+1)` and the virtual structure state at `t_k`;
//! 3. each agent computes `u_i(t_k)`;
//! 4. the plant advances with every `u_i` (and `f_i`) held on `[t_k, t_k+1)`.
//!
//! The run has `K = round(duration / dt)` plant steps and `K + 1` records, `t_0 = 0 ... t_K`;
//! the last record's `u` is the command the loop computed at `t_K` (not applied). The formation
//! error of edge (i, j) (agent i measures j) is `e_ij(t) = (p_i - p_j) - delta*_ij(t)` with the
//! true positions and `delta*_ij = R(q^F(t)) (delta-bar_i - delta-bar_j)` (m). Nothing here
//! reads a clock or draws unseeded randomness: identical inputs give bit-identical results.

use std::fmt::Write;

use nalgebra::Vector3;

use crate::agent::{reference_offset, Agent};
use crate::config::{Formation, Scenario};
use crate::error::{CoreError, Result};
use crate::lti::{Controller, DiscreteController};
use crate::pilot::{Pilot, SteeringCommand};
use crate::plant::Plant;

/// The state of the loop at one sample `t_k`.
#[derive(Debug, PartialEq)]
pub struct StepRecord {
    /// `t_k`, s.
    pub t: f64,
    /// Positions p_i(t_k), m.
    pub p: Vec<Vector3<f64>>,
    /// Velocities v_i(t_k), m/s.
    pub v: Vec<Vector3<f64>>,
    /// Commands u_i applied on `[t_k, t_k + dt)`, m/s^2 (disturbances not included).
    pub u: Vec<Vector3<f64>>,
    /// Steering point p^s(t_k), m.
    pub steering_point: Vector3<f64>,
    /// Steering point velocity v^s(t_k), m/s.
    pub steering_velocity: Vector3<f64>,
    /// The pilot's broadcast for t_k.
    pub steering: SteeringCommand,
    /// Formation errors e_ij(t_k) per edge, in the order of [`SimResult::edges`], m.
    pub formation_errors: Vec<Vector3<f64>>,
}

impl Clone for StepRecord {
    fn clone(&self) -> Self {
        StepRecord {
            t: self.t,
            p: self.p.clone(),
            v: self.v.clone(),
            u: self.u.clone(),
            steering_point: self.steering_point,
            steering_velocity: self.steering_velocity,
            steering: self.steering,
            formation_errors: self.formation_errors.clone(),
        }
    }

    /// Field by field, reusing this record's vectors (a long run's bounded history of records
    /// copies into old records instead of allocating new ones).
    fn clone_from(&mut self, source: &Self) {
        self.t = source.t;
        self.p.clone_from(&source.p);
        self.v.clone_from(&source.v);
        self.u.clone_from(&source.u);
        self.steering_point = source.steering_point;
        self.steering_velocity = source.steering_velocity;
        self.steering = source.steering;
        self.formation_errors.clone_from(&source.formation_errors);
    }
}

/// Figures of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSummary {
    /// Plant steps K.
    pub steps: usize,
    /// `t_K`, s.
    pub final_time: f64,
    /// p^s(0), m.
    pub initial_steering_point: Vector3<f64>,
    /// p^s(t_K), m.
    pub final_steering_point: Vector3<f64>,
    /// `max_ij |e_ij(t_K)|` (Euclidean norm over the dof axes), m.
    pub max_final_formation_error: f64,
    /// `max_k max_ij |e_ij(t_k)|`, m.
    pub peak_formation_error: f64,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq)]
pub struct SimResult {
    /// Number of axes.
    pub dof: usize,
    /// Sample time, s.
    pub dt: f64,
    /// Graph edges `(i, j)`, agent i measures j (0-based), the order of `formation_errors`.
    pub edges: Vec<(usize, usize)>,
    /// Records at `t_0 ... t_K`.
    pub records: Vec<StepRecord>,
    /// Figures.
    pub summary: SimSummary,
}

/// Runs `scenario` of `formation` with the shared `controller` (SISO per axis or `n = dof`) at
/// sample time `dt` (s), lockstep, in process (module documentation). Errors come from building
/// the parts or from an agent or the plant refusing a value (a non-finite number).
pub fn simulate(
    formation: &Formation,
    controller: &Controller,
    scenario: &Scenario,
    dt: f64,
) -> Result<SimResult> {
    simulate_with(formation, controller, scenario, dt, &SimOptions::default())
}

/// Events of a run that the runtime can also produce, so that its fault runs have an exact
/// in-process reference ([`simulate_with`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimOptions {
    /// `(k, i)`: agent i's (0-based) controller state is reset to 0 just before it computes
    /// step k, as an agent process restarted at step k does (ARCHITECTURE.md: the
    /// gamma-average of the states then drifts the steering point).
    pub resets: Vec<(u64, usize)>,
    /// d: the plant applies at step k the commands computed at step k - d (zero for k < d),
    /// as `plant_sim --command-delay-steps d` does; the records' `u` are the applied ones.
    pub command_delay_steps: usize,
    /// tau (s): every agent's applied acceleration follows its command through the first-order
    /// lag `a' = (u - a) / tau` ([`Plant::set_actuator_lag`]), as `plant_sim --actuator-lag tau`
    /// does; 0 is the ideal double integrator. The records' `u` stay the commands.
    pub actuator_lag: f64,
}

/// [`simulate`] with the events of `options`.
pub fn simulate_with(
    formation: &Formation,
    controller: &Controller,
    scenario: &Scenario,
    dt: f64,
    options: &SimOptions,
) -> Result<SimResult> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(CoreError::numerical(
            "simulation",
            format!("sample time must be finite and > 0, got {dt}"),
        ));
    }
    crate::closed_loop::check_controller_dof(controller, formation.dof, "controller")?;
    simulate_discrete(formation, &controller.discretize(dt)?, scenario, options)
}

/// [`simulate_with`] with a discrete controller (`controller_discrete:` gains), run as is at its
/// own period `controller.dt`, which is the simulation's sample time. [`simulate_with`]
/// discretizes a continuous controller and calls this, so a discrete controller equal to
/// `c.discretize(dt)` gives bit-identical records to `c` at `dt`. (Checking `controller.dt`
/// against the formation's `sample_time` is the caller's: [`crate::Gains::discrete_at`].)
pub fn simulate_discrete(
    formation: &Formation,
    controller: &DiscreteController,
    scenario: &Scenario,
    options: &SimOptions,
) -> Result<SimResult> {
    let dt = controller.dt;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(CoreError::numerical(
            "simulation",
            format!("sample time must be finite and > 0, got {dt}"),
        ));
    }
    let n = formation.agents();
    let dof = formation.dof;
    let mut plant = Plant::new(formation, scenario, dt)?;
    plant.set_actuator_lag(options.actuator_lag)?;
    let mut pilot = Pilot::new(&scenario.pilot, dof, dt)?;
    let mut agents = (0..n)
        .map(|i| Agent::from_formation_discrete(formation, i, controller))
        .collect::<Result<Vec<_>>>()?;
    let edges = formation.graph.edges();
    let steps = ((scenario.duration / dt).round() as usize).max(1);
    let mut records = Vec::with_capacity(steps + 1);
    let mut delayed: std::collections::VecDeque<Vec<Vector3<f64>>> = Default::default();
    for k in 0..=steps {
        // 1. sensors and steering point at t_k
        let t = plant.time();
        let meas: Vec<_> = (0..n).map(|i| plant.measurements(i)).collect();
        let (ps, vs) = plant.steering_point();
        // 2. pilot
        let cmd = pilot.step(t, Some((ps, vs)));
        // 3. agents
        for &(_, i) in options.resets.iter().filter(|(rk, _)| *rk == k as u64) {
            if let Some(a) = agents.get_mut(i) {
                a.reset();
            }
        }
        let computed = agents
            .iter_mut()
            .zip(meas.iter())
            .map(|(a, m)| a.step(m, &cmd))
            .collect::<Result<Vec<_>>>()?;
        let u = if options.command_delay_steps == 0 {
            computed
        } else {
            delayed.push_back(computed);
            if delayed.len() > options.command_delay_steps {
                delayed.pop_front().expect("non-empty")
            } else {
                vec![Vector3::zeros(); n]
            }
        };
        let p = plant.positions();
        let formation_errors = formation_errors(formation, p, &cmd);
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
        // 4. plant
        if k < steps {
            plant.step(&u)?;
        }
    }
    Ok(SimResult::from_records(dof, dt, edges.to_vec(), records))
}

/// Formation errors `e_ij = (p_i - p_j) - R(q^F)(delta-bar_i - delta-bar_j)` at positions `p`
/// (m) for every graph edge (`formation.graph.edges()` order), zero beyond dof.
pub fn formation_errors(
    formation: &Formation,
    p: &[Vector3<f64>],
    steering: &SteeringCommand,
) -> Vec<Vector3<f64>> {
    let r = steering.q.rotation();
    formation
        .graph
        .edges()
        .iter()
        .map(|&(i, j)| {
            let mut e =
                p[i] - p[j] - reference_offset(&r, &formation.shape[i], &formation.shape[j]);
            for a in formation.dof..3 {
                e[a] = 0.0;
            }
            e
        })
        .collect()
}

/// `max_ij |e_ij|` of a record, m.
pub fn max_error(r: &StepRecord) -> f64 {
    r.formation_errors
        .iter()
        .map(|e| e.norm())
        .fold(0.0, f64::max)
}

/// A run's figures from its first and last records, its step count and its peak error.
pub fn summary(first: &StepRecord, last: &StepRecord, steps: usize, peak: f64) -> SimSummary {
    SimSummary {
        steps,
        final_time: last.t,
        initial_steering_point: first.steering_point,
        final_steering_point: last.steering_point,
        max_final_formation_error: max_error(last),
        peak_formation_error: peak,
    }
}

impl SimResult {
    /// A run from its records `t_0 ... t_K` (at least one), with its summary.
    pub fn from_records(
        dof: usize,
        dt: f64,
        edges: Vec<(usize, usize)>,
        records: Vec<StepRecord>,
    ) -> Self {
        let first = records.first().expect("at least one record");
        let last = records.last().expect("at least one record");
        let peak = records.iter().map(max_error).fold(0.0, f64::max);
        let summary = summary(first, last, records.len() - 1, peak);
        SimResult {
            dof,
            dt,
            edges,
            records,
            summary,
        }
    }
}

/// The trajectory as CSV text, one row per record and agent:
/// `t,agent,px,py[,pz],vx,vy[,vz],ux,uy[,uz]` (agent from 1, only the dof axes; numbers in
/// Rust's shortest round-trip form). Pure string building.
pub fn trajectory_csv(result: &SimResult) -> String {
    let axes = ["x", "y", "z"];
    let dof = result.dof;
    let mut out = String::from("t,agent");
    for var in ["p", "v", "u"] {
        for ax in &axes[..dof] {
            let _ = write!(out, ",{var}{ax}");
        }
    }
    out.push('\n');
    for r in &result.records {
        for i in 0..r.p.len() {
            let _ = write!(out, "{:?},{}", r.t, i + 1);
            for x in [&r.p[i], &r.v[i], &r.u[i]] {
                for a in 0..dof {
                    let _ = write!(out, ",{:?}", x[a]);
                }
            }
            out.push('\n');
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(n: usize, x: f64) -> StepRecord {
        let v = vec![Vector3::new(x, -x, 2.0 * x); n];
        StepRecord {
            t: x,
            p: v.clone(),
            v: v.clone(),
            u: v.clone(),
            steering_point: Vector3::new(x, 0.0, 0.0),
            steering_velocity: Vector3::new(0.0, x, 0.0),
            steering: SteeringCommand::default(),
            formation_errors: v,
        }
    }

    #[test]
    fn clone_from_copies_every_field_into_the_records_own_vectors() {
        let source = record(20, 1.5);
        let mut target = record(20, -3.0);
        let buffers = |r: &StepRecord| {
            [
                r.p.as_ptr(),
                r.v.as_ptr(),
                r.u.as_ptr(),
                r.formation_errors.as_ptr(),
            ]
        };
        let before = buffers(&target);
        target.clone_from(&source);
        assert_eq!(target, source);
        assert_eq!(buffers(&target), before);
        assert_eq!(source.clone(), source);
    }
}
