//! Parametric parts (boxes, vertical cylinders, wavy sheets), rigid poses about the z axis, and
//! their tessellation into shared-vertex triangle grids.

use std::collections::HashMap;
use std::f32::consts::TAU;

/// An axis-aligned box `[min, max]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Aabb {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Aabb {
    /// The empty box (grows with [`Aabb::grow`]).
    pub fn empty() -> Self {
        Aabb {
            min: [f32::INFINITY; 3],
            max: [f32::NEG_INFINITY; 3],
        }
    }

    /// Extends the box to contain `p`.
    pub fn grow(&mut self, p: [f32; 3]) {
        for ((lo, hi), c) in self.min.iter_mut().zip(&mut self.max).zip(p) {
            *lo = lo.min(c);
            *hi = hi.max(c);
        }
    }

    /// Union of two boxes.
    pub fn union(&self, o: &Aabb) -> Aabb {
        let mut r = *self;
        r.grow(o.min);
        r.grow(o.max);
        r
    }

    /// Whether the boxes, each expanded by `margin` on every side, overlap with positive volume.
    pub fn overlaps(&self, o: &Aabb, margin: f32) -> bool {
        (0..3).all(|a| self.min[a] - margin < o.max[a] && o.min[a] < self.max[a] + margin)
    }

    /// Whether `p` lies inside (closed).
    pub fn contains(&self, p: [f32; 3]) -> bool {
        (0..3).all(|a| p[a] >= self.min[a] && p[a] <= self.max[a])
    }

    /// Extent along axis `a`.
    pub fn size(&self, a: usize) -> f32 {
        self.max[a] - self.min[a]
    }
}

/// A rotation by `yaw` about z followed by a translation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pose {
    cos: f32,
    sin: f32,
    yaw: f32,
    pub t: [f32; 3],
}

impl Pose {
    /// A pose rotating by `yaw` radians (counter-clockwise seen from above) then translating by `t`.
    pub fn new(yaw: f32, t: [f32; 3]) -> Self {
        let (mut sin, mut cos) = yaw.sin_cos();
        // Snap quarter turns so that flush placements stay exactly flush.
        for v in [&mut sin, &mut cos] {
            if v.abs() < 1e-6 {
                *v = 0.0;
            } else if (v.abs() - 1.0).abs() < 1e-6 {
                *v = v.signum();
            }
        }
        Pose { cos, sin, yaw, t }
    }

    /// The identity.
    pub fn identity() -> Self {
        Pose::new(0.0, [0.0; 3])
    }

    /// Rotates a direction.
    pub fn rotate(&self, v: [f32; 3]) -> [f32; 3] {
        [
            self.cos * v[0] - self.sin * v[1],
            self.sin * v[0] + self.cos * v[1],
            v[2],
        ]
    }

    /// Maps a local point to the parent frame.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let r = self.rotate(p);
        [r[0] + self.t[0], r[1] + self.t[1], r[2] + self.t[2]]
    }

    /// Maps a parent-frame point to the local frame.
    pub fn inverse_apply(&self, p: [f32; 3]) -> [f32; 3] {
        let d = [p[0] - self.t[0], p[1] - self.t[1], p[2] - self.t[2]];
        [
            self.cos * d[0] + self.sin * d[1],
            -self.sin * d[0] + self.cos * d[1],
            d[2],
        ]
    }

    /// `self ∘ inner`: first `inner`, then `self`.
    pub fn compose(&self, inner: &Pose) -> Pose {
        Pose::new(self.yaw + inner.yaw, self.apply(inner.t))
    }

    /// The parent-frame AABB of a local AABB (exact for quarter turns, conservative otherwise).
    pub fn transform_aabb(&self, b: &Aabb) -> Aabb {
        let mut r = Aabb::empty();
        for &x in &[b.min[0], b.max[0]] {
            for &y in &[b.min[1], b.max[1]] {
                for &z in &[b.min[2], b.max[2]] {
                    r.grow(self.apply([x, y, z]));
                }
            }
        }
        r
    }
}

