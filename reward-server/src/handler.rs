//! The transport-independent request handler: every RewardService call, from gRPC or shared
//! memory, goes through [`RewardHandler::call`] (limits, dispatch, metrics, tracing).

use std::sync::Arc;
use std::time::Instant;

use foundobj_core::dataset::{Dataset, check_scene_name};
use foundobj_proto::v1 as pb;
use pb::reward_reply::Result as Reply;
use pb::reward_request::Call;
use serde::{Deserialize, Serialize};
use tracing::Instrument;

use crate::batching::{BatchConfig, Batcher};
use crate::convert;
use crate::error::{Error, Result};
use crate::metrics::Metrics;
use crate::scoring::{SceneSource, ScoringCore};

/// Request limits (both transports).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Limits {
    /// Largest encoded request, bytes (256 MiB: room for a large inline scene).
    pub max_message_bytes: usize,
    /// Most candidates in one Score request (4096).
    pub max_candidates_per_request: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_message_bytes: 256 << 20,
            max_candidates_per_request: 4096,
        }
    }
}

/// Answers RewardService calls with one scoring core behind one batcher.
#[derive(Debug)]
pub struct RewardHandler {
    core: Arc<ScoringCore>,
    dataset: Option<Dataset>,
    batcher: Batcher,
    metrics: Arc<Metrics>,
    limits: Limits,
}

fn method(call: &Option<Call>) -> &'static str {
    match call {
        Some(Call::LoadScene(_)) => "LoadScene",
        Some(Call::Score(_)) => "Score",
        Some(Call::GetBank(_)) => "GetBank",
        Some(Call::ResetBank(_)) => "ResetBank",
        Some(Call::ListScenes(_)) => "ListScenes",
        None => "none",
    }
}

impl RewardHandler {
    /// A handler over `core`; `dataset` is where `LoadScene` by id reads scenes.
    pub fn new(
        core: Arc<ScoringCore>,
        dataset: Option<Dataset>,
        batch: BatchConfig,
        limits: Limits,
        metrics: Arc<Metrics>,
    ) -> Result<Self> {
        let batcher = Batcher::start(core.clone(), batch, metrics.clone())?;
        Ok(RewardHandler {
            core,
            dataset,
            batcher,
            metrics,
            limits,
        })
    }

    /// The scoring core.
    pub fn core(&self) -> &Arc<ScoringCore> {
        &self.core
    }

    /// The metrics.
    pub fn metrics(&self) -> &Arc<Metrics> {
        &self.metrics
    }

    /// The limits.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Stops taking Score requests and waits for the queued ones.
    pub fn drain(&self) {
        self.batcher.drain();
    }

    /// Answers one call that arrived over `transport` as `wire_len` bytes.
    pub async fn call(
        &self,
        request: pb::RewardRequest,
        transport: &str,
        wire_len: usize,
    ) -> Reply {
        let name = method(&request.call);
        let span = tracing::info_span!("reward", transport, method = name, bytes = wire_len);
        let start = Instant::now();
        let result = self
            .dispatch(request, transport, wire_len)
            .instrument(span.clone())
            .await;
        let code = match &result {
            Ok(_) => tonic::Code::Ok,
            Err(e) => e.code(),
        };
        self.metrics
            .observe_request(transport, name, code, start.elapsed().as_secs_f64());
        span.in_scope(|| match &result {
            Ok(_) => tracing::debug!(micros = start.elapsed().as_micros() as u64, "answered"),
            Err(e) => tracing::info!(code = ?code, error = %e, "refused"),
        });
        result.unwrap_or_else(|e| {
            Reply::Error(pb::RpcStatus {
                code: e.code() as i32,
                message: e.to_string(),
            })
        })
    }

    async fn dispatch(
        &self,
        request: pb::RewardRequest,
        transport: &str,
        wire_len: usize,
    ) -> Result<Reply> {
        if wire_len > self.limits.max_message_bytes {
            return Err(Error::invalid(format!(
                "request of {wire_len} bytes exceeds the limit of {} bytes (--max-message-bytes)",
                self.limits.max_message_bytes
            )));
        }
        match request.call {
            None => Err(Error::invalid("empty request: no call set")),
            Some(Call::LoadScene(r)) => Ok(Reply::LoadScene(self.load_scene(r).await?)),
            Some(Call::Score(r)) => Ok(Reply::Score(self.score(r, transport).await?)),
            Some(Call::GetBank(r)) => Ok(Reply::GetBank(self.get_bank(&r)?)),
            Some(Call::ResetBank(r)) => Ok(Reply::ResetBank(self.reset_bank(&r)?)),
            Some(Call::ListScenes(_)) => Ok(Reply::ListScenes(self.list_scenes())),
        }
    }

