//! What the rollout asks of a reward scorer: is this superpoint region of this scene an
//! object? The scorer (the reward server's scoring core, in process or over a transport)
//! combines the semantic cut-cost test and the geometric centre-field test (REFERENCE §3, §4).

/// One candidate region.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Candidate {
    /// Scene id.
    pub scene: String,
    /// Superpoints of the region, ascending and distinct.
    pub superpoints: Vec<u32>,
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
        match (self.semantic_ok, self.geometric_ok) {
            (true, true) => Some(10.0 * (1.0 - self.cost) * self.s3d),
            (true, false) => Some(1.0 - self.cost),
            (false, true) => Some(self.s3d),
            (false, false) => None,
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

/// Scores batches of candidates; one verdict (or the reason there is none) per candidate, in
/// order.
pub trait RewardScorer: Send + Sync {
    /// Scores `candidates`.
    fn score(&self, candidates: &[Candidate]) -> Vec<Result<RewardVerdict, ScoreError>>;
}
