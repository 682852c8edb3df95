//! One client for either transport, picked by address: `shm://NAME` or `http://host:port`
//! (a bare `host:port` means http).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use foundobj_proto::v1 as pb;
use pb::reward_reply::Result as Reply;
use pb::reward_request::Call;
use pb::reward_service_client::RewardServiceClient;

use foundobj_security::{AuthChannel, ClientSecurity};

use crate::convert;
use crate::error::{Error, Result};
use crate::shm::{ShmClient, parse_address};
use foundobj_scoring::{Candidate, SceneBank, ScorePhases, ScoreResult};

/// A connected client.
#[derive(Debug, Clone)]
pub enum RewardClient {
    /// Over gRPC (sending the token, if one is configured).
    Grpc(RewardServiceClient<AuthChannel>),
    /// Over shared memory (calls run on tokio's blocking pool).
    Shm(Arc<Mutex<ShmClient>>),
}

fn status(s: tonic::Status) -> Error {
    Error::from_code(s.code(), s.message().to_string())
}

impl RewardClient {
    /// Connects to `address`; calls give up after `timeout`. Messages up to
    /// `max_message_bytes` are sent and received over gRPC, with `security`'s token and TLS
    /// (shared memory needs neither).
    pub async fn connect(
        address: &str,
        timeout: Duration,
        max_message_bytes: usize,
        security: &ClientSecurity,
    ) -> Result<Self> {
        if let Some(name) = parse_address(address) {
            let name = name.to_string();
            let client = tokio::task::spawn_blocking(move || ShmClient::connect(&name, timeout))
                .await
                .map_err(|e| Error::Internal(format!("shm connect: {e}")))??;
            return Ok(RewardClient::Shm(Arc::new(Mutex::new(client))));
        }
        let endpoint = security
            .endpoint(address)
            .map_err(|e| Error::invalid(format!("reward server: {e}")))?
            .timeout(timeout)
            .connect_timeout(timeout);
        let uri = endpoint.uri().clone();
        let channel = endpoint.connect().await.map_err(|e| {
            Error::Unavailable(format!(
                "cannot reach the reward server at {uri}: {}",
                foundobj_security::error_chain(&e)
            ))
        })?;
        Ok(RewardClient::Grpc(
            RewardServiceClient::new(security.wrap(channel))
                .max_decoding_message_size(max_message_bytes)
                .max_encoding_message_size(max_message_bytes),
        ))
    }

    /// One call.
    pub async fn call(&mut self, call: Call) -> Result<Reply> {
        match self {
            RewardClient::Shm(client) => {
                let client = client.clone();
                tokio::task::spawn_blocking(move || {
                    let request = pb::RewardRequest { call: Some(call) };
                    client
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .call(&request)
                })
                .await
                .map_err(|e| Error::Internal(format!("shm call: {e}")))?
            }
            RewardClient::Grpc(c) => Ok(match call {
                Call::LoadScene(r) => {
                    Reply::LoadScene(c.load_scene(r).await.map_err(status)?.into_inner())
                }
                Call::Score(r) => Reply::Score(c.score(r).await.map_err(status)?.into_inner()),
                Call::GetBank(r) => {
                    Reply::GetBank(c.get_bank(r).await.map_err(status)?.into_inner())
                }
                Call::ResetBank(r) => {
                    Reply::ResetBank(c.reset_bank(r).await.map_err(status)?.into_inner())
                }
                Call::ListScenes(r) => {
                    Reply::ListScenes(c.list_scenes(r).await.map_err(status)?.into_inner())
                }
            }),
        }
    }

    /// LoadScene.
    pub async fn load_scene(&mut self, request: pb::LoadSceneRequest) -> Result<pb::SceneInfo> {
        match self.call(Call::LoadScene(request)).await? {
            Reply::LoadScene(r) => r
                .scene
                .ok_or_else(|| Error::Internal("LoadScene answered no scene".into())),
            _ => Err(wrong()),
        }
    }

    /// Score, as the core's types.
    pub async fn score(&mut self, candidates: &[Candidate]) -> Result<Vec<ScoreResult>> {
        self.score_with_banks(candidates, &[]).await
    }

    /// Score with the banks the caller brings ([`SceneBank`]), as the core's types.
    pub async fn score_with_banks(
        &mut self,
        candidates: &[Candidate],
        banks: &[SceneBank],
    ) -> Result<Vec<ScoreResult>> {
        Ok(self.score_timed(candidates, banks).await?.0)
    }

    /// [`RewardClient::score_with_banks`], and the server's seconds on the request by phase
    /// (all zero from a server that does not say).
    pub async fn score_timed(
        &mut self,
        candidates: &[Candidate],
        banks: &[SceneBank],
    ) -> Result<(Vec<ScoreResult>, ScorePhases)> {
        let request = pb::ScoreRequest {
            candidates: candidates
                .iter()
                .map(|c| pb::Candidate {
                    scene_id: c.scene.clone(),
                    superpoints: c.superpoints.clone(),
                })
                .collect(),
            banks: banks.iter().map(convert::scene_bank).collect(),
        };
        match self.call(Call::Score(request)).await? {
            Reply::Score(r) => Ok((
                r.results.iter().map(convert::result_back).collect(),
                r.timing
                    .as_ref()
                    .map(convert::score_timing_back)
                    .unwrap_or_default(),
            )),
            _ => Err(wrong()),
        }
    }

    /// GetBank.
    pub async fn get_bank(&mut self, scene_id: &str) -> Result<pb::GetBankResponse> {
        match self
            .call(Call::GetBank(pb::GetBankRequest {
                scene_id: scene_id.into(),
            }))
            .await?
        {
            Reply::GetBank(r) => Ok(r),
            _ => Err(wrong()),
        }
    }

    /// ResetBank (`None` = every scene); returns the number of banks emptied.
    pub async fn reset_bank(&mut self, scene_id: Option<&str>) -> Result<u32> {
        match self
            .call(Call::ResetBank(pb::ResetBankRequest {
                scene_id: scene_id.unwrap_or_default().into(),
            }))
            .await?
        {
            Reply::ResetBank(r) => Ok(r.reset),
            _ => Err(wrong()),
        }
    }

    /// ListScenes.
    pub async fn list_scenes(&mut self) -> Result<pb::ListScenesResponse> {
        match self
            .call(Call::ListScenes(pb::ListScenesRequest {}))
            .await?
        {
            Reply::ListScenes(r) => Ok(r),
            _ => Err(wrong()),
        }
    }
}

fn wrong() -> Error {
    Error::Internal("the server answered a different call".into())
}
