//! `foundobj features project`: semantic superpoint features from posed RGB-D frames
//! (REFERENCE §1.4), written as `sp_feature` into every scene file and as `feature_dim` into
//! `dataset.toml`. Resumable per scene: a scene whose record (`features/<scene>.json`) names
//! the same extractor and projection settings is skipped.
//!
//! The arguments live here; the command runs in `foundobj-torch` (it loads a 2-D model).

use std::path::PathBuf;

use clap::Subcommand;
use foundobj_core::device::DeviceSpec;
use foundobj_core::features::{IMAGENET_MEAN, IMAGENET_STD, ProjectionConfig};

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
