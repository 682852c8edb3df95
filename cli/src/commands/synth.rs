//! `foundobj synth`: synthetic data.

use std::path::PathBuf;

use anyhow::Context;
use clap::Subcommand;
use foundobj_core::Mesh;
use foundobj_core::baseline::{ncut_predictions, superpoint_masks};
use foundobj_core::dataset::Dataset;
use foundobj_core::import::synthetic::{
    Fidelity, SynthDatasetParams, frames_dir, write_synthetic_dataset,
};
use foundobj_core::ncut::NcutConfig;
use foundobj_core::ply::read_ply;
use foundobj_core::prepare::PrepareConfig;
use foundobj_core::synth::objects::{
    ObjectDataParams, SampleKind, generate_object_samples, write_sample,
};
use foundobj_core::synth::report::realism_report;
use foundobj_core::synth::scan::ScanParams;
use foundobj_core::synth::{FeatureParams, RoomParams};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

/// What to synthesise.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Indoor rooms (floor, walls, furniture of the ScanNet classes, touching same-class
    /// objects, flat objects against walls) as a complete prepared dataset with ScanNet-format
    /// ground truth in gt/ and simulated DINOv2-like superpoint features.
    Scenes(ScenesArgs),
    /// Centre-field training samples (REFERENCE §3.5): scans of procedural furniture (and of
    /// any meshes given) on a floor, before a wall, among clutter, cut into the five sample
    /// kinds `object`, `box`, `fragment`, `crop`, `multi` (`DIR/<scene>/<kind>.ply` + `.json`).
    Objects(ObjectsArgs),
    /// How much a dataset looks like a real scan (reads gt/: evaluation side): superpoints
    /// straddling instances, the feature cosines of adjacent superpoints by how their objects
    /// relate, the NCut baseline's AP and how its misses split.
    Report(ReportArgs),
}

/// Arguments of `foundobj synth report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// The dataset folder (with gt/).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Only this split (default: every scene).
    #[arg(long)]
    pub split: Option<String>,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `foundobj synth objects`.
#[derive(clap::Args, Debug)]
pub struct ObjectsArgs {
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of object scenes (each gives up to five samples).
    #[arg(long, default_value_t = 100)]
    pub samples: usize,
    /// Seed: the same seed gives the same samples.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Folder of extra triangle meshes (`*.ply`, z up) used as main objects.
    #[arg(long)]
    pub meshes: Option<PathBuf>,
    /// Up axis of the --meshes (`y` meshes are turned to z up).
    #[arg(long, default_value = "z", value_parser = ["y", "z"])]
    pub mesh_up: String,
    /// Probability that a scene's main object is one of --meshes.
    #[arg(long, default_value_t = 0.3)]
    pub mesh_probability: f64,
    /// Write into a folder that already holds samples.
    #[arg(long)]
    pub force: bool,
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
    /// Dimension of the simulated semantic features (0: none, as a scan without images).
    #[arg(long, default_value_t = 32)]
    pub feature_dim: usize,
    /// Fewest vertices per room (--fidelity parts only, default 20000; a scan's follow from
    /// its surfaces).
    #[arg(long)]
    pub min_points: Option<usize>,
    /// Most vertices per room (--fidelity parts only, default 150000).
    #[arg(long)]
    pub max_points: Option<usize>,
    /// How rooms are made: `scan` sweeps a virtual RGB-D camera through each room and fuses
    /// one mesh (objects melt into floor, walls and each other; frames and simulated
    /// foundation-model feature maps under DIR/frames/, projected onto the superpoints as a
    /// real scan's would be); `parts` gives every part its own mesh and class-prototype
    /// superpoint features.
    #[arg(long, default_value = "scan", value_parser = ["scan", "parts"])]
    pub fidelity: String,
    /// Frames the scan fuses per room (every second one is kept on disk; --fidelity scan).
    #[arg(long, default_value_t = ScanParams::default().frames)]
    pub scan_frames: usize,
    /// Replace a dataset already at --out.
    #[arg(long)]
    pub force: bool,
}

impl ScenesArgs {
    /// The defaults of `foundobj synth scenes --out OUT`.
    pub fn default_at(out: PathBuf) -> Self {
        #[derive(clap::Parser)]
        struct Wrapper {
            #[command(flatten)]
            args: ScenesArgs,
        }
        let out = out.to_string_lossy().to_string();
        <Wrapper as clap::Parser>::parse_from(["synth-scenes", "--out", &out]).args
    }
}

/// Runs `foundobj synth …`.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Scenes(args) => scenes(args),
        Command::Objects(args) => objects(args),
        Command::Report(args) => report(args),
    }
}

