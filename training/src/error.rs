//! The training crate's error type.

use std::path::{Path, PathBuf};

/// What can go wrong while training, checkpointing or replaying the agent.
#[derive(Debug, thiserror::Error)]
pub enum TrainingError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file's contents are not what they should be.
    #[error("{0}")]
    Format(String),
    /// An argument or configuration does not fit.
    #[error("{0}")]
    Invalid(String),
    /// Scene data could not be loaded.
    #[error(transparent)]
    Core(#[from] foundobj_core::Error),
    /// A rollout failed.
    #[error(transparent)]
    Agent(#[from] foundobj_agent::AgentError),
    /// libtorch refused something (saving or loading weights).
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

impl TrainingError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        TrainingError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Result with [`TrainingError`].
pub type Result<T> = std::result::Result<T, TrainingError>;
