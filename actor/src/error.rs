//! The actor process's error type.

use foundobj_agent::AgentError;
use foundobj_scoring::ScoreError;

/// What can go wrong while an actor works through its tasks.
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    /// A task this actor cannot use: its scene does not load or prepare, its features or
    /// policy do not fit, a record is malformed. Reported to the learner with the task.
    #[error("{0}")]
    Task(String),
    /// The actor cannot start work: the learner's configuration does not parse, no reward
    /// server is known, the dataset does not open, an address is malformed.
    #[error("{0}")]
    Setup(String),
    /// The learner answered something that makes no sense (a malformed or mismatched reply,
    /// an unexpected status).
    #[error("{0}")]
    Protocol(String),
    /// A peer (learner, reward server) cannot be reached now; worth retrying.
    #[error("unavailable: {0}")]
    Unavailable(String),
    /// The learner no longer has what was asked for.
    #[error("not found: {0}")]
    NotFound(String),
    /// The reward scorer gave no verdict on a candidate ([`ScoreError::is_permanent`] tells
    /// whether rolling out again can help).
    #[error("reward scorer: {0}")]
    Scorer(#[from] ScoreError),
}

impl From<AgentError> for ActorError {
    /// A rollout's failure: the scorer's keeps its class, every other one makes the task
    /// unusable.
    fn from(e: AgentError) -> Self {
        match e {
            AgentError::Scorer(s) => ActorError::Scorer(s),
            AgentError::Scene(m) | AgentError::Rollout(m) | AgentError::Record(m) => {
                ActorError::Task(m)
            }
        }
    }
}

/// Result with [`ActorError`].
pub type Result<T> = std::result::Result<T, ActorError>;
