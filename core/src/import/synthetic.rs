//! The built-in synthetic dataset: rooms from [`crate::synth`], prepared like any mesh
//! (superpoints, neighbours, adjacency), with simulated DINOv2-like superpoint features and
//! ScanNet-format ground truth in `gt/`.

use std::path::Path;

use rayon::prelude::*;

use crate::dataset::{Dataset, DatasetManifest};
use crate::prepare::{PrepareConfig, prepare_scene};
use crate::synth::scan::{ScanParams, scan_room, write_frames};
use crate::synth::{FeatureParams, RoomParams, generate_room, simulate_sp_features};
use crate::{Error, Result};

/// What to synthesise.
#[derive(Debug, Clone)]
pub struct SynthDatasetParams {
    /// Number of rooms.
    pub scenes: usize,
    /// Seed of the whole dataset; every room and its features derive from it.
    pub seed: u64,
    /// Rooms in the `val` split (the last ones); default a quarter, at least one of two or more.
    pub val_scenes: Option<usize>,
    /// Room generator parameters.
    pub room: RoomParams,
    /// Feature simulator parameters (`class_seed` is replaced by one derived from `seed`).
    pub features: FeatureParams,
    /// Superpoint and graph parameters.
    pub prepare: PrepareConfig,
    /// How the rooms are made.
    pub fidelity: Fidelity,
    /// Replace an existing dataset at the output folder.
    pub force: bool,
}

/// How synthetic rooms are made.
#[derive(Debug, Clone, PartialEq)]
pub enum Fidelity {
    /// Scanned: a virtual RGB-D sweep fused into one mesh ([`crate::synth::scan`]); the
    /// frames and simulated feature maps are written under `DATASET/frames/`, and the scenes
    /// get `sp_feature` only from the feature projection run on them afterwards.
    Scan(ScanParams),
    /// The parts generator: every part its own mesh, class-prototype features per superpoint
    /// ([`crate::synth::simulate_sp_features`]).
    Parts,
}

/// The generator version written into a scanned dataset's manifest; commands that read its
/// frames refuse another.
pub const SCAN_GENERATOR: &str = "scan-1";

/// Where a synthetic dataset keeps its frames.
pub fn frames_dir(dataset_root: &Path) -> std::path::PathBuf {
    dataset_root.join("frames")
}

/// A well-mixed 64-bit seed for item `i` of stream `stream` under `seed` (splitmix64).
fn derive_seed(seed: u64, stream: u64, i: u64) -> u64 {
    let mut z =
        seed ^ stream.wrapping_mul(0xA076_1D64_78BD_642F) ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The name of synthetic scene `i`.
pub fn scene_name(i: usize) -> String {
    format!("scene{i:04}_00")
}

/// Writes the dataset to `out`, calling `on_scene` after each scene is written.
pub fn write_synthetic_dataset(
    out: &Path,
    params: &SynthDatasetParams,
    on_scene: &(dyn Fn(&str) + Sync),
) -> Result<Dataset> {
    if params.scenes == 0 {
        return Err(Error::invalid("--scenes must be at least 1"));
    }
    if out.join("dataset.toml").exists() {
        if !params.force {
            return Err(Error::invalid(format!(
                "{} already holds a dataset; remove it, choose another folder, or pass --force",
                out.display()
            )));
        }
        for sub in ["scenes", "gt", "frames", "features"] {
            let dir = out.join(sub);
            if dir.exists() {
                std::fs::remove_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
            }
        }
        let manifest = out.join("dataset.toml");
        std::fs::remove_file(&manifest).map_err(|e| Error::io(&manifest, e))?;
    }
    let val = params.val_scenes.unwrap_or(if params.scenes >= 2 {
        params.scenes.div_ceil(4)
    } else {
        0
    });
    if val >= params.scenes && params.scenes > 0 && params.val_scenes.is_some() {
        return Err(Error::invalid(format!(
            "{val} val scenes leave no training scene of {}",
            params.scenes
        )));
    }
    let mut features = params.features.clone();
    features.class_seed = derive_seed(params.seed, 1, 0);
    let mut dataset = Dataset::create(
        out,
        DatasetManifest {
            name: out
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "synth".into()),
            // Scanned rooms get their features from the projection run afterwards.
            feature_dim: match params.fidelity {
                Fidelity::Scan(_) => 0,
                Fidelity::Parts => features.dim,
            },
            provenance: match &params.fidelity {
                Fidelity::Scan(scan) => format!(
                    "foundobj synth scenes --scenes {} --seed {} --fidelity scan; generator \
                     {SCAN_GENERATOR}; room {:?}; scan {scan:?}; features {features:?}",
                    params.scenes, params.seed, params.room
                ),
                Fidelity::Parts => format!(
                    "foundobj synth scenes --scenes {} --seed {} --fidelity parts; room {:?}; \
                     features {features:?}",
                    params.scenes, params.seed, params.room
                ),
            },
            synth_generator: match params.fidelity {
                Fidelity::Scan(_) => Some(SCAN_GENERATOR.to_string()),
                Fidelity::Parts => None,
            },
            splits: Default::default(),
            without_features: Vec::new(),
        },
    )?;
    (0..params.scenes)
        .into_par_iter()
        .try_for_each(|i| -> Result<()> {
            let name = scene_name(i);
            let room_seed = derive_seed(params.seed, 0, i as u64);
            let room = match &params.fidelity {
                Fidelity::Scan(scan) => {
                    let scanned = scan_room(room_seed, &params.room, scan, &features)?;
                    write_frames(&frames_dir(out).join(&name), &scanned)?;
                    scanned.room
                }
                Fidelity::Parts => generate_room(room_seed, &params.room)?,
            };
            let prepared = prepare_scene(&name, &room.mesh, None, &params.prepare)?;
            let mut scene = prepared.scene;
            let k = scene.num_superpoints();
            // Dimension 0: no semantic features, as a user's scan without images.
            if features.dim > 0 && params.fidelity == Fidelity::Parts {
                scene.sp_feature = Some(simulate_sp_features(
                    &room,
                    &scene.superpoint,
                    k,
                    &features,
                    derive_seed(params.seed, 2, i as u64),
                )?);
            }
            dataset.write_scene(&scene)?;
            dataset.write_gt(&name, &room.gt_values())?;
            on_scene(&name);
            Ok(())
        })?;
    for i in 0..params.scenes {
        dataset.add_to_split(
            if i + val >= params.scenes {
                "val"
            } else {
                "train"
            },
            &scene_name(i),
        );
    }
    dataset.save_manifest()?;
    Ok(dataset)
}
