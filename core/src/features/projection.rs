//! Points → pixels (REFERENCE §1.4): world → camera by the inverse pose, pinhole projection
//! rounded to the nearest pixel (ties to even, as `np.round`), `z > 1e-6`, at least 10 px from
//! the border, and visible iff `|z − depth| ≤ 0.25 · depth` at that pixel (a pixel without a
//! depth measurement never passes).
//!
//! The depth test uses the depth image and its intrinsics; the feature is looked up in the
//! colour image's pixel grid with the colour intrinsics (the same grid when, as in OpenScene's
//! `scannet_2d`, both images share size and camera). A feature map of `w×h` cells covers the
//! whole colour image; [`bicubic_taps`] gives the cells and weights that PyTorch's
//! `interpolate(mode="bicubic", align_corners=False)` to the colour image's size would combine
//! at a pixel, so features are sampled exactly as an upsample-then-index pipeline would, without
//! materialising the upsampled map.

use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};

use crate::features::camera::Intrinsics;
use crate::features::image_io::DepthImage;

/// The projection's constants (REFERENCE §1.4 defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProjectionConfig {
    /// Pixels closer than this to an image border are not used.
    pub border_px: u32,
    /// A point is visible iff `|z − depth| ≤ depth_tolerance · depth`.
    pub depth_tolerance: f32,
    /// Points with camera `z` at or below this are behind the camera.
    pub min_z: f64,
    /// Depth PNG units per metre (1000: millimetres).
    pub depth_scale: f32,
}

impl Default for ProjectionConfig {
    fn default() -> Self {
        ProjectionConfig {
            border_px: 10,
            depth_tolerance: 0.25,
            min_z: 1e-6,
            depth_scale: 1000.0,
        }
    }
}

/// One frame's camera: pose inverse and the two images' intrinsics and sizes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameView {
    /// World → camera (the inverse camera-to-world pose).
    pub world_to_camera: Matrix4<f64>,
    /// Depth image intrinsics.
    pub depth_intrinsics: Intrinsics,
    /// Depth image `(width, height)`.
    pub depth_size: (u32, u32),
    /// Colour image intrinsics (the feature grid).
    pub color_intrinsics: Intrinsics,
    /// Colour image `(width, height)`.
    pub color_size: (u32, u32),
}

/// A point seen in a frame, at colour-grid pixel `(u, v)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hit {
    /// Point index.
    pub point: u32,
    /// Column in the colour image.
    pub u: u32,
    /// Row in the colour image.
    pub v: u32,
}

/// `(column, row)` of camera point `p` in an image of `size`, when inside the border.
fn pixel(k: &Intrinsics, p: &Vector4<f64>, size: (u32, u32), border: u32) -> Option<(u32, u32)> {
    let u = (p.x * k.fx / p.z + k.cx).round_ties_even();
    let v = (p.y * k.fy / p.z + k.cy).round_ties_even();
    let b = border as f64;
    (u >= b && v >= b && u < size.0 as f64 - b && v < size.1 as f64 - b)
        .then_some((u as u32, v as u32))
}

/// The points of `xyz` visible in the frame, in point order.
pub fn project(
    xyz: &[[f32; 3]],
    view: &FrameView,
    depth: &DepthImage,
    config: &ProjectionConfig,
) -> Vec<Hit> {
    debug_assert_eq!((depth.width, depth.height), view.depth_size);
    let mut hits = Vec::new();
    for (i, q) in xyz.iter().enumerate() {
        let p = view.world_to_camera * Vector4::new(q[0] as f64, q[1] as f64, q[2] as f64, 1.0);
        if p.z <= config.min_z {
            continue;
        }
        let Some((ud, vd)) = pixel(
            &view.depth_intrinsics,
            &p,
            view.depth_size,
            config.border_px,
        ) else {
            continue;
        };
        let d = depth.at(ud, vd) as f64;
        if (p.z - d).abs() > config.depth_tolerance as f64 * d || d <= 0.0 {
            continue;
        }
        let Some((u, v)) = pixel(
            &view.color_intrinsics,
            &p,
            view.color_size,
            config.border_px,
        ) else {
            continue;
        };
        hits.push(Hit {
            point: i as u32,
            u,
            v,
        });
    }
    hits
}

/// PyTorch's bicubic convolution constant.
const CUBIC_A: f64 = -0.75;

