//! The centre-field decoder (REFERENCE §3.3): latent tokens with a Fourier position embedding,
//! self-attention blocks, cross-attention from Fourier-embedded query points with per-head
//! RMS-normalised q/k (no residual, no FFN), and a LayerNorm → SiLU → Linear head to `c(p)`
//! (directly, or through the gated centre of [`FieldHead::GatedCentre`]).

use std::f64::consts::PI;

use tch::nn;
use tch::{Kind, Tensor};

use super::{CenterFieldConfig, FieldHead};

/// `[x, sin(x·f), cos(x·f)]` with `f = 2^k·π`, `k = 0..freqs`, frequencies innermost per axis.
#[derive(Debug)]
pub struct FourierEmbedder {
    frequencies: Vec<f64>,
}

impl FourierEmbedder {
    /// `freqs` log-spaced frequencies.
    pub fn new(freqs: i64) -> Self {
        FourierEmbedder {
            frequencies: (0..freqs).map(|k| 2f64.powi(k as i32) * PI).collect(),
        }
    }

    /// Embeds `x [..., 3]` → `[..., 3 + 6·freqs]`.
    pub fn embed(&self, x: &Tensor) -> Tensor {
        if self.frequencies.is_empty() {
            return x.shallow_clone();
        }
        let f = Tensor::from_slice(&self.frequencies)
            .to_kind(x.kind())
            .to_device(x.device());
        let mut shape = x.size();
        let last = shape.len() - 1;
        shape[last] = -1;
        let xf = (x.unsqueeze(-1) * f).view(shape.as_slice());
        Tensor::cat(&[x.shallow_clone(), xf.sin(), xf.cos()], -1)
    }
}

/// Per-head RMS normalisation: unit-normalise over the head dim × learned `gamma [H, dh]` × √dh.
#[derive(Debug)]
struct HeadRmsNorm {
    gamma: Tensor,
    scale: f64,
}

impl HeadRmsNorm {
    fn new(p: nn::Path, heads: i64, dh: i64) -> Self {
        HeadRmsNorm {
            gamma: p.var("gamma", &[heads, dh], nn::Init::Const(1.0)),
            scale: (dh as f64).sqrt(),
        }
    }

    /// `x [B, N, H, dh]`.
    fn forward(&self, x: &Tensor) -> Tensor {
        let norm = x
            .norm_scalaropt_dim(2, [-1i64].as_slice(), true)
            .clamp_min(1e-12);
        x / norm * &self.gamma * self.scale
    }
}

fn linear(p: nn::Path, i: i64, o: i64) -> nn::Linear {
    nn::linear(p, i, o, Default::default())
}

/// A linear layer whose weight and bias start at zero.
fn zero_linear(p: nn::Path, i: i64, o: i64) -> nn::Linear {
    nn::linear(
        p,
        i,
        o,
        nn::LinearConfig {
            ws_init: nn::Init::Const(0.0),
            bs_init: Some(nn::Init::Const(0.0)),
            bias: true,
        },
    )
}

/// Attention of `q [B, N, H, dh]` over `k, v [B, T, H, dh]` → `[B, N, H·dh]`.
fn attend(q: &Tensor, k: &Tensor, v: &Tensor) -> Tensor {
    let (b, n, h, dh) = q.size4().expect("q is [B, N, H, dh]");
    Tensor::scaled_dot_product_attention(
        &q.transpose(1, 2),
        &k.transpose(1, 2),
        &v.transpose(1, 2),
        None::<Tensor>,
        0.0,
        false,
        None,
        false,
    )
    .transpose(1, 2)
    .reshape([b, n, h * dh])
}

/// Pre-LN (no affine, eps 1e-6) self-attention + GELU-tanh MLP, both with residuals.
#[derive(Debug)]
struct TransformerBlock {
    to_qkv: nn::Linear,
    to_out: nn::Linear,
    fc1: nn::Linear,
    fc2: nn::Linear,
    width: i64,
    heads: i64,
}

