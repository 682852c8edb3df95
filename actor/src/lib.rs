//! foundobj-actor: the rollout side of the agent (REFERENCE §2.2–§2.5).
//!
//! The walk: a [`Scene`](foundobj_core::Scene) and an [`Augmentation`] drawn from a seed give a
//! [`PreparedScene`] (2 cm voxels, superpoint sizes, heights, centroids, the label-free
//! "possible" filter, possible contact neighbours, and the backbone's input tensors); the
//! backbone's superpoint features plus the seed and merge policies then drive
//! [`rollout`](rollout::rollout), which samples trajectories, asks a [`RewardScorer`] about every
//! candidate region and returns compact [`Trajectory`] records. Nothing here reads ground truth.

pub mod augment;
pub mod error;
pub mod prepared;
pub mod remote;
pub mod reward;
pub mod rollout;
pub mod trajectory;
pub mod wire;
pub mod worker;

pub use augment::Augmentation;
pub use error::{ActorError, Result};
pub use prepared::{PrepareConfig, PreparedScene};
pub use reward::{Candidate, RewardScorer, RewardVerdict, ScoreError};
pub use rollout::{RolloutConfig, RolloutScene, rollout};
pub use trajectory::{MergeStep, RolloutBatch, SeedStep, Trajectory};