fn report(args: ReportArgs) -> anyhow::Result<()> {
    let dataset = Dataset::open(&args.dataset)
        .with_context(|| format!("opening {}", args.dataset.display()))?;
    let names = match &args.split {
        Some(split) => dataset.split(split)?.to_vec(),
        None => dataset.scene_names(),
    };
    let loaded = names
        .par_iter()
        .map(|name| -> anyhow::Result<_> {
            let scene = dataset.load_scene(name)?;
            let gt = dataset
                .read_gt(name, scene.num_points())?
                .with_context(|| format!("scene {name} has no ground truth in gt/"))?;
            let ncut = match scene.sp_feature {
                Some(_) => Some(ncut_predictions(&scene, &NcutConfig::default())?),
                None => None,
            };
            let floor = superpoint_masks(&scene, 100);
            Ok((scene, gt, ncut, floor))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let refs: Vec<_> = loaded
        .iter()
        .map(|(s, g, n, f)| (s, g.as_slice(), n.as_ref(), f))
        .collect();
    let report = realism_report(&refs)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{report}");
    }
    Ok(())
}

fn scenes(args: ScenesArgs) -> anyhow::Result<()> {
    let scan = args.fidelity == "scan";
    if scan && (args.min_points.is_some() || args.max_points.is_some()) {
        anyhow::bail!(
            "--min-points and --max-points size the parts generator's rooms; a scan's vertex \
             count follows from the room it fuses (pass --fidelity parts to use them)"
        );
    }
    let params = SynthDatasetParams {
        scenes: args.scenes,
        seed: args.seed,
        val_scenes: args.val_scenes,
        room: if scan {
            // A scan's vertex count follows from the room's surface, not from a budget.
            RoomParams::scanned()
        } else {
            let d = RoomParams::default();
            RoomParams {
                min_points: args.min_points.unwrap_or(d.min_points),
                max_points: args.max_points.unwrap_or(d.max_points),
                ..d
            }
        },
        fidelity: if scan {
            Fidelity::Scan(ScanParams {
                frames: args.scan_frames,
                ..ScanParams::default()
            })
        } else {
            Fidelity::Parts
        },
        features: FeatureParams {
            dim: args.feature_dim,
            ..if scan {
                FeatureParams::scanned()
            } else {
                FeatureParams::default()
            }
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
    if scan && args.feature_dim > 0 {
        // The scenes' features come from the frames' maps through the projection, exactly
        // as a real scan's would (`features project`, in the tensor binary).
        let frames = frames_dir(&args.out);
        let arg = std::ffi::OsStr::new;
        crate::siblings::run_torch(&[
            arg("features"),
            arg("project"),
            arg("--dataset"),
            args.out.as_os_str(),
            arg("--frames"),
            frames.as_os_str(),
            arg("--extractor"),
            arg("precomputed"),
            arg("--device"),
            arg("cpu"),
        ])
        .context("projecting the simulated feature maps")?;
    }
    eprintln!(
        "wrote {} scenes to {} in {:.1} s",
        dataset.scene_names().len(),
        args.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

fn load_meshes(dir: &std::path::Path, y_up: bool) -> anyhow::Result<Vec<(String, Mesh)>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading meshes folder {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case("ply")))
        .collect();
    paths.sort();
    let mut out = Vec::new();
    for p in paths {
        let mut mesh = read_ply(&p).with_context(|| format!("reading mesh {}", p.display()))?;
        if y_up {
            // (x, y, z) y-up → (x, −z, y) z-up, a proper rotation.
            for v in &mut mesh.vertices {
                *v = [v[0], -v[2], v[1]];
            }
        }
        anyhow::ensure!(
            mesh.has_faces(),
            "{} has no faces: meshes must be triangle meshes",
            p.display()
        );
        let name = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        out.push((name, mesh));
    }
    anyhow::ensure!(!out.is_empty(), "no *.ply meshes in {}", dir.display());
    Ok(out)
}

fn objects(args: ObjectsArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.samples > 0, "--samples must be at least 1");
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.mesh_probability),
        "--mesh-probability {} is not in [0, 1]",
        args.mesh_probability
    );
    let manifest = args.out.join("objects.json");
    anyhow::ensure!(
        args.force || !manifest.exists(),
        "{} already holds samples (pass --force to overwrite)",
        args.out.display()
    );
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let meshes = match &args.meshes {
        Some(dir) => load_meshes(dir, args.mesh_up == "y")?,
        None => Vec::new(),
    };
    let params = ObjectDataParams {
        mesh_probability: args.mesh_probability,
        ..ObjectDataParams::default()
    };
    let bar = ProgressBar::new(args.samples as u64).with_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} scenes {elapsed} eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix("synth objects");
    let start = std::time::Instant::now();
    let counts: Vec<Vec<SampleKind>> = (0..args.samples)
        .into_par_iter()
        .map(|i| {
            let seed = args.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (i as u64).wrapping_add(1);
            let samples = generate_object_samples(seed, &params, &meshes);
            let dir = args.out.join(format!("{i:06}"));
            for s in &samples {
                write_sample(&dir, s).with_context(|| format!("writing {}", dir.display()))?;
            }
            bar.inc(1);
            Ok(samples.iter().map(|s| s.kind).collect())
        })
        .collect::<anyhow::Result<_>>()?;
    bar.finish_and_clear();
    let per_kind: std::collections::BTreeMap<&str, usize> = SampleKind::ALL
        .iter()
        .map(|k| {
            (
                k.name(),
                counts.iter().flatten().filter(|x| *x == k).count(),
            )
        })
        .collect();
    let info = serde_json::json!({
        "scenes": args.samples,
        "seed": args.seed,
        "meshes": meshes.iter().map(|m| m.0.clone()).collect::<Vec<_>>(),
        "samples_per_kind": per_kind,
        "params": params,
    });
    std::fs::write(&manifest, serde_json::to_string_pretty(&info)?)
        .with_context(|| format!("writing {}", manifest.display()))?;
    eprintln!(
        "wrote {} samples of {} scenes to {} in {:.1} s: {per_kind:?}",
        per_kind.values().sum::<usize>(),
        args.samples,
        args.out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
