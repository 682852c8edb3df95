//! The learner process's error type.

use foundobj_training::TrainingError;

use crate::server::tasks::RunFailure;

/// What can stop the learner process.
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    /// Training itself failed (files, configuration, the update, a checkpoint).
    #[error(transparent)]
    Training(#[from] TrainingError),
    /// A `--listen` address that cannot be served (malformed, or unsafe without a token).
    #[error("{0}")]
    Address(String),
    /// A gRPC address could not be listened on.
    #[error("transport: cannot listen on {addr}: {source}")]
    Listen {
        /// The address.
        addr: std::net::SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The shared-memory service could not be started.
    #[error("transport: {0}")]
    Shm(#[from] foundobj_shm::ShmError),
    /// The async runtime of the transports could not be started.
    #[error("transport: {0}")]
    Runtime(std::io::Error),
    /// The `/metrics` endpoint could not be made or bound.
    #[error("metrics endpoint: {0}")]
    Metrics(String),
    /// The transports stopped handing in task results while the run went on.
    #[error("transport: the task channel closed")]
    TasksClosed,
    /// A task failed the same way on [`FAILURES_TO_FAIL_THE_RUN`] tries and retrying cannot
    /// fix it: the run stops with the failing component's message.
    ///
    /// [`FAILURES_TO_FAIL_THE_RUN`]: crate::server::tasks::FAILURES_TO_FAIL_THE_RUN
    #[error("the run cannot progress: {0}")]
    TaskFailed(RunFailure),
}

/// Result with [`LearnerError`].
pub type Result<T> = std::result::Result<T, LearnerError>;

impl From<foundobj_core::Error> for LearnerError {
    /// Scene data or a file the learner writes: the same class as in training.
    fn from(e: foundobj_core::Error) -> Self {
        LearnerError::Training(e.into())
    }
}
