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

mod measure;
mod plots;
mod render;
mod report;
mod rows;
mod runs;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use foundobj_core::Scene;
use foundobj_core::dataset::Dataset;
use foundobj_training::config::training_scenes;
use foundobj_training::inference::{MaskScore, SegmentOptions};

use crate::commands::train::{config_from_file, synthesise_builtin};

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
    #[arg(long, default_value = "1", value_parser = rows::parse_budget)]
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

/// The split trained on.
pub const TRAIN_SPLIT: &str = "train";
/// The split held out.
pub const HELDOUT_SPLIT: &str = "val";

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

/// The scenes of the table.
pub struct Scenes {
    /// The open dataset.
    pub dataset: Dataset,
    /// Its `train` split.
    pub train: Vec<Scene>,
    /// Its `val` split.
    pub heldout: Vec<Scene>,
}

/// The scenes of `split`, which must exist and be non-empty.
fn load_split(dataset: &Dataset, split: &str) -> anyhow::Result<Vec<Scene>> {
    let names = training_scenes(dataset, split).with_context(|| {
        format!(
            "bench quality trains on the dataset's `train` split and holds out its `val` \
             split ({})",
            dataset.root().display()
        )
    })?;
    if names.is_empty() {
        bail!(
            "split {split:?} of dataset {} is empty: bench quality needs train and val scenes",
            dataset.root().display()
        );
    }
    names
        .iter()
        .map(|n| dataset.load_scene(n).map_err(anyhow::Error::from))
        .collect()
}

/// Makes `out` ready: refuses a report already there unless `force`, which removes it.
fn prepare_out(out: &Path, force: bool) -> anyhow::Result<()> {
    let held = ["report.json", "report.md", "runs"]
        .iter()
        .any(|f| out.join(f).exists());
    if held {
        if !force {
            bail!(
                "{} already holds a report (report.json or runs/): pass --force to replace it, \
                 or choose another --out",
                out.display()
            );
        }
        for f in [
            "report.json",
            "report.md",
            "pr_curves.png",
            "training_curves.png",
        ] {
            let path = out.join(f);
            if path.exists() {
                std::fs::remove_file(&path)
                    .with_context(|| format!("removing {}", path.display()))?;
            }
        }
        for d in ["runs", "scenes"] {
            let path = out.join(d);
            if path.exists() {
                std::fs::remove_dir_all(&path)
                    .with_context(|| format!("removing {}", path.display()))?;
            }
        }
    }
    std::fs::create_dir_all(out.join("runs")).with_context(|| format!("creating {}", out.display()))
}

/// Runs `bench quality`.
pub fn run(args: QualityArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let mut base = config_from_file(&args.dataset, args.config.as_deref())?;
    base.train.split = TRAIN_SPLIT.into();
    base.train.seed = args.seed;
    let specs = rows::rows(&args.rows, &base, args.budget)?;
    let best_of = args
        .best_of
        .unwrap_or(if args.heldout.rewarded() { 4 } else { 1 });
    if best_of == 0 {
        bail!("--best-of must be at least 1");
    }
    if !args.dataset.exists() {
        synthesise_builtin(&args.dataset)?;
    }
    let dataset = Dataset::open(&args.dataset)
        .with_context(|| format!("opening dataset {}", args.dataset.display()))?;
    let scenes = Scenes {
        train: load_split(&dataset, TRAIN_SPLIT)?,
        heldout: load_split(&dataset, HELDOUT_SPLIT)?,
        dataset,
    };
    let gt = {
        let all: Vec<Scene> = scenes
            .train
            .iter()
            .chain(&scenes.heldout)
            .cloned()
            .collect();
        measure::GroundTruth::read(&scenes.dataset, &all)?
    };
    prepare_out(&args.out, args.force)?;
    eprintln!(
        "bench quality: {} rows on {} train and {} held-out scenes of {} (budget {})",
        specs.len(),
        scenes.train.len(),
        scenes.heldout.len(),
        args.dataset.display(),
        args.budget
    );
    let options = runs::Options {
        out: &args.out,
        center_field: args.center_field.as_deref(),
        segment: SegmentOptions {
            best_of,
            every_step: args.every_step,
            seed: args.seed,
            score: if args.heldout.rewarded() {
                MaskScore::Reward
            } else {
                MaskScore::Value
            },
            accepted_only: args.heldout.rewarded(),
            with_ncut: args.heldout == Heldout::RewardNcut,
        },
        heldout_reward: args.heldout.rewarded(),
    };
    let mut done: Vec<runs::RowOutcome> = Vec::with_capacity(specs.len());
    for (i, spec) in specs.iter().enumerate() {
        eprintln!("[{}/{}] {}: {}", i + 1, specs.len(), spec.name, spec.label);
        let outcome = runs::run_row(spec, &scenes, &done, &options)?;
        done.push(outcome);
    }
    // Evaluation of the finished rows: the only use of gt/.
    let results = done
        .iter()
        .map(|o| report::RowResult::evaluate(o, &scenes, &gt))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let context = report::Context {
        dataset: args.dataset.clone(),
        train_scenes: scenes.train.iter().map(|s| s.name.clone()).collect(),
        heldout_scenes: scenes.heldout.iter().map(|s| s.name.clone()).collect(),
        budget: args.budget,
        seed: args.seed,
        full_iterations: rows::iterations(args.budget, rows::FULL_ITERATIONS),
        ablation_iterations: rows::iterations(args.budget, rows::ABLATION_ITERATIONS),
        heldout: args.heldout,
        best_of,
        every_step: args.every_step,
        wall_s: 0.0,
    };
    let rendered = report::render_scenes(&args.out, &scenes, &done, &gt, args.render)?;
    report::write_figures(&args.out, &results, &done)?;
    let context = report::Context {
        wall_s: started.elapsed().as_secs_f64(),
        ..context
    };
    report::write(&args.out, &context, &results, &rendered)?;
    println!("{}", report::table(&results));
    eprintln!(
        "wrote {} in {:.0} s",
        args.out.join("report.md").display(),
        context.wall_s
    );
    Ok(())
}
