//! The semantic reward: the NCut-style cut cost of a superpoint region over a sparse affinity
//! graph, and the per-scene cost bank that turns costs into a yes/no reward (REFERENCE §4,
//! paper Sec. 3.3 and App. B).
//!
//! # Variants
//! Two variants are selectable through [`CutCostConfig::variant`]; build the
//! [`AffinityGraph`] and the [`CostBank`] of a scene with the same configuration.
//!
//! * [`CutCostVariant::Official`] (the released code, REFERENCE §4): binary affinity
//!   `W_ij = 1` iff `cos(f_i, f_j) > cos_threshold` (0.8) **and** `i`, `j` are adjacent in the
//!   given adjacency (the caller passes the 0.05 m distance adjacency), both superpoints
//!   "possible", `i ≠ j`. Cost = `cut / (min(vol_R, vol_¬R) + denominator_eps)`, which lies in
//!   `[0, 1)`. A candidate is semantically ok iff `cost ≤ τ`, where `τ = default_threshold`
//!   (0.5) unless the bank holds exactly `bank_size` (20) semantic masks, in which case `τ` is
//!   the largest of their costs recomputed with the current graph (REFERENCE §4.3).
//! * [`CutCostVariant::Paper`] (paper App. B): `W_ij = max(cos(f_i, f_j), 0) · A_ij` (the caller
//!   passes the 0.1 m adjacency, [`CutCostConfig::effective_adjacency_radius`]), cost = `cut / vol_R` (in `[0, 1]`). The bank keeps the
//!   `bank_size` lowest costs seen; a candidate is rewarded iff it is in the bank, i.e. it is
//!   already stored, or it enters it (bank not full, or cost strictly below the largest stored
//!   cost, which is then evicted).
//!
//! # Definitions and decisions
//! * Features are L2-normalised in `f64` (a zero row stays zero, like `F.normalize`), the
//!   cosine is clamped to `[-1, 1]`. The official test `cos > 0.8` is done in `f32` (the cosine
//!   rounded to `f32` against `cos_threshold`), as PyTorch compares an `f32` tensor with a
//!   Python scalar.
//! * **Negative cosines (paper variant) are clamped to 0.** NCut needs non-negative affinities:
//!   with negative weights `vol_R` can be zero or negative and the cost loses its meaning
//!   (and its `[0, 1]` range). Edges whose weight is 0 are not stored.
//! * The adjacency is symmetrised (`i ~ j` if either row lists the other), duplicates and
//!   self-loops are dropped, so `W` is symmetric with a zero diagonal.
//! * **Impossible superpoints** (REFERENCE §2.2) are not nodes of the graph: they have no
//!   edges, contribute nothing to `cut` or to the volumes, and may appear in a region (they are
//!   ignored), exactly as the reference drops them when it restricts masks to the `K′` possible
//!   superpoints. Duplicate ids in a region count once.
//! * **Degenerate regions do not pass.** A region without any W-edge (`vol_R = 0`: e.g. only
//!   zero-feature superpoints, or no neighbour with `cos > 0.8`) would get `cut = 0`, cost 0 and
//!   pass any threshold in the reference (REFERENCE §4.2). Here its cost is defined as **1.0**
//!   (the worst cost) and the verdict is `ok = false` explicitly, in both variants. In the
//!   official variant a region that swallows every connected superpoint (`vol_¬R = 0`, hence
//!   also `cut = 0`, i.e. `0 / 1e-10`) is degenerate in the same way. In the paper variant such a
//!   region has the well-defined cost `0 / vol_R = 0`; the size and bounding-box gates upstream
//!   (REFERENCE §3.1) are what keep whole-scene candidates out.
//!
//! Everything is sparse: building is `O(nnz(A) · dim)`, a from-scratch cost is
//! `O(Σ_{s∈R} deg(s) · log |R|)`, and [`RegionCost::add`] is `O(Σ deg)` of the added
//! superpoints. No dense `K × K` product is ever formed.

mod affinity;
mod bank;

