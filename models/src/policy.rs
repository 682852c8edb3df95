//! The agent's seed and merge policies (REFERENCE §2.4), as the official `PPONet`:
//!
//! - shared `point_features_head` (Linear d→d) on every input token;
//! - seed policy: a learnable value token + `seed_candidates` superpoint tokens, ONE pre-norm
//!   attention layer, logits from `Linear → LayerNorm → LeakyReLU → Linear(→1)` on the
//!   superpoint tokens (a categorical over them), value from `Linear(d→1)` on the value token;
//! - merge policy: value token + region token + `merge_neighbours` neighbour tokens, the learned
//!   seed-indicator embedding added (row 0 to the region, row 1 to the neighbours), `merge_layers`
//!   × (attention, feed-forward), logits from `Linear → LeakyReLU → Linear(→1)` on the region and
//!   neighbour tokens (independent Bernoullis), value from the value token.
//!
//! Tokens other than the value token may not attend to it. Neither policy sees positions.

use serde::{Deserialize, Serialize};
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use crate::attention::{AttentionLayer, FeedForwardLayer, linear, value_token_mask};

/// Sizes of the policy network; defaults are the reference's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    /// Token width d (128).
    pub dim: i64,
    /// Attention heads (8).
    pub heads: i64,
    /// Hidden width of the merge policy's feed-forward layers (128).
    pub ffn_hidden: i64,
    /// Attention + feed-forward layers of the merge policy (3).
    pub merge_layers: usize,
    /// Superpoints the seed policy scores (100).
    pub seed_candidates: i64,
    /// Neighbours the merge policy sees (50).
    pub merge_neighbours: i64,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        PolicyConfig {
            dim: 128,
            heads: 8,
            ffn_hidden: 128,
            merge_layers: 3,
            seed_candidates: 100,
            merge_neighbours: 50,
        }
    }
}

/// Logits over tokens and the state value of each batch row.
#[derive(Debug)]
pub struct PolicyOutput {
    /// `[B, tokens]` action logits.
    pub logits: Tensor,
    /// `[B]` state values.
    pub value: Tensor,
}

/// Both policies with their shared input head.
#[derive(Debug)]
pub struct PolicyNet {
    config: PolicyConfig,
    point_features_head: nn::Linear,
    seed_value_token: Tensor,
    seed_attention: AttentionLayer,
    seed_action: nn::Sequential,
    seed_value: nn::Linear,
    value_token: Tensor,
    seed_indicator: Tensor,
    layers: Vec<(AttentionLayer, FeedForwardLayer)>,
    merge_action: nn::Sequential,
    merge_value: nn::Linear,
}

impl PolicyNet {
    /// Creates the network's variables under `p`.
    pub fn new(p: &nn::Path, config: PolicyConfig) -> Self {
        let d = config.dim;
        let token = |name: &str| {
            p.var(
                name,
                &[1, 1, d],
                nn::Init::Randn {
                    mean: 0.0,
                    stdev: 0.02,
                },
            )
        };
        let seed_action = nn::seq()
            .add(linear(p / "step0_action_head" / "0", d, d))
            .add(nn::layer_norm(
                p / "step0_action_head" / "1",
                vec![d],
                Default::default(),
            ))
            .add_fn(|x| x.leaky_relu())
            .add(linear(p / "step0_action_head" / "3", d, 1));
        let merge_action = nn::seq()
            .add(linear(p / "action_head" / "0", d, d))
            .add_fn(|x| x.leaky_relu())
            .add(linear(p / "action_head" / "2", d, 1));
        PolicyNet {
            config,
            point_features_head: linear(p / "point_features_head", d, d),
            seed_value_token: token("step0_value_token"),
            seed_attention: AttentionLayer::new(p / "step0_attention", d, config.heads),
            seed_action,
            seed_value: linear(p / "step0_value_head", d, 1),
            value_token: token("value_token"),
            seed_indicator: p.var(
                "seed_indicator",
                &[2, d],
                nn::Init::Randn {
                    mean: 0.0,
                    stdev: 0.02,
                },
            ),
            layers: (0..config.merge_layers)
                .map(|i| {
                    (
                        AttentionLayer::new(p / "attention" / i.to_string(), d, config.heads),
                        FeedForwardLayer::new(p / "ffn" / i.to_string(), d, config.ffn_hidden),
                    )
                })
                .collect(),
            merge_action,
            merge_value: linear(p / "value_head", d, 1),
        }
    }

