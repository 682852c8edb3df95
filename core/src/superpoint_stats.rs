//! Per-superpoint size and height on the 2 cm training grid, and the label-free "possible
//! superpoint" filter built on them (REFERENCE §2.2 for the agent, §5 for NCut).

use serde::{Deserialize, Serialize};

use crate::scene::Scene;

/// Size (voxels), mean height and bounding box of every superpoint on the voxel grid.
#[derive(Debug, Clone, PartialEq)]
pub struct SuperpointStats {
    /// Voxel edge (metres).
    pub voxel: f32,
    /// Voxels whose representative point lies in superpoint `k`.
    pub voxels: Vec<u32>,
    /// Mean z of those voxels' representative points, after shifting the scene's minimum to 0.
    pub height: Vec<f32>,
    /// Representative point (first point) of every voxel, in point order.
    pub representatives: Vec<u32>,
}

impl SuperpointStats {
    /// Voxelises `scene` with edge `voxel` (floor((xyz − min) / voxel), first point of a voxel
    /// represents it) and measures every superpoint.
    pub fn compute(scene: &Scene, voxel: f32) -> Self {
        let k = scene.num_superpoints();
        let mut min = [f32::INFINITY; 3];
        for p in &scene.xyz {
            for a in 0..3 {
                min[a] = min[a].min(p[a]);
            }
        }
        let mut seen = std::collections::HashSet::with_capacity(scene.xyz.len());
        let mut representatives = Vec::new();
        for (i, p) in scene.xyz.iter().enumerate() {
            let key: [i32; 3] = std::array::from_fn(|a| ((p[a] - min[a]) / voxel).floor() as i32);
            if seen.insert(key) {
                representatives.push(i as u32);
            }
        }
        let mut voxels = vec![0u32; k];
        let mut z_sum = vec![0f64; k];
        for &r in &representatives {
            let s = scene.superpoint[r as usize] as usize;
            voxels[s] += 1;
            z_sum[s] += (scene.xyz[r as usize][2] - min[2]) as f64;
        }
        let height = voxels
            .iter()
            .zip(&z_sum)
            .map(|(&n, &z)| if n > 0 { (z / n as f64) as f32 } else { 0.0 })
            .collect();
        SuperpointStats {
            voxel,
            voxels,
            height,
            representatives,
        }
    }

    /// Which superpoints pass `filter`.
    pub fn possible(&self, filter: &PossibleFilter) -> Vec<bool> {
        self.voxels
            .iter()
            .zip(&self.height)
            .map(|(&size, &h)| {
                let off_band = (h < filter.height_min || h > filter.height_max)
                    && size > filter.band_max_voxels;
                !(off_band || size < filter.min_voxels)
            })
            .collect()
    }
}

/// A superpoint is *not* a possible object part when it lies outside the height band and is
/// large (floors, ceilings, high walls), or when it is tiny.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PossibleFilter {
    /// Lower edge of the height band, metres.
    pub height_min: f32,
    /// Upper edge of the height band, metres.
    pub height_max: f32,
    /// Outside the band, superpoints with more voxels than this are excluded.
    pub band_max_voxels: u32,
    /// Superpoints with fewer voxels than this are excluded.
    pub min_voxels: u32,
}

impl PossibleFilter {
    /// The agent's filter (REFERENCE §2.2): 0.2 / 1.8 m, 10 / 10 voxels.
    pub fn agent() -> Self {
        PossibleFilter {
            height_min: 0.2,
            height_max: 1.8,
            band_max_voxels: 10,
            min_voxels: 10,
        }
    }

    /// NCut's filter (REFERENCE §5): 0.3 / 1.8 m, 300 / 10 voxels.
    pub fn ncut() -> Self {
        PossibleFilter {
            height_min: 0.3,
            height_max: 1.8,
            band_max_voxels: 300,
            min_voxels: 10,
        }
    }
}
