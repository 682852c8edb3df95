//! Vertex normals: ScanNet's mesh normals (bit-exact with its `Segmentator`) and PCA normals
//! for point clouds without faces.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, SymmetricEigen};

use crate::{Error, Result};

/// The unit normal `(p2 − p1) × (p3 − p1) / |…|` of one triangle, computed in float32 with the
/// exact operation order of ScanNet's `cross()`. `None` for a degenerate triangle (zero or
/// non-finite cross product), where the C++ would divide by zero and produce NaN.
#[inline]
pub(crate) fn face_normal(p1: [f32; 3], p2: [f32; 3], p3: [f32; 3]) -> Option<[f32; 3]> {
    let u = [p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2]];
    let v = [p3[0] - p1[0], p3[1] - p1[1], p3[2] - p1[2]];
    let c = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    let n = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    if n == 0.0 || !n.is_finite() {
        return None;
    }
    let r = [c[0] / n, c[1] / n, c[2] / n];
    r.iter().all(|x| x.is_finite()).then_some(r)
}

/// Per-vertex normals exactly as ScanNet's `Segmentator` computes them (float32 throughout):
/// for every face `(i1, i2, i3)` in file order, the unit face normal is blended into each of
/// its three vertex normals with `n = lerp(n, n_f, 1 / (count + 1))`, i.e. a running **mean
/// of unit face normals**, neither area weighted nor renormalised (so `|n| ≤ 1`).
///
/// Differences from the C++, all on inputs it mishandles:
/// - degenerate faces (zero-area or non-finite cross product) are skipped — they neither
///   contribute a normal nor count — where the C++ would spread NaN into their vertices;
/// - faces with a vertex index out of range are skipped (the C++ reads out of bounds);
///   [`crate::superpoints::segment_mesh`] rejects such meshes before calling this;
/// - vertices referenced by no (non-degenerate) face get the zero normal, as in the C++.
pub fn mesh_vertex_normals(vertices: &[[f32; 3]], faces: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let n = vertices.len();
    let mut normals = vec![[0.0f32; 3]; n];
    let mut counts = vec![0u32; n];
    for f in faces {
        let [i1, i2, i3] = f.map(|i| i as usize);
        if i1 >= n || i2 >= n || i3 >= n {
            continue;
        }
        let Some(nf) = face_normal(vertices[i1], vertices[i2], vertices[i3]) else {
            continue;
        };
        for i in [i1, i2, i3] {
            // lerp(a, b, v) = v*b + (1-v)*a, with v = 1 / (count + 1), as in the C++.
            let v = 1.0f32 / (counts[i] as f32 + 1.0f32);
            let u = 1.0f32 - v;
            let a = normals[i];
            normals[i] = [
                v * nf[0] + u * a[0],
                v * nf[1] + u * a[1],
                v * nf[2] + u * a[2],
            ];
            counts[i] += 1;
        }
    }
    normals
}

/// Unit normals of a point cloud by PCA: for every point, the eigenvector of the smallest
/// eigenvalue of the covariance of its `k` nearest neighbours (the point itself included;
/// `k` is clamped to the cloud size), computed in float64 with nalgebra's `SymmetricEigen`.
///
/// **Orientation rule** (PCA gives a sign-free axis; the segmentation's weight `1 − n_a·n_b`
/// needs neighbours to agree): a normal is flipped to point **towards the cloud's centroid**
/// when it makes an angle of at most ~84° with the direction to the centroid
/// (`|n·(c − p)| ≥ 0.1·|c − p|`). Otherwise — the surface nearly passes through the centroid, as
/// for a lone plane — it is flipped so that its largest-magnitude component is positive
/// (ties: z before y before x), so a flat floor points up. For rooms this gives inward walls
/// and upward floors.
///
/// Neighbourhoods that leave the axis undetermined (all points coincident) get `[0, 0, 1]`.
/// Errors: `k == 0`, or a non-finite coordinate (named by point index).
pub fn estimate_normals(points: &[[f32; 3]], k: usize) -> Result<Vec<[f32; 3]>> {
    if k == 0 {
        return Err(Error::invalid("estimate_normals: k must be at least 1"));
    }
    check_finite(points, "estimate_normals: points")?;
    if points.is_empty() {
        return Ok(Vec::new());
    }
    let tree = ImmutableKdTree::<f32, 3>::new_from_slice(points)
        .map_err(|e| Error::invalid(format!("estimate_normals: building the k-d tree: {e:?}")))?;
    let kk = NonZeroUsize::new(k.min(points.len())).unwrap_or(NonZeroUsize::MIN);
    let centroid = centroid(points);
    let mut out = Vec::with_capacity(points.len());
    for p in points {
        let nbrs = tree
            .query(p)
            .nearest_n::<SquaredEuclidean<f32>>(kk)
            .execute();
        let idx: Vec<usize> = nbrs.iter().map(|r| r.item as usize).collect();
        let axis = pca_normal(points, &idx);
        out.push(orient(axis, *p, centroid));
    }
    Ok(out)
}

