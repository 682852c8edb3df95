//! Conversions between the `foundobj.v1` messages and the scoring core's types.

use foundobj_core::cutcost::{BankSnapshot, CutCostVariant, StoreBank, StoreMask};
use foundobj_core::neighbours::{NeighbourParams, superpoint_graphs};
use foundobj_core::{Csr, Features, Scene};
pub use foundobj_proto::arrays::{f32_bytes, u32_bytes};
use foundobj_proto::arrays::{f32_values, u32_values};
use foundobj_proto::v1 as pb;

use crate::error::{Error, Result};
use foundobj_scoring::{Candidate, Gate, SceneBank, SceneInfo, ScoreResult};
pub use foundobj_trajectory::timing::{score_timing, score_timing_back};

/// A scene info message.
pub fn scene_info(info: &SceneInfo) -> pb::SceneInfo {
    pb::SceneInfo {
        scene_id: info.scene_id.clone(),
        num_points: info.num_points as u64,
        num_superpoints: info.num_superpoints as u32,
        num_possible: info.num_possible as u32,
        feature_dim: info.feature_dim as u32,
        num_edges: info.num_edges as u64,
        bank_len: info.bank_len as u32,
        source: info.source.as_str().to_string(),
    }
}

/// Candidates of a score request.
pub fn candidates(request: &pb::ScoreRequest) -> Vec<Candidate> {
    request
        .candidates
        .iter()
        .map(|c| Candidate {
            scene: c.scene_id.clone(),
            superpoints: c.superpoints.clone(),
        })
        .collect()
}

/// The banks a score request brings.
pub fn scene_banks(request: &pb::ScoreRequest) -> Vec<SceneBank> {
    request.banks.iter().map(scene_bank_back).collect()
}

/// A brought bank as its message.
pub fn scene_bank(b: &SceneBank) -> pb::SceneBank {
    pb::SceneBank {
        scene_id: b.scene.clone(),
        masks: b
            .bank
            .masks
            .iter()
            .map(|m| pb::BankEntry {
                superpoints: m.region.clone(),
                cost: 0.0,
                score: m.score,
            })
            .collect(),
        store_masks: b.bank.store_masks as u32,
    }
}

/// A brought bank from its message.
pub fn scene_bank_back(b: &pb::SceneBank) -> SceneBank {
    SceneBank {
        scene: b.scene_id.clone(),
        bank: StoreBank {
            masks: b
                .masks
                .iter()
                .map(|m| StoreMask {
                    region: m.superpoints.clone(),
                    score: m.score,
                })
                .collect(),
            store_masks: b.store_masks as usize,
        },
    }
}

fn gate(g: Option<Gate>) -> pb::Gate {
    match g {
        None => pb::Gate::None,
        Some(Gate::TooFewVoxels) => pb::Gate::TooFewVoxels,
        Some(Gate::TooManyVoxels) => pb::Gate::TooManyVoxels,
        Some(Gate::TooFewSuperpoints) => pb::Gate::TooFewSuperpoints,
        Some(Gate::ExtentXyTooSmall) => pb::Gate::ExtentXyTooSmall,
        Some(Gate::ExtentXyTooLarge) => pb::Gate::ExtentXyTooLarge,
        Some(Gate::ExtentZTooLarge) => pb::Gate::ExtentZTooLarge,
    }
}

fn gate_back(g: pb::Gate) -> Option<Gate> {
    match g {
        pb::Gate::None => None,
        pb::Gate::TooFewVoxels => Some(Gate::TooFewVoxels),
        pb::Gate::TooManyVoxels => Some(Gate::TooManyVoxels),
        pb::Gate::TooFewSuperpoints => Some(Gate::TooFewSuperpoints),
        pb::Gate::ExtentXyTooSmall => Some(Gate::ExtentXyTooSmall),
        pb::Gate::ExtentXyTooLarge => Some(Gate::ExtentXyTooLarge),
        pb::Gate::ExtentZTooLarge => Some(Gate::ExtentZTooLarge),
    }
}

