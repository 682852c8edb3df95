//! The agent's trainable encoder g_bone: one 128-d feature per superpoint (REFERENCE §2.1, CPU
//! substitute for the sparse-conv UNet).
//!
//! Input: the scene's 2 cm voxels (one representative point each), every voxel with a feature
//! vector (normalised colour, shifted position, normal, offset from its superpoint's centroid;
//! see [`BackboneInput`]) and its superpoint id, plus the superpoint contact graph.
//!
//! 1. A point MLP lifts every voxel to `point_hidden` channels.
//! 2. Mean- and max-pooling per superpoint, concatenated, projected to `dim`.
//! 3. `message_rounds` residual message-passing rounds over the contact graph:
//!    `h ← h + MLP(LN([h, mean_{j∈N(i)} h_j]))`.
//! 4. A final LayerNorm-free linear head gives the `dim`-wide superpoint features.
//!
//! Everything is dense tensor arithmetic (`index_add`, `scatter_reduce`), so the gradient of
//! any loss on the superpoint features reaches every weight.

use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Kind, Tensor};

use crate::attention::linear;

/// Channels of every voxel's input vector: normalised rgb (3), shifted xyz (3), normal (3),
/// offset from the superpoint centroid (3).
pub const INPUT_CHANNELS: i64 = 12;

/// Sizes of the backbone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BackboneConfig {
    /// Output width per superpoint (128, the policy's token width).
    pub dim: i64,
    /// Hidden width of the point MLP (64).
    pub point_hidden: i64,
    /// Message-passing rounds over the contact graph (2).
    pub message_rounds: usize,
}

impl Default for BackboneConfig {
    fn default() -> Self {
        BackboneConfig {
            dim: 128,
            point_hidden: 64,
            message_rounds: 2,
        }
    }
}

/// The tensors of one scene the backbone reads (all on the backbone's device).
#[derive(Debug)]
pub struct BackboneInput {
    /// `[V, INPUT_CHANNELS]` f32 voxel features.
    pub voxel_features: Tensor,
    /// `[V]` i64 superpoint id of every voxel, `0..num_superpoints`.
    pub voxel_superpoint: Tensor,
    /// Superpoints `K` of the scene (some may have no voxel; their feature comes from the
    /// graph alone).
    pub num_superpoints: i64,
    /// `[E]` i64 source superpoint of every directed contact edge.
    pub edge_src: Tensor,
    /// `[E]` i64 destination superpoint of every directed contact edge.
    pub edge_dst: Tensor,
}

/// One message-passing round.
#[derive(Debug)]
struct MessageRound {
    norm: nn::LayerNorm,
    w1: nn::Linear,
    w2: nn::Linear,
}

/// The backbone network.
#[derive(Debug)]
pub struct Backbone {
    config: BackboneConfig,
    point_mlp: nn::Sequential,
    pool_proj: nn::Linear,
    rounds: Vec<MessageRound>,
    head: nn::Linear,
}

impl Backbone {
    /// Creates the network's variables under `p`.
    pub fn new(p: &nn::Path, config: BackboneConfig) -> Self {
        let (h, d) = (config.point_hidden, config.dim);
        let point_mlp = nn::seq()
            .add(linear(p / "point_mlp" / "0", INPUT_CHANNELS, h))
            .add_fn(|x| x.gelu("tanh"))
            .add(linear(p / "point_mlp" / "2", h, h))
            .add_fn(|x| x.gelu("tanh"))
            .add(linear(p / "point_mlp" / "4", h, h));
        let rounds = (0..config.message_rounds)
            .map(|i| {
                let q = p / "message" / i.to_string();
                MessageRound {
                    norm: nn::layer_norm(&q / "norm", vec![2 * d], Default::default()),
                    w1: linear(&q / "w1", 2 * d, d),
                    w2: linear(&q / "w2", d, d),
                }
            })
            .collect();
        Backbone {
            config,
            point_mlp,
            pool_proj: linear(p / "pool_proj", 2 * h, d),
            rounds,
            head: linear(p / "head", d, d),
        }
    }