    /// The sizes this network was built with.
    pub fn config(&self) -> &PolicyConfig {
        &self.config
    }

    /// Seed policy on `features [B, N, d]` (N superpoint candidates).
    pub fn seed(&self, features: &Tensor) -> PolicyOutput {
        let (b, n, _) = features.size3().expect("seed input is [B, N, d]");
        let tokens = features.apply(&self.point_features_head);
        let x = Tensor::cat(
            &[
                self.seed_value_token.expand([b, 1, self.config.dim], false),
                tokens,
            ],
            1,
        );
        let mask = value_token_mask(n + 1, features.device());
        let x = self.seed_attention.forward(&x, Some(&mask));
        PolicyOutput {
            logits: x.narrow(1, 1, n).apply(&self.seed_action).squeeze_dim(-1),
            value: x.select(1, 0).apply(&self.seed_value).squeeze_dim(-1),
        }
    }

    /// Merge policy on `features [B, 1 + M, d]`: token 0 the current region, then M neighbours.
    /// Logits cover the region token too (its action is ignored by the rollout).
    pub fn merge(&self, features: &Tensor) -> PolicyOutput {
        let (b, t, d) = features.size3().expect("merge input is [B, 1 + M, d]");
        let tokens = features.apply(&self.point_features_head);
        let indicator = Tensor::cat(
            &[
                self.seed_indicator.narrow(0, 0, 1),
                self.seed_indicator
                    .narrow(0, 1, 1)
                    .expand([t - 1, d], false),
            ],
            0,
        );
        let tokens = tokens + indicator.unsqueeze(0);
        let mut x = Tensor::cat(&[self.value_token.expand([b, 1, d], false), tokens], 1);
        let mask = value_token_mask(t + 1, features.device());
        for (attention, ffn) in &self.layers {
            x = ffn.forward(&attention.forward(&x, Some(&mask)));
        }
        PolicyOutput {
            logits: x.narrow(1, 1, t).apply(&self.merge_action).squeeze_dim(-1),
            value: x.select(1, 0).apply(&self.merge_value).squeeze_dim(-1),
        }
    }
}

/// Log-probability `[B]` of categorical actions `[B]` (i64) under `logits [B, N]`.
pub fn categorical_log_prob(logits: &Tensor, actions: &Tensor) -> Tensor {
    logits
        .log_softmax(-1, Kind::Float)
        .gather(1, &actions.unsqueeze(1), false)
        .squeeze_dim(1)
}

/// Entropy `[B]` of the categorical distributions `logits [B, N]`.
pub fn categorical_entropy(logits: &Tensor) -> Tensor {
    let logp = logits.log_softmax(-1, Kind::Float);
    -(logp.exp() * logp).sum_dim_intlist(-1, false, Kind::Float)
}

/// Element-wise log-probability of Bernoulli actions (0/1 floats) under `logits`:
/// `a·log σ(l) + (1 − a)·log σ(−l)`, i.e. `−BCEWithLogits(l, a)`.
pub fn bernoulli_log_prob(logits: &Tensor, actions: &Tensor) -> Tensor {
    actions * logits.log_sigmoid() + (1.0 - actions) * (-logits).log_sigmoid()
}

