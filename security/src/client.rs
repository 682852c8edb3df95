//! The client side: endpoints for `http://` and `https://` addresses, and the interceptor that
//! sends the token.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use tonic::metadata::{Ascii, MetadataValue};
use tonic::service::interceptor::InterceptedService;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::{Request, Status};

use crate::error::{Result, SecurityError};
use crate::guard::AUTHORIZATION;
use crate::token::Token;

/// Interval and timeout of the HTTP/2 keepalive pings of every client endpoint.
pub const KEEPALIVE: Duration = Duration::from_secs(10);

/// `e` and every error that caused it, outermost first, joined with `: ` (tonic's transport
/// error alone reads "transport error"; the OS error that explains it is at the end).
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

/// How a client verifies a TLS server: the CA certificate(s) that signed its certificate, and
/// the name to check it for (default: the address's host).
#[derive(Clone)]
pub struct ClientTls {
    ca_pem: Vec<u8>,
    domain: Option<String>,
}

impl std::fmt::Debug for ClientTls {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClientTls")
            .field("ca_bytes", &self.ca_pem.len())
            .field("domain", &self.domain)
            .finish()
    }
}

impl ClientTls {
    /// From PEM text.
    pub fn from_pem(ca_pem: impl Into<Vec<u8>>, domain: Option<String>) -> Self {
        ClientTls {
            ca_pem: ca_pem.into(),
            domain,
        }
    }

    /// From a PEM file (`--tls-ca`).
    pub fn from_file(ca: &Path, domain: Option<String>) -> Result<Self> {
        let ca_pem = std::fs::read(ca).map_err(|e| SecurityError::io(ca, e))?;
        Ok(ClientTls::from_pem(ca_pem, domain))
    }
}

/// How a client authenticates to and verifies its servers. The default sends no token and
/// speaks plain `http://`.
#[derive(Clone, Debug, Default)]
pub struct ClientSecurity {
    token: Option<Token>,
    tls: Option<ClientTls>,
}

/// A channel that sends the token with every call.
pub type AuthChannel = InterceptedService<Channel, ClientAuth>;

/// The client interceptor: adds `authorization: Bearer <token>` when a token is configured.
/// (Boxed behind an `Arc`: one pointer, so clients stay small.)
#[derive(Clone, Debug, Default)]
pub struct ClientAuth {
    header: Option<Arc<MetadataValue<Ascii>>>,
}

impl tonic::service::Interceptor for ClientAuth {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(h) = &self.header {
            request
                .metadata_mut()
                .insert(AUTHORIZATION, MetadataValue::clone(h));
        }
        Ok(request)
    }
}

impl ClientSecurity {
    /// A setup that sends `token` and verifies servers with `tls`.
    pub fn new(token: Option<Token>, tls: Option<ClientTls>) -> Self {
        ClientSecurity { token, tls }
    }

    /// The full URI of `address`: `http://` or `https://` kept as given; a bare `host:port`
    /// gets `https://` when TLS is configured and `http://` otherwise. An `https://` address
    /// without a CA, or an `http://` one with a CA, is an error.
    pub fn uri(&self, address: &str) -> Result<String> {
        let bad = |problem: &str| SecurityError::Address {
            address: address.to_string(),
            problem: problem.to_string(),
        };
        match (address.split_once("://"), &self.tls) {
            (None, None) => Ok(format!("http://{address}")),
            (None, Some(_)) => Ok(format!("https://{address}")),
            (Some(("http", _)), None) | (Some(("https", _)), Some(_)) => Ok(address.to_string()),
            (Some(("https", _)), None) => Err(bad(
                "https:// needs --tls-ca (the CA certificate that signed the server's certificate)",
            )),
            (Some(("http", _)), Some(_)) => Err(bad(
                "--tls-ca is given but the address is http://; use https:// (or drop --tls-ca)",
            )),
            (Some((scheme, _)), _) => Err(bad(&format!(
                "unknown scheme {scheme:?}: expected http:// or https://"
            ))),
        }
    }