    /// The sizes this network was built with.
    pub fn config(&self) -> &BackboneConfig {
        &self.config
    }

    /// Superpoint features `[K, dim]` of one scene.
    pub fn forward(&self, input: &BackboneInput) -> Tensor {
        let k = input.num_superpoints;
        let device = input.voxel_features.device();
        let h = self.config.point_hidden;
        let x = input.voxel_features.apply(&self.point_mlp);
        let idx = &input.voxel_superpoint;
        let counts = Tensor::zeros([k], (Kind::Float, device)).index_add(
            0,
            idx,
            &Tensor::ones([idx.size()[0]], (Kind::Float, device)),
        );
        let sum = Tensor::zeros([k, h], (Kind::Float, device)).index_add(0, idx, &x);
        let mean = sum / counts.clamp_min(1.0).unsqueeze(1);
        let max =
            Tensor::zeros([k, h], (Kind::Float, device)).index_reduce(0, idx, &x, "amax", false);
        let mut s = Tensor::cat(&[mean, max], 1).apply(&self.pool_proj);
        let degree = Tensor::zeros([k], (Kind::Float, device))
            .index_add(
                0,
                &input.edge_dst,
                &Tensor::ones([input.edge_dst.size()[0]], (Kind::Float, device)),
            )
            .clamp_min(1.0)
            .unsqueeze(1);
        for round in &self.rounds {
            let gathered = s.index_select(0, &input.edge_src);
            let nbr = Tensor::zeros([k, self.config.dim], (Kind::Float, device)).index_add(
                0,
                &input.edge_dst,
                &gathered,
            ) / &degree;
            let m = Tensor::cat(&[&s, &nbr], 1)
                .apply(&round.norm)
                .apply(&round.w1)
                .gelu("tanh")
                .apply(&round.w2);
            s += m;
        }
        s.apply(&self.head)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    fn input(k: i64) -> BackboneInput {
        let v = 40;
        BackboneInput {
            voxel_features: Tensor::randn([v, INPUT_CHANNELS], (Kind::Float, Device::Cpu)),
            voxel_superpoint: Tensor::arange(v, (Kind::Int64, Device::Cpu)).remainder(k - 1),
            num_superpoints: k,
            edge_src: Tensor::from_slice(&[0i64, 1, 1, 2]),
            edge_dst: Tensor::from_slice(&[1i64, 0, 2, 1]),
        }
    }

    #[test]
    fn one_feature_per_superpoint_and_gradients_everywhere() {
        tch::manual_seed(3);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = Backbone::new(&vs.root(), BackboneConfig::default());
        let inp = input(6);
        let f = net.forward(&inp);
        assert_eq!(f.size(), vec![6, 128]);
        assert!(bool::try_from(f.isfinite().all()).unwrap());
        (f.square().sum(Kind::Float)).backward();
        for (name, var) in vs.variables() {
            let g = var.grad();
            assert!(
                g.defined() && g.abs().sum(Kind::Float).double_value(&[]) > 0.0,
                "{name} got no gradient"
            );
        }
    }

    #[test]
    fn messages_travel_only_along_edges() {
        // Superpoint 4 has no edge: changing the voxels of superpoint 0 must not move it,
        // while its graph neighbour 1 must move.
        tch::manual_seed(5);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = Backbone::new(&vs.root(), BackboneConfig::default());
        let inp = input(6);
        let before = net.forward(&inp);
        let mask = inp.voxel_superpoint.eq(0).unsqueeze(1).to_kind(Kind::Float);
        let changed = BackboneInput {
            voxel_features: &inp.voxel_features + mask * 3.0,
            voxel_superpoint: inp.voxel_superpoint.shallow_clone(),
            num_superpoints: 6,
            edge_src: inp.edge_src.shallow_clone(),
            edge_dst: inp.edge_dst.shallow_clone(),
        };
        let after = net.forward(&changed);
        let moved = |i: i64| (before.get(i) - after.get(i)).abs().max().double_value(&[]);
        assert!(moved(0) > 1e-4);
        assert!(moved(1) > 1e-4);
        assert!(moved(4) < 1e-6);
    }
}
