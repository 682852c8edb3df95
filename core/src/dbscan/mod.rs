//! DBSCAN with scikit-learn's semantics exactly (REFERENCE App. A.3), on a uniform grid.
//!
//! # Semantics
//! * The neighbourhood of point `i` is every point `j` (itself and duplicates included) with
//!   `rdist(i, j) ≤ eps²`, where `rdist = dx·dx + dy·dy + dz·dz` is summed in `f64` in that
//!   order. This is the comparison scikit-learn's `KDTree.query_radius` makes in its leaves
//!   (`algorithm="kd_tree"`, the reference fixtures reproduce exactly); it can differ from
//!   `sqrt(rdist) ≤ eps` at exact boundaries.
//! * A point is core iff its neighbourhood has at least `min_samples` points.
//! * Core points within `eps` of each other are in the same cluster; clusters are numbered in
//!   order of their lowest-index core point; a non-core point within `eps` of core points of
//!   several clusters joins the lowest-numbered one; other points are noise (`-1`).
//!
//! # Algorithm
//! Points are bucketed in a grid of cubic cells of side slightly below `eps/√3`, so the points
//! of one cell are mutual neighbours; every candidate neighbour lies in the 5×5×5 block of
//! cells around a point's cell. Per cell the tight bounding box of its points (and of its core
//! points) is kept; box bounds decide whole cells at once — a box entirely within `eps` of a
//! point adds its count without distance tests, one entirely beyond `eps` is skipped — and
//! only the remaining cells are scanned point by point. The bounds are computed from actual
//! coordinates with a relative safety margin of 1e-9, far above the rounding error, so every
//! shortcut gives the same answer as the pairwise test. Neighbour counting stops as soon as
//! the count reaches `min_samples` or can no longer reach it; a cell whose whole 5×5×5
//! block holds fewer than `min_samples` points has no core point. Core points of neighbouring
//! cells are joined in a union-find, a cell pair being settled by its first core pair within
//! `eps`. For huge extents relative to `eps` the cells are enlarged (at most 2²⁰ per axis);
//! the results stay exact, only the shortcuts fire less often.

// Axis and cell loops index several parallel arrays at once.
#![allow(clippy::needless_range_loop)]

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use crate::{Error, Result};

mod cluster;
mod grid;

use grid::Grid;

/// Labels and core flags of one DBSCAN run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DbscanResult {
    /// Cluster of every point, `0..num_clusters`, or `-1` for noise.
    pub labels: Vec<i32>,
    /// Whether every point is a core point.
    pub core: Vec<bool>,
    /// Number of clusters.
    pub num_clusters: usize,
}

impl DbscanResult {
    /// Number of noise points (label `-1`).
    pub fn num_noise(&self) -> usize {
        self.labels.iter().filter(|&&l| l < 0).count()
    }

    /// Number of points in every cluster, indexed by label.
    pub fn cluster_sizes(&self) -> Vec<usize> {
        let mut sizes = vec![0; self.num_clusters];
        for &l in &self.labels {
            if l >= 0 {
                sizes[l as usize] += 1;
            }
        }
        sizes
    }
}

/// Cell side as a fraction of `eps/√3`: cells stay strictly within `eps` across their diagonal.
const CELL_SHRINK: f64 = 1.0 - 1e-6;
/// A box bound within `eps² · INSIDE` means every point in it is within `eps`.
const INSIDE: f64 = 1.0 - 1e-9;
/// A box bound beyond `eps² · OUTSIDE` means no point in it is within `eps`.
const OUTSIDE: f64 = 1.0 + 1e-9;
/// At most this many cells per axis (keeps the linear cell key within `u64`).
const MAX_CELLS_PER_AXIS: f64 = (1u64 << 20) as f64;

/// `dx·dx + dy·dy + dz·dz`, summed in that order (scikit-learn's `rdist`).
#[inline]
fn rdist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

