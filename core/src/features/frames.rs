//! The posed RGB-D frames of a scene, under `FRAMES/<scene>/`:
//!
//! ```text
//! FRAMES/<scene>/color/<i>.jpg     colour (.jpg, .jpeg or .png)
//! FRAMES/<scene>/depth/<i>.png     16-bit depth, millimetres
//! FRAMES/<scene>/pose/<i>.txt      4×4 camera-to-world
//! ```
//!
//! plus the intrinsics, which decide the layout:
//!
//! - **ScanNet** (SensReader's export): `FRAMES/<scene>/intrinsic/intrinsic_color.txt` and
//!   `intrinsic_depth.txt` (4×4), each for its own image size.
//! - **OpenScene** `scannet_2d` (320×240 colour and depth, every 20th frame): one
//!   `FRAMES/intrinsics.txt` for all scenes, shared by colour and depth. Without it, ScanNet's
//!   depth camera ([`Intrinsics::SCANNET_DEPTH_640X480`]) rescaled to the image sizes, as
//!   FoundObj does.
//!
//! ScanNet's importer axis-aligns the points with the scan's `axisAlignment`; the poses are in
//! the scan's original frame. When `FRAMES/<scene>/<scene>.txt` (the scan's metadata file, there
//! when the frames were exported into the scan folder) or `SCANS/<scene>/<scene>.txt` holds an
//! `axisAlignment`, poses are premultiplied by it.

use std::path::{Path, PathBuf};

use nalgebra::Matrix4;

use crate::features::camera::{Intrinsics, Pose};
use crate::import::scannet::read_axis_alignment;
use crate::{Error, Result};

/// Where a scene's intrinsics came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FramesLayout {
    /// ScanNet's SensReader export (`intrinsic/intrinsic_{color,depth}.txt`).
    ScanNet,
    /// OpenScene's `scannet_2d` (shared `intrinsics.txt`, or ScanNet's default camera).
    OpenScene,
}

/// The files of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameFiles {
    /// The shared file stem (frame number).
    pub stem: String,
    /// The colour image.
    pub color: PathBuf,
    /// The 16-bit depth PNG.
    pub depth: PathBuf,
    /// The camera-to-world pose.
    pub pose: PathBuf,
}

#[derive(Debug, Clone, PartialEq)]
enum IntrinsicsSource {
    /// Separate colour and depth intrinsics, each for its own image as stored.
    PerImage {
        color: Intrinsics,
        depth: Intrinsics,
    },
    /// One camera for colour and depth (`intrinsics.txt`), valid for images of the same size.
    Shared(Intrinsics),
    /// ScanNet's 640×480 depth camera, rescaled to each image's size.
    Default,
}

/// The frames of one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneFrames {
    /// Scene id.
    pub scene: String,
    /// Which layout the intrinsics follow.
    pub layout: FramesLayout,
    /// Frames in order (numeric stems sort numerically).
    pub frames: Vec<FrameFiles>,
    /// Axis alignment premultiplied to every pose, when the scan has one.
    pub alignment: Option<Matrix4<f64>>,
    intrinsics: IntrinsicsSource,
}

