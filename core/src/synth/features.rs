//! Simulated semantic superpoint features that behave like projected DINOv2 features:
//! one random prototype per class (shared across a dataset), related classes partly aligned,
//! a small perturbation per instance, a smooth spatial drift, noise per superpoint.

use std::collections::HashMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::{FeatureParams, SynthRoom};
use crate::{Error, Features, Result};

/// SplitMix64 finaliser, to derive independent seeds from (seed, id) pairs.
pub(crate) fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A vector with i.i.d. N(0, 1/dim) entries (norm ≈ 1).
pub(crate) fn gaussian(rng: &mut ChaCha8Rng, dim: usize) -> Vec<f32> {
    let s = 1.0 / (dim as f32).sqrt();
    (0..dim)
        .map(|_| rng.sample::<f32, _>(StandardNormal) * s)
        .collect()
}

pub(crate) fn normalise(v: &mut [f32]) {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if n > 0.0 {
        v.iter_mut().for_each(|x| *x /= n);
    }
}

/// Families of classes that look alike to a 2D foundation model.
pub(crate) fn family(nyu40: u32) -> u64 {
    match nyu40 {
        1 | 2 | 22 => 1,           // wall, floor, ceiling
        5 | 6 => 2,                // chair, sofa
        7 | 12 | 14 => 3,          // table, counter, desk
        3 | 10 | 24 | 39 => 4,     // cabinet, bookshelf, refrigerator, otherfurniture
        8 | 9 | 11 | 16 | 28 => 5, // door, window, picture, curtain, shower curtain
        33 | 34 | 36 => 6,         // toilet, sink, bathtub
        4 => 7,                    // bed
        _ => 8,
    }
}

/// The furniture families of the calibration: tables with desks and counters,
/// cabinets with shelves, refrigerators and other furniture, chairs with sofas and beds; wall,
/// floor and ceiling are in none (each is told apart from the others).
pub(crate) fn related_family(nyu40: u32) -> Option<u64> {
    match nyu40 {
        1 | 2 | 22 => None,
        4 => Some(2),
        c => Some(family(c)),
    }
}

/// The unit prototype of NYU40 class `nyu40` for a dataset's `class_seed`.
pub(crate) fn prototype(nyu40: u32, params: &FeatureParams) -> Vec<f32> {
    prototype_in(nyu40, family(nyu40), params)
}

/// The unit prototype of class `nyu40` sharing `params.family_similarity` with family `fam`.
pub(crate) fn prototype_in(nyu40: u32, fam: u64, params: &FeatureParams) -> Vec<f32> {
    let dim = params.dim;
    let mut own = gaussian(
        &mut ChaCha8Rng::seed_from_u64(mix(params.class_seed, u64::from(nyu40))),
        dim,
    );
    let shared = gaussian(
        &mut ChaCha8Rng::seed_from_u64(mix(params.class_seed, 1_000_000 + fam)),
        dim,
    );
    normalise(&mut own);
    let mut shared = shared;
    normalise(&mut shared);
    let rho = params.family_similarity.clamp(0.0, 1.0);
    let (a, b) = ((1.0 - rho).sqrt(), rho.sqrt());
    let mut p: Vec<f32> = own
        .iter()
        .zip(&shared)
        .map(|(x, y)| a * x + b * y)
        .collect();
    normalise(&mut p);
    p
}

fn check(params: &FeatureParams) -> Result<()> {
    if params.dim == 0 {
        return Err(Error::invalid(
            "simulate_sp_features: dim must be at least 1",
        ));
    }
    for (name, v) in [
        ("instance_sigma", params.instance_sigma),
        ("noise_sigma", params.noise_sigma),
        ("spatial_sigma", params.spatial_sigma),
        ("family_similarity", params.family_similarity),
        ("bleed_radius", params.bleed_radius),
        ("bleed_weight", params.bleed_weight),
    ] {
        if !v.is_finite() || v < 0.0 {
            return Err(Error::invalid(format!(
                "simulate_sp_features: {name} must be finite and non-negative, got {v}"
            )));
        }
    }
    if params.bleed_weight > 1.0 {
        return Err(Error::invalid(format!(
            "simulate_sp_features: bleed_weight must be at most 1, got {}",
            params.bleed_weight
        )));
    }
    if params.family_similarity > 1.0 {
        return Err(Error::invalid(format!(
            "simulate_sp_features: family_similarity must be at most 1, got {}",
            params.family_similarity
        )));
    }
    Ok(())
}

