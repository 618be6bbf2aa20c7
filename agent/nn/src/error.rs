//! The error type of the agent's crates: defined here, re-exported by
//! `aifnav-train` and `aifnav-agent`.

/// Everything that can go wrong in the agent: bad inputs, bad files, tensor errors.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// A tensor operation failed (shape mismatch, etc.).
    #[error("tensor error: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A model or config file is missing, truncated, corrupt or mismatched.
    #[error("{path}: {message}")]
    File {
        /// The file at fault.
        path: String,
        /// What is wrong with it.
        message: String,
    },
    /// An argument or configuration value is out of range.
    #[error("invalid argument: {0}")]
    Invalid(String),
    /// An env call failed.
    #[error(transparent)]
    Env(#[from] aifnav_env::EnvError),
}

/// Result alias of the agent's crates.
pub type Result<T, E = AgentError> = std::result::Result<T, E>;

impl AgentError {
    /// An [`AgentError::File`] naming `path` and what is wrong with it.
    pub fn file(path: &std::path::Path, message: impl std::fmt::Display) -> Self {
        AgentError::File {
            path: path.display().to_string(),
            message: message.to_string(),
        }
    }
}