    async fn load_scene(&self, r: pb::LoadSceneRequest) -> Result<pb::LoadSceneResponse> {
        let id = r.scene_id.clone();
        // Ids name files of the dataset: refuse anything that is not one plain file name
        // before it is looked up, whatever the dataset's own checks.
        check_scene_name(&id)
            .map_err(|problem| Error::invalid(format!("LoadScene: scene_id {id:?}: {problem}")))?;
        if !r.replace && self.core.is_loaded(&id) {
            return Ok(pb::LoadSceneResponse {
                scene: Some(convert::scene_info(&self.core.scene_info(&id)?)),
            });
        }
        let core = self.core.clone();
        let dataset = self.dataset.clone();
        let info = tokio::task::spawn_blocking(move || -> Result<_> {
            let (scene, source) = match &r.inline {
                Some(data) => {
                    let dim = dataset
                        .as_ref()
                        .map(|d| d.manifest().feature_dim)
                        .filter(|&d| d > 0);
                    (convert::scene_from_data(&id, data, dim)?, SceneSource::Inline)
                }
                None => {
                    let ds = dataset.as_ref().ok_or_else(|| {
                        Error::FailedPrecondition(format!(
                            "scene {id:?}: this reward server has no dataset (--dataset); upload the scene inline"
                        ))
                    })?;
                    if !ds.scene_names().contains(&id) {
                        return Err(Error::NotFound(format!(
                            "scene {id:?} is not in the dataset at {}",
                            ds.root().display()
                        )));
                    }
                    (ds.load_scene(&id)?, SceneSource::Dataset)
                }
            };
            core.load_scene_from(&id, scene, source)
        })
        .await
        .map_err(|e| Error::Internal(format!("scene loader failed: {e}")))??;
        self.metrics.set_scenes(self.core.scenes().len());
        self.metrics.set_bank_len(&info.scene_id, info.bank_len);
        tracing::info!(scene = %info.scene_id, points = info.num_points, superpoints = info.num_superpoints, "scene loaded");
        Ok(pb::LoadSceneResponse {
            scene: Some(convert::scene_info(&info)),
        })
    }

    async fn score(&self, r: pb::ScoreRequest, transport: &str) -> Result<pb::ScoreResponse> {
        if r.candidates.len() > self.limits.max_candidates_per_request {
            return Err(Error::invalid(format!(
                "{} candidates exceed the limit of {} per request",
                r.candidates.len(),
                self.limits.max_candidates_per_request
            )));
        }
        let candidates = convert::candidates(&r);
        self.core.check(&candidates)?;
        let n = candidates.len();
        let results = self.batcher.score(candidates).await?;
        self.metrics.observe_candidates(transport, n);
        let mut out = Vec::with_capacity(n);
        for (i, (r, c)) in results.into_iter().zip(&r.candidates).enumerate() {
            let r = r.map_err(|e| match e {
                Error::InvalidArgument(m) => Error::InvalidArgument(format!("candidate {i}: {m}")),
                other => other,
            })?;
            if let Some(s) = &r.evidence.semantic {
                self.metrics.set_bank_len(&c.scene_id, s.bank_len);
            }
            out.push(convert::result(&r));
        }
        Ok(pb::ScoreResponse { results: out })
    }

    fn get_bank(&self, r: &pb::GetBankRequest) -> Result<pb::GetBankResponse> {
        let snapshot = self.core.bank(&r.scene_id)?;
        let threshold = self.core.bank_threshold(&r.scene_id)?;
        Ok(convert::bank(&r.scene_id, &snapshot, threshold))
    }

    fn reset_bank(&self, r: &pb::ResetBankRequest) -> Result<pb::ResetBankResponse> {
        let id = (!r.scene_id.is_empty()).then_some(r.scene_id.as_str());
        let reset = self.core.reset_bank(id)?;
        for info in self.core.scenes() {
            self.metrics.set_bank_len(&info.scene_id, info.bank_len);
        }
        Ok(pb::ResetBankResponse {
            reset: reset as u32,
        })
    }

    fn list_scenes(&self) -> pb::ListScenesResponse {
        pb::ListScenesResponse {
            loaded: self.core.scenes().iter().map(convert::scene_info).collect(),
            available: self
                .dataset
                .as_ref()
                .map(Dataset::scene_names)
                .unwrap_or_default(),
        }
    }
}
