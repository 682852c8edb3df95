//! The reward servers behind the rollout's [`RewardScorer`] trait: a scorer that calls the
//! reward servers of a [`RewardPool`] (gRPC or shared memory) from the rollout's thread, each
//! scene at the server that owns it.

use std::collections::HashSet;
use std::sync::{Arc, Mutex};

use foundobj_proto::v1 as pb;
use foundobj_scoring::{
    Candidate, RewardScorer, RewardVerdict, SceneBank, ScoreError, ScorePhases, ScoreResult,
};

use crate::client::RewardClient;
use crate::error::Error;
use crate::pool::RewardPool;

/// Scores candidates at the reward servers of a pool; the rollout's (blocking) thread waits
/// on `runtime`.
pub struct RemoteScorer {
    pool: Arc<RewardPool>,
    runtime: tokio::runtime::Handle,
    /// (endpoint, scene) pairs loaded on their server.
    loaded: Mutex<HashSet<(String, String)>>,
    /// The servers' seconds by phase since the last take.
    phases: Mutex<ScorePhases>,
}

impl RemoteScorer {
    /// A scorer over `pool`, whose calls run on `runtime`. Call it from outside the
    /// runtime's async context (a plain or blocking thread).
    pub fn new(pool: Arc<RewardPool>, runtime: tokio::runtime::Handle) -> Self {
        RemoteScorer {
            pool,
            runtime,
            loaded: Mutex::new(HashSet::new()),
            phases: Mutex::new(ScorePhases::default()),
        }
    }

    /// Scores `batch` (all of `scene`) at `endpoint`, loading the scene there first (by id,
    /// from the server's dataset) the first time, and again when the server answers that it
    /// does not hold the scene (a restarted server that was not told to preload it).
    fn score_at(
        &self,
        endpoint: &str,
        mut client: RewardClient,
        scene: &str,
        batch: &[Candidate],
        banks: &[SceneBank],
    ) -> Result<Vec<ScoreResult>, ScoreError> {
        let key = (endpoint.to_string(), scene.to_string());
        let lock = || self.loaded.lock().unwrap_or_else(|e| e.into_inner());
        let context = |e: Error| ScoreError::from(e).context(endpoint);
        for attempt in 0..2 {
            if !lock().contains(&key) {
                self.runtime
                    .block_on(client.load_scene(pb::LoadSceneRequest {
                        scene_id: scene.to_string(),
                        ..Default::default()
                    }))
                    .map_err(context)?;
                lock().insert(key.clone());
            }
            match self.runtime.block_on(client.score_timed(batch, banks)) {
                Err(Error::NotFound(_)) if attempt == 0 => {
                    lock().remove(&key);
                }
                Ok((results, phases)) => {
                    self.phases
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .add(&phases);
                    return Ok(results);
                }
                Err(e) => return Err(context(e)),
            }
        }
        unreachable!("the second attempt returns")
    }
}

impl From<Error> for ScoreError {
    /// The rollout's class of a reward server error: the codes that retrying cannot fix keep
    /// their class, every other one is [`ScoreError::Unavailable`].
    fn from(e: Error) -> Self {
        use Error as E;
        match e {
            E::InvalidArgument(m) => ScoreError::InvalidArgument(m),
            E::NotFound(m) => ScoreError::NotFound(m),
            E::FailedPrecondition(m) => ScoreError::FailedPrecondition(m),
            E::Unauthenticated(m) => ScoreError::Unauthenticated(m),
            other @ (E::ResourceExhausted(_)
            | E::Unavailable(_)
            | E::ShuttingDown
            | E::Internal(_)) => ScoreError::Unavailable(other.to_string()),
        }
    }
}

impl RewardScorer for RemoteScorer {
    fn score_with_banks(
        &self,
        candidates: &[Candidate],
        banks: &[SceneBank],
    ) -> Vec<Result<RewardVerdict, ScoreError>> {
        // One call per scene, to the server that owns it; answers in candidate order.
        let mut out: Vec<Result<RewardVerdict, ScoreError>> =
            vec![Err(ScoreError::Unavailable("not scored".to_string())); candidates.len()];
        let mut scenes: Vec<&str> = candidates.iter().map(|c| c.scene.as_str()).collect();
        scenes.sort_unstable();
        scenes.dedup();
        for scene in scenes {
            let which: Vec<usize> = (0..candidates.len())
                .filter(|&i| candidates[i].scene == scene)
                .collect();
            let batch: Vec<Candidate> = which.iter().map(|&i| candidates[i].clone()).collect();
            let bank: Vec<SceneBank> = banks.iter().filter(|b| b.scene == scene).cloned().collect();
            let result =
                self.pool
                    .route(scene)
                    .map_err(ScoreError::from)
                    .and_then(|(endpoint, client)| {
                        self.score_at(&endpoint, client, scene, &batch, &bank)
                    });
            match result {
                Ok(results) if results.len() == which.len() => {
                    for (&i, r) in which.iter().zip(&results) {
                        out[i] = Ok(RewardVerdict::of(r));
                    }
                }
                Ok(results) => {
                    let message = ScoreError::Unavailable(format!(
                        "reward server: {} results for {} candidates",
                        results.len(),
                        which.len()
                    ));
                    for &i in &which {
                        out[i] = Err(message.clone());
                    }
                }
                Err(e) => {
                    let e = e.context("reward server");
                    for &i in &which {
                        out[i] = Err(e.clone());
                    }
                }
            }
        }
        out
    }

    fn take_phases(&self) -> ScorePhases {
        std::mem::take(&mut *self.phases.lock().unwrap_or_else(|e| e.into_inner()))
    }
}