/// A candidate result message.
pub fn result(r: &ScoreResult) -> pb::CandidateResult {
    let e = &r.evidence;
    pb::CandidateResult {
        reward: r.reward,
        success: r.success,
        success_at_default: r.success_at_default,
        evidence: Some(pb::Evidence {
            eligibility: Some(pb::Eligibility {
                eligible: e.eligibility.eligible,
                failed_gate: gate(e.eligibility.failed_gate) as i32,
                voxels: e.eligibility.voxels,
                possible_superpoints: e.eligibility.possible_superpoints,
                extent_xy: e.eligibility.extent_xy,
                extent_z: e.eligibility.extent_z,
                center_field_eligible: e.eligibility.center_field_eligible,
            }),
            geometric: e.geometric.as_ref().map(|g| pb::GeometricEvidence {
                pass: g.pass,
                dominant_fraction: g.dominant_fraction,
                clusters: g.clusters,
                points: g.points,
                skipped: g.skipped.clone().unwrap_or_default(),
                moved_share: g.moved_share,
            }),
            semantic: e.semantic.as_ref().map(|s| pb::SemanticEvidence {
                pass: s.pass,
                cost: s.cost,
                threshold: s.threshold,
                bank_rank: s.bank_rank.map_or(0, |r| r as u32),
                bank_len: s.bank_len as u32,
                degenerate: s.degenerate,
                pass_at_default: s.pass_at_default,
            }),
        }),
    }
}

/// A candidate result message back into the core's type (the client side).
pub fn result_back(r: &pb::CandidateResult) -> ScoreResult {
    use foundobj_scoring::{Eligibility, Evidence, GeometricEvidence, SemanticEvidence};
    let e = r.evidence.clone().unwrap_or_default();
    let el = e.eligibility.unwrap_or_default();
    ScoreResult {
        reward: r.reward,
        success: r.success,
        success_at_default: r.success_at_default,
        evidence: Evidence {
            eligibility: Eligibility {
                eligible: el.eligible,
                failed_gate: gate_back(el.failed_gate()),
                voxels: el.voxels,
                possible_superpoints: el.possible_superpoints,
                extent_xy: el.extent_xy,
                extent_z: el.extent_z,
                center_field_eligible: el.center_field_eligible,
            },
            geometric: e.geometric.map(|g| GeometricEvidence {
                pass: g.pass,
                dominant_fraction: g.dominant_fraction,
                clusters: g.clusters,
                points: g.points,
                skipped: (!g.skipped.is_empty()).then_some(g.skipped),
                moved_share: g.moved_share,
            }),
            semantic: e.semantic.map(|s| SemanticEvidence {
                pass: s.pass,
                cost: s.cost,
                threshold: s.threshold,
                bank_rank: (s.bank_rank > 0).then_some(s.bank_rank as usize),
                bank_len: s.bank_len as usize,
                degenerate: s.degenerate,
                pass_at_default: s.pass_at_default,
            }),
        },
    }
}

/// A bank message.
pub fn bank(scene_id: &str, snapshot: &BankSnapshot, threshold: f64) -> pb::GetBankResponse {
    pb::GetBankResponse {
        scene_id: scene_id.to_string(),
        variant: match snapshot.config.variant {
            CutCostVariant::Official => "official",
            CutCostVariant::Paper => "paper",
        }
        .into(),
        bank_capacity: snapshot.config.bank_size as u32,
        threshold,
        entries: snapshot
            .entries
            .iter()
            .map(|e| pb::BankEntry {
                superpoints: e.region.clone(),
                cost: e.cost,
                score: e.score,
            })
            .collect(),
    }
}

fn le_f32(field: &str, bytes: &[u8]) -> Result<Vec<f32>> {
    f32_values(bytes).ok_or_else(|| {
        Error::invalid(format!(
            "inline scene: `{field}` has {} bytes, not a whole number of f32 values",
            bytes.len()
        ))
    })
}

