//! What the scoring core keeps per loaded scene: the voxels of every superpoint, the possible
//! flags, the semantic affinity graph and the cost bank.

use std::sync::Mutex;

use foundobj_core::Scene;
use foundobj_core::cutcost::{AffinityGraph, CostBank};
use foundobj_core::neighbours::{ADJACENCY_RADIUS, NeighbourParams, distance_adjacency};
use foundobj_core::superpoint_stats::SuperpointStats;
use serde::{Deserialize, Serialize};

use crate::config::ScoringConfig;
use crate::error::Result;

/// Where a loaded scene came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneSource {
    /// Read from the server's dataset.
    Dataset,
    /// Uploaded inline.
    Inline,
    /// Handed to [`super::ScoringCore::load_scene`] by an in-process caller.
    Memory,
}

impl SceneSource {
    /// Lowercase name, as `SceneInfo.source` carries it.
    pub fn as_str(self) -> &'static str {
        match self {
            SceneSource::Dataset => "dataset",
            SceneSource::Inline => "inline",
            SceneSource::Memory => "memory",
        }
    }
}

/// A summary of one loaded scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneInfo {
    /// Scene id.
    pub scene_id: String,
    /// Points.
    pub num_points: usize,
    /// Superpoints `K`.
    pub num_superpoints: usize,
    /// Superpoints passing the possible filter.
    pub num_possible: usize,
    /// Semantic feature dimension; 0 without features.
    pub feature_dim: usize,
    /// Undirected edges of the affinity graph (0 without features).
    pub num_edges: usize,
    /// Masks in the bank now.
    pub bank_len: usize,
    /// Where it came from.
    pub source: SceneSource,
}

/// One loaded scene.
#[derive(Debug)]
pub(crate) struct LoadedScene {
    pub name: String,
    /// Unique per build in this process: what the geometric cache keys a scene by, so that a
    /// scene replaced under the same id never answers from the old one's entries.
    pub generation: u64,
    pub num_points: usize,
    pub possible: Vec<bool>,
    /// Voxels of superpoint `k`: `voxel_coords[voxel_offset[k]..voxel_offset[k + 1]]`, integer
    /// grid coordinates after shifting the scene's minimum to 0.
    pub voxel_offset: Vec<u32>,
    pub voxel_coords: Vec<[i32; 3]>,
    pub feature_dim: usize,
    pub graph: Option<AffinityGraph>,
    pub bank: CostBank,
    /// Held while a candidate is judged and recorded, so that bank updates are atomic.
    pub bank_lock: Mutex<()>,
    pub source: SceneSource,
}

impl LoadedScene {
    /// Validates `scene` (naming `scene.name` in errors) and derives everything scoring needs.
    pub fn build(scene: &Scene, config: &ScoringConfig, source: SceneSource) -> Result<Self> {
        scene.validate(std::path::Path::new(&scene.name))?;
        let voxel = config.eligibility.voxel;
        let stats = SuperpointStats::compute(scene, voxel);
        let possible = stats.possible(&config.eligibility.possible);
        let k = scene.num_superpoints();
        let mut min = [f32::INFINITY; 3];
        for p in &scene.xyz {
            for a in 0..3 {
                min[a] = min[a].min(p[a]);
            }
        }
        let mut voxel_offset = vec![0u32; k + 1];
        for &r in &stats.representatives {
            voxel_offset[scene.superpoint[r as usize] as usize + 1] += 1;
        }
        for i in 0..k {
            voxel_offset[i + 1] += voxel_offset[i];
        }
        let mut fill = voxel_offset.clone();
        let mut voxel_coords = vec![[0i32; 3]; stats.representatives.len()];
        for &r in &stats.representatives {
            let p = scene.xyz[r as usize];
            let s = scene.superpoint[r as usize] as usize;
            voxel_coords[fill[s] as usize] =
                std::array::from_fn(|a| ((p[a] - min[a]) / voxel).floor() as i32);
            fill[s] += 1;
        }
        let (graph, feature_dim) = match &scene.sp_feature {
            Some(features) => {
                let radius = config.cut_cost.effective_adjacency_radius();
                // The prepared scene carries the 0.05 m adjacency; another radius (the paper
                // variant's 0.1 m) is computed from the points.
                let computed = (radius != ADJACENCY_RADIUS)
                    .then(|| {
                        distance_adjacency(
                            &scene.xyz,
                            &scene.superpoint,
                            k,
                            radius,
                            NeighbourParams::default().boundary_knn,
                        )
                    })
                    .transpose()?;
                let adjacency = computed.as_ref().unwrap_or(&scene.adjacency);
                (
                    Some(AffinityGraph::build(
                        features,
                        adjacency,
                        &possible,
                        &config.cut_cost,
                    )?),
                    features.dim,
                )
            }
            None => (None, 0),
        };
        static GENERATION: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        Ok(LoadedScene {
            name: scene.name.clone(),
            generation: GENERATION.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
            num_points: scene.num_points(),
            possible,
            voxel_offset,
            voxel_coords,
            feature_dim,
            graph,
            bank: CostBank::new(config.cut_cost.clone())?,
            bank_lock: Mutex::new(()),
            source,
        })
    }

    /// Number of superpoints.
    pub fn num_superpoints(&self) -> usize {
        self.possible.len()
    }

    /// Voxels of superpoint `k`.
    pub fn voxels(&self, k: u32) -> &[[i32; 3]] {
        let k = k as usize;
        &self.voxel_coords[self.voxel_offset[k] as usize..self.voxel_offset[k + 1] as usize]
    }

    /// The summary.
    pub fn info(&self) -> SceneInfo {
        SceneInfo {
            scene_id: self.name.clone(),
            num_points: self.num_points,
            num_superpoints: self.num_superpoints(),
            num_possible: self.possible.iter().filter(|&&p| p).count(),
            feature_dim: self.feature_dim,
            num_edges: self.graph.as_ref().map_or(0, AffinityGraph::num_edges),
            bank_len: self.bank.len(),
            source: self.source,
        }
    }
}
