//! The sparse affinity graph over superpoints and the cut cost of regions, from scratch and
//! incrementally.

use std::sync::atomic::{AtomicU64, Ordering};

use super::{CutCostConfig, CutCostVariant};
use crate::csr::Csr;
use crate::scene::Features;
use crate::{Error, Result};

/// Norms below this are treated as this (as `torch.nn.functional.normalize` does).
const NORM_EPS: f64 = 1e-12;

/// Source of [`AffinityGraph`] identities, so a [`RegionCost`] refuses a foreign graph.
static NEXT_GRAPH_ID: AtomicU64 = AtomicU64::new(1);

/// The symmetric affinity matrix `W` of one scene as compressed sparse rows, with the degrees
/// `D_i = Σ_j W_ij`, the total volume `Σ_i D_i` and the "possible" flags.
///
/// Rows are sorted by neighbour id; only edges with a positive weight between two distinct
/// possible superpoints are stored (see the module documentation of [`crate::cutcost`]).
#[derive(Debug, Clone)]
pub struct AffinityGraph {
    id: u64,
    variant: CutCostVariant,
    denominator_eps: f64,
    offset: Vec<u32>,
    neighbour: Vec<u32>,
    weight: Vec<f64>,
    degree: Vec<f64>,
    possible: Vec<bool>,
    total_volume: f64,
}

/// The quantities behind one region's cost.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionStats {
    /// `Σ_{i∈R, j∉R} W_ij`.
    pub cut: f64,
    /// `Σ_{i∈R} D_i`.
    pub vol_r: f64,
    /// `Σ_{i∉R} D_i` (total volume minus `vol_r`, never negative).
    pub vol_not_r: f64,
    /// Number of distinct possible superpoints in the region.
    pub possible_members: usize,
    /// Whether the cost is undefined (`vol_R = 0`, or in the official variant `vol_¬R = 0`);
    /// such a region gets cost 1.0 and never passes.
    pub degenerate: bool,
    /// The cost (1.0 when degenerate).
    pub cost: f64,
}

