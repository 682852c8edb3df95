//! foundobj-training: the learner's side of the method as a library — advantages, the PPO
//! step (with gradients into the backbone), the pseudo-label store, the iteration that plans
//! rollout tasks and learns from their trajectories, the run folder (config.toml,
//! checkpoints, metrics.csv, plots), and the agent's replay on held-out scenes.
//!
//! The learner process serves [`Learner`] to actor processes; `foundobj train
//! --single-process` drives the same iterations with a [`Trainer`], the rollouts in its own
//! threads.

pub mod auxiliary;
pub mod checkpoint;
pub mod config;
pub mod diagnostics;
pub mod error;
pub mod gae;
pub mod inference;
pub mod learner;
pub mod memory;
pub mod metrics;
pub mod plots;
pub mod ppo;
pub mod run_config;
pub mod scorer;
pub mod trainer;
pub mod update;

// The run folder and the pseudo-label store live in `foundobj-store` (no libtorch, for
// `foundobj export`); they are part of this crate's interface too.
pub use config::TrainConfig;
pub use error::{Result, TrainingError};
pub use foundobj_store::RunDir;
pub use foundobj_store::{dedup, predictions, pseudo, run_dir};
pub use learner::Learner;
pub use run_config::RunConfig;
pub use trainer::Trainer;
