//! The reward server behind the rollout's [`RewardScorer`] trait: verdicts from the scoring
//! core's results, and a scorer that calls a reward server (gRPC or shared memory) from the
//! rollout's thread.

use reward_server::client::RewardClient;
use reward_server::scoring::{self, ScoreResult};

use crate::reward::{Candidate, RewardScorer, RewardVerdict};

/// The rollout's verdict from a scoring result: each test's pass flag, the cut cost (1.0
/// when the semantic test did not run) and the dominant-cluster fraction (0 when the
/// geometric test did not run).
pub fn verdict(s: &ScoreResult) -> RewardVerdict {
    RewardVerdict {
        success: s.success,
        semantic_ok: s.evidence.semantic.as_ref().is_some_and(|e| e.pass),
        geometric_ok: s.evidence.geometric.as_ref().is_some_and(|e| e.pass),
        cost: s.evidence.semantic.as_ref().map_or(1.0, |e| e.cost),
        s3d: s
            .evidence
            .geometric
            .as_ref()
            .map_or(0.0, |e| f64::from(e.dominant_fraction)),
    }
}

/// The scoring core's candidate of a rollout candidate.
pub fn scoring_candidate(c: &Candidate) -> scoring::Candidate {
    scoring::Candidate {
        scene: c.scene.clone(),
        superpoints: c.superpoints.clone(),
    }
}

/// Scores candidates at a reward server; the rollout's (blocking) thread waits on `runtime`.
pub struct RemoteScorer {
    client: RewardClient,
    runtime: tokio::runtime::Handle,
}

impl RemoteScorer {
    /// A scorer over `client`, whose calls run on `runtime`. Call it from outside the
    /// runtime's async context (a plain or blocking thread).
    pub fn new(client: RewardClient, runtime: tokio::runtime::Handle) -> Self {
        RemoteScorer { client, runtime }
    }
}

impl RewardScorer for RemoteScorer {
    fn score(&self, candidates: &[Candidate]) -> Vec<Result<RewardVerdict, String>> {
        let converted: Vec<scoring::Candidate> = candidates.iter().map(scoring_candidate).collect();
        let mut client = self.client.clone();
        match self.runtime.block_on(client.score(&converted)) {
            Ok(results) => results.iter().map(|r| Ok(verdict(r))).collect(),
            Err(e) => {
                let message = format!("reward server: {e}");
                candidates.iter().map(|_| Err(message.clone())).collect()
            }
        }
    }
}
