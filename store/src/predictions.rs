//! The store's masks as predictions (vertex lists per mask), for export and evaluation.

use foundobj_core::Scene;
use foundobj_core::baseline::AGNOSTIC_LABEL;
use foundobj_core::csr::Csr;
use foundobj_core::eval::{PredInstance, ScenePred};

use crate::pseudo::PseudoStore;

/// Which masks to turn into predictions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MaskSet {
    /// The agent's masks and the NCut masks (the training targets of the reference).
    AgentAndNcut,
    /// The agent's masks only.
    Agent,
}

/// A mask of superpoints as a class-agnostic prediction: the vertices of its superpoints
/// (`members`, [`Scene::superpoint_members`]), ascending; ids outside the scene are ignored.
pub fn instance(members: &Csr, superpoints: &[u32], score: f64) -> PredInstance {
    let mut vertices: Vec<u32> = superpoints
        .iter()
        .filter(|&&s| (s as usize) < members.rows())
        .flat_map(|&s| members.row(s as usize).iter().copied())
        .collect();
    vertices.sort_unstable();
    PredInstance {
        vertices,
        label: AGNOSTIC_LABEL,
        score,
    }
}

/// The masks of `scene` in `store` as class-agnostic predictions: the agent's masks with their
/// scores, then (with [`MaskSet::AgentAndNcut`]) the NCut masks with `ncut_score` plus
/// `10⁻⁶ ×` their point count. NCut masks thus rank above the agent's (as they win the
/// deduplication), and among themselves by size, as `foundobj baseline ncut` scores them,
/// instead of all tying (one tied score would collapse the precision-recall curve to a point).
pub fn scene_predictions(
    store: &PseudoStore,
    scene: &Scene,
    set: MaskSet,
    ncut_score: f64,
) -> ScenePred {
    let members = scene.superpoint_members();
    let to_instance = |superpoints: &[u32], score: f64| instance(&members, superpoints, score);
    let mut instances: Vec<PredInstance> = store
        .masks(&scene.name)
        .iter()
        .map(|m| to_instance(&m.superpoints, m.score))
        .collect();
    if set == MaskSet::AgentAndNcut
        && let Some(ncut) = store.ncut_masks(&scene.name)
    {
        instances.extend(ncut.iter().map(|m| {
            let mut inst = to_instance(&m.superpoints, ncut_score);
            inst.score += inst.vertices.len() as f64 * 1e-6;
            inst
        }));
    }
    ScenePred { instances }
}
