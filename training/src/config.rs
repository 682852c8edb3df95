//! The training configuration (`[train]` of a run's config.toml), and what it selects: the
//! training scenes, the per-iteration seeds.

use foundobj_agent::augment::AugmentConfig;
use foundobj_agent::{PrepareConfig, RolloutConfig};
use foundobj_core::ncut::NcutConfig;
use foundobj_models::backbone::BackboneConfig;
use foundobj_models::device::{DeviceError, DeviceSpec, ResolveDevice};
use foundobj_models::policy::PolicyConfig;
use serde::{Deserialize, Serialize};

use crate::auxiliary::AuxConfig;
use crate::error::{Result, TrainingError};
use crate::ppo::PpoConfig;
use foundobj_store::pseudo::PseudoConfig;
pub use foundobj_store::training_scenes;

/// Everything a training run is configured with; defaults are the reference's where it has
/// one. Serialised as the run's `config.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Seed of every random draw (0).
    pub seed: u64,
    /// Training iterations (1000).
    pub iterations: u64,
    /// Scenes per iteration (5).
    pub scenes_per_batch: usize,
    /// Train on this split of the dataset; empty = every scene (the default: pseudo labels
    /// are made for every scene the run is given).
    pub split: String,
    /// Save a checkpoint every this many iterations (10; the final one is always saved).
    pub checkpoint_every: u64,
    /// Evaluate the pseudo masks against `gt/` after iteration 1, every this many iterations
    /// and at the end (0 = only at the end). Evaluation never feeds back into training.
    pub eval_every: u64,
    /// Measure the reward against `gt/` every iteration (precision and recall of the accepted
    /// regions per path, `metrics.csv`'s `reward_*`, `accepted_*` and `precision50_*`
    /// columns; [`crate::diagnostics`]). Evaluation only: it never feeds back into training.
    pub diagnostics: bool,
    /// Stop after this much training time, seconds (0 = no limit; `iterations` still caps).
    pub max_seconds: f64,
    /// libtorch intra-op threads (0 = libtorch's default).
    pub threads: usize,
    /// How many iterations the rollouts may run ahead of the updates (1: the tasks of
    /// iteration i + 1 are rolled out while iteration i is optimised, with the policy before
    /// that update). 0 makes every rollout use the newest policy.
    pub max_policy_lag: u64,
    /// `cpu`, `cuda`, `cuda:N` or `auto`.
    pub device: String,
    /// Scene preparation and augmentation.
    pub prepare: PrepareConfig,
    /// Rollouts.
    pub rollout: RolloutConfig,
    /// Policy sizes.
    pub policy: PolicyConfig,
    /// Backbone sizes.
    pub backbone: BackboneConfig,
    /// PPO.
    pub ppo: PpoConfig,
    /// Pseudo-label store rules.
    pub pseudo: PseudoConfig,
    /// NCut masks used for deduplication (REFERENCE §5).
    pub ncut: NcutConfig,
    /// Auxiliary pseudo-label loss on the backbone.
    pub aux: AuxConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            seed: 0,
            iterations: 1000,
            scenes_per_batch: 5,
            split: String::new(),
            checkpoint_every: 10,
            eval_every: 0,
            diagnostics: true,
            max_seconds: 0.0,
            threads: 0,
            max_policy_lag: 1,
            device: "cpu".into(),
            prepare: PrepareConfig {
                augment: AugmentConfig::default(),
                ..PrepareConfig::default()
            },
            rollout: RolloutConfig::default(),
            policy: PolicyConfig::default(),
            backbone: BackboneConfig::default(),
            ppo: PpoConfig::default(),
            pseudo: PseudoConfig::default(),
            ncut: NcutConfig::default(),
            aux: AuxConfig::default(),
        }
    }
}

impl TrainConfig {
    /// Applies `threads` to libtorch (when set) and resolves `device` on this machine.
    pub fn compute_device(&self) -> Result<tch::Device> {
        foundobj_models::device::set_compute_threads(self.threads);
        self.device
            .parse::<DeviceSpec>()
            .map_err(DeviceError::from)
            .and_then(DeviceSpec::resolve)
            .map_err(|e| TrainingError::Config(format!("device: {e}")))
    }

    /// Checks what the networks and the loop need.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(TrainingError::Config(format!("train config: {m}")));
        if self.scenes_per_batch == 0 {
            return bad("scenes_per_batch must be ≥ 1".into());
        }
        if self.backbone.dim != self.policy.dim {
            return bad(format!(
                "backbone.dim {} differs from policy.dim {}",
                self.backbone.dim, self.policy.dim
            ));
        }
        if self.policy.heads <= 0 || self.policy.dim % self.policy.heads != 0 {
            return bad(format!(
                "policy.dim {} is not divisible by policy.heads {}",
                self.policy.dim, self.policy.heads
            ));
        }
        if self.policy.seed_candidates <= 0 || self.policy.merge_neighbours <= 0 {
            return bad("policy.seed_candidates and policy.merge_neighbours must be ≥ 1".into());
        }
        if self.rollout.max_steps == 0 {
            return bad("rollout.max_steps must be ≥ 1".into());
        }
        if self.ppo.minibatch_size == 0 {
            return bad("ppo.minibatch_size must be ≥ 1".into());
        }
        if self.aux.temperature.is_nan() || self.aux.temperature <= 0.0 {
            return bad("aux.temperature must be > 0".into());
        }
        self.device
            .parse::<DeviceSpec>()
            .map_err(|e| TrainingError::Config(format!("train config: device: {e}")))?;
        Ok(())
    }
}

/// splitmix64 of `a` and `b`: independent seeds per iteration and scene.
pub fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
