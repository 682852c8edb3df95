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

/// Neighbour-cell lists ([`Grid::neighbour_cells`], largest cell first), computed on first use.
struct NbCache {
    /// `(start, len)` in `store`; `len == u32::MAX` while not computed.
    range: Vec<(u32, u32)>,
    store: Vec<u32>,
}

impl NbCache {
    fn new(num_cells: usize) -> Self {
        NbCache {
            range: vec![(0, u32::MAX); num_cells],
            store: Vec::new(),
        }
    }

    fn get(&mut self, grid: &Grid, c: usize) -> &[u32] {
        let (at, len) = self.range[c];
        if len != u32::MAX {
            return &self.store[at as usize..(at + len) as usize];
        }
        let at = self.store.len();
        grid.neighbour_cells(c, &mut self.store);
        self.store[at..].sort_unstable_by_key(|&d| std::cmp::Reverse(grid.cell_len(d as usize)));
        self.range[c] = (at as u32, (self.store.len() - at) as u32);
        &self.store[at..]
    }
}

/// Cell-count sums over blocks of cells in `O(1)` (a 3-D summed-area table), dense grids only.
struct BlockSums {
    dims: [usize; 3],
    /// `(dims[0] + 1)·(dims[1] + 1)·(dims[2] + 1)` prefix sums.
    sums: Vec<u32>,
}

impl BlockSums {
    /// `count` is indexed by linear cell key.
    fn new(dims: [usize; 3], count: impl Fn(usize) -> u32) -> Self {
        let [nx, ny, nz] = dims;
        let (sx, sy) = (nx + 1, (nx + 1) * (ny + 1));
        let mut sums = vec![0u32; sy * (nz + 1)];
        for z in 0..nz {
            for y in 0..ny {
                let mut row = 0u32;
                for x in 0..nx {
                    row += count(x + nx * (y + ny * z));
                    let at = (x + 1) + sx * (y + 1) + sy * (z + 1);
                    // Row sum + the plane below (y) + the slab below (z) − their overlap.
                    sums[at] = row + sums[at - sx] + sums[at - sy] - sums[at - sx - sy];
                }
            }
        }
        BlockSums { dims, sums }
    }

    /// Sum over cells `c ± r` (clamped to the grid).
    fn around(&self, c: [usize; 3], r: usize) -> usize {
        let lo: [usize; 3] = std::array::from_fn(|a| c[a].saturating_sub(r));
        let hi: [usize; 3] = std::array::from_fn(|a| (c[a] + r + 1).min(self.dims[a]));
        let (sx, sy) = (self.dims[0] + 1, (self.dims[0] + 1) * (self.dims[1] + 1));
        let at = |x: usize, y: usize, z: usize| i64::from(self.sums[x + sx * y + sy * z]);
        let total = at(hi[0], hi[1], hi[2])
            - at(lo[0], hi[1], hi[2])
            - at(hi[0], lo[1], hi[2])
            - at(hi[0], hi[1], lo[2])
            + at(lo[0], lo[1], hi[2])
            + at(lo[0], hi[1], lo[2])
            + at(hi[0], lo[1], lo[2])
            - at(lo[0], lo[1], lo[2]);
        total as usize
    }
}

/// The grid and all per-run state, in cell-sorted point order ("positions").
struct Grid {
    eps2: f64,
    min_samples: usize,
    /// Coordinates by position, one array per axis.
    xs: Vec<f64>,
    ys: Vec<f64>,
    zs: Vec<f64>,
    /// Original index by position.
    orig: Vec<u32>,
    /// Positions of cell `c`: `start[c]..start[c + 1]`.
    start: Vec<u32>,
    /// Grid coordinates of every cell.
    coord: Vec<[u32; 3]>,
    /// Tight box of every cell's points.
    bbox: Vec<Aabb>,
    dims: [u64; 3],
    index: CellIndex,
    /// Point counts over 5×5×5 blocks (dense grids).
    block: Option<BlockSums>,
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
        let key_of = |c: [u64; 3]| c[0] + dims[0] * (c[1] + dims[1] * c[2]);

