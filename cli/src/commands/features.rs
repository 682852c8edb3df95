//! `foundobj features project`: semantic superpoint features from posed RGB-D frames
//! (REFERENCE §1.4), written as `sp_feature` into every scene file and as `feature_dim` into
//! `dataset.toml`. Resumable per scene: a scene whose record (`features/<scene>.json`) names
//! the same extractor and projection settings is skipped.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Subcommand;
use foundobj_core::dataset::Dataset;
use foundobj_core::features::record::{read_record, write_record};
use foundobj_core::features::{ProjectionConfig, SceneFrames};
use foundobj_core::import::synthetic::SCAN_GENERATOR;
use foundobj_core::scene_file::{read_scene, write_scene};
use foundobj_models::device::DeviceSpec;
use foundobj_models::extractor::{Extractor, IMAGENET_MEAN, IMAGENET_STD, Preprocess};
use foundobj_models::feature_projection::{ProjectOptions, project_scene};
use indicatif::{ProgressBar, ProgressStyle};

/// `foundobj features …`.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Project a 2-D model's features of posed RGB-D frames onto every scene's superpoints.
    Project(Box<ProjectArgs>),
}

/// Arguments of `foundobj features project`.
#[derive(clap::Args, Debug)]
pub struct ProjectArgs {
    /// The dataset folder (its scene files get `sp_feature`, its dataset.toml `feature_dim`).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Frames folder: FRAMES/<scene>/{color,depth,pose}/ in ScanNet's SensReader layout
    /// (with <scene>/intrinsic/) or OpenScene's scannet_2d layout (FRAMES/intrinsics.txt).
    #[arg(long)]
    pub frames: PathBuf,
    /// A TorchScript file mapping [B,3,H,W] to [B,C,h,w] (tools/export_dinov2.py makes
    /// DINOv2's), `rgb` for the built-in colour statistics per patch, or `precomputed` for
    /// maps computed elsewhere: one [C,h,w] float32 .npy per frame at
    /// FRAMES/<scene>/features/<frame>.npy (the frame's colour file stem), covering the frame.
    #[arg(long)]
    pub extractor: String,
    /// Device: cpu, cuda, cuda:N or auto.
    #[arg(long, default_value = "auto")]
    pub device: DeviceSpec,
    /// Frames per extractor batch.
    #[arg(long, default_value_t = 8)]
    pub batch_size: usize,
    /// Model input WIDTHxHEIGHT: frames are resized to cover it and centre-cropped
    /// (TorchScript extractors).
    #[arg(long, default_value = "1260x952", value_parser = parse_size)]
    pub input_size: (u32, u32),
    /// Channel means subtracted after scaling to [0, 1] (TorchScript extractors).
    #[arg(long, value_delimiter = ',', num_args = 3, default_values_t = IMAGENET_MEAN)]
    pub mean: Vec<f32>,
    /// Channel standard deviations divided by (TorchScript extractors).
    #[arg(long, value_delimiter = ',', num_args = 3, default_values_t = IMAGENET_STD)]
    pub std: Vec<f32>,
    /// Cell size in pixels of the `rgb` extractor.
    #[arg(long, default_value_t = 14)]
    pub rgb_patch: u32,
    /// ScanNet scans folder the scenes were imported from: SCANS/<scene>/<scene>.txt gives
    /// the axis alignment the importer applied (FRAMES/<scene>/<scene>.txt is used too).
    #[arg(long)]
    pub scans: Option<PathBuf>,
    /// Pixels near the image border that are not used.
    #[arg(long, default_value_t = ProjectionConfig::default().border_px)]
    pub border: u32,
    /// Visible iff |z − depth| ≤ TOL · depth.
    #[arg(long, default_value_t = ProjectionConfig::default().depth_tolerance)]
    pub depth_tolerance: f32,
    /// Depth PNG units per metre.
    #[arg(long, default_value_t = ProjectionConfig::default().depth_scale)]
    pub depth_scale: f32,
    /// Use every N-th frame of each scene (in frame order).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub frame_step: u32,
    /// Redo scenes that already have a record from the same extractor.
    #[arg(long)]
    pub force: bool,
}

impl ProjectArgs {
    /// The defaults of `foundobj features project --dataset DATASET --frames FRAMES
    /// --extractor precomputed --device cpu`.
    pub fn precomputed_at(dataset: &std::path::Path, frames: &std::path::Path) -> Self {
        #[derive(clap::Parser)]
        struct Wrapper {
            #[command(flatten)]
            args: ProjectArgs,
        }
        let (d, f) = (dataset.to_string_lossy(), frames.to_string_lossy());
        <Wrapper as clap::Parser>::parse_from([
            "features-project",
            "--dataset",
            &d,
            "--frames",
            &f,
            "--extractor",
            "precomputed",
            "--device",
            "cpu",
        ])
        .args
    }
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("{s:?}: expected WIDTHxHEIGHT"))?;
    match (w.parse(), h.parse()) {
        (Ok(w), Ok(h)) if w > 0 && h > 0 => Ok((w, h)),
        _ => Err(format!(
            "{s:?}: expected WIDTHxHEIGHT with positive integers"
        )),
    }
}

