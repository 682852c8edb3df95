//! `foundobj center-field verify|eval`: runs the geometric verification on PLY candidates, or
//! measures its pass rate per sample kind on `foundobj synth objects` samples.
//!
//! The arguments live here; the command runs in `foundobj-torch`, which links libtorch.

use std::path::PathBuf;

use clap::Subcommand;
use foundobj_core::device::DeviceSpec;
use foundobj_core::field_verdict::VerifyParams;

/// What to do with the centre field.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Verify every PLY point set in a folder (one candidate per file).
    Verify(VerifyArgs),
    /// Pass rate per sample kind on held-out `synth objects` samples.
    Eval(EvalArgs),
}

/// Options shared by both subcommands.
#[derive(clap::Args, Debug)]
pub struct Common {
    /// Checkpoint (safetensors written by `train-center-field`); default: the shipped one.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Candidates per forward pass.
    #[arg(long, default_value_t = 16)]
    pub batch_size: usize,
    /// Intra-op threads of libtorch.
    #[arg(long, default_value_t = 1)]
    pub threads: i32,
    /// Device: cpu, cuda, cuda:N or auto.
    #[arg(long, default_value = "cpu")]
    pub device: DeviceSpec,
    /// DBSCAN `min_samples` as a fraction of the candidate's points (the paper's α).
    #[arg(long, default_value_t = VerifyParams::default().min_samples_fraction)]
    pub min_samples_fraction: f64,
    /// Share of the moved points (‖c‖ > 0.1) that must gather in the one cluster for a pass;
    /// 0, the reference, disables the check.
    #[arg(long, default_value_t = VerifyParams::default().min_moved_share)]
    pub min_moved_share: f64,
}

/// Arguments of `foundobj center-field verify`.
#[derive(clap::Args, Debug)]
pub struct VerifyArgs {
    /// The network and the verification parameters.
    #[command(flatten)]
    pub common: Common,
    /// Folder of PLY files, one candidate's points each.
    #[arg(long)]
    pub ply_dir: PathBuf,
    /// Print a JSON array `[{"file", "pass", "fraction", "clusters", "points", "moved_share"}]`.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `foundobj center-field eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The network and the verification parameters.
    #[command(flatten)]
    pub common: Common,
    /// Sample folder written by `foundobj synth objects`.
    #[arg(long)]
    pub data: PathBuf,
    /// Only samples with fewer points than this (the reward verifies candidates of fewer
    /// than 6000 voxels, REFERENCE §3.1); default: every sample.
    #[arg(long)]
    pub max_points: Option<usize>,
    /// Judge every sample's own training target (the field a perfect network predicts)
    /// instead of a checkpoint: the most the verification rule can score on these samples.
    #[arg(long, conflicts_with = "checkpoint")]
    pub oracle: bool,
    /// Also break each kind down by the class of the sample's main object (a second table;
    /// with --json, a `by_class` map in every kind).
    #[arg(long)]
    pub by_class: bool,
    /// Also break each kind down by the visible overlap of the main object within the sample
    /// (the fraction of its surface that the points cover; REFERENCE §3.5 calls an object seen
    /// at ≥ 0.2), in bins [0, 0.1), [0.1, 0.2), … [0.8, 1]: a table, and with --json a
    /// `by_overlap` map in every kind. Samples written without it count as `unrecorded`.
    #[arg(long)]
    pub by_overlap: bool,
    /// Print the table as JSON.
    #[arg(long)]
    pub json: bool,
}
