//! The reward server process: the scoring core ([`foundobj_scoring`]) behind gRPC and shared
//! memory, for the RL agent's actors and for researchers. Its callers use
//! [`foundobj_reward_client`]; the binary is `src/main.rs`.
//!
//! * [`handler`]: one request handler behind both transports (limits, metrics, tracing, the
//!   scene cache), with [`batching`] across callers in front of the core.
//! * [`grpc`] and [`shm`]: the transports (shared memory through `foundobj_shm`).
//! * [`server`]: a whole server (listeners, shutdown); [`metrics`]: operations.

pub mod batching;
pub mod grpc;
pub mod handler;
pub mod metrics;
pub mod server;
pub mod shm;

pub use foundobj_reward_client::{Error, Result};
