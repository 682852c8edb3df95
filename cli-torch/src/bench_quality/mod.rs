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

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, bail};
use foundobj_core::Scene;
use foundobj_core::dataset::Dataset;
use foundobj_training::config::training_scenes;
use foundobj_training::inference::{MaskScore, SegmentOptions};

use foundobj_cli::commands::bench::quality::{Heldout, QualityArgs};
use foundobj_cli::commands::train::synthesise_builtin;

use crate::train::config_from_file;

/// The split trained on.
pub const TRAIN_SPLIT: &str = "train";
/// The split held out.
pub const HELDOUT_SPLIT: &str = "val";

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
