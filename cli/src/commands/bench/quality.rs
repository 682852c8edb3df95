//! `foundobj bench quality` (issue 8): the method beside its baselines and ablations on the
//! same train and held-out scenes, as the paper's Tables 1 and 5.
//!
//! The dataset's `train` split is trained on and its `val` split is held out (the built-in
//! synthetic dataset is written at `--dataset` when that folder does not exist). Rows
//! ([`rows`]): superpoints as masks and NCut (baselines, on every scene), the full method
//! (trained in this process on the train scenes; its pseudo masks are evaluated there and
//! `segment`'s greedy inference on the held-out scenes) and its ablations, each one change of
//! the full method's configuration at the (smaller) ablation budget. Rows with the same
//! configuration and iterations share one run. Training and inference never read `gt/`;
//! [`measure`] reads it to evaluate the finished rows.
//!
//! `REPORT_DIR` gets `report.md`, `report.json`, `pr_curves.png`, `training_curves.png`,
//! `scenes/<scene>.png` (held-out scenes from above: full method, NCut, GT) and `runs/<row>/`
//! (each trained row's run folder, as `foundobj train` writes it, plus `heldout.json`, its
//! held-out masks).
//!
//! The arguments live here; the command runs in `foundobj-torch`, which links libtorch.

use std::path::PathBuf;
use std::str::FromStr;

/// Arguments of `bench quality`.
#[derive(clap::Args, Debug)]
#[command(after_help = "\
Budget 1 trains the full method for 200 iterations and every ablation for 25: the whole table \
on the built-in dataset took 32 min on a shared 2-core machine (an iteration takes 0.7-12 s \
with the semantic reward and 1.5-24 s with the geometric one, depending on the load). The full \
method is --config's [train] and [reward] (default: foundobj train's defaults, the \
reference's `or` reward); ablations of a reward path that its rule does not run switch to the \
rule that runs only that path, and say so. Ground truth is read only to evaluate.")]
pub struct QualityArgs {
    /// The dataset folder: its `train` split is trained on, `val` is held out (the built-in
    /// synthetic dataset is synthesised here when the folder does not exist).
    #[arg(long, value_name = "DIR")]
    pub dataset: PathBuf,
    /// The report folder to write.
    #[arg(long, value_name = "REPORT_DIR")]
    pub out: PathBuf,
    /// Scales every row's training iterations (1: 200 for the full method, 25 per ablation;
    /// at least 1 each).
    #[arg(long, default_value = "1", value_parser = parse_budget)]
    pub budget: f64,
    /// Seed of every run and of the held-out inference.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Only these rows (comma-separated; default every row): superpoints, ncut, full,
    /// geometric-only, semantic-only, cut-cost-official, cut-cost-paper, bank-10, bank-20,
    /// bank-40, eps-0.02, eps-0.05, eps-0.1.
    #[arg(long, value_delimiter = ',')]
    pub rows: Vec<String>,
    /// A TOML file with the full method's `[train]` and `[reward]` settings (as `foundobj
    /// train --config` reads; its dataset is ignored, and `train.split`, `seed` and
    /// `iterations` are set here).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Centre-field checkpoint for the geometric rows (default: the shipped `small` one).
    #[arg(long, value_name = "CKPT")]
    pub center_field: Option<PathBuf>,
    /// Held-out inference: `reward-ncut` (the row's own reward judges the regions, with
    /// read-only banks so that every scene is judged at the default threshold; only accepted
    /// regions are masks, scored by the reward's pseudo-label score; the scene's NCut masks
    /// join them as the pseudo-label store combines the two), `reward` (the same without
    /// NCut) or `greedy` (the policy alone, no reward: `foundobj segment`'s default).
    #[arg(long, value_enum, default_value_t = Heldout::RewardNcut)]
    pub heldout: Heldout,
    /// Held-out inference: trajectories per anchor, the greedy one and K − 1 sampled ones
    /// (as `foundobj segment --best-of`; default 4 with a reward, 1 for `greedy`).
    #[arg(long, value_name = "K")]
    pub best_of: Option<usize>,
    /// Held-out inference: every region a trajectory passes through is a candidate mask (as
    /// `foundobj segment --every-step`).
    #[arg(long)]
    pub every_step: bool,
    /// Held-out scenes rendered to PNG.
    #[arg(long, default_value_t = 3)]
    pub render: usize,
    /// Replace a report already in --out.
    #[arg(long)]
    pub force: bool,
}

/// How the held-out scenes are segmented.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Heldout {
    /// The policy alone (no reward).
    Greedy,
    /// The row's reward, read-only banks.
    Reward,
    /// The row's reward, read-only banks, plus the scene's NCut masks.
    RewardNcut,
}

impl Heldout {
    /// Whether the row's reward judges the held-out regions.
    pub fn rewarded(self) -> bool {
        self != Heldout::Greedy
    }
}

/// `--budget`: a finite number above 0.
pub fn parse_budget(s: &str) -> Result<f64, String> {
    let v = f64::from_str(s).map_err(|e| format!("{s:?} is not a number: {e}"))?;
    if !v.is_finite() || v <= 0.0 {
        return Err(format!("{s} is not a positive number"));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn budget_is_a_positive_number() {
        assert!(parse_budget("0").is_err());
        assert!(parse_budget("-1").is_err());
        assert!(parse_budget("nan").is_err());
        assert!(parse_budget("x").is_err());
        assert_eq!(parse_budget("0.25"), Ok(0.25));
    }
}
