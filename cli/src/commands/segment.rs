//! `foundobj segment`: inference with a trained agent (issue 8). The run's last checkpoint
//! segments every scene asked for — greedy trajectories from every label-free anchor, masks
//! scored by the policy's confidence and deduplicated (NMS, inclusion) — with no reward
//! server; the masks are written as ScanNet prediction files (score them with `foundobj
//! eval`), optionally as coloured PLYs, and `PRED_DIR/segment.json` records masks and seconds
//! per scene.
//!
//! The arguments live here; the command runs in `foundobj-torch`, which links libtorch.

use std::path::PathBuf;

/// Arguments.
#[derive(clap::Args, Debug)]
#[command(after_help = "\
Every possible superpoint of a scene is an anchor; each grows one greedy trajectory (seed \
argmax, merges with p > 0.5) for the run's max_steps, with no reward, so nothing stops it \
early. Scenes are prepared without augmentation. Ground truth is never read.")]
pub struct Args {
    /// The run folder (written by `foundobj train`; its last checkpoint is used).
    #[arg(long, value_name = "RUN")]
    pub run: PathBuf,
    /// The dataset folder.
    #[arg(long, value_name = "DIR")]
    pub dataset: PathBuf,
    /// Only these scenes (comma-separated ids).
    #[arg(long, value_delimiter = ',', conflicts_with = "split")]
    pub scenes: Vec<String>,
    /// Only this split of the dataset (default: every scene).
    #[arg(long)]
    pub split: Option<String>,
    /// Prediction folder to write (PRED_DIR/<scene>.txt + PRED_DIR/pred_mask/ +
    /// PRED_DIR/segment.json).
    #[arg(long, value_name = "PRED_DIR")]
    pub out: PathBuf,
    /// Also write PRED_DIR/ply/<scene>.ply, every vertex coloured by its mask.
    #[arg(long)]
    pub ply: bool,
    /// Mask score: `value` (the critic's value at the last merge step), `confidence` (the
    /// mean probability of the merge policy's chosen actions) or, with --reward, `reward`.
    #[arg(long, default_value = "value")]
    pub score: String,
    /// Trajectories per anchor: the greedy one and K − 1 sampled ones; the best scored is
    /// kept.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub best_of: usize,
    /// Seed of the voxel subsample and of the rollouts' draws.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Every region a trajectory passes through after a merge step is a candidate mask, not
    /// only its final one (without --reward).
    #[arg(long)]
    pub every_step: bool,
    /// Add the scene's NCut masks (label-free, the run's NCut settings) ranked above the
    /// agent's, and keep only agent masks that no NCut mask duplicates: the combination the
    /// pseudo-label store makes on training scenes, made for any scene.
    #[arg(long)]
    pub with_ncut: bool,
    /// Ask these reward servers (comma-separated gRPC or shm:// addresses, serving the same
    /// dataset): trajectories stop on success as in training, and only accepted regions are
    /// masks (`--score reward` scores them with the reward's pseudo-label score).
    #[arg(long, value_name = "ADDR", value_delimiter = ',')]
    pub reward: Vec<String>,
    /// How the reward servers are reached (with --reward).
    #[command(flatten)]
    pub security: foundobj_security::ClientSecurityArgs,
}
