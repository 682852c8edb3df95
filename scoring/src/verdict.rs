//! What the rollout asks of a reward scorer: is this superpoint region of this scene an
//! object? The scorer (the scoring core in process, or the reward servers over a transport)
//! combines the semantic cut-cost test and the geometric centre-field test (REFERENCE §3, §4).

use crate::score::{Candidate, SceneBank, ScorePhases, ScoreResult, ScoringCore};

/// The pseudo-label score of an accepted region (REFERENCE §2.8) from the tests that passed:
/// `cost` when the semantic test passed, `s3d` (the dominant-cluster fraction) when the
/// geometric one did. Both → `10·(1−cost)·s3d`, semantic only → `1−cost`, geometric only →
/// `s3d`; `None` when neither passed. The one formula behind the pseudo labels and the bank.
pub fn pseudo_score(cost: Option<f64>, s3d: Option<f64>) -> Option<f64> {
    match (cost, s3d) {
        (Some(cost), Some(s3d)) => Some(10.0 * (1.0 - cost) * s3d),
        (Some(cost), None) => Some(1.0 - cost),
        (None, Some(s3d)) => Some(s3d),
        (None, None) => None,
    }
}

/// The scorer's verdict on one candidate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardVerdict {
    /// Whether the scorer's rule accepted the region (OR of the two tests in the reference).
    pub success: bool,
    /// The semantic (cut cost) test passed.
    pub semantic_ok: bool,
    /// The geometric (centre field) test passed.
    pub geometric_ok: bool,
    /// The region's cut cost (1.0 when degenerate or not computed).
    pub cost: f64,
    /// Fraction of points in the dominant DBSCAN cluster (0 when the geometric test did not
    /// run or failed).
    pub s3d: f64,
    /// Whether the rule would accept the region at the semantic default threshold, the bar of
    /// an empty bank (a verdict that does not tighten as the banks fill).
    pub success_at_default: bool,
}

impl RewardVerdict {
    /// Whether the region was accepted.
    pub fn success(&self) -> bool {
        self.success
    }

    /// The pseudo-label score of a successful region (REFERENCE §2.8): both tests →
    /// `10·(1−cost)·s3d`, semantic only → `1−cost`, geometric only → `s3d`; `None` when the
    /// region was not accepted.
    pub fn pseudo_score(&self) -> Option<f64> {
        if !self.success {
            return None;
        }
        pseudo_score(
            self.semantic_ok.then_some(self.cost),
            self.geometric_ok.then_some(self.s3d),
        )
    }

    /// The verdict of a scoring result: each test's pass flag, the cut cost (1.0 when the
    /// semantic test did not run) and the dominant-cluster fraction (0 when the geometric test
    /// did not run).
    pub fn of(s: &ScoreResult) -> Self {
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
            success_at_default: s.success_at_default,
        }
    }
}

/// Why a scorer gave no verdict on a candidate. The variants follow the gRPC codes the
/// reward server answers with, on either transport, so that the actor can tell a refusal that
/// retrying cannot fix ([`ScoreError::is_permanent`]) from a server that is away for a while.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ScoreError {
    /// The candidate or its scene does not fit the scorer (`INVALID_ARGUMENT`): a scene
    /// without the features the rule needs, a superpoint out of range, an empty region.
    #[error("INVALID_ARGUMENT: {0}")]
    InvalidArgument(String),
    /// The scene is unknown to the scorer (`NOT_FOUND`).
    #[error("NOT_FOUND: {0}")]
    NotFound(String),
    /// The scorer lacks something it was not started with (`FAILED_PRECONDITION`), a dataset
    /// to load scenes from, say.
    #[error("FAILED_PRECONDITION: {0}")]
    FailedPrecondition(String),
    /// The scorer refuses the caller's credentials (`UNAUTHENTICATED`).
    #[error("UNAUTHENTICATED: {0}")]
    Unauthenticated(String),
    /// The scorer cannot answer now: unreachable, restarting, overloaded, timed out, or an
    /// internal failure. Worth retrying.
    #[error("{0}")]
    Unavailable(String),
}

impl ScoreError {
    /// Whether retrying the same candidate at the same scorer must fail the same way.
    pub fn is_permanent(&self) -> bool {
        !matches!(self, ScoreError::Unavailable(_))
    }

