//! Rooms as a scanner sees them: a furnished room ([`super::generate_room`]'s layouts) scanned
//! by a virtual RGB-D camera on a hand-held path, with a depth noise model (noise growing with
//! distance, holes at grazing angles and on dark or specular surfaces, a range limit), fused
//! into a TSDF and extracted as one coloured mesh, so that objects melt into the floor, the
//! walls and each other as in a ScanNet reconstruction. Ground truth per vertex comes from the
//! nearest labelled surface. The frames that are kept (colour, noisy depth, pose) and, when
//! features are on, a simulated foundation-model feature map per frame are returned for the
//! feature projection to run on, exactly as on a real scan.
//!
//! Everything draws from generators seeded by the room seed, per frame and per image row, so
//! a seed gives the same scan whatever the thread count.

mod feature_map;
mod path;
mod tsdf;

use std::path::Path;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;

use super::features::mix;
use super::objects::raycast::{RayCaster, cross, normalize, sub};
use super::tessellate::{label, world as world_tessellation};
use super::{FeatureParams, RoomParams, SynthRoom};
use crate::features::image_io::{write_color, write_depth};
use crate::features::{ColorImage, DepthImage, Intrinsics, Pose};
use crate::{Error, Mesh, Result};

/// NYU40 classes whose surfaces a structured-light sensor often fails on (glass, mirrors,
/// polished metal and ceramics): window, picture, refrigerator, sink, bathtub, toilet.
const SPECULAR: [u32; 6] = [9, 11, 24, 34, 36, 33];

/// Every n-th pixel in both directions is fused: at 320 px over 57° a pixel covers 7 mm at
/// 2 m, so a stride of 2 still puts several rays through every 2 cm voxel.
const FUSION_STRIDE: u32 = 2;

/// Parameters of [`scan_room`].
#[derive(Debug, Clone, PartialEq)]
pub struct ScanParams {
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Focal length in pixels (both axes; the principal point is the image centre).
    pub focal: f64,
    /// Frames along the path that are fused.
    pub frames: usize,
    /// Every n-th fused frame is kept (written to disk and projected).
    pub keep_every: usize,
    /// Lowest camera height, metres.
    pub min_height: f32,
    /// Highest camera height, metres.
    pub max_height: f32,
    /// Range limit of the sensor, metres.
    pub max_depth: f32,
    /// Depth noise σ(z) = a + b (z − 0.4)², metres (Kinect-class sensors: 0.0012, 0.0019).
    pub depth_noise: [f32; 2],
    /// Below this |cos| between the ray and the surface normal a pixel has no depth.
    pub grazing_cos: f32,
    /// Surfaces darker than this luminance (0..255) lose depth in patches…
    pub dark_luminance: f32,
    /// …covering this share of them (cells of `hole_cell`).
    pub dark_dropout: f64,
    /// Share of specular surfaces (glass, metal, ceramics) without depth, in patches.
    pub specular_dropout: f64,
    /// Size of the persistent patches in which dark or specular surfaces lose depth, metres.
    pub hole_cell: f32,
    /// Standard deviation of the per-pixel colour noise (0..255).
    pub color_noise: f32,
    /// Relative amplitude of the surface texture (colour value noise fixed in the world;
    /// fusion averages pixel noise away, so a scan's superpoints come from texture).
    pub texture_amplitude: f32,
    /// Lattice spacing of the surface texture, metres.
    pub texture_scale: f32,
    /// TSDF voxel size, metres.
    pub voxel: f32,
    /// TSDF truncation distance, metres.
    pub truncation: f32,
    /// Observations a voxel needs to be part of the surface.
    pub min_weight: f32,
    /// Connected components with fewer vertices are dropped (floating fragments).
    pub min_component: usize,
    /// Spacing of the clean surfaces the labels come from, metres.
    pub world_spacing: f32,
    /// Spacing of the clean surfaces the camera renders, metres.
    pub render_spacing: f32,
    /// Patch side of the simulated feature maps, pixels.
    pub feature_patch: u32,
    /// Variation between the parts of one object (shared by its class).
    pub part_sigma: f32,
    /// Variation between the materials of one object (shared by its class).
    pub material_sigma: f32,
    /// Prototype similarity of wall, floor and ceiling (the features' `family_similarity`
    /// holds for the furniture families).
    pub structural_family_similarity: f32,
    /// Amplitude of the smooth view-dependent field of a frame's features.
    pub view_sigma: f32,
    /// Amplitude of a smooth field fixed in the room (lighting, context: what makes one wall's
    /// patches differ from each other).
    pub spatial_sigma: f32,
    /// Wavelength of that field, metres.
    pub spatial_wavelength: f32,
    /// Share of a patch's feature taken from its context (a box of `context_radius` patches
    /// around it): a ViT's attention mixes every token with its surroundings, so thin and
    /// small things look partly like what they stand on, and borders blur.
    pub context_weight: f32,
    /// Radius of that context in patches.
    pub context_radius: u32,
    /// Norm of the per-patch feature noise.
    pub patch_sigma: f32,
}