impl AffinityGraph {
    /// Builds `W` from the superpoint features, the superpoint adjacency (one row per
    /// superpoint; symmetrised here) and the possible flags, following `config.variant`.
    ///
    /// Errors: an invalid `config`; `adjacency` or `possible` without one row per feature row;
    /// adjacency ids out of range; non-finite features.
    pub fn build(
        features: &Features,
        adjacency: &Csr,
        possible: &[bool],
        config: &CutCostConfig,
    ) -> Result<Self> {
        config.validate()?;
        let k = features.rows;
        let dim = features.dim;
        if features.data.len() != k * dim {
            return Err(Error::invalid(format!(
                "affinity graph: features hold {} values for {k}×{dim}",
                features.data.len()
            )));
        }
        if adjacency.rows() != k {
            return Err(Error::invalid(format!(
                "affinity graph: adjacency has {} rows but features have {k} (one per superpoint)",
                adjacency.rows()
            )));
        }
        if let Err(problem) = adjacency.check(k) {
            return Err(Error::invalid(format!(
                "affinity graph: adjacency: {problem}"
            )));
        }
        if possible.len() != k {
            return Err(Error::invalid(format!(
                "affinity graph: {} possible flags for {k} superpoints",
                possible.len()
            )));
        }
        if u32::try_from(k).is_err() {
            return Err(Error::invalid(format!(
                "affinity graph: {k} superpoints do not fit u32 ids"
            )));
        }
        if let Some(i) = features.data.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(format!(
                "affinity graph: feature row {} column {} is not finite",
                i / dim.max(1),
                i % dim.max(1)
            )));
        }

        let inv_norm: Vec<f64> = (0..k)
            .map(|i| {
                let n = features
                    .row(i)
                    .iter()
                    .map(|&v| f64::from(v) * f64::from(v))
                    .sum::<f64>()
                    .sqrt();
                1.0 / n.max(NORM_EPS)
            })
            .collect();

        // Undirected pairs (a < b) between possible superpoints, deduplicated.
        let mut pairs: Vec<(u32, u32)> = Vec::with_capacity(adjacency.id.len());
        for a in 0..k {
            if !possible[a] {
                continue;
            }
            for &b in adjacency.row(a) {
                let b_us = b as usize;
                if b_us == a || !possible[b_us] {
                    continue;
                }
                let (lo, hi) = if a < b_us {
                    (a as u32, b)
                } else {
                    (b, a as u32)
                };
                pairs.push((lo, hi));
            }
        }
        pairs.sort_unstable();
        pairs.dedup();

        let mut edges: Vec<(u32, u32, f64)> = Vec::with_capacity(pairs.len());
        for &(a, b) in &pairs {
            let fa = features.row(a as usize);
            let fb = features.row(b as usize);
            let dot: f64 = fa
                .iter()
                .zip(fb)
                .map(|(&x, &y)| f64::from(x) * f64::from(y))
                .sum();
            let cos = (dot * inv_norm[a as usize] * inv_norm[b as usize]).clamp(-1.0, 1.0);
            let w = match config.variant {
                CutCostVariant::Official => {
                    if (cos as f32) > config.cos_threshold {
                        1.0
                    } else {
                        0.0
                    }
                }
                CutCostVariant::Paper => cos.max(0.0),
            };
            if w > 0.0 {
                edges.push((a, b, w));
            }
        }

        let mut counts = vec![0u32; k + 1];
        for &(a, b, _) in &edges {
            counts[a as usize + 1] += 1;
            counts[b as usize + 1] += 1;
        }
        for i in 0..k {
            counts[i + 1] += counts[i];
        }
        let nnz = counts[k] as usize;
        let mut fill = counts.clone();
        let mut neighbour = vec![0u32; nnz];
        let mut weight = vec![0f64; nnz];
        // Pairs are sorted by (a, b): every row receives its smaller neighbours (as `b`) before
        // its larger ones (as `a`), each group ascending, so rows come out sorted.
        for &(a, b, w) in &edges {
            let pa = fill[a as usize] as usize;
            neighbour[pa] = b;
            weight[pa] = w;
            fill[a as usize] += 1;
            let pb = fill[b as usize] as usize;
            neighbour[pb] = a;
            weight[pb] = w;
            fill[b as usize] += 1;
        }
        let degree: Vec<f64> = (0..k)
            .map(|i| {
                weight[counts[i] as usize..counts[i + 1] as usize]
                    .iter()
                    .sum()
            })
            .collect();
        let total_volume = degree.iter().sum();
        Ok(AffinityGraph {
            id: NEXT_GRAPH_ID.fetch_add(1, Ordering::Relaxed),
            variant: config.variant,
            denominator_eps: config.denominator_eps,
            offset: counts,
            neighbour,
            weight,
            degree,
            possible: possible.to_vec(),
            total_volume,
        })
    }

    /// A process-unique identity (shared by clones), so that caches can tell graphs apart.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// The variant the graph was built for.
    pub fn variant(&self) -> CutCostVariant {
        self.variant
    }

    /// Number of superpoints `K` (possible or not).
    pub fn num_superpoints(&self) -> usize {
        self.degree.len()
    }

    /// Number of undirected edges with positive weight.
    pub fn num_edges(&self) -> usize {
        self.neighbour.len() / 2
    }

    /// Whether superpoint `i` is a node of the graph. Panics if `i` is out of range.
    pub fn is_possible(&self, i: usize) -> bool {
        self.possible[i]
    }

    /// Degree `D_i`. Panics if `i` is out of range.
    pub fn degree(&self, i: usize) -> f64 {
        self.degree[i]
    }

    /// Total volume `Σ_i D_i`.
    pub fn total_volume(&self) -> f64 {
        self.total_volume
    }

    /// Neighbour ids (ascending) and weights of superpoint `i`. Panics if `i` is out of range.
    pub fn neighbours(&self, i: usize) -> (&[u32], &[f64]) {
        let range = self.offset[i] as usize..self.offset[i + 1] as usize;
        (&self.neighbour[range.clone()], &self.weight[range])
    }

    fn check_ids(&self, region: &[u32]) -> Result<()> {
        let k = self.num_superpoints();
        if let Some(&s) = region.iter().find(|&&s| s as usize >= k) {
            return Err(Error::invalid(format!(
                "cut cost: superpoint id {s} is out of range 0..{k}"
            )));
        }
        Ok(())
    }

    /// Turns raw sums into [`RegionStats`] (degenerate cases and the variant's formula).
    fn finish(&self, cut: f64, vol_r: f64, possible_members: usize) -> RegionStats {
        let cut = cut.max(0.0);
        let vol_not_r = (self.total_volume - vol_r).max(0.0);
        let (degenerate, cost) = match self.variant {
            CutCostVariant::Official => {
                if vol_r <= 0.0 || vol_not_r <= 0.0 {
                    (true, 1.0)
                } else {
                    (false, cut / (vol_r.min(vol_not_r) + self.denominator_eps))
                }
            }
            CutCostVariant::Paper => {
                if vol_r <= 0.0 {
                    (true, 1.0)
                } else {
                    (false, (cut / vol_r).min(1.0))
                }
            }
        };
        RegionStats {
            cut,
            vol_r,
            vol_not_r,
            possible_members,
            degenerate,
            cost,
        }
    }

    /// Cut, volumes and cost of `region` (superpoint ids; duplicates count once, impossible
    /// superpoints contribute nothing). Errors for an empty region or an id out of range.
    pub fn stats(&self, region: &[u32]) -> Result<RegionStats> {
        if region.is_empty() {
            return Err(Error::invalid("cut cost: empty region"));
        }
        self.check_ids(region)?;
        let mut members = region.to_vec();
        members.sort_unstable();
        members.dedup();
        let mut cut = 0.0;
        let mut vol_r = 0.0;
        let mut possible_members = 0;
        for &s in &members {
            let s = s as usize;
            if !self.possible[s] {
                continue;
            }
            possible_members += 1;
            vol_r += self.degree[s];
            let (nbr, w) = self.neighbours(s);
            for (&j, &wj) in nbr.iter().zip(w) {
                if members.binary_search(&j).is_err() {
                    cut += wj;
                }
            }
        }
        Ok(self.finish(cut, vol_r, possible_members))
    }

    /// The cost of `region` (see [`AffinityGraph::stats`]); 1.0 for a degenerate region.
    pub fn cost(&self, region: &[u32]) -> Result<f64> {
        Ok(self.stats(region)?.cost)
    }

    /// An empty region to grow incrementally.
    pub fn region(&self) -> RegionCost {
        RegionCost {
            graph_id: self.id,
            member_bits: vec![0u64; self.num_superpoints().div_ceil(64)],
            members: Vec::new(),
            cut: 0.0,
            vol_r: 0.0,
            possible_members: 0,
        }
    }
}

