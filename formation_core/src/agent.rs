//! One agent's controller: formation error (12), the discretized dynamic output feedback
//! (20)-(21) and the virtual-structure feedforward (9)-(10), summed as (22). This is the whole
//! computation of an `agent_node`; it has no I/O and no clock.
//!
//! At each sample `t_k`, from the relative measurements `delta_ij = p_i - p_j` (m, world frame)
//! of every graph neighbour `j` and the pilot's broadcast `(f^F, tau^F, q^F, omega^F)`:
//!
//! * `delta*_ij = R(q^F) (delta-bar_i - delta-bar_j)` (7), (11) (m);
//! * `eta_i = sum_j alpha_ij (delta_ij - delta*_ij)` (12) (m, first `dof` components);
//! * `u_i^FB = K xi_i + H eta_i` (21) (m/s^2);
//! * `xi_i <- Phi xi_i + Gamma eta_i`, the exact zero-order-hold discretization of (20) at the
//!   sample time `dt` (`Phi = e^{F dt}`, `Gamma = int_0^dt e^{F s} ds G`);
//! * `u_i^F = delta*_i'' + f^F` (9), (10), with `delta*_i''` of [`VirtualStructure::reference`]
//!   for `delta-bar_i` and `tau^F`, projected on the first `dof` axes (m/s^2);
//! * `u_i = u_i^FB + u_i^F` (22), applied on `[t_k, t_k + dt)`; components beyond `dof` are 0.
//!
//! `xi_i` starts at 0, which gives (27) of Theorem 1 for the whole formation. A SISO controller
//! (`n = 1`) on a formation with `dof > 1` is used on every axis ([`Controller::per_axis`]); an
//! `n = dof` controller is used as is. Agents are 0-based here and 1-based in every message.

use nalgebra::{DVector, Matrix3, Vector3};

use crate::closed_loop::check_controller_dof;
use crate::config::Formation;
use crate::error::{CoreError, Result};
use crate::lti::{Controller, DiscreteController};
use crate::pilot::SteeringCommand;
use crate::vstruct::VirtualStructure;

/// The pilot's broadcast as an agent receives it.
pub type SteeringInput = SteeringCommand;

/// A graph neighbour of an agent: agent `index` (0-based) is measured with weight
/// `alpha_ij = weight > 0` and has shape offset `shape = delta-bar_j` (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Index j (0-based).
    pub index: usize,
    /// Weight alpha_ij (> 0).
    pub weight: f64,
    /// Offset delta-bar_j from the steering point (m, 3D, zero beyond dof).
    pub shape: Vector3<f64>,
}

/// `delta*_ij = R(q) (delta-bar_i - delta-bar_j)` for a rotation matrix `R(q)` (7), (11).
pub fn reference_offset(
    rotation: &Matrix3<f64>,
    shape_i: &Vector3<f64>,
    shape_j: &Vector3<f64>,
) -> Vector3<f64> {
    rotation * (shape_i - shape_j)
}

/// One agent's controller state and parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    index: usize,
    dof: usize,
    shape: Vector3<f64>,
    neighbours: Vec<Neighbour>,
    controller: DiscreteController,
    xi: DVector<f64>,
}

impl Agent {
    /// Agent `index` (0-based) of a `dof`-axis formation with offset `shape` (delta-bar_i, m),
    /// its graph `neighbours`, the shared controller (SISO per axis, or `n = dof`) and the sample
    /// time `dt` (s). Refuses duplicate or self neighbours, non-positive or non-finite weights,
    /// non-finite offsets and controllers of another size.
    pub fn new(
        index: usize,
        dof: usize,
        shape: Vector3<f64>,
        neighbours: Vec<Neighbour>,
        controller: &Controller,
        dt: f64,
    ) -> Result<Self> {
        check_controller_dof(controller, dof, "controller")?;
        let dc = controller.discretize(dt)?;
        Agent::new_discrete(index, dof, shape, neighbours, &dc)
    }

