//! A small ray caster: a bounding-volume hierarchy over triangles, closest-hit queries
//! (Möller–Trumbore), and pinhole depth views looking at a target.

/// A triangle soup with one owner id per triangle, ready for ray queries.
#[derive(Debug, Clone)]
pub struct RayCaster {
    tris: Vec<[[f32; 3]; 3]>,
    owner: Vec<u32>,
    nodes: Vec<Node>,
    /// Triangle indices in BVH leaf order.
    order: Vec<u32>,
}

#[derive(Debug, Clone, Copy)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// Leaf: first index into `order`; inner: index of the left child (right = left + 1).
    start: u32,
    /// Leaf: triangle count (> 0); inner: 0.
    count: u32,
}

/// The closest intersection of a ray.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) direction.
    pub t: f32,
    /// Owner id of the triangle hit.
    pub owner: u32,
}

const LEAF: usize = 4;

/// `a − b`.
pub(crate) fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a × b`.
pub(crate) fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `|a|`.
pub(crate) fn norm(a: [f32; 3]) -> f32 {
    dot(a, a).sqrt()
}

/// `v / ‖v‖`.
pub fn normalize(v: [f32; 3]) -> [f32; 3] {
    let n = dot(v, v).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

impl RayCaster {
    /// Builds the hierarchy over `tris` (each with `owner[i]`).
    pub fn new(tris: Vec<[[f32; 3]; 3]>, owner: Vec<u32>) -> Self {
        assert_eq!(tris.len(), owner.len(), "one owner per triangle");
        let mut rc = RayCaster {
            order: (0..tris.len() as u32).collect(),
            tris,
            owner,
            nodes: Vec::new(),
        };
        if !rc.tris.is_empty() {
            let centroids: Vec<[f32; 3]> = rc
                .tris
                .iter()
                .map(|t| std::array::from_fn(|a| (t[0][a] + t[1][a] + t[2][a]) / 3.0))
                .collect();
            rc.nodes.push(Node {
                lo: [0.0; 3],
                hi: [0.0; 3],
                start: 0,
                count: 0,
            });
            rc.build(0, 0, rc.tris.len(), &centroids);
        }
        rc
    }

    fn bounds(&self, start: usize, end: usize) -> ([f32; 3], [f32; 3]) {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for &i in &self.order[start..end] {
            for v in &self.tris[i as usize] {
                for a in 0..3 {
                    lo[a] = lo[a].min(v[a]);
                    hi[a] = hi[a].max(v[a]);
                }
            }
        }
        (lo, hi)
    }

    fn build(&mut self, node: usize, start: usize, end: usize, centroids: &[[f32; 3]]) {
        let (lo, hi) = self.bounds(start, end);
        self.nodes[node].lo = lo;
        self.nodes[node].hi = hi;
        if end - start <= LEAF {
            self.nodes[node].start = start as u32;
            self.nodes[node].count = (end - start) as u32;
            return;
        }
        let axis = (0..3)
            .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
            .expect("three axes");
        let mid = (start + end) / 2;
        self.order[start..end].select_nth_unstable_by(mid - start, |&x, &y| {
            centroids[x as usize][axis].total_cmp(&centroids[y as usize][axis])
        });
        let left = self.nodes.len();
        let blank = Node {
            lo: [0.0; 3],
            hi: [0.0; 3],
            start: 0,
            count: 0,
        };
        self.nodes.push(blank);
        self.nodes.push(blank);
        self.nodes[node].start = left as u32;
        self.build(left, start, mid, centroids);
        self.build(left + 1, mid, end, centroids);
    }

    /// The entry distance of the ray into `n`'s box, if it enters before `best`.
    fn slab(n: &Node, o: [f32; 3], inv: [f32; 3], best: f32) -> Option<f32> {
        let mut t0 = 0.0f32;
        let mut t1 = best;
        for a in 0..3 {
            let ta = (n.lo[a] - o[a]) * inv[a];
            let tb = (n.hi[a] - o[a]) * inv[a];
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        (t0 <= t1).then_some(t0)
    }

    fn triangle(tri: &[[f32; 3]; 3], o: [f32; 3], d: [f32; 3]) -> Option<f32> {
        let e1 = sub(tri[1], tri[0]);
        let e2 = sub(tri[2], tri[0]);
        let p = cross(d, e2);
        let det = dot(e1, p);
        if det.abs() < 1e-12 {
            return None;
        }
        let inv = 1.0 / det;
        let s = sub(o, tri[0]);
        let u = dot(s, p) * inv;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = cross(s, e1);
        let v = dot(d, q) * inv;
        if v < 0.0 || u + v > 1.0 {
            return None;
        }
        let t = dot(e2, q) * inv;
        (t > 1e-6).then_some(t)
    }

    /// The closest hit of the ray `o + t·d` (`d` of unit length), if any.
    pub fn cast(&self, o: [f32; 3], d: [f32; 3]) -> Option<Hit> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = d.map(|v| 1.0 / v);
        let mut best: Option<Hit> = None;
        // Median splits keep the tree at most ⌈log2(n / LEAF)⌉ deep, so 64 entries always hold
        // the pending nodes (one per level plus the current one); no allocation per ray.
        // Entries are (node, entry distance); the nearer child is visited first, so that the
        // far one is usually culled by the hit found in the near one.
        let mut stack = [(0usize, 0.0f32); 64];
        let mut top = 0;
        if let Some(t) = Self::slab(&self.nodes[0], o, inv, f32::INFINITY) {
            stack[0] = (0, t);
            top = 1;
        }
        while top > 0 {
            top -= 1;
            let (i, enter) = stack[top];
            let n = &self.nodes[i];
            if best.is_some_and(|h| h.t < enter) {
                continue;
            }
            if n.count > 0 {
                for &k in &self.order[n.start as usize..(n.start + n.count) as usize] {
                    if let Some(t) = Self::triangle(&self.tris[k as usize], o, d)
                        && best.is_none_or(|h| t < h.t)
                    {
                        best = Some(Hit {
                            t,
                            owner: self.owner[k as usize],
                        });
                    }
                }
            } else {
                let limit = best.map_or(f32::INFINITY, |h| h.t);
                let (l, r) = (n.start as usize, n.start as usize + 1);
                let tl = Self::slab(&self.nodes[l], o, inv, limit);
                let tr = Self::slab(&self.nodes[r], o, inv, limit);
                let mut push = |node: usize, t: Option<f32>| {
                    if let Some(t) = t {
                        stack[top] = (node, t);
                        top += 1;
                    }
                };
                match (tl, tr) {
                    (Some(a), Some(b)) if a <= b => {
                        push(r, tr);
                        push(l, tl);
                    }
                    _ => {
                        push(l, tl);
                        push(r, tr);
                    }
                }
            }
        }
        best
    }
}

/// A pinhole camera at `eye` looking at `target` with z up.
#[derive(Debug, Clone, Copy)]
pub struct Camera {
    /// Camera position.
    pub eye: [f32; 3],
    /// Point the optical axis goes through.
    pub target: [f32; 3],
    /// Horizontal and vertical field of view, radians.
    pub fov: f32,
    /// Image side in pixels (square images).
    pub size: usize,
}

impl Camera {
    /// Unit ray directions of every pixel, row-major.
    pub fn rays(&self) -> Vec<[f32; 3]> {
        let f = normalize(sub(self.target, self.eye));
        let up = if f[2].abs() > 0.999 {
            [0.0, 1.0, 0.0]
        } else {
            [0.0, 0.0, 1.0]
        };
        let r = normalize(cross(f, up));
        let u = cross(r, f);
        let half = (self.fov * 0.5).tan();
        let s = self.size as f32;
        let mut out = Vec::with_capacity(self.size * self.size);
        for row in 0..self.size {
            for col in 0..self.size {
                let x = ((col as f32 + 0.5) / s * 2.0 - 1.0) * half;
                let y = (1.0 - (row as f32 + 0.5) / s * 2.0) * half;
                out.push(normalize(std::array::from_fn(|a| {
                    f[a] + x * r[a] + y * u[a]
                })));
            }
        }
        out
    }

    /// Renders a depth view and back-projects it: `(point, owner)` of every pixel that hits.
    pub fn scan(&self, caster: &RayCaster) -> Vec<([f32; 3], u32, f32)> {
        self.rays()
            .into_iter()
            .filter_map(|d| {
                caster.cast(self.eye, d).map(|h| {
                    (
                        std::array::from_fn(|a| self.eye[a] + h.t * d[a]),
                        h.owner,
                        h.t,
                    )
                })
            })
            .collect()
    }
}
