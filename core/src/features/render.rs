//! Posed RGB-D frames of a triangle scene, rendered with the synthetic-object ray caster
//! ([`crate::synth::objects::raycast`]): synthetic frames for testing and benchmarking the
//! projection with known geometry.

use nalgebra::{Matrix4, Vector3};

use crate::features::camera::{Intrinsics, Pose};
use crate::features::image_io::{ColorImage, DepthImage};
use crate::synth::objects::raycast::RayCaster;

/// One rendered frame: colour, depth (metres along the optical axis, 0 where no surface was
/// hit) and, per pixel, the owner id of the triangle hit (`u32::MAX`: none).
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedFrame {
    /// Colour: the hit triangle's owner colour.
    pub color: ColorImage,
    /// Depth in metres.
    pub depth: DepthImage,
    /// Owner id per pixel.
    pub owner: Vec<u32>,
}

/// A camera-to-world pose at `eye` looking at `target` in the OpenCV convention ScanNet uses
/// (camera x right, y down, z forward), with world z up.
pub fn look_at(eye: [f64; 3], target: [f64; 3]) -> Pose {
    let eye = Vector3::from(eye);
    let forward = (Vector3::from(target) - eye).normalize();
    let up = if forward.z.abs() > 0.999 {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let right = forward.cross(&up).normalize();
    let down = forward.cross(&right);
    let mut m = Matrix4::identity();
    for r in 0..3 {
        m[(r, 0)] = right[r];
        m[(r, 1)] = down[r];
        m[(r, 2)] = forward[r];
        m[(r, 3)] = eye[r];
    }
    Pose(m)
}

/// Renders `caster`'s triangles from `pose` with pinhole `k` at `size` (`(width, height)`);
/// pixel `(u, v)` looks along the ray through its centre `(u, v)` (the convention of the
/// projection, which rounds to the nearest pixel). Owner `o` is drawn in `colors[o]`.
pub fn render(
    caster: &RayCaster,
    colors: &[[u8; 3]],
    pose: &Pose,
    k: &Intrinsics,
    size: (u32, u32),
) -> RenderedFrame {
    let (w, h) = size;
    let m = pose.0;
    let eye = [m[(0, 3)] as f32, m[(1, 3)] as f32, m[(2, 3)] as f32];
    let mut color = vec![0u8; (w * h * 3) as usize];
    let mut depth = vec![0f32; (w * h) as usize];
    let mut owner = vec![u32::MAX; (w * h) as usize];
    for v in 0..h {
        for u in 0..w {
            let cam = Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
            let cam = cam.normalize();
            let world = m.fixed_view::<3, 3>(0, 0) * cam;
            let dir = [world.x as f32, world.y as f32, world.z as f32];
            if let Some(hit) = caster.cast(eye, dir) {
                let i = (v * w + u) as usize;
                depth[i] = hit.t * cam.z as f32;
                owner[i] = hit.owner;
                color[i * 3..i * 3 + 3].copy_from_slice(&colors[hit.owner as usize]);
            }
        }
    }
    RenderedFrame {
        color: ColorImage {
            width: w,
            height: h,
            data: color,
        },
        depth: DepthImage {
            width: w,
            height: h,
            data: depth,
        },
        owner,
    }
}
