//! # synth_tool
//!
//! Offline half of the project: analysis and cone-complementarity-linearization (CCL) synthesis
//! of the one dynamic output-feedback controller `(F, G, K, H)` (20)-(21) that every agent runs,
//! with all formation poles in the region `D(0, r) ∩ D(qc, rho)` (section 6 of the paper).

#![deny(missing_docs)]

pub mod analysis;
pub mod ccl;
pub mod certify;
pub mod compare;
pub mod discrete;
pub mod error;
pub mod lmi;
pub mod margins;
pub mod output;
pub mod refine;
pub mod report;
pub mod robust;
pub mod sampled;
pub mod start;
pub mod status;
pub mod synth;

pub use error::{Result, SynthError};