impl Default for ScanParams {
    fn default() -> Self {
        ScanParams {
            width: 320,
            height: 240,
            // A 57° horizontal field of view, as ScanNet's depth camera.
            focal: 290.0,
            frames: 120,
            keep_every: 2,
            min_height: 1.2,
            max_height: 1.8,
            max_depth: 4.5,
            depth_noise: [0.0012, 0.0019],
            grazing_cos: 0.12,
            dark_luminance: 45.0,
            dark_dropout: 0.5,
            specular_dropout: 0.3,
            hole_cell: 0.08,
            color_noise: 4.0,
            texture_amplitude: 0.15,
            texture_scale: 0.05,
            voxel: 0.02,
            truncation: 0.06,
            min_weight: 2.0,
            min_component: 300,
            world_spacing: 0.03,
            render_spacing: 0.1,
            // 320 px over 57°: 4 px is the angular size of DINOv2's 14-px patch on ScanNet's
            // 1260-px input.
            feature_patch: 4,
            part_sigma: 0.6,
            material_sigma: 0.3,
            structural_family_similarity: 0.4,
            view_sigma: 0.08,
            spatial_sigma: 0.9,
            spatial_wavelength: 0.6,
            context_weight: 0.35,
            context_radius: 3,
            patch_sigma: 0.25,
        }
    }
}

impl ScanParams {
    /// Checks the parameters for consistency.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::invalid(format!("ScanParams: {m}")));
        if !(16..=4096).contains(&self.width) || !(16..=4096).contains(&self.height) {
            return bad(format!(
                "frame size {}×{} must lie in 16..=4096",
                self.width, self.height
            ));
        }
        if !(self.focal.is_finite() && self.focal > 1.0) {
            return bad(format!("focal length {} px", self.focal));
        }
        if self.frames == 0 || self.keep_every == 0 {
            return bad("frames and keep_every must be at least 1".into());
        }
        if !(self.min_height > 0.2 && self.min_height <= self.max_height) {
            return bad(format!(
                "camera heights {}..{} m",
                self.min_height, self.max_height
            ));
        }
        if !(self.voxel >= 0.005 && self.voxel <= 0.1 && self.truncation >= 2.0 * self.voxel) {
            return bad(format!(
                "voxel {} m and truncation {} m (voxel 0.005..=0.1, truncation ≥ 2 voxels)",
                self.voxel, self.truncation
            ));
        }
        if self.feature_patch == 0 {
            return bad("feature_patch must be at least 1 pixel".into());
        }
        for (name, p) in [
            ("dark_dropout", self.dark_dropout),
            ("specular_dropout", self.specular_dropout),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return bad(format!("{name} {p} is not a probability"));
            }
        }
        for (name, v) in [
            ("max_depth", self.max_depth),
            ("grazing_cos", self.grazing_cos),
            ("hole_cell", self.hole_cell),
            ("color_noise", self.color_noise),
            ("texture_amplitude", self.texture_amplitude),
            ("min_weight", self.min_weight),
            ("world_spacing", self.world_spacing),
            ("render_spacing", self.render_spacing),
            ("part_sigma", self.part_sigma),
            ("material_sigma", self.material_sigma),
            ("view_sigma", self.view_sigma),
            (
                "structural_family_similarity",
                self.structural_family_similarity,
            ),
            ("spatial_sigma", self.spatial_sigma),
            ("patch_sigma", self.patch_sigma),
            ("context_weight", self.context_weight),
            ("depth_noise[0]", self.depth_noise[0]),
            ("depth_noise[1]", self.depth_noise[1]),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name} {v} must be finite and non-negative"));
            }
        }
        if self.world_spacing < 0.005
            || self.render_spacing < 0.005
            || !(self.texture_scale.is_finite() && self.texture_scale > 0.001)
            || !(self.spatial_wavelength.is_finite() && self.spatial_wavelength > 0.01)
            || self.hole_cell <= 0.0
            || self.max_depth <= 0.3
        {
            return bad("world_spacing ≥ 0.005 m, hole_cell > 0 and max_depth > 0.3 m".into());
        }
        Ok(())
    }

    /// The pinhole intrinsics of the frames.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.focal,
            fy: self.focal,
            cx: (self.width as f64 - 1.0) / 2.0,
            cy: (self.height as f64 - 1.0) / 2.0,
        }
    }
}

