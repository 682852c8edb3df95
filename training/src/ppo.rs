//! The PPO objective (REFERENCE §2.7): clipped surrogate on the concatenated seed and merge
//! transitions, critic `critic_coef · mean((V − target)²)` (optionally value-clipped),
//! minus `entropy_coef ·` the entropy bonus.

use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// PPO hyper-parameters; defaults are the reference's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Discount γ (0.9).
    pub gamma: f32,
    /// GAE λ (0.9).
    pub lambda: f32,
    /// Surrogate clip ε (0.2).
    pub clip: f64,
    /// Critic factor (0.5).
    pub critic_coef: f64,
    /// Entropy coefficient (0.1).
    pub entropy_coef: f64,
    /// Normalise advantages per memory (true).
    pub normalise_advantages: bool,
    /// Epsilon added to the advantage standard deviation (1e-8).
    pub advantage_eps: f32,
    /// AdamW learning rate (1e-4).
    pub learning_rate: f64,
    /// AdamW weight decay (0.01, PyTorch's default).
    pub weight_decay: f64,
    /// Passes over the rollout's memories (1).
    pub epochs: usize,
    /// Gradient steps per epoch (1: the reference's single minibatch step).
    pub minibatches: usize,
    /// Transitions drawn from each memory (seed, merge) per minibatch (100).
    pub minibatch_size: usize,
    /// Clip the gradient norm to this (off).
    pub max_grad_norm: Option<f64>,
    /// Clip value updates to ±this around the old values (off; the reference's eps is 0.1).
    pub value_clip: Option<f64>,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            gamma: 0.9,
            lambda: 0.9,
            clip: 0.2,
            critic_coef: 0.5,
            entropy_coef: 0.1,
            normalise_advantages: true,
            advantage_eps: 1e-8,
            learning_rate: 1e-4,
            weight_decay: 0.01,
            epochs: 1,
            minibatches: 1,
            minibatch_size: 100,
            max_grad_norm: None,
            value_clip: None,
        }
    }
}

/// The inputs of one PPO loss evaluation, all `[N]` except `entropy` (a scalar).
#[derive(Debug)]
pub struct PpoBatch<'a> {
    /// `log π_new(a|s) − log π_old(a|s)` per transition.
    pub log_ratio: &'a Tensor,
    /// Advantages (normalised or not, as the caller decided).
    pub advantages: &'a Tensor,
    /// New value estimates.
    pub values: &'a Tensor,
    /// Values at rollout time (for value clipping).
    pub old_values: &'a Tensor,
    /// Value targets.
    pub targets: &'a Tensor,
    /// The entropy bonus (mean entropy of the new distributions).
    pub entropy: &'a Tensor,
}

/// The loss and its parts.
#[derive(Debug)]
pub struct PpoLoss {
    /// `clip + critic_coef·critic − entropy_coef·entropy`.
    pub total: Tensor,
    /// The clipped surrogate loss `−mean(min(ρA, clip(ρ)A))`.
    pub surrogate: f64,
    /// `mean((V − target)²)` (value-clipped when enabled).
    pub critic: f64,
    /// The entropy bonus.
    pub entropy: f64,
    /// Fraction of transitions whose ratio was clipped.
    pub clip_fraction: f64,
    /// Mean approximate KL `mean((ρ − 1) − log ρ)`.
    pub approx_kl: f64,
}

