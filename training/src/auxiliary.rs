//! The optional auxiliary pseudo-label loss on the backbone (the role of the official code's
//! joint segmentation loss, REFERENCE §2.7): for every contact edge with at least one end in a
//! stored pseudo mask (agent or NCut), the cosine similarity of the two superpoint features,
//! divided by a temperature, is a logit for "same mask" under a binary cross-entropy.

use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// Settings of the auxiliary loss.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AuxConfig {
    /// Weight of the loss in the total (0 = off, the default).
    pub weight: f64,
    /// Temperature of the cosine logits (0.2).
    pub temperature: f64,
}

impl Default for AuxConfig {
    fn default() -> Self {
        AuxConfig {
            weight: 0.0,
            temperature: 0.2,
        }
    }
}

/// The labelled edges of one scene: `(i, j, same)`.
pub type LabelledEdges = Vec<(u32, u32, bool)>;

/// Labelled contact edges of a scene: `owner[s]` is the mask superpoint `s` belongs to
/// (`None` = background); edges between two background superpoints carry no label.
pub fn labelled_edges(edges: &[(u32, u32)], owner: &[Option<usize>]) -> LabelledEdges {
    edges
        .iter()
        .filter_map(|&(i, j)| match (owner[i as usize], owner[j as usize]) {
            (None, None) => None,
            (a, b) => Some((i, j, a == b)),
        })
        .collect()
}

/// The loss over scenes: mean BCE of `cos(f_i, f_j) / temperature` against `same`.
pub fn edge_loss(features: &[Tensor], edges: &[LabelledEdges], temperature: f64) -> Option<Tensor> {
    let mut logits = Vec::new();
    let mut targets = Vec::new();
    for (f, e) in features.iter().zip(edges) {
        if e.is_empty() {
            continue;
        }
        let device = f.device();
        let i =
            Tensor::from_slice(&e.iter().map(|x| x.0 as i64).collect::<Vec<_>>()).to_device(device);
        let j =
            Tensor::from_slice(&e.iter().map(|x| x.1 as i64).collect::<Vec<_>>()).to_device(device);
        let n = f.shallow_clone() / f.norm_scalaropt_dim(2, [1], true).clamp_min(1e-8);
        let cos =
            (n.index_select(0, &i) * n.index_select(0, &j)).sum_dim_intlist(1, false, Kind::Float);
        logits.push(cos / temperature);
        targets.push(
            Tensor::from_slice(&e.iter().map(|x| x.2 as i32 as f32).collect::<Vec<_>>())
                .to_device(device),
        );
    }
    if logits.is_empty() {
        return None;
    }
    let logits = Tensor::cat(&logits, 0);
    let targets = Tensor::cat(&targets, 0);
    Some(logits.binary_cross_entropy_with_logits::<Tensor>(
        &targets,
        None,
        None,
        tch::Reduction::Mean,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn similar_features_in_one_mask_give_a_small_loss() {
        let owner = [Some(0), Some(0), None, Some(1)];
        let edges = labelled_edges(&[(0, 1), (1, 2), (2, 3), (0, 2)], &owner);
        assert_eq!(
            edges,
            vec![(0, 1, true), (1, 2, false), (2, 3, false), (0, 2, false)]
        );
        let good = Tensor::from_slice(&[1.0f32, 0.0, 1.0, 0.0, -1.0, 0.0, 1.0, 0.0]).view([4, 2]);
        let bad = Tensor::from_slice(&[1.0f32, 0.0, -1.0, 0.0, 1.0, 0.0, 1.0, 0.0]).view([4, 2]);
        let lg = edge_loss(&[good], std::slice::from_ref(&edges), 0.2).unwrap();
        let lb = edge_loss(&[bad], &[edges], 0.2).unwrap();
        assert!(lg.double_value(&[]) < 0.1 && lb.double_value(&[]) > 2.0);
    }
}
