//! The errors of this crate.

use std::net::SocketAddr;
use std::path::PathBuf;

/// What can go wrong setting up security.
#[derive(Debug, thiserror::Error)]
pub enum SecurityError {
    /// A file (token, certificate, key, CA) could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The token is unusable.
    #[error("the shared token from {origin}: {problem}")]
    Token {
        /// `--token-file PATH` or `FOUNDOBJ_TOKEN`.
        origin: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A server was asked to listen on a non-loopback address without a token.
    #[error(
        "refusing to listen on {addr} without authentication: a non-loopback address needs a \
         shared token (--token-file PATH or the FOUNDOBJ_TOKEN environment variable); \
         bind 127.0.0.1 to serve this machine only"
    )]
    InsecureBind {
        /// The address.
        addr: SocketAddr,
    },
    /// TLS could not be set up.
    #[error("TLS: {0}")]
    Tls(String),
    /// An address is malformed or does not fit the TLS setting.
    #[error("address {address:?}: {problem}")]
    Address {
        /// The address as given.
        address: String,
        /// What is wrong with it.
        problem: String,
    },
}

impl SecurityError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        SecurityError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// This crate's result.
pub type Result<T, E = SecurityError> = std::result::Result<T, E>;