    /// As [`Agent::new`] with the controller already discrete (a `controller_discrete:` design,
    /// or a continuous one discretized by the caller), run as is at its period `controller.dt`.
    /// A SISO controller on a formation with `dof > 1` is used on every axis
    /// ([`DiscreteController::per_axis`]); [`Agent::new`] discretizes the SISO controller and then
    /// expands it the same way, so both give bit-identical agents.
    pub fn new_discrete(
        index: usize,
        dof: usize,
        shape: Vector3<f64>,
        neighbours: Vec<Neighbour>,
        controller: &DiscreteController,
    ) -> Result<Self> {
        let what = format!("agent {}", index + 1);
        if !(1..=3).contains(&dof) {
            return Err(CoreError::dimension(
                format!("{what}: dof"),
                "1, 2 or 3",
                dof.to_string(),
            ));
        }
        if shape.iter().any(|x| !x.is_finite()) {
            return Err(CoreError::numerical(
                &what,
                format!("shape offset is not finite: {:?}", shape.as_slice()),
            ));
        }
        for (k, nb) in neighbours.iter().enumerate() {
            if nb.index == index {
                return Err(CoreError::dimension(
                    format!("{what}: neighbours"),
                    "other agents",
                    format!("itself (agent {})", index + 1),
                ));
            }
            if neighbours[..k].iter().any(|o| o.index == nb.index) {
                return Err(CoreError::dimension(
                    format!("{what}: neighbours"),
                    "each neighbour once",
                    format!("agent {} twice", nb.index + 1),
                ));
            }
            if !(nb.weight.is_finite() && nb.weight > 0.0) {
                return Err(CoreError::numerical(
                    &what,
                    format!(
                        "weight of neighbour agent {} must be finite and > 0, got {}",
                        nb.index + 1,
                        nb.weight
                    ),
                ));
            }
            if nb.shape.iter().any(|x| !x.is_finite()) {
                return Err(CoreError::numerical(
                    &what,
                    format!(
                        "shape offset of neighbour agent {} is not finite",
                        nb.index + 1
                    ),
                ));
            }
        }
        let dc = match controller.dof() {
            n if n == dof => controller.clone(),
            1 => controller.per_axis(dof),
            n => {
                return Err(CoreError::config(
                    "controller",
                    "controller.H",
                    format!("controller has n = {n} axes but the formation has dof = {dof}; use a SISO (1x1 H) per-axis controller or an n = {dof} one"),
                ))
            }
        };
        let q = dc.order();
        Ok(Agent {
            index,
            dof,
            shape,
            neighbours,
            controller: dc,
            xi: DVector::zeros(q),
        })
    }

    /// Agent `index` (0-based) of `formation`: its row of the weights, its and its neighbours'
    /// shape offsets, the shared `controller`, sample time `dt` (s).
    pub fn from_formation(
        formation: &Formation,
        index: usize,
        controller: &Controller,
        dt: f64,
    ) -> Result<Self> {
        check_controller_dof(controller, formation.dof, "controller")?;
        Agent::from_formation_discrete(formation, index, &controller.discretize(dt)?)
    }

    /// As [`Agent::from_formation`] with a discrete controller run at its own period (see
    /// [`crate::lti::ControlLaw::at_sample_time`] for the check against the formation's period).
    pub fn from_formation_discrete(
        formation: &Formation,
        index: usize,
        controller: &DiscreteController,
    ) -> Result<Self> {
        let n = formation.agents();
        if index >= n {
            return Err(CoreError::dimension(
                "agent index",
                format!("agent 1..={n}"),
                format!("agent {}", index + 1),
            ));
        }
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
        Agent::new_discrete(
            index,
            formation.dof,
            formation.shape[index],
            neighbours,
            controller,
        )
    }

    /// Index (0-based).
    pub fn index(&self) -> usize {
        self.index
    }

    /// Number of axes.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// Own shape offset delta-bar_i (m).
    pub fn shape(&self) -> &Vector3<f64> {
        &self.shape
    }

    /// The neighbours, in the order given at construction.
    pub fn neighbours(&self) -> &[Neighbour] {
        &self.neighbours
    }

    /// Controller state xi_i.
    pub fn state(&self) -> &DVector<f64> {
        &self.xi
    }

    /// The discretized controller in use (per-axis expanded).
    pub fn controller(&self) -> &DiscreteController {
        &self.controller
    }

    /// Controller state back to 0 (the start condition (27)). Note (ARCHITECTURE.md): a reset
    /// in the middle of a run makes the gamma-average of the states nonzero, which accelerates
    /// the steering point until the pilot's steering loop absorbs it.
    pub fn reset(&mut self) {
        self.xi.fill(0.0);
    }

    /// Checks a measurement set: exactly one finite `delta_ij` (all three components) for every
    /// neighbour j, nothing else. Errors: [`CoreError::Dimension`] for a missing, duplicate or
    /// unknown neighbour, [`CoreError::Numerical`] for a non-finite value.
    pub fn check_measurements(&self, measurements: &[(usize, Vector3<f64>)]) -> Result<()> {
        self.check_available(measurements)?;
        if measurements.len() != self.neighbours.len() {
            let missing = self
                .neighbours
                .iter()
                .map(|n| n.index)
                .filter(|j| !measurements.iter().any(|(m, _)| m == j))
                .map(|j| (j + 1).to_string())
                .collect::<Vec<_>>()
                .join(", ");
            return Err(CoreError::dimension(
                format!("measurements of agent {}", self.index + 1),
                self.expected_measurements(),
                format!("none from agent [{missing}]"),
            ));
        }
        Ok(())
    }

