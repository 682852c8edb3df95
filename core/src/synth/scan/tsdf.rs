//! Truncated signed distance fusion of depth frames on a dense voxel grid (Curless & Levoy, as
//! KinectFusion and ScanNet's BundleFusion do it), and the fused surface extracted with naive
//! surface nets (`fast-surface-nets`).

use fast_surface_nets::ndshape::{RuntimeShape, Shape};
use fast_surface_nets::{SurfaceNetsBuffer, surface_nets};

use crate::union_find::Forest;

/// A dense TSDF over an axis-aligned box.
pub(super) struct Tsdf {
    origin: [f32; 3],
    voxel: f32,
    truncation: f32,
    dims: [u32; 3],
    /// Weighted mean of the truncated distance / truncation, in −1..=1.
    dist: Vec<f32>,
    weight: Vec<f32>,
    /// Weighted colour sums of observations near the surface, and their weights.
    color: Vec<[f32; 3]>,
    color_weight: Vec<f32>,
}

/// The surface extracted from a [`Tsdf`]: positions, colours and triangles.
pub(super) struct Surface {
    pub vertices: Vec<[f32; 3]>,
    pub colors: Vec<[f32; 3]>,
    pub faces: Vec<[u32; 3]>,
}

impl Tsdf {
    /// A grid with voxel centres from `lo` to at least `hi`.
    pub fn new(lo: [f32; 3], hi: [f32; 3], voxel: f32, truncation: f32) -> Tsdf {
        let dims = [0, 1, 2].map(|a| ((hi[a] - lo[a]) / voxel).ceil() as u32 + 1);
        let n = dims.iter().map(|&d| d as usize).product();
        Tsdf {
            origin: lo,
            voxel,
            truncation,
            dims,
            dist: vec![1.0; n],
            weight: vec![0.0; n],
            color: vec![[0.0; 3]; n],
            color_weight: vec![0.0; n],
        }
    }

    fn index(&self, c: [i64; 3]) -> Option<usize> {
        if (0..3).any(|a| c[a] < 0 || c[a] >= self.dims[a] as i64) {
            return None;
        }
        let [nx, ny, _] = self.dims.map(|d| d as usize);
        Some(c[0] as usize + nx * (c[1] as usize + ny * c[2] as usize))
    }

    /// Integrates one depth measurement: the ray from `eye` along unit `dir` sees a surface
    /// at camera depth `depth` (along the optical axis `forward`), with `color`. Voxels within
    /// the truncation band around the surface on the ray are updated with the projective
    /// signed distance `depth − z(voxel)`.
    pub fn integrate_ray(
        &mut self,
        eye: [f32; 3],
        dir: [f32; 3],
        forward: [f32; 3],
        depth: f32,
        color: [f32; 3],
    ) {
        let cz = dir[0] * forward[0] + dir[1] * forward[1] + dir[2] * forward[2];
        if cz <= 1e-3 {
            return;
        }
        let t_surface = depth / cz;
        let step = self.voxel * 0.5;
        let band = self.truncation / cz.max(0.5);
        let mut t = (t_surface - band).max(0.0);
        let mut last = usize::MAX;
        while t <= t_surface + band {
            let p = [0, 1, 2].map(|a| eye[a] + t * dir[a]);
            t += step;
            let c = [0, 1, 2].map(|a| ((p[a] - self.origin[a]) / self.voxel).round() as i64);
            let Some(i) = self.index(c) else { continue };
            if i == last {
                continue;
            }
            last = i;
            let centre = [0, 1, 2].map(|a| self.origin[a] + c[a] as f32 * self.voxel);
            let z = (0..3)
                .map(|a| (centre[a] - eye[a]) * forward[a])
                .sum::<f32>();
            let sdf = depth - z;
            if sdf < -self.truncation {
                continue;
            }
            let d = (sdf / self.truncation).min(1.0);
            let w = self.weight[i];
            self.dist[i] = (self.dist[i] * w + d) / (w + 1.0);
            self.weight[i] = w + 1.0;
            if sdf.abs() < 0.5 * self.truncation {
                let cw = self.color_weight[i];
                for (k, &ck) in color.iter().enumerate() {
                    self.color[i][k] += ck;
                }
                self.color_weight[i] = cw + 1.0;
            }
        }
    }

