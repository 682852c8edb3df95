//! `foundobj synth`: synthetic data.

use std::path::PathBuf;

use anyhow::Context;
use clap::Subcommand;
use foundobj_core::import::synthetic::{SynthDatasetParams, write_synthetic_dataset};
use foundobj_core::prepare::PrepareConfig;
use foundobj_core::synth::{FeatureParams, RoomParams};
use indicatif::{ProgressBar, ProgressStyle};

/// What to synthesise.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Indoor rooms (floor, walls, furniture of the ScanNet classes, touching same-class
    /// objects, flat objects against walls) as a complete prepared dataset with ScanNet-format
    /// ground truth in gt/ and simulated DINOv2-like superpoint features.
    Scenes(ScenesArgs),
}

/// Arguments of `foundobj synth scenes`.
#[derive(clap::Args, Debug)]
pub struct ScenesArgs {
    /// Output dataset folder (dataset.toml, scenes/, gt/).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of rooms.
    #[arg(long, default_value_t = 8)]
    pub scenes: usize,
    /// Dataset seed: the same seed gives the same dataset, byte for byte.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Rooms in the val split (default: a quarter, the last ones).
    #[arg(long)]
    pub val_scenes: Option<usize>,
    /// Dimension of the simulated semantic features.
    #[arg(long, default_value_t = 32)]
    pub feature_dim: usize,
    /// Fewest vertices per room.
    #[arg(long, default_value_t = 20_000)]
    pub min_points: usize,
    /// Most vertices per room.
    #[arg(long, default_value_t = 150_000)]
    pub max_points: usize,
    /// Replace a dataset already at --out.
    #[arg(long)]
    pub force: bool,
}

/// Runs `foundobj synth …`.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Scenes(args) => scenes(args),
    }
}

fn scenes(args: ScenesArgs) -> anyhow::Result<()> {
    let params = SynthDatasetParams {
        scenes: args.scenes,
        seed: args.seed,
        val_scenes: args.val_scenes,
        room: RoomParams {
            min_points: args.min_points,
            max_points: args.max_points,
            ..RoomParams::default()
        },
        features: FeatureParams {
            dim: args.feature_dim,
            ..FeatureParams::default()
        },
        prepare: PrepareConfig::default(),
        force: args.force,
    };
    let bar = ProgressBar::new(args.scenes as u64).with_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} scenes {elapsed} {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix("synth");
    let start = std::time::Instant::now();
    let dataset = write_synthetic_dataset(&args.out, &params, &|name| {
        bar.set_message(name.to_string());
        bar.inc(1);
    })
    .with_context(|| {
        format!(
            "synthesising {} scenes into {}",
            args.scenes,
            args.out.display()
        )
    })?;
    bar.finish_and_clear();
    eprintln!(
        "wrote {} scenes to {} in {:.1} s",
        dataset.scene_names().len(),
        args.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
