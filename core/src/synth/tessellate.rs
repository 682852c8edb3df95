//! A room layout as a scan: tessellation, contact occlusion, holes, an unobserved region,
//! sensor noise, and the labels of every vertex. The steps draw from one random generator
//! in a fixed order, so a seed gives the same room byte for byte.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::furniture::u;
use super::geometry::{Aabb, MeshBuilder, Pose, Shape, Tag};
use super::objects::raycast::{cross, norm, sub};
use super::room::{Layout, object_spacing};
use super::{RoomParams, SynthObject, SynthRoom};
use crate::Mesh;

/// A face is hidden when a point this far in front of it lies inside a solid part.
const CONTACT_PUSH: f32 = 0.012;
/// A face is hidden when a point this far in front of it lies behind a wall or under the floor.
const WALL_PUSH: f32 = 0.03;

/// A solid part in world coordinates, for contact occlusion.
struct Solid {
    shape: Shape,
    pose: Pose,
    aabb: Aabb,
}

/// Uniform xy grid over the solids' bounding boxes.
struct SolidGrid {
    cell: f32,
    nx: usize,
    ny: usize,
    cells: Vec<Vec<u32>>,
}

impl SolidGrid {
    fn new(solids: &[Solid], size: [f32; 3]) -> Self {
        let cell = 0.25;
        let nx = (size[0] / cell).ceil() as usize + 1;
        let ny = (size[1] / cell).ceil() as usize + 1;
        let mut cells = vec![Vec::new(); nx * ny];
        for (i, s) in solids.iter().enumerate() {
            let (x0, y0) = (
                Self::idx(s.aabb.min[0], cell, nx),
                Self::idx(s.aabb.min[1], cell, ny),
            );
            let (x1, y1) = (
                Self::idx(s.aabb.max[0], cell, nx),
                Self::idx(s.aabb.max[1], cell, ny),
            );
            for y in y0..=y1 {
                for x in x0..=x1 {
                    cells[y * nx + x].push(i as u32);
                }
            }
        }
        SolidGrid {
            cell,
            nx,
            ny,
            cells,
        }
    }

    fn idx(v: f32, cell: f32, n: usize) -> usize {
        ((v / cell).floor().max(0.0) as usize).min(n - 1)
    }

    fn candidates(&self, p: [f32; 3]) -> &[u32] {
        let x = Self::idx(p[0], self.cell, self.nx);
        let y = Self::idx(p[1], self.cell, self.ny);
        &self.cells[y * self.nx + x]
    }
}

/// The room's surfaces before anything is hidden: the mesh, the instances (floor, walls,
/// ceiling, then the furniture), and the solid parts that hide faces in contact.
struct Surfaces {
    mb: MeshBuilder,
    /// The part of every face (an index into `parts`).
    face_part: Vec<u32>,
    parts: Vec<PartInfo>,
    objects: Vec<SynthObject>,
    solids: Vec<Solid>,
    walls: [u32; 4],
    ceiling: Option<u32>,
}

