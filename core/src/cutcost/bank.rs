//! The per-scene cost bank that turns a cut cost into the semantic yes/no reward.
//!
//! * Official variant (REFERENCE §2.8, §4.3): the bank is the scene's top-`bank_size`
//!   **semantic pseudo masks by score** (score `10·(1−cost)·s3d` when both rewards fired,
//!   `1−cost` when only the semantic one did). [`CostBank::judge`] never changes the bank;
//!   the caller stores successes with [`CostBank::record`]. The threshold is
//!   `default_threshold` (0.5) unless the bank holds exactly `bank_size` masks, each with more
//!   than two possible superpoints and a non-degenerate cost under the current graph; then it
//!   is the largest of their costs, recomputed with the current graph. The reference counts
//!   *all* masks stored for the scene (semantic or not) and deduplicates them by IoU on voxels;
//!   neither is known here, so a caller that mirrors the reference store exactly can push its
//!   deduplicated semantic set with [`CostBank::restore`].
//! * Paper variant (paper Sec. 3.3): the bank holds the `bank_size` **lowest costs** seen (with
//!   their regions). [`CostBank::judge`] is atomic: a candidate already in the bank is rewarded;
//!   otherwise it is rewarded iff it enters the bank (bank not full, or cost strictly below the
//!   largest stored cost), and it is then inserted, evicting the largest.
//!
//! The official threshold is cached per graph ([`AffinityGraph::id`]) until the bank changes,
//! so judging costs one region cost, not twenty.
//!
//! Degenerate regions (see [`crate::cutcost`]) are never rewarded and never stored.
//! One bank per scene; all methods take `&self` (an interior mutex), so a bank can be shared
//! between the threads of a reward server. Ties keep the earlier entry.

use std::sync::{Mutex, MutexGuard};

use serde::{Deserialize, Serialize};

use super::{AffinityGraph, CutCostConfig, CutCostVariant, RegionStats};
use crate::{Error, Result};

/// The verdict on one candidate region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SemanticVerdict {
    /// The region's cost (1.0 when degenerate).
    pub cost: f64,
    /// The bar it was compared with. Official: ok iff `cost ≤ threshold`. Paper: ok iff the
    /// region was already stored or `cost < threshold`, the largest stored cost, `+∞` while the
    /// bank is not full.
    pub threshold: f64,
    /// Whether the semantic reward fires.
    pub ok: bool,
    /// Paper variant: whether this call inserted the region into the bank. Always false in the
    /// official variant (use [`CostBank::record`]).
    pub entered_bank: bool,
    /// Whether the cost is undefined (no W-edge in the region, or official `vol_¬R = 0`).
    pub degenerate: bool,
}

/// One stored mask.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BankEntry {
    /// Its superpoints, ascending and distinct.
    pub region: Vec<u32>,
    /// Its cost when it was stored.
    pub cost: f64,
    /// Its pseudo-label score (official ranking key; stored but unused by the paper variant).
    pub score: f64,
}

/// A serialisable copy of a bank: its configuration and its entries (official: by score,
/// descending; paper: by cost, ascending).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BankSnapshot {
    /// The bank's configuration.
    pub config: CutCostConfig,
    /// The stored masks.
    pub entries: Vec<BankEntry>,
    /// Masks the scene's pseudo-label store holds in all (semantic or not) when the bank was
    /// fed from it ([`CostBank::from_store`]); `None` for a bank fed by scored candidates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub store_masks: Option<usize>,
}

/// One semantic mask of a scene's pseudo-label store, as the bank is fed with it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoreMask {
    /// Its superpoints.
    pub region: Vec<u32>,
    /// Its pseudo-label score (REFERENCE §2.8).
    pub score: f64,
}

/// What a scene's cost bank is made of when the pseudo-label store feeds it (REFERENCE §4.3):
/// the store's semantic masks (deduplicated, top-k by score) and how many masks the store
/// holds for the scene in all.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StoreBank {
    /// The store's semantic masks.
    pub masks: Vec<StoreMask>,
    /// All masks the store holds for the scene, semantic or not (at least `masks.len()`).
    pub store_masks: usize,
}

/// The cost bank of one scene (see the module documentation).
#[derive(Debug)]
pub struct CostBank {
    config: CutCostConfig,
    state: Mutex<State>,
}

/// The mutable part of a bank.
#[derive(Debug, Default)]
struct State {
    entries: Vec<BankEntry>,
    /// Masks of the pseudo-label store that fed the bank (`None`: fed by scored candidates).
    store_masks: Option<usize>,
    /// Official threshold of the current entries for the graph with this id.
    cached_threshold: Option<(u64, f64)>,
}

