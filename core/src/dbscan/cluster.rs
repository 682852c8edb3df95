//! Clustering on the grid, in four phases: the core points of every cell
//! ([`Grid::cores`]), core points joined within and across neighbouring cells
//! ([`Grid::join_cores`]), clusters numbered by their lowest original core index
//! ([`Grid::number_clusters`]), and border points given the lowest cluster among their core
//! neighbours ([`Grid::label_borders`]).

use super::grid::{BlockSums, NbCache};
use super::*;
use crate::union_find::Forest;

/// Core positions per cell (CSR) and their tight boxes.
struct Cores {
    off: Vec<u32>,
    pos: Vec<u32>,
    boxes: Vec<Aabb>,
}

impl Cores {
    fn of(&self, c: usize) -> std::ops::Range<usize> {
        self.off[c] as usize..self.off[c + 1] as usize
    }
}

impl Grid {
    /// DBSCAN's labels and core flags of the grid's points, in their original order.
    pub(super) fn run(self) -> DbscanResult {
        let n = self.xs.len();
        let mut cache = NbCache::new(self.num_cells());
        let core = self.core_flags(&mut cache);
        if !core.iter().any(|&k| k) {
            return DbscanResult {
                labels: vec![-1; n],
                core: vec![false; n],
                num_clusters: 0,
            };
        }
        let mut cores = self.cores(&core);
        let mut forest = self.join_cores(&mut cache, &cores);
        let (mut label_pos, num_clusters) = self.number_clusters(&core, &mut forest);
        self.label_borders(&mut cache, &core, &mut cores, &mut label_pos);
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

    fn cores(&self, core: &[bool]) -> Cores {
        let num_cells = self.num_cells();
        let mut off = Vec::with_capacity(num_cells + 1);
        let mut pos: Vec<u32> = Vec::new();
        let mut boxes = vec![Aabb::EMPTY; num_cells];
        off.push(0u32);
        for c in 0..num_cells {
            for p in self.cell_range(c) {
                if core[p] {
                    pos.push(p as u32);
                    boxes[c].add(&self.point(p));
                }
            }
            off.push(pos.len() as u32);
        }
        Cores { off, pos, boxes }
    }

    /// Union-find of the core points: within cells, then across neighbouring cells (a pair of
    /// cells whose cores are each one tree is settled by its first core pair within `eps`).
    fn join_cores(&self, cache: &mut NbCache, cores: &Cores) -> Forest {
        let (n, num_cells, eps2) = (self.xs.len(), self.num_cells(), self.eps2);
        let pt = |pos: u32| self.point(pos as usize);
        let mut forest = Forest::new(n);
        let mut single = vec![true; num_cells];
        for c in 0..num_cells {
            let cs = &cores.pos[cores.of(c)];
            if cs.len() < 2 {
                continue;
            }
            if cores.boxes[c].max_d2_box(&cores.boxes[c]) <= eps2 * INSIDE {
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
            let cs = &cores.pos[cores.of(c)];
            if cs.is_empty() {
                continue;
            }
            for &d in cache.get(self, c) {
                let d = d as usize;
                let ds = &cores.pos[cores.of(d)];
                if d <= c || ds.is_empty() {
                    continue;
                }
                let both_single = single[c] && single[d];
                if both_single && forest.find(cs[0]) == forest.find(ds[0]) {
                    continue;
                }
                let (bc, bd) = (&cores.boxes[c], &cores.boxes[d]);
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
        forest
    }

    /// The cluster of every core position (−1 elsewhere), clusters numbered by their lowest
    /// original core index; and the number of clusters.
    fn number_clusters(&self, core: &[bool], forest: &mut Forest) -> (Vec<i32>, usize) {
        let n = self.xs.len();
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
        (label_pos, num_clusters)
    }

    /// Border points: the lowest cluster among their core neighbours (the cores of every cell
    /// are sorted by cluster first).
    fn label_borders(
        &self,
        cache: &mut NbCache,
        core: &[bool],
        cores: &mut Cores,
        label_pos: &mut [i32],
    ) {
        let (num_cells, eps2) = (self.num_cells(), self.eps2);
        let pt = |pos: u32| self.point(pos as usize);
        let mut min_cluster = vec![i32::MAX; num_cells];
        for c in 0..num_cells {
            let range = cores.of(c);
            cores.pos[range.clone()].sort_unstable_by_key(|&q| (label_pos[q as usize], q));
            if let Some(&q) = cores.pos[range].first() {
                min_cluster[c] = label_pos[q as usize];
            }
        }
        let core_block = self.block.as_ref().map(|b| {
            let (d, index) = (b.dims, &self.index);
            BlockSums::new(d, |k| match index {
                CellIndex::Dense(v) if v[k] != u32::MAX => {
                    let c = v[k] as usize;
                    cores.off[c + 1] - cores.off[c]
                }
                _ => 0,
            })
        });
        let has_core_near = |c: usize| {
            core_block
                .as_ref()
                .is_none_or(|b| b.around(self.coord[c].map(|v| v as usize), 2) > 0)
        };
        let mut nb: Vec<u32> = Vec::with_capacity(125);
        for c in 0..num_cells {
            let range = self.cell_range(c);
            if core[range.clone()].iter().all(|&k| k) || !has_core_near(c) {
                continue;
            }
            nb.clear();
            nb.extend(
                cache
                    .get(self, c)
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
                    let b = &cores.boxes[d];
                    if b.min_d2(&p) > eps2 * OUTSIDE {
                        continue;
                    }
                    if b.max_d2(&p) <= eps2 * INSIDE {
                        best = min_cluster[d];
                    } else {
                        for &q in &cores.pos[cores.of(d)] {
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
    }
}
