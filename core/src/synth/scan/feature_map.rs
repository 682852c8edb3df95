//! Simulated foundation-model feature maps of rendered frames: a per-pixel embedding from what
//! the pixel sees (class prototype with a family structure, per-part and per-material
//! variation shared by a class, a small per-instance variation), a smooth view-dependent
//! field per frame, then mean-pooled to square patches (so that a patch on a boundary mixes
//! both sides, as a ViT's token does) and noised per patch.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::super::features::{gaussian, mix, normalise, prototype, prototype_in, related_family};
use super::super::tessellate::PartInfo;
use super::super::{FeatureParams, SynthObject};
use super::ScanParams;

/// The unit embedding of every part of a room.
pub(super) fn part_embeddings(
    parts: &[PartInfo],
    objects: &[SynthObject],
    features: &FeatureParams,
    scan: &ScanParams,
    room_seed: u64,
) -> Vec<Vec<f32>> {
    let dim = features.dim;
    parts
        .iter()
        .map(|p| {
            let object = &objects[p.instance as usize];
            let nyu40 = object.nyu40;
            // Walls, floor and ceiling are told apart more easily than related furniture.
            let mut e = match related_family(nyu40) {
                None => prototype(
                    nyu40,
                    &FeatureParams {
                        family_similarity: scan.structural_family_similarity,
                        ..features.clone()
                    },
                ),
                Some(fam) => prototype_in(nyu40, fam, features),
            };
            let class_key = mix(features.class_seed, u64::from(nyu40));
            let terms = [
                (mix(class_key, 10_000 + u64::from(p.index)), scan.part_sigma),
                (
                    mix(class_key, 20_000 + u64::from(p.material)),
                    scan.material_sigma,
                ),
                (
                    mix(room_seed, 30_000 + u64::from(p.instance)),
                    features.instance_sigma,
                ),
            ];
            for (seed, sigma) in terms {
                if sigma > 0.0 {
                    let g = gaussian(&mut ChaCha8Rng::seed_from_u64(seed), dim);
                    e.iter_mut().zip(&g).for_each(|(x, y)| *x += sigma * y);
                }
            }
            normalise(&mut e);
            e
        })
        .collect()
}

/// A smooth vector field fixed in the room: a few random plane waves.
pub(super) struct SpatialField {
    waves: Vec<(Vec<f32>, [f32; 3], f32)>,
}

impl SpatialField {
    /// The field of a room.
    pub fn new(dim: usize, scan: &ScanParams, seed: u64) -> SpatialField {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let k = std::f32::consts::TAU / scan.spatial_wavelength;
        let waves = if scan.spatial_sigma > 0.0 && dim > 0 {
            (0..4)
                .map(|_| {
                    let mut v = gaussian(&mut rng, dim);
                    v.iter_mut().for_each(|x| *x *= scan.spatial_sigma / 2.0);
                    let d = super::super::objects::raycast::normalize(std::array::from_fn(|_| {
                        rng.sample::<f32, _>(StandardNormal)
                    }));
                    (
                        v,
                        d.map(|c| c * k),
                        rng.random_range(0.0..std::f32::consts::TAU),
                    )
                })
                .collect()
        } else {
            Vec::new()
        };
        SpatialField { waves }
    }

    /// Adds the field at `p` to `out`.
    fn add_at(&self, p: [f32; 3], out: &mut [f32]) {
        for (v, w, phase) in &self.waves {
            let a = (w[0] * p[0] + w[1] * p[1] + w[2] * p[2] + phase).cos();
            out.iter_mut().zip(v).for_each(|(x, y)| *x += a * y);
        }
    }
}