fn normalised(region: &[u32]) -> Vec<u32> {
    let mut r = region.to_vec();
    r.sort_unstable();
    r.dedup();
    r
}

impl CostBank {
    /// An empty bank. Errors if `config` is invalid.
    pub fn new(config: CutCostConfig) -> Result<Self> {
        config.validate()?;
        Ok(CostBank {
            config,
            state: Mutex::new(State::default()),
        })
    }

    /// A bank holding a snapshot's entries (validated as by [`CostBank::restore`]).
    pub fn from_snapshot(snapshot: BankSnapshot) -> Result<Self> {
        let bank = CostBank::new(snapshot.config.clone())?;
        bank.restore(snapshot)?;
        Ok(bank)
    }

    /// The bank the pseudo-label store makes (REFERENCE §4.3), costs recomputed with `graph`.
    /// Official: the `bank_size` best masks by score; the bar tightens only when the store
    /// holds exactly `bank_size` masks in all and all of them are here. Paper: the `bank_size`
    /// lowest costs among the store's masks. Degenerate regions are left out. Errors: graph of
    /// the other variant, an empty region or an id out of range, a non-finite score.
    pub fn from_store(
        config: CutCostConfig,
        graph: &AffinityGraph,
        store: &StoreBank,
    ) -> Result<Self> {
        let bank = CostBank::new(config)?;
        bank.check_graph(graph)?;
        let mut entries = Vec::with_capacity(store.masks.len());
        for (i, m) in store.masks.iter().enumerate() {
            if !m.score.is_finite() {
                return Err(Error::invalid(format!(
                    "store bank: mask {i} has a non-finite score {}",
                    m.score
                )));
            }
            let stats = graph
                .stats(&m.region)
                .map_err(|e| Error::invalid(format!("store bank: mask {i}: {e}")))?;
            if stats.degenerate {
                continue;
            }
            let region = normalised(&m.region);
            if entries.iter().any(|e: &BankEntry| e.region == region) {
                continue;
            }
            entries.push(BankEntry {
                region,
                cost: stats.cost,
                score: m.score,
            });
        }
        match bank.config.variant {
            CutCostVariant::Official => entries.sort_by(|a, b| b.score.total_cmp(&a.score)),
            CutCostVariant::Paper => entries.sort_by(|a, b| a.cost.total_cmp(&b.cost)),
        }
        entries.truncate(bank.config.bank_size);
        *bank.lock() = State {
            entries,
            store_masks: Some(store.store_masks.max(store.masks.len())),
            cached_threshold: None,
        };
        Ok(bank)
    }

    /// The statistics of every region under `graph`, which must be built for this bank's
    /// variant (checked for all regions before anything is judged).
    fn region_stats<R: AsRef<[u32]>>(
        &self,
        graph: &AffinityGraph,
        regions: &[R],
    ) -> Result<Vec<RegionStats>> {
        self.check_graph(graph)?;
        regions.iter().map(|r| graph.stats(r.as_ref())).collect()
    }

    /// Judges candidates without changing the bank (a bank fed from the store): official as
    /// [`CostBank::judge_batch`]; paper: ok iff the region is stored or its cost is strictly
    /// below the bar (the largest stored cost, `+∞` while the bank is not full), that is,
    /// iff it would be in the bank.
    pub fn assess_batch<R: AsRef<[u32]>>(
        &self,
        graph: &AffinityGraph,
        regions: &[R],
    ) -> Result<Vec<SemanticVerdict>> {
        let stats = self.region_stats(graph, regions)?;
        let mut state = self.lock();
        let threshold = self.threshold_locked(graph, &mut state)?;
        Ok(stats
            .iter()
            .zip(regions)
            .map(|(s, r)| {
                let ok = !s.degenerate
                    && match self.config.variant {
                        CutCostVariant::Official => s.cost <= threshold,
                        CutCostVariant::Paper => {
                            s.cost < threshold || {
                                let region = normalised(r.as_ref());
                                state.entries.iter().any(|e| e.region == region)
                            }
                        }
                    };
                SemanticVerdict {
                    cost: s.cost,
                    threshold,
                    ok,
                    entered_bank: false,
                    degenerate: s.degenerate,
                }
            })
            .collect())
    }

    /// The configuration.
    pub fn config(&self) -> &CutCostConfig {
        &self.config
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // No method panics while holding the lock; a poisoned lock still holds valid entries.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn check_graph(&self, graph: &AffinityGraph) -> Result<()> {
        if graph.variant() != self.config.variant {
            return Err(Error::invalid(format!(
                "cost bank: graph built for the {:?} variant, bank is {:?}",
                graph.variant(),
                self.config.variant
            )));
        }
        Ok(())
    }