/// Element-wise entropy of Bernoulli distributions with `logits`.
pub fn bernoulli_entropy(logits: &Tensor) -> Tensor {
    let p = logits.sigmoid();
    let q: Tensor = 1.0 - &p;
    -(&p * logits.log_sigmoid() + q * (-logits).log_sigmoid())
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    fn net() -> (nn::VarStore, PolicyNet) {
        tch::manual_seed(7);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = PolicyNet::new(&vs.root(), PolicyConfig::default());
        (vs, net)
    }

    #[test]
    fn shapes_follow_the_reference() {
        let (_vs, net) = net();
        let seed = net.seed(&Tensor::randn([4, 100, 128], (Kind::Float, Device::Cpu)));
        assert_eq!(seed.logits.size(), vec![4, 100]);
        assert_eq!(seed.value.size(), vec![4]);
        let merge = net.merge(&Tensor::randn([3, 51, 128], (Kind::Float, Device::Cpu)));
        assert_eq!(merge.logits.size(), vec![3, 51]);
        assert_eq!(merge.value.size(), vec![3]);
    }

    #[test]
    fn tokens_cannot_see_the_value_token() {
        let (vs, net) = net();
        let x = Tensor::randn([2, 51, 128], (Kind::Float, Device::Cpu));
        let before = net.merge(&x);
        let seed_before = net.seed(&x);
        tch::no_grad(|| {
            for (name, mut var) in vs.variables() {
                if name.contains("value_token") {
                    let _ = var.f_add_(&Tensor::ones_like(&var)).unwrap();
                }
            }
        });
        let after = net.merge(&x);
        let seed_after = net.seed(&x);
        assert!(before.logits.allclose(&after.logits, 1e-6, 1e-6, false));
        assert!(
            seed_before
                .logits
                .allclose(&seed_after.logits, 1e-6, 1e-6, false)
        );
        assert!(
            !before.value.allclose(&after.value, 1e-6, 1e-6, false),
            "the value token drives the value"
        );
    }

    #[test]
    fn neighbour_order_permutes_merge_logits() {
        // No positional encoding: permuting neighbours permutes their logits.
        let (_vs, net) = net();
        let x = Tensor::randn([1, 6, 128], (Kind::Float, Device::Cpu));
        let perm = Tensor::from_slice(&[0i64, 3, 1, 5, 2, 4]);
        let a = net.merge(&x).logits.index_select(1, &perm);
        let b = net.merge(&x.index_select(1, &perm)).logits;
        assert!(a.allclose(&b, 1e-5, 1e-5, false));
    }

    #[test]
    fn distributions_match_closed_forms() {
        let logits = Tensor::zeros([2, 4], (Kind::Float, Device::Cpu));
        let lp = categorical_log_prob(&logits, &Tensor::from_slice(&[0i64, 3]));
        assert!((lp.double_value(&[0]) + 4f64.ln()).abs() < 1e-6);
        assert!((categorical_entropy(&logits).double_value(&[1]) - 4f64.ln()).abs() < 1e-6);
        let l = Tensor::from_slice(&[0.0f32, 2.0, -1.0]);
        let a = Tensor::from_slice(&[1.0f32, 0.0, 1.0]);
        let lp = bernoulli_log_prob(&l, &a);
        let sig = |x: f64| 1.0 / (1.0 + (-x).exp());
        assert!((lp.double_value(&[0]) - 0.5f64.ln()).abs() < 1e-6);
        assert!((lp.double_value(&[1]) - (1.0 - sig(2.0)).ln()).abs() < 1e-6);
        assert!((lp.double_value(&[2]) - sig(-1.0).ln()).abs() < 1e-6);
        let h = bernoulli_entropy(&l);
        let p = sig(2.0);
        assert!((h.double_value(&[0]) - 2f64.ln()).abs() < 1e-6);
        assert!((h.double_value(&[1]) + p * p.ln() + (1.0 - p) * (1.0 - p).ln()).abs() < 1e-6);
    }

    #[test]
    fn gradients_reach_every_parameter() {
        let (vs, net) = net();
        let x = Tensor::randn([2, 11, 128], (Kind::Float, Device::Cpu));
        let s = net.seed(&x.narrow(1, 1, 10));
        let m = net.merge(&x);
        let loss = s.logits.sum(Kind::Float)
            + s.value.sum(Kind::Float)
            + m.logits.sum(Kind::Float)
            + m.value.sum(Kind::Float);
        loss.backward();
        for (name, var) in vs.variables() {
            let g = var.grad();
            assert!(
                g.defined() && g.abs().sum(Kind::Float).double_value(&[]) > 0.0,
                "{name} got no gradient"
            );
        }
    }
}
