//! The one error type of the synthesis library.
//!
//! An error caused by another error keeps it as its [`std::error::Error::source`] (`Core`,
//! `Io`, `Json`), so `synth_tool`'s `main` prints the whole chain (`{:#}` of anyhow:
//! `report/poles.svg: cannot write: No space left on device`). `Spec` and `Output` are for
//! failures that have no source error.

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
    /// An output that could not be produced, for a reason that is not another error (use
    /// [`SynthError::Io`] or [`SynthError::Json`] when there is one).
    #[error("{path}: {msg}")]
    Output {
        /// File.
        path: String,
        /// Why.
        msg: String,
    },
    /// Reading or writing a file or directory failed.
    #[error("{path}: {what}")]
    Io {
        /// File or directory.
        path: String,
        /// What was being done (`cannot write`, `cannot create the report directory`).
        what: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// Serialising an output to JSON failed.
    #[error("{path}: cannot serialise the JSON")]
    Json {
        /// File it was for.
        path: String,
        /// The serde_json error.
        #[source]
        source: serde_json::Error,
    },
}

impl SynthError {
    /// A [`SynthError::Io`] for `path` (its `display()`), doing `what`.
    pub fn io(path: &std::path::Path, what: &str, source: std::io::Error) -> Self {
        SynthError::Io {
            path: path.display().to_string(),
            what: what.to_string(),
            source,
        }
    }
}

/// Result alias.
pub type Result<T> = std::result::Result<T, SynthError>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn io_errors_keep_their_source() {
        let e = SynthError::io(
            std::path::Path::new("out/poles.svg"),
            "cannot write",
            std::io::Error::new(std::io::ErrorKind::StorageFull, "disk full"),
        );
        assert_eq!(e.to_string(), "out/poles.svg: cannot write");
        let src = e.source().expect("the I/O error is the source");
        assert_eq!(src.to_string(), "disk full");
        // what main prints: anyhow's alternate form walks the chain
        assert_eq!(
            format!("{:#}", anyhow::Error::from(e)),
            "out/poles.svg: cannot write: disk full"
        );
        let j = serde_json::from_str::<serde_json::Value>("{").unwrap_err();
        let e = SynthError::Json {
            path: "run.json".into(),
            source: j,
        };
        assert!(e.source().is_some());
        assert!(format!("{:#}", anyhow::Error::from(e))
            .starts_with("run.json: cannot serialise the JSON: "));
    }
}