    /// Number of stored masks.
    pub fn len(&self) -> usize {
        self.lock().entries.len()
    }

    /// Whether the bank is empty.
    pub fn is_empty(&self) -> bool {
        self.lock().entries.is_empty()
    }

    fn threshold_locked(&self, graph: &AffinityGraph, state: &mut State) -> Result<f64> {
        let size = self.config.bank_size;
        let entries = &state.entries;
        match self.config.variant {
            CutCostVariant::Official => {
                // The reference counts every mask stored for the scene: a store holding
                // non-semantic masks beside the semantic ones keeps the default bar.
                if entries.len() != size || state.store_masks.is_some_and(|n| n != size) {
                    return Ok(self.config.default_threshold);
                }
                if let Some((id, t)) = state.cached_threshold
                    && id == graph.id()
                {
                    return Ok(t);
                }
                let mut largest = f64::NEG_INFINITY;
                for e in entries {
                    let s = graph.stats(&e.region)?;
                    if s.degenerate || s.possible_members <= 2 {
                        largest = self.config.default_threshold;
                        break;
                    }
                    largest = largest.max(s.cost);
                }
                state.cached_threshold = Some((graph.id(), largest));
                Ok(largest)
            }
            CutCostVariant::Paper => Ok(if entries.len() < size {
                f64::INFINITY
            } else {
                entries.last().map_or(f64::INFINITY, |e| e.cost)
            }),
        }
    }

    /// The current bar (see [`SemanticVerdict::threshold`]). Errors if `graph` was built for
    /// the other variant or a stored region does not fit it.
    pub fn threshold(&self, graph: &AffinityGraph) -> Result<f64> {
        self.check_graph(graph)?;
        let mut state = self.lock();
        self.threshold_locked(graph, &mut state)
    }

    /// Paper variant: judge and, if it enters, insert (caller holds the lock).
    fn judge_paper(
        &self,
        entries: &mut Vec<BankEntry>,
        stats: RegionStats,
        region: Vec<u32>,
    ) -> SemanticVerdict {
        let size = self.config.bank_size;
        let threshold = if entries.len() < size {
            f64::INFINITY
        } else {
            entries.last().map_or(f64::INFINITY, |e| e.cost)
        };
        let mut verdict = SemanticVerdict {
            cost: stats.cost,
            threshold,
            ok: false,
            entered_bank: false,
            degenerate: stats.degenerate,
        };
        if stats.degenerate {
            return verdict;
        }
        if entries.iter().any(|e| e.region == region) {
            verdict.ok = true;
            return verdict;
        }
        if stats.cost < threshold {
            let at = entries.partition_point(|e| e.cost <= stats.cost);
            entries.insert(
                at,
                BankEntry {
                    region,
                    cost: stats.cost,
                    score: 1.0 - stats.cost,
                },
            );
            entries.truncate(size);
            verdict.ok = true;
            verdict.entered_bank = true;
        }
        verdict
    }

    /// Judges one candidate region (see the module documentation; in the paper variant a
    /// rewarded candidate is inserted). Errors: graph of the other variant, empty region, id
    /// out of range.
    pub fn judge(&self, graph: &AffinityGraph, region: &[u32]) -> Result<SemanticVerdict> {
        Ok(self.judge_batch(graph, &[region])?.remove(0))
    }

    /// Judges several candidates under one lock: the official threshold is computed once; in
    /// the paper variant candidate `i` is judged against the bank as left by candidates `< i`.
    /// On error (checked for all regions first) the bank is unchanged.
    pub fn judge_batch<R: AsRef<[u32]>>(
        &self,
        graph: &AffinityGraph,
        regions: &[R],
    ) -> Result<Vec<SemanticVerdict>> {
        let stats = self.region_stats(graph, regions)?;
        let mut state = self.lock();
        match self.config.variant {
            CutCostVariant::Official => {
                let threshold = self.threshold_locked(graph, &mut state)?;
                Ok(stats
                    .iter()
                    .map(|s| SemanticVerdict {
                        cost: s.cost,
                        threshold,
                        ok: !s.degenerate && s.cost <= threshold,
                        entered_bank: false,
                        degenerate: s.degenerate,
                    })
                    .collect())
            }
            CutCostVariant::Paper => {
                state.cached_threshold = None;
                Ok(stats
                    .into_iter()
                    .zip(regions)
                    .map(|(s, r)| self.judge_paper(&mut state.entries, s, normalised(r.as_ref())))
                    .collect())
            }
        }
    }

