//! foundobj-training: the learner's side of the method as a library — advantages, the PPO
//! step (with gradients into the backbone), the pseudo-label store, the iteration that plans
//! rollout tasks and learns from their trajectories, the run folder (config.toml,
//! checkpoints, metrics.csv, plots), and the agent's replay on held-out scenes.
//!
//! The learner process serves [`iteration::Learner`] to actor processes; `foundobj train
//! --single-process` drives the same [`train::Trainer`] with the rollouts in its own threads.

pub mod auxiliary;
pub mod checkpoint;
pub mod dedup;
pub mod error;
pub mod gae;
pub mod inference;
pub mod iteration;
pub mod memory;
pub mod metrics;
pub mod plots;
pub mod ppo;
pub mod predictions;
pub mod pseudo;
pub mod run_config;
pub mod scorer;
pub mod train;
pub mod update;

pub use error::{Result, TrainingError};