    /// The zero level set of the voxels observed at least `min_weight` times, in world
    /// coordinates; cells with an under-observed corner give no surface (so that the back of
    /// the truncation band and the border of the unseen do not become walls).
    pub fn extract(&self, min_weight: f32) -> Surface {
        let shape = RuntimeShape::<u32, 3>::new(self.dims);
        let sdf: Vec<f32> = self
            .dist
            .iter()
            .zip(&self.weight)
            .map(|(&d, &w)| if w >= min_weight { d } else { 1.0 })
            .collect();
        let mut buf = SurfaceNetsBuffer::default();
        surface_nets(&sdf, &shape, [0; 3], self.dims.map(|d| d - 1), &mut buf);
        let corner_ok = |p: [u32; 3]| {
            (0..8u32).all(|k| {
                let c = [p[0] + (k & 1), p[1] + ((k >> 1) & 1), p[2] + ((k >> 2) & 1)];
                self.weight[shape.linearize(c) as usize] >= min_weight
            })
        };
        let keep: Vec<bool> = buf.surface_points.iter().map(|&p| corner_ok(p)).collect();
        let mut remap = vec![u32::MAX; buf.positions.len()];
        let mut vertices = Vec::new();
        let mut colors = Vec::new();
        for (v, (&p, &cell)) in buf.positions.iter().zip(&buf.surface_points).enumerate() {
            if !keep[v] {
                continue;
            }
            remap[v] = vertices.len() as u32;
            vertices.push([0, 1, 2].map(|a| self.origin[a] + p[a] * self.voxel));
            colors.push(self.cell_color(&shape, cell));
        }
        let faces = buf
            .indices
            .chunks_exact(3)
            .filter_map(|t| {
                let f = [0, 1, 2].map(|k| remap[t[k] as usize]);
                f.iter().all(|&v| v != u32::MAX).then_some(f)
            })
            .collect();
        Surface {
            vertices,
            colors,
            faces,
        }
    }

    /// The mean observed colour of a cell's corners.
    fn cell_color(&self, shape: &RuntimeShape<u32, 3>, p: [u32; 3]) -> [f32; 3] {
        let mut sum = [0.0f32; 3];
        let mut weight = 0.0f32;
        for k in 0..8u32 {
            let c = [p[0] + (k & 1), p[1] + ((k >> 1) & 1), p[2] + ((k >> 2) & 1)];
            let i = shape.linearize(c) as usize;
            sum.iter_mut().zip(self.color[i]).for_each(|(s, c)| *s += c);
            weight += self.color_weight[i];
        }
        if weight > 0.0 {
            sum.map(|s| s / weight)
        } else {
            [128.0; 3]
        }
    }
}

/// Keeps the connected components of at least `min_vertices` vertices (the small floating
/// fragments a real reconstruction's clean-up removes) and drops unused vertices.
pub(super) fn drop_small_components(s: Surface, min_vertices: usize) -> Surface {
    let n = s.vertices.len();
    let mut forest = Forest::new(n);
    for f in &s.faces {
        forest.union(f[0], f[1]);
        forest.union(f[0], f[2]);
    }
    let roots: Vec<u32> = (0..n as u32).map(|v| forest.find(v)).collect();
    let mut size = vec![0usize; n];
    for &r in &roots {
        size[r as usize] += 1;
    }
    let mut used = vec![false; n];
    let faces: Vec<[u32; 3]> = s
        .faces
        .into_iter()
        .filter(|f| size[roots[f[0] as usize] as usize] >= min_vertices)
        .inspect(|f| f.iter().for_each(|&v| used[v as usize] = true))
        .collect();
    let mut remap = vec![u32::MAX; n];
    let mut vertices = Vec::new();
    let mut colors = Vec::new();
    for v in 0..n {
        if used[v] {
            remap[v] = vertices.len() as u32;
            vertices.push(s.vertices[v]);
            colors.push(s.colors[v]);
        }
    }
    Surface {
        vertices,
        colors,
        faces: faces
            .into_iter()
            .map(|f| f.map(|v| remap[v as usize]))
            .collect(),
    }
}