/// The four cubic weights at fraction `t` (PyTorch's `get_cubic_upsample_coefficients`).
fn cubic_weights(t: f64) -> [f64; 4] {
    let a = CUBIC_A;
    let near = |x: f64| ((a + 2.0) * x - (a + 3.0)) * x * x + 1.0;
    let far = |x: f64| ((a * x - 5.0 * a) * x + 8.0 * a) * x - 4.0 * a;
    [far(t + 1.0), near(t), near(1.0 - t), far(2.0 - t)]
}

/// Source taps along one axis: output index `dst` of `out` from an input of `inp` samples.
fn axis_taps(dst: u32, out: u32, inp: u32) -> [(u32, f64); 4] {
    let scale = inp as f64 / out as f64;
    let real = scale * (dst as f64 + 0.5) - 0.5;
    let base = real.floor();
    let w = cubic_weights(real - base);
    std::array::from_fn(|k| {
        let i = (base as i64 - 1 + k as i64).clamp(0, inp as i64 - 1) as u32;
        (i, w[k])
    })
}

/// The 16 `(cell, weight)` pairs with which bicubic upsampling (align_corners = False) of a
/// `map_size` feature map to `grid_size` produces grid pixel `(u, v)`; cells are row-major
/// indices `row · map_w + column`. Weights sum to 1; cells repeat at the map's border.
pub fn bicubic_taps(
    u: u32,
    v: u32,
    grid_size: (u32, u32),
    map_size: (u32, u32),
) -> [(u32, f32); 16] {
    let cols = axis_taps(u, grid_size.0, map_size.0);
    let rows = axis_taps(v, grid_size.1, map_size.1);
    std::array::from_fn(|k| {
        let (r, wr) = rows[k / 4];
        let (c, wc) = cols[k % 4];
        (r * map_size.0 + c, (wr * wc) as f32)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bicubic_at_the_same_size_is_the_identity() {
        for (u, v) in [(0, 0), (5, 3), (9, 7)] {
            let taps = bicubic_taps(u, v, (10, 8), (10, 8));
            let mut total = 0.0;
            for (cell, w) in taps {
                if cell == v * 10 + u {
                    total += w;
                } else {
                    assert_eq!(w, 0.0);
                }
            }
            assert_eq!(total, 1.0);
        }
    }

    #[test]
    fn bicubic_weights_sum_to_one_and_match_keys_at_half() {
        // Keys' kernel with a = −0.75 at t = ½: (−3/32, 19/32, 19/32, −3/32).
        assert_eq!(cubic_weights(0.5), [-0.09375, 0.59375, 0.59375, -0.09375]);
        let taps = bicubic_taps(160, 120, (320, 240), (90, 68));
        let sum: f64 = taps.iter().map(|t| t.1 as f64).sum();
        assert!((sum - 1.0).abs() < 1e-6);
        // Doubling: output pixel 2 of an 8→16 upsample sits at source 0.75.
        let t = axis_taps(2, 16, 8);
        let w = cubic_weights(0.75);
        assert_eq!(t, [(0, w[0]), (0, w[1]), (1, w[2]), (2, w[3])]);
    }

    #[test]
    fn projection_keeps_front_unoccluded_points_inside_the_border() {
        let k = Intrinsics {
            fx: 50.0,
            fy: 50.0,
            cx: 31.5,
            cy: 23.5,
        };
        let view = FrameView {
            world_to_camera: Matrix4::identity(),
            depth_intrinsics: k,
            depth_size: (64, 48),
            color_intrinsics: k,
            color_size: (64, 48),
        };
        let depth = DepthImage {
            width: 64,
            height: 48,
            data: vec![2.0; 64 * 48],
        };
        let pts = [
            [0.0, 0.0, 2.0],  // on the depth surface: visible at (31.5→32, 23.5→24)
            [0.0, 0.0, 3.0],  // behind it by more than 25 %: occluded
            [0.0, 0.0, -2.0], // behind the camera
            [1.2, 0.0, 2.0],  // u = 61.5 → 62: inside the image, within 10 px of its border
            [0.0, 0.0, 2.4],  // 20 % behind: still visible
        ];
        let hits = project(&pts, &view, &depth, &ProjectionConfig::default());
        assert_eq!(
            hits,
            vec![
                Hit {
                    point: 0,
                    u: 32,
                    v: 24
                },
                Hit {
                    point: 4,
                    u: 32,
                    v: 24
                }
            ]
        );
    }
}
