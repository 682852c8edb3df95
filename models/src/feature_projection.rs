//! Multi-view projection of 2-D features onto a scene (REFERENCE §1.4): every point is
//! projected into every frame ([`foundobj_core::features::projection`]); a point's feature is
//! the mean, over the frames it is visible in, of the extractor's map bicubically sampled at
//! its pixel; a superpoint's feature is the mean over its observed points; superpoints without
//! an observed point get zeros (and are reported).
//!
//! Two passes keep memory at `O(N + K·C)` whatever the number of frames: the first counts the
//! views of every point (depth and poses only), the second runs the extractor on batches of
//! the frames that see something and adds each visible point's samples, weighted by
//! `1 / views`, into its superpoint's row with one gather and one `index_add_` per frame on
//! the extractor's device. The upsampled feature map is never materialised: the 16 bicubic
//! taps of each pixel are gathered from the coarse map directly.

use std::collections::HashMap;

use foundobj_core::features::image_io::{image_size, read_color, read_depth};
use foundobj_core::features::projection::{bicubic_taps, project};
use foundobj_core::features::{FrameView, Hit, ProjectionConfig, ProjectionRecord, SceneFrames};
use foundobj_core::{Features, Scene};
use rayon::prelude::*;
use tch::{Device, Kind, Tensor};

use crate::extractor::{Extractor, FeatureError};

/// Settings of a projection run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProjectOptions {
    /// Projection constants (REFERENCE §1.4 defaults).
    pub projection: ProjectionConfig,
    /// Frames per extractor batch.
    pub batch_size: usize,
    /// Also return every point's feature (`N × C`; for inspection and tests).
    pub point_features: bool,
}

impl Default for ProjectOptions {
    fn default() -> Self {
        ProjectOptions {
            projection: ProjectionConfig::default(),
            batch_size: 8,
            point_features: false,
        }
    }
}

/// The features projected onto one scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneFeatures {
    /// One row per superpoint: the mean over its observed points; zeros when none.
    pub sp_feature: Features,
    /// Observed points of every superpoint (0: unobserved, its row is zero).
    pub sp_observed_points: Vec<u32>,
    /// Number of frames every point is visible in.
    pub point_views: Vec<u32>,
    /// Every point's feature (zeros for unobserved points), when asked for.
    pub point_feature: Option<Features>,
    /// Frames found.
    pub frames: usize,
    /// Frames skipped for an invalid (non-finite) pose.
    pub frames_invalid_pose: usize,
    /// Frames in which some point was visible.
    pub frames_used: usize,
}

impl SceneFeatures {
    /// The record of this projection for `DATASET/features/<scene>.json`.
    pub fn record(&self, extractor: &str) -> ProjectionRecord {
        ProjectionRecord {
            extractor: extractor.to_string(),
            feature_dim: self.sp_feature.dim,
            frames: self.frames,
            frames_invalid_pose: self.frames_invalid_pose,
            frames_used: self.frames_used,
            points: self.point_views.len(),
            points_observed: self.point_views.iter().filter(|&&v| v > 0).count(),
            superpoints: self.sp_observed_points.len(),
            unobserved_superpoints: (0..self.sp_observed_points.len() as u32)
                .filter(|&s| self.sp_observed_points[s as usize] == 0)
                .collect(),
        }
    }
}

/// The camera of `frame`, `None` for a frame with an invalid pose.
fn frame_view(
    frames: &SceneFrames,
    frame: &foundobj_core::features::FrameFiles,
) -> Result<Option<FrameView>, FeatureError> {
    let Some(pose) = frames.pose(frame)? else {
        return Ok(None);
    };
    let world_to_camera = pose.world_to_camera().ok_or_else(|| {
        FeatureError::Input(format!("{}: singular pose matrix", frame.pose.display()))
    })?;
    let color_size = image_size(&frame.color)?;
    let depth_size = image_size(&frame.depth)?;
    let (color_intrinsics, depth_intrinsics) = frames.intrinsics(color_size, depth_size)?;
    Ok(Some(FrameView {
        world_to_camera,
        depth_intrinsics,
        depth_size,
        color_intrinsics,
        color_size,
    }))
}

