//! The verdict on a candidate's predicted object-centre field (REFERENCE §3.1, §3.4): the
//! gate on moved points, the shift `p − c(p)`, DBSCAN, and the exactly-one-cluster rule, with
//! their thresholds. The network that predicts the field lives in `foundobj-models`; it is
//! reached through [`GeometricVerifier`], so that crates scoring candidates do not link
//! libtorch.

use serde::{Deserialize, Serialize};

use crate::dbscan::dbscan_f32;
use crate::error::{Error, Result};

/// Judges batches of candidate point sets (world coordinates) with a centre field: the
/// network of `foundobj-models` in production, anything that predicts a field in tests.
pub trait GeometricVerifier: Send {
    /// One [`Verification`] per set, in order, under `params`.
    fn verify_sets(
        &self,
        sets: &[&[[f32; 3]]],
        params: &VerifyParams,
    ) -> std::result::Result<Vec<Verification>, Box<dyn std::error::Error + Send + Sync>>;
}

/// Thresholds of the verification; defaults are the reference's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VerifyParams {
    /// The gate needs more than this many points with `‖c‖ > gate_norm` (50).
    pub gate_min_points: usize,
    /// Field norm a point must exceed to count for the gate (0.1, normalised units).
    pub gate_norm: f32,
    /// DBSCAN radius in normalised units (0.05).
    pub eps: f64,
    /// `min_samples = max(⌊min_samples_fraction · n⌋, min_samples_floor)` (0.3).
    pub min_samples_fraction: f64,
    /// Lower bound of `min_samples` (50).
    pub min_samples_floor: usize,
    /// Share of the moved points (those with `‖c‖ > gate_norm`) that must lie in the one
    /// cluster for a pass; 0 (the reference) disables the check. A candidate holding two
    /// objects moves both objects' points, each towards its own centre, so only the larger
    /// object's points gather in the cluster: the reference passes it whenever that object
    /// holds `min_samples_fraction` of the points, while a share near 1 fails it.
    pub min_moved_share: f64,
    /// Candidates per forward pass (16).
    pub batch_size: usize,
}

impl Default for VerifyParams {
    fn default() -> Self {
        VerifyParams {
            gate_min_points: 50,
            gate_norm: 0.1,
            eps: 0.05,
            min_samples_fraction: 0.3,
            min_samples_floor: 50,
            min_moved_share: 0.0,
            batch_size: 16,
        }
    }
}

impl VerifyParams {
    /// Checks the values: a positive finite `eps`, a finite non-negative `gate_norm`,
    /// fractions in [0, 1] and a forward batch of at least one candidate.
    pub fn validate(&self) -> Result<()> {
        let bad = |problem: String| Err(Error::invalid(format!("verify: {problem}")));
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return bad(format!("eps {} must be a positive length", self.eps));
        }
        if !(self.gate_norm.is_finite() && self.gate_norm >= 0.0) {
            return bad(format!(
                "gate_norm {} must be finite and ≥ 0",
                self.gate_norm
            ));
        }
        for (name, value) in [
            ("min_samples_fraction", self.min_samples_fraction),
            ("min_moved_share", self.min_moved_share),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return bad(format!("{name} {value} must lie in [0, 1]"));
            }
        }
        if self.batch_size == 0 {
            return bad("batch_size must be at least 1".into());
        }
        Ok(())
    }

    /// DBSCAN's `min_samples` for a candidate of `n` points.
    pub fn min_samples(&self, n: usize) -> usize {
        ((self.min_samples_fraction * n as f64).floor() as usize).max(self.min_samples_floor)
    }
}

/// The outcome for one candidate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    /// Whether the shifted points form exactly one DBSCAN cluster (`geometric_ok`).
    pub pass: bool,
    /// Fraction of the points in the largest cluster (the reference's `s3d` when `pass`);
    /// 0 when the gate failed or no cluster formed.
    pub fraction: f32,
    /// Number of DBSCAN clusters (0 when the gate failed).
    pub clusters: usize,
    /// Number of points of the candidate.
    pub points: usize,
    /// Fraction of the moved points (`‖c‖ > gate_norm`) in the largest cluster, which
    /// [`VerifyParams::min_moved_share`] bounds; 0 when the gate failed or no cluster formed.
    pub moved_share: f32,
}

