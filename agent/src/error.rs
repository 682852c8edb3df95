//! The agent crate's error type.

/// What can go wrong while preparing scenes, sampling trajectories or decoding their records.
#[derive(Debug, thiserror::Error)]
pub enum AgentError {
    /// A scene cannot be prepared: no points or superpoints, a bad voxel edge.
    #[error("{0}")]
    Scene(String),
    /// A rollout's inputs do not fit: wrong feature shape, an anchor out of range, a bad
    /// configuration.
    #[error("{0}")]
    Rollout(String),
    /// A rollout task or trajectory record does not decode or breaks its limits.
    #[error("{0}")]
    Record(String),
    /// The reward scorer gave no verdict on a candidate ([`ScoreError::is_permanent`] tells
    /// whether rolling out again can help).
    ///
    /// [`ScoreError::is_permanent`]: foundobj_scoring::ScoreError::is_permanent
    #[error("reward scorer: {0}")]
    Scorer(#[from] foundobj_scoring::ScoreError),
}

/// Result with [`AgentError`].
pub type Result<T> = std::result::Result<T, AgentError>;
