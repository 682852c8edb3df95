//! foundobj-learner: advantages, the PPO step (with gradients into the backbone), the
//! pseudo-label store, and the single-process training loop with its run folder (config,
//! checkpoints, metrics.csv, plots).

pub mod dedup;
pub mod error;
pub mod gae;
pub mod memory;
pub mod ppo;
pub mod pseudo;
pub mod server;
pub mod update;

pub use error::{LearnerError, Result};
pub mod auxiliary;
pub mod checkpoint;
pub mod inference;
pub mod iteration;
pub mod metrics;
pub mod plots;
pub mod predictions;
pub mod train;
