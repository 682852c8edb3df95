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

/// Union-find over sorted positions.
struct Forest(Vec<u32>);

impl Forest {
    #[inline]
    fn find(&mut self, mut x: u32) -> u32 {
        while self.0[x as usize] != x {
            let parent = self.0[x as usize];
            self.0[x as usize] = self.0[parent as usize];
            x = parent;
        }
        x
    }

    #[inline]
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.0[hi as usize] = lo;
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

/// The grid and all per-run state, in cell-sorted point order ("positions").
struct Grid {
    eps2: f64,
    min_samples: usize,
    /// Coordinates by position.
    pts: Vec<[f64; 3]>,
    /// Original index by position.
    orig: Vec<u32>,
    /// Cell of every position.
    cell_of: Vec<u32>,
    /// Positions of cell `c`: `start[c]..start[c + 1]`.
    start: Vec<u32>,
    /// Tight box of every cell's points.
    bbox: Vec<Aabb>,
    /// Neighbour cells of every cell (itself included), CSR.
    nb_off: Vec<u32>,
    nb: Vec<u32>,
}

impl Grid {
    fn new(points: &[[f64; 3]], eps: f64, min_samples: usize) -> Self {
        let n = points.len();
        let mut bounds = Aabb::EMPTY;
        for p in points {
            bounds.add(p);
        }
        let extent = (0..3)
            .map(|a| bounds.hi[a] - bounds.lo[a])
            .fold(0.0f64, f64::max);
        let side = (eps / 3f64.sqrt() * CELL_SHRINK)
            .max(extent / MAX_CELLS_PER_AXIS)
            .max(f64::MIN_POSITIVE);
        let inv = 1.0 / side;
        let dims: [u64; 3] = std::array::from_fn(|a| {
            (((bounds.hi[a] - bounds.lo[a]) * inv).floor() as u64 + 1).min(1 << 21)
        });
        let cell3 = |p: &[f64; 3]| -> [u64; 3] {
            std::array::from_fn(|a| (((p[a] - bounds.lo[a]) * inv).floor() as u64).min(dims[a] - 1))
        };
        let key_of = |c: [u64; 3]| c[0] + dims[0] * (c[1] + dims[1] * c[2]);

        let mut keyed: Vec<(u64, u32)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (key_of(cell3(p)), i as u32))
            .collect();
        keyed.sort_unstable();

        let mut pts = Vec::with_capacity(n);
        let mut orig = Vec::with_capacity(n);
        let mut cell_of = Vec::with_capacity(n);
        let mut start = Vec::new();
        let mut keys = Vec::new();
        let mut bbox: Vec<Aabb> = Vec::new();
        for (pos, &(key, i)) in keyed.iter().enumerate() {
            if keys.last() != Some(&key) {
                keys.push(key);
                start.push(pos as u32);
                bbox.push(Aabb::EMPTY);
            }
            let p = points[i as usize];
            bbox.last_mut().expect("a cell was pushed").add(&p);
            pts.push(p);
            orig.push(i);
            cell_of.push((keys.len() - 1) as u32);
        }
        start.push(n as u32);
        let num_cells = keys.len();

        let total_cells = dims[0].saturating_mul(dims[1]).saturating_mul(dims[2]);
        let index = if total_cells <= (8 * n as u64).max(1 << 16) {
            let mut dense = vec![u32::MAX; total_cells as usize];
            for (c, &k) in keys.iter().enumerate() {
                dense[k as usize] = c as u32;
            }
            CellIndex::Dense(dense)
        } else {
            CellIndex::Sparse(
                keys.iter()
                    .enumerate()
                    .map(|(c, &k)| (k, c as u32))
                    .collect(),
            )
        };

