//! Partial scans of an object scene: depth views around the main object, merged in random
//! order until the main object is seen well enough, voxelised, labelled by the triangle each
//! ray hit, and the visible overlap of every object (REFERENCE §3.5).

use std::collections::{HashMap, HashSet};

use rand::Rng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::super::furniture::u;
use super::ObjectDataParams;
use super::raycast::{Camera, RayCaster, normalize};
use super::scene::{FLOOR, OBJECT_BASE, ObjectScene, SceneObject, WALL};

/// A voxelised, labelled partial scan.
#[derive(Debug, Clone)]
pub struct Scan {
    /// Voxel centres (metric).
    pub points: Vec<[f32; 3]>,
    /// `None` for background (floor, wall, contact points), `Some(k)` for object `k`.
    pub owner: Vec<Option<usize>>,
}

/// Cells of the object's own `grid³` cube (its bounding box's longest side) occupied by `pts`.
pub fn object_cells(
    obj: &SceneObject,
    grid: usize,
    pts: impl Iterator<Item = [f32; 3]>,
) -> HashSet<[u16; 3]> {
    let c = obj.centre();
    let side = (0..3)
        .map(|a| obj.aabb.size(a))
        .fold(0.0f32, f32::max)
        .max(1e-6);
    pts.map(|p| {
        std::array::from_fn(|a| {
            (((p[a] - c[a]) / side + 0.5) * grid as f32)
                .floor()
                .clamp(0.0, grid as f32 - 1.0) as u16
        })
    })
    .collect()
}

/// Cells of the whole surface of the object (dense samples on every triangle).
pub fn surface_cells(obj: &SceneObject, grid: usize, rng: &mut ChaCha8Rng) -> HashSet<[u16; 3]> {
    let side = (0..3)
        .map(|a| obj.aabb.size(a))
        .fold(0.0f32, f32::max)
        .max(1e-6);
    let cell = side / grid as f32;
    let mut pts = Vec::new();
    for t in &obj.tris {
        let e1: [f32; 3] = std::array::from_fn(|a| t[1][a] - t[0][a]);
        let e2: [f32; 3] = std::array::from_fn(|a| t[2][a] - t[0][a]);
        let cr = [
            e1[1] * e2[2] - e1[2] * e2[1],
            e1[2] * e2[0] - e1[0] * e2[2],
            e1[0] * e2[1] - e1[1] * e2[0],
        ];
        let area = 0.5 * (cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]).sqrt();
        let n = ((area / (cell * cell * 0.25)).ceil() as usize).clamp(3, 100_000);
        for _ in 0..n {
            let (mut a, mut b) = (rng.random::<f32>(), rng.random::<f32>());
            if a + b > 1.0 {
                a = 1.0 - a;
                b = 1.0 - b;
            }
            pts.push(std::array::from_fn(|k| t[0][k] + a * e1[k] + b * e2[k]));
        }
    }
    object_cells(obj, grid, pts.into_iter())
}

/// Visible overlap of object `k`: the fraction of its surface cells covered by `pts`.
pub fn overlap(
    full: &HashSet<[u16; 3]>,
    obj: &SceneObject,
    grid: usize,
    pts: impl Iterator<Item = [f32; 3]>,
) -> f32 {
    let seen = object_cells(obj, grid, pts);
    seen.intersection(full).count() as f32 / full.len().max(1) as f32
}

/// The cameras: `views` positions at radius `radius·scale` around the main object's centre,
/// azimuth U(0°, 180°) on the open side (the wall is behind, at +y), elevation U(−e, e),
/// kept above the floor.
fn cameras(rng: &mut ChaCha8Rng, scene: &ObjectScene, params: &ObjectDataParams) -> Vec<Camera> {
    let c = scene.objects[0].centre();
    let r = params.radius * scene.scale;
    let e = params.elevation_deg.to_radians();
    let size = ((2.0 * r * (params.fov_deg.to_radians() * 0.5).tan() / params.pixel_pitch).ceil()
        as usize)
        .clamp(params.min_image, params.max_image);
    (0..params.views)
        .map(|_| {
            let az = u(rng, 0.0, std::f32::consts::PI);
            let el = u(rng, -e, e);
            let mut eye = [
                c[0] + r * el.cos() * az.cos(),
                c[1] - r * el.cos() * az.sin(),
                c[2] + r * el.sin(),
            ];
            eye[2] = eye[2].max(params.min_camera_height * scene.scale);
            Camera {
                eye,
                target: c,
                fov: params.fov_deg.to_radians(),
                size,
            }
        })
        .collect()
}

/// Renders the scene's views in random order, merging them until the main object's visible
/// overlap reaches `params.visible_overlap` (at least `min_views`, at most `max_views`),
/// then voxelises and labels the points.
pub fn scan(rng: &mut ChaCha8Rng, scene: &ObjectScene, params: &ObjectDataParams) -> Scan {
    let mut tris = Vec::new();
    let mut owner = Vec::new();
    for t in &scene.floor {
        tris.push(*t);
        owner.push(FLOOR);
    }
    for t in &scene.wall {
        tris.push(*t);
        owner.push(WALL);
    }
    for (k, o) in scene.objects.iter().enumerate() {
        for t in &o.tris {
            tris.push(*t);
            owner.push(OBJECT_BASE + k as u32);
        }
    }
    let caster = RayCaster::new(tris, owner);
    let mut cams = cameras(rng, scene, params);
    cams.shuffle(rng);
    let main_full = surface_cells(&scene.objects[0], params.overlap_grid, rng);
    let noise = Normal::new(0.0f32, params.depth_noise.max(0.0)).expect("σ ≥ 0");
    let mut raw: Vec<([f32; 3], u32)> = Vec::new();
    let mut views = 0;
    for cam in cams.iter().take(params.max_views) {
        for (p, o, t) in cam.scan(&caster) {
            let d = normalize(std::array::from_fn(|a| p[a] - cam.eye[a]));
            let dt = noise.sample(rng);
            let q = std::array::from_fn(|a| cam.eye[a] + (t + dt) * d[a]);
            raw.push((q, o));
        }
        views += 1;
        if views >= params.min_views {
            let main_pts = raw.iter().filter(|r| r.1 == OBJECT_BASE).map(|r| r.0);
            if overlap(&main_full, &scene.objects[0], params.overlap_grid, main_pts)
                >= params.visible_overlap
            {
                break;
            }
        }
    }
    // Voxelise: the first point of each voxel decides its label.
    let v = params.voxel;
    let mut cells: HashMap<[i32; 3], usize> = HashMap::new();
    let mut points = Vec::new();
    let mut labels = Vec::new();
    for (p, o) in raw {
        let key = p.map(|x| (x / v).floor() as i32);
        if cells.contains_key(&key) {
            continue;
        }
        cells.insert(key, points.len());
        let centre = key.map(|i| (i as f32 + 0.5) * v);
        let contact = p[2] < params.contact_distance
            || scene
                .wall_y
                .is_some_and(|y| (y - p[1]).abs() < params.contact_distance);
        labels.push(if o >= OBJECT_BASE && !contact {
            Some((o - OBJECT_BASE) as usize)
        } else {
            None
        });
        points.push(centre);
    }
    Scan {
        points,
        owner: labels,
    }
}