use serde::{Deserialize, Serialize};

pub use affinity::{AffinityGraph, RegionCost, RegionStats};
pub use bank::{BankEntry, BankSnapshot, CostBank, SemanticVerdict, StoreBank, StoreMask};

use crate::{Error, Result};

/// Which definition of affinity, cost and bank to use (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CutCostVariant {
    /// The released code: binary affinity, `cut / min(vol)`, threshold 0.5 or the bank's maximum.
    Official,
    /// The paper: cosine affinity, `cut / vol_R`, reward iff the cost enters the lowest-20 bank.
    Paper,
}

/// Parameters of the semantic reward. [`Default`] gives the official reference constants; a
/// partial description takes the defaults for what it leaves out, and an unknown field is
/// refused by name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CutCostConfig {
    /// Affinity and cost definition.
    pub variant: CutCostVariant,
    /// Official variant: an edge needs `cos > cos_threshold` (0.8). Unused by the paper variant.
    pub cos_threshold: f32,
    /// Official variant: added to `min(vol_R, vol_¬R)` in the denominator (1e-10).
    pub denominator_eps: f64,
    /// Official variant: the threshold `τ` while the bank is not full (0.5).
    pub default_threshold: f64,
    /// Number of masks (official) or costs (paper) a scene's bank holds (20).
    pub bank_size: usize,
    /// Radius of the distance adjacency the affinity is restricted to, metres. Unset: the
    /// variant's own — official 0.05 m (the prepared scene's adjacency), paper 0.1 m (its
    /// Table of neighbour thresholds), which the scorer computes when it loads a scene.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adjacency_radius: Option<f32>,
}

impl Default for CutCostConfig {
    fn default() -> Self {
        CutCostConfig {
            variant: CutCostVariant::Official,
            cos_threshold: 0.8,
            denominator_eps: 1e-10,
            default_threshold: 0.5,
            bank_size: 20,
            adjacency_radius: None,
        }
    }
}

impl CutCostConfig {
    /// The official reference constants (same as [`Default`]).
    pub fn official() -> Self {
        Self::default()
    }

    /// The paper variant with the same bank size.
    pub fn paper() -> Self {
        CutCostConfig {
            variant: CutCostVariant::Paper,
            ..Self::default()
        }
    }

    /// Checks the parameters: finite `cos_threshold` in `[-1, 1]`, finite non-negative
    /// `denominator_eps`, finite `default_threshold`, `bank_size ≥ 1`.
    pub fn validate(&self) -> Result<()> {
        if !self.cos_threshold.is_finite() || !(-1.0..=1.0).contains(&self.cos_threshold) {
            return Err(Error::invalid(format!(
                "cut cost config: cos_threshold {} is not in [-1, 1]",
                self.cos_threshold
            )));
        }
        if !self.denominator_eps.is_finite() || self.denominator_eps < 0.0 {
            return Err(Error::invalid(format!(
                "cut cost config: denominator_eps {} must be finite and ≥ 0",
                self.denominator_eps
            )));
        }
        if !self.default_threshold.is_finite() {
            return Err(Error::invalid(format!(
                "cut cost config: default_threshold {} is not finite",
                self.default_threshold
            )));
        }
        if self.bank_size == 0 {
            return Err(Error::invalid("cut cost config: bank_size must be ≥ 1"));
        }
        if let Some(r) = self.adjacency_radius
            && !(r.is_finite() && r > 0.0)
        {
            return Err(Error::invalid(format!(
                "cut cost config: adjacency_radius {r} must be a positive length"
            )));
        }
        Ok(())
    }

    /// The adjacency radius this configuration's affinity uses, metres (see
    /// [`CutCostConfig::adjacency_radius`]).
    pub fn effective_adjacency_radius(&self) -> f32 {
        self.adjacency_radius.unwrap_or(match self.variant {
            CutCostVariant::Official => crate::neighbours::ADJACENCY_RADIUS,
            CutCostVariant::Paper => 0.1,
        })
    }
}
