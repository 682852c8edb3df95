//! Turning a mesh or point cloud into a prepared [`Scene`]: normals, superpoints (or the
//! superpoints an importer brings), neighbours and adjacency.

use crate::csr::Csr;
use crate::mesh::Mesh;
use crate::neighbours::{NeighbourParams, SuperpointGraphs, superpoint_graphs};
use crate::normals::{estimate_normals, mesh_vertex_normals};
use crate::scene::{Features, Scene};
use crate::superpoints::{
    SegmentParams, relabel_consecutive, segment_mesh, segment_points, voxel_collapse,
};
use crate::{Error, Result};

/// How `prepare` computes what a scene is missing. Defaults follow the reference pipeline
/// (FoundObj's normal×colour Felzenszwalb at 0.005 / 50, collapsed onto a 2 cm grid).
#[derive(Debug, Clone)]
pub struct PrepareConfig {
    /// Felzenszwalb parameters and edge weight for computed superpoints.
    pub segment: SegmentParams,
    /// Collapse computed superpoints onto this grid (metres); `None` keeps them per vertex.
    pub voxel_collapse: Option<f64>,
    /// Neighbours per point of the graph that replaces faces for point clouds.
    pub point_knn: usize,
    /// Neighbours per point used to estimate normals of a point cloud without normals.
    pub normal_knn: usize,
    /// Contact-neighbour and adjacency parameters.
    pub neighbours: NeighbourParams,
}

impl Default for PrepareConfig {
    fn default() -> Self {
        PrepareConfig {
            segment: SegmentParams::foundobj(),
            voxel_collapse: Some(0.02),
            point_knn: 10,
            normal_knn: 16,
            neighbours: NeighbourParams::default(),
        }
    }
}

/// A prepared scene and, for each of its superpoints, the label it had in the input labelling
/// (so that per-label data such as features can be re-indexed).
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The scene, without semantic features.
    pub scene: Scene,
    /// `source_label[k]` = the input label of superpoint `k` (or the Felzenszwalb root id).
    pub source_label: Vec<u32>,
}

/// Prepares `mesh` as scene `name`. `labels`, when given, are per-vertex superpoint labels
/// (any ids; relabelled to `0..K` in ascending label order); otherwise superpoints are
/// computed (mesh Felzenszwalb when the mesh has faces, a kNN graph otherwise).
pub fn prepare_scene(
    name: &str,
    mesh: &Mesh,
    labels: Option<&[u32]>,
    config: &PrepareConfig,
) -> Result<Prepared> {
    prepare_scene_with(name, mesh, labels, None, config)
}

/// As [`prepare_scene`], with superpoint graphs that an importer brings, indexed by input
/// label (rows of labels that no vertex carries are dropped; ids of such labels too).
pub fn prepare_scene_with(
    name: &str,
    mesh: &Mesh,
    labels: Option<&[u32]>,
    graphs_by_label: Option<&SuperpointGraphs>,
    config: &PrepareConfig,
) -> Result<Prepared> {
    let n = mesh.len();
    if n == 0 {
        return Err(Error::invalid(format!("scene {name}: no vertices")));
    }
    if let Some(i) = mesh
        .vertices
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(Error::invalid(format!(
            "scene {name}: vertex {i} has a non-finite coordinate"
        )));
    }
    let normal = match &mesh.normals {
        Some(normals) => normals.clone(),
        None if mesh.has_faces() => mesh_vertex_normals(&mesh.vertices, &mesh.faces),
        None => estimate_normals(&mesh.vertices, config.normal_knn)?,
    };
    let raw = match labels {
        Some(labels) if labels.len() != n => {
            return Err(Error::invalid(format!(
                "scene {name}: {} superpoint labels for {n} vertices",
                labels.len()
            )));
        }
        Some(labels) => labels.to_vec(),
        None => {
            let segs = if mesh.has_faces() {
                segment_mesh(
                    &mesh.vertices,
                    &mesh.faces,
                    mesh.colors.as_deref(),
                    &config.segment,
                )?
            } else {
                segment_points(
                    &mesh.vertices,
                    Some(&normal),
                    mesh.colors.as_deref(),
                    config.point_knn,
                    &config.segment,
                )?
            };
            match config.voxel_collapse {
                Some(voxel) => voxel_collapse(&mesh.vertices, &segs, voxel)?,
                None => segs,
            }
        }
    };
    let (superpoint, k) = relabel_consecutive(&raw);
    let mut source_label = vec![0u32; k];
    for (&new, &old) in superpoint.iter().zip(&raw) {
        source_label[new as usize] = old;
    }
    let graphs = match (graphs_by_label, labels) {
        (Some(given), Some(_)) => remap_graphs(name, given, &source_label)?,
        _ => superpoint_graphs(&mesh.vertices, &superpoint, k, &config.neighbours)?,
    };
    let scene = Scene {
        name: name.to_string(),
        xyz: mesh.vertices.clone(),
        rgb: mesh
            .colors
            .clone()
            .unwrap_or_else(|| vec![[128, 128, 128]; n]),
        normal,
        superpoint,
        sp_feature: None,
        neighbours: graphs.neighbours,
        adjacency: graphs.adjacency,
        faces: mesh.has_faces().then(|| mesh.faces.clone()),
    };
    Ok(Prepared {
        scene,
        source_label,
    })
}

/// Re-indexes per-label feature rows (`features.row(label)`) to the prepared superpoints.
/// A label beyond the feature rows is an error naming it.
pub fn features_for(prepared: &Prepared, features: &Features) -> Result<Features> {
    let mut data = Vec::with_capacity(prepared.source_label.len() * features.dim);
    for (k, &label) in prepared.source_label.iter().enumerate() {
        if label as usize >= features.rows {
            return Err(Error::invalid(format!(
                "scene {}: superpoint {k} has label {label} but the features have {} rows",
                prepared.scene.name, features.rows
            )));
        }
        data.extend_from_slice(features.row(label as usize));
    }
    Features::new(prepared.source_label.len(), features.dim, data)
}

/// Re-indexes graphs given per input label to the consecutive superpoint ids.
fn remap_graphs(
    name: &str,
    given: &SuperpointGraphs,
    source_label: &[u32],
) -> Result<SuperpointGraphs> {
    let rows = given.neighbours.rows().min(given.adjacency.rows());
    let mut new_id = vec![
        u32::MAX;
        rows.max(
            source_label
                .iter()
                .map(|&l| l as usize + 1)
                .max()
                .unwrap_or(0)
        )
    ];
    for (k, &label) in source_label.iter().enumerate() {
        new_id[label as usize] = k as u32;
    }
    let remap = |csr: &Csr, what: &str| -> Result<Csr> {
        let mut out = Vec::with_capacity(source_label.len());
        for &label in source_label {
            if label as usize >= csr.rows() {
                return Err(Error::invalid(format!(
                    "scene {name}: superpoint label {label} has no row in the given {what} ({} rows)",
                    csr.rows()
                )));
            }
            let row: Vec<u32> = csr
                .row(label as usize)
                .iter()
                .filter_map(|&j| new_id.get(j as usize).copied().filter(|&k| k != u32::MAX))
                .collect();
            out.push(row);
        }
        Ok(Csr::from_rows(&out))
    };
    Ok(SuperpointGraphs {
        neighbours: remap(&given.neighbours, "contact neighbours")?,
        adjacency: remap(&given.adjacency, "adjacency")?,
    })
}