/// One kept frame of a scan.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanFrame {
    /// Camera-to-world pose (OpenCV camera axes, as ScanNet's).
    pub pose: Pose,
    /// Colour, with exposure and pixel noise.
    pub color: ColorImage,
    /// Noisy depth in metres along the optical axis, 0 where the sensor has none.
    pub depth: DepthImage,
    /// The simulated feature map `[dim, h, w]` (row-major; empty when features are off).
    pub features: Vec<f32>,
    /// `(w, h)` of the feature map.
    pub feature_size: (u32, u32),
}

/// A scanned room: the fused mesh with its labels, and the kept frames.
#[derive(Debug, Clone, PartialEq)]
pub struct ScannedRoom {
    /// The fused mesh (one connected surface where the scan saw contact), per-vertex GT.
    pub room: SynthRoom,
    /// The kept frames, in path order.
    pub frames: Vec<ScanFrame>,
    /// Intrinsics of colour and depth frames (one camera for both).
    pub intrinsics: Intrinsics,
    /// Frames fused (the path may be shorter than asked where no free spot was found).
    pub frames_fused: usize,
}

/// A side of the shell: its part, its normal pointing into the room, its colour.
type Side = (u32, [f32; 3], [f32; 3]);

/// The room's shell (floor, four walls, the ceiling if any) as the inside of a box, hit
/// analytically: most rays end on it, and a hierarchy over its many large faces is what made
/// the caster slow.
struct Shell {
    size: [f32; 3],
    /// Part, normal (pointing into the room) and colour of the sides, in the order −z, −y,
    /// +y, −x, +x, +z; `None` for a side without surface (no ceiling).
    sides: [Option<Side>; 6],
}

impl Shell {
    /// The distance to the shell along the ray from `o` (inside the room) and its side.
    fn cast(&self, o: [f32; 3], d: [f32; 3]) -> Option<(f32, usize)> {
        let mut best: Option<(f32, usize)> = None;
        for a in 0..3 {
            let (t, side) = if d[a] > 1e-9 {
                ((self.size[a] - o[a]) / d[a], [4, 2, 5][a])
            } else if d[a] < -1e-9 {
                (-o[a] / d[a], [3, 1, 0][a])
            } else {
                continue;
            };
            if best.is_none_or(|(b, _)| t < b) {
                best = Some((t, side));
            }
        }
        best.filter(|&(_, side)| self.sides[side].is_some())
    }
}

/// The world and its derived tables for rendering.
struct Scene {
    shell: Shell,
    /// The furniture's triangles (owner: index into the tables below).
    caster: RayCaster,
    normal: Vec<[f32; 3]>,
    color: Vec<[f32; 3]>,
    part: Vec<u32>,
    /// Share of the part's surface without depth (dark or specular), in persistent patches.
    part_dropout: Vec<f64>,
    /// Seed of the persistent hole pattern (one per room, so that every frame misses the
    /// same patches).
    hole_seed: u64,
}

