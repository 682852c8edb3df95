//! The actor's end of `LearnerService`, over gRPC or shared memory (picked by address:
//! `shm://NAME` or `http://host:port`; a bare `host:port` means http).

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use foundobj_proto::v1 as pb;
use foundobj_security::{AuthChannel, ClientSecurity};
use pb::learner_reply::Result as Reply;
use pb::learner_request::Call;
use pb::learner_service_client::LearnerServiceClient;
use prost::Message;
use prost::bytes::Bytes;

use crate::{ActorError, Result};

/// Policy versions received from the WatchPolicy stream.
pub type PolicyCache = Arc<Mutex<BTreeMap<u64, Bytes>>>;

/// A connected link to the learner.
#[derive(Clone)]
pub enum LearnerLink {
    /// gRPC, with a WatchPolicy stream filling `policies` in the background.
    Grpc {
        /// The client.
        client: Box<LearnerServiceClient<AuthChannel>>,
        /// Versions pushed by the learner.
        policies: PolicyCache,
    },
    /// Shared memory (calls run on tokio's blocking pool).
    Shm(Arc<Mutex<foundobj_shm::ShmClient>>),
}

fn status(s: tonic::Status) -> ActorError {
    match s.code() {
        // Retried with backoff: the learner is away or restarting, the network dropped a
        // call, or the learner refused it over a rate or concurrency limit
        // (--max-requests-per-s, --max-concurrent-per-connection).
        tonic::Code::Unavailable
        | tonic::Code::Unknown
        | tonic::Code::Cancelled
        | tonic::Code::DeadlineExceeded
        | tonic::Code::Aborted
        | tonic::Code::ResourceExhausted => {
            // The transport's cause (e.g. the OS error of a failed connect) is in the source.
            let cause = std::error::Error::source(&s)
                .map(|c| format!(": {}", foundobj_security::error_chain(c)))
                .unwrap_or_default();
            ActorError::Unavailable(format!("learner: {}{cause}", s.message()))
        }
        tonic::Code::NotFound => ActorError::NotFound(s.message().to_string()),
        _ => ActorError::Protocol(format!("learner: {}", s.message())),
    }
}

/// Longest single message (policy weights, features).
const MAX_MESSAGE: usize = 1 << 30;

impl LearnerLink {
    /// Connects to the learner at `address`, with `security`'s token and TLS over gRPC
    /// (shared memory needs neither).
    pub async fn connect(
        address: &str,
        timeout: Duration,
        security: &ClientSecurity,
    ) -> Result<Self> {
        if let Some(name) = foundobj_shm::parse_address(address) {
            let name = name.to_string();
            let client = tokio::task::spawn_blocking(move || {
                foundobj_shm::ShmClient::connect(&name, "learner")
            })
            .await
            .map_err(|e| ActorError::Unavailable(format!("shm connect: {e}")))?
            .map_err(|e| ActorError::Unavailable(format!("learner at {address}: {e}")))?;
            return Ok(LearnerLink::Shm(Arc::new(Mutex::new(client))));
        }
        let endpoint = security
            .endpoint(address)
            .map_err(|e| ActorError::Setup(format!("learner: {e}")))?
            .connect_timeout(timeout)
            .tcp_nodelay(true);
        let uri = endpoint.uri().clone();
        let channel = endpoint.connect().await.map_err(|e| {
            ActorError::Unavailable(format!(
                "cannot reach the learner at {uri}: {}",
                foundobj_security::error_chain(&e)
            ))
        })?;
        Ok(LearnerLink::Grpc {
            client: Box::new(
                LearnerServiceClient::new(security.wrap(channel))
                    .max_decoding_message_size(MAX_MESSAGE)
                    .max_encoding_message_size(MAX_MESSAGE),
            ),
            policies: PolicyCache::default(),
        })
    }

    async fn shm_call(
        client: &Arc<Mutex<foundobj_shm::ShmClient>>,
        call: Call,
        timeout: Duration,
    ) -> Result<Reply> {
        let client = client.clone();
        let bytes = pb::LearnerRequest { call: Some(call) }.encode_to_vec();
        let reply = tokio::task::spawn_blocking(move || {
            client
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .call(&bytes, timeout)
        })
        .await
        .map_err(|e| ActorError::Unavailable(format!("shm call: {e}")))?
        .map_err(|e| ActorError::Unavailable(format!("learner: {e}")))?;
        let reply = pb::LearnerReply::decode(reply.as_slice())
            .map_err(|e| ActorError::Protocol(format!("malformed learner reply: {e}")))?;
        match reply.result {
            Some(Reply::Error(s)) => Err(status(tonic::Status::new(
                tonic::Code::from(s.code),
                s.message,
            ))),
            Some(r) => Ok(r),
            None => Err(ActorError::Protocol("empty learner reply".into())),
        }
    }

