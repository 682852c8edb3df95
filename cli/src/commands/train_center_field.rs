//! `foundobj train-center-field`: trains the centre field on `foundobj synth objects` samples.
//!
//! The arguments live here; the command runs in `foundobj-torch`, which links libtorch.

use std::path::PathBuf;

use foundobj_core::device::DeviceSpec;

/// Arguments of `foundobj train-center-field`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Sample folder written by `foundobj synth objects`.
    #[arg(long)]
    pub data: PathBuf,
    /// Network preset: `small` (CPU) or `full` (the reference sizes).
    #[arg(long, default_value = "small")]
    pub config: String,
    /// Field head: `offset` (the reference's) or `gated-centre`; default: the preset's
    /// (`small` → gated-centre, `full` → offset).
    #[arg(long, value_enum, conflicts_with = "resume")]
    pub head: Option<Head>,
    /// Self-attention blocks of the decoder; default: the preset's (`small` 2, `full` 3). New
    /// blocks start as the identity, so `--init-from` a shallower checkpoint keeps its field.
    #[arg(long, conflicts_with = "resume")]
    pub attention_blocks: Option<usize>,
    /// Residual blocks of the encoder's middle block; default: the preset's (`small` 1,
    /// `full` 2). New blocks start as the identity, as with --attention-blocks.
    #[arg(long, conflicts_with = "resume")]
    pub middle_blocks: Option<usize>,
    /// Occupancy grid side; default: the preset's (`small` 16, `full` 32). Convolution and
    /// linear weights do not depend on it, so `--init-from` a checkpoint of another grid
    /// starts from all of its weights (a finer grid's first field differs: each filter then
    /// spans a smaller part of the object).
    #[arg(long, conflicts_with = "resume")]
    pub grid: Option<i64>,
    /// Total optimiser steps (a resumed run continues up to this count).
    #[arg(long)]
    pub steps: u64,
    /// Checkpoint to write (safetensors); the optimiser state goes beside it
    /// (`.opt.safetensors`), the metrics to `--metrics` and a summary to `<out>.json`.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run saved at --out (weights, optimiser moments, step count).
    #[arg(long)]
    pub resume: bool,
    /// Start a fresh run from this checkpoint's weights wherever a tensor's name and shape
    /// agree (for example a checkpoint of the offset head); the rest keep their initialisation.
    #[arg(long, conflicts_with = "resume")]
    pub init_from: Option<PathBuf>,
    /// Samples per step.
    #[arg(long, default_value_t = 16)]
    pub batch_size: usize,
    /// Query points per sample per step.
    #[arg(long, default_value_t = 2048)]
    pub max_points: usize,
    /// AdamW learning rate.
    #[arg(long, default_value_t = 1e-4)]
    pub lr: f64,
    /// Probability of elastic distortion per sample.
    #[arg(long, default_value_t = 0.8)]
    pub elastic_probability: f64,
    /// Decay of the moving average of the weights written to `<out>.ema.safetensors` after
    /// every step (the reference's 0.9999); 0 keeps none.
    #[arg(long, default_value_t = 0.9999)]
    pub ema_decay: f64,
    /// Seed of the initial weights and of the sample draws (step s draws from seed ⊕ s).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write a checkpoint every this many steps.
    #[arg(long, default_value_t = 500)]
    pub checkpoint_every: u64,
    /// Metrics CSV (default: `<out>.metrics.csv`).
    #[arg(long)]
    pub metrics: Option<PathBuf>,
    /// Intra-op threads of libtorch.
    #[arg(long, default_value_t = 1)]
    pub threads: i32,
    /// Device: cpu, cuda, cuda:N or auto.
    #[arg(long, default_value = "cpu")]
    pub device: DeviceSpec,
}

/// `--head`: the centre field's output head (`foundobj_models::center_field::FieldHead`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Head {
    /// The reference's: the three outputs are `c(p)`.
    Offset,
    /// A centre and a gate, `c(p) = σ(s(p))·(p − ĉ(p))`.
    GatedCentre,
}
