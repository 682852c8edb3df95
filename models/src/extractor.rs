//! 2-D feature extractors for the multi-view projection (REFERENCE §1.4).
//!
//! An extractor maps a batch of colour frames to a feature map `[B, C, h, w]` that covers each
//! whole frame. Two kinds:
//!
//! - **TorchScript**: any module saved with `torch.jit.script`/`torch.jit.trace` whose
//!   `forward` maps a normalised `[B, 3, H, W]` float batch to `[B, C, h, w]`
//!   (`tools/export_dinov2.py` exports DINOv2 ViT-B/14 with registers this way). Frames are
//!   prepared by [`Preprocess`]: the REFERENCE defaults resize aspect-preserving so that the
//!   frame covers 1260×952 (bilinear, antialiased), centre-crop to 1260×952 (a 90×68 patch grid
//!   for a /14 ViT), scale to `[0, 1]` and normalise with ImageNet's mean and std.
//! - **`rgb`**: no model. Colour statistics per `patch×patch` cell (mean and standard
//!   deviation of each normalised channel: 6 features), for machines without a model file.
//!
//! As in FoundObj, the map is treated as covering the full frame even though the centre crop
//! trims a few pixels of the long side (4.5 of 1269 for a 4:3 frame, 0.35 % per side).

use std::path::{Path, PathBuf};

use foundobj_core::features::{ColorImage, FrameFiles};
use tch::{CModule, Device, Kind, Tensor};

pub use foundobj_core::features::{IMAGENET_MEAN, IMAGENET_STD};

/// Errors of the extractors and the projection built on them.
#[derive(Debug, thiserror::Error)]
pub enum FeatureError {
    /// Reading frames or scene files failed.
    #[error(transparent)]
    Core(#[from] foundobj_core::Error),
    /// libtorch failed (a model that does not accept the input, out of memory, …).
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// A model file that cannot be used.
    #[error("{}: {problem}", path.display())]
    Model {
        /// The model file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// Inputs the extractor or the projection cannot take.
    #[error("{0}")]
    Input(String),
}

/// How frames are prepared for a TorchScript extractor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Preprocess {
    /// `(width, height)` fed to the model: the frame is resized (aspect-preserving,
    /// bilinear with antialiasing) to cover it, then centre-cropped to it. `None` feeds the
    /// frame at its own size.
    pub size: Option<(u32, u32)>,
    /// Per-channel mean subtracted after scaling to `[0, 1]`.
    pub mean: [f32; 3],
    /// Per-channel standard deviation divided by.
    pub std: [f32; 3],
}

impl Default for Preprocess {
    /// REFERENCE §1.4: 1260×952, ImageNet normalisation.
    fn default() -> Self {
        Preprocess {
            size: Some((1260, 952)),
            mean: IMAGENET_MEAN,
            std: IMAGENET_STD,
        }
    }
}

impl Preprocess {
    /// A batch of equally sized frames as the normalised `[B, 3, H, W]` float model input.
    pub fn apply(&self, images: &[&ColorImage], device: Device) -> Result<Tensor, FeatureError> {
        let Some(first) = images.first() else {
            return Err(FeatureError::Input("an empty batch of frames".into()));
        };
        let (w, h) = (first.width, first.height);
        if let Some(bad) = images.iter().find(|i| (i.width, i.height) != (w, h)) {
            return Err(FeatureError::Input(format!(
                "frames of one batch must share a size: {w}×{h} and {}×{}",
                bad.width, bad.height
            )));
        }
        let bytes: Vec<u8> = images.iter().flat_map(|i| i.data.iter().copied()).collect();
        let mut x = Tensor::from_slice(&bytes)
            .to_device(device)
            .view([images.len() as i64, h as i64, w as i64, 3])
            .permute([0, 3, 1, 2])
            .to_kind(Kind::Float)
            / 255.0;
        if let Some((tw, th)) = self.size
            && (tw, th) != (w, h)
        {
            // Cover: the short side (relative to the target) matches, the other is truncated
            // as torchvision's Resize(int) does; then a centre crop (torchvision's rounding).
            let (rw, rh) = if w as u64 * th as u64 >= tw as u64 * h as u64 {
                ((th as f64 * w as f64 / h as f64) as i64, th as i64)
            } else {
                (tw as i64, (tw as f64 * h as f64 / w as f64) as i64)
            };
            x = x.internal_upsample_bilinear2d_aa([rh, rw], false, None, None);
            let top = ((rh - th as i64) as f64 / 2.0).round_ties_even() as i64;
            let left = ((rw - tw as i64) as f64 / 2.0).round_ties_even() as i64;
            x = x.narrow(2, top, th as i64).narrow(3, left, tw as i64);
        }
        let mean = Tensor::from_slice(&self.mean)
            .to_device(device)
            .view([1, 3, 1, 1]);
        let std = Tensor::from_slice(&self.std)
            .to_device(device)
            .view([1, 3, 1, 1]);
        Ok((x - mean) / std)
    }
}

enum Kind2d {
    TorchScript(CModule),
    Rgb {
        patch: i64,
    },
    /// Maps computed elsewhere, one `[C, h, w]` float array per frame in
    /// `FRAMES/<scene>/features/<frame>.npy`.
    Precomputed,
}

/// The precomputed map of a frame: `FRAMES/<scene>/features/<stem>.npy` beside its `color/`.
pub fn precomputed_map_path(frame: &FrameFiles) -> PathBuf {
    let scene_dir = frame
        .color
        .parent()
        .and_then(Path::parent)
        .unwrap_or_else(|| Path::new("."));
    scene_dir
        .join("features")
        .join(format!("{}.npy", frame.stem))
}

/// Reads and checks one precomputed map: a finite float `[C, h, w]` array.
fn read_map(frame: &FrameFiles) -> Result<(Vec<f32>, [usize; 3]), FeatureError> {
    let path = precomputed_map_path(frame);
    let bad = |problem: String| {
        FeatureError::Input(format!(
            "frame {} ({}): {problem}",
            frame.stem,
            path.display()
        ))
    };
    if !path.is_file() {
        return Err(bad(
            "no precomputed feature map (expected a [C, h, w] float32 .npy)".into(),
        ));
    }
    let arr = foundobj_core::npy::read_f32(&path)?;
    let shape = arr.shape.clone();
    let [c, h, w] = shape[..] else {
        return Err(bad(format!("shape {shape:?}, expected [C, h, w]")));
    };
    if c == 0 || h == 0 || w == 0 {
        return Err(bad(format!("empty shape {shape:?}")));
    }
    if let Some(i) = arr.data.iter().position(|v| !v.is_finite()) {
        return Err(bad(format!(
            "value {} at channel {}, row {}, column {} is not finite",
            arr.data[i],
            i / (h * w),
            (i / w) % h,
            i % w
        )));
    }
    Ok((arr.data, [c, h, w]))
}

/// A loaded extractor on a device.
pub struct Extractor {
    kind: Kind2d,
    preprocess: Preprocess,
    device: Device,
    dim: usize,
    description: String,
}

impl std::fmt::Debug for Extractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Extractor")
            .field("description", &self.description)
            .field("device", &self.device)
            .finish()
    }
}

