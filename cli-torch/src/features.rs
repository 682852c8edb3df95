//! `foundobj features project`: semantic superpoint features from posed RGB-D frames
//! (REFERENCE §1.4), written as `sp_feature` into every scene file and as `feature_dim` into
//! `dataset.toml`. Resumable per scene: a scene whose record (`features/<scene>.json`) names
//! the same extractor and projection settings is skipped.

use std::path::PathBuf;

use anyhow::{Context, bail};
use foundobj_cli::commands::features::{Command, ProjectArgs};
use foundobj_core::dataset::Dataset;
use foundobj_core::features::record::{read_record, write_record};
use foundobj_core::features::{ProjectionConfig, SceneFrames};
use foundobj_core::import::synthetic::SCAN_GENERATOR;
use foundobj_core::scene_file::{read_scene, write_scene};
use foundobj_models::device::ResolveDevice;
use foundobj_models::extractor::{Extractor, Preprocess};
use foundobj_models::feature_projection::{ProjectOptions, project_scene};
use indicatif::{ProgressBar, ProgressStyle};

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
