//! The error type of the node plumbing.

use thiserror::Error;

/// What can go wrong while setting a node up. Every variant's message names what was wrong and
/// where (file, field, argument, agent), so a binary can print it and exit.
#[derive(Debug, Error)]
pub enum Error {
    /// A command-line argument (own flag or `--ros-args` part) is wrong: exit status 2.
    #[error("{0}")]
    Usage(String),
    /// A file could not be read, parsed or validated, or a setting is invalid.
    #[error("{0}")]
    Config(String),
    /// The DDS layer refused something (participant, node, topic, reader, writer).
    #[error("DDS: {0}")]
    Dds(String),
    /// Any other failure at run time (lost peer, timeout, I/O).
    #[error("{0}")]
    Runtime(String),
}

impl Error {
    /// Shorthand for [`Error::Usage`].
    pub fn usage(msg: impl Into<String>) -> Self {
        Error::Usage(msg.into())
    }
    /// Shorthand for [`Error::Config`].
    pub fn config(msg: impl Into<String>) -> Self {
        Error::Config(msg.into())
    }
    /// Shorthand for [`Error::Dds`].
    pub fn dds(msg: impl std::fmt::Display) -> Self {
        Error::Dds(msg.to_string())
    }
    /// Shorthand for [`Error::Runtime`].
    pub fn runtime(msg: impl Into<String>) -> Self {
        Error::Runtime(msg.into())
    }
    /// Process exit status for this error: 2 for usage errors, 1 otherwise.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Usage(_) => 2,
            _ => 1,
        }
    }
}

impl From<formation_core::CoreError> for Error {
    fn from(e: formation_core::CoreError) -> Self {
        Error::Config(e.to_string())
    }
}

/// Result alias of the crate.
pub type Result<T> = std::result::Result<T, Error>;
