//! The optimisation step (REFERENCE §2.7): states are rebuilt from freshly computed (with
//! gradient) superpoint features at the stored indices, so the PPO gradient reaches the
//! backbone; seed and merge transitions share one clipped surrogate.

use foundobj_agent::rollout::{gather, region_token};
use foundobj_models::optim::Optimiser;
use foundobj_models::policy::{
    PolicyNet, bernoulli_entropy, bernoulli_log_prob, categorical_entropy, categorical_log_prob,
};
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use tch::{Kind, Tensor};

use crate::memory::{Memories, MergeSample, SeedSample};
use crate::ppo::{PpoBatch, PpoConfig, ppo_loss};

/// Means over the gradient steps of one update.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    /// Gradient steps taken.
    pub steps: usize,
    /// Total loss (PPO plus any auxiliary loss).
    pub loss: f64,
    /// Clipped surrogate.
    pub surrogate: f64,
    /// Critic MSE.
    pub critic: f64,
    /// Mean categorical entropy of the seed policy.
    pub entropy_seed: f64,
    /// Mean Bernoulli entropy of the merge policy's neighbour tokens.
    pub entropy_merge: f64,
    /// Fraction of clipped ratios.
    pub clip_fraction: f64,
    /// Approximate KL between old and new policies.
    pub approx_kl: f64,
    /// Auxiliary loss (0 when none).
    pub auxiliary: f64,
}

/// Rebuilds the per-scene features with gradient for one gradient step, and optionally adds
/// an auxiliary loss on them.
pub trait FeatureSource {
    /// `[K_s, d]` features of every scene of the batch.
    fn features(&mut self) -> Vec<Tensor>;
    /// An auxiliary loss on `features` (already weighted), if any.
    fn auxiliary_loss(&mut self, features: &[Tensor]) -> Option<Tensor>;
}

/// Runs `config.epochs × config.minibatches` PPO steps on `memories`.
pub fn ppo_update(
    policy: &PolicyNet,
    optimiser: &mut dyn Optimiser,
    memories: &Memories,
    source: &mut dyn FeatureSource,
    config: &PpoConfig,
    rng: &mut ChaCha8Rng,
) -> UpdateStats {
    let mut stats = UpdateStats::default();
    if memories.is_empty() {
        return stats;
    }
    let size = config.minibatch_size.max(1);
    for _ in 0..config.epochs {
        let mut seed_order: Vec<usize> = (0..memories.seed.len()).collect();
        let mut merge_order: Vec<usize> = (0..memories.merge.len()).collect();
        seed_order.shuffle(rng);
        merge_order.shuffle(rng);
        for step in 0..config.minibatches {
            let pick = |order: &[usize]| -> Vec<usize> {
                if order.is_empty() {
                    return Vec::new();
                }
                let n = size.min(order.len());
                (0..n)
                    .map(|i| order[(step * n + i) % order.len()])
                    .collect()
            };
            let seeds: Vec<&SeedSample> = pick(&seed_order)
                .into_iter()
                .map(|i| &memories.seed[i])
                .collect();
            let merges: Vec<&MergeSample> = pick(&merge_order)
                .into_iter()
                .map(|i| &memories.merge[i])
                .collect();
            let s = step_once(policy, optimiser, &seeds, &merges, source, config);
            stats.steps += 1;
            stats.loss += s.loss;
            stats.surrogate += s.surrogate;
            stats.critic += s.critic;
            stats.entropy_seed += s.entropy_seed;
            stats.entropy_merge += s.entropy_merge;
            stats.clip_fraction += s.clip_fraction;
            stats.approx_kl += s.approx_kl;
            stats.auxiliary += s.auxiliary;
        }
    }
    let n = stats.steps.max(1) as f64;
    stats.loss /= n;
    stats.surrogate /= n;
    stats.critic /= n;
    stats.entropy_seed /= n;
    stats.entropy_merge /= n;
    stats.clip_fraction /= n;
    stats.approx_kl /= n;
    stats.auxiliary /= n;
    stats
}

fn floats(values: impl Iterator<Item = f32>) -> Tensor {
    Tensor::from_slice(&values.collect::<Vec<f32>>())
}

