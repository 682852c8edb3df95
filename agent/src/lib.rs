//! foundobj-agent: what the actors and the learner share about the agent (REFERENCE
//! §2.2–§2.5): scenes prepared for it, its rollouts, their trajectories and wire records.
//!
//! The walk: a [`Scene`](foundobj_core::Scene) and an [`Augmentation`] drawn from a seed give a
//! [`PreparedScene`] (2 cm voxels, superpoint sizes, heights, centroids, the label-free
//! "possible" filter, possible contact neighbours, and the backbone's input tensors); the
//! backbone's superpoint features plus the seed and merge policies then drive
//! [`rollout`](rollout::rollout), which samples trajectories, asks a
//! [`RewardScorer`](foundobj_scoring::RewardScorer) about every candidate region and returns
//! compact [`Trajectory`] records; [`wire`] carries tasks and records between processes.
//! Nothing here reads ground truth, and nothing here runs a transport.

pub mod augment;
pub mod error;
pub mod prepared;
pub mod rollout;
pub mod wire;

pub use augment::Augmentation;
pub use error::{AgentError, Result};
pub use prepared::{PrepareConfig, PreparedScene};
pub use rollout::{RolloutConfig, RolloutScene, rollout};
// The trajectories are plain data, in `foundobj-trajectory` (no libtorch).
pub use foundobj_trajectory::trajectory;
pub use foundobj_trajectory::{MergeStep, RolloutBatch, SeedStep, Trajectory};
