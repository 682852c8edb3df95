//! The error type of the shared-memory transport.

use std::time::Duration;

/// Result with a [`ShmError`].
pub type Result<T> = std::result::Result<T, ShmError>;

/// What can go wrong on the shared-memory transport; every variant names the problem.
#[derive(thiserror::Error, Debug, Clone)]
pub enum ShmError {
    /// No server is running under the name, or the server went away during the call.
    #[error("{0}")]
    Unavailable(String),
    /// The server did not answer within this time.
    #[error("no answer within {0:?}")]
    Timeout(Duration),
    /// A request or reply cannot be placed in shared memory (too large).
    #[error("{0}")]
    TooLarge(String),
    /// iceoryx2 failed (creating a node, port or service, sending, waiting, …).
    #[error("internal error: {0}")]
    Internal(String),
    /// The name or service cannot name an iceoryx2 service.
    #[error("{0}")]
    InvalidName(String),
}