impl SceneFrames {
    /// Finds the frames of `scene` under `root` (see the module documentation); `scans`, when
    /// given, is the ScanNet scans folder the scene was imported from (for its axis alignment).
    /// Returns `Ok(None)` when `root/<scene>` does not exist; a folder with missing parts is an
    /// error naming the file.
    pub fn locate(root: &Path, scene: &str, scans: Option<&Path>) -> Result<Option<SceneFrames>> {
        let dir = root.join(scene);
        if !dir.is_dir() {
            return Ok(None);
        }
        for sub in ["color", "depth", "pose"] {
            if !dir.join(sub).is_dir() {
                return Err(Error::invalid(format!(
                    "{}: no {sub}/ folder (expected color/, depth/ and pose/)",
                    dir.display()
                )));
            }
        }
        let (layout, intrinsics) = if dir.join("intrinsic").is_dir() {
            let color = Intrinsics::read(&dir.join("intrinsic").join("intrinsic_color.txt"))?;
            let depth = Intrinsics::read(&dir.join("intrinsic").join("intrinsic_depth.txt"))?;
            (
                FramesLayout::ScanNet,
                IntrinsicsSource::PerImage { color, depth },
            )
        } else if root.join("intrinsics.txt").is_file() {
            (
                FramesLayout::OpenScene,
                IntrinsicsSource::Shared(Intrinsics::read(&root.join("intrinsics.txt"))?),
            )
        } else {
            (FramesLayout::OpenScene, IntrinsicsSource::Default)
        };
        let frames = list_frames(&dir)?;
        let meta = std::iter::once(dir.join(format!("{scene}.txt")))
            .chain(scans.map(|s| s.join(scene).join(format!("{scene}.txt"))))
            .find(|p| p.is_file());
        let alignment = match meta {
            Some(path) => read_axis_alignment(&path)?.map(|m| Matrix4::from_fn(|r, c| m[r][c])),
            None => None,
        };
        Ok(Some(SceneFrames {
            scene: scene.to_string(),
            layout,
            frames,
            alignment,
            intrinsics,
        }))
    }

    /// The colour and depth intrinsics for images of `color_size` and `depth_size`
    /// (`(width, height)`).
    pub fn intrinsics(
        &self,
        color_size: (u32, u32),
        depth_size: (u32, u32),
    ) -> Result<(Intrinsics, Intrinsics)> {
        match &self.intrinsics {
            IntrinsicsSource::PerImage { color, depth } => Ok((*color, *depth)),
            IntrinsicsSource::Shared(k) => {
                if color_size != depth_size {
                    return Err(Error::invalid(format!(
                        "scene {}: colour frames are {}×{} and depth frames {}×{}, but the \
                         layout has one intrinsics.txt for both (resize them to one size)",
                        self.scene, color_size.0, color_size.1, depth_size.0, depth_size.1
                    )));
                }
                Ok((*k, *k))
            }
            IntrinsicsSource::Default => {
                let k = Intrinsics::SCANNET_DEPTH_640X480;
                Ok((
                    k.rescaled((640, 480), color_size),
                    k.rescaled((640, 480), depth_size),
                ))
            }
        }
    }

    /// The camera-to-world pose of `frame` in the scene's (aligned) frame; `Ok(None)` for a
    /// frame ScanNet marked invalid.
    pub fn pose(&self, frame: &FrameFiles) -> Result<Option<Pose>> {
        Ok(Pose::read(&frame.pose)?.map(|p| match &self.alignment {
            Some(a) => Pose(a * p.0),
            None => p,
        }))
    }
}

/// Frames of `dir`: one per colour image, with its depth and pose files.
fn list_frames(dir: &Path) -> Result<Vec<FrameFiles>> {
    let color_dir = dir.join("color");
    let entries = std::fs::read_dir(&color_dir).map_err(|e| Error::io(&color_dir, e))?;
    let mut frames = Vec::new();
    for entry in entries {
        let path = entry.map_err(|e| Error::io(&color_dir, e))?.path();
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        if !matches!(ext.as_str(), "jpg" | "jpeg" | "png") {
            continue;
        }
        let Some(stem) = path.file_stem().map(|s| s.to_string_lossy().into_owned()) else {
            continue;
        };
        let depth = dir.join("depth").join(format!("{stem}.png"));
        let pose = dir.join("pose").join(format!("{stem}.txt"));
        for needed in [&depth, &pose] {
            if !needed.is_file() {
                return Err(Error::invalid(format!(
                    "frame {stem}: {} is missing (colour {} has no partner)",
                    needed.display(),
                    path.display()
                )));
            }
        }
        frames.push(FrameFiles {
            stem,
            color: path,
            depth,
            pose,
        });
    }
    if frames.is_empty() {
        return Err(Error::invalid(format!(
            "{}: no colour frames (.jpg, .jpeg or .png)",
            color_dir.display()
        )));
    }
    frames.sort_by(
        |a, b| match (a.stem.parse::<u64>(), b.stem.parse::<u64>()) {
            (Ok(x), Ok(y)) => x.cmp(&y),
            _ => a.stem.cmp(&b.stem),
        },
    );
    Ok(frames)
}