/// The shape of one part, in its object's local frame (z up, the object's back towards +y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Shape {
    /// A solid axis-aligned box.
    Box { min: [f32; 3], max: [f32; 3] },
    /// A solid vertical cylinder; `top`/`bottom` say whether its caps are tessellated.
    Cylinder {
        c: [f32; 2],
        r: f32,
        z0: f32,
        z1: f32,
        top: bool,
        bottom: bool,
    },
    /// A one-sided vertical sheet facing −y, `y = y0 + amp·sin(2πx/wavelength)`
    /// over `x0..x1 × z0..z1` (a curtain). Not solid.
    Sheet {
        x0: f32,
        x1: f32,
        z0: f32,
        z1: f32,
        y0: f32,
        amp: f32,
        wavelength: f32,
    },
}

/// One part: a shape and the index of its colour in the object's palette.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Part {
    pub shape: Shape,
    pub color: usize,
}

/// A box part from its corners.
pub(crate) fn bx(min: [f32; 3], max: [f32; 3], color: usize) -> Part {
    Part {
        shape: Shape::Box { min, max },
        color,
    }
}

/// A vertical cylinder part without caps (both ends touch something).
pub(crate) fn cyl(c: [f32; 2], r: f32, z0: f32, z1: f32, color: usize) -> Part {
    Part {
        shape: Shape::Cylinder {
            c,
            r,
            z0,
            z1,
            top: false,
            bottom: false,
        },
        color,
    }
}

/// A vertical cylinder part with a top cap.
pub(crate) fn cyl_capped(c: [f32; 2], r: f32, z0: f32, z1: f32, color: usize) -> Part {
    Part {
        shape: Shape::Cylinder {
            c,
            r,
            z0,
            z1,
            top: true,
            bottom: false,
        },
        color,
    }
}

impl Shape {
    /// The local bounding box.
    pub fn aabb(&self) -> Aabb {
        match *self {
            Shape::Box { min, max } => Aabb { min, max },
            Shape::Cylinder { c, r, z0, z1, .. } => Aabb {
                min: [c[0] - r, c[1] - r, z0],
                max: [c[0] + r, c[1] + r, z1],
            },
            Shape::Sheet {
                x0,
                x1,
                z0,
                z1,
                y0,
                amp,
                ..
            } => Aabb {
                min: [x0, y0 - amp.abs(), z0],
                max: [x1, y0 + amp.abs(), z1],
            },
        }
    }

    /// Surface area (approximate for sheets).
    pub fn area(&self) -> f32 {
        match *self {
            Shape::Box { min, max } => {
                let d = [max[0] - min[0], max[1] - min[1], max[2] - min[2]];
                2.0 * (d[0] * d[1] + d[1] * d[2] + d[0] * d[2])
            }
            Shape::Cylinder { r, z0, z1, .. } => TAU * r * (z1 - z0) + std::f32::consts::PI * r * r,
            Shape::Sheet { x0, x1, z0, z1, .. } => (x1 - x0) * (z1 - z0) * 1.2,
        }
    }

    /// Whether the local point `p` lies inside the solid, shrunk by `eps` (sheets are never solid).
    pub fn contains(&self, p: [f32; 3], eps: f32) -> bool {
        match *self {
            Shape::Box { min, max } => (0..3).all(|a| p[a] > min[a] + eps && p[a] < max[a] - eps),
            Shape::Cylinder { c, r, z0, z1, .. } => {
                let dx = p[0] - c[0];
                let dy = p[1] - c[1];
                p[2] > z0 + eps && p[2] < z1 - eps && dx * dx + dy * dy < (r - eps) * (r - eps)
            }
            Shape::Sheet { .. } => false,
        }
    }
}

/// What the faces and vertices being added belong to.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Tag {
    /// Instance index (into the room's objects).
    pub instance: u32,
    /// Linear RGB base colour in 0..255 before shading.
    pub color: [f32; 3],
}

/// Accumulates tessellated geometry with per-vertex instance and colour and per-face instance.
#[derive(Debug, Default)]
pub(crate) struct MeshBuilder {
    pub vertices: Vec<[f32; 3]>,
    pub colors: Vec<[f32; 3]>,
    pub vertex_instance: Vec<u32>,
    pub faces: Vec<[u32; 3]>,
    pub face_instance: Vec<u32>,
    /// Unit light direction for the Lambert-like shading baked into vertex colours.
    pub light: [f32; 3],
}