        let eps2 = eps * eps;
        let mut nb_off = Vec::with_capacity(num_cells + 1);
        let mut nb = Vec::new();
        nb_off.push(0u32);
        for c in 0..num_cells {
            let k = keys[c];
            let cc = [
                k % dims[0],
                (k / dims[0]) % dims[1],
                k / (dims[0] * dims[1]),
            ];
            let first = nb.len();
            for dz in -2i64..=2 {
                let z = cc[2] as i64 + dz;
                if z < 0 || z >= dims[2] as i64 {
                    continue;
                }
                for dy in -2i64..=2 {
                    let y = cc[1] as i64 + dy;
                    if y < 0 || y >= dims[1] as i64 {
                        continue;
                    }
                    for dx in -2i64..=2 {
                        let x = cc[0] as i64 + dx;
                        if x < 0 || x >= dims[0] as i64 {
                            continue;
                        }
                        let Some(d) = index.get(key_of([x as u64, y as u64, z as u64])) else {
                            continue;
                        };
                        if bbox[c].min_d2_box(&bbox[d as usize]) <= eps2 * OUTSIDE {
                            nb.push(d);
                        }
                    }
                }
            }
            // Largest cells first: neighbour counting reaches min_samples sooner.
            nb[first..].sort_unstable_by_key(|&d| {
                std::cmp::Reverse(start[d as usize + 1] - start[d as usize])
            });
            nb_off.push(nb.len() as u32);
        }
        Grid {
            eps2,
            min_samples,
            pts,
            orig,
            cell_of,
            start,
            bbox,
            nb_off,
            nb,
        }
    }

    fn cell_len(&self, c: usize) -> usize {
        (self.start[c + 1] - self.start[c]) as usize
    }

    fn neighbours(&self, c: usize) -> &[u32] {
        &self.nb[self.nb_off[c] as usize..self.nb_off[c + 1] as usize]
    }

    /// Core flags by position.
    fn core_flags(&self) -> Vec<bool> {
        let n = self.pts.len();
        let num_cells = self.bbox.len();
        let mut core = vec![false; n];
        for c in 0..num_cells {
            let upper: usize = self
                .neighbours(c)
                .iter()
                .map(|&d| self.cell_len(d as usize))
                .sum();
            if upper < self.min_samples {
                continue;
            }
            let own = self.bbox[c];
            let compact = own.max_d2_box(&own) <= self.eps2 * INSIDE;
            let range = self.start[c] as usize..self.start[c + 1] as usize;
            if compact && range.len() >= self.min_samples {
                core[range].fill(true);
                continue;
            }
            for pos in range {
                core[pos] = self.is_core(pos, c, upper);
            }
        }
        core
    }

    fn is_core(&self, pos: usize, c: usize, upper: usize) -> bool {
        let p = &self.pts[pos];
        let mut count = 0usize;
        let mut remaining = upper;
        for &d in self.neighbours(c) {
            let d = d as usize;
            let len = self.cell_len(d);
            let b = &self.bbox[d];
            if b.max_d2(p) <= self.eps2 * INSIDE {
                count += len;
            } else if b.min_d2(p) <= self.eps2 * OUTSIDE {
                let cell = &self.pts[self.start[d] as usize..self.start[d + 1] as usize];
                for (seen, q) in cell.iter().enumerate() {
                    if rdist(p, q) <= self.eps2 {
                        count += 1;
                        if count >= self.min_samples {
                            return true;
                        }
                    } else if count + remaining - seen - 1 < self.min_samples {
                        return false;
                    }
                }
            }
            remaining -= len;
            if count >= self.min_samples {
                return true;
            }
            if count + remaining < self.min_samples {
                return false;
            }
        }
        count >= self.min_samples
    }

