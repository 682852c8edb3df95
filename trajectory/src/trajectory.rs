//! Compact trajectory records (REFERENCE §2.5): superpoint indices, actions, old log-probs,
//! values, rewards and dones — everything the learner needs to recompute the states from fresh
//! features and take a PPO step.

use foundobj_scoring::RewardVerdict;

/// The seed step (t = 0).
#[derive(Debug, Clone, PartialEq)]
pub struct SeedStep {
    /// The superpoints the seed policy scored (with duplicates when the environment is small).
    pub candidates: Vec<u32>,
    /// Index into `candidates` of the chosen seed.
    pub action: usize,
    /// Old log-probability of `action`.
    pub log_prob: f32,
    /// Old value estimate.
    pub value: f32,
}

/// One merge step (t ≥ 1).
#[derive(Debug, Clone, PartialEq)]
pub struct MergeStep {
    /// The region before the step, ascending.
    pub region: Vec<u32>,
    /// The sampled neighbour slots (with duplicates when the frontier is small).
    pub neighbours: Vec<u32>,
    /// Sampled Bernoulli actions for the region token (ignored) and every neighbour slot.
    pub actions: Vec<bool>,
    /// Old log-probabilities of `actions`, one per token.
    pub log_probs: Vec<f32>,
    /// Old value estimate.
    pub value: f32,
}

/// One trajectory: a seed step, then up to `max_steps − 1` merge steps.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Index of the scene in the rollout's batch.
    pub scene: usize,
    /// The anchor superpoint the environment was centred on.
    pub anchor: u32,
    /// The seed step.
    pub seed: SeedStep,
    /// The merge steps, in order.
    pub merges: Vec<MergeStep>,
    /// Reward of every step (seed first).
    pub rewards: Vec<f32>,
    /// Done flag of every step (the last one is always true).
    pub dones: Vec<bool>,
    /// The region at the end.
    pub region: Vec<u32>,
    /// The verdict on the last scored region (`None` when no merge step ran).
    pub verdict: Option<RewardVerdict>,
    /// Whether any scored region passed the rule at the semantic default threshold
    /// ([`RewardVerdict::success_at_default`]). In the official variant a trajectory that
    /// succeeds did so too (a full bank's bar is never above the default), and one that
    /// fails against a tightened bank may still have.
    pub success_at_default: bool,
}

impl Trajectory {
    /// Steps taken (seed step included).
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Always false: a trajectory has at least its seed step.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Whether the trajectory ended on a rewarded region.
    pub fn success(&self) -> bool {
        self.verdict.is_some_and(|v| v.success())
    }

    /// Values of every step (seed first).
    pub fn values(&self) -> Vec<f32> {
        std::iter::once(self.seed.value)
            .chain(self.merges.iter().map(|m| m.value))
            .collect()
    }
}

/// The result of one rollout over a batch of scenes.
#[derive(Debug, Clone, Default)]
pub struct RolloutBatch {
    /// The kept trajectories.
    pub trajectories: Vec<Trajectory>,
    /// Trajectories sampled before failed ones were dropped.
    pub sampled: usize,
    /// Anchors skipped because their environment was too small.
    pub skipped: usize,
    /// Candidates sent to the scorer.
    pub candidates_scored: usize,
    /// Successful trajectories among the sampled ones (before dropping).
    pub successes: usize,
    /// Sampled trajectories (before dropping) that reached a region the rule accepts at the
    /// semantic default threshold: the success rate a fixed bar would give, which — unlike
    /// `successes` — does not fall as the banks fill with ever lower costs.
    pub successes_at_default: usize,
    /// Mean length of the sampled trajectories (before dropping).
    pub mean_length: f64,
    /// Mean undiscounted return of the sampled trajectories (before dropping).
    pub mean_return: f64,
}