    fn expected_measurements(&self) -> String {
        format!(
            "one delta_ij from each neighbour agent [{}]",
            self.neighbours
                .iter()
                .map(|n| (n.index + 1).to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    }

    /// Checks a partial measurement set: at most one finite `delta_ij` per neighbour j, no
    /// unknown neighbour; neighbours may be missing ([`Agent::step_available`]).
    pub fn check_available(&self, measurements: &[(usize, Vector3<f64>)]) -> Result<()> {
        let what = format!("measurements of agent {}", self.index + 1);
        let expected = || self.expected_measurements();
        for (k, (j, d)) in measurements.iter().enumerate() {
            if !self.neighbours.iter().any(|n| n.index == *j) {
                return Err(CoreError::dimension(
                    &what,
                    expected(),
                    format!("a measurement of unknown neighbour agent {}", j + 1),
                ));
            }
            if measurements[..k].iter().any(|(o, _)| o == j) {
                return Err(CoreError::dimension(
                    &what,
                    expected(),
                    format!("two measurements of agent {}", j + 1),
                ));
            }
            if d.iter().any(|x| !x.is_finite()) {
                return Err(CoreError::numerical(
                    &what,
                    format!(
                        "delta_{}{} is not finite: {:?}",
                        self.index + 1,
                        j + 1,
                        d.as_slice()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Formation error (12) `eta_i = sum_j alpha_ij (delta_ij - R(q)(delta-bar_i - delta-bar_j))`
    /// for a checked measurement set (zero beyond dof).
    pub fn formation_error(
        &self,
        measurements: &[(usize, Vector3<f64>)],
        steering: &SteeringInput,
    ) -> Result<Vector3<f64>> {
        self.check_measurements(measurements)?;
        check_steering(self.index, steering)?;
        Ok(self.eta(measurements, &steering.q.rotation()))
    }

    /// (12) over the neighbours present in `measurements` (a missing neighbour's term is left
    /// out, as if alpha_ij were 0).
    fn eta(&self, measurements: &[(usize, Vector3<f64>)], r: &Matrix3<f64>) -> Vector3<f64> {
        let mut eta = Vector3::zeros();
        // sum in the neighbours' order, whatever the order of the measurements
        for nb in &self.neighbours {
            let Some(d) = measurements
                .iter()
                .find(|(j, _)| *j == nb.index)
                .map(|(_, d)| d)
            else {
                continue;
            };
            eta += (d - reference_offset(r, &self.shape, &nb.shape)) * nb.weight;
        }
        for k in self.dof..3 {
            eta[k] = 0.0;
        }
        eta
    }

    /// One sample: `u_i(t_k)` (m/s^2, held on `[t_k, t_k + dt)`) from the measurements
    /// `(j, delta_ij)` (any order) and the pilot's broadcast for `t_k`, then the controller state
    /// update. A measurement set that is incomplete, has an unknown or duplicate neighbour or a
    /// non-finite value, or a non-finite broadcast (or a zero quaternion), is rejected with an
    /// error and the state is left untouched.
    pub fn step(
        &mut self,
        measurements: &[(usize, Vector3<f64>)],
        steering: &SteeringInput,
    ) -> Result<Vector3<f64>> {
        self.check_measurements(measurements)?;
        self.step_available(measurements, steering)
    }

    /// [`Agent::step`] with the neighbours that are present: a missing neighbour's term of
    /// (12) is left out (alpha_ij treated as 0), which is the controller on the reduced graph
    /// without that edge; with no measurement at all, `eta_i = 0` and the controller runs on
    /// its state and the feedforward alone. This is the runtime's policy for a silent sensor
    /// (ARCHITECTURE.md, "Fault policies"). Unknown or duplicate neighbours and non-finite
    /// values are rejected as in [`Agent::step`].
    pub fn step_available(
        &mut self,
        measurements: &[(usize, Vector3<f64>)],
        steering: &SteeringInput,
    ) -> Result<Vector3<f64>> {
        self.check_available(measurements)?;
        check_steering(self.index, steering)?;
        let r = steering.q.rotation();
        let eta3 = self.eta(measurements, &r);
        let eta = DVector::from_iterator(self.dof, eta3.iter().take(self.dof).copied());
        let ufb = self.controller.output(&self.xi, &eta);
        let vs = VirtualStructure {
            q: steering.q,
            omega: steering.omega,
        };
        let uff = vs.reference(&self.shape, &steering.tau).acceleration + steering.f;
        let mut u = Vector3::zeros();
        for k in 0..self.dof {
            u[k] = ufb[k] + uff[k];
        }
        self.xi = self.controller.update(&self.xi, &eta);
        Ok(u)
    }
}

fn check_steering(index: usize, s: &SteeringInput) -> Result<()> {
    if !s.is_finite() || s.q.norm() == 0.0 {
        return Err(CoreError::numerical(
            format!("steering input of agent {}", index + 1),
            format!("not finite or zero quaternion: {s:?}"),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    fn siso() -> Controller {
        Controller::new(
            DMatrix::from_row_slice(1, 1, &[-1.0]),
            DMatrix::from_row_slice(1, 1, &[1.0]),
            DMatrix::from_row_slice(1, 1, &[2.0]),
            DMatrix::from_row_slice(1, 1, &[-3.0]),
            "test",
        )
        .unwrap()
    }

    #[test]
    fn eta_and_output_by_hand() {
        // agent 1 at shape (1, 0), neighbour 2 at shape (-1, 0), weight 0.5, no rotation:
        // delta*_12 = (2, 0); measured (2.4, -0.2): eta = 0.5 (0.4, -0.2) = (0.2, -0.1)
        let nb = vec![Neighbour {
            index: 1,
            weight: 0.5,
            shape: Vector3::new(-1.0, 0.0, 0.0),
        }];
        let mut a = Agent::new(0, 2, Vector3::new(1.0, 0.0, 0.0), nb, &siso(), 0.1).unwrap();
        let s = SteeringCommand {
            f: Vector3::new(0.5, 0.0, 7.0),
            ..Default::default()
        };
        let u = a.step(&[(1, Vector3::new(2.4, -0.2, 0.0))], &s).unwrap();
        // xi = 0: u = H eta + f = (-0.6 + 0.5, 0.3, 0) (z dropped: dof 2)
        assert!((u - Vector3::new(-0.1, 0.3, 0.0)).norm() < 1e-15, "{u}");
        // xi <- e^{-0.1} 0 + (1 - e^{-0.1}) eta
        let g = 1.0 - (-0.1f64).exp();
        assert!((a.state()[0] - g * 0.2).abs() < 1e-14 && (a.state()[1] + g * 0.1).abs() < 1e-14);
        a.reset();
        assert_eq!(a.state().norm(), 0.0);
    }

    #[test]
    fn a_missing_edge_is_left_out_of_eta() {
        let nb = vec![
            Neighbour {
                index: 1,
                weight: 0.5,
                shape: Vector3::new(-1.0, 0.0, 0.0),
            },
            Neighbour {
                index: 2,
                weight: 2.0,
                shape: Vector3::zeros(),
            },
        ];
        let a0 = Agent::new(0, 2, Vector3::new(1.0, 0.0, 0.0), nb, &siso(), 0.1).unwrap();
        let s = SteeringCommand::default();
        let d12 = (1, Vector3::new(2.4, -0.2, 0.0));
        let d13 = (2, Vector3::new(1.0, 0.3, 0.0));
        // both edges: step == step_available
        let (mut a, mut b) = (a0.clone(), a0.clone());
        assert_eq!(
            a.step(&[d12, d13], &s).unwrap(),
            b.step_available(&[d13, d12], &s).unwrap()
        );
        // edge 1<-3 missing: step refuses, step_available uses 1<-2 alone (eta = (0.2, -0.1))
        let mut a = a0.clone();
        assert!(a.step(&[d12], &s).is_err());
        assert_eq!(a.state().norm(), 0.0, "a refused step leaves the state");
        let u = a.step_available(&[d12], &s).unwrap();
        assert!((u - Vector3::new(-0.6, 0.3, 0.0)).norm() < 1e-15, "{u}");
        // no edge at all: eta = 0, u = K xi + H 0 + u^F
        let mut a = a0.clone();
        assert_eq!(a.step_available(&[], &s).unwrap(), Vector3::zeros());
        // duplicates, unknown neighbours and NaN are still refused
        assert!(a.step_available(&[d12, d12], &s).is_err());
        assert!(a.step_available(&[(3, Vector3::zeros())], &s).is_err());
        assert!(a
            .step_available(&[(1, Vector3::new(f64::NAN, 0.0, 0.0))], &s)
            .is_err());
    }
}
