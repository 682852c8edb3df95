//! The rollout memories (REFERENCE §2.5–§2.6): seed transitions and merge transitions, each
//! with its GAE advantage and value target, advantages normalised per memory.

use foundobj_agent::{PreparedScene, Trajectory};

use crate::gae::{gae, normalise};
use crate::ppo::PpoConfig;

/// One seed transition.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedSample {
    /// Scene index in the batch.
    pub scene: usize,
    /// The superpoints the seed policy scored.
    pub candidates: Vec<u32>,
    /// The chosen index into `candidates`.
    pub action: usize,
    /// Log-probability at rollout time.
    pub old_log_prob: f32,
    /// Value at rollout time.
    pub old_value: f32,
    /// Advantage (normalised when configured).
    pub advantage: f32,
    /// Value target.
    pub target: f32,
}

/// One merge transition.
#[derive(Debug, Clone, PartialEq)]
pub struct MergeSample {
    /// Scene index in the batch.
    pub scene: usize,
    /// The region before the step.
    pub region: Vec<u32>,
    /// Weights of the region token (see [`PreparedScene::region_weights`]).
    pub weights: Vec<f32>,
    /// The neighbour slots.
    pub neighbours: Vec<u32>,
    /// Actions of the region token and every slot.
    pub actions: Vec<bool>,
    /// Log-probabilities of `actions` at rollout time.
    pub old_log_probs: Vec<f32>,
    /// Value at rollout time.
    pub old_value: f32,
    /// Advantage (normalised when configured).
    pub advantage: f32,
    /// Value target.
    pub target: f32,
}

/// Both memories of one rollout.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Memories {
    /// Seed transitions.
    pub seed: Vec<SeedSample>,
    /// Merge transitions.
    pub merge: Vec<MergeSample>,
}

impl Memories {
    /// Runs GAE over every trajectory and fills the memories; advantages are normalised per
    /// memory when `config.normalise_advantages`.
    pub fn from_trajectories(
        trajectories: &[Trajectory],
        scenes: &[PreparedScene],
        config: &PpoConfig,
    ) -> Self {
        let mut memories = Memories::default();
        for t in trajectories {
            let g = gae(
                &t.rewards,
                &t.values(),
                &t.dones,
                config.gamma,
                config.lambda,
            );
            memories.seed.push(SeedSample {
                scene: t.scene,
                candidates: t.seed.candidates.clone(),
                action: t.seed.action,
                old_log_prob: t.seed.log_prob,
                old_value: t.seed.value,
                advantage: g.advantages[0],
                target: g.targets[0],
            });
            for (i, m) in t.merges.iter().enumerate() {
                memories.merge.push(MergeSample {
                    scene: t.scene,
                    region: m.region.clone(),
                    weights: scenes[t.scene].region_weights(&m.region),
                    neighbours: m.neighbours.clone(),
                    actions: m.actions.clone(),
                    old_log_probs: m.log_probs.clone(),
                    old_value: m.value,
                    advantage: g.advantages[i + 1],
                    target: g.targets[i + 1],
                });
            }
        }
        if config.normalise_advantages {
            memories.normalise(config.advantage_eps);
        }
        memories
    }

    /// Normalises the advantages of each memory separately.
    pub fn normalise(&mut self, eps: f32) {
        let mut a: Vec<f32> = self.seed.iter().map(|s| s.advantage).collect();
        normalise(&mut a, eps);
        for (s, v) in self.seed.iter_mut().zip(a) {
            s.advantage = v;
        }
        let mut a: Vec<f32> = self.merge.iter().map(|s| s.advantage).collect();
        normalise(&mut a, eps);
        for (s, v) in self.merge.iter_mut().zip(a) {
            s.advantage = v;
        }
    }

    /// Whether both memories are empty.
    pub fn is_empty(&self) -> bool {
        self.seed.is_empty() && self.merge.is_empty()
    }
}
