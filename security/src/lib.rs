//! Security of foundobj's gRPC services (the reward server and the learner) and of their
//! clients, in one place:
//!
//! * [`token`]: the shared secret, read from `--token-file PATH` or `FOUNDOBJ_TOKEN`, compared
//!   in constant time.
//! * [`guard`]: the server-side tonic interceptor (`authorization: Bearer <token>`, then the
//!   request rate limit of [`rate`]).
//! * [`server`]: [`server::ServerSecurity`]: the bind check (a non-loopback address needs a
//!   token), TLS (rustls) and the per-connection concurrency limit of a tonic server.
//! * [`client`]: [`client::ClientSecurity`]: endpoints (`http://`, `https://` with a CA) and
//!   the interceptor that sends the token.
//! * [`serve`]: the one gRPC server scaffold (a service behind the guard, health, reflection,
//!   TCP_NODELAY).
//! * [`args`]: the command-line flags both sides share.
//! * `testing` (feature `test-support`): a CA and a server certificate made at run time.
//!
//! Health checks (`grpc.health.v1`) are served without the guard so that Kubernetes probes
//! need no token; everything else (the services and reflection) goes through it. The
//! shared-memory transports are not covered: they are reachable only from the same machine,
//! through `/dev/shm` and its file permissions.

pub mod args;
pub mod client;
pub mod error;
pub mod guard;
pub mod rate;
pub mod reflection;
pub mod serve;
pub mod server;
#[cfg(feature = "test-support")]
pub mod testing;
pub mod token;

pub use args::{ClientSecurityArgs, ServerSecurityArgs};
pub use client::{AuthChannel, ClientAuth, ClientSecurity, error_chain};
pub use error::{Result, SecurityError};
pub use guard::Guard;
pub use serve::{ServeError, serve};
pub use server::{ServerSecurity, TlsIdentity};
pub use token::{TOKEN_ENV, Token};
