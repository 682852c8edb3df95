//! The grid of cells: points in cell order, cell boxes and indexes, neighbour counts and
//! the core flags.

use super::*;

/// Neighbour-cell lists ([`Grid::neighbour_cells`], largest cell first), computed on first use.
pub(super) struct NbCache {
    /// `(start, len)` in `store`; `len == u32::MAX` while not computed.
    pub(super) range: Vec<(u32, u32)>,
    pub(super) store: Vec<u32>,
}

impl NbCache {
    pub(super) fn new(num_cells: usize) -> Self {
        NbCache {
            range: vec![(0, u32::MAX); num_cells],
            store: Vec::new(),
        }
    }

    pub(super) fn get(&mut self, grid: &Grid, c: usize) -> &[u32] {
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
pub(super) struct BlockSums {
    pub(super) dims: [usize; 3],
    /// `(dims[0] + 1)·(dims[1] + 1)·(dims[2] + 1)` prefix sums.
    pub(super) sums: Vec<u32>,
}

impl BlockSums {
    /// `count` is indexed by linear cell key.
    pub(super) fn new(dims: [usize; 3], count: impl Fn(usize) -> u32) -> Self {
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
    pub(super) fn around(&self, c: [usize; 3], r: usize) -> usize {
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
pub(super) struct Grid {
    pub(super) eps2: f64,
    pub(super) min_samples: usize,
    /// Coordinates by position, one array per axis.
    pub(super) xs: Vec<f64>,
    pub(super) ys: Vec<f64>,
    pub(super) zs: Vec<f64>,
    /// Original index by position.
    pub(super) orig: Vec<u32>,
    /// Positions of cell `c`: `start[c]..start[c + 1]`.
    pub(super) start: Vec<u32>,
    /// Grid coordinates of every cell.
    pub(super) coord: Vec<[u32; 3]>,
    /// Tight box of every cell's points.
    pub(super) bbox: Vec<Aabb>,
    pub(super) dims: [u64; 3],
    pub(super) index: CellIndex,
    /// Point counts over 5×5×5 blocks (dense grids).
    pub(super) block: Option<BlockSums>,
}

impl Grid {
    pub(super) fn new(points: &[[f64; 3]], eps: f64, min_samples: usize) -> Self {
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

    pub(super) fn num_cells(&self) -> usize {
        self.bbox.len()
    }

    pub(super) fn cell_len(&self, c: usize) -> usize {
        (self.start[c + 1] - self.start[c]) as usize
    }

    pub(super) fn cell_range(&self, c: usize) -> std::ops::Range<usize> {
        self.start[c] as usize..self.start[c + 1] as usize
    }

    pub(super) fn point(&self, pos: usize) -> [f64; 3] {
        [self.xs[pos], self.ys[pos], self.zs[pos]]
    }

    /// Appends the non-empty cells in the 5×5×5 block around `c` (itself included) whose box
    /// comes within `eps` of `c`'s box to `out`.
    pub(super) fn neighbour_cells(&self, c: usize, out: &mut Vec<u32>) {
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
    pub(super) fn count_within(&self, p: &[f64; 3], range: std::ops::Range<usize>) -> usize {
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
    pub(super) fn core_flags(&self, cache: &mut NbCache) -> Vec<bool> {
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
    pub(super) fn is_core(
        &self,
        pos: usize,
        nb: &[u32],
        upper: usize,
        partial: &mut Vec<u32>,
    ) -> bool {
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
}
