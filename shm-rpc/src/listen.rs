//! Where a server of foundobj listens: gRPC on a TCP address or shared memory by name — the
//! one `--listen` type of the reward server and the learner.

use std::net::SocketAddr;

use crate::parse_address;

/// One listening address.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Listen {
    /// gRPC on a TCP address (`127.0.0.1:PORT`, port 0 picks one).
    Grpc(SocketAddr),
    /// Shared memory, `shm://NAME`.
    Shm(String),
}

/// A `--listen` value that is neither form.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "listen address {address:?}: expected IP:PORT (e.g. 127.0.0.1:50051) or shm://NAME ({problem})"
)]
pub struct ListenError {
    /// The value as given.
    pub address: String,
    /// Why it does not parse.
    pub problem: String,
}

impl std::str::FromStr for Listen {
    type Err = ListenError;

    fn from_str(s: &str) -> Result<Self, ListenError> {
        if let Some(name) = parse_address(s) {
            return Ok(Listen::Shm(name.to_string()));
        }
        let bare = s.strip_prefix("http://").unwrap_or(s);
        bare.parse().map(Listen::Grpc).map_err(|e| ListenError {
            address: s.to_string(),
            problem: format!("{e}"),
        })
    }
}

impl std::fmt::Display for Listen {
    /// The address as `--listen` takes it (`IP:PORT` or `shm://NAME`).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Listen::Grpc(addr) => write!(f, "{addr}"),
            Listen::Shm(name) => write!(f, "shm://{name}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_forms_and_a_named_error() {
        assert_eq!(
            "127.0.0.1:0".parse::<Listen>().unwrap(),
            Listen::Grpc("127.0.0.1:0".parse().unwrap())
        );
        assert_eq!(
            "http://[::1]:5".parse::<Listen>().unwrap().to_string(),
            "[::1]:5"
        );
        assert_eq!(
            "shm://x".parse::<Listen>().unwrap(),
            Listen::Shm("x".into())
        );
        let e = "localhost".parse::<Listen>().unwrap_err().to_string();
        assert!(
            e.contains("\"localhost\"") && e.contains("shm://NAME"),
            "{e}"
        );
        assert!("shm://".parse::<Listen>().is_err());
    }
}