    /// The gRPC code name of the error's class (`UNAVAILABLE` for every transient one).
    pub fn code(&self) -> &'static str {
        match self {
            ScoreError::InvalidArgument(_) => "INVALID_ARGUMENT",
            ScoreError::NotFound(_) => "NOT_FOUND",
            ScoreError::FailedPrecondition(_) => "FAILED_PRECONDITION",
            ScoreError::Unauthenticated(_) => "UNAUTHENTICATED",
            ScoreError::Unavailable(_) => "UNAVAILABLE",
        }
    }

    /// The message without the code.
    pub fn message(&self) -> &str {
        match self {
            ScoreError::InvalidArgument(m)
            | ScoreError::NotFound(m)
            | ScoreError::FailedPrecondition(m)
            | ScoreError::Unauthenticated(m)
            | ScoreError::Unavailable(m) => m,
        }
    }

    /// The same class of error with `context` before the message.
    pub fn context(self, context: impl std::fmt::Display) -> Self {
        let wrap = |m: String| format!("{context}: {m}");
        match self {
            ScoreError::InvalidArgument(m) => ScoreError::InvalidArgument(wrap(m)),
            ScoreError::NotFound(m) => ScoreError::NotFound(wrap(m)),
            ScoreError::FailedPrecondition(m) => ScoreError::FailedPrecondition(wrap(m)),
            ScoreError::Unauthenticated(m) => ScoreError::Unauthenticated(wrap(m)),
            ScoreError::Unavailable(m) => ScoreError::Unavailable(wrap(m)),
        }
    }
}

impl From<crate::Error> for ScoreError {
    /// The scorer's class of a scoring core error; an internal failure is worth retrying.
    fn from(e: crate::Error) -> Self {
        use crate::Error as E;
        match e {
            E::InvalidArgument(m) => ScoreError::InvalidArgument(m),
            E::NotFound(m) => ScoreError::NotFound(m),
            E::FailedPrecondition(m) => ScoreError::FailedPrecondition(m),
            other @ E::Internal(_) => ScoreError::Unavailable(other.to_string()),
        }
    }
}

/// Scores batches of candidates; one verdict (or the reason there is none) per candidate, in
/// order.
pub trait RewardScorer: Send + Sync {
    /// Scores `candidates`, each against its scene's bank at the scorer.
    fn score(&self, candidates: &[Candidate]) -> Vec<Result<RewardVerdict, ScoreError>> {
        self.score_with_banks(candidates, &[])
    }

    /// Scores `candidates`; those of a scene in `banks` against the bank brought for it
    /// ([`SceneBank`]: the caller's pseudo-label store), which changes no bank at the scorer.
    fn score_with_banks(
        &self,
        candidates: &[Candidate],
        banks: &[SceneBank],
    ) -> Vec<Result<RewardVerdict, ScoreError>>;

    /// The seconds the scoring behind this scorer spent by phase on its calls since the last
    /// take (all zero where it is not measured).
    fn take_phases(&self) -> ScorePhases {
        ScorePhases::default()
    }
}

/// The scoring core in process (`foundobj train --single-process`, `segment --reward`).
impl RewardScorer for ScoringCore {
    fn score_with_banks(
        &self,
        candidates: &[Candidate],
        banks: &[SceneBank],
    ) -> Vec<Result<RewardVerdict, ScoreError>> {
        self.score_with_banks_recorded(candidates, banks)
            .into_iter()
            .map(|r| r.map(|s| RewardVerdict::of(&s)).map_err(ScoreError::from))
            .collect()
    }

    fn take_phases(&self) -> ScorePhases {
        ScoringCore::take_phases(self)
    }
}

/// A scorer that brings `banks` with every call (a rollout task's banks, fed from the
/// learner's pseudo-label store), so that code written against [`RewardScorer::score`] is
/// judged against them.
pub struct WithBanks<'a> {
    /// The scorer.
    pub inner: &'a dyn RewardScorer,
    /// The banks brought with every call.
    pub banks: &'a [SceneBank],
}

impl RewardScorer for WithBanks<'_> {
    fn score_with_banks(
        &self,
        candidates: &[Candidate],
        banks: &[SceneBank],
    ) -> Vec<Result<RewardVerdict, ScoreError>> {
        if banks.is_empty() {
            return self.inner.score_with_banks(candidates, self.banks);
        }
        let all: Vec<SceneBank> = banks.iter().chain(self.banks).cloned().collect();
        self.inner.score_with_banks(candidates, &all)
    }

    fn take_phases(&self) -> ScorePhases {
        self.inner.take_phases()
    }
}