impl Verification {
    /// The verdict on a candidate of `points` points that failed before clustering (the
    /// gate, or zero extent).
    pub fn failed(points: usize) -> Self {
        Verification {
            pass: false,
            fraction: 0.0,
            clusters: 0,
            points,
            moved_share: 0.0,
        }
    }
}

/// The bounding-box centre and longest side of `points`; `None` when all points coincide
/// (zero extent) or a coordinate is NaN.
pub fn frame(points: &[[f32; 3]]) -> Option<([f32; 3], f32)> {
    let (lo, hi) = crate::mesh::bounding_box(points.iter().copied());
    let scale = (0..3).map(|a| hi[a] - lo[a]).fold(0.0f32, f32::max);
    if scale.is_nan() || scale <= 0.0 {
        return None;
    }
    Some((std::array::from_fn(|a| (lo[a] + hi[a]) * 0.5), scale))
}

/// Centres `points` on their bounding-box centre and scales the longest side to 1 (no
/// epsilon, as the reference). `None` when all points coincide (zero extent).
pub fn normalise(points: &[[f32; 3]]) -> Option<Vec<[f32; 3]>> {
    frame(points).map(|(centre, scale)| to_unit(points, centre, scale))
}

/// `points` centred on `centre` and divided by `scale` (a [`frame`]).
fn to_unit(points: &[[f32; 3]], centre: [f32; 3], scale: f32) -> Vec<[f32; 3]> {
    points
        .iter()
        .map(|p| std::array::from_fn(|a| (p[a] - centre[a]) / scale))
        .collect()
}

/// The verification of a candidate whose field is given in metric units (for example a
/// training target, to measure what a perfect network would score): both are brought into
/// the candidate's unit cube and judged by [`verdict`].
pub fn verify_known_field(
    points: &[[f32; 3]],
    field: &[[f32; 3]],
    params: &VerifyParams,
) -> Result<Verification> {
    if field.len() != points.len() {
        return Err(Error::invalid(format!(
            "{} field vectors for {} points",
            field.len(),
            points.len()
        )));
    }
    let Some((centre, scale)) = frame(points) else {
        return Ok(Verification::failed(points.len()));
    };
    let unit = to_unit(points, centre, scale);
    let field: Vec<[f32; 3]> = field.iter().map(|c| c.map(|v| v / scale)).collect();
    verdict(&unit, &field, params)
}

/// Gate, shift and DBSCAN of one candidate given its normalised points and predicted field.
pub fn verdict(
    points: &[[f32; 3]],
    field: &[[f32; 3]],
    params: &VerifyParams,
) -> Result<Verification> {
    let n = points.len();
    let is_strong =
        |c: &[f32; 3]| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() > params.gate_norm;
    let strong = field.iter().filter(|c| is_strong(c)).count();
    if strong <= params.gate_min_points {
        return Ok(Verification::failed(n));
    }
    let moved: Vec<[f32; 3]> = points
        .iter()
        .zip(field)
        .map(|(p, c)| std::array::from_fn(|a| p[a] - c[a]))
        .collect();
    let result = dbscan_f32(&moved, params.eps, params.min_samples(n))?;
    let sizes = result.cluster_sizes();
    let largest_cluster = sizes
        .iter()
        .enumerate()
        .max_by_key(|&(_, size)| *size)
        .map(|(label, &size)| (label as i32, size));
    let largest = largest_cluster.map_or(0, |(_, size)| size);
    let gathered = largest_cluster.map_or(0, |(largest_label, _)| {
        field
            .iter()
            .zip(&result.labels)
            .filter(|&(c, &label)| label == largest_label && is_strong(c))
            .count()
    });
    let moved_share = gathered as f32 / strong as f32;
    Ok(Verification {
        pass: result.num_clusters == 1 && f64::from(moved_share) >= params.min_moved_share,
        fraction: largest as f32 / n as f32,
        clusters: result.num_clusters,
        points: n,
        moved_share,
    })
}
