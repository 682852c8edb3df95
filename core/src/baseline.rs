//! The baselines of the quality table: NCut masks on the semantic features (UnScene3D-style)
//! and the trivial floor (every large superpoint is a mask).

use crate::Result;
use crate::eval::{PredInstance, ScenePred};
use crate::ncut::{NcutConfig, ncut_masks};
use crate::scene::Scene;

/// The label written for class-agnostic predictions (FoundObj writes class 1).
pub const AGNOSTIC_LABEL: u32 = 1;

/// Every superpoint with at least `min_points` points is a mask, scored by its size.
pub fn superpoint_masks(scene: &Scene, min_points: usize) -> ScenePred {
    let members = scene.superpoint_members();
    let instances = members
        .iter()
        .filter(|m| m.len() >= min_points)
        .map(|m| PredInstance {
            vertices: m.to_vec(),
            label: AGNOSTIC_LABEL,
            score: m.len() as f64,
        })
        .collect();
    ScenePred { instances }
}

/// NCut masks (REFERENCE §5) as predictions, scored by mask size as FoundObj's
/// `generate_ncut_masks.py` evaluates them.
pub fn ncut_predictions(scene: &Scene, config: &NcutConfig) -> Result<ScenePred> {
    let members = scene.superpoint_members();
    let instances = ncut_masks(scene, config)?
        .into_iter()
        .map(|mask| {
            let mut vertices: Vec<u32> = mask
                .superpoints
                .iter()
                .flat_map(|&k| members.row(k as usize).iter().copied())
                .collect();
            vertices.sort_unstable();
            let score = vertices.len() as f64;
            PredInstance {
                vertices,
                label: AGNOSTIC_LABEL,
                score,
            }
        })
        .collect();
    Ok(ScenePred { instances })
}
