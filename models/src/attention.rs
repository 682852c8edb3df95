//! Transformer building blocks shared by the networks: multi-head self-attention with a
//! boolean mask, pre-norm attention and feed-forward layers, xavier initialisation.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// Xavier-uniform initialisation for a `fan_out × fan_in` weight.
pub fn xavier(fan_in: i64, fan_out: i64) -> nn::Init {
    let bound = (6.0 / (fan_in + fan_out) as f64).sqrt();
    nn::Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

/// A linear layer with xavier-uniform weight and zero bias.
pub fn linear(p: nn::Path, input: i64, output: i64) -> nn::Linear {
    nn::linear(
        p,
        input,
        output,
        nn::LinearConfig {
            ws_init: xavier(input, output),
            bs_init: Some(nn::Init::Const(0.0)),
            bias: true,
        },
    )
}

/// Multi-head self-attention laid out as PyTorch's `nn.MultiheadAttention` (batch first):
/// `in_proj_weight [3d, d]`, `in_proj_bias [3d]`, `out_proj`.
#[derive(Debug)]
pub struct SelfAttention {
    in_proj_weight: Tensor,
    in_proj_bias: Tensor,
    out_proj: nn::Linear,
    heads: i64,
}

impl SelfAttention {
    /// `heads` heads over width `dim` (must divide it).
    pub fn new(p: nn::Path, dim: i64, heads: i64) -> Self {
        assert!(
            heads > 0 && dim % heads == 0,
            "attention width {dim} is not divisible by {heads} heads"
        );
        SelfAttention {
            in_proj_weight: p.var("in_proj_weight", &[3 * dim, dim], xavier(dim, 3 * dim)),
            in_proj_bias: p.var("in_proj_bias", &[3 * dim], nn::Init::Const(0.0)),
            out_proj: linear(&p / "out_proj", dim, dim),
            heads,
        }
    }

    /// Attends `x [B, T, d]` to itself; `blocked [T, T]` (true = query row may not see key column).
    pub fn forward(&self, x: &Tensor, blocked: Option<&Tensor>) -> Tensor {
        let (b, t, d) = x.size3().expect("attention input is [B, T, d]");
        let dh = d / self.heads;
        let qkv = x.matmul(&self.in_proj_weight.tr()) + &self.in_proj_bias;
        let split = |i: i64| {
            qkv.narrow(2, i * d, d)
                .view([b, t, self.heads, dh])
                .transpose(1, 2)
        };
        let (q, k, v) = (split(0), split(1), split(2));
        let mut scores = q.matmul(&k.transpose(-2, -1)) / (dh as f64).sqrt();
        if let Some(mask) = blocked {
            scores = scores.masked_fill(mask, f64::NEG_INFINITY);
        }
        let out = scores
            .softmax(-1, Kind::Float)
            .matmul(&v)
            .transpose(1, 2)
            .contiguous()
            .view([b, t, d]);
        out.apply(&self.out_proj)
    }
}

/// Pre-norm attention layer: `x + MHA(LN(x))`.
#[derive(Debug)]
pub struct AttentionLayer {
    norm: nn::LayerNorm,
    attention: SelfAttention,
}

impl AttentionLayer {
    /// A layer of width `dim` with `heads` heads.
    pub fn new(p: nn::Path, dim: i64, heads: i64) -> Self {
        AttentionLayer {
            norm: nn::layer_norm(&p / "norm", vec![dim], Default::default()),
            attention: SelfAttention::new(&p / "attention", dim, heads),
        }
    }

    /// Applies the layer.
    pub fn forward(&self, x: &Tensor, blocked: Option<&Tensor>) -> Tensor {
        x + self.attention.forward(&x.apply(&self.norm), blocked)
    }
}

/// Pre-norm feed-forward layer: `x + W2 · GELU_tanh(W1 · LN(x))`.
#[derive(Debug)]
pub struct FeedForwardLayer {
    norm: nn::LayerNorm,
    w1: nn::Linear,
    w2: nn::Linear,
}

impl FeedForwardLayer {
    /// Width `dim`, hidden width `hidden`.
    pub fn new(p: nn::Path, dim: i64, hidden: i64) -> Self {
        FeedForwardLayer {
            norm: nn::layer_norm(&p / "norm", vec![dim], Default::default()),
            w1: linear(&p / "w1", dim, hidden),
            w2: linear(&p / "w2", hidden, dim),
        }
    }
}

impl Module for FeedForwardLayer {
    fn forward(&self, x: &Tensor) -> Tensor {
        x + x
            .apply(&self.norm)
            .apply(&self.w1)
            .gelu("tanh")
            .apply(&self.w2)
    }
}

/// The mask that keeps tokens `1..t` from attending to token 0 (the value token), while the
/// value token attends to every token.
pub fn value_token_mask(t: i64, device: tch::Device) -> Tensor {
    let mask = Tensor::zeros([t, t], (Kind::Bool, device));
    let _ = mask.narrow(0, 1, t - 1).narrow(1, 0, 1).fill_(1);
    mask
}
