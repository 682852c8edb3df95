//! The one gRPC server scaffold of foundobj's services (the reward server, the learner): the
//! service behind [`ServerSecurity`]'s guard and TLS, `grpc.health.v1` (unguarded, for
//! probes), server reflection v1 and v1alpha (guarded), and TCP_NODELAY on every connection.

use std::convert::Infallible;

use tonic::body::Body;
use tonic::codegen::{Service, http};
use tonic::server::NamedService;
use tonic::service::interceptor::InterceptedService;

use crate::ServerSecurity;

/// Why a gRPC server could not start, or stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The security setup cannot work (TLS).
    #[error(transparent)]
    Security(#[from] crate::SecurityError),
    /// The reflection services could not be built from the descriptor sets.
    #[error("reflection: {0}")]
    Reflection(#[from] tonic_reflection::server::Error),
    /// The server failed while serving.
    #[error("gRPC server: {0}")]
    Transport(#[from] tonic::transport::Error),
}

/// Serves `service` (described by `descriptor_set`, the encoded `FileDescriptorSet` of its
/// package), health and reflection on `listener` until `shutdown` resolves, then finishes the
/// requests in flight. `max_concurrent_streams` bounds the HTTP/2 streams of a connection.
pub async fn serve<S>(
    security: &ServerSecurity,
    service: S,
    descriptor_set: &'static [u8],
    listener: tokio::net::TcpListener,
    max_concurrent_streams: Option<u32>,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<(), ServeError>
where
    S: Service<http::Request<Body>, Response = http::Response<Body>, Error = Infallible>
        + NamedService
        + Clone
        + Send
        + Sync
        + 'static,
    S::Future: Send + 'static,
{
    let (health, health_service) = tonic_health::server::health_reporter();
    health
        .set_service_status(S::NAME, tonic_health::ServingStatus::Serving)
        .await;
    let (reflection, reflection_v1alpha) = crate::reflection::services(
        &[descriptor_set, tonic_health::pb::FILE_DESCRIPTOR_SET],
        &[S::NAME, "grpc.health.v1.Health"],
    )?;
    let guard = security.guard();
    security
        .server()?
        .max_concurrent_streams(max_concurrent_streams)
        .add_service(health_service)
        .add_service(InterceptedService::new(reflection, guard.clone()))
        .add_service(InterceptedService::new(reflection_v1alpha, guard.clone()))
        .add_service(InterceptedService::new(service, guard))
        .serve_with_incoming_shutdown(
            // Small replies must not wait for Nagle's algorithm (40 ms with delayed ACKs).
            tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true)),
            shutdown,
        )
        .await?;
    Ok(())
}
