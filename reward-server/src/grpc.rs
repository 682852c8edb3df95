//! The gRPC transport: `foundobj.v1.RewardService` on tonic, plus `grpc.health.v1` and server
//! reflection (so that grpcurl works without the .proto files).

use std::net::SocketAddr;
use std::sync::Arc;

use foundobj_proto::v1 as pb;
use foundobj_security::ServerSecurity;
use pb::reward_reply::Result as Reply;
use pb::reward_request::Call;
use pb::reward_service_server::{RewardService, RewardServiceServer};
use prost::Message;
use tonic::{Request, Response, Status};

use crate::handler::RewardHandler;
use foundobj_reward_client::error::{Error, Result};

/// The tonic service: unpacks each call into the shared envelope and hands it to the handler.
#[derive(Debug, Clone)]
pub struct GrpcService {
    handler: Arc<RewardHandler>,
}

impl GrpcService {
    /// A service over `handler`.
    pub fn new(handler: Arc<RewardHandler>) -> Self {
        GrpcService { handler }
    }

    async fn call(&self, call: Call) -> Result<Reply, Status> {
        let request = pb::RewardRequest { call: Some(call) };
        let len = request.encoded_len();
        match self.handler.call(request, "grpc", len).await {
            Reply::Error(s) => Err(Status::new(tonic::Code::from(s.code), s.message)),
            reply => Ok(reply),
        }
    }
}

fn mismatch() -> Status {
    Status::internal("handler answered a different call")
}

#[tonic::async_trait]
impl RewardService for GrpcService {
    async fn load_scene(
        &self,
        request: Request<pb::LoadSceneRequest>,
    ) -> Result<Response<pb::LoadSceneResponse>, Status> {
        match self.call(Call::LoadScene(request.into_inner())).await? {
            Reply::LoadScene(r) => Ok(Response::new(r)),
            _ => Err(mismatch()),
        }
    }

    async fn score(
        &self,
        request: Request<pb::ScoreRequest>,
    ) -> Result<Response<pb::ScoreResponse>, Status> {
        match self.call(Call::Score(request.into_inner())).await? {
            Reply::Score(r) => Ok(Response::new(r)),
            _ => Err(mismatch()),
        }
    }

    async fn get_bank(
        &self,
        request: Request<pb::GetBankRequest>,
    ) -> Result<Response<pb::GetBankResponse>, Status> {
        match self.call(Call::GetBank(request.into_inner())).await? {
            Reply::GetBank(r) => Ok(Response::new(r)),
            _ => Err(mismatch()),
        }
    }

    async fn reset_bank(
        &self,
        request: Request<pb::ResetBankRequest>,
    ) -> Result<Response<pb::ResetBankResponse>, Status> {
        match self.call(Call::ResetBank(request.into_inner())).await? {
            Reply::ResetBank(r) => Ok(Response::new(r)),
            _ => Err(mismatch()),
        }
    }

    async fn list_scenes(
        &self,
        request: Request<pb::ListScenesRequest>,
    ) -> Result<Response<pb::ListScenesResponse>, Status> {
        match self.call(Call::ListScenes(request.into_inner())).await? {
            Reply::ListScenes(r) => Ok(Response::new(r)),
            _ => Err(mismatch()),
        }
    }
}

/// Binds `addr` (port 0 picks one); returns the listener and the address it got.
pub async fn bind(addr: SocketAddr) -> Result<(tokio::net::TcpListener, SocketAddr)> {
    let listener = tokio::net::TcpListener::bind(addr)
        .await
        .map_err(|e| Error::FailedPrecondition(format!("cannot listen on {addr}: {e}")))?;
    let local = listener
        .local_addr()
        .map_err(|e| Error::Internal(format!("listener address: {e}")))?;
    Ok((listener, local))
}

/// Serves RewardService, health and reflection on `listener` until `shutdown` resolves, then
/// finishes the requests in flight. Messages up to twice the handler's `max_message_bytes`
/// (plus 1 MiB) are decoded, so that an oversized request reaches the handler and gets its
/// INVALID_ARGUMENT naming the limit; beyond that tonic refuses it with OUT_OF_RANGE.
/// RewardService and reflection go through `security`'s guard (token, rate limit); health
/// does not, so that probes need no token.
pub async fn serve(
    handler: Arc<RewardHandler>,
    listener: tokio::net::TcpListener,
    max_concurrent_streams: u32,
    security: ServerSecurity,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> Result<()> {
    let limit = handler
        .limits()
        .max_message_bytes
        .saturating_mul(2)
        .saturating_add(1 << 20);
    let service = RewardServiceServer::new(GrpcService::new(handler))
        .max_decoding_message_size(limit)
        .max_encoding_message_size(limit);
    foundobj_security::serve(
        &security,
        service,
        pb::FILE_DESCRIPTOR_SET,
        listener,
        Some(max_concurrent_streams),
        shutdown,
    )
    .await
    .map_err(|e| match e {
        foundobj_security::ServeError::Security(e) => e.into(),
        other => Error::Internal(other.to_string()),
    })
}
