//! The five sample kinds cut from a labelled scan (REFERENCE §3.5): the whole object, its
//! bounding-box crop, a fragment of it, a non-object crop, and the whole multi-object scene.

use std::collections::HashSet;

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::super::furniture::u;
use super::scan::{Scan, overlap, surface_cells};
use super::scene::ObjectScene;
use super::{ObjectDataParams, ObjectSample, SampleKind};

/// Cuts every sample kind that the scan allows (a kind is left out when too few points
/// remain, or, for `multi`, when fewer than two objects are seen well enough).
pub fn cut_samples(
    rng: &mut ChaCha8Rng,
    scene: &ObjectScene,
    scan: &Scan,
    params: &ObjectDataParams,
) -> Vec<ObjectSample> {
    let grid = params.overlap_grid;
    let full: Vec<HashSet<[u16; 3]>> = scene
        .objects
        .iter()
        .map(|o| surface_cells(o, grid, rng))
        .collect();
    let overlap_of = |k: usize, idx: &[usize]| {
        overlap(
            &full[k],
            &scene.objects[k],
            grid,
            idx.iter()
                .filter(|&&i| scan.owner[i] == Some(k))
                .map(|&i| scan.points[i]),
        )
    };
    let all: Vec<usize> = (0..scan.points.len()).collect();
    let visible: Vec<bool> = (0..scene.objects.len())
        .map(|k| overlap_of(k, &all) >= params.visible_overlap)
        .collect();
    if !visible[0] {
        return Vec::new();
    }
    let class = scene.objects[0].class.clone();
    let centre0 = scene.objects[0].centre();
    let sample = |kind: SampleKind, idx: &[usize], fg: &[usize]| -> Option<ObjectSample> {
        if idx.len() < params.min_points {
            return None;
        }
        let centres = fg.iter().map(|&k| scene.objects[k].centre()).collect();
        let labels = idx
            .iter()
            .map(|&i| match scan.owner[i] {
                Some(k) => fg.iter().position(|&f| f == k).map_or(0, |j| j as u32 + 1),
                None => 0,
            })
            .collect();
        Some(ObjectSample {
            kind,
            class: class.clone(),
            points: idx.iter().map(|&i| scan.points[i]).collect(),
            labels,
            centres,
            main_overlap: Some(overlap_of(0, idx)),
        })
    };
    let mut out = Vec::new();
    // object: the main object's points only.
    let main: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| scan.owner[i] == Some(0))
        .collect();
    out.extend(sample(SampleKind::Object, &main, &[0]));
    // box: the main object's bounding box grown by U(1, 1.2), well-seen other objects removed.
    let s = u(rng, params.box_scale.0, params.box_scale.1);
    let b = &scene.objects[0].aabb;
    let inside = |p: [f32; 3]| {
        (0..3).all(|a| (p[a] - centre0[a]).abs() <= 0.5 * s * (b.max[a] - b.min[a]) + 1e-6)
    };
    let boxed: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| inside(scan.points[i]))
        .filter(|&i| !matches!(scan.owner[i], Some(k) if k != 0 && visible[k]))
        .collect();
    out.extend(sample(SampleKind::Box, &boxed, &[0]));
    // fragment: a sphere or cylinder around a main-object point holding < overlap of it.
    if !main.is_empty() {
        let seed = scan.points[main[rng.random_range(0..main.len())]];
        let sphere = rng.random_bool(0.5);
        let mut r = u(rng, 0.15, 0.4) * scene.scale;
        for _ in 0..10 {
            let idx: Vec<usize> = all
                .iter()
                .copied()
                .filter(|&i| {
                    let p = scan.points[i];
                    let d2 = (p[0] - seed[0]).powi(2) + (p[1] - seed[1]).powi(2);
                    if sphere {
                        d2 + (p[2] - seed[2]).powi(2) <= r * r
                    } else {
                        d2 <= r * r && (p[2] - seed[2]).abs() <= 1.5 * r
                    }
                })
                .collect();
            let ok = (0..scene.objects.len()).all(|k| overlap_of(k, &idx) < params.visible_overlap);
            if ok {
                out.extend(sample(SampleKind::Fragment, &idx, &[]));
                break;
            }
            r *= 0.8;
        }
    }
    // crop: a box anywhere in the scan that covers < overlap of every object.
    for _ in 0..10 {
        let c = scan.points[rng.random_range(0..scan.points.len())];
        let half: [f32; 3] = std::array::from_fn(|_| u(rng, 0.15, 0.5) * scene.scale);
        let idx: Vec<usize> = all
            .iter()
            .copied()
            .filter(|&i| (0..3).all(|a| (scan.points[i][a] - c[a]).abs() <= half[a]))
            .collect();
        if idx.len() >= params.min_points
            && (0..scene.objects.len()).all(|k| overlap_of(k, &idx) < params.visible_overlap)
        {
            out.extend(sample(SampleKind::Crop, &idx, &[]));
            break;
        }
    }
    // multi: the bounding box of the main object and at least one other well-seen object,
    // grown by U(1, 1.2); every well-seen object in it keeps its own centre.
    let others: Vec<usize> = (1..scene.objects.len()).filter(|&k| visible[k]).collect();
    if !others.is_empty() {
        let mut group = vec![0];
        for &k in &others {
            if group.len() == 1 || rng.random_bool(0.5) {
                group.push(k);
            }
        }
        let mut lo = scene.objects[0].aabb.min;
        let mut hi = scene.objects[0].aabb.max;
        for &k in &group[1..] {
            for a in 0..3 {
                lo[a] = lo[a].min(scene.objects[k].aabb.min[a]);
                hi[a] = hi[a].max(scene.objects[k].aabb.max[a]);
            }
        }
        let s = u(rng, params.box_scale.0, params.box_scale.1);
        let idx: Vec<usize> = all
            .iter()
            .copied()
            .filter(|&i| {
                (0..3).all(|a| {
                    let c = 0.5 * (lo[a] + hi[a]);
                    (scan.points[i][a] - c).abs() <= 0.5 * s * (hi[a] - lo[a]) + 1e-6
                })
            })
            .collect();
        let fg: Vec<usize> = (0..scene.objects.len()).filter(|&k| visible[k]).collect();
        out.extend(sample(SampleKind::Multi, &idx, &fg));
    }
    out
}
