//! The actor crate's error type.

/// What can go wrong while preparing scenes or sampling trajectories.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    /// An input does not fit (wrong feature shape, unknown superpoint, bad configuration).
    #[error("{0}")]
    Invalid(String),
    /// The reward scorer refused a candidate.
    #[error("reward scorer: {0}")]
    Scorer(String),
}

/// Result with [`ActorError`].
pub type Result<T> = std::result::Result<T, ActorError>;