/// Number of grid intervals for a length at a spacing.
fn intervals(len: f32, spacing: f32) -> usize {
    ((len / spacing).ceil() as usize).max(1)
}

fn lerp_axis(a: f32, b: f32, n: usize) -> Vec<f32> {
    (0..=n)
        .map(|i| a + (b - a) * (i as f32 / n as f32))
        .collect()
}

impl MeshBuilder {
    fn shade(&self, color: [f32; 3], n: [f32; 3]) -> [f32; 3] {
        let d = n[0] * self.light[0] + n[1] * self.light[1] + n[2] * self.light[2];
        let f = 0.82 + 0.18 * d;
        [color[0] * f, color[1] * f, color[2] * f]
    }

    fn push_vertex(&mut self, p: [f32; 3], n: [f32; 3], tag: Tag) -> u32 {
        let id = self.vertices.len() as u32;
        self.vertices.push(p);
        let c = self.shade(tag.color, n);
        self.colors.push(c);
        self.vertex_instance.push(tag.instance);
        id
    }

    fn push_quad(&mut self, q: [u32; 4], flip: bool, instance: u32) {
        let [a, b, c, d] = q;
        if flip {
            self.faces.push([a, c, b]);
            self.faces.push([a, d, c]);
        } else {
            self.faces.push([a, b, c]);
            self.faces.push([a, c, d]);
        }
        self.face_instance.push(instance);
        self.face_instance.push(instance);
    }

    /// Tessellates a box surface as one connected grid mesh (edge vertices shared between
    /// sides). `sides` holds one tag per side in the order −z, −y, +y, −x, +x, +z (`None`
    /// skips that side); a vertex shared by sides takes the first side's tag. `inward`
    /// winds the faces towards the inside (for the room shell).
    pub fn add_box(
        &mut self,
        min: [f32; 3],
        max: [f32; 3],
        spacing: f32,
        pose: &Pose,
        sides: [Option<Tag>; 6],
        inward: bool,
    ) {
        let n = [
            intervals(max[0] - min[0], spacing),
            intervals(max[1] - min[1], spacing),
            intervals(max[2] - min[2], spacing),
        ];
        let axes = [
            lerp_axis(min[0], max[0], n[0]),
            lerp_axis(min[1], max[1], n[1]),
            lerp_axis(min[2], max[2], n[2]),
        ];
        // (fixed axis, at max?, axis a, axis b) with a × b the outward normal.
        const SIDES: [(usize, bool, usize, usize); 6] = [
            (2, false, 1, 0),
            (1, false, 0, 2),
            (1, true, 2, 0),
            (0, false, 2, 1),
            (0, true, 1, 2),
            (2, true, 0, 1),
        ];
        let mut ids: HashMap<u64, u32> = HashMap::new();
        let mut grid: Vec<u32> = Vec::new();
        for (s, &(f, at_max, a, b)) in SIDES.iter().enumerate() {
            let Some(tag) = sides[s] else { continue };
            let mut normal = [0.0f32; 3];
            normal[f] = if at_max { 1.0 } else { -1.0 };
            if inward {
                normal[f] = -normal[f];
            }
            let world_normal = pose.rotate(normal);
            grid.clear();
            for ib in 0..=n[b] {
                for ia in 0..=n[a] {
                    let mut idx = [0usize; 3];
                    idx[f] = if at_max { n[f] } else { 0 };
                    idx[a] = ia;
                    idx[b] = ib;
                    let key = idx[0] as u64 | (idx[1] as u64) << 21 | (idx[2] as u64) << 42;
                    let id = match ids.get(&key) {
                        Some(&id) => id,
                        None => {
                            let p = [axes[0][idx[0]], axes[1][idx[1]], axes[2][idx[2]]];
                            let id = self.push_vertex(pose.apply(p), world_normal, tag);
                            ids.insert(key, id);
                            id
                        }
                    };
                    grid.push(id);
                }
            }
            let row = n[a] + 1;
            for ib in 0..n[b] {
                for ia in 0..n[a] {
                    let q = [
                        grid[ib * row + ia],
                        grid[ib * row + ia + 1],
                        grid[(ib + 1) * row + ia + 1],
                        grid[(ib + 1) * row + ia],
                    ];
                    self.push_quad(q, inward, tag.instance);
                }
            }
        }
    }

