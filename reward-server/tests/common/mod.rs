//! A small hand-built scene shared by the reward-server tests: a row of touching flat objects
//! of four superpoints each (2 cm point spacing, 0.3–0.8 m high) standing on a coarse floor.
#![allow(dead_code)]

pub mod server;

use std::path::Path;

use foundobj_core::dataset::{Dataset, DatasetManifest};
use foundobj_core::{Csr, Features, Scene};

/// Objects in the row.
pub const OBJECTS: usize = 10;
/// Superpoints per object.
pub const PER_OBJECT: usize = 4;
/// Superpoint id of the floor (impossible: large and below the height band).
pub const FLOOR: u32 = (OBJECTS * PER_OBJECT) as u32;
/// Feature dimension.
pub const DIM: usize = 16;

/// Deterministic pseudo-random numbers in [-1, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// The scene: superpoint `4·o + j` is a 0.2 m × 0.5 m vertical strip of object `o`; strips
/// touch their neighbours in the row (adjacency), features are an object prototype plus noise
/// (`with_features = false` leaves them out).
pub fn scene(name: &str, with_features: bool) -> Scene {
    let k = OBJECTS * PER_OBJECT + 1;
    let mut xyz = Vec::new();
    let mut superpoint = Vec::new();
    for s in 0..OBJECTS * PER_OBJECT {
        for ix in 0..10 {
            for iz in 0..25 {
                xyz.push([
                    s as f32 * 0.2 + ix as f32 * 0.02 + 0.01,
                    0.0,
                    0.3 + iz as f32 * 0.02,
                ]);
                superpoint.push(s as u32);
            }
        }
    }
    for ix in 0..200 {
        for iy in 0..25 {
            xyz.push([ix as f32 * 0.04, -0.5 + iy as f32 * 0.04, 0.0]);
            superpoint.push(FLOOR);
        }
    }
    let n = xyz.len();
    let rows: Vec<Vec<u32>> = (0..k as u32)
        .map(|s| {
            if s == FLOOR {
                return Vec::new();
            }
            let mut r = Vec::new();
            if s > 0 {
                r.push(s - 1);
            }
            if s + 1 < FLOOR {
                r.push(s + 1);
            }
            r
        })
        .collect();
    let adjacency = Csr::from_rows(&rows);
    let sp_feature = with_features.then(|| {
        let mut rng = Lcg(7);
        let prototypes: Vec<Vec<f32>> = (0..OBJECTS)
            .map(|_| (0..DIM).map(|_| rng.next()).collect())
            .collect();
        let mut data = Vec::with_capacity(k * DIM);
        let floor = vec![0.5; DIM];
        for s in 0..k {
            let base = prototypes.get(s / PER_OBJECT).unwrap_or(&floor);
            for &b in base {
                data.push(b + 0.35 * rng.next());
            }
        }
        Features::new(k, DIM, data).unwrap()
    });
    Scene {
        name: name.to_string(),
        xyz,
        rgb: vec![[128, 128, 128]; n],
        normal: vec![[0.0, 1.0, 0.0]; n],
        superpoint,
        sp_feature,
        neighbours: adjacency.clone(),
        adjacency,
        faces: None,
    }
}

/// Superpoints of object `o`.
pub fn object(o: usize) -> Vec<u32> {
    (o * PER_OBJECT..(o + 1) * PER_OBJECT)
        .map(|s| s as u32)
        .collect()
}

/// Every run of 3 and of 4 consecutive strips (75 distinct, all eligible).
pub fn windows() -> Vec<Vec<u32>> {
    let mut out = Vec::new();
    for len in [3u32, 4] {
        for start in 0..=(FLOOR - len) {
            out.push((start..start + len).collect());
        }
    }
    out
}

/// Writes a dataset with scenes `a` (features) and `plain` (no features) under `root`.
pub fn dataset(root: &Path) -> Dataset {
    let mut ds = Dataset::create(
        root,
        DatasetManifest {
            name: "reward-test".into(),
            feature_dim: DIM,
            provenance: "reward-server tests".into(),
            splits: Default::default(),
            without_features: Vec::new(),
            synth_generator: None,
        },
    )
    .unwrap();
    ds.write_scene(&scene("a", true)).unwrap();
    ds.add_to_split("train", "a");
    ds.mark_without_features("plain");
    ds.write_scene(&scene("plain", false)).unwrap();
    ds.add_to_split("train", "plain");
    ds.save_manifest().unwrap();
    ds
}
