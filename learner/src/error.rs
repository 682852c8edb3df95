//! The learner crate's error type.

use std::path::{Path, PathBuf};

/// What can go wrong in the learner.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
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
    Actor(#[from] foundobj_actor::ActorError),
    /// A transport could not be set up or failed (listening, serving).
    #[error("transport: {0}")]
    Transport(String),
    /// A task failed the same way on [`FAILURES_TO_FAIL_THE_RUN`] tries and retrying cannot
    /// fix it: the run stops with the failing component's message.
    ///
    /// [`FAILURES_TO_FAIL_THE_RUN`]: crate::server::tasks::FAILURES_TO_FAIL_THE_RUN
    #[error("the run cannot progress: {0}")]
    TaskFailed(crate::server::tasks::RunFailure),
    /// libtorch refused something (saving or loading weights).
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}

impl LearnerError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        LearnerError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Result with [`LearnerError`].
pub type Result<T> = std::result::Result<T, LearnerError>;