/// Errors when a coordinate is not finite, naming `what` and the point.
pub(crate) fn check_finite(points: &[[f32; 3]], what: &str) -> Result<()> {
    if let Some(i) = points.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(Error::invalid(format!(
            "{what}: point {i} has a non-finite coordinate {:?}",
            points[i]
        )));
    }
    Ok(())
}

fn centroid(points: &[[f32; 3]]) -> [f64; 3] {
    let mut c = [0.0f64; 3];
    for p in points {
        for d in 0..3 {
            c[d] += p[d] as f64;
        }
    }
    let n = points.len().max(1) as f64;
    c.map(|x| x / n)
}

/// Smallest-eigenvalue eigenvector of the covariance of `points[idx]` (unit, f64), or `None`
/// when the covariance vanishes.
fn pca_normal(points: &[[f32; 3]], idx: &[usize]) -> Option<[f64; 3]> {
    if idx.len() < 2 {
        return None;
    }
    let m = idx.len() as f64;
    let mut mean = [0.0f64; 3];
    for &i in idx {
        for d in 0..3 {
            mean[d] += points[i][d] as f64;
        }
    }
    mean = mean.map(|x| x / m);
    let mut cov = Matrix3::<f64>::zeros();
    for &i in idx {
        let q = [
            points[i][0] as f64 - mean[0],
            points[i][1] as f64 - mean[1],
            points[i][2] as f64 - mean[2],
        ];
        for r in 0..3 {
            for c in 0..3 {
                cov[(r, c)] += q[r] * q[c];
            }
        }
    }
    cov /= m;
    if cov.iter().all(|&x| x == 0.0) {
        return None;
    }
    let eig = SymmetricEigen::new(cov);
    let mut best = 0;
    for j in 1..3 {
        if eig.eigenvalues[j] < eig.eigenvalues[best] {
            best = j;
        }
    }
    let v = eig.eigenvectors.column(best);
    let len = v.norm();
    if len.is_nan() || len <= 0.0 || !len.is_finite() {
        return None;
    }
    Some([v[0] / len, v[1] / len, v[2] / len])
}

fn orient(axis: Option<[f64; 3]>, p: [f32; 3], c: [f64; 3]) -> [f32; 3] {
    let Some(mut n) = axis else {
        return [0.0, 0.0, 1.0];
    };
    let v = [c[0] - p[0] as f64, c[1] - p[1] as f64, c[2] - p[2] as f64];
    let vlen = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let s = n[0] * v[0] + n[1] * v[1] + n[2] * v[2];
    let flip = if s.abs() >= 0.1 * vlen && vlen > 0.0 {
        s < 0.0
    } else {
        // Largest-magnitude component positive; ties prefer z, then y, then x.
        let mut j = 2;
        for d in [1, 0] {
            if n[d].abs() > n[j].abs() {
                j = d;
            }
        }
        n[j] < 0.0
    };
    if flip {
        n = n.map(|x| -x);
    }
    let r = n.map(|x| x as f32);
    let len = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    r.map(|x| x / len)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mesh_normals_are_running_means() {
        // Two triangles sharing an edge, one in z = 0 (normal +z), one in x = 0 (normal +x
        // given the winding).
        let v = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let f = [[0u32, 1, 2], [0, 2, 3]];
        let n = mesh_vertex_normals(&v, &f);
        assert_eq!(n[1], [0.0, 0.0, 1.0]);
        assert_eq!(n[3], [1.0, 0.0, 0.0]);
        assert_eq!(n[0], [0.5, 0.0, 0.5]); // mean, not renormalised
        assert_eq!(n[2], [0.5, 0.0, 0.5]);
    }

    #[test]
    fn degenerate_and_unreferenced() {
        let v = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [5.0, 5.0, 5.0],
        ];
        let f = [[0u32, 1, 2], [0, 1, 9]];
        let n = mesh_vertex_normals(&v, &f);
        assert!(n.iter().all(|x| x.iter().all(|c| c.is_finite())));
        assert_eq!(n, vec![[0.0; 3]; 4]);
    }

    #[test]
    fn pca_plane_points_up() {
        let mut pts = Vec::new();
        for i in 0..20 {
            for j in 0..20 {
                let z = (((i * 7 + j * 13) % 5) as f32 - 2.0) * 1e-4;
                pts.push([i as f32 * 0.01, j as f32 * 0.01, z]);
            }
        }
        let n = estimate_normals(&pts, 10).unwrap();
        for x in &n {
            assert!(x[2] > 0.95, "{x:?}");
            let len = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
            assert!((len - 1.0).abs() < 1e-5);
        }
        assert!(estimate_normals(&pts, 0).is_err());
        assert!(estimate_normals(&[[f32::NAN, 0.0, 0.0]], 3).is_err());
    }
}