    /// Stores a successful mask; returns whether it is in the bank afterwards.
    ///
    /// Official: keeps the top `bank_size` by `score` (a region already stored keeps the higher
    /// of its two scores). Paper: inserts by cost exactly as [`CostBank::judge`] would
    /// (`score` is kept for display). Degenerate regions are not stored (`Ok(false)`).
    /// Errors: graph of the other variant, empty region, id out of range, non-finite score.
    pub fn record(&self, graph: &AffinityGraph, region: &[u32], score: f64) -> Result<bool> {
        self.check_graph(graph)?;
        if !score.is_finite() {
            return Err(Error::invalid(format!(
                "cost bank: score {score} is not finite"
            )));
        }
        let stats = graph.stats(region)?;
        if stats.degenerate {
            return Ok(false);
        }
        let region = normalised(region);
        let mut state = self.lock();
        state.cached_threshold = None;
        let entries = &mut state.entries;
        match self.config.variant {
            CutCostVariant::Official => {
                let entry = match entries.iter().position(|e| e.region == region) {
                    Some(i) if entries[i].score >= score => return Ok(true),
                    Some(i) => {
                        let mut e = entries.remove(i);
                        e.score = score;
                        e.cost = stats.cost;
                        e
                    }
                    None => BankEntry {
                        region,
                        cost: stats.cost,
                        score,
                    },
                };
                let at = entries.partition_point(|e| e.score >= entry.score);
                if at >= self.config.bank_size {
                    return Ok(false);
                }
                entries.insert(at, entry);
                entries.truncate(self.config.bank_size);
                Ok(true)
            }
            CutCostVariant::Paper => {
                let v = self.judge_paper(entries, stats, region.clone());
                if v.entered_bank
                    && let Some(e) = entries.iter_mut().find(|e| e.region == region)
                {
                    e.score = score;
                }
                Ok(v.ok)
            }
        }
    }

    /// A copy of the stored masks (official: by score, descending; paper: by cost, ascending).
    pub fn entries(&self) -> Vec<BankEntry> {
        self.lock().entries.clone()
    }

    /// Empties the bank.
    pub fn reset(&self) {
        *self.lock() = State::default();
    }

    /// A serialisable copy of the bank.
    pub fn snapshot(&self) -> BankSnapshot {
        let state = self.lock();
        BankSnapshot {
            config: self.config.clone(),
            entries: state.entries.clone(),
            store_masks: state.store_masks,
        }
    }

    /// Replaces the entries with a snapshot's. Errors (bank unchanged) if the snapshot's
    /// variant or bank size differ from this bank's, it has more than `bank_size` entries, an
    /// entry has an empty region or a non-finite cost or score. Entries are re-sorted and
    /// their regions normalised (ascending, distinct).
    pub fn restore(&self, snapshot: BankSnapshot) -> Result<()> {
        let c = &snapshot.config;
        if c.variant != self.config.variant || c.bank_size != self.config.bank_size {
            return Err(Error::invalid(format!(
                "cost bank restore: snapshot is {:?} with bank size {}, bank is {:?} with {}",
                c.variant, c.bank_size, self.config.variant, self.config.bank_size
            )));
        }
        if snapshot.entries.len() > self.config.bank_size {
            return Err(Error::invalid(format!(
                "cost bank restore: {} entries exceed the bank size {}",
                snapshot.entries.len(),
                self.config.bank_size
            )));
        }
        let mut entries = snapshot.entries;
        for (i, e) in entries.iter_mut().enumerate() {
            if e.region.is_empty() {
                return Err(Error::invalid(format!(
                    "cost bank restore: entry {i} has an empty region"
                )));
            }
            if !e.cost.is_finite() || !e.score.is_finite() {
                return Err(Error::invalid(format!(
                    "cost bank restore: entry {i} has a non-finite cost {} or score {}",
                    e.cost, e.score
                )));
            }
            e.region = normalised(&e.region);
        }
        match self.config.variant {
            CutCostVariant::Official => entries.sort_by(|a, b| b.score.total_cmp(&a.score)),
            CutCostVariant::Paper => entries.sort_by(|a, b| a.cost.total_cmp(&b.cost)),
        }
        *self.lock() = State {
            entries,
            store_masks: snapshot.store_masks,
            cached_threshold: None,
        };
        Ok(())
    }
}

impl Serialize for CostBank {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.snapshot().serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for CostBank {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let snapshot = BankSnapshot::deserialize(deserializer)?;
        CostBank::from_snapshot(snapshot).map_err(serde::de::Error::custom)
    }
}