    /// Tessellates a vertical cylinder's side (and caps when asked).
    #[allow(clippy::too_many_arguments)]
    fn add_cylinder(
        &mut self,
        c: [f32; 2],
        r: f32,
        z0: f32,
        z1: f32,
        caps: (bool, bool),
        spacing: f32,
        pose: &Pose,
        tag: Tag,
    ) {
        let m = intervals(TAU * r, spacing).max(8);
        let rows = intervals(z1 - z0, spacing);
        let zs = lerp_axis(z0, z1, rows);
        let base = self.vertices.len() as u32;
        for &z in &zs {
            for k in 0..m {
                let phi = TAU * k as f32 / m as f32;
                let (s, co) = phi.sin_cos();
                let p = [c[0] + r * co, c[1] + r * s, z];
                self.push_vertex(pose.apply(p), pose.rotate([co, s, 0.0]), tag);
            }
        }
        let at = |row: usize, k: usize| base + (row * m + k % m) as u32;
        for row in 0..rows {
            for k in 0..m {
                let q = [
                    at(row, k),
                    at(row, k + 1),
                    at(row + 1, k + 1),
                    at(row + 1, k),
                ];
                self.push_quad(q, false, tag.instance);
            }
        }
        for (enabled, row, z, up) in [(caps.0, rows, z1, true), (caps.1, 0, z0, false)] {
            if !enabled {
                continue;
            }
            let nz = if up { 1.0 } else { -1.0 };
            let centre = self.push_vertex(pose.apply([c[0], c[1], z]), [0.0, 0.0, nz], tag);
            for k in 0..m {
                let (a, b) = (at(row, k), at(row, k + 1));
                self.faces
                    .push(if up { [centre, a, b] } else { [centre, b, a] });
                self.face_instance.push(tag.instance);
            }
        }
    }

    /// Tessellates a wavy one-sided sheet facing −y.
    #[allow(clippy::too_many_arguments)]
    fn add_sheet(
        &mut self,
        (x0, x1, z0, z1): (f32, f32, f32, f32),
        y0: f32,
        amp: f32,
        wavelength: f32,
        spacing: f32,
        pose: &Pose,
        tag: Tag,
    ) {
        let nx = intervals(x1 - x0, spacing);
        let nz = intervals(z1 - z0, spacing);
        let base = self.vertices.len() as u32;
        let k = TAU / wavelength;
        for iz in 0..=nz {
            let z = z0 + (z1 - z0) * iz as f32 / nz as f32;
            for ix in 0..=nx {
                let x = x0 + (x1 - x0) * ix as f32 / nx as f32;
                let y = y0 + amp * (k * x).sin();
                let slope = amp * k * (k * x).cos();
                let len = (1.0 + slope * slope).sqrt();
                let n = [slope / len, -1.0 / len, 0.0];
                self.push_vertex(pose.apply([x, y, z]), pose.rotate(n), tag);
            }
        }
        let row = nx + 1;
        for iz in 0..nz {
            for ix in 0..nx {
                let b = base + (iz * row + ix) as u32;
                let r = row as u32;
                self.push_quad([b, b + 1, b + r + 1, b + r], false, tag.instance);
            }
        }
    }

    /// Tessellates one part placed by `pose`.
    pub fn add_part(&mut self, shape: &Shape, spacing: f32, pose: &Pose, tag: Tag) {
        match *shape {
            Shape::Box { min, max } => self.add_box(min, max, spacing, pose, [Some(tag); 6], false),
            Shape::Cylinder {
                c,
                r,
                z0,
                z1,
                top,
                bottom,
            } => self.add_cylinder(c, r, z0, z1, (top, bottom), spacing, pose, tag),
            Shape::Sheet {
                x0,
                x1,
                z0,
                z1,
                y0,
                amp,
                wavelength,
            } => self.add_sheet((x0, x1, z0, z1), y0, amp, wavelength, spacing, pose, tag),
        }
    }
}