/// Boundary bleeding, as image features projected onto points blur across object borders:
/// every point's cell (side `bleed_radius`) gets the mix of the instance vectors of all points
/// in its 3×3×3 cell neighbourhood. Returns each vertex's cell and the cells' unit-sum mixes
/// (empty when bleeding is off).
fn bleed(room: &SynthRoom, inst_vec: &[Vec<f32>], params: &FeatureParams) -> (Vec<u32>, Vec<f32>) {
    if params.bleed_weight <= 0.0 || params.bleed_radius <= 0.0 {
        return (Vec::new(), Vec::new());
    }
    let r = params.bleed_radius;
    let key = |p: &[f32; 3]| p.map(|c| (c / r).floor() as i32);
    let mut cells: HashMap<[i32; 3], u32> = HashMap::new();
    let mut hist: Vec<Vec<(u32, u32)>> = Vec::new();
    let mut keys: Vec<[i32; 3]> = Vec::new();
    let cell_of: Vec<u32> = room
        .mesh
        .vertices
        .iter()
        .zip(&room.instance)
        .map(|(p, &inst)| {
            let k = key(p);
            let c = *cells.entry(k).or_insert_with(|| {
                hist.push(Vec::new());
                keys.push(k);
                hist.len() as u32 - 1
            });
            let h = &mut hist[c as usize];
            match h.iter_mut().find(|(i, _)| *i == inst) {
                Some((_, n)) => *n += 1,
                None => h.push((inst, 1)),
            }
            c
        })
        .collect();
    let dim = params.dim;
    let mut cell_vec = vec![0.0f32; keys.len() * dim];
    let mut acc: Vec<(u32, u32)> = Vec::new();
    for (c, k) in keys.iter().enumerate() {
        acc.clear();
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let Some(&o) = cells.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else {
                        continue;
                    };
                    for &(inst, n) in &hist[o as usize] {
                        match acc.iter_mut().find(|(i, _)| *i == inst) {
                            Some((_, m)) => *m += n,
                            None => acc.push((inst, n)),
                        }
                    }
                }
            }
        }
        let total: u32 = acc.iter().map(|&(_, n)| n).sum();
        let row = &mut cell_vec[c * dim..(c + 1) * dim];
        for &(inst, n) in &acc {
            let w = n as f32 / total as f32;
            row.iter_mut()
                .zip(&inst_vec[inst as usize])
                .for_each(|(x, y)| *x += w * y);
        }
    }
    (cell_of, cell_vec)
}