/// An axis-aligned box over actual point coordinates.
#[derive(Debug, Clone, Copy)]
struct Aabb {
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Aabb {
    const EMPTY: Aabb = Aabb {
        lo: [f64::INFINITY; 3],
        hi: [f64::NEG_INFINITY; 3],
    };

    fn add(&mut self, p: &[f64; 3]) {
        for a in 0..3 {
            self.lo[a] = self.lo[a].min(p[a]);
            self.hi[a] = self.hi[a].max(p[a]);
        }
    }

    /// Squared distance from `p` to the nearest point of the box.
    #[inline]
    fn min_d2(&self, p: &[f64; 3]) -> f64 {
        let mut d = 0.0;
        for a in 0..3 {
            let g = (self.lo[a] - p[a]).max(p[a] - self.hi[a]).max(0.0);
            d += g * g;
        }
        d
    }

    /// Squared distance from `p` to the farthest corner of the box.
    #[inline]
    fn max_d2(&self, p: &[f64; 3]) -> f64 {
        let mut d = 0.0;
        for a in 0..3 {
            let g = (p[a] - self.lo[a]).abs().max((self.hi[a] - p[a]).abs());
            d += g * g;
        }
        d
    }

    /// Squared distance between the nearest points of two boxes.
    fn min_d2_box(&self, o: &Aabb) -> f64 {
        let mut d = 0.0;
        for a in 0..3 {
            let g = (o.lo[a] - self.hi[a]).max(self.lo[a] - o.hi[a]).max(0.0);
            d += g * g;
        }
        d
    }

    /// Squared distance between the farthest points of two boxes.
    fn max_d2_box(&self, o: &Aabb) -> f64 {
        let mut d = 0.0;
        for a in 0..3 {
            let g = (o.hi[a] - self.lo[a])
                .abs()
                .max((self.hi[a] - o.lo[a]).abs());
            d += g * g;
        }
        d
    }
}

/// SplitMix64 finaliser as a hasher for cell keys (the sparse-grid fallback).
#[derive(Default)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        let mut z = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = self.0.rotate_left(8) ^ u64::from(b);
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = v;
    }
}

/// Cell key → cell id.
enum CellIndex {
    Dense(Vec<u32>),
    Sparse(HashMap<u64, u32, BuildHasherDefault<KeyHasher>>),
}

impl CellIndex {
    #[inline]
    fn get(&self, key: u64) -> Option<u32> {
        match self {
            CellIndex::Dense(v) => match v[key as usize] {
                u32::MAX => None,
                c => Some(c),
            },
            CellIndex::Sparse(m) => m.get(&key).copied(),
        }
    }
}

fn check_arguments(eps: f64, min_samples: usize) -> Result<()> {
    if !eps.is_finite() || eps <= 0.0 {
        return Err(Error::invalid(format!(
            "dbscan: eps must be finite and > 0, got {eps}"
        )));
    }
    if min_samples == 0 {
        return Err(Error::invalid("dbscan: min_samples must be ≥ 1"));
    }
    Ok(())
}

/// DBSCAN of `points` with scikit-learn's semantics (see the module documentation).
///
/// Errors: `eps` not finite or `≤ 0`, `min_samples` 0, a non-finite coordinate (the error
/// names the point), more than `u32::MAX` points. No points give an empty result.
pub fn dbscan(points: &[[f64; 3]], eps: f64, min_samples: usize) -> Result<DbscanResult> {
    check_arguments(eps, min_samples)?;
    if let Some(i) = points.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(Error::invalid(format!(
            "dbscan: point {i} has a non-finite coordinate {:?}",
            points[i]
        )));
    }
    if u32::try_from(points.len()).is_err() || points.len() == u32::MAX as usize {
        return Err(Error::invalid(format!(
            "dbscan: {} points exceed the u32 index range",
            points.len()
        )));
    }
    if points.is_empty() {
        return Ok(DbscanResult {
            labels: Vec::new(),
            core: Vec::new(),
            num_clusters: 0,
        });
    }
    Ok(Grid::new(points, eps, min_samples).run())
}

/// [`dbscan`] of `f32` points, widened to `f64` first (as NumPy does for scikit-learn).
pub fn dbscan_f32(points: &[[f32; 3]], eps: f64, min_samples: usize) -> Result<DbscanResult> {
    let wide: Vec<[f64; 3]> = points
        .iter()
        .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
        .collect();
    dbscan(&wide, eps, min_samples)
}
