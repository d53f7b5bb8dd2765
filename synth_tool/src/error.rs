//! The one error type of the synthesis library.

use thiserror::Error;

/// Errors of `synth_tool`'s library. Solver outcomes (infeasible, inaccurate, iteration limit)
/// are *not* errors: they are recorded as data in the run's history.
#[derive(Debug, Error)]
pub enum SynthError {
    /// Invalid input or a failed core computation.
    #[error(transparent)]
    Core(#[from] formation_core::CoreError),
    /// A specification that cannot be started from (e.g. the initial controller misses the
    /// initial region).
    #[error("{0}")]
    Spec(String),
    /// Writing outputs failed.
    #[error("{path}: {msg}")]
    Output {
        /// File.
        path: String,
        /// Why.
        msg: String,
    },
}

/// Result alias.
pub type Result<T> = std::result::Result<T, SynthError>;