impl TransformerBlock {
    /// The residual branches' last layers (`to_out`, `fc2`) start at zero, like the encoder's
    /// `conv2`: a fresh block is the identity, so a warm start into a deeper decoder begins
    /// with exactly the source network's field.
    fn new(p: nn::Path, width: i64, heads: i64, hidden: i64) -> Self {
        TransformerBlock {
            to_qkv: linear(&p / "attn" / "to_qkv", width, 3 * width),
            to_out: zero_linear(&p / "attn" / "to_out", width, width),
            fc1: linear(&p / "mlp" / "fc1", width, hidden),
            fc2: zero_linear(&p / "mlp" / "fc2", hidden, width),
            width,
            heads,
        }
    }

    fn norm(&self, x: &Tensor) -> Tensor {
        x.layer_norm([self.width], None::<Tensor>, None::<Tensor>, 1e-6, false)
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let (b, t, _) = x.size3().expect("tokens are [B, T, W]");
        let dh = self.width / self.heads;
        let qkv = self
            .norm(x)
            .apply(&self.to_qkv)
            .view([b, t, 3, self.heads, dh]);
        let (q, k, v) = (qkv.select(2, 0), qkv.select(2, 1), qkv.select(2, 2));
        let x = x + attend(&q, &k, &v).apply(&self.to_out);
        let mlp = self.norm(&x).apply(&self.fc1).gelu("tanh").apply(&self.fc2);
        x + mlp
    }
}

/// Latent grid + query points → predicted field `c(p)`.
#[derive(Debug)]
pub struct Decoder {
    fourier: FourierEmbedder,
    latent_proj: nn::Linear,
    latent_pos: nn::Linear,
    blocks: Vec<TransformerBlock>,
    query_embed: nn::Linear,
    to_q: nn::Linear,
    to_kv: nn::Linear,
    q_norm: HeadRmsNorm,
    k_norm: HeadRmsNorm,
    to_out: nn::Linear,
    head_norm: nn::LayerNorm,
    head: nn::Linear,
    field_head: FieldHead,
    width: i64,
    heads: i64,
    side: i64,
    query_chunk: i64,
}

/// The fused query projection `to_q ∘ query_embed` of a [`Decoder`] (see
/// [`Decoder::query_projection`]): recompute it after the weights change.
pub struct QueryProjection {
    weight: Tensor,
    bias: Tensor,
}

impl Decoder {
    /// Creates the decoder's variables under `p`.
    pub fn new(p: &nn::Path, config: &CenterFieldConfig) -> Self {
        let (w, h) = (config.width, config.heads);
        let fd = config.fourier_dim();
        let bp = p / "blocks";
        let cross = p / "cross";
        Decoder {
            fourier: FourierEmbedder::new(config.fourier_freqs),
            latent_proj: linear(p / "latent_proj", config.latent_channels(), w),
            latent_pos: linear(p / "latent_pos", fd, w),
            blocks: (0..config.attention_blocks)
                .map(|i| TransformerBlock::new(&bp / i, w, h, w * config.mlp_ratio))
                .collect(),
            query_embed: linear(p / "query_embed", fd, w),
            to_q: linear(&cross / "to_q", w, w),
            to_kv: linear(&cross / "to_kv", w, 2 * w),
            q_norm: HeadRmsNorm::new(&cross / "q_norm", h, w / h),
            k_norm: HeadRmsNorm::new(&cross / "k_norm", h, w / h),
            to_out: linear(&cross / "to_out", w, w),
            head_norm: nn::layer_norm(p / "head_norm", vec![w], Default::default()),
            // Zero-initialised: a fresh offset head predicts c = 0, the background answer; a
            // fresh gated head predicts the bounding-box centre behind a half-open gate.
            head: zero_linear(p / "head", w, config.head.outputs()),
            field_head: config.head,
            width: w,
            heads: h,
            side: config.latent_side(),
            query_chunk: config.query_chunk,
        }
    }