/// The `[dim, h, w]` map of one frame (row-major, `h = ⌈height / patch⌉`, `w = ⌈width /
/// patch⌉`) from the part seen at every pixel (`u32::MAX`: nothing).
#[allow(clippy::too_many_arguments)]
pub(super) fn frame_map(
    pixel_part: &[u32],
    pixel_point: &[[f32; 3]],
    size: (u32, u32),
    embeddings: &[Vec<f32>],
    field: &SpatialField,
    features: &FeatureParams,
    scan: &ScanParams,
    rng: &mut ChaCha8Rng,
) -> (Vec<f32>, (u32, u32)) {
    let dim = features.dim;
    let (width, height) = size;
    let p = scan.feature_patch;
    let (mw, mh) = (width.div_ceil(p), height.div_ceil(p));
    // The smooth view-dependent field: a few random plane waves per frame.
    let waves: Vec<(Vec<f32>, [f32; 2], f32)> = (0..3)
        .map(|_| {
            let v = gaussian(rng, dim);
            let f = [
                rng.random_range(-2.0f32..2.0),
                rng.random_range(-2.0f32..2.0),
            ];
            (v, f, rng.random_range(0.0..std::f32::consts::TAU))
        })
        .collect();
    let mut map = vec![0.0f32; dim * (mw * mh) as usize];
    let mut counts: Vec<(u32, u32)> = Vec::new();
    let mut cell = vec![0.0f32; dim];
    for my in 0..mh {
        for mx in 0..mw {
            counts.clear();
            let mut pixels = 0u32;
            let mut seen = 0u32;
            let mut centre = [0.0f32; 3];
            for v in my * p..((my + 1) * p).min(height) {
                for u in mx * p..((mx + 1) * p).min(width) {
                    pixels += 1;
                    let part = pixel_part[(v * width + u) as usize];
                    if part == u32::MAX {
                        continue;
                    }
                    seen += 1;
                    let q = pixel_point[(v * width + u) as usize];
                    (0..3).for_each(|a| centre[a] += q[a]);
                    match counts.iter_mut().find(|(q, _)| *q == part) {
                        Some((_, n)) => *n += 1,
                        None => counts.push((part, 1)),
                    }
                }
            }
            cell.fill(0.0);
            for &(part, n) in &counts {
                let w = n as f32 / pixels as f32;
                cell.iter_mut()
                    .zip(&embeddings[part as usize])
                    .for_each(|(x, y)| *x += w * y);
            }
            if seen > 0 {
                let c = centre.map(|x| x / seen as f32);
                let mut f = vec![0.0f32; dim];
                field.add_at(c, &mut f);
                let w = seen as f32 / pixels as f32;
                cell.iter_mut().zip(&f).for_each(|(x, y)| *x += w * y);
            }
            let (cu, cv) = (
                (mx as f32 + 0.5) * p as f32 / width as f32,
                (my as f32 + 0.5) * p as f32 / height as f32,
            );
            for (v, f, phase) in &waves {
                let a = scan.view_sigma
                    * (std::f32::consts::TAU * (f[0] * cu + f[1] * cv) + phase).cos();
                cell.iter_mut().zip(v).for_each(|(x, y)| *x += a * y);
            }
            let at = (my * mw + mx) as usize;
            for (c, &x) in cell.iter().enumerate() {
                map[c * (mw * mh) as usize + at] = x;
            }
        }
    }
    let plane = (mw * mh) as usize;
    if scan.context_weight > 0.0 && scan.context_radius > 0 {
        let beta = scan.context_weight.min(1.0);
        for c in 0..dim {
            let ch = &mut map[c * plane..(c + 1) * plane];
            let blurred = box_blur(ch, (mw as usize, mh as usize), scan.context_radius as usize);
            ch.iter_mut()
                .zip(&blurred)
                .for_each(|(x, b)| *x = (1.0 - beta) * *x + beta * b);
        }
    }
    let s = scan.patch_sigma / (dim as f32).sqrt();
    for x in map.iter_mut() {
        let noise: f32 = rng.sample(StandardNormal);
        *x += s * noise;
    }
    (map, (mw, mh))
}

/// Mean over the `(2r + 1)²` box around every cell of a `w × h` plane (clipped at the
/// borders), separably.
fn box_blur(plane: &[f32], (w, h): (usize, usize), r: usize) -> Vec<f32> {
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut out = vec![0.0f32; src.len()];
        for y in 0..h {
            for x in 0..w {
                let (pos, len) = if horizontal { (x, w) } else { (y, h) };
                let (lo, hi) = (pos.saturating_sub(r), (pos + r).min(len - 1));
                let mut sum = 0.0;
                for q in lo..=hi {
                    sum += if horizontal {
                        src[y * w + q]
                    } else {
                        src[q * w + x]
                    };
                }
                out[y * w + x] = sum / (hi - lo + 1) as f32;
            }
        }
        out
    };
    pass(&pass(plane, true), false)
}
