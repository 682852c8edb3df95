//! Per-batch scene preparation (REFERENCE §1.7, §2.2): the augmented 2 cm voxel grid, every
//! superpoint's size, height and centroid on it, the label-free "possible" filter, the
//! possible contact neighbours, and the backbone's input tensors.

use std::collections::HashMap;

use foundobj_core::Scene;
use foundobj_core::csr::Csr;
use foundobj_core::superpoint_stats::{PossibleFilter, SuperpointStats};
use foundobj_models::backbone::{BackboneInput, INPUT_CHANNELS};
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Device, Tensor};

use crate::augment::{AugmentConfig, Augmentation};
use crate::{AgentError, Result};

/// How scenes are prepared; defaults are the reference's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrepareConfig {
    /// Voxel edge, metres (0.02).
    pub voxel: f32,
    /// The "possible superpoint" filter (0.2 / 1.8 m, 10 / 10 voxels).
    pub filter: PossibleFilter,
    /// Colour mean (fractions of 255) subtracted before dividing by `colour_std`
    /// (Mask3D's ScanNet statistics).
    pub colour_mean: [f32; 3],
    /// Colour standard deviation (fractions of 255).
    pub colour_std: [f32; 3],
    /// Voxels per superpoint fed to the backbone (a seeded random subset when a superpoint
    /// has more; 0 = all). Sizes, heights and centroids always use every voxel.
    pub max_voxels_per_superpoint: usize,
    /// The augmentation.
    pub augment: AugmentConfig,
}

impl Default for PrepareConfig {
    fn default() -> Self {
        PrepareConfig {
            voxel: 0.02,
            filter: PossibleFilter::agent(),
            colour_mean: [0.477_931_26, 0.430_325_75, 0.374_959_9],
            colour_std: [0.283_447_55, 0.275_661_6, 0.270_189_7],
            max_voxels_per_superpoint: 64,
            augment: AugmentConfig::default(),
        }
    }
}

/// One scene prepared for a rollout and for the backbone.
#[derive(Debug, Clone)]
pub struct PreparedScene {
    /// Scene id.
    pub name: String,
    /// The seed the augmentation and the voxel subsample were drawn from.
    pub seed: u64,
    /// The augmentation drawn from `seed`.
    pub augmentation: Augmentation,
    /// Voxels of every superpoint.
    pub sp_voxels: Vec<u32>,
    /// Mean voxel height of every superpoint (after the min-shift), metres.
    pub sp_height: Vec<f32>,
    /// Mean voxel position of every superpoint (augmented, min-shifted), metres.
    pub sp_centroid: Vec<[f32; 3]>,
    /// Whether every superpoint passes the possible filter.
    pub possible: Vec<bool>,
    /// Contact neighbours of every superpoint, restricted to possible superpoints.
    pub possible_neighbours: Csr,
    /// What the backbone reads (`None` for a scene prepared for rollouts only).
    backbone: Option<BackboneVoxels>,
}

/// The backbone's share of a prepared scene.
#[derive(Debug, Clone)]
struct BackboneVoxels {
    /// Input rows: `INPUT_CHANNELS` floats per kept voxel.
    features: Vec<f32>,
    /// Superpoint of every kept voxel.
    superpoint: Vec<i64>,
    /// Directed contact edges (src, dst) over all superpoints, both directions.
    edges: (Vec<i64>, Vec<i64>),
}

impl PreparedScene {
    /// Prepares `scene` with the augmentation and voxel subsample drawn from `seed`.
    pub fn new(scene: &Scene, seed: u64, config: &PrepareConfig) -> Result<Self> {
        Self::build(scene, seed, config, true)
    }

    /// [`PreparedScene::new`] without the backbone's input (its voxel features and edges):
    /// what a rollout reads, the same superpoint statistics and graph, for an actor whose
    /// features come with the task. The backbone's draws use a stream of their own, so
    /// nothing here differs from the full preparation.
    pub fn for_rollout(scene: &Scene, seed: u64, config: &PrepareConfig) -> Result<Self> {
        Self::build(scene, seed, config, false)
    }

    /// [`PreparedScene::for_rollout`] from the superpoint statistics the learner's
    /// preparation measured (voxels per superpoint and their mean positions, as a task brings
    /// them): the augmented voxel grid is not rebuilt, and the result is the same.
    pub fn from_stats(
        scene: &Scene,
        seed: u64,
        config: &PrepareConfig,
        sp_voxels: Vec<u32>,
        sp_centroid: Vec<[f32; 3]>,
    ) -> Result<Self> {
        let k = scene.num_superpoints();
        if sp_voxels.len() != k || sp_centroid.len() != k {
            return Err(AgentError::Scene(format!(
                "scene {}: statistics of {} / {} superpoints for a scene of {k}",
                scene.name,
                sp_voxels.len(),
                sp_centroid.len()
            )));
        }
        if sp_centroid.iter().flatten().any(|v| !v.is_finite()) {
            return Err(AgentError::Scene(format!(
                "scene {}: a superpoint centroid is not finite",
                scene.name
            )));
        }
        let (sp_height, possible, possible_neighbours) =
            superpoint_graph(scene, config, &sp_voxels, &sp_centroid);
        Ok(PreparedScene {
            name: scene.name.clone(),
            seed,
            augmentation: Augmentation::from_seed(seed, &config.augment),
            sp_voxels,
            sp_height,
            sp_centroid,
            possible,
            possible_neighbours,
            backbone: None,
        })
    }

