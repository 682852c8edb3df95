//! foundobj's reward server: scores object candidates for the RL agent and for researchers.
//!
//! * [`scoring`]: the scoring core (eligibility, geometric and semantic paths, cost banks),
//!   synchronous and thread-safe, reused in-process by the agent.
//! * [`error`]: the error type and its gRPC status codes.

pub mod error;
pub mod scoring;

pub use error::{Error, Result};