    fn mismatch() -> ActorError {
        ActorError::Protocol("the learner answered another call".into())
    }

    /// Join.
    pub async fn join(&mut self, r: pb::JoinRequest) -> Result<pb::JoinResponse> {
        match self {
            LearnerLink::Grpc { client, .. } => {
                Ok(client.join(r).await.map_err(status)?.into_inner())
            }
            LearnerLink::Shm(c) => {
                match Self::shm_call(c, Call::Join(r), Duration::from_secs(30)).await? {
                    Reply::Join(j) => Ok(j),
                    _ => Err(Self::mismatch()),
                }
            }
        }
    }

    /// NextTask (held open by the learner for up to `r.wait_ms`).
    pub async fn next_task(&mut self, r: pb::NextTaskRequest) -> Result<pb::NextTaskResponse> {
        let timeout = Duration::from_millis(u64::from(r.wait_ms)) + Duration::from_secs(30);
        match self {
            LearnerLink::Grpc { client, .. } => {
                let mut request = tonic::Request::new(r);
                request.set_timeout(timeout);
                Ok(client
                    .next_task(request)
                    .await
                    .map_err(status)?
                    .into_inner())
            }
            LearnerLink::Shm(c) => match Self::shm_call(c, Call::NextTask(r), timeout).await? {
                Reply::NextTask(t) => Ok(t),
                _ => Err(Self::mismatch()),
            },
        }
    }

    /// SubmitTrajectories.
    pub async fn submit(&mut self, batch: pb::TrajectoryBatch) -> Result<pb::SubmitAck> {
        match self {
            LearnerLink::Grpc { client, .. } => Ok(client
                .submit_trajectories(batch)
                .await
                .map_err(status)?
                .into_inner()),
            LearnerLink::Shm(c) => {
                match Self::shm_call(c, Call::Submit(batch), Duration::from_secs(60)).await? {
                    Reply::Submit(a) => Ok(a),
                    _ => Err(Self::mismatch()),
                }
            }
        }
    }

    /// Starts following WatchPolicy (gRPC only; over shared memory versions are fetched with
    /// [`LearnerLink::policy`]).
    pub fn watch(&self, actor_id: &str) {
        if let LearnerLink::Grpc { client, policies } = self {
            let mut client = client.clone();
            let policies = policies.clone();
            let request = pb::WatchPolicyRequest {
                actor_id: actor_id.to_string(),
                after_version: None,
            };
            tokio::spawn(async move {
                let Ok(response) = client.watch_policy(request).await else {
                    return;
                };
                let mut stream = response.into_inner();
                while let Ok(Some(update)) = stream.message().await {
                    let mut cache = policies.lock().unwrap_or_else(|e| e.into_inner());
                    cache.insert(update.version, update.weights);
                    while cache.len() > 4 {
                        cache.pop_first();
                    }
                }
            });
        }
    }

    /// Policy version `version` as safetensors bytes: from the watched stream when it has
    /// arrived, else asked for (the learner waits up to `wait` for it to be published).
    pub async fn policy(&mut self, version: u64, wait: Duration) -> Result<Bytes> {
        let request = pb::GetPolicyRequest {
            version,
            wait_ms: wait.as_millis().min(u128::from(u32::MAX)) as u32,
        };
        match self {
            LearnerLink::Grpc { client, policies } => {
                if let Some(w) = policies
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .get(&version)
                {
                    return Ok(w.clone());
                }
                Ok(client
                    .get_policy(request)
                    .await
                    .map_err(status)?
                    .into_inner()
                    .weights)
            }
            LearnerLink::Shm(c) => {
                match Self::shm_call(c, Call::GetPolicy(request), wait + Duration::from_secs(30))
                    .await?
                {
                    Reply::Policy(p) => Ok(p.weights),
                    _ => Err(Self::mismatch()),
                }
            }
        }
    }
}
