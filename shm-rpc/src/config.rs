//! The limits of a shared-memory server.

use serde::{Deserialize, Serialize};

/// Limits of a [`ShmServer`](crate::ShmServer).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ShmConfig {
    /// Most clients connected at once (64).
    pub max_clients: usize,
    /// Initial payload slice, bytes (64 KiB; grows by powers of two).
    pub initial_slice_len: usize,
    /// How often the server thread looks at its stop flag while idle, ms (50).
    pub poll_ms: u64,
}

impl Default for ShmConfig {
    fn default() -> Self {
        ShmConfig {
            max_clients: 64,
            initial_slice_len: 64 << 10,
            poll_ms: 50,
        }
    }
}