/// Runs `foundobj features …`.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Project(args) => project(*args),
    }
}

/// Runs `foundobj features project` with `args`.
pub fn project(args: ProjectArgs) -> anyhow::Result<()> {
    let mut dataset = Dataset::open(&args.dataset)?;
    if let Some(generator) = &dataset.manifest().synth_generator
        && generator != SCAN_GENERATOR
    {
        bail!(
            "{} was made by scan generator {generator:?}, whose frames this version ({}) \
             does not read; regenerate it: foundobj synth scenes --out {} --fidelity scan --force",
            args.dataset.display(),
            SCAN_GENERATOR,
            args.dataset.display()
        );
    }
    let device = args.device.resolve()?;
    let extractor = if args.extractor == "rgb" {
        Extractor::rgb(args.rgb_patch, device)?
    } else if args.extractor == "precomputed" {
        Extractor::precomputed(&args.frames, device)?
    } else {
        let preprocess = Preprocess {
            size: Some(args.input_size),
            mean: [args.mean[0], args.mean[1], args.mean[2]],
            std: [args.std[0], args.std[1], args.std[2]],
        };
        Extractor::torchscript(&PathBuf::from(&args.extractor), preprocess, device)?
    };
    let dim = extractor.feature_dim();
    tracing::info!(
        extractor = extractor.describe(),
        dim,
        ?device,
        "extractor ready"
    );
    let options = ProjectOptions {
        projection: ProjectionConfig {
            border_px: args.border,
            depth_tolerance: args.depth_tolerance,
            depth_scale: args.depth_scale,
            ..ProjectionConfig::default()
        },
        batch_size: args.batch_size,
        point_features: false,
    };

    // What a scene's record must match to be skipped on a rerun.
    let settings = format!(
        "{}; frame step {}, border {} px, depth tolerance {}, depth scale {}",
        extractor.describe(),
        args.frame_step,
        args.border,
        args.depth_tolerance,
        args.depth_scale
    );
    let scenes = dataset.scene_names();
    let mut located = Vec::new();
    for scene in &scenes {
        let mut frames = SceneFrames::locate(&args.frames, scene, args.scans.as_deref())?;
        if let Some(f) = &mut frames {
            f.frames = f
                .frames
                .iter()
                .step_by(args.frame_step as usize)
                .cloned()
                .collect();
        }
        located.push((scene.clone(), frames));
    }
    let total: u64 = located
        .iter()
        .filter_map(|(_, f)| f.as_ref())
        .map(|f| f.frames.len() as u64)
        .sum();
    let bar = ProgressBar::new(total).with_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} frames {elapsed} eta {eta} {msg}",
        )
        .expect("a valid template"),
    );
    bar.set_prefix("features");
    let (mut done, mut skipped, mut without) = (0usize, 0usize, Vec::new());
    for (scene, frames) in located {
        let path = dataset.scene_path(&scene);
        let Some(frames) = frames else {
            tracing::warn!(%scene, "no frames folder: the scene gets no features");
            let mut s = read_scene(&path)?;
            s.sp_feature = None;
            write_scene(&path, &s)?;
            without.push(scene);
            continue;
        };
        if !args.force
            && let Some(record) = read_record(dataset.root(), &scene)?
            && record.extractor == settings
            && (record.points_observed == 0
                || read_scene(&path)?.sp_feature.is_some_and(|f| f.dim == dim))
        {
            bar.inc(frames.frames.len() as u64);
            skipped += 1;
            if record.points_observed == 0 {
                without.push(scene);
            }
            continue;
        }
        bar.set_message(scene.clone());
        let mut s = read_scene(&path)?;
        let out = project_scene(&s, &frames, &extractor, &options, &|n| bar.inc(n))
            .with_context(|| format!("scene {scene}"))?;
        let record = out.record(&settings);
        if record.points_observed == 0 {
            tracing::warn!(%scene, "no point is visible in any frame: the scene gets no features");
            s.sp_feature = None;
            without.push(scene.clone());
        } else {
            let fraction = record.points_observed as f64 / record.points as f64;
            if fraction < 0.5 {
                tracing::warn!(
                    %scene,
                    observed = format!("{:.1}%", 100.0 * fraction),
                    "few points were seen in any frame; if the scene was imported with ScanNet's \
                     axis alignment, pass --scans"
                );
            }
            s.sp_feature = Some(out.sp_feature);
        }
        write_scene(&path, &s)?;
        write_record(dataset.root(), &scene, &record)?;
        done += 1;
    }
    bar.finish_and_clear();

    let manifest = dataset.manifest_mut();
    manifest.feature_dim = dim;
    manifest.without_features.retain(|s| without.contains(s));
    for s in &without {
        dataset.mark_without_features(s);
    }
    dataset.save_manifest()?;
    // Every scene must now load with the manifest's feature dimension.
    for scene in &scenes {
        dataset.load_scene(scene)?;
    }
    if done + skipped == 0 && !scenes.is_empty() {
        bail!(
            "no scene of {} has frames under {}",
            args.dataset.display(),
            args.frames.display()
        );
    }
    println!(
        "features: {done} scene(s) projected, {skipped} already done, {} without features; \
         feature_dim = {dim}",
        without.len()
    );
    Ok(())
}
