//! The server side: what a gRPC server needs to listen safely.

use std::net::SocketAddr;
use std::path::Path;
use std::sync::Arc;

use crate::error::{Result, SecurityError};
use crate::guard::Guard;
use crate::rate::RateLimiter;
use crate::token::Token;

/// A server certificate chain and its private key (PEM).
#[derive(Clone)]
pub struct TlsIdentity {
    cert_pem: Vec<u8>,
    key_pem: Vec<u8>,
}

impl std::fmt::Debug for TlsIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "TlsIdentity(<{} certificate bytes>)",
            self.cert_pem.len()
        )
    }
}

impl TlsIdentity {
    /// From PEM text.
    pub fn from_pem(cert_pem: impl Into<Vec<u8>>, key_pem: impl Into<Vec<u8>>) -> Self {
        TlsIdentity {
            cert_pem: cert_pem.into(),
            key_pem: key_pem.into(),
        }
    }

    /// From PEM files (`--tls-cert`, `--tls-key`).
    pub fn from_files(cert: &Path, key: &Path) -> Result<Self> {
        let cert_pem = std::fs::read(cert).map_err(|e| SecurityError::io(cert, e))?;
        let key_pem = std::fs::read(key).map_err(|e| SecurityError::io(key, e))?;
        Ok(TlsIdentity::from_pem(cert_pem, key_pem))
    }
}

/// How a gRPC server authenticates, encrypts and limits its callers. The default has no
/// token, no TLS and no limits: fit for loopback addresses only, which
/// [`ServerSecurity::check_listen`] enforces.
#[derive(Clone, Debug, Default)]
pub struct ServerSecurity {
    token: Option<Token>,
    tls: Option<TlsIdentity>,
    rate: Option<Arc<RateLimiter>>,
    max_concurrent_per_connection: usize,
}

/// Whether `addr` can be reached from this machine only (127.0.0.0/8, ::1, and ::ffff:127.x).
pub fn is_loopback(addr: &SocketAddr) -> bool {
    addr.ip().to_canonical().is_loopback()
}

impl ServerSecurity {
    /// A setup with `token` (required of every caller when set), `tls`, a global limit of
    /// `max_requests_per_s` requests per second (0: none) and of
    /// `max_concurrent_per_connection` requests in progress per connection (0: none).
    pub fn new(
        token: Option<Token>,
        tls: Option<TlsIdentity>,
        max_requests_per_s: f64,
        max_concurrent_per_connection: usize,
    ) -> Self {
        ServerSecurity {
            token,
            tls,
            rate: (max_requests_per_s > 0.0)
                .then(|| Arc::new(RateLimiter::new(max_requests_per_s))),
            max_concurrent_per_connection,
        }
    }

    /// The token callers must present, if any.
    pub fn token(&self) -> Option<&Token> {
        self.token.as_ref()
    }

    /// Whether the server speaks TLS.
    pub fn tls(&self) -> bool {
        self.tls.is_some()
    }

    /// Refuses a non-loopback `addr` when no token is configured; warns when the token would
    /// cross the network unencrypted.
    pub fn check_listen(&self, addr: SocketAddr) -> Result<()> {
        if is_loopback(&addr) {
            return Ok(());
        }
        if self.token.is_none() {
            return Err(SecurityError::InsecureBind { addr });
        }
        if self.tls.is_none() {
            tracing::warn!(
                %addr,
                "listening on a non-loopback address without TLS: the token and the data \
                 cross the network in clear (--tls-cert/--tls-key)"
            );
        }
        Ok(())
    }

    /// The interceptor for every service but health. All clones share one rate limit.
    pub fn guard(&self) -> Guard {
        Guard::new(self.token.clone(), self.rate.clone())
    }

    /// A tonic server builder with TLS and the per-connection concurrency limit (requests
    /// beyond it are refused at once with RESOURCE_EXHAUSTED rather than queued).
    pub fn server(&self) -> Result<tonic::transport::Server> {
        let mut server = tonic::transport::Server::builder();
        if let Some(tls) = &self.tls {
            let identity = tonic::transport::Identity::from_pem(&tls.cert_pem, &tls.key_pem);
            server = server
                .tls_config(tonic::transport::ServerTlsConfig::new().identity(identity))
                .map_err(|e| SecurityError::Tls(format!("server certificate or key: {e}")))?;
        }
        if self.max_concurrent_per_connection > 0 {
            server = server
                .concurrency_limit_per_connection(self.max_concurrent_per_connection)
                .load_shed(true);
        }
        Ok(server)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_needs_nothing_the_rest_a_token() {
        let open = ServerSecurity::default();
        for a in [
            "127.0.0.1:1",
            "127.3.2.1:1",
            "[::1]:1",
            "[::ffff:127.0.0.1]:1",
        ] {
            open.check_listen(a.parse().unwrap()).unwrap();
        }
        for a in ["0.0.0.0:1", "[::]:1", "10.1.2.3:1", "[::ffff:10.0.0.1]:1"] {
            let e = open.check_listen(a.parse().unwrap()).unwrap_err();
            assert!(matches!(e, SecurityError::InsecureBind { .. }), "{a}: {e}");
            assert!(e.to_string().contains("FOUNDOBJ_TOKEN"), "{e}");
        }
        let token = Token::parse("0123456789abcdef", "test").unwrap();
        let guarded = ServerSecurity::new(Some(token), None, 0.0, 0);
        guarded.check_listen("0.0.0.0:1".parse().unwrap()).unwrap();
    }

    #[test]
    fn bad_tls_identity_is_an_error() {
        let s = ServerSecurity::new(None, Some(TlsIdentity::from_pem("junk", "junk")), 0.0, 0);
        let e = s.server().unwrap_err();
        assert!(matches!(e, SecurityError::Tls(_)), "{e}");
    }
}
