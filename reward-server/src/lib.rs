//! foundobj's reward server: scores object candidates for the RL agent and for researchers.
//!
//! * [`scoring`]: the scoring core (eligibility, geometric and semantic paths, cost banks),
//!   synchronous and thread-safe, reused in-process by the agent.
//! * [`handler`]: one request handler behind both transports (limits, metrics, tracing), with
//!   [`batching`] across callers in front of the core.
//! * [`grpc`] and [`shm`]: the transports (shared memory through `foundobj_shm`); [`client`]:
//!   one client for either address; [`pool`]: several servers, each scene routed to one.
//! * [`server`]: a whole server (listeners, shutdown); [`metrics`], [`snapshot`]: operations.
//! * [`error`]: the error type and its gRPC status codes; [`convert`]: message conversions.

pub mod batching;
pub mod client;
pub mod convert;
pub mod error;
pub mod grpc;
pub mod handler;
pub mod metrics;
pub mod pool;
pub mod scoring;
pub mod server;
pub mod shm;
pub mod snapshot;

pub use error::{Error, Result};
