//! The reward service over shared memory: the same prost-encoded RewardService calls as
//! gRPC, carried by [`foundobj_shm`] (iceoryx2 request-response bridged to tokio) as
//! service [`SERVICE`] of `shm://NAME`.
//!
//! The request-response service is `NAME/reward/call` (a [`pb::RewardRequest`] in, a
//! [`pb::RewardReply`] out), with the events `NAME/reward/requests` (wakes the server) and
//! `NAME/reward/responses/<token>` (wakes one client); [`foundobj_shm`] describes them.

use std::sync::Arc;

use foundobj_proto::v1 as pb;
use foundobj_shm::{BoxReply, ShmHandler};
use pb::reward_reply::Result as Reply;
use prost::Message;

pub use foundobj_shm::{ShmConfig, ShmServer};

use crate::handler::RewardHandler;
use foundobj_reward_client::Result;
use foundobj_reward_client::shm::SERVICE;

/// Answers shared-memory calls with a [`RewardHandler`]: decodes the request, handles it,
/// encodes the reply (a malformed request is answered with `InvalidArgument`).
#[derive(Debug)]
pub struct RewardShmHandler {
    handler: Arc<RewardHandler>,
}

impl RewardShmHandler {
    /// Serves `handler`.
    pub fn new(handler: Arc<RewardHandler>) -> Self {
        RewardShmHandler { handler }
    }
}

impl ShmHandler for RewardShmHandler {
    fn handle(&self, request: Vec<u8>) -> BoxReply {
        let handler = self.handler.clone();
        Box::pin(async move {
            let reply = match pb::RewardRequest::decode(request.as_slice()) {
                Ok(call) => handler.call(call, "shm", request.len()).await,
                Err(e) => Reply::Error(pb::RpcStatus {
                    code: tonic::Code::InvalidArgument as i32,
                    message: format!("malformed request ({} bytes): {e}", request.len()),
                }),
            };
            pb::RewardReply {
                result: Some(reply),
            }
            .encode_to_vec()
        })
    }
}

/// Starts serving `handler` at `shm://name` on `runtime`; returns once the services exist.
pub fn start_server(
    name: &str,
    handler: Arc<RewardHandler>,
    runtime: tokio::runtime::Handle,
    config: ShmConfig,
) -> Result<ShmServer> {
    let handler = Arc::new(RewardShmHandler::new(handler));
    Ok(ShmServer::start(name, SERVICE, handler, runtime, config)?)
}
