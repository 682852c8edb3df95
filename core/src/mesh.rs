//! A triangle mesh or point cloud as read from a PLY file, in the file's vertex order.

/// Vertices with optional colours and normals, and triangles (possibly none: a point cloud).
///
/// Polygons with more than three corners are stored as triangle fans, so `faces` always holds
/// triangles. Vertex order is the file's order: predictions exported per vertex line up with
/// the original mesh.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions (x, y, z).
    pub vertices: Vec<[f32; 3]>,
    /// Vertex colours (red, green, blue), when the file has them.
    pub colors: Option<Vec<[u8; 3]>>,
    /// Vertex alpha, when the file has it beside the colours.
    pub alpha: Option<Vec<u8>>,
    /// Vertex normals (nx, ny, nz), when the file has them.
    pub normals: Option<Vec<[f32; 3]>>,
    /// Triangles as vertex indices.
    pub faces: Vec<[u32; 3]>,
}

impl Mesh {
    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.vertices.len()
    }

    /// Whether the mesh has no vertex.
    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// Whether the mesh has faces (otherwise it is a point cloud).
    pub fn has_faces(&self) -> bool {
        !self.faces.is_empty()
    }
}

/// The axis-aligned bounding box `(lo, hi)` of `points`; `lo` is +∞ and `hi` −∞ when there
/// are none. NaN coordinates are skipped per axis (`f32::min`/`max`).
pub fn bounding_box(points: impl IntoIterator<Item = [f32; 3]>) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    (lo, hi)
}
