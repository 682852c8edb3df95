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
    /// The configuration does not fit (a value out of range, a device that is not there, a
    /// dataset with nothing to train on).
    #[error("{0}")]
    Config(String),
    /// A file's contents are not what they should be (a checkpoint, the pseudo-label store,
    /// metrics.csv), or do not fit the run.
    #[error("{0}")]
    Corrupt(String),
    /// The run has no checkpoint where one is needed (to resume, to segment).
    #[error("{0}")]
    MissingCheckpoint(String),
    /// Something could not be encoded for writing (JSON, weights).
    #[error("{0}")]
    Encode(String),
    /// A training curve could not be drawn.
    #[error("{0}")]
    Plot(String),
    /// Rollout results that do not belong to the iteration being optimised.
    #[error("{0}")]
    Protocol(String),
    /// The in-process scoring core could not be built or restored.
    #[error("{0}")]
    Scorer(String),
    /// The run folder's pseudo-label store (or its config outline) could not be read or
    /// written.
    #[error(transparent)]
    Store(#[from] foundobj_store::StoreError),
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
