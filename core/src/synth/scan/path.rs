//! A hand-held scanning path: one loop around the room at head height, looking inwards with
//! the sweeping yaw and downward pitch of a person scanning a room, stepping around furniture.

use std::f32::consts::{PI, TAU};

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::super::room::Layout;
use super::ScanParams;
use crate::features::Pose;
use crate::features::render::look_at;

/// Whether a camera at `xy` stands clear of the furniture and the walls.
fn free(layout: &Layout, xy: [f32; 2]) -> bool {
    let [w, d, _] = layout.size;
    const WALL: f32 = 0.3;
    const FURNITURE: f32 = 0.15;
    if xy[0] < WALL || xy[1] < WALL || xy[0] > w - WALL || xy[1] > d - WALL {
        return false;
    }
    layout.placed.iter().all(|p| {
        xy[0] < p.aabb.min[0] - FURNITURE
            || xy[0] > p.aabb.max[0] + FURNITURE
            || xy[1] < p.aabb.min[1] - FURNITURE
            || xy[1] > p.aabb.max[1] + FURNITURE
    })
}

/// Camera-to-world poses of the path, `params.frames` of them or fewer where no free
/// standing point was found.
pub(super) fn camera_path(layout: &Layout, params: &ScanParams, rng: &mut ChaCha8Rng) -> Vec<Pose> {
    let [w, d, _] = layout.size;
    let centre = [w / 2.0, d / 2.0];
    let margin = rng.random_range(0.6f32..1.0);
    let semi = [(w / 2.0 - margin).max(0.3), (d / 2.0 - margin).max(0.3)];
    let theta0 = rng.random_range(0.0..TAU);
    let phase: [f32; 4] = std::array::from_fn(|_| rng.random_range(0.0..TAU));
    let sweep = rng.random_range(0.9f32..1.3);
    let (lo, hi) = (params.min_height, params.max_height);
    let mut poses = Vec::with_capacity(params.frames);
    for k in 0..params.frames {
        let theta = theta0 + TAU * k as f32 / params.frames as f32;
        // Step around furniture: pull towards the centre until the spot is free.
        let wobble = 0.08 * (7.0 * theta + phase[0]).sin();
        let spot = (0..=8).map(|i| 1.0 - i as f32 / 8.0).find_map(|r| {
            let xy = [
                centre[0] + (semi[0] * r + wobble) * theta.cos(),
                centre[1] + (semi[1] * r + wobble) * theta.sin(),
            ];
            free(layout, xy).then_some(xy)
        });
        let Some(xy) = spot else { continue };
        let z = lo + (hi - lo) * 0.5 * (1.0 + (2.0 * theta + phase[1]).sin());
        let yaw = theta + PI + sweep * (3.0 * theta + phase[2]).sin();
        let pitch = -(0.5 + 0.3 * (5.0 * theta + phase[3]).sin());
        let dir = [
            yaw.cos() * pitch.cos(),
            yaw.sin() * pitch.cos(),
            pitch.sin(),
        ];
        let eye = [xy[0] as f64, xy[1] as f64, z as f64];
        let target = [
            eye[0] + dir[0] as f64,
            eye[1] + dir[1] as f64,
            eye[2] + dir[2] as f64,
        ];
        poses.push(look_at(eye, target));
    }
    poses
}
