//! The one error type of `formation_core`.

use thiserror::Error;

/// Everything that can go wrong in the formation core. Numerical *outcomes* (a pole outside a
/// region, a certificate that does not exist) are data, returned in result types; this enum is
/// for inputs that cannot be used and computations that could not be carried out.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CoreError {
    /// A configuration value is wrong; `file` and `field` say where, `msg` says what.
    #[error("{file}: field `{field}`: {msg}")]
    Config {
        /// File the value came from (or a description of the source).
        file: String,
        /// Dotted path of the field inside the file, e.g. `weights[2][1]`.
        field: String,
        /// What is wrong with it.
        msg: String,
    },
    /// A file could not be read or parsed as YAML.
    #[error("{file}: {msg}")]
    Parse {
        /// File that could not be parsed.
        file: String,
        /// The parser's message (with line and column where known).
        msg: String,
    },
    /// The sensing graph violates Assumption 1 (no directed spanning tree).
    #[error(
        "sensing graph has no spanning tree (Assumption 1): from the best root, agent {root}, \
         agents {unreachable:?} cannot be reached; add a measurement path to them"
    )]
    NoSpanningTree {
        /// The agent (1-based) that reaches the most others.
        root: usize,
        /// Agents (1-based) that the root cannot reach through measurement edges.
        unreachable: Vec<usize>,
    },
    /// Matrix or vector dimensions do not agree.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    Dimension {
        /// What was being built.
        what: String,
        /// Expected shape.
        expected: String,
        /// Actual shape.
        got: String,
    },
    /// A numerical routine failed (no convergence, singular system).
    #[error("numerical failure in {what}: {msg}")]
    Numerical {
        /// The routine.
        what: String,
        /// Details.
        msg: String,
    },
    /// A design request that has no solution (e.g. weight design for an impossible gamma).
    #[error("infeasible request in {what}: {msg}")]
    Infeasible {
        /// The request.
        what: String,
        /// Why it has no solution.
        msg: String,
    },
}

impl CoreError {
    /// Shorthand for [`CoreError::Config`].
    pub fn config(file: &str, field: impl Into<String>, msg: impl Into<String>) -> Self {
        CoreError::Config {
            file: file.to_string(),
            field: field.into(),
            msg: msg.into(),
        }
    }
    /// Shorthand for [`CoreError::Numerical`].
    pub fn numerical(what: impl Into<String>, msg: impl Into<String>) -> Self {
        CoreError::Numerical {
            what: what.into(),
            msg: msg.into(),
        }
    }
    /// Shorthand for [`CoreError::Dimension`].
    pub fn dimension(
        what: impl Into<String>,
        expected: impl Into<String>,
        got: impl Into<String>,
    ) -> Self {
        CoreError::Dimension {
            what: what.into(),
            expected: expected.into(),
            got: got.into(),
        }
    }
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, CoreError>;
