//! The actor crate's error type.

/// What can go wrong while preparing scenes or sampling trajectories.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    /// An input does not fit (wrong feature shape, unknown superpoint, bad configuration).
    #[error("{0}")]
    Invalid(String),
    /// A peer (learner, reward server) cannot be reached now; worth retrying.
    #[error("unavailable: {0}")]
    Unavailable(String),
    /// The learner no longer has what was asked for.
    #[error("not found: {0}")]
    NotFound(String),
    /// The reward scorer refused a candidate.
    #[error("reward scorer: {0}")]
    Scorer(String),
}

/// Result with [`ActorError`].
pub type Result<T> = std::result::Result<T, ActorError>;
