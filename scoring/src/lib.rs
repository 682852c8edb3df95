//! foundobj-scoring: the reward's scoring core, the same in every process that scores.
//!
//! * [`ScoringCore`] (in [`score`]): eligibility gates (REFERENCE §3.1), the geometric
//!   centre-field path (§3.4), the semantic cut-cost path with per-scene cost banks (§4), and
//!   their combination under a [`RewardRule`] (§4.4). Synchronous and thread-safe.
//! * [`config`]: its configuration, the `[reward]` section of a run's config.toml.
//! * [`verdict`]: what the rollout asks of a scorer — the [`RewardScorer`] trait, implemented
//!   here for the core in process and by the reward client for the reward servers — and the
//!   one pseudo-label score formula.
//! * [`snapshot`]: the banks on disk. [`error`]: the core's typed errors.
//!
//! No async runtime and no transport: the reward server puts this core behind gRPC and shared
//! memory, `foundobj train --single-process` calls it directly.

pub mod config;
pub mod eligibility;
pub mod error;
pub mod scene_state;
pub mod score;
pub mod snapshot;
pub mod verdict;

pub use config::{EligibilityConfig, RewardRule, ScoringConfig};
pub use eligibility::{Eligibility, Gate};
pub use error::{Error, Result};
pub use scene_state::{SceneInfo, SceneSource};
pub use score::{
    Candidate, Evidence, GeometricEvidence, SceneBank, ScorePhases, ScoreResult, ScoringCore,
    SemanticEvidence,
};
pub use verdict::{RewardScorer, RewardVerdict, ScoreError, WithBanks, pseudo_score};