fn le_u32(field: &str, bytes: &[u8]) -> Result<Vec<u32>> {
    u32_values(bytes).ok_or_else(|| {
        Error::invalid(format!(
            "inline scene: `{field}` has {} bytes, not a whole number of u32 values",
            bytes.len()
        ))
    })
}

/// The inline form of a scene (the client side of an upload).
pub fn scene_data(scene: &Scene) -> pb::SceneData {
    let (feature_dim, features) = match &scene.sp_feature {
        Some(f) => (f.dim as u32, f32_bytes(f.data.iter().copied())),
        None => (0, Vec::new()),
    };
    pb::SceneData {
        xyz: f32_bytes(scene.xyz.iter().flatten().copied()).into(),
        superpoint: u32_bytes(scene.superpoint.iter().copied()).into(),
        feature_dim,
        features: features.into(),
        adj_offset: u32_bytes(scene.adjacency.offset.iter().copied()).into(),
        adj_id: u32_bytes(scene.adjacency.id.iter().copied()).into(),
        rgb: scene
            .rgb
            .iter()
            .flatten()
            .copied()
            .collect::<Vec<u8>>()
            .into(),
    }
}

/// Decodes an uploaded scene and checks it: whole arrays, consistent lengths, finite values
/// (the scene's own validation names the array and the row), features of `expected_dim`
/// columns when the server's dataset fixes one. Missing adjacency is computed from the points.
pub fn scene_from_data(
    id: &str,
    data: &pb::SceneData,
    expected_dim: Option<usize>,
) -> Result<Scene> {
    let xyz_flat = le_f32("xyz", &data.xyz)?;
    if !xyz_flat.len().is_multiple_of(3) {
        return Err(Error::invalid(format!(
            "inline scene: `xyz` holds {} values, not N×3",
            xyz_flat.len()
        )));
    }
    let xyz: Vec<[f32; 3]> = xyz_flat
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let n = xyz.len();
    if let Some(i) = xyz.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(Error::invalid(format!(
            "inline scene {id:?}: point {i} has a non-finite coordinate {:?}",
            xyz[i]
        )));
    }
    let superpoint = le_u32("superpoint", &data.superpoint)?;
    if superpoint.len() != n {
        return Err(Error::invalid(format!(
            "inline scene {id:?}: {} superpoint ids for {n} points",
            superpoint.len()
        )));
    }
    let k = superpoint.iter().max().map_or(0, |&m| m as usize + 1);
    // Ids must be 0..K with every one used, so K ≤ N. Checked before anything is sized by K:
    // one id near u32::MAX would otherwise make the server allocate gigabytes.
    if k > n {
        return Err(Error::invalid(format!(
            "inline scene {id:?}: superpoint id {} with {n} points (ids must be 0..K, every one used, so K ≤ {n})",
            k - 1
        )));
    }
    let dim = data.feature_dim as usize;
    let sp_feature = if dim == 0 {
        if !data.features.is_empty() {
            return Err(Error::invalid(format!(
                "inline scene {id:?}: features given but feature_dim is 0"
            )));
        }
        None
    } else {
        if let Some(expected) = expected_dim
            && expected != dim
        {
            return Err(Error::invalid(format!(
                "inline scene {id:?}: feature dimension mismatch: {dim}, the server's dataset uses {expected}"
            )));
        }
        let values = le_f32("features", &data.features)?;
        if values.len() != k * dim {
            return Err(Error::invalid(format!(
                "inline scene {id:?}: feature dimension mismatch: {} values are not {k} superpoints × {dim}",
                values.len()
            )));
        }
        Some(Features::new(k, dim, values)?)
    };
    let rgb = if data.rgb.is_empty() {
        vec![[128, 128, 128]; n]
    } else if data.rgb.len() == 3 * n {
        data.rgb
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect()
    } else {
        return Err(Error::invalid(format!(
            "inline scene {id:?}: `rgb` has {} bytes for {n} points (need 3 per point or none)",
            data.rgb.len()
        )));
    };
    let adjacency = if data.adj_offset.is_empty() && data.adj_id.is_empty() {
        superpoint_graphs(&xyz, &superpoint, k, &NeighbourParams::default())?.adjacency
    } else {
        Csr {
            offset: le_u32("adj_offset", &data.adj_offset)?,
            id: le_u32("adj_id", &data.adj_id)?,
        }
    };
    let scene = Scene {
        name: id.to_string(),
        normal: vec![[0.0, 0.0, 0.0]; n],
        xyz,
        rgb,
        superpoint,
        sp_feature,
        // The reward server never reads contact neighbours; one empty row per superpoint.
        neighbours: Csr {
            offset: vec![0; k + 1],
            id: Vec::new(),
        },
        adjacency,
        faces: None,
    };
    scene.validate(std::path::Path::new(id))?;
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_gate_is_spelt_as_the_proto_enum_on_every_surface() {
        for g in [
            Gate::TooFewVoxels,
            Gate::TooManyVoxels,
            Gate::TooFewSuperpoints,
            Gate::ExtentXyTooSmall,
            Gate::ExtentXyTooLarge,
            Gate::ExtentZTooLarge,
        ] {
            assert_eq!(g.to_string(), gate(Some(g)).as_str_name());
            assert_eq!(gate_back(gate(Some(g))), Some(g));
            assert_eq!(
                serde_json::to_string(&g).unwrap(),
                format!("\"{}\"", g.name().to_lowercase())
            );
        }
    }

    fn one_point(superpoint: u32) -> pb::SceneData {
        pb::SceneData {
            xyz: f32_bytes([0.0, 0.0, 0.0]).into(),
            superpoint: u32_bytes([superpoint]).into(),
            ..Default::default()
        }
    }

    #[test]
    fn a_result_survives_the_message_round_trip_with_all_its_evidence() {
        use foundobj_scoring::{Eligibility, Evidence, GeometricEvidence, SemanticEvidence};
        let r = ScoreResult {
            reward: 10.0,
            success: true,
            success_at_default: false,
            evidence: Evidence {
                eligibility: Eligibility {
                    eligible: true,
                    failed_gate: None,
                    voxels: 812,
                    possible_superpoints: 9,
                    extent_xy: 0.8,
                    extent_z: 0.6,
                    center_field_eligible: true,
                },
                geometric: Some(GeometricEvidence {
                    pass: true,
                    dominant_fraction: 0.71,
                    clusters: 1,
                    points: 812,
                    skipped: None,
                    moved_share: 0.93,
                }),
                semantic: Some(SemanticEvidence {
                    pass: false,
                    cost: 0.25,
                    threshold: 0.2,
                    bank_rank: Some(3),
                    bank_len: 20,
                    degenerate: false,
                    pass_at_default: true,
                }),
            },
        };
        assert_eq!(result_back(&result(&r)), r);
    }

    #[test]
    fn a_single_point_scene_is_accepted() {
        let scene = scene_from_data("s", &one_point(0), None).unwrap();
        assert_eq!(scene.num_superpoints(), 1);
    }

    /// Found by the `reward_request` fuzz target: a 4-point upload with superpoint id 2²⁸ + 1
    /// made the server size the scene's superpoint graphs by that id (6 GiB) before any check
    /// refused it.
    #[test]
    fn an_upload_with_a_huge_superpoint_id_is_refused_before_allocating() {
        for id in [1, 1 << 28, u32::MAX] {
            let err = scene_from_data("s", &one_point(id), None).unwrap_err();
            assert!(matches!(err, Error::InvalidArgument(_)), "{err}");
            assert!(
                err.to_string()
                    .contains(&format!("superpoint id {id} with 1 points")),
                "{err}"
            );
        }
    }
}
