//! Sizes of the centre-field network (REFERENCE §3.2–3.3) and the `full` / `small` presets.

use serde::{Deserialize, Serialize};

use super::CenterFieldError;

/// Sizes of the encoder and decoder. `full` is the reference network (TRELLIS encoder layout);
/// `small` is the CPU network trained by `foundobj train-center-field`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CenterFieldConfig {
    /// Occupancy grid side (32 in the reference); must be divisible by `2^(levels-1)`.
    pub grid: i64,
    /// Encoder channels per level (`[32, 128, 512]`); a stride-2 down-conv sits between levels.
    pub channels: Vec<i64>,
    /// Residual blocks per encoder level (2).
    pub blocks_per_level: usize,
    /// Residual blocks in the encoder's middle block (2).
    pub middle_blocks: usize,
    /// Epsilon of the encoder's channel LayerNorm (1e-5, PyTorch's default).
    pub channel_norm_eps: f64,
    /// Decoder width (512).
    pub width: i64,
    /// Self-attention blocks over the latent tokens (3).
    pub attention_blocks: usize,
    /// Attention heads (16); must divide `width`.
    pub heads: i64,
    /// Hidden width of the self-attention blocks' MLP as a multiple of `width` (4).
    pub mlp_ratio: i64,
    /// Fourier frequencies `2^k·π`, `k = 0..fourier_freqs` (6 → a 39-d embedding).
    pub fourier_freqs: i64,
    /// Query points per cross-attention chunk (bounds memory; no effect on the result).
    pub query_chunk: i64,
    /// How the head's outputs become the field `c(p)` (`offset`, the reference's).
    pub head: FieldHead,
}

/// How the decoder's head turns its outputs into the field `c(p)`; verification, loss and
/// targets are the same for both.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FieldHead {
    /// The reference (REFERENCE §3.3): three outputs that are `c(p)` itself.
    #[default]
    Offset,
    /// Four outputs, a centre `ĉ(p)` and a logit `s(p)`, with `c(p) = σ(s(p))·(p − ĉ(p))`. An
    /// object's target is then a constant `ĉ` and a saturated gate, which a small decoder whose
    /// output is a mixture of a few latent tokens represents far better than the linear
    /// `p − centre`; background is `σ → 0`.
    GatedCentre,
}

impl FieldHead {
    /// Outputs of the head's last linear layer.
    pub fn outputs(self) -> i64 {
        match self {
            FieldHead::Offset => 3,
            FieldHead::GatedCentre => 4,
        }
    }
}

impl Default for CenterFieldConfig {
    fn default() -> Self {
        Self::full()
    }
}

impl CenterFieldConfig {
    /// The reference network: 32³ grid, channels 32/128/512, 512-wide decoder, 3 blocks, 16 heads.
    pub fn full() -> Self {
        CenterFieldConfig {
            grid: 32,
            channels: vec![32, 128, 512],
            blocks_per_level: 2,
            middle_blocks: 2,
            channel_norm_eps: 1e-5,
            width: 512,
            attention_blocks: 3,
            heads: 16,
            mlp_ratio: 4,
            fourier_freqs: 6,
            query_chunk: 4096,
            head: FieldHead::Offset,
        }
    }

    /// The CPU network: 16³ grid, channels 16/32/64, 128-wide decoder, 2 blocks, 4 heads, and
    /// the gated-centre head.
    pub fn small() -> Self {
        CenterFieldConfig {
            grid: 16,
            channels: vec![16, 32, 64],
            blocks_per_level: 1,
            middle_blocks: 1,
            width: 128,
            attention_blocks: 2,
            heads: 4,
            head: FieldHead::GatedCentre,
            ..Self::full()
        }
    }

    /// A preset by name: `full` or `small`.
    pub fn preset(name: &str) -> Result<Self, CenterFieldError> {
        match name {
            "full" => Ok(Self::full()),
            "small" => Ok(Self::small()),
            other => Err(CenterFieldError::Config(format!(
                "unknown preset {other:?}: expected full or small"
            ))),
        }
    }

    /// Side of the latent grid: `grid / 2^(levels-1)`.
    pub fn latent_side(&self) -> i64 {
        self.grid >> (self.channels.len().saturating_sub(1))
    }

    /// Channels of the latent tokens (the last encoder level).
    pub fn latent_channels(&self) -> i64 {
        self.channels.last().copied().unwrap_or(0)
    }

    /// Width of the Fourier embedding: `3 + 3·2·fourier_freqs`.
    pub fn fourier_dim(&self) -> i64 {
        3 + 6 * self.fourier_freqs
    }

    /// Checks that the sizes fit together.
    pub fn validate(&self) -> Result<(), CenterFieldError> {
        let bad = |m: String| Err(CenterFieldError::Config(m));
        if self.channels.is_empty() || self.channels.iter().any(|&c| c <= 0) {
            return bad(format!(
                "channels {:?} must be non-empty and positive",
                self.channels
            ));
        }
        let levels = self.channels.len() as u32 - 1;
        if self.grid <= 0 || self.grid % (1 << levels) != 0 || self.latent_side() < 1 {
            return bad(format!(
                "grid {} is not divisible by 2^{levels} for {} levels",
                self.grid,
                self.channels.len()
            ));
        }
        if self.width <= 0 || self.heads <= 0 || self.width % self.heads != 0 {
            return bad(format!(
                "width {} is not divisible by {} heads",
                self.width, self.heads
            ));
        }
        if self.mlp_ratio <= 0 || self.fourier_freqs < 0 || self.query_chunk <= 0 {
            return bad("mlp_ratio and query_chunk must be positive, fourier_freqs ≥ 0".into());
        }
        if self.channel_norm_eps.is_nan() || self.channel_norm_eps <= 0.0 {
            return bad(format!(
                "channel_norm_eps {} must be > 0",
                self.channel_norm_eps
            ));
        }
        Ok(())
    }
}
