//! The actor process: joins a learner, takes its rollout tasks, rolls each out with the task's
//! policy against the reward servers ([`foundobj_reward_client::RemoteScorer`]), and submits
//! the trajectories ([`worker`]; the learner link in [`worker::link`]). The binary is
//! `src/main.rs`.

pub mod error;
pub mod worker;

pub use error::{ActorError, Result};