/// What one pixel of a rendered frame holds.
#[derive(Debug, Clone, Copy)]
struct Pixel {
    /// Noisy depth (0: none).
    depth: f32,
    color: [u8; 3],
    /// The part seen (`u32::MAX`: none).
    part: u32,
    /// The surface point seen.
    point: [f32; 3],
    /// The pixel's unit ray in world coordinates (what fusion integrates along).
    dir: [f32; 3],
}

fn luminance(c: [f32; 3]) -> f32 {
    0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2]
}

/// Smooth value noise in −1..=1 at `point`: hashed lattice values every `scale` metres,
/// trilinearly interpolated (the surface texture, fixed in the world so that every view sees
/// the same).
fn value_noise(point: [f32; 3], scale: f32, seed: u64) -> f32 {
    let q = point.map(|c| c / scale);
    let base = q.map(|c| c.floor());
    let frac = [0, 1, 2].map(|a| {
        let t = q[a] - base[a];
        t * t * (3.0 - 2.0 * t)
    });
    let mut sum = 0.0f32;
    for corner in 0..8u32 {
        let mut weight = 1.0f32;
        let mut h = seed;
        for a in 0..3 {
            let bit = (corner >> a) & 1;
            weight *= if bit == 1 { frac[a] } else { 1.0 - frac[a] };
            h = mix(h, (base[a] as i64 + i64::from(bit)) as u64);
        }
        sum += weight * ((h >> 11) as f32 / (1u64 << 53) as f32 * 2.0 - 1.0);
    }
    sum
}

/// Whether the persistent hole pattern drops a surface point with probability `p`.
fn in_hole(point: [f32; 3], cell: f32, p: f64, seed: u64) -> bool {
    if p <= 0.0 {
        return false;
    }
    let k = point.map(|c| (c / cell).floor() as i64 as u64);
    let h = mix(mix(mix(seed, k[0]), k[1]), k[2]);
    (h >> 11) as f64 / (1u64 << 53) as f64 <= p
}