        let point_keys: Vec<u64> = points
            .iter()
            .map(|p| {
                let c: [u64; 3] = std::array::from_fn(|a| {
                    (((p[a] - bounds.lo[a]) * inv).floor() as u64).min(dims[a] - 1)
                });
                key_of(c)
            })
            .collect();

        // Points in cell order (by key, then by index): a counting sort over a dense cell
        // table when the grid is small enough, else a comparison sort and a hash index.
        let total_cells = dims[0].saturating_mul(dims[1]).saturating_mul(dims[2]);
        let dense = total_cells <= (32 * n as u64).max(1 << 18);
        let mut keys: Vec<u64> = Vec::new();
        let mut start: Vec<u32> = Vec::new();
        let mut order = vec![0u32; n];
        let index = if dense {
            let mut table = vec![0u32; total_cells as usize];
            for &k in &point_keys {
                table[k as usize] += 1;
            }
            let mut at = 0u32;
            for (k, slot) in table.iter_mut().enumerate() {
                if *slot == 0 {
                    *slot = u32::MAX;
                } else {
                    keys.push(k as u64);
                    start.push(at);
                    at += *slot;
                    *slot = (keys.len() - 1) as u32;
                }
            }
            start.push(at);
            let mut fill = start.clone();
            for (i, &k) in point_keys.iter().enumerate() {
                let c = table[k as usize] as usize;
                order[fill[c] as usize] = i as u32;
                fill[c] += 1;
            }
            CellIndex::Dense(table)
        } else {
            let mut keyed: Vec<(u64, u32)> = point_keys
                .iter()
                .enumerate()
                .map(|(i, &k)| (k, i as u32))
                .collect();
            keyed.sort_unstable();
            for (pos, &(k, i)) in keyed.iter().enumerate() {
                if keys.last() != Some(&k) {
                    keys.push(k);
                    start.push(pos as u32);
                }
                order[pos] = i;
            }
            start.push(n as u32);
            CellIndex::Sparse(
                keys.iter()
                    .enumerate()
                    .map(|(c, &k)| (k, c as u32))
                    .collect(),
            )
        };