impl Extractor {
    /// Loads a TorchScript extractor and finds its feature dimension by running it once on a
    /// blank frame of the preprocessed size (which must therefore be set).
    pub fn torchscript(
        path: &Path,
        preprocess: Preprocess,
        device: Device,
    ) -> Result<Extractor, FeatureError> {
        let model_err = |problem: String| FeatureError::Model {
            path: path.to_path_buf(),
            problem,
        };
        let Some((w, h)) = preprocess.size else {
            return Err(model_err(
                "a TorchScript extractor needs an input size".into(),
            ));
        };
        if !path.is_file() {
            return Err(model_err("no such model file".into()));
        }
        let mut module = CModule::load_on_device(path, device)
            .map_err(|e| model_err(format!("not a loadable TorchScript module: {e}")))?;
        module.set_eval();
        let probe = Tensor::zeros([1, 3, h as i64, w as i64], (Kind::Float, device));
        let out = tch::no_grad(|| module.forward_ts(&[probe]))
            .map_err(|e| model_err(format!("forward on a 1×3×{h}×{w} input failed: {e}")))?;
        let size = out.size();
        if size.len() != 4 || size[0] != 1 {
            return Err(model_err(format!(
                "output of shape {size:?} for a 1×3×{h}×{w} input, expected [1, C, h, w]"
            )));
        }
        let bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        let description = format!(
            "torchscript {} ({bytes} bytes) input {w}x{h} mean {:?} std {:?}",
            path.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            preprocess.mean,
            preprocess.std
        );
        Ok(Extractor {
            kind: Kind2d::TorchScript(module),
            preprocess,
            device,
            dim: size[1] as usize,
            description,
        })
    }

    /// The built-in `rgb` extractor: mean and standard deviation of each ImageNet-normalised
    /// channel over `patch×patch` cells of the frame at its own size (6 features).
    pub fn rgb(patch: u32, device: Device) -> Result<Extractor, FeatureError> {
        if patch == 0 {
            return Err(FeatureError::Input("rgb extractor: patch size 0".into()));
        }
        Ok(Extractor {
            kind: Kind2d::Rgb {
                patch: patch as i64,
            },
            preprocess: Preprocess {
                size: None,
                ..Preprocess::default()
            },
            device,
            dim: 6,
            description: format!("rgb patch {patch}"),
        })
    }

