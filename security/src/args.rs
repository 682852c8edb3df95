//! The command-line flags of the security setup, shared by every binary
//! (`#[command(flatten)]` them).

use std::path::PathBuf;

use crate::client::{ClientSecurity, ClientTls};
use crate::error::Result;
use crate::server::{ServerSecurity, TlsIdentity};
use crate::token::Token;

/// Flags of a gRPC server.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ServerSecurityArgs {
    /// File holding the shared token callers must send as `authorization: Bearer <token>`
    /// (default: the FOUNDOBJ_TOKEN environment variable; none: no authentication, allowed on
    /// loopback addresses only). Health checks never need it.
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Serve TLS with this certificate chain (PEM); needs --tls-key.
    #[arg(long, requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// The private key of --tls-cert (PEM).
    #[arg(long, requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Most gRPC requests per second over all connections (health checks excepted); beyond
    /// it requests are refused with RESOURCE_EXHAUSTED. 0: no limit.
    #[arg(long, default_value_t = 0.0)]
    pub max_requests_per_s: f64,
    /// Most gRPC requests in progress per connection; beyond it requests are refused with
    /// RESOURCE_EXHAUSTED. 0: no limit.
    #[arg(long, default_value_t = 0)]
    pub max_concurrent_per_connection: usize,
}

impl ServerSecurityArgs {
    /// Reads the token and the certificate files.
    pub fn load(&self) -> Result<ServerSecurity> {
        let token = Token::resolve(self.token_file.as_deref())?;
        let tls = match (&self.tls_cert, &self.tls_key) {
            (Some(cert), Some(key)) => Some(TlsIdentity::from_files(cert, key)?),
            _ => None,
        };
        Ok(ServerSecurity::new(
            token,
            tls,
            self.max_requests_per_s,
            self.max_concurrent_per_connection,
        ))
    }
}

/// Flags of a gRPC client.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ClientSecurityArgs {
    /// File holding the shared token to send to the servers (default: the FOUNDOBJ_TOKEN
    /// environment variable; none: send no token).
    #[arg(long)]
    pub token_file: Option<PathBuf>,
    /// Verify TLS servers with this CA certificate (PEM); addresses without a scheme then
    /// mean https://.
    #[arg(long)]
    pub tls_ca: Option<PathBuf>,
    /// The name the servers' certificates must carry (default: the host of the address).
    #[arg(long, requires = "tls_ca")]
    pub tls_domain: Option<String>,
}

impl ClientSecurityArgs {
    /// Reads the token and the CA file.
    pub fn load(&self) -> Result<ClientSecurity> {
        let token = Token::resolve(self.token_file.as_deref())?;
        let tls = match &self.tls_ca {
            Some(ca) => Some(ClientTls::from_file(ca, self.tls_domain.clone())?),
            None => None,
        };
        Ok(ClientSecurity::new(token, tls))
    }
}
