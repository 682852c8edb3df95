//! The reward service over shared memory: the same prost-encoded RewardService calls as
//! gRPC, carried by [`foundobj_shm`] (iceoryx2 request-response bridged to tokio) as
//! service [`SERVICE`] of `shm://NAME`.
//!
//! The request-response service is `NAME/reward/call` (a [`pb::RewardRequest`] in, a
//! [`pb::RewardReply`] out), with the events `NAME/reward/requests` (wakes the server) and
//! `NAME/reward/responses/<token>` (wakes one client); [`foundobj_shm`] describes them.

use std::sync::Arc;
use std::time::Duration;

use foundobj_proto::v1 as pb;
use foundobj_shm::{BoxReply, ShmHandler};
use pb::reward_reply::Result as Reply;
use prost::Message;

pub use foundobj_shm::{ShmConfig, ShmServer, parse_address};

use crate::error::{Error, Result};
use crate::handler::RewardHandler;

/// The service name of the reward service under `shm://NAME`.
pub const SERVICE: &str = "reward";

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

/// A blocking client of the reward service at `shm://NAME` (one call at a time; make one
/// per thread).
#[derive(Debug)]
pub struct ShmClient {
    inner: foundobj_shm::ShmClient,
    timeout: Duration,
}

impl ShmClient {
    /// Connects to a running server at `shm://name`; calls give up after `timeout`.
    pub fn connect(name: &str, timeout: Duration) -> Result<Self> {
        Ok(ShmClient {
            inner: foundobj_shm::ShmClient::connect(name, SERVICE)?,
            timeout,
        })
    }

    /// Sends one call and waits for its answer; a server-side error comes back as the
    /// [`Error`] of its status code.
    pub fn call(&self, request: &pb::RewardRequest) -> Result<Reply> {
        let bytes = self.inner.call(&request.encode_to_vec(), self.timeout)?;
        let reply = pb::RewardReply::decode(bytes.as_slice())
            .map_err(|e| Error::Internal(format!("malformed reply: {e}")))?;
        match reply.result {
            Some(Reply::Error(s)) => Err(Error::from_code(tonic::Code::from(s.code), s.message)),
            Some(r) => Ok(r),
            None => Err(Error::Internal("empty reply".into())),
        }
    }
}
