//! The learner process: owns the backbone, the policies, PPO, the pseudo-label store and the
//! checkpoints of a distributed run ([`foundobj_training`]), and hands the rollout tasks of
//! each iteration to actor processes over gRPC and shared memory ([`server`]). The binary is
//! `src/main.rs`.

pub mod error;
pub mod server;

pub use error::{LearnerError, Result};
