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
    /// The reward scorer gave no verdict on a candidate ([`ScoreError::is_permanent`] tells
    /// whether rolling out again can help).
    #[error("reward scorer: {0}")]
    Scorer(#[from] crate::reward::ScoreError),
}

/// Result with [`ActorError`].
pub type Result<T> = std::result::Result<T, ActorError>;
