//! `foundobj baseline`: the reference baselines as ScanNet prediction files.

use std::path::PathBuf;

use anyhow::Context;
use clap::Subcommand;
use foundobj_core::baseline::{ncut_predictions, superpoint_masks};
use foundobj_core::dataset::Dataset;
use foundobj_core::export::write_prediction_files;
use foundobj_core::ncut::NcutConfig;
use indicatif::ProgressBar;
use rayon::prelude::*;

/// Which baseline.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// UnScene3D-style iterative NCut on the semantic superpoint features (REFERENCE §5).
    Ncut(NcutArgs),
    /// The trivial floor: every superpoint of at least --min-points points is a mask.
    Superpoints(SuperpointArgs),
}

/// Where to read and write.
#[derive(clap::Args, Debug)]
pub struct Io {
    /// The dataset folder.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Prediction folder to write (PRED_DIR/<scene>.txt + PRED_DIR/pred_mask/).
    #[arg(long)]
    pub out: PathBuf,
    /// Only this split (default: every scene of the dataset).
    #[arg(long)]
    pub split: Option<String>,
}

/// Arguments of `foundobj baseline ncut`.
#[derive(clap::Args, Debug)]
pub struct NcutArgs {
    #[command(flatten)]
    io: Io,
    /// Binarisation threshold of the normalised affinity.
    #[arg(long, default_value_t = 0.8)]
    tau: f64,
    /// Bipartitions per scene.
    #[arg(long, default_value_t = 20)]
    iterations: usize,
}

/// Arguments of `foundobj baseline superpoints`.
#[derive(clap::Args, Debug)]
pub struct SuperpointArgs {
    #[command(flatten)]
    io: Io,
    /// Smallest superpoint (points) that becomes a mask.
    #[arg(long, default_value_t = 100)]
    min_points: usize,
}

/// Runs `foundobj baseline …`.
pub fn run(command: Command) -> anyhow::Result<()> {
    let (io, ncut) = match &command {
        Command::Ncut(a) => (
            &a.io,
            Some(NcutConfig {
                tau: a.tau,
                max_iterations: a.iterations,
                ..NcutConfig::default()
            }),
        ),
        Command::Superpoints(a) => (&a.io, None),
    };
    let dataset =
        Dataset::open(&io.dataset).with_context(|| format!("opening {}", io.dataset.display()))?;
    let scenes = match &io.split {
        Some(split) => dataset.split(split)?.to_vec(),
        None => dataset.scene_names(),
    };
    std::fs::create_dir_all(&io.out).with_context(|| format!("creating {}", io.out.display()))?;
    let bar = ProgressBar::new(scenes.len() as u64);
    let counts = scenes
        .par_iter()
        .map(|name| -> anyhow::Result<usize> {
            let scene = dataset.load_scene(name)?;
            let pred = match (&command, &ncut) {
                (Command::Superpoints(a), _) => superpoint_masks(&scene, a.min_points),
                (_, Some(config)) => ncut_predictions(&scene, config)?,
                _ => unreachable!("ncut arguments always carry a config"),
            };
            write_prediction_files(&io.out, name, scene.num_points(), &pred)?;
            bar.inc(1);
            Ok(pred.instances.len())
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    bar.finish_and_clear();
    eprintln!(
        "wrote {} masks for {} scenes to {}",
        counts.iter().sum::<usize>(),
        scenes.len(),
        io.out.display()
    );
    Ok(())
}