    /// The `precomputed` extractor: the maps under `frames` (`<scene>/features/<frame>.npy`,
    /// `[C, h, w]` float32). `C` is read from the first map found; every other must match.
    pub fn precomputed(frames: &Path, device: Device) -> Result<Extractor, FeatureError> {
        let first = first_map(frames)?.ok_or_else(|| {
            FeatureError::Input(format!(
                "--extractor precomputed: no feature map under {} (expected \
                 <scene>/features/<frame>.npy beside <scene>/color/)",
                frames.display()
            ))
        })?;
        let arr = foundobj_core::npy::read_f32(&first)?;
        let [c, _, _] = arr.shape[..] else {
            return Err(FeatureError::Input(format!(
                "{}: shape {:?}, expected [C, h, w]",
                first.display(),
                arr.shape
            )));
        };
        Ok(Extractor {
            kind: Kind2d::Precomputed,
            preprocess: Preprocess {
                size: None,
                ..Preprocess::default()
            },
            device,
            dim: c,
            description: format!("precomputed maps, dim {c}"),
        })
    }

    /// Feature maps `[B, C, h, w]` of `frames` (whose colour images are `images`): read from
    /// disk for the precomputed extractor, computed from the images otherwise.
    pub fn extract_frames(
        &self,
        frames: &[&FrameFiles],
        images: &[&ColorImage],
    ) -> Result<Tensor, FeatureError> {
        if !matches!(self.kind, Kind2d::Precomputed) {
            return self.extract(images);
        }
        let mut maps = Vec::with_capacity(frames.len());
        let mut first: Option<(&FrameFiles, [usize; 3])> = None;
        for f in frames {
            let (data, shape) = read_map(f)?;
            if shape[0] != self.dim {
                return Err(FeatureError::Input(format!(
                    "frame {} ({}): {} channels, but the scene's first map has {}",
                    f.stem,
                    precomputed_map_path(f).display(),
                    shape[0],
                    self.dim
                )));
            }
            match first {
                Some((g, s)) if s != shape => {
                    return Err(FeatureError::Input(format!(
                        "frame {} has a {shape:?} map but frame {} a {s:?} one (one map size \
                         per batch)",
                        f.stem, g.stem
                    )));
                }
                None => first = Some((f, shape)),
                _ => {}
            }
            maps.push(Tensor::from_slice(&data).view([
                1,
                shape[0] as i64,
                shape[1] as i64,
                shape[2] as i64,
            ]));
        }
        Ok(Tensor::cat(&maps, 0).to_device(self.device))
    }

    /// Feature dimension `C`.
    pub fn feature_dim(&self) -> usize {
        self.dim
    }

    /// The device the extractor runs on.
    pub fn device(&self) -> Device {
        self.device
    }

    /// The extractor and its settings in one line (recorded per scene; a rerun with the same
    /// description resumes instead of redoing a scene).
    pub fn describe(&self) -> &str {
        &self.description
    }

    /// Feature maps `[B, C, h, w]` (float, on the extractor's device) of equally sized frames.
    pub fn extract(&self, images: &[&ColorImage]) -> Result<Tensor, FeatureError> {
        if matches!(self.kind, Kind2d::Precomputed) {
            return Err(FeatureError::Input(
                "the precomputed extractor reads maps per frame (extract_frames), not from images"
                    .into(),
            ));
        }
        let x = self.preprocess.apply(images, self.device)?;
        let out = tch::no_grad(|| -> Result<Tensor, FeatureError> {
            Ok(match &self.kind {
                Kind2d::TorchScript(module) => module.forward_ts(&[x])?,
                Kind2d::Precomputed => unreachable!("refused above"),
                Kind2d::Rgb { patch } => {
                    let k = [*patch, *patch];
                    let mean = x.avg_pool2d(k, k, [0, 0], false, true, None);
                    let sq = (&x * &x).avg_pool2d(k, k, [0, 0], false, true, None);
                    let std = (sq - &mean * &mean).clamp_min(0.0).sqrt();
                    Tensor::cat(&[mean, std], 1)
                }
            })
        })?;
        let size = out.size();
        if size.len() != 4 || size[0] != images.len() as i64 || size[1] != self.dim as i64 {
            return Err(FeatureError::Input(format!(
                "extractor returned shape {size:?} for {} frames, expected [{}, {}, h, w]",
                images.len(),
                images.len(),
                self.dim
            )));
        }
        Ok(out.to_kind(Kind::Float))
    }
}

/// The first `<scene>/features/*.npy` under `frames`, scenes and frames in name order.
fn first_map(frames: &Path) -> Result<Option<PathBuf>, FeatureError> {
    let list = |dir: &Path| -> Result<Vec<PathBuf>, FeatureError> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| foundobj_core::Error::io(dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        v.sort();
        Ok(v)
    };
    if !frames.is_dir() {
        return Ok(None);
    }
    for scene in list(frames)? {
        let dir = scene.join("features");
        if !dir.is_dir() {
            continue;
        }
        if let Some(p) = list(&dir)?
            .into_iter()
            .find(|p| p.extension().is_some_and(|e| e == "npy"))
        {
            return Ok(Some(p));
        }
    }
    Ok(None)
}