    fn run(self) -> DbscanResult {
        let n = self.pts.len();
        let num_cells = self.bbox.len();
        let core = self.core_flags();

        // Core positions per cell (CSR) and their boxes.
        let mut core_off = Vec::with_capacity(num_cells + 1);
        let mut core_pos: Vec<u32> = Vec::new();
        let mut core_box = vec![Aabb::EMPTY; num_cells];
        core_off.push(0u32);
        for c in 0..num_cells {
            for pos in self.start[c]..self.start[c + 1] {
                if core[pos as usize] {
                    core_pos.push(pos);
                    core_box[c].add(&self.pts[pos as usize]);
                }
            }
            core_off.push(core_pos.len() as u32);
        }
        let cores_of = |c: usize| core_off[c] as usize..core_off[c + 1] as usize;

        // Union-find: within cells, then across neighbouring cells.
        let mut forest = Forest((0..n as u32).collect());
        let mut single = vec![true; num_cells];
        for c in 0..num_cells {
            let cs = &core_pos[cores_of(c)];
            if cs.len() < 2 {
                continue;
            }
            if core_box[c].max_d2_box(&core_box[c]) <= self.eps2 * INSIDE {
                for &q in &cs[1..] {
                    forest.union(cs[0], q);
                }
            } else {
                for (i, &a) in cs.iter().enumerate() {
                    for &b in &cs[i + 1..] {
                        if rdist(&self.pts[a as usize], &self.pts[b as usize]) <= self.eps2 {
                            forest.union(a, b);
                        }
                    }
                }
                let r = forest.find(cs[0]);
                single[c] = cs.iter().all(|&q| forest.find(q) == r);
            }
        }
        for c in 0..num_cells {
            let cs = &core_pos[cores_of(c)];
            if cs.is_empty() {
                continue;
            }
            for &d in self.neighbours(c) {
                let d = d as usize;
                let ds = &core_pos[cores_of(d)];
                if d <= c || ds.is_empty() {
                    continue;
                }
                let both_single = single[c] && single[d];
                if both_single && forest.find(cs[0]) == forest.find(ds[0]) {
                    continue;
                }
                let (bc, bd) = (&core_box[c], &core_box[d]);
                if bc.min_d2_box(bd) > self.eps2 * OUTSIDE {
                    continue;
                }
                if bc.max_d2_box(bd) <= self.eps2 * INSIDE {
                    for &q in cs.iter().chain(ds) {
                        forest.union(cs[0], q);
                    }
                    continue;
                }
                'pairs: for &a in cs {
                    let pa = &self.pts[a as usize];
                    if bd.min_d2(pa) > self.eps2 * OUTSIDE {
                        continue;
                    }
                    for &b in ds {
                        if rdist(pa, &self.pts[b as usize]) <= self.eps2 {
                            forest.union(a, b);
                            if both_single {
                                break 'pairs;
                            }
                        }
                    }
                }
            }
        }

        // Clusters numbered by their lowest original core index.
        let mut pos_of = vec![0u32; n];
        for (pos, &i) in self.orig.iter().enumerate() {
            pos_of[i as usize] = pos as u32;
        }
        let mut cluster_of_root = vec![-1i32; n];
        let mut label_pos = vec![-1i32; n];
        let mut num_clusters = 0usize;
        for &pos in &pos_of {
            if !core[pos as usize] {
                continue;
            }
            let r = forest.find(pos) as usize;
            if cluster_of_root[r] < 0 {
                cluster_of_root[r] = num_clusters as i32;
                num_clusters += 1;
            }
            label_pos[pos as usize] = cluster_of_root[r];
        }

        // Core positions of every cell sorted by cluster, and each cell's lowest cluster.
        let mut min_cluster = vec![i32::MAX; num_cells];
        for c in 0..num_cells {
            let range = cores_of(c);
            core_pos[range.clone()].sort_unstable_by_key(|&q| (label_pos[q as usize], q));
            if let Some(&q) = core_pos[range].first() {
                min_cluster[c] = label_pos[q as usize];
            }
        }

        // Border points: the lowest cluster among core neighbours.
        for pos in 0..n {
            if core[pos] {
                continue;
            }
            let p = &self.pts[pos];
            let mut best = i32::MAX;
            for &d in self.neighbours(self.cell_of[pos] as usize) {
                let d = d as usize;
                if min_cluster[d] >= best {
                    continue;
                }
                let b = &core_box[d];
                if b.min_d2(p) > self.eps2 * OUTSIDE {
                    continue;
                }
                if b.max_d2(p) <= self.eps2 * INSIDE {
                    best = min_cluster[d];
                } else {
                    for &q in &core_pos[cores_of(d)] {
                        let l = label_pos[q as usize];
                        if l >= best {
                            break;
                        }
                        if rdist(p, &self.pts[q as usize]) <= self.eps2 {
                            best = l;
                            break;
                        }
                    }
                }
                if best == 0 {
                    break;
                }
            }
            if best != i32::MAX {
                label_pos[pos] = best;
            }
        }

        let mut labels = vec![-1i32; n];
        let mut core_out = vec![false; n];
        for (pos, &i) in self.orig.iter().enumerate() {
            labels[i as usize] = label_pos[pos];
            core_out[i as usize] = core[pos];
        }
        DbscanResult {
            labels,
            core: core_out,
            num_clusters,
        }
    }
}
