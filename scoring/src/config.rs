//! The scoring configuration: the reference constants (REFERENCE §3.1, §3.4, §4, §4.4, §7) as
//! serde fields.

use foundobj_core::cutcost::CutCostConfig;
use foundobj_core::field_verdict::VerifyParams;
use foundobj_core::superpoint_stats::PossibleFilter;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// How the two rewards combine into success (REFERENCE §4.4; the others are ablations).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RewardRule {
    /// Success if either reward fires (the reference).
    Or,
    /// Success only if both fire.
    And,
    /// Only the geometric centre-field reward counts (the semantic path does not run).
    GeometricOnly,
    /// Only the semantic cut-cost reward counts (the geometric path does not run).
    SemanticOnly,
}

impl RewardRule {
    /// Whether the geometric path runs under this rule.
    pub fn uses_geometric(self) -> bool {
        !matches!(self, RewardRule::SemanticOnly)
    }

    /// Whether the semantic path runs under this rule.
    pub fn uses_semantic(self) -> bool {
        !matches!(self, RewardRule::GeometricOnly)
    }

    /// Combines the verdicts of the paths that ran (`None` = did not run).
    pub fn combine(self, geometric: Option<bool>, semantic: Option<bool>) -> bool {
        let g = geometric.unwrap_or(false);
        let s = semantic.unwrap_or(false);
        match self {
            RewardRule::Or => g || s,
            RewardRule::And => g && s,
            RewardRule::GeometricOnly => g,
            RewardRule::SemanticOnly => s,
        }
    }
}

impl std::fmt::Display for RewardRule {
    /// The name [`RewardRule::from_str`](std::str::FromStr) reads back.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RewardRule::Or => "or",
            RewardRule::And => "and",
            RewardRule::GeometricOnly => "geometric-only",
            RewardRule::SemanticOnly => "semantic-only",
        })
    }
}

impl RewardRule {
    /// Every rule's name, as flags and files spell it.
    pub const NAMES: [&'static str; 4] = ["or", "and", "geometric-only", "semantic-only"];
}

impl std::str::FromStr for RewardRule {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "or" => Ok(RewardRule::Or),
            "and" => Ok(RewardRule::And),
            "geometric-only" => Ok(RewardRule::GeometricOnly),
            "semantic-only" => Ok(RewardRule::SemanticOnly),
            other => Err(Error::invalid(format!(
                "unknown reward rule {other:?} (expected or, and, geometric-only, semantic-only)"
            ))),
        }
    }
}

/// The eligibility gates shared by both rewards (REFERENCE §3.1), measured on the voxel grid
/// of the candidate's possible superpoints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EligibilityConfig {
    /// Voxel edge, metres (0.02, the training grid).
    pub voxel: f32,
    /// Which superpoints count (the agent's filter, REFERENCE §2.2: 0.2 / 1.8 m, 10 / 10).
    pub possible: PossibleFilter,
    /// The candidate needs more voxels than this (100).
    pub min_voxels_exclusive: u32,
    /// … and fewer than this (8000).
    pub max_voxels_exclusive: u32,
    /// The centre field additionally needs fewer voxels than this (6000).
    pub center_field_max_voxels_exclusive: u32,
    /// At least this many possible superpoints (3).
    pub min_superpoints: u32,
    /// max(bbox x, bbox y) must be above this, metres (0.4) …
    pub min_extent_xy_exclusive: f32,
    /// … and below this, metres (3.5).
    pub max_extent_xy_exclusive: f32,
    /// bbox z must be below this, metres (2.5).
    pub max_extent_z_exclusive: f32,
}

impl Default for EligibilityConfig {
    fn default() -> Self {
        EligibilityConfig {
            voxel: 0.02,
            possible: PossibleFilter::agent(),
            min_voxels_exclusive: 100,
            max_voxels_exclusive: 8000,
            center_field_max_voxels_exclusive: 6000,
            min_superpoints: 3,
            min_extent_xy_exclusive: 0.4,
            max_extent_xy_exclusive: 3.5,
            max_extent_z_exclusive: 2.5,
        }
    }
}

/// Everything the scoring core needs to know. [`Default`] gives the reference behaviour.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScoringConfig {
    /// How the rewards combine (OR).
    pub rule: RewardRule,
    /// Reward of a success (+10).
    pub success_reward: f32,
    /// Reward of a failure (−1).
    pub failure_reward: f32,
    /// The eligibility gates.
    pub eligibility: EligibilityConfig,
    /// The geometric reward's verification thresholds (gate 50 points over 0.1, DBSCAN eps
    /// 0.05, min_samples max(0.3·n, 50), no moved-share check) and the centre field's
    /// forward batch.
    pub verify: VerifyParams,
    /// The semantic reward: affinity, cost and bank (official variant).
    pub cut_cost: CutCostConfig,
    /// Store successful semantic candidates in the scene's bank (official variant; the
    /// paper variant's bank is updated by judging itself). Off = banks are read-only, in both
    /// variants. A request that brings its scene's bank never changes the scene's own.
    pub update_banks: bool,
    /// Largest number of superpoints one candidate may name (a request limit).
    pub max_candidate_superpoints: usize,
    /// Geometric verdicts remembered by scene and superpoint set (65536): the centre field
    /// runs once per distinct candidate, within a call and across calls; the memory is
    /// emptied when full. 0 turns it off.
    pub geometric_cache: usize,
}

impl Default for ScoringConfig {
    fn default() -> Self {
        ScoringConfig {
            rule: RewardRule::Or,
            success_reward: 10.0,
            failure_reward: -1.0,
            eligibility: EligibilityConfig::default(),
            verify: VerifyParams::default(),
            cut_cost: CutCostConfig::default(),
            update_banks: true,
            max_candidate_superpoints: 65_536,
            geometric_cache: 65_536,
        }
    }
}

impl ScoringConfig {
    /// Checks the values (finite rewards, positive voxel, valid cut-cost and verification
    /// configurations).
    pub fn validate(&self) -> Result<()> {
        if !self.success_reward.is_finite() || !self.failure_reward.is_finite() {
            return Err(Error::invalid(format!(
                "scoring config: rewards must be finite (success {}, failure {})",
                self.success_reward, self.failure_reward
            )));
        }
        let v = self.eligibility.voxel;
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::invalid(format!(
                "scoring config: eligibility.voxel {v} must be a positive length"
            )));
        }
        if self.max_candidate_superpoints == 0 {
            return Err(Error::invalid(
                "scoring config: max_candidate_superpoints must be ≥ 1",
            ));
        }
        self.cut_cost.validate()?;
        self.verify
            .validate()
            .map_err(|e| Error::invalid(format!("scoring config: {e}")))?;
        Ok(())
    }
}