/// Tessellates the shell and every furniture part (furniture spacing scaled by `mult`).
fn surfaces(layout: &Layout, spacing: f32, mult: &[f32]) -> Surfaces {
    let [w, d, h] = layout.size;
    let mut objects: Vec<SynthObject> = Vec::new();
    let mut structural = |nyu40: u32, name: &'static str| {
        objects.push(SynthObject {
            instance: objects.len() as u32,
            nyu40,
            class_name: name,
            bbox_min: [0.0; 3],
            bbox_max: [0.0; 3],
        });
        objects.len() as u32 - 1
    };
    let floor = structural(2, "floor");
    let walls = [0, 1, 2, 3].map(|_| structural(1, "wall"));
    let ceiling = layout.ceiling.then(|| structural(22, "ceiling"));

    let mut mb = MeshBuilder {
        light: layout.light,
        ..MeshBuilder::default()
    };
    let tag = |instance: u32, color: [f32; 3]| Tag { instance, color };
    mb.add_box(
        [0.0; 3],
        [w, d, h],
        spacing,
        &Pose::identity(),
        [
            Some(tag(floor, layout.floor_color)),
            Some(tag(walls[0], layout.wall_colors[0])),
            Some(tag(walls[1], layout.wall_colors[1])),
            Some(tag(walls[2], layout.wall_colors[2])),
            Some(tag(walls[3], layout.wall_colors[3])),
            ceiling.map(|c| tag(c, layout.ceiling_color)),
        ],
        true,
    );
    // The shell's sides are parts of their own instances.
    let mut parts: Vec<PartInfo> = (0..objects.len() as u32)
        .map(|instance| PartInfo {
            instance,
            index: 0,
            material: 0,
        })
        .collect();
    let mut face_part = mb.face_instance.clone();
    let mut solids = Vec::new();
    for (o, p) in layout.placed.iter().enumerate() {
        let instance = objects.len() as u32;
        objects.push(SynthObject {
            instance,
            nyu40: p.furn.kind.nyu40(),
            class_name: p.furn.kind.name(),
            bbox_min: [0.0; 3],
            bbox_max: [0.0; 3],
        });
        let s = object_spacing(&p.furn, spacing, mult[o]);
        for (index, part) in p.furn.parts.iter().enumerate() {
            let color = p
                .furn
                .palette
                .get(part.color)
                .copied()
                .unwrap_or([128.0; 3]);
            mb.add_part(&part.shape, s, &p.pose, tag(instance, color));
            face_part.resize(mb.faces.len(), parts.len() as u32);
            parts.push(PartInfo {
                instance,
                index: index as u32,
                material: part.color as u32,
            });
            if !matches!(part.shape, Shape::Sheet { .. }) {
                solids.push(Solid {
                    shape: part.shape,
                    pose: p.pose,
                    aabb: p.pose.transform_aabb(&part.shape.aabb()),
                });
            }
        }
    }
    Surfaces {
        mb,
        face_part,
        parts,
        objects,
        solids,
        walls,
        ceiling,
    }
}

/// Contact occlusion: which faces stay (not degenerate, not facing a wall or the floor at
/// close range, not touching another solid), and every face's centroid.
fn occlude(s: &Surfaces, size: [f32; 3]) -> (Vec<bool>, Vec<[f32; 3]>) {
    let [w, d, h] = size;
    let grid = SolidGrid::new(&s.solids, size);
    let nf = s.mb.faces.len();
    let mut alive = vec![true; nf];
    let mut centroid = vec![[0.0f32; 3]; nf];
    for (fi, f) in s.mb.faces.iter().enumerate() {
        let [a, b, c] = f.map(|v| s.mb.vertices[v as usize]);
        let cen = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
        centroid[fi] = cen;
        let n = cross(sub(b, a), sub(c, a));
        let len = norm(n);
        if len <= 0.0 {
            alive[fi] = false;
            continue;
        }
        let n = n.map(|v| v / len);
        let q = [0, 1, 2].map(|k| cen[k] + n[k] * WALL_PUSH);
        if q[0] < 0.0 || q[1] < 0.0 || q[2] < 0.0 || q[0] > w || q[1] > d || q[2] > h {
            alive[fi] = false;
            continue;
        }
        let p = [0, 1, 2].map(|k| cen[k] + n[k] * CONTACT_PUSH);
        let hidden = grid.candidates(p).iter().any(|&si| {
            let solid = &s.solids[si as usize];
            solid.aabb.contains(p) && solid.shape.contains(solid.pose.inverse_apply(p), 0.001)
        });
        if hidden {
            alive[fi] = false;
        }
    }
    (alive, centroid)
}

/// Holes: up to `max_holes` balls of faces removed, never more than 30 % of an instance's
/// remaining faces.
fn punch_holes(
    face_instance: &[u32],
    num_instances: usize,
    centroid: &[[f32; 3]],
    alive: &mut [bool],
    max_holes: usize,
    rng: &mut ChaCha8Rng,
) {
    let nf = alive.len();
    let mut alive_count = vec![0usize; num_instances];
    for (fi, &a) in alive.iter().enumerate() {
        if a {
            alive_count[face_instance[fi] as usize] += 1;
        }
    }
    let holes = rng.random_range(0..=max_holes);
    let mut in_hole = vec![false; nf];
    for _ in 0..holes {
        let Some(centre) = (0..50)
            .map(|_| rng.random_range(0..nf))
            .find(|&fi| alive[fi])
            .map(|fi| centroid[fi])
        else {
            continue;
        };
        let r = u(rng, 0.08, 0.3);
        let mut hit = vec![0usize; num_instances];
        for fi in 0..nf {
            let dd = sub(centroid[fi], centre);
            in_hole[fi] = alive[fi] && dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2] < r * r;
            if in_hole[fi] {
                hit[face_instance[fi] as usize] += 1;
            }
        }
        for fi in 0..nf {
            let inst = face_instance[fi] as usize;
            if in_hole[fi] && hit[inst] * 10 <= alive_count[inst] * 3 {
                alive[fi] = false;
            }
        }
        for (i, c) in alive_count.iter_mut().enumerate() {
            if hit[i] * 10 <= *c * 3 {
                *c -= hit[i];
            }
        }
    }
}

