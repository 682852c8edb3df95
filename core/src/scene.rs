//! The prepared scene: points, superpoints, semantic superpoint features and superpoint graphs.
//!
//! This is the in-memory form of `scenes/<scene>.safetensors` (see [`crate::scene_file`]).
//! Ground truth is deliberately not part of it: nothing that trains can read labels.

use std::path::Path;

use crate::csr::Csr;
use crate::{Error, Result};

/// A dense row-major `rows × dim` matrix of `f32` (one semantic feature row per superpoint).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Features {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns (the feature dimension).
    pub dim: usize,
    /// `rows * dim` values, row-major.
    pub data: Vec<f32>,
}

impl Features {
    /// Wraps `data` as a `rows × dim` matrix; `data.len()` must be `rows * dim`.
    pub fn new(rows: usize, dim: usize, data: Vec<f32>) -> Result<Self> {
        if data.len() != rows * dim {
            return Err(Error::invalid(format!(
                "features: {} values for a {rows}×{dim} matrix",
                data.len()
            )));
        }
        Ok(Features { rows, dim, data })
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.dim..(i + 1) * self.dim]
    }
}

/// One prepared scene.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scene {
    /// Scene id (the file stem, e.g. `scene0000_00`).
    pub name: String,
    /// Point positions in metres, z up.
    pub xyz: Vec<[f32; 3]>,
    /// Point colours.
    pub rgb: Vec<[u8; 3]>,
    /// Point normals (unit or shorter, as the mesh gives them).
    pub normal: Vec<[f32; 3]>,
    /// Superpoint id of every point, `0..K`.
    pub superpoint: Vec<u32>,
    /// Semantic features, one row per superpoint; `None` for a scene without features.
    pub sp_feature: Option<Features>,
    /// Contact neighbours of every superpoint (REFERENCE §1.3), `K` rows.
    pub neighbours: Csr,
    /// Distance adjacency (superpoints within 0.05 m of each other, self excluded), `K` rows.
    pub adjacency: Csr,
    /// Mesh triangles over the points, when the scene came from a mesh.
    pub faces: Option<Vec<[u32; 3]>>,
}

impl Scene {
    /// Number of points.
    pub fn num_points(&self) -> usize {
        self.xyz.len()
    }

    /// Number of superpoints `K`.
    pub fn num_superpoints(&self) -> usize {
        self.neighbours.rows()
    }

    /// Point indices of every superpoint, in point order.
    pub fn superpoint_members(&self) -> Csr {
        let k = self.num_superpoints();
        let mut counts = vec![0u32; k + 1];
        for &s in &self.superpoint {
            counts[s as usize + 1] += 1;
        }
        for i in 0..k {
            counts[i + 1] += counts[i];
        }
        let mut fill = counts.clone();
        let mut id = vec![0u32; self.superpoint.len()];
        for (p, &s) in self.superpoint.iter().enumerate() {
            id[fill[s as usize] as usize] = p as u32;
            fill[s as usize] += 1;
        }
        Csr { offset: counts, id }
    }

    /// Checks every array against the scene contract. `origin` names the file (or source) in
    /// the error, which also names the array and the problem.
    pub fn validate(&self, origin: &Path) -> Result<()> {
        let bad = |array: &str, problem: String| Err(Error::array(origin, array, problem));
        let n = self.xyz.len();
        if n == 0 {
            return bad("xyz", "scene has no points".into());
        }
        if let Some(i) = self
            .xyz
            .iter()
            .position(|p| p.iter().any(|c| !c.is_finite()))
        {
            return bad(
                "xyz",
                format!("point {i} has a non-finite coordinate {:?}", self.xyz[i]),
            );
        }
        if self.rgb.len() != n {
            return bad(
                "rgb",
                format!("{} rows, expected one per point ({n})", self.rgb.len()),
            );
        }
        if self.normal.len() != n {
            return bad(
                "normal",
                format!("{} rows, expected one per point ({n})", self.normal.len()),
            );
        }
        if let Some(i) = self
            .normal
            .iter()
            .position(|p| p.iter().any(|c| !c.is_finite()))
        {
            return bad(
                "normal",
                format!("normal {i} is not finite: {:?}", self.normal[i]),
            );
        }
        if self.superpoint.len() != n {
            return bad(
                "superpoint",
                format!(
                    "{} ids, expected one per point ({n})",
                    self.superpoint.len()
                ),
            );
        }
        let k = self.neighbours.rows();
        if k == 0 {
            return bad(
                "nbr_offset",
                "no superpoint rows (need K + 1 offsets, K ≥ 1)".into(),
            );
        }
        let mut used = vec![false; k];
        for (i, &s) in self.superpoint.iter().enumerate() {
            if s as usize >= k {
                return bad(
                    "superpoint",
                    format!("point {i} has superpoint id {s}, out of range 0..{k}"),
                );
            }
            used[s as usize] = true;
        }
        if let Some(s) = used.iter().position(|u| !u) {
            return bad(
                "superpoint",
                format!("superpoint id {s} has no point (ids must be 0..{k}, all used)"),
            );
        }
        if let Err(problem) = self.neighbours.check(k) {
            return bad("nbr_offset/nbr_id", problem);
        }
        if self.adjacency.rows() != k {
            return bad(
                "adj_offset",
                format!(
                    "{} rows, expected one per superpoint ({k})",
                    self.adjacency.rows()
                ),
            );
        }
        if let Err(problem) = self.adjacency.check(k) {
            return bad("adj_offset/adj_id", problem);
        }
        if let Some(f) = &self.sp_feature {
            if f.rows != k {
                return bad(
                    "sp_feature",
                    format!("{} rows, expected one per superpoint ({k})", f.rows),
                );
            }
            if f.data.len() != f.rows * f.dim {
                return bad(
                    "sp_feature",
                    format!("{} values for {}×{}", f.data.len(), f.rows, f.dim),
                );
            }
            if let Some(i) = f.data.iter().position(|v| !v.is_finite()) {
                return bad(
                    "sp_feature",
                    format!(
                        "row {} column {} is not finite",
                        i / f.dim.max(1),
                        i % f.dim.max(1)
                    ),
                );
            }
        }
        if let Some(faces) = &self.faces
            && let Some(i) = faces
                .iter()
                .position(|f| f.iter().any(|&v| v as usize >= n))
        {
            return bad(
                "faces",
                format!("face {i} {:?} refers to a vertex beyond {n}", faces[i]),
            );
        }
        Ok(())
    }
}
