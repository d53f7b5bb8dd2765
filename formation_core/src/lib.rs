//! # formation_core
//!
//! Pure math of decentralized multi-agent formation control with pole-region placement (the
//! paper in `shared/paper/formation_ccl_paper.md`; equation numbers are the paper's). No I/O,
//! no ROS, no async, no clock: time steps and stamps are inputs.
//!
//! ## Model
//! * Agents (1): `p_i' = v_i`, `v_i' = u_i + f_i`, `p_i, v_i, u_i in R^n` (n = dof), SI units,
//!   inertial frame `world` (REP-103).
//! * Sensing graph (2), (13): agent i measures `delta_ij = p_i - p_j` iff `alpha_ij > 0`;
//!   Laplacian `L = D - A` (14); Assumption 1 (a directed spanning tree) is checked.
//! * Virtual structure (3)-(10): orientation `q^F` (scalar-last quaternion), `omega^F`, driven
//!   by `tau^F`; reference offsets `delta*_i = R(q^F) delta-bar_i` and feedforward
//!   `u_i^F = delta*_i'' + f^F`.
//! * Formation error (12): `eta_p,i = sum_j alpha_ij (delta_ij - delta*_ij)`, with
//!   `delta*_ij = delta*_i - delta*_j` (11).
//! * Controller (20)-(22): `xi_i' = F xi_i + G eta_p,i`, `u_i = K xi_i + H eta_p,i + u_i^F`,
//!   identical for every agent; exact zero-order-hold discretization at the sample time.
//! * Closed loop (26) and its decoupling (Theorem 1): steering point `p^s = (gamma (x) I) p`
//!   with `gamma L = 0`, `gamma 1 = 1`, is a double integrator; the formation poles are the
//!   spectrum of the reduced realization (size `(2n+q)(N-1)`), equal to the union of the modal
//!   blocks `M(lambda_k)` over the nonzero Laplacian eigenvalues.
//! * Pole region (section 6): `D(0, r) ∩ D(qc, rho)`, decay bound `sigma = qc + rho`.
//! * Comparison baseline (section 7): the observer-based consensus protocol of Zhang and Chen
//!   (2017) on the same plant and scenarios, in [`zhang_chen`].
//! * Real robots: yaw, body/world frames, the velocity setpoint that integrates `u_i` for
//!   velocity-driven robots, and the look-ahead point of differential-drive robots, in
//!   [`robot`].

#![deny(missing_docs)]

pub mod agent;
pub mod closed_loop;
pub mod config;
pub mod error;
pub mod graph;
pub mod linalg;
pub mod lti;
pub mod pilot;
pub mod plant;
pub mod poles;
pub mod robot;
pub mod sampled;
pub mod sim;
pub mod steering_point;
pub mod vstruct;
pub mod zhang_chen;

pub use closed_loop::FormationModel;
pub use config::{Formation, Gains};
pub use error::{CoreError, Result};
pub use graph::SensingGraph;
pub use linalg::C64;
pub use lti::{ControlLaw, Controller, DiscreteController};
pub use poles::{PoleAnalysis, Region};
