//! Superpoints: Felzenszwalb graph segmentation of meshes (bit-exact with ScanNet's
//! `Segmentator`) and of point clouds (kNN graph), FoundObj's colour-aware edge weight, the
//! 2 cm voxel collapse, and ScanNet's `segs.json` files.
//!
//! Pipeline of [`segment_mesh`] (REFERENCE §1.2, A.2): vertex normals by
//! [`crate::normals::mesh_vertex_normals`]; 3 edges per face `(i1,i2)`, `(i1,i3)`, `(i3,i2)`
//! with an asymmetric weight; edges sorted by weight in exactly libstdc++'s `std::sort` order
//! (a port of its introsort, so ties — many at `w = 0` — break as in the C++); union-find with
//! union by rank where `find` compresses only its argument; join when `w ≤ thr[a]` and
//! `w ≤ thr[b]`, `thr[root] = w + c/|root|`; then one pass over the sorted edges merging any
//! pair where a side has fewer than `seg_min_verts` vertices. The result is every vertex's
//! union-find **root vertex id**, as in ScanNet's `segIndices`.

mod felzenszwalb;
mod knn_graph;
mod segs_json;
mod stdsort;
mod voxel;

pub use segs_json::{parse_segs_json, read_segs_json, write_segs_json};
pub use voxel::voxel_collapse;

use felzenszwalb::{Edge, edge_weight, segment_graph};

use crate::normals::{check_finite, estimate_normals, mesh_vertex_normals};
use crate::{Error, Result};

/// Which edge weight the segmentation uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EdgeWeight {
    /// ScanNet's normal-only weight: `w = 1 − n_a·n_b`, squared when convex
    /// (`n_b · unit(p_b − p_a) > 0`).
    Scannet,
    /// FoundObj's weight: `w = (1 − n_a·n_b) · (|Δr|+|Δg|+|Δb|)` with colours in `[0, 1]`,
    /// squared when convex **and** the colour distance is below 0.05. Needs vertex colours.
    Foundobj,
}

/// Parameters of the Felzenszwalb segmentation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentParams {
    /// The constant `c` (ScanNet's `kThresh`): larger values give larger segments.
    pub k_thresh: f32,
    /// Segments with fewer vertices than this are merged into a neighbour afterwards.
    pub seg_min_verts: u32,
    /// The edge weight.
    pub weight: EdgeWeight,
}

impl SegmentParams {
    /// ScanNet's `Segmentator` defaults: kThresh 0.01, segMinVerts 20, normal-only weight.
    pub fn scannet() -> Self {
        SegmentParams {
            k_thresh: 0.01,
            seg_min_verts: 20,
            weight: EdgeWeight::Scannet,
        }
    }

    /// FoundObj's superpoints (`get_scannet_superpoints.py`): kThresh 0.005, segMinVerts 50,
    /// normal×colour weight.
    pub fn foundobj() -> Self {
        SegmentParams {
            k_thresh: 0.005,
            seg_min_verts: 50,
            weight: EdgeWeight::Foundobj,
        }
    }

    fn check(&self) -> Result<()> {
        if !self.k_thresh.is_finite() || self.k_thresh < 0.0 {
            return Err(Error::invalid(format!(
                "segment params: k_thresh must be finite and ≥ 0, got {}",
                self.k_thresh
            )));
        }
        Ok(())
    }
}

/// Colours as float32 in `[0, 1]` (`u8 / 255`), checked against the vertex count; required
/// for [`EdgeWeight::Foundobj`], ignored (`None`) for [`EdgeWeight::Scannet`].
fn colours_for(
    what: &str,
    n: usize,
    colors: Option<&[[u8; 3]]>,
    weight: EdgeWeight,
) -> Result<Option<Vec<[f32; 3]>>> {
    match (weight, colors) {
        (EdgeWeight::Scannet, _) => Ok(None),
        (EdgeWeight::Foundobj, None) => Err(Error::invalid(format!(
            "{what}: the FoundObj edge weight needs vertex colours, none given"
        ))),
        (EdgeWeight::Foundobj, Some(c)) if c.len() != n => Err(Error::invalid(format!(
            "{what}: {} colours for {n} vertices",
            c.len()
        ))),
        (EdgeWeight::Foundobj, Some(c)) => Ok(Some(
            c.iter().map(|x| x.map(|v| v as f32 / 255.0f32)).collect(),
        )),
    }
}