    fn build(scene: &Scene, seed: u64, config: &PrepareConfig, backbone: bool) -> Result<Self> {
        let k = scene.num_superpoints();
        if scene.xyz.is_empty() || k == 0 {
            return Err(AgentError::Scene(format!(
                "scene {}: no points or no superpoints",
                scene.name
            )));
        }
        if config.voxel.is_nan() || config.voxel <= 0.0 {
            return Err(AgentError::Scene(format!(
                "prepare: voxel edge {} must be positive",
                config.voxel
            )));
        }
        let augmentation = Augmentation::from_seed(seed, &config.augment);
        let moved: Vec<[f32; 3]> = scene.xyz.iter().map(|&p| augmentation.apply(p)).collect();
        let mut min = [f32::INFINITY; 3];
        for p in &moved {
            for a in 0..3 {
                min[a] = min[a].min(p[a]);
            }
        }
        let shifted: Vec<[f32; 3]> = moved
            .iter()
            .map(|p| [p[0] - min[0], p[1] - min[1], p[2] - min[2]])
            .collect();
        let mut seen: HashMap<[i32; 3], ()> = HashMap::with_capacity(shifted.len());
        let mut representatives = Vec::new();
        for (i, p) in shifted.iter().enumerate() {
            let key: [i32; 3] = std::array::from_fn(|a| (p[a] / config.voxel).floor() as i32);
            if seen.insert(key, ()).is_none() {
                representatives.push(i as u32);
            }
        }
        let mut sp_voxels = vec![0u32; k];
        let mut sums = vec![[0f64; 3]; k];
        for &r in &representatives {
            let s = scene.superpoint[r as usize] as usize;
            sp_voxels[s] += 1;
            for a in 0..3 {
                sums[s][a] += shifted[r as usize][a] as f64;
            }
        }
        let sp_centroid: Vec<[f32; 3]> = sums
            .iter()
            .zip(&sp_voxels)
            .map(|(s, &n)| std::array::from_fn(|a| (s[a] / n.max(1) as f64) as f32))
            .collect();
        let (sp_height, possible, possible_neighbours) =
            superpoint_graph(scene, config, &sp_voxels, &sp_centroid);
        let backbone = backbone.then(|| {
            backbone_voxels(
                scene,
                seed,
                config,
                &augmentation,
                &shifted,
                &representatives,
                &sp_centroid,
            )
        });
        Ok(PreparedScene {
            name: scene.name.clone(),
            seed,
            augmentation,
            sp_voxels,
            sp_height,
            sp_centroid,
            possible,
            possible_neighbours,
            backbone,
        })
    }

    /// Superpoints `K`.
    pub fn num_superpoints(&self) -> usize {
        self.sp_voxels.len()
    }

    /// Indices of the possible superpoints.
    pub fn possible_ids(&self) -> Vec<u32> {
        (0..self.num_superpoints() as u32)
            .filter(|&k| self.possible[k as usize])
            .collect()
    }

    /// Possible superpoints whose centroid lies within `radius` of `anchor`'s (the anchor
    /// included when it is possible).
    pub fn environment(&self, anchor: u32, radius: f32) -> Vec<u32> {
        let c = self.sp_centroid[anchor as usize];
        let r2 = radius * radius;
        (0..self.num_superpoints() as u32)
            .filter(|&k| {
                let p = self.sp_centroid[k as usize];
                self.possible[k as usize]
                    && (p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2) + (p[2] - c[2]).powi(2) <= r2
            })
            .collect()
    }