/// A partially unobserved region (with `probability`): the upper part of one wall section
/// and the ceiling next to it, as a scan that never looked up there.
fn leave_unobserved(
    s: &Surfaces,
    size: [f32; 3],
    centroid: &[[f32; 3]],
    alive: &mut [bool],
    probability: f64,
    rng: &mut ChaCha8Rng,
) {
    if !rng.random_bool(probability) {
        return;
    }
    let [w, d, h] = size;
    let wi = rng.random_range(0..4usize);
    let len_wall = if wi < 2 { w } else { d };
    let seg = u(rng, 1.0, 2.5).min(len_wall);
    let a = u(rng, 0.0, len_wall - seg);
    let z0 = u(rng, 1.5, 2.2).min(h - 0.3);
    let reach = u(rng, 0.5, 1.5);
    for (fi, c) in centroid.iter().enumerate() {
        let inst = s.mb.face_instance[fi];
        let along = if wi < 2 { c[0] } else { c[1] };
        let dist = [c[1], d - c[1], c[0], w - c[0]][wi];
        let on_wall = inst == s.walls[wi] && c[2] > z0;
        let on_ceiling = Some(inst) == s.ceiling && dist < reach;
        if (on_wall || on_ceiling) && along >= a && along <= a + seg {
            alive[fi] = false;
        }
    }
}

/// The faces that stay and the vertices they reference (renumbered): vertices, colours,
/// instances, faces.
#[allow(clippy::type_complexity)]
fn compact(
    mb: &MeshBuilder,
    alive: &[bool],
) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, Vec<u32>, Vec<[u32; 3]>) {
    let mut remap = vec![u32::MAX; mb.vertices.len()];
    let mut faces = Vec::with_capacity(mb.faces.len());
    let mut kept = 0u32;
    for (fi, f) in mb.faces.iter().enumerate() {
        if !alive[fi] {
            continue;
        }
        for &v in f {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = kept;
                kept += 1;
            }
        }
        faces.push(f.map(|v| remap[v as usize]));
    }
    let n = kept as usize;
    let mut vertices = vec![[0.0f32; 3]; n];
    let mut colors = vec![[0.0f32; 3]; n];
    let mut instance = vec![0u32; n];
    for (old, &new) in remap.iter().enumerate() {
        if new != u32::MAX {
            vertices[new as usize] = mb.vertices[old];
            colors[new as usize] = mb.colors[old];
            instance[new as usize] = mb.vertex_instance[old];
        }
    }
    (vertices, colors, instance, faces)
}

/// Sensor noise: every vertex moved along its normal, every colour channel perturbed.
fn add_noise(
    vertices: &mut [[f32; 3]],
    faces: &[[u32; 3]],
    colors: &[[f32; 3]],
    params: &RoomParams,
    rng: &mut ChaCha8Rng,
) -> Vec<[u8; 3]> {
    let mut normals = vec![[0.0f32; 3]; vertices.len()];
    for f in faces {
        let [a, b, c] = f.map(|v| vertices[v as usize]);
        let fnrm = cross(sub(b, a), sub(c, a));
        for &v in f {
            let nv = &mut normals[v as usize];
            for k in 0..3 {
                nv[k] += fnrm[k];
            }
        }
    }
    for (p, nrm) in vertices.iter_mut().zip(&normals) {
        let len = norm(*nrm);
        let g: f32 = rng.sample(StandardNormal);
        if len > 0.0 {
            let s = g * params.noise_sigma / len;
            for k in 0..3 {
                p[k] += nrm[k] * s;
            }
        }
    }
    colors
        .iter()
        .map(|c| {
            c.map(|v| {
                let g: f32 = rng.sample(StandardNormal);
                (v + g * params.color_noise).round().clamp(0.0, 255.0) as u8
            })
        })
        .collect()
}

