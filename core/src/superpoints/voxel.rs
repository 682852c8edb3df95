//! The 2 cm voxel collapse FoundObj applies to superpoints (REFERENCE §1.2 step 7).

use std::collections::HashMap;

use crate::{Error, Result};

/// Collapses `labels` onto a voxel grid of edge `voxel` (metres; FoundObj uses 0.02): every
/// point takes the label of the **first point (lowest index) in its voxel**. Voxels are
/// `floor(xyz / voxel)` computed in float64 on the **absolute** grid (no min subtraction). The
/// result is not relabelled: use [`super::relabel_consecutive`] afterwards.
///
/// Errors: `xyz` and `labels` of different lengths, a non-positive or non-finite `voxel`, or a
/// non-finite coordinate.
pub fn voxel_collapse(xyz: &[[f32; 3]], labels: &[u32], voxel: f64) -> Result<Vec<u32>> {
    if xyz.len() != labels.len() {
        return Err(Error::invalid(format!(
            "voxel_collapse: {} points but {} labels",
            xyz.len(),
            labels.len()
        )));
    }
    if voxel.is_nan() || voxel <= 0.0 || !voxel.is_finite() {
        return Err(Error::invalid(format!(
            "voxel_collapse: voxel size must be positive and finite, got {voxel}"
        )));
    }
    crate::normals::check_finite(xyz, "voxel_collapse: xyz")?;
    let mut first: HashMap<[i64; 3], u32> = HashMap::with_capacity(xyz.len() / 2 + 1);
    Ok(xyz
        .iter()
        .zip(labels)
        .map(|(p, &l)| {
            let key = p.map(|c| (c as f64 / voxel).floor() as i64);
            *first.entry(key).or_insert(l)
        })
        .collect())
}