    /// The frontier of `region` (sorted, distinct): possible contact neighbours of its
    /// superpoints that are not in it.
    pub fn frontier(&self, region: &[u32]) -> Vec<u32> {
        let mut out: Vec<u32> = region
            .iter()
            .flat_map(|&s| self.possible_neighbours.row(s as usize).iter().copied())
            .filter(|s| region.binary_search(s).is_err())
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// Voxels the backbone reads (0 for a scene prepared for rollouts only).
    pub fn num_backbone_voxels(&self) -> usize {
        self.backbone.as_ref().map_or(0, |b| b.superpoint.len())
    }

    /// The backbone's input tensors on `device`; an error for a scene prepared with
    /// [`PreparedScene::for_rollout`].
    pub fn backbone_input(&self, device: Device) -> Result<BackboneInput> {
        let b = self.backbone.as_ref().ok_or_else(|| {
            AgentError::Scene(format!(
                "scene {}: prepared for rollouts only, it has no backbone input",
                self.name
            ))
        })?;
        let v = b.superpoint.len() as i64;
        Ok(BackboneInput {
            voxel_features: Tensor::from_slice(&b.features)
                .view([v, INPUT_CHANNELS])
                .to_device(device),
            voxel_superpoint: Tensor::from_slice(&b.superpoint).to_device(device),
            num_superpoints: self.num_superpoints() as i64,
            edge_src: Tensor::from_slice(&b.edges.0).to_device(device),
            edge_dst: Tensor::from_slice(&b.edges.1).to_device(device),
        })
    }

    /// Voxel-weighted weights `[|region|]` for the region token (REFERENCE §2.4: the mean of
    /// the voxel features over the region, here the voxel-count-weighted mean of its
    /// superpoint features).
    pub fn region_weights(&self, region: &[u32]) -> Vec<f32> {
        let total: u32 = region.iter().map(|&s| self.sp_voxels[s as usize]).sum();
        region
            .iter()
            .map(|&s| {
                if total == 0 {
                    1.0 / region.len() as f32
                } else {
                    self.sp_voxels[s as usize] as f32 / total as f32
                }
            })
            .collect()
    }
}

/// Heights, the possible filter and the possible superpoints' contact graph from the
/// superpoint statistics.
fn superpoint_graph(
    scene: &Scene,
    config: &PrepareConfig,
    sp_voxels: &[u32],
    sp_centroid: &[[f32; 3]],
) -> (Vec<f32>, Vec<bool>, Csr) {
    let sp_height: Vec<f32> = sp_centroid.iter().map(|c| c[2]).collect();
    // The filter reads the sizes and heights only.
    let stats = SuperpointStats {
        voxel: config.voxel,
        voxels: sp_voxels.to_vec(),
        height: sp_height.clone(),
        representatives: Vec::new(),
    };
    let possible = stats.possible(&config.filter);
    let rows: Vec<Vec<u32>> = (0..sp_voxels.len())
        .map(|i| {
            let mut row: Vec<u32> = scene
                .neighbours
                .row(i)
                .iter()
                .copied()
                .filter(|&j| j as usize != i && possible[j as usize])
                .collect();
            row.sort_unstable();
            row.dedup();
            row
        })
        .collect();
    (sp_height, possible, Csr::from_rows(&rows))
}

/// The backbone's voxels of a scene: per superpoint a seeded subset of at most
/// `max_voxels_per_superpoint` representatives, their input rows, and the contact edges.
fn backbone_voxels(
    scene: &Scene,
    seed: u64,
    config: &PrepareConfig,
    augmentation: &Augmentation,
    shifted: &[[f32; 3]],
    representatives: &[u32],
    sp_centroid: &[[f32; 3]],
) -> BackboneVoxels {
    let k = scene.num_superpoints();
    let mut pairs: Vec<(i64, i64)> = Vec::new();
    for i in 0..k {
        for &j in scene.neighbours.row(i) {
            if j as usize != i {
                pairs.push((j as i64, i as i64));
                pairs.push((i as i64, j as i64));
            }
        }
    }
    pairs.sort_unstable();
    pairs.dedup();
    let edges = pairs.into_iter().unzip();

    // The backbone's voxels: per superpoint a seeded subset of at most
    // max_voxels_per_superpoint representatives.
    let mut by_sp: Vec<Vec<u32>> = vec![Vec::new(); k];
    for &r in representatives {
        by_sp[scene.superpoint[r as usize] as usize].push(r);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_b0ba_u64);
    let cap = config.max_voxels_per_superpoint;
    let mut voxel_features = Vec::new();
    let mut voxel_superpoint = Vec::new();
    for (s, members) in by_sp.iter().enumerate() {
        let chosen: Vec<u32> = if cap > 0 && members.len() > cap {
            let mut idx = sample(&mut rng, members.len(), cap).into_vec();
            idx.sort_unstable();
            idx.into_iter().map(|i| members[i]).collect()
        } else {
            members.clone()
        };
        for r in chosen {
            let r = r as usize;
            let rgb = scene.rgb[r];
            for ((&c, &mean), &std) in rgb.iter().zip(&config.colour_mean).zip(&config.colour_std) {
                voxel_features.push((c as f32 / 255.0 - mean) / std);
            }
            voxel_features.extend_from_slice(&shifted[r]);
            voxel_features.extend_from_slice(&augmentation.apply_normal(scene.normal[r]));
            for a in 0..3 {
                voxel_features.push(shifted[r][a] - sp_centroid[s][a]);
            }
            voxel_superpoint.push(s as i64);
        }
    }
    BackboneVoxels {
        features: voxel_features,
        superpoint: voxel_superpoint,
        edges,
    }
}
