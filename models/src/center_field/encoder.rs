//! The dense 3-D CNN encoder, laid out as TRELLIS's `SparseStructureEncoder` (REFERENCE §3.2):
//! `input_layer` (Conv3d 1→c₀, k3), `blocks.N` (per level `blocks_per_level` residual blocks,
//! then a stride-2 down-conv between levels), `middle_block.N` (residual blocks). The
//! checkpoint's `out_layer` is not part of this module: FoundObj never applies it, and loading
//! ignores tensors the module does not have.

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use super::CenterFieldConfig;

/// LayerNorm over the channel axis of `[B, C, D, H, W]`, computed in float32 (TRELLIS
/// `ChannelLayerNorm32`): channels last, LayerNorm, channels back.
#[derive(Debug)]
struct ChannelLayerNorm {
    weight: Tensor,
    bias: Tensor,
    eps: f64,
}

impl ChannelLayerNorm {
    fn new(p: nn::Path, channels: i64, eps: f64) -> Self {
        ChannelLayerNorm {
            weight: p.var("weight", &[channels], nn::Init::Const(1.0)),
            bias: p.var("bias", &[channels], nn::Init::Const(0.0)),
            eps,
        }
    }
}

impl Module for ChannelLayerNorm {
    fn forward(&self, x: &Tensor) -> Tensor {
        let c = self.weight.size()[0];
        x.permute([0, 2, 3, 4, 1])
            .to_kind(Kind::Float)
            .layer_norm([c], Some(&self.weight), Some(&self.bias), self.eps, false)
            .permute([0, 4, 1, 2, 3])
    }
}

fn conv(p: nn::Path, cin: i64, cout: i64, k: i64, stride: i64, padding: i64) -> nn::Conv3D {
    nn::conv3d(
        p,
        cin,
        cout,
        k,
        nn::ConvConfig {
            stride,
            padding,
            ..Default::default()
        },
    )
}

/// `x + conv2(SiLU(LN(conv1(SiLU(LN(x))))))`, same channels in and out.
#[derive(Debug)]
struct ResBlock {
    norm1: ChannelLayerNorm,
    conv1: nn::Conv3D,
    norm2: ChannelLayerNorm,
    conv2: nn::Conv3D,
}

impl ResBlock {
    fn new(p: nn::Path, c: i64, eps: f64) -> Self {
        ResBlock {
            norm1: ChannelLayerNorm::new(&p / "norm1", c, eps),
            conv1: conv(&p / "conv1", c, c, 3, 1, 1),
            norm2: ChannelLayerNorm::new(&p / "norm2", c, eps),
            // Zero-initialised as in TRELLIS: a fresh block starts as the identity.
            conv2: nn::conv3d(
                &p / "conv2",
                c,
                c,
                3,
                nn::ConvConfig {
                    padding: 1,
                    ws_init: nn::Init::Const(0.0),
                    ..Default::default()
                },
            ),
        }
    }
}

impl Module for ResBlock {
    fn forward(&self, x: &Tensor) -> Tensor {
        let h = x
            .apply(&self.norm1)
            .silu()
            .apply(&self.conv1)
            .apply(&self.norm2)
            .silu()
            .apply(&self.conv2);
        h + x
    }
}

/// Occupancy `[B, 1, G, G, G]` → latent grid `[B, C, G/2^L, …]`.
#[derive(Debug)]
pub struct Encoder {
    input_layer: nn::Conv3D,
    blocks: nn::Sequential,
    middle_block: nn::Sequential,
}

impl Encoder {
    /// Creates the encoder's variables under `p` (the TRELLIS names are relative to `p`).
    pub fn new(p: &nn::Path, config: &CenterFieldConfig) -> Self {
        let eps = config.channel_norm_eps;
        let ch = &config.channels;
        let input_layer = conv(p / "input_layer", 1, ch[0], 3, 1, 1);
        let bp = p / "blocks";
        let mut blocks = nn::seq();
        let mut n = 0usize;
        for (level, &c) in ch.iter().enumerate() {
            for _ in 0..config.blocks_per_level {
                blocks = blocks.add(ResBlock::new(&bp / n, c, eps));
                n += 1;
            }
            if let Some(&next) = ch.get(level + 1) {
                blocks = blocks.add(conv(&bp / n / "conv", c, next, 2, 2, 0));
                n += 1;
            }
        }
        let mp = p / "middle_block";
        let last = config.latent_channels();
        let mut middle_block = nn::seq();
        for i in 0..config.middle_blocks {
            middle_block = middle_block.add(ResBlock::new(&mp / i, last, eps));
        }
        Encoder {
            input_layer,
            blocks,
            middle_block,
        }
    }
}

impl Module for Encoder {
    fn forward(&self, x: &Tensor) -> Tensor {
        x.apply(&self.input_layer)
            .apply(&self.blocks)
            .apply(&self.middle_block)
    }
}