/// See [`super::simulate_sp_features`].
pub(crate) fn simulate(
    room: &SynthRoom,
    superpoint: &[u32],
    num_superpoints: usize,
    params: &FeatureParams,
    seed: u64,
) -> Result<Features> {
    check(params)?;
    let n = room.mesh.len();
    if superpoint.len() != n {
        return Err(Error::invalid(format!(
            "simulate_sp_features: {} superpoint ids for {n} vertices",
            superpoint.len()
        )));
    }
    if room.instance.len() != n {
        return Err(Error::invalid(format!(
            "simulate_sp_features: room has {} instance labels for {n} vertices",
            room.instance.len()
        )));
    }
    if let Some((i, &s)) = superpoint
        .iter()
        .enumerate()
        .find(|&(_, &s)| s as usize >= num_superpoints)
    {
        return Err(Error::invalid(format!(
            "simulate_sp_features: vertex {i} has superpoint id {s}, out of range 0..{num_superpoints}"
        )));
    }
    let dim = params.dim;
    // Instance vectors: class prototype plus a small perturbation.
    let mut inst_vec: Vec<Vec<f32>> = Vec::with_capacity(room.objects.len());
    for (k, o) in room.objects.iter().enumerate() {
        if o.instance as usize != k {
            return Err(Error::invalid(format!(
                "simulate_sp_features: object {k} has instance {} (must equal its index)",
                o.instance
            )));
        }
        let mut v = prototype(o.nyu40, params);
        let mut rng = ChaCha8Rng::seed_from_u64(mix(seed, 2_000_000 + k as u64));
        let g = gaussian(&mut rng, dim);
        v.iter_mut()
            .zip(&g)
            .for_each(|(x, y)| *x += params.instance_sigma * y);
        normalise(&mut v);
        inst_vec.push(v);
    }
    if let Some((i, &inst)) = room
        .instance
        .iter()
        .enumerate()
        .find(|&(_, &k)| k as usize >= inst_vec.len())
    {
        return Err(Error::invalid(format!(
            "simulate_sp_features: vertex {i} has instance {inst}, but the room has {} objects",
            inst_vec.len()
        )));
    }
    let (cell_of, cell_vec) = bleed(room, &inst_vec, params);
    let beta = if cell_vec.is_empty() {
        0.0
    } else {
        params.bleed_weight
    };
    // Mix per superpoint by point counts, and accumulate centroids.
    let mut data = vec![0.0f32; num_superpoints * dim];
    let mut centroid = vec![[0.0f64; 3]; num_superpoints];
    let mut count = vec![0usize; num_superpoints];
    for (v, ((&s, &inst), p)) in superpoint
        .iter()
        .zip(&room.instance)
        .zip(&room.mesh.vertices)
        .enumerate()
    {
        let s = s as usize;
        let row = &mut data[s * dim..(s + 1) * dim];
        row.iter_mut()
            .zip(&inst_vec[inst as usize])
            .for_each(|(x, y)| *x += (1.0 - beta) * y);
        if beta > 0.0 {
            let c = cell_of[v] as usize;
            row.iter_mut()
                .zip(&cell_vec[c * dim..(c + 1) * dim])
                .for_each(|(x, y)| *x += beta * y);
        }
        for k in 0..3 {
            centroid[s][k] += f64::from(p[k]);
        }
        count[s] += 1;
    }
    // A smooth random field over space (features drift across large surfaces and views).
    let mut field_rng = ChaCha8Rng::seed_from_u64(mix(seed, 3_000_000));
    let waves: Vec<([f32; 3], f32, Vec<f32>)> = (0..4)
        .map(|_| {
            let mut dir: [f32; 3] = [0.0; 3];
            for d in &mut dir {
                *d = field_rng.sample(StandardNormal);
            }
            let len = (dir.iter().map(|x| x * x).sum::<f32>()).sqrt().max(1e-6);
            let wavelength = field_rng.random_range(2.0f32..5.0);
            let k = std::f32::consts::TAU / wavelength / len;
            let phase = field_rng.random_range(0.0f32..std::f32::consts::TAU);
            (dir.map(|x| x * k), phase, gaussian(&mut field_rng, dim))
        })
        .collect();
    let mut noise_rng = ChaCha8Rng::seed_from_u64(mix(seed, 4_000_000));
    for s in 0..num_superpoints {
        let row = &mut data[s * dim..(s + 1) * dim];
        if count[s] == 0 {
            continue;
        }
        normalise(row);
        let c = centroid[s].map(|v| (v / count[s] as f64) as f32);
        for (kvec, phase, v) in &waves {
            let a = params.spatial_sigma
                * 0.5
                * (kvec[0] * c[0] + kvec[1] * c[1] + kvec[2] * c[2] + phase).sin();
            row.iter_mut().zip(v).for_each(|(x, y)| *x += a * y);
        }
        let g = gaussian(&mut noise_rng, dim);
        row.iter_mut()
            .zip(&g)
            .for_each(|(x, y)| *x += params.noise_sigma * y);
        normalise(row);
    }
    Features::new(num_superpoints, dim, data)
}
