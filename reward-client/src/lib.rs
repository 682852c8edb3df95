//! foundobj-reward-client: the reward service as its callers see it.
//!
//! * [`client`]: one client for either transport (`shm://NAME` or `host:port`);
//!   [`pool`]: several reward servers, each scene routed to one; [`scorer`]: the rollout's
//!   [`RewardScorer`](foundobj_scoring::RewardScorer) over a pool.
//! * [`convert`]: the `foundobj.v1` messages to and from the scoring core's types (the
//!   server uses them too); [`shm`]: the shared-memory client.
//! * [`error`]: the service's error type and its gRPC status codes, on both transports.

pub mod client;
pub mod convert;
pub mod error;
pub mod pool;
pub mod scorer;
pub mod shm;

pub use client::RewardClient;
pub use error::{Error, Result};
pub use pool::RewardPool;
pub use scorer::RemoteScorer;