/// The PPO loss of `batch` under `config`.
pub fn ppo_loss(batch: &PpoBatch<'_>, config: &PpoConfig) -> PpoLoss {
    let ratio = batch.log_ratio.exp();
    let unclipped = &ratio * batch.advantages;
    let clipped = ratio.clamp(1.0 - config.clip, 1.0 + config.clip) * batch.advantages;
    let surrogate = -unclipped.minimum(&clipped).mean(Kind::Float);
    let critic = match config.value_clip {
        None => (batch.values - batch.targets).square().mean(Kind::Float),
        Some(eps) => {
            let v_clipped = batch.old_values + (batch.values - batch.old_values).clamp(-eps, eps);
            (batch.values - batch.targets)
                .square()
                .maximum(&(v_clipped - batch.targets).square())
                .mean(Kind::Float)
        }
    };
    let total = &surrogate + config.critic_coef * &critic - config.entropy_coef * batch.entropy;
    let clip_fraction = tch::no_grad(|| {
        (&ratio - 1.0)
            .abs()
            .gt(config.clip)
            .to_kind(Kind::Float)
            .mean(Kind::Float)
            .double_value(&[])
    });
    let approx_kl = tch::no_grad(|| {
        ((&ratio - 1.0) - batch.log_ratio)
            .mean(Kind::Float)
            .double_value(&[])
    });
    PpoLoss {
        surrogate: surrogate.double_value(&[]),
        critic: critic.double_value(&[]),
        entropy: batch.entropy.double_value(&[]),
        total,
        clip_fraction,
        approx_kl,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    fn t(v: &[f32]) -> Tensor {
        Tensor::from_slice(v)
    }

    #[test]
    fn the_surrogate_is_flat_beyond_the_clip_in_the_advantages_direction() {
        // ρ = e^{0.5} ≈ 1.65 > 1.2 with A > 0: no gradient (the clip holds it);
        // with A < 0 the unclipped term is the minimum and the gradient flows.
        let config = PpoConfig::default();
        for (adv, expect_grad) in [(1.0f32, false), (-1.0, true)] {
            let lr = Tensor::from_slice(&[0.5f32]).set_requires_grad(true);
            let a = t(&[adv]);
            let v = t(&[0.0]);
            let e = Tensor::zeros([], (Kind::Float, Device::Cpu));
            let loss = ppo_loss(
                &PpoBatch {
                    log_ratio: &lr,
                    advantages: &a,
                    values: &v,
                    old_values: &v,
                    targets: &v,
                    entropy: &e,
                },
                &config,
            );
            loss.total.backward();
            let g = lr.grad().double_value(&[0]);
            assert_eq!(g.abs() > 1e-9, expect_grad, "adv {adv}: grad {g}");
            let expect = if adv > 0.0 { -1.2 } else { 0.5f64.exp() };
            assert!((loss.surrogate - expect).abs() < 1e-5, "{}", loss.surrogate);
            assert_eq!(loss.clip_fraction, 1.0);
        }
    }

    #[test]
    fn critic_and_entropy_terms_have_their_coefficients() {
        let zero = t(&[0.0, 0.0]);
        let v = t(&[1.0, 3.0]);
        let target = t(&[0.0, 1.0]);
        let e = Tensor::from(0.7f32);
        let config = PpoConfig::default();
        let loss = ppo_loss(
            &PpoBatch {
                log_ratio: &zero,
                advantages: &zero,
                values: &v,
                old_values: &v,
                targets: &target,
                entropy: &e,
            },
            &config,
        );
        // critic = mean(1, 4) = 2.5 → 0.5·2.5 − 0.1·0.7.
        assert!((loss.critic - 2.5).abs() < 1e-6);
        assert!((loss.total.double_value(&[]) - (1.25 - 0.07)).abs() < 1e-6);
        // Value clipping: old 0, new 1 and 3, eps 0.1 → clipped values 0.1, 0.1;
        // max((1−0)², (0.1−0)²) = 1, max((3−1)², (0.1−1)²) = 4.
        let old = t(&[0.0, 0.0]);
        let clipped = ppo_loss(
            &PpoBatch {
                log_ratio: &zero,
                advantages: &zero,
                values: &v,
                old_values: &old,
                targets: &target,
                entropy: &e,
            },
            &PpoConfig {
                value_clip: Some(0.1),
                ..config
            },
        );
        assert!((clipped.critic - 2.5).abs() < 1e-6);
        let far = t(&[5.0, 5.0]);
        let clipped = ppo_loss(
            &PpoBatch {
                log_ratio: &zero,
                advantages: &zero,
                values: &v,
                old_values: &old,
                targets: &far,
                entropy: &e,
            },
            &PpoConfig {
                value_clip: Some(0.1),
                ..config
            },
        );
        // max((1−5)², (0.1−5)²) = 24.01, max((3−5)², (0.1−5)²) = 24.01.
        assert!((clipped.critic - 24.01).abs() < 1e-4, "{}", clipped.critic);
    }
}
