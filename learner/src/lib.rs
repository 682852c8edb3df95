//! foundobj-learner: advantages, the PPO step (with gradients into the backbone), the
//! pseudo-label store, and the single-process training loop with its run folder (config,
//! checkpoints, metrics.csv, plots).

pub mod gae;
pub mod memory;
pub mod ppo;
pub mod update;
