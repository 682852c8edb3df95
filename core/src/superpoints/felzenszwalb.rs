//! The Felzenszwalb–Huttenlocher graph segmentation core of ScanNet's `Segmentator`: edge
//! weights, the disjoint-set forest, the thresholded merge and the small-segment pass.

use super::EdgeWeight;
use super::stdsort::std_sort;

/// One graph edge, laid out like the C++ `edge` struct.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Edge {
    /// Dissimilarity.
    pub w: f32,
    /// First vertex (the weight is asymmetric: `n_b` decides convexity).
    pub a: u32,
    /// Second vertex.
    pub b: u32,
}

/// The edge weight of ScanNet (`weight = Scannet`) or FoundObj (`Foundobj`), float32 with the
/// C++ operation order. `colors` must be present for `Foundobj` (checked by the callers).
#[inline]
pub(crate) fn edge_weight(
    a: usize,
    b: usize,
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    colors: Option<&[[f32; 3]]>,
    weight: EdgeWeight,
) -> f32 {
    let (n1, n2) = (normals[a], normals[b]);
    let (p1, p2) = (points[a], points[b]);
    let mut dx = p2[0] - p1[0];
    let mut dy = p2[1] - p1[1];
    let mut dz = p2[2] - p1[2];
    let dd = (dx * dx + dy * dy + dz * dz).sqrt();
    dx /= dd;
    dy /= dd;
    dz /= dd;
    let dot = n1[0] * n2[0] + n1[1] * n2[1] + n1[2] * n2[2];
    // NaN (zero-length edge) compares false: not convex, as in the C++.
    let dot2 = n2[0] * dx + n2[1] * dy + n2[2] * dz;
    let normal_dist = 1.0f32 - dot;
    let w = match (weight, colors) {
        (EdgeWeight::Foundobj, Some(c)) => {
            let (c1, c2) = (c[a], c[b]);
            let color_dist = (c1[0] - c2[0]).abs() + (c1[1] - c2[1]).abs() + (c1[2] - c2[2]).abs();
            let dist = normal_dist * color_dist;
            // `color_dist < 0.05` compares a float with a double literal in the C++.
            if dot2 > 0.0 && (color_dist as f64) < 0.05 {
                dist * dist
            } else {
                dist
            }
        }
        _ => {
            if dot2 > 0.0 {
                normal_dist * normal_dist
            } else {
                normal_dist
            }
        }
    };
    // Cannot be NaN for finite inputs with |n| ≤ 1; keep the sort's comparator a strict weak
    // order regardless.
    if w.is_nan() { f32::INFINITY } else { w }
}

#[derive(Debug, Clone, Copy)]
struct Elt {
    rank: u32,
    p: u32,
    size: u32,
}

/// ScanNet's `universe`: union by rank, `find` compresses only the queried element.
pub(crate) struct Universe {
    elts: Vec<Elt>,
}

impl Universe {
    fn new(n: usize) -> Self {
        Universe {
            elts: (0..n as u32)
                .map(|i| Elt {
                    rank: 0,
                    p: i,
                    size: 1,
                })
                .collect(),
        }
    }

    #[inline]
    pub(crate) fn find(&mut self, x: u32) -> u32 {
        let mut y = x;
        while y != self.elts[y as usize].p {
            y = self.elts[y as usize].p;
        }
        self.elts[x as usize].p = y;
        y
    }

    #[inline]
    fn join(&mut self, x: u32, y: u32) {
        let (xu, yu) = (x as usize, y as usize);
        if self.elts[xu].rank > self.elts[yu].rank {
            self.elts[yu].p = x;
            self.elts[xu].size += self.elts[yu].size;
        } else {
            self.elts[xu].p = y;
            self.elts[yu].size += self.elts[xu].size;
            if self.elts[xu].rank == self.elts[yu].rank {
                self.elts[yu].rank += 1;
            }
        }
    }

    #[inline]
    fn size(&self, x: u32) -> u32 {
        self.elts[x as usize].size
    }
}

/// Sorts `edges` (libstdc++ `std::sort` order), runs the thresholded Felzenszwalb merge with
/// constant `c`, then the small-segment pass with `min_verts`; returns every vertex's root.
/// All edge endpoints must be below `num_vertices` (checked by the callers).
pub(crate) fn segment_graph(
    num_vertices: usize,
    edges: &mut [Edge],
    c: f32,
    min_verts: u32,
) -> Vec<u32> {
    std_sort(edges, |x, y| x.w < y.w);
    let mut u = Universe::new(num_vertices);
    let mut threshold = vec![c; num_vertices];
    for e in edges.iter() {
        let a = u.find(e.a);
        let b = u.find(e.b);
        if a != b && e.w <= threshold[a as usize] && e.w <= threshold[b as usize] {
            u.join(a, b);
            let r = u.find(a);
            threshold[r as usize] = e.w + c / u.size(r) as f32;
        }
    }
    for e in edges.iter() {
        let a = u.find(e.a);
        let b = u.find(e.b);
        if a != b && (u.size(a) < min_verts || u.size(b) < min_verts) {
            u.join(a, b);
        }
    }
    (0..num_vertices as u32).map(|q| u.find(q)).collect()
}