/// Renders one frame: per pixel the noisy depth, colour and part seen.
fn render(scene: &Scene, pose: &Pose, params: &ScanParams, seed: u64, stride: u32) -> Vec<Pixel> {
    let k = params.intrinsics();
    let m = pose.0;
    let eye = [m[(0, 3)] as f32, m[(1, 3)] as f32, m[(2, 3)] as f32];
    let exposure = {
        let mut rng = ChaCha8Rng::seed_from_u64(mix(seed, u64::MAX));
        rng.random_range(0.9f32..1.1)
    };
    (0..params.height.div_ceil(stride))
        .into_par_iter()
        .flat_map_iter(|row| {
            let v = row * stride;
            let mut rng = ChaCha8Rng::seed_from_u64(mix(seed, u64::from(v)));
            (0..params.width.div_ceil(stride))
                .map(|col| {
                    let u = col * stride;
                    let cam = [
                        ((u as f64 - k.cx) / k.fx) as f32,
                        ((v as f64 - k.cy) / k.fy) as f32,
                        1.0,
                    ];
                    let cam = normalize(cam);
                    let dir = normalize([0, 1, 2].map(|r| {
                        (m[(r, 0)] as f32) * cam[0]
                            + (m[(r, 1)] as f32) * cam[1]
                            + (m[(r, 2)] as f32) * cam[2]
                    }));
                    let noise: [f32; 4] = [
                        rng.sample(StandardNormal),
                        rng.sample(StandardNormal),
                        rng.sample(StandardNormal),
                        rng.sample(StandardNormal),
                    ];
                    let grazing_jitter: f32 = rng.random_range(0.0..0.5);
                    let shell = scene.shell.cast(eye, dir);
                    let furniture = scene.caster.cast(eye, dir);
                    let (t, part, n, c) = match (furniture, shell) {
                        (Some(hit), s) if s.is_none_or(|(ts, _)| hit.t < ts) => {
                            let f = hit.owner as usize;
                            (hit.t, scene.part[f], scene.normal[f], scene.color[f])
                        }
                        (_, Some((ts, side))) => {
                            let (part, n, c) = scene.shell.sides[side].expect("a hit side exists");
                            (ts, part, n, c)
                        }
                        _ => {
                            return Pixel {
                                depth: 0.0,
                                color: [0; 3],
                                part: u32::MAX,
                                point: [0.0; 3],
                                dir,
                            };
                        }
                    };
                    let point = [0, 1, 2].map(|a| eye[a] + t * dir[a]);
                    let texture = 1.0
                        + params.texture_amplitude
                            * value_noise(
                                point,
                                params.texture_scale,
                                mix(scene.hole_seed, u64::from(part)),
                            );
                    let color = [0, 1, 2].map(|a| {
                        (c[a] * texture * exposure + params.color_noise * noise[a])
                            .round()
                            .clamp(0.0, 255.0) as u8
                    });
                    let z = t * cam[2];
                    let cos = (n[0] * dir[0] + n[1] * dir[1] + n[2] * dir[2]).abs();
                    let missing = z > params.max_depth
                        || cos < params.grazing_cos * (1.0 + grazing_jitter)
                        || in_hole(
                            point,
                            params.hole_cell,
                            scene.part_dropout[part as usize],
                            scene.hole_seed,
                        );
                    let depth = if missing {
                        0.0
                    } else {
                        let [a, b] = params.depth_noise;
                        let sigma = a + b * (z - 0.4).max(0.0).powi(2);
                        (z + sigma * noise[3]).max(0.01)
                    };
                    Pixel {
                        depth,
                        color,
                        part,
                        point,
                        dir,
                    }
                })
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Scans the room of `seed` (the layout [`super::generate_room`] would furnish with
/// `room_params`) along a hand-held path and fuses it; `features` (dimension 0: none) makes
/// the feature maps of the kept frames, with `features.class_seed` shared by a dataset.
pub fn scan_room(
    seed: u64,
    room_params: &RoomParams,
    params: &ScanParams,
    features: &FeatureParams,
) -> Result<ScannedRoom> {
    room_params.validate()?;
    params.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut layout = super::room::layout(&mut rng, room_params)?;
    super::room::add_clutter(&mut layout, &mut rng);
    // The camera renders a coarse tessellation (flat faces look the same at any spacing, and
    // a shallow hierarchy casts faster); the labels come from a fine one.
    let world = world_tessellation(&layout, params.render_spacing);
    let fine = world_tessellation(&layout, params.world_spacing);
    if world.tris.is_empty() {
        return Err(Error::invalid(format!(
            "synth scan: room {seed} has no surface"
        )));
    }
    let normal: Vec<[f32; 3]> = world
        .tris
        .iter()
        .map(|t| {
            let n = cross(sub(t[1], t[0]), sub(t[2], t[0]));
            normalize(n)
        })
        .collect();
    // A part's colour: the mean of its triangles' (`None` for a part with no triangle).
    let mut sums = vec![([0.0f32; 3], 0usize); world.parts.len()];
    for (&q, c) in world.part.iter().zip(&world.colors) {
        let e = &mut sums[q as usize];
        (0..3).for_each(|a| e.0[a] += c[a]);
        e.1 += 1;
    }
    let part_color: Vec<Option<[f32; 3]>> = sums
        .iter()
        .map(|&(sum, n)| (n > 0).then(|| sum.map(|s| s / n as f32)))
        .collect();
    let part_dropout: Vec<f64> = world
        .parts
        .iter()
        .zip(&part_color)
        .map(|(p, color)| {
            let nyu40 = world.objects[p.instance as usize].nyu40;
            let mut p = 0.0;
            if color.is_some_and(|c| luminance(c) < params.dark_luminance) {
                p += params.dark_dropout;
            }
            if SPECULAR.contains(&nyu40) {
                p += params.specular_dropout;
            }
            p.min(1.0)
        })
        .collect();
    let structural =
        |part: u32| world.objects[world.parts[part as usize].instance as usize].is_structural();
    let mut sides: [Option<Side>; 6] = [None; 6];
    let inward: [[f32; 3]; 6] = [
        [0.0, 0.0, 1.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 0.0, -1.0],
    ];
    // The shell's instances are floor, walls −y, +y, −x, +x, ceiling: the sides' order.
    for (side, normal_in) in inward.iter().enumerate() {
        let Some(pi) = world
            .parts
            .iter()
            .position(|p| p.instance as usize == side && world.objects[side].is_structural())
        else {
            continue;
        };
        if let Some(color) = part_color[pi] {
            sides[side] = Some((pi as u32, *normal_in, color));
        }
    }
    let furniture: Vec<usize> = (0..world.tris.len())
        .filter(|&f| !structural(world.part[f]))
        .collect();
    let scene = Scene {
        shell: Shell {
            size: layout.size,
            sides,
        },
        caster: RayCaster::new(
            furniture.iter().map(|&f| world.tris[f]).collect(),
            (0..furniture.len() as u32).collect(),
        ),
        normal: furniture.iter().map(|&f| normal[f]).collect(),
        color: furniture.iter().map(|&f| world.colors[f]).collect(),
        part: furniture.iter().map(|&f| world.part[f]).collect(),
        part_dropout,
        hole_seed: mix(seed, 0x4f4c_4553),
    };
    let poses = path::camera_path(&layout, params, &mut rng);
    if poses.is_empty() {
        return Err(Error::invalid(format!(
            "synth scan: room {seed} leaves no free spot for the camera"
        )));
    }
    let frame_seed: u64 = rng.random();
    let field = feature_map::SpatialField::new(features.dim, params, mix(seed, 0x5350_4154));
    let embeddings = (features.dim > 0).then(|| {
        feature_map::part_embeddings(&world.parts, &world.objects, features, params, seed)
    });

    let [w, d, h] = layout.size;
    let mut tsdf = tsdf::Tsdf::new(
        [-0.1, -0.1, -0.1],
        [w + 0.1, d + 0.1, h + 0.1],
        params.voxel,
        params.truncation,
    );
    let k = params.intrinsics();
    let mut frames = Vec::new();
    for (fi, pose) in poses.iter().enumerate() {
        let fseed = mix(frame_seed, fi as u64);
        // Kept frames are rendered in full; the others only at the fusion's pixel stride.
        let keep = fi % params.keep_every == 0;
        let stride = if keep { 1 } else { FUSION_STRIDE };
        let pixels = render(&scene, pose, params, fseed, stride);
        let m = pose.0;
        let eye = [m[(0, 3)] as f32, m[(1, 3)] as f32, m[(2, 3)] as f32];
        let forward = [m[(0, 2)] as f32, m[(1, 2)] as f32, m[(2, 2)] as f32];
        let row = params.width.div_ceil(stride);
        for v in (0..params.height).step_by(FUSION_STRIDE as usize) {
            for u in (0..params.width).step_by(FUSION_STRIDE as usize) {
                let px = pixels[((v / stride) * row + u / stride) as usize];
                if px.depth <= 0.0 {
                    continue;
                }
                tsdf.integrate_ray(eye, px.dir, forward, px.depth, px.color.map(f32::from));
            }
        }
        if !keep {
            continue;
        }
        let size = (params.width, params.height);
        let (features_map, feature_size) = match &embeddings {
            Some(e) => {
                let part: Vec<u32> = pixels.iter().map(|p| p.part).collect();
                let point: Vec<[f32; 3]> = pixels.iter().map(|p| p.point).collect();
                let mut frng = ChaCha8Rng::seed_from_u64(mix(fseed, 7));
                feature_map::frame_map(&part, &point, size, e, &field, features, params, &mut frng)
            }
            None => (Vec::new(), (0, 0)),
        };
        frames.push(ScanFrame {
            pose: *pose,
            color: ColorImage {
                width: size.0,
                height: size.1,
                data: pixels.iter().flat_map(|p| p.color).collect(),
            },
            depth: DepthImage {
                width: size.0,
                height: size.1,
                data: pixels.iter().map(|p| p.depth).collect(),
            },
            features: features_map,
            feature_size,
        });
    }

    let surface =
        tsdf::drop_small_components(tsdf.extract(params.min_weight), params.min_component);
    if surface.vertices.is_empty() {
        return Err(Error::invalid(format!(
            "synth scan: room {seed} fused to an empty surface"
        )));
    }
    // Ground truth: the instance of the nearest clean surface sample (triangle corners and
    // centroids).
    let mut samples = Vec::with_capacity(fine.tris.len() * 4);
    let mut sample_instance = Vec::with_capacity(fine.tris.len() * 4);
    for (t, &p) in fine.tris.iter().zip(&fine.part) {
        let inst = fine.parts[p as usize].instance;
        let centroid = [0, 1, 2].map(|a| (t[0][a] + t[1][a] + t[2][a]) / 3.0);
        for q in [t[0], t[1], t[2], centroid] {
            samples.push(q);
            sample_instance.push(inst);
        }
    }
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&samples)
        .map_err(|e| Error::invalid(format!("synth scan: indexing room {seed}: {e:?}")))?;
    let instance: Vec<u32> = surface
        .vertices
        .par_iter()
        .map(|p| {
            let nearest = tree
                .query(p)
                .nearest_n::<SquaredEuclidean<f32>>(std::num::NonZeroUsize::MIN)
                .execute();
            sample_instance[nearest[0].item as usize]
        })
        .collect();
    let mut objects = world.objects;
    let nyu40 = label(&mut objects, &surface.vertices, &instance);
    let colors = surface
        .colors
        .iter()
        .map(|c| c.map(|x| x.round().clamp(0.0, 255.0) as u8))
        .collect();
    Ok(ScannedRoom {
        room: SynthRoom {
            mesh: Mesh {
                vertices: surface.vertices,
                colors: Some(colors),
                alpha: None,
                normals: None,
                faces: surface.faces,
            },
            nyu40,
            instance,
            objects,
        },
        frames,
        intrinsics: k,
        frames_fused: poses.len(),
    })
}

/// Writes a scan's kept frames under `dir` in ScanNet's SensReader export layout:
/// `color/<i>.jpg`, `depth/<i>.png` (16-bit millimetres), `pose/<i>.txt` (4×4
/// camera-to-world), `intrinsic/intrinsic_{color,depth}.txt` (4×4), and with features
/// `features/<i>.npy` (`[C, h, w]` float32). Returns the bytes written.
pub fn write_frames(dir: &Path, scan: &ScannedRoom) -> Result<u64> {
    let with_features = scan.frames.iter().any(|f| !f.features.is_empty());
    let mut subs = vec!["color", "depth", "pose", "intrinsic"];
    if with_features {
        subs.push("features");
    }
    for sub in &subs {
        let p = dir.join(sub);
        std::fs::create_dir_all(&p).map_err(|e| Error::io(&p, e))?;
    }
    let k = scan.intrinsics;
    let kt = format!(
        "{} 0 {} 0\n0 {} {} 0\n0 0 1 0\n0 0 0 1\n",
        k.fx, k.cx, k.fy, k.cy
    );
    for name in ["intrinsic_color.txt", "intrinsic_depth.txt"] {
        let p = dir.join("intrinsic").join(name);
        std::fs::write(&p, &kt).map_err(|e| Error::io(&p, e))?;
    }
    scan.frames
        .par_iter()
        .enumerate()
        .try_for_each(|(i, f)| -> Result<()> {
            write_color(&dir.join("color").join(format!("{i}.jpg")), &f.color)?;
            write_depth(
                &dir.join("depth").join(format!("{i}.png")),
                &f.depth,
                1000.0,
            )?;
            let m = f.pose.0;
            let text: String = (0..4)
                .map(|r| {
                    let row: Vec<String> = (0..4).map(|c| format!("{:.9}", m[(r, c)])).collect();
                    row.join(" ") + "\n"
                })
                .collect();
            let p = dir.join("pose").join(format!("{i}.txt"));
            std::fs::write(&p, text).map_err(|e| Error::io(&p, e))?;
            if !f.features.is_empty() {
                let (w, h) = f.feature_size;
                let c = f.features.len() / (w * h) as usize;
                crate::npy::write_f32(
                    &dir.join("features").join(format!("{i}.npy")),
                    &[c as u64, h as u64, w as u64],
                    &f.features,
                )?;
            }
            Ok(())
        })?;
    dir_size(dir)
}

/// Total size of the files under `dir`.
fn dir_size(dir: &Path) -> Result<u64> {
    let mut total = 0;
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let meta = entry.metadata().map_err(|e| Error::io(entry.path(), e))?;
        total += if meta.is_dir() {
            dir_size(&entry.path())?
        } else {
            meta.len()
        };
    }
    Ok(total)
}
