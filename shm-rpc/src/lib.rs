//! Request-response of raw bytes over iceoryx2 shared memory, bridged to tokio.
//!
//! A server named `NAME` (addressed as `shm://NAME`) offering service `SERVICE` creates
//! three kinds of iceoryx2 services:
//! * `NAME/SERVICE/call`: request-response of `[u8]`, every request carrying the client's
//!   token in a [`RequestHeader`];
//! * `NAME/SERVICE/requests`: an event a client fires after sending, which wakes the server;
//! * `NAME/SERVICE/responses/<token>`: one event per client (the token as 16 hex digits),
//!   which the server fires after answering, so that every client waits on its own event
//!   and nobody busy-polls.
//!
//! [`ShmServer`] runs a dedicated thread that waits on the request event, takes every
//! pending request and spawns its [`ShmHandler`] on a tokio runtime; the task answers
//! through the request (the ports are thread-safe) and fires the client's event, so a slow
//! answer never holds up the others. [`ShmClient`] is blocking: one call at a time.
//!
//! What the bytes mean is the caller's business (the reward server sends prost messages).

mod client;
mod config;
mod error;
mod listen;
mod ports;
mod server;

use std::future::Future;
use std::pin::Pin;

pub use client::ShmClient;
pub use config::ShmConfig;
pub use error::{Result, ShmError};
pub use listen::{Listen, ListenError};
pub use ports::RequestHeader;
pub use server::ShmServer;

/// The reply a [`ShmHandler`] gives: a future of the answer's bytes.
pub type BoxReply = Pin<Box<dyn Future<Output = Vec<u8>> + Send>>;

/// Answers the requests of a [`ShmServer`]. Every request runs as its own tokio task, so
/// `handle` may be called again before an earlier reply is ready.
pub trait ShmHandler: Send + Sync + 'static {
    /// Answers one request (its bytes as the client sent them).
    fn handle(&self, request: Vec<u8>) -> BoxReply;
}

/// Parses `shm://NAME` into `NAME`; `None` if `address` is not a shared-memory address (or
/// names nothing).
pub fn parse_address(address: &str) -> Option<&str> {
    address.strip_prefix("shm://").filter(|n| !n.is_empty())
}

#[cfg(test)]
mod tests {
    use super::parse_address;

    #[test]
    fn parses_shm_addresses_only() {
        assert_eq!(parse_address("shm://foundobj"), Some("foundobj"));
        assert_eq!(parse_address("shm://"), None);
        assert_eq!(parse_address("http://127.0.0.1:1"), None);
        assert_eq!(parse_address("foundobj"), None);
    }
}