        let (mut xs, mut ys, mut zs) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        let mut bbox = vec![Aabb::EMPTY; keys.len()];
        for c in 0..keys.len() {
            for &i in &order[start[c] as usize..start[c + 1] as usize] {
                let p = points[i as usize];
                bbox[c].add(&p);
                xs.push(p[0]);
                ys.push(p[1]);
                zs.push(p[2]);
            }
        }
        let coord: Vec<[u32; 3]> = keys
            .iter()
            .map(|&k| {
                [
                    (k % dims[0]) as u32,
                    ((k / dims[0]) % dims[1]) as u32,
                    (k / (dims[0] * dims[1])) as u32,
                ]
            })
            .collect();
        let block =
            match &index {
                CellIndex::Dense(table) => Some(BlockSums::new(dims.map(|v| v as usize), |k| {
                    match table[k] {
                        u32::MAX => 0,
                        c => start[c as usize + 1] - start[c as usize],
                    }
                })),
                CellIndex::Sparse(_) => None,
            };
        let orig = order;
        Grid {
            eps2: eps * eps,
            min_samples,
            xs,
            ys,
            zs,
            orig,
            start,
            coord,
            bbox,
            dims,
            index,
            block,
        }
    }

    fn num_cells(&self) -> usize {
        self.bbox.len()
    }

    fn cell_len(&self, c: usize) -> usize {
        (self.start[c + 1] - self.start[c]) as usize
    }

    fn cell_range(&self, c: usize) -> std::ops::Range<usize> {
        self.start[c] as usize..self.start[c + 1] as usize
    }

    fn point(&self, pos: usize) -> [f64; 3] {
        [self.xs[pos], self.ys[pos], self.zs[pos]]
    }

    /// Appends the non-empty cells in the 5×5×5 block around `c` (itself included) whose box
    /// comes within `eps` of `c`'s box to `out`.
    fn neighbour_cells(&self, c: usize, out: &mut Vec<u32>) {
        let [cx, cy, cz] = self.coord[c].map(i64::from);
        let own = &self.bbox[c];
        let limit = self.eps2 * OUTSIDE;
        let dims = self.dims.map(|d| d as i64);
        for z in (cz - 2).max(0)..=(cz + 2).min(dims[2] - 1) {
            for y in (cy - 2).max(0)..=(cy + 2).min(dims[1] - 1) {
                let row = (dims[0] * (y + dims[1] * z)) as u64;
                for x in (cx - 2).max(0)..=(cx + 2).min(dims[0] - 1) {
                    if let Some(d) = self.index.get(row + x as u64)
                        && own.min_d2_box(&self.bbox[d as usize]) <= limit
                    {
                        out.push(d);
                    }
                }
            }
        }
    }

    /// Number of positions in `range` within `eps` of `p` (a branch-free loop).
    #[inline]
    fn count_within(&self, p: &[f64; 3], range: std::ops::Range<usize>) -> usize {
        let eps2 = self.eps2;
        let (xs, ys, zs) = (
            &self.xs[range.clone()],
            &self.ys[range.clone()],
            &self.zs[range],
        );
        xs.iter()
            .zip(ys)
            .zip(zs)
            .map(|((x, y), z)| {
                let dx = p[0] - x;
                let dy = p[1] - y;
                let dz = p[2] - z;
                usize::from(dx * dx + dy * dy + dz * dz <= eps2)
            })
            .sum()
    }

    /// Core flags by position.
    fn core_flags(&self, cache: &mut NbCache) -> Vec<bool> {
        let mut core = vec![false; self.xs.len()];
        let mut partial = Vec::with_capacity(125);
        for c in 0..self.num_cells() {
            if let Some(block) = &self.block {
                let cc = self.coord[c].map(|v| v as usize);
                if block.around(cc, 2) < self.min_samples {
                    continue;
                }
            }
            let nb = cache.get(self, c);
            let upper: usize = nb.iter().map(|&d| self.cell_len(d as usize)).sum();
            if upper < self.min_samples {
                continue;
            }
            let own = self.bbox[c];
            let range = self.cell_range(c);
            if own.max_d2_box(&own) <= self.eps2 * INSIDE && range.len() >= self.min_samples {
                core[range].fill(true);
                continue;
            }
            for pos in range {
                core[pos] = self.is_core(pos, nb, upper, &mut partial);
            }
        }
        core
    }

    /// Whether the point at `pos` has `min_samples` neighbours among the cells `nb` (largest
    /// first, `upper` points in all): whole cells by their boxes first, then the undecided
    /// cells point by point.
    fn is_core(&self, pos: usize, nb: &[u32], upper: usize, partial: &mut Vec<u32>) -> bool {
        let p = self.point(pos);
        let (mut count, mut open, mut rest) = (0usize, 0usize, upper);
        partial.clear();
        for &d in nb {
            let len = self.cell_len(d as usize);
            rest -= len;
            let b = &self.bbox[d as usize];
            if b.max_d2(&p) <= self.eps2 * INSIDE {
                count += len;
                if count >= self.min_samples {
                    return true;
                }
            } else if b.min_d2(&p) <= self.eps2 * OUTSIDE {
                open += len;
                partial.push(d);
            } else if count + open + rest < self.min_samples {
                return false;
            }
        }
        if count + open < self.min_samples {
            return false;
        }
        const CHUNK: usize = 64;
        for &d in partial.iter() {
            let range = self.cell_range(d as usize);
            let mut at = range.start;
            while at < range.end {
                let end = (at + CHUNK).min(range.end);
                count += self.count_within(&p, at..end);
                open -= end - at;
                if count >= self.min_samples {
                    return true;
                }
                if count + open < self.min_samples {
                    return false;
                }
                at = end;
            }
        }
        count >= self.min_samples
    }

    fn run(self) -> DbscanResult {
        let n = self.xs.len();
        let num_cells = self.num_cells();
        let mut cache = NbCache::new(num_cells);
        let core = self.core_flags(&mut cache);
        if !core.iter().any(|&k| k) {
            return DbscanResult {
                labels: vec![-1; n],
                core: vec![false; n],
                num_clusters: 0,
            };
        }
        let eps2 = self.eps2;
        let pt = |pos: u32| self.point(pos as usize);

        // Core positions per cell (CSR) and their boxes.
        let mut core_off = Vec::with_capacity(num_cells + 1);
        let mut core_pos: Vec<u32> = Vec::new();
        let mut core_box = vec![Aabb::EMPTY; num_cells];
        core_off.push(0u32);
        for c in 0..num_cells {
            for pos in self.cell_range(c) {
                if core[pos] {
                    core_pos.push(pos as u32);
                    core_box[c].add(&self.point(pos));
                }
            }
            core_off.push(core_pos.len() as u32);
        }
        let cores_of = |c: usize| core_off[c] as usize..core_off[c + 1] as usize;
        let core_block = self.block.as_ref().map(|b| {
            let (d, index) = (b.dims, &self.index);
            BlockSums::new(d, |k| match index {
                CellIndex::Dense(v) if v[k] != u32::MAX => {
                    let c = v[k] as usize;
                    core_off[c + 1] - core_off[c]
                }
                _ => 0,
            })
        });
        let has_core_near = |c: usize| {
            core_block
                .as_ref()
                .is_none_or(|b| b.around(self.coord[c].map(|v| v as usize), 2) > 0)
        };

        // Union-find: within cells, then across neighbouring cells.
        let mut forest = Forest((0..n as u32).collect());
        let mut single = vec![true; num_cells];
        for c in 0..num_cells {
            let cs = &core_pos[cores_of(c)];
            if cs.len() < 2 {
                continue;
            }
            if core_box[c].max_d2_box(&core_box[c]) <= eps2 * INSIDE {
                for &q in &cs[1..] {
                    forest.union(cs[0], q);
                }
            } else {
                for (i, &a) in cs.iter().enumerate() {
                    for &b in &cs[i + 1..] {
                        if rdist(&pt(a), &pt(b)) <= eps2 {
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
            for &d in cache.get(&self, c) {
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
                if bc.min_d2_box(bd) > eps2 * OUTSIDE {
                    continue;
                }
                if bc.max_d2_box(bd) <= eps2 * INSIDE {
                    for &q in cs.iter().chain(ds) {
                        forest.union(cs[0], q);
                    }
                    continue;
                }
                'pairs: for &a in cs {
                    let pa = pt(a);
                    if bd.min_d2(&pa) > eps2 * OUTSIDE {
                        continue;
                    }
                    for &b in ds {
                        if rdist(&pa, &pt(b)) <= eps2 {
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
        let mut nb: Vec<u32> = Vec::with_capacity(125);
        for c in 0..num_cells {
            let range = self.cell_range(c);
            if core[range.clone()].iter().all(|&k| k) || !has_core_near(c) {
                continue;
            }
            nb.clear();
            nb.extend(
                cache
                    .get(&self, c)
                    .iter()
                    .filter(|&&d| min_cluster[d as usize] != i32::MAX),
            );
            if nb.is_empty() {
                continue;
            }
            for pos in range {
                if core[pos] {
                    continue;
                }
                let p = self.point(pos);
                let mut best = i32::MAX;
                for &d in &nb {
                    let d = d as usize;
                    if min_cluster[d] >= best {
                        continue;
                    }
                    let b = &core_box[d];
                    if b.min_d2(&p) > eps2 * OUTSIDE {
                        continue;
                    }
                    if b.max_d2(&p) <= eps2 * INSIDE {
                        best = min_cluster[d];
                    } else {
                        for &q in &core_pos[cores_of(d)] {
                            let l = label_pos[q as usize];
                            if l >= best {
                                break;
                            }
                            if rdist(&p, &pt(q)) <= eps2 {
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
