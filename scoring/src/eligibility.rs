//! The eligibility gates shared by both rewards (REFERENCE §3.1).

use serde::{Deserialize, Serialize};

use crate::config::EligibilityConfig;
use crate::scene_state::LoadedScene;

/// A gate of REFERENCE §3.1, in the order they are checked. One spelling per gate on every
/// surface: the proto enum's name (`GATE_TOO_FEW_VOXELS`) in text and over gRPC, the same
/// lower-cased in JSON (`gate_too_few_voxels`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Gate {
    /// Not more than `min_voxels_exclusive` voxels.
    #[serde(rename = "gate_too_few_voxels")]
    TooFewVoxels,
    /// Not fewer than `max_voxels_exclusive` voxels.
    #[serde(rename = "gate_too_many_voxels")]
    TooManyVoxels,
    /// Fewer than `min_superpoints` possible superpoints.
    #[serde(rename = "gate_too_few_superpoints")]
    TooFewSuperpoints,
    /// max(bbox x, bbox y) not above `min_extent_xy_exclusive`.
    #[serde(rename = "gate_extent_xy_too_small")]
    ExtentXyTooSmall,
    /// max(bbox x, bbox y) not below `max_extent_xy_exclusive`.
    #[serde(rename = "gate_extent_xy_too_large")]
    ExtentXyTooLarge,
    /// bbox z not below `max_extent_z_exclusive`.
    #[serde(rename = "gate_extent_z_too_large")]
    ExtentZTooLarge,
}

impl Gate {
    /// The proto enum's name of the gate (`GATE_TOO_FEW_VOXELS`, …).
    pub fn name(self) -> &'static str {
        match self {
            Gate::TooFewVoxels => "GATE_TOO_FEW_VOXELS",
            Gate::TooManyVoxels => "GATE_TOO_MANY_VOXELS",
            Gate::TooFewSuperpoints => "GATE_TOO_FEW_SUPERPOINTS",
            Gate::ExtentXyTooSmall => "GATE_EXTENT_XY_TOO_SMALL",
            Gate::ExtentXyTooLarge => "GATE_EXTENT_XY_TOO_LARGE",
            Gate::ExtentZTooLarge => "GATE_EXTENT_Z_TOO_LARGE",
        }
    }
}

impl std::fmt::Display for Gate {
    /// [`Gate::name`].
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The measured candidate and the gates' verdict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Eligibility {
    /// Whether every gate passed.
    pub eligible: bool,
    /// The first gate that failed.
    pub failed_gate: Option<Gate>,
    /// Voxels of the candidate's possible superpoints.
    pub voxels: u32,
    /// Possible superpoints in the candidate.
    pub possible_superpoints: u32,
    /// max(bbox x, bbox y) of those voxels, metres.
    pub extent_xy: f32,
    /// bbox z of those voxels, metres.
    pub extent_z: f32,
    /// Whether the centre field's extra voxel gate passes too.
    pub center_field_eligible: bool,
}

/// Measures `superpoints` (validated ids) of `scene` and applies the gates. Only possible
/// superpoints count: the reference restricts every mask to them.
pub(crate) fn check(
    scene: &LoadedScene,
    superpoints: &[u32],
    config: &EligibilityConfig,
) -> Eligibility {
    let mut voxels = 0u32;
    let mut possible_superpoints = 0u32;
    let mut lo = [i32::MAX; 3];
    let mut hi = [i32::MIN; 3];
    for &s in superpoints {
        if !scene.possible[s as usize] {
            continue;
        }
        possible_superpoints += 1;
        let vs = scene.voxels(s);
        voxels += vs.len() as u32;
        for v in vs {
            for a in 0..3 {
                lo[a] = lo[a].min(v[a]);
                hi[a] = hi[a].max(v[a]);
            }
        }
    }
    let extent = |a: usize| {
        if voxels == 0 {
            0.0
        } else {
            (hi[a] - lo[a]) as f32 * config.voxel
        }
    };
    let extent_xy = extent(0).max(extent(1));
    let extent_z = extent(2);
    let failed_gate = if voxels <= config.min_voxels_exclusive {
        Some(Gate::TooFewVoxels)
    } else if voxels >= config.max_voxels_exclusive {
        Some(Gate::TooManyVoxels)
    } else if possible_superpoints < config.min_superpoints {
        Some(Gate::TooFewSuperpoints)
    } else if extent_xy <= config.min_extent_xy_exclusive {
        Some(Gate::ExtentXyTooSmall)
    } else if extent_xy >= config.max_extent_xy_exclusive {
        Some(Gate::ExtentXyTooLarge)
    } else if extent_z >= config.max_extent_z_exclusive {
        Some(Gate::ExtentZTooLarge)
    } else {
        None
    };
    let eligible = failed_gate.is_none();
    Eligibility {
        eligible,
        failed_gate,
        voxels,
        possible_superpoints,
        extent_xy,
        extent_z,
        center_field_eligible: eligible && voxels < config.center_field_max_voxels_exclusive,
    }
}

/// Metric coordinates (grid index × voxel) of the candidate's possible voxels: the points
/// the centre field verifies (it normalises them itself).
pub(crate) fn voxel_points(
    scene: &LoadedScene,
    superpoints: &[u32],
    config: &EligibilityConfig,
) -> Vec<[f32; 3]> {
    superpoints
        .iter()
        .filter(|&&s| scene.possible[s as usize])
        .flat_map(|&s| scene.voxels(s))
        .map(|v| std::array::from_fn(|a| v[a] as f32 * config.voxel))
        .collect()
}