fn step_once(
    policy: &PolicyNet,
    optimiser: &mut dyn Optimiser,
    seeds: &[&SeedSample],
    merges: &[&MergeSample],
    source: &mut dyn FeatureSource,
    config: &PpoConfig,
) -> UpdateStats {
    let features = source.features();
    let device = features[0].device();
    let mut log_ratio = Vec::new();
    let mut values = Vec::new();
    let mut entropy = Tensor::zeros([], (Kind::Float, device));
    let mut stats = UpdateStats::default();
    let mut old_values = Vec::new();
    let mut advantages = Vec::new();
    let mut targets = Vec::new();
    if !seeds.is_empty() {
        let tokens: Vec<Tensor> = seeds
            .iter()
            .map(|s| gather(&features[s.scene], &s.candidates))
            .collect();
        let out = policy.seed(&Tensor::stack(&tokens, 0));
        let actions =
            Tensor::from_slice(&seeds.iter().map(|s| s.action as i64).collect::<Vec<_>>())
                .to_device(device);
        let old = floats(seeds.iter().map(|s| s.old_log_prob)).to_device(device);
        log_ratio.push(categorical_log_prob(&out.logits, &actions) - old);
        values.push(out.value);
        let h = categorical_entropy(&out.logits).mean(Kind::Float);
        stats.entropy_seed = h.double_value(&[]);
        entropy += h;
        old_values.extend(seeds.iter().map(|s| s.old_value));
        advantages.extend(seeds.iter().map(|s| s.advantage));
        targets.extend(seeds.iter().map(|s| s.target));
    }
    if !merges.is_empty() {
        let tokens: Vec<Tensor> = merges
            .iter()
            .map(|m| {
                let f = &features[m.scene];
                let region = region_token(f, &m.region, &m.weights);
                Tensor::cat(&[region.unsqueeze(0), gather(f, &m.neighbours)], 0)
            })
            .collect();
        let out = policy.merge(&Tensor::stack(&tokens, 0));
        let t = out.logits.size()[1];
        let actions = floats(
            merges
                .iter()
                .flat_map(|m| m.actions.iter().map(|&a| if a { 1.0 } else { 0.0 })),
        )
        .view([merges.len() as i64, t])
        .to_device(device);
        let old = floats(merges.iter().flat_map(|m| m.old_log_probs.iter().copied()))
            .view([merges.len() as i64, t])
            .to_device(device);
        // Token 0 (the region) is excluded from the ratio and the entropy.
        let new_lp = bernoulli_log_prob(&out.logits, &actions).narrow(1, 1, t - 1);
        log_ratio.push((new_lp - old.narrow(1, 1, t - 1)).sum_dim_intlist(1, false, Kind::Float));
        values.push(out.value);
        let h = bernoulli_entropy(&out.logits.narrow(1, 1, t - 1)).mean(Kind::Float);
        stats.entropy_merge = h.double_value(&[]);
        entropy += h;
        old_values.extend(merges.iter().map(|m| m.old_value));
        advantages.extend(merges.iter().map(|m| m.advantage));
        targets.extend(merges.iter().map(|m| m.target));
    }
    let log_ratio = Tensor::cat(&log_ratio, 0);
    let values = Tensor::cat(&values, 0);
    let old_values = Tensor::from_slice(&old_values).to_device(device);
    let advantages = Tensor::from_slice(&advantages).to_device(device);
    let targets = Tensor::from_slice(&targets).to_device(device);
    let loss = ppo_loss(
        &PpoBatch {
            log_ratio: &log_ratio,
            advantages: &advantages,
            values: &values,
            old_values: &old_values,
            targets: &targets,
            entropy: &entropy,
        },
        config,
    );
    let mut total = loss.total;
    if let Some(aux) = source.auxiliary_loss(&features) {
        stats.auxiliary = aux.double_value(&[]);
        total += aux;
    }
    stats.loss = total.double_value(&[]);
    optimiser.zero_grad();
    total.backward();
    optimiser.step(config.max_grad_norm);
    stats.surrogate = loss.surrogate;
    stats.critic = loss.critic;
    stats.clip_fraction = loss.clip_fraction;
    stats.approx_kl = loss.approx_kl;
    stats
}