/// Tessellates the layout at `spacing` (furniture spacing scaled by `mult`), drops hidden
/// faces and holes, adds sensor noise, and labels the result.
pub(super) fn tessellate(
    layout: &Layout,
    spacing: f32,
    mult: &[f32],
    params: &RoomParams,
    rng: &mut ChaCha8Rng,
) -> SynthRoom {
    let surfaces = surfaces(layout, spacing, mult);
    let (mut alive, centroid) = occlude(&surfaces, layout.size);
    punch_holes(
        &surfaces.mb.face_instance,
        surfaces.objects.len(),
        &centroid,
        &mut alive,
        params.max_holes,
        rng,
    );
    leave_unobserved(
        &surfaces,
        layout.size,
        &centroid,
        &mut alive,
        params.unobserved_probability,
        rng,
    );
    let (mut vertices, colors_f, instance, faces) = compact(&surfaces.mb, &alive);
    let colors = add_noise(&mut vertices, &faces, &colors_f, params, rng);

    let mut objects = surfaces.objects;
    let nyu40 = label(&mut objects, &vertices, &instance);
    SynthRoom {
        mesh: Mesh {
            vertices,
            colors: Some(colors),
            alpha: None,
            normals: None,
            faces,
        },
        nyu40,
        instance,
        objects,
    }
}

/// One part of a room's surfaces: a furniture part or a side of the shell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct PartInfo {
    /// Instance index (into the room's objects).
    pub instance: u32,
    /// Index of the part in its object's part list (0 for the shell's sides).
    pub index: u32,
    /// Palette index of the part's colour in its object (its material).
    pub material: u32,
}

/// A room's clean surfaces as a triangle soup for a virtual scanner: every face the contact
/// occlusion keeps, its part, and its shaded colour.
#[derive(Debug, Clone)]
pub(super) struct World {
    /// Triangles in metres.
    pub tris: Vec<[[f32; 3]; 3]>,
    /// Shaded linear colour per triangle (0..255).
    pub colors: Vec<[f32; 3]>,
    /// Part of every triangle (an index into `parts`).
    pub part: Vec<u32>,
    /// Every part.
    pub parts: Vec<PartInfo>,
    /// Every labelled object (bounding boxes unset).
    pub objects: Vec<SynthObject>,
}

/// The layout's surfaces at `spacing`, without the faces hidden by contact.
pub(super) fn world(layout: &Layout, spacing: f32) -> World {
    let mult = vec![1.0f32; layout.furniture_count()];
    let s = surfaces(layout, spacing, &mult);
    let (alive, _) = occlude(&s, layout.size);
    let mut out = World {
        tris: Vec::new(),
        colors: Vec::new(),
        part: Vec::new(),
        parts: s.parts.clone(),
        objects: s.objects.clone(),
    };
    for (fi, f) in s.mb.faces.iter().enumerate() {
        if !alive[fi] {
            continue;
        }
        out.tris.push(f.map(|v| s.mb.vertices[v as usize]));
        let c = f.map(|v| s.mb.colors[v as usize]);
        out.colors
            .push([0, 1, 2].map(|k| (c[0][k] + c[1][k] + c[2][k]) / 3.0));
        out.part.push(s.face_part[fi]);
    }
    out
}

/// Sets every object's bounding box from its labelled vertices and returns every vertex's
/// NYU40 class.
pub(super) fn label(
    objects: &mut [SynthObject],
    vertices: &[[f32; 3]],
    instance: &[u32],
) -> Vec<u32> {
    let mut boxes = vec![Aabb::empty(); objects.len()];
    for (p, &i) in vertices.iter().zip(instance) {
        boxes[i as usize].grow(*p);
    }
    for (o, b) in objects.iter_mut().zip(&boxes) {
        o.bbox_min = b.min;
        o.bbox_max = b.max;
    }
    instance
        .iter()
        .map(|&i| objects[i as usize].nyu40)
        .collect()
}