    /// An endpoint for `address` (see [`ClientSecurity::uri`]) with TLS configured; set its
    /// timeouts and connect, then wrap the channel with [`ClientSecurity::wrap`].
    pub fn endpoint(&self, address: &str) -> Result<Endpoint> {
        let uri = self.uri(address)?;
        let endpoint = Endpoint::from_shared(uri)
            .map_err(|e| SecurityError::Address {
                address: address.to_string(),
                problem: e.to_string(),
            })?
            // A peer that vanished without closing (its host or link went down) is noticed
            // by an unanswered HTTP/2 ping within about 2 × KEEPALIVE, instead of calls
            // hanging until their own deadline.
            .http2_keep_alive_interval(KEEPALIVE)
            .keep_alive_timeout(KEEPALIVE)
            .keep_alive_while_idle(true);
        match &self.tls {
            None => Ok(endpoint),
            Some(tls) => {
                let mut config =
                    ClientTlsConfig::new().ca_certificate(Certificate::from_pem(&tls.ca_pem));
                if let Some(d) = &tls.domain {
                    config = config.domain_name(d.clone());
                }
                endpoint
                    .tls_config(config)
                    .map_err(|e| SecurityError::Tls(format!("client setup for {address}: {e}")))
            }
        }
    }

    /// The interceptor that sends the token.
    pub fn interceptor(&self) -> ClientAuth {
        ClientAuth {
            header: self.token.as_ref().map(|t| {
                Arc::new(
                    format!("Bearer {}", t.as_str())
                        .parse()
                        .expect("a token is visible ASCII, a valid header value"),
                )
            }),
        }
    }

    /// `channel`, sending the token with every call.
    pub fn wrap(&self, channel: Channel) -> AuthChannel {
        InterceptedService::new(channel, self.interceptor())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemes() {
        let plain = ClientSecurity::default();
        assert_eq!(plain.uri("h:1").unwrap(), "http://h:1");
        assert_eq!(plain.uri("http://h:1").unwrap(), "http://h:1");
        assert!(
            plain
                .uri("https://h:1")
                .unwrap_err()
                .to_string()
                .contains("--tls-ca")
        );
        assert!(
            plain
                .uri("ftp://h:1")
                .unwrap_err()
                .to_string()
                .contains("ftp")
        );
        let tls = ClientSecurity::new(None, Some(ClientTls::from_pem("x", None)));
        assert_eq!(tls.uri("h:1").unwrap(), "https://h:1");
        assert_eq!(tls.uri("https://h:1").unwrap(), "https://h:1");
        assert!(
            tls.uri("http://h:1")
                .unwrap_err()
                .to_string()
                .contains("https://")
        );
    }

    #[test]
    fn interceptor_sends_the_token() {
        use tonic::service::Interceptor;
        let token = Token::parse("0123456789abcdef", "test").unwrap();
        let mut with = ClientSecurity::new(Some(token), None).interceptor();
        let r = with.call(Request::new(())).unwrap();
        assert_eq!(
            r.metadata().get(AUTHORIZATION).unwrap(),
            "Bearer 0123456789abcdef"
        );
        let r = ClientSecurity::default()
            .interceptor()
            .call(Request::new(()))
            .unwrap();
        assert!(r.metadata().get(AUTHORIZATION).is_none());
    }

    #[tokio::test]
    async fn a_failed_connect_names_its_os_error() {
        // A port nothing listens on: tonic says "transport error", the chain says why.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let e = ClientSecurity::default()
            .endpoint(&format!("127.0.0.1:{port}"))
            .unwrap()
            .connect()
            .await
            .unwrap_err();
        let text = error_chain(&e);
        assert!(text.starts_with("transport error: "), "{text}");
        assert!(text.to_lowercase().contains("refused"), "{text}");
    }
}
