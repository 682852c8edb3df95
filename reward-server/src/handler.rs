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
use crate::metrics::Metrics;
use foundobj_reward_client::convert;
use foundobj_reward_client::error::{Error, Result};
use foundobj_scoring::{SceneSource, ScoringCore};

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

/// Which scenes a handler keeps loaded.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SceneCache {
    /// A scene named by Score, GetBank or ResetBank that is not loaded is loaded from the
    /// dataset on first use (`--no-autoload` turns this off: such a request is `NOT_FOUND`).
    pub autoload: bool,
    /// Most scenes loaded at once (0 = no bound). Past it the least recently used scene that
    /// no request is using is unloaded; its bank is kept and comes back with the scene.
    pub max_loaded: usize,
}

impl Default for SceneCache {
    fn default() -> Self {
        SceneCache {
            autoload: true,
            max_loaded: 256,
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
    cache: SceneCache,
    /// Loaded scene ids, least recently used first.
    recent: std::sync::Mutex<std::collections::VecDeque<String>>,
    /// Held while a scene is loaded from the dataset, so that two requests for the same new
    /// scene load it once.
    loading: tokio::sync::Mutex<()>,
}

fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The scene id of a request, checked: empty or not a plain file name is `INVALID_ARGUMENT`
/// (`what` names the request field).
fn checked_id<'a>(id: &'a str, what: &str) -> Result<&'a str> {
    if id.is_empty() {
        return Err(Error::invalid(format!("{what}: scene_id is empty")));
    }
    check_scene_name(id)
        .map_err(|problem| Error::invalid(format!("{what}: scene_id {id:?}: {problem}")))?;
    Ok(id)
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
        let recent = core.scenes().into_iter().map(|s| s.scene_id).collect();
        Ok(RewardHandler {
            core,
            dataset,
            batcher,
            metrics,
            limits,
            cache: SceneCache::default(),
            recent: std::sync::Mutex::new(recent),
            loading: tokio::sync::Mutex::new(()),
        })
    }

    /// The handler with `cache` as its scene policy (default: [`SceneCache::default`]).
    pub fn with_scene_cache(mut self, cache: SceneCache) -> Self {
        self.cache = cache;
        self
    }

    /// Marks `id` as just used.
    fn touch(&self, id: &str) {
        let mut recent = lock(&self.recent);
        recent.retain(|s| s != id);
        recent.push_back(id.to_string());
    }

    /// Unloads least recently used scenes read from the dataset, none of `keep`, until at
    /// most `max_loaded` are loaded. Scenes in use stay, and so do uploaded ones (they could
    /// not be loaded again).
    fn evict(&self, keep: &[&str]) {
        let max = self.cache.max_loaded;
        // The common case on the Score path: within the bound, nothing to look at.
        if max == 0 || self.core.num_loaded() <= max {
            return;
        }
        let mut recent = lock(&self.recent);
        recent.retain(|id| self.core.is_loaded(id));
        let mut i = 0;
        while self.core.num_loaded() > max && i < recent.len() {
            let id = recent[i].clone();
            let reloadable = self
                .core
                .scene_info(&id)
                .is_ok_and(|s| s.source == SceneSource::Dataset);
            if reloadable && !keep.contains(&id.as_str()) && self.core.unload_scene(&id) {
                tracing::info!(scene = %id, max_loaded = max, "scene unloaded (least recently used); its bank is kept");
                recent.remove(i);
            } else {
                i += 1;
            }
        }
        self.metrics.set_scenes(self.core.num_loaded());
    }

    /// Makes the scenes a request names usable: each id checked, loaded from the dataset
    /// when it is not loaded and autoload is on (`NOT_FOUND` when it is off, or the dataset
    /// has no such scene), marked as used.
    async fn use_scenes(&self, ids: &[&str]) -> Result<()> {
        for &id in ids {
            if !self.core.is_loaded(id) {
                if !self.cache.autoload || self.dataset.is_none() {
                    return Err(foundobj_scoring::Error::scene_not_loaded(id).into());
                }
                let _loading = self.loading.lock().await;
                if !self.core.is_loaded(id) {
                    self.load_from_dataset(id.to_string()).await?;
                }
            }
            self.touch(id);
        }
        self.evict(ids);
        Ok(())
    }

    /// Loads `id` from the dataset (off the async threads).
    async fn load_from_dataset(&self, id: String) -> Result<foundobj_scoring::SceneInfo> {
        let core = self.core.clone();
        let dataset = self.dataset.clone();
        let info = tokio::task::spawn_blocking(move || -> Result<_> {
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
            Ok(core.load_scene_from(&id, ds.load_scene(&id)?, SceneSource::Dataset)?)
        })
        .await
        .map_err(|e| Error::Internal(format!("scene loader failed: {e}")))??;
        self.loaded(&info);
        Ok(info)
    }

    /// Metrics and log of a scene just loaded.
    fn loaded(&self, info: &foundobj_scoring::SceneInfo) {
        self.metrics.set_scenes(self.core.num_loaded());
        self.metrics.set_bank_len(&info.scene_id, info.bank_len);
        tracing::info!(scene = %info.scene_id, points = info.num_points, superpoints = info.num_superpoints, "scene loaded");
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
            Some(Call::GetBank(r)) => Ok(Reply::GetBank(self.get_bank(&r).await?)),
            Some(Call::ResetBank(r)) => Ok(Reply::ResetBank(self.reset_bank(&r).await?)),
            Some(Call::ListScenes(_)) => Ok(Reply::ListScenes(self.list_scenes())),
        }
    }

    async fn load_scene(&self, r: pb::LoadSceneRequest) -> Result<pb::LoadSceneResponse> {
        // Ids name files of the dataset: refuse anything that is not one plain file name
        // before it is looked up, whatever the dataset's own checks.
        let id = checked_id(&r.scene_id, "LoadScene")?.to_string();
        let info = if !r.replace && self.core.is_loaded(&id) {
            self.core.scene_info(&id)?
        } else if let Some(data) = r.inline {
            let core = self.core.clone();
            let dim = self
                .dataset
                .as_ref()
                .map(|d| d.manifest().feature_dim)
                .filter(|&d| d > 0);
            let scene_id = id.clone();
            let info = tokio::task::spawn_blocking(move || -> Result<_> {
                let scene = convert::scene_from_data(&scene_id, &data, dim)?;
                Ok(core.load_scene_from(&scene_id, scene, SceneSource::Inline)?)
            })
            .await
            .map_err(|e| Error::Internal(format!("scene loader failed: {e}")))??;
            self.loaded(&info);
            info
        } else {
            let _loading = self.loading.lock().await;
            self.load_from_dataset(id.clone()).await?
        };
        self.touch(&id);
        self.evict(&[&id]);
        Ok(pb::LoadSceneResponse {
            scene: Some(convert::scene_info(&info)),
        })
    }

    async fn score(&self, r: pb::ScoreRequest, transport: &str) -> Result<pb::ScoreResponse> {
        // For the fail-fast tests: `FAILPOINTS=reward-score=return(WHY)` refuses every Score.
        fail::fail_point!("reward-score", |why: Option<String>| Err(Error::invalid(
            why.unwrap_or_else(|| "fail point reward-score".into())
        )));
        if r.candidates.len() > self.limits.max_candidates_per_request {
            return Err(Error::invalid(format!(
                "{} candidates exceed the limit of {} per request",
                r.candidates.len(),
                self.limits.max_candidates_per_request
            )));
        }
        let mut ids: Vec<&str> = Vec::new();
        for (i, c) in r.candidates.iter().enumerate() {
            let id = checked_id(&c.scene_id, &format!("candidate {i}"))?;
            if !ids.contains(&id) {
                ids.push(id);
            }
        }
        self.use_scenes(&ids).await?;
        let candidates = convert::candidates(&r);
        self.core.check(&candidates)?;
        let banks = convert::scene_banks(&r);
        for (i, b) in banks.iter().enumerate() {
            checked_id(&b.scene, &format!("bank {i}"))?;
        }
        let n = candidates.len();
        let (results, phases) = self.batcher.score(candidates, banks).await?;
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
        Ok(pb::ScoreResponse {
            results: out,
            timing: Some(convert::score_timing(&phases)),
        })
    }

    async fn get_bank(&self, r: &pb::GetBankRequest) -> Result<pb::GetBankResponse> {
        self.use_scenes(&[checked_id(&r.scene_id, "GetBank")?])
            .await?;
        let snapshot = self.core.bank(&r.scene_id)?;
        let threshold = self.core.bank_threshold(&r.scene_id)?;
        Ok(convert::bank(&r.scene_id, &snapshot, threshold))
    }

    async fn reset_bank(&self, r: &pb::ResetBankRequest) -> Result<pb::ResetBankResponse> {
        // An empty id means every scene (documented in the proto).
        let id = (!r.scene_id.is_empty()).then_some(r.scene_id.as_str());
        if let Some(id) = id {
            self.use_scenes(&[checked_id(id, "ResetBank")?]).await?;
        }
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