/// Felzenszwalb superpoints of a triangle mesh, exactly as ScanNet's `Segmentator` (for
/// [`EdgeWeight::Scannet`]) or FoundObj's `felzenszwalb_cpp.segment_mesh` (for
/// [`EdgeWeight::Foundobj`], before its relabelling) computes them.
///
/// Returns one id per vertex: the union-find root vertex of its segment (not consecutive; see
/// [`relabel_consecutive`]). Vertices in no face stay singleton segments. Degenerate faces
/// add no normal (see [`mesh_vertex_normals`]) but keep their edges.
///
/// Errors ([`Error::InvalidArgument`]): no vertices, no faces (use [`segment_points`]), a
/// face index out of range (named), a non-finite coordinate, colours missing or of the wrong
/// length for [`EdgeWeight::Foundobj`], or a negative/non-finite `k_thresh`.
pub fn segment_mesh(
    vertices: &[[f32; 3]],
    faces: &[[u32; 3]],
    colors: Option<&[[u8; 3]]>,
    params: &SegmentParams,
) -> Result<Vec<u32>> {
    params.check()?;
    let n = vertices.len();
    if n == 0 {
        return Err(Error::invalid("segment_mesh: the mesh has no vertices"));
    }
    if faces.is_empty() {
        return Err(Error::invalid(
            "segment_mesh: the mesh has no faces (use segment_points for point clouds)",
        ));
    }
    if n > u32::MAX as usize {
        return Err(Error::invalid(format!(
            "segment_mesh: {n} vertices exceed the u32 id range"
        )));
    }
    if let Some(i) = faces
        .iter()
        .position(|f| f.iter().any(|&v| v as usize >= n))
    {
        return Err(Error::invalid(format!(
            "segment_mesh: face {i} {:?} has a vertex index out of range (mesh has {n} vertices)",
            faces[i]
        )));
    }
    check_finite(vertices, "segment_mesh: vertices")?;
    let colors = colours_for("segment_mesh", n, colors, params.weight)?;
    let normals = mesh_vertex_normals(vertices, faces);
    let mut edges = Vec::with_capacity(faces.len() * 3);
    for &[i1, i2, i3] in faces {
        for (a, b) in [(i1, i2), (i1, i3), (i3, i2)] {
            let w = edge_weight(
                a as usize,
                b as usize,
                vertices,
                &normals,
                colors.as_deref(),
                params.weight,
            );
            edges.push(Edge { w, a, b });
        }
    }
    Ok(segment_graph(
        n,
        &mut edges,
        params.k_thresh,
        params.seg_min_verts,
    ))
}

/// Felzenszwalb superpoints of a point cloud without faces: the mesh edges are replaced by the
/// kNN graph (every point to each of its `knn` nearest other points, each unordered pair once
/// as `(low, high)` in ascending order; the weight is evaluated with `a = low`, `b = high`).
/// `normals` are estimated by [`estimate_normals`] over `knn + 1` points when absent. The rest
/// (sort, merge, small-segment pass, root ids) is the mesh algorithm's.
///
/// Errors: no points, `knn == 0`, a non-finite coordinate or normal, normals or colours of the
/// wrong length, colours missing for [`EdgeWeight::Foundobj`], a bad `k_thresh`.
pub fn segment_points(
    points: &[[f32; 3]],
    normals: Option<&[[f32; 3]]>,
    colors: Option<&[[u8; 3]]>,
    knn: usize,
    params: &SegmentParams,
) -> Result<Vec<u32>> {
    params.check()?;
    let n = points.len();
    if n == 0 {
        return Err(Error::invalid("segment_points: the cloud has no points"));
    }
    if knn == 0 {
        return Err(Error::invalid("segment_points: knn must be at least 1"));
    }
    if n > u32::MAX as usize {
        return Err(Error::invalid(format!(
            "segment_points: {n} points exceed the u32 id range"
        )));
    }
    check_finite(points, "segment_points: points")?;
    let colors = colours_for("segment_points", n, colors, params.weight)?;
    let normals: Vec<[f32; 3]> = match normals {
        Some(nr) if nr.len() != n => {
            return Err(Error::invalid(format!(
                "segment_points: {} normals for {n} points",
                nr.len()
            )));
        }
        Some(nr) => {
            check_finite(nr, "segment_points: normals")?;
            nr.to_vec()
        }
        None => estimate_normals(points, (knn + 1).max(3))?,
    };
    let pairs = knn_graph::knn_edges(points, knn)?;
    let mut edges: Vec<Edge> = pairs
        .into_iter()
        .map(|(a, b)| Edge {
            w: edge_weight(
                a as usize,
                b as usize,
                points,
                &normals,
                colors.as_deref(),
                params.weight,
            ),
            a,
            b,
        })
        .collect();
    Ok(segment_graph(
        n,
        &mut edges,
        params.k_thresh,
        params.seg_min_verts,
    ))
}

/// Relabels segment ids to `0..K` in ascending order of the original id (sorted unique, the
/// convention of FoundObj's `felzenszwalb_cpp` and of `np.unique(…, return_inverse=True)`).
/// Returns the new labels and `K`.
pub fn relabel_consecutive(labels: &[u32]) -> (Vec<u32>, usize) {
    let mut uniq = labels.to_vec();
    uniq.sort_unstable();
    uniq.dedup();
    let k = uniq.len();
    let max = uniq.last().copied().unwrap_or(0) as usize;
    let out = if max < labels.len().saturating_mul(4).saturating_add(1024) {
        let mut map = vec![0u32; max + 1];
        for (i, &u) in uniq.iter().enumerate() {
            map[u as usize] = i as u32;
        }
        labels.iter().map(|&l| map[l as usize]).collect()
    } else {
        labels
            .iter()
            .map(|l| uniq.binary_search(l).unwrap_or(0) as u32)
            .collect()
    };
    (out, k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relabel_sorted_unique() {
        let (l, k) = relabel_consecutive(&[7, 3, 7, 100, 3]);
        assert_eq!((l, k), (vec![1, 0, 1, 2, 0], 3));
        let (l, k) = relabel_consecutive(&[u32::MAX, 5]);
        assert_eq!((l, k), (vec![1, 0], 2));
        assert_eq!(relabel_consecutive(&[]), (vec![], 0));
    }
}