/// A region grown superpoint by superpoint, keeping `cut` and `vol_R` up to date:
/// adding `s` changes `cut` by `D_s − 2·w(s, R)` and `vol_R` by `D_s`.
#[derive(Debug, Clone)]
pub struct RegionCost {
    graph_id: u64,
    member_bits: Vec<u64>,
    members: Vec<u32>,
    cut: f64,
    vol_r: f64,
    possible_members: usize,
}

impl RegionCost {
    fn contains(&self, s: u32) -> bool {
        self.member_bits[s as usize / 64] >> (s % 64) & 1 == 1
    }

    fn check(&self, graph: &AffinityGraph, superpoints: &[u32]) -> Result<()> {
        if graph.id != self.graph_id {
            return Err(Error::invalid(
                "cut cost: region was created from a different affinity graph",
            ));
        }
        graph.check_ids(superpoints)
    }

    /// `w(s, R)`: total weight between `s` and the current members.
    fn weight_to_region(&self, graph: &AffinityGraph, s: usize) -> f64 {
        let (nbr, w) = graph.neighbours(s);
        nbr.iter()
            .zip(w)
            .filter(|(j, _)| self.contains(**j))
            .map(|(_, &wj)| wj)
            .sum()
    }

    /// Adds superpoints (already present ones and duplicates are ignored) in
    /// `O(Σ deg)` of the added ones. `graph` must be the graph the region came from. On error
    /// (foreign graph, id out of range) nothing is added.
    pub fn add(&mut self, graph: &AffinityGraph, superpoints: &[u32]) -> Result<()> {
        self.check(graph, superpoints)?;
        for &s in superpoints {
            if self.contains(s) {
                continue;
            }
            let su = s as usize;
            if graph.possible[su] {
                let inside = self.weight_to_region(graph, su);
                self.cut += graph.degree[su] - 2.0 * inside;
                self.vol_r += graph.degree[su];
                self.possible_members += 1;
            }
            self.member_bits[su / 64] |= 1 << (s % 64);
            self.members.push(s);
        }
        Ok(())
    }

    /// The stats the region would have with `extra` added, without changing it
    /// (`O(Σ deg · |extra|)`), e.g. to score several merge candidates.
    pub fn stats_with(&self, graph: &AffinityGraph, extra: &[u32]) -> Result<RegionStats> {
        self.check(graph, extra)?;
        let mut added: Vec<u32> = Vec::with_capacity(extra.len());
        let (mut cut, mut vol_r, mut possible_members) =
            (self.cut, self.vol_r, self.possible_members);
        for &s in extra {
            if self.contains(s) || added.contains(&s) {
                continue;
            }
            added.push(s);
            let su = s as usize;
            if !graph.possible[su] {
                continue;
            }
            let (nbr, w) = graph.neighbours(su);
            let inside: f64 = nbr
                .iter()
                .zip(w)
                .filter(|(j, _)| self.contains(**j) || added.contains(j))
                .map(|(_, &wj)| wj)
                .sum();
            cut += graph.degree[su] - 2.0 * inside;
            vol_r += graph.degree[su];
            possible_members += 1;
        }
        if self.members.is_empty() && added.is_empty() {
            return Err(Error::invalid("cut cost: empty region"));
        }
        Ok(graph.finish(cut, vol_r, possible_members))
    }

    /// Current stats. `graph` must be the graph the region came from (else an error); an
    /// empty region is an error too.
    pub fn stats(&self, graph: &AffinityGraph) -> Result<RegionStats> {
        self.stats_with(graph, &[])
    }

    /// Current cost: 1.0 for an empty or degenerate region, or when `graph` is not the graph
    /// the region came from (use [`RegionCost::stats`] to tell these apart).
    pub fn cost(&self, graph: &AffinityGraph) -> f64 {
        self.stats(graph).map_or(1.0, |s| s.cost)
    }

    /// Members in insertion order (distinct).
    pub fn members(&self) -> &[u32] {
        &self.members
    }
}