    /// Centres of the latent cells, x-major, `[(S³), 3]` in the unit cube.
    fn cell_centres(&self, device: tch::Device) -> Tensor {
        let s = self.side;
        let r = (Tensor::arange(s, (Kind::Float, device)) + 0.5) / s as f64 - 0.5;
        let grids = Tensor::meshgrid_indexing(&[&r, &r, &r], "ij");
        Tensor::stack(&grids, -1).view([s * s * s, 3])
    }

    /// `latent [B, C, S, S, S]` → the cross-attention's (normalised) keys and values
    /// `[B, S³, H, dh]` each, after the self-attention blocks.
    pub fn keys_values(&self, latent: &Tensor) -> (Tensor, Tensor) {
        let b = latent.size()[0];
        let tokens = latent.flatten(2, -1).transpose(1, 2);
        let pos = self.fourier.embed(&self.cell_centres(latent.device()));
        let mut x = tokens.apply(&self.latent_proj) + pos.apply(&self.latent_pos);
        for block in &self.blocks {
            x = block.forward(&x);
        }
        let dh = self.width / self.heads;
        let kv = x.apply(&self.to_kv).view([b, -1, 2, self.heads, dh]);
        (self.k_norm.forward(&kv.select(2, 0)), kv.select(2, 1))
    }

    /// The field at `queries [B, N, 3]` (unit-cube coordinates) given `latent [B, C, S, S, S]`:
    /// `[B, N, 3]`. Each query attends only to its own sample's tokens.
    pub fn forward(&self, latent: &Tensor, queries: &Tensor) -> Tensor {
        let (k, v) = self.keys_values(latent);
        self.query(&k, &v, queries)
    }

    /// The field at `queries [B, N, 3]` given the keys and values of [`Decoder::keys_values`].
    pub fn query(&self, k: &Tensor, v: &Tensor, queries: &Tensor) -> Tensor {
        self.query_with(&self.query_projection(), k, v, queries)
    }

    /// [`Decoder::query`] with a [`QueryProjection`] computed once for many calls.
    pub fn query_with(
        &self,
        projection: &QueryProjection,
        k: &Tensor,
        v: &Tensor,
        queries: &Tensor,
    ) -> Tensor {
        let (b, n, _) = queries.size3().expect("queries are [B, N, 3]");
        let dh = self.width / self.heads;
        let chunks: Vec<Tensor> = (0..n)
            .step_by(self.query_chunk as usize)
            .map(|start| {
                let len = self.query_chunk.min(n - start);
                let points = queries.narrow(1, start, len);
                let q = self
                    .fourier
                    .embed(&points)
                    .linear(&projection.weight, Some(&projection.bias))
                    .view([b, len, self.heads, dh]);
                let out = attend(&self.q_norm.forward(&q), k, v)
                    .apply(&self.to_out)
                    .apply(&self.head_norm)
                    .silu()
                    .apply(&self.head);
                self.field(&points, &out)
            })
            .collect();
        if chunks.is_empty() {
            return Tensor::zeros([b, 0, 3], (Kind::Float, queries.device()));
        }
        Tensor::cat(&chunks, 1)
    }

    /// `to_q ∘ query_embed` as one linear map. There is no nonlinearity between the two
    /// layers, so the fused map costs a width² product less per query point.
    pub fn query_projection(&self) -> QueryProjection {
        let embed_bias = self
            .query_embed
            .bs
            .as_ref()
            .expect("query_embed has a bias");
        let q_bias = self.to_q.bs.as_ref().expect("to_q has a bias");
        QueryProjection {
            weight: self.to_q.ws.matmul(&self.query_embed.ws),
            bias: self.to_q.ws.matmul(embed_bias) + q_bias,
        }
    }

    /// The field `c(p)` at `points [B, N, 3]` from the head's outputs `[B, N, outputs]`.
    fn field(&self, points: &Tensor, out: &Tensor) -> Tensor {
        match self.field_head {
            FieldHead::Offset => out.shallow_clone(),
            FieldHead::GatedCentre => {
                let centre = out.narrow(-1, 0, 3);
                let gate = out.narrow(-1, 3, 1).sigmoid();
                (points - centre) * gate
            }
        }
    }
}