/// Projects `extractor`'s features of `frames` onto `scene`. `progress` is called with the
/// number of frames finished, as they finish.
pub fn project_scene(
    scene: &Scene,
    frames: &SceneFrames,
    extractor: &Extractor,
    options: &ProjectOptions,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<SceneFeatures, FeatureError> {
    if options.batch_size == 0 {
        return Err(FeatureError::Input("batch size 0".into()));
    }
    let n = scene.num_points();
    let k = scene.num_superpoints();
    let c = extractor.feature_dim();
    let config = &options.projection;

    let views: Vec<Option<FrameView>> = frames
        .frames
        .par_iter()
        .map(|f| frame_view(frames, f))
        .collect::<Result<_, _>>()?;
    let invalid = views.iter().filter(|v| v.is_none()).count();

    // Pass 1: views per point, and the frames that see anything.
    let (point_views, mut used) = views
        .par_iter()
        .enumerate()
        .filter_map(|(i, v)| v.as_ref().map(|v| (i, v)))
        .try_fold(
            || (vec![0u32; n], Vec::new()),
            |(mut counts, mut used), (i, view)| {
                let depth = read_depth(&frames.frames[i].depth, config.depth_scale)?;
                let hits = project(&scene.xyz, view, &depth, config);
                for h in &hits {
                    counts[h.point as usize] += 1;
                }
                if !hits.is_empty() {
                    used.push(i);
                }
                Ok::<_, FeatureError>((counts, used))
            },
        )
        .try_reduce(
            || (vec![0u32; n], Vec::new()),
            |(mut a, mut ua), (b, ub)| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                ua.extend(ub);
                Ok((a, ua))
            },
        )?;
    used.sort_unstable();
    progress((frames.frames.len() - used.len()) as u64);

    let device = extractor.device();
    let sp_sum = Tensor::zeros([k as i64, c as i64], (Kind::Float, device));
    let point_sum = options
        .point_features
        .then(|| Tensor::zeros([n as i64, c as i64], (Kind::Float, device)));
    let inv_views: Vec<f32> = point_views
        .iter()
        .map(|&v| if v > 0 { 1.0 / v as f32 } else { 0.0 })
        .collect();

    // Pass 2: features of the frames that see something.
    for batch in used.chunks(options.batch_size) {
        let loaded: Vec<(foundobj_core::features::ColorImage, Vec<Hit>)> = batch
            .par_iter()
            .map(|&i| {
                let f = &frames.frames[i];
                let view = views[i].as_ref().expect("used frames have a view");
                let color = read_color(&f.color)?;
                let depth = read_depth(&f.depth, config.depth_scale)?;
                Ok::<_, FeatureError>((color, project(&scene.xyz, view, &depth, config)))
            })
            .collect::<Result<_, _>>()?;
        let images: Vec<_> = loaded.iter().map(|(img, _)| img).collect();
        let files: Vec<_> = batch.iter().map(|&i| &frames.frames[i]).collect();
        let maps = extractor.extract_frames(&files, &images)?;
        let (mh, mw) = (maps.size()[2] as u32, maps.size()[3] as u32);
        for (b, (img, hits)) in loaded.iter().enumerate() {
            // [h·w, C] rows of this frame's map.
            let rows = maps.get(b as i64).reshape([c as i64, -1]).transpose(0, 1);
            let grid = (img.width, img.height);
            let frame = FrameSamples {
                rows: &rows,
                hits,
                inv_views: &inv_views,
                grid,
                map: (mw, mh),
            };
            frame.add_to(&sp_sum, |p| scene.superpoint[p as usize], device);
            if let Some(sum) = &point_sum {
                frame.add_to(sum, |p| p, device);
            }
            progress(1);
        }
    }

    let sp_total = to_vec(&sp_sum);
    let mut sp_observed_points = vec![0u32; k];
    for (p, &v) in point_views.iter().enumerate() {
        if v > 0 {
            sp_observed_points[scene.superpoint[p] as usize] += 1;
        }
    }
    let mut data = sp_total;
    for (s, &m) in sp_observed_points.iter().enumerate() {
        let row = &mut data[s * c..(s + 1) * c];
        if m == 0 {
            row.fill(0.0);
        } else {
            row.iter_mut().for_each(|x| *x /= m as f32);
        }
    }
    let point_feature = match point_sum {
        Some(t) => Some(Features::new(n, c, to_vec(&t))?),
        None => None,
    };
    Ok(SceneFeatures {
        sp_feature: Features::new(k, c, data)?,
        sp_observed_points,
        point_views,
        point_feature,
        frames: frames.frames.len(),
        frames_invalid_pose: invalid,
        frames_used: used.len(),
    })
}

/// One frame's contribution: its feature map rows and the points visible in it.
struct FrameSamples<'a> {
    /// `[h·w, C]` rows of the frame's feature map.
    rows: &'a Tensor,
    hits: &'a [Hit],
    inv_views: &'a [f32],
    /// Colour image `(width, height)`.
    grid: (u32, u32),
    /// Feature map `(width, height)`.
    map: (u32, u32),
}

impl FrameSamples<'_> {
    /// `sum[target(p)] += Σ_taps weight / views(p) · rows[cell]` over the frame's hits, with
    /// equal `(target, cell)` pairs merged first, in one gather and one `index_add_`.
    fn add_to(&self, sum: &Tensor, target: impl Fn(u32) -> u32, device: Device) {
        let mut pairs: HashMap<u64, f32> = HashMap::with_capacity(self.hits.len() * 4);
        for h in self.hits {
            let w = self.inv_views[h.point as usize];
            let t = (target(h.point) as u64) << 32;
            for (cell, tw) in bicubic_taps(h.u, h.v, self.grid, self.map) {
                if tw != 0.0 {
                    *pairs.entry(t | cell as u64).or_insert(0.0) += tw * w;
                }
            }
        }
        if pairs.is_empty() {
            return;
        }
        // Sorted, so that the sums (and the scene files) do not depend on hash order.
        let mut pairs: Vec<(u64, f32)> = pairs.into_iter().collect();
        pairs.sort_unstable_by_key(|p| p.0);
        let mut dst = Vec::with_capacity(pairs.len());
        let mut src = Vec::with_capacity(pairs.len());
        let mut weight = Vec::with_capacity(pairs.len());
        for (key, w) in pairs {
            dst.push((key >> 32) as i64);
            src.push((key & 0xffff_ffff) as i64);
            weight.push(w);
        }
        let src = Tensor::from_slice(&src).to_device(device);
        let dst = Tensor::from_slice(&dst).to_device(device);
        let weight = Tensor::from_slice(&weight).to_device(device).unsqueeze(1);
        let gathered = self.rows.index_select(0, &src) * weight;
        let mut sum = sum.shallow_clone();
        let _ = sum.index_add_(0, &dst, &gathered);
    }
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    let flat = t.to_device(Device::Cpu).contiguous().view([-1]);
    Vec::<f32>::try_from(&flat).expect("a float tensor converts to Vec<f32>")
}
