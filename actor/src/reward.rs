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

/// Scores batches of candidates; one verdict (or a refusal, as text) per candidate, in order.
pub trait RewardScorer: Send + Sync {
    /// Scores `candidates`.
    fn score(&self, candidates: &[Candidate]) -> Vec<Result<RewardVerdict, String>>;
}
