//! One synthetic object scene (REFERENCE §3.5): a main object (procedural furniture or a given
//! mesh) with a random z-rotation, a floor square, with some probability a wall behind it, and
//! with some probability clutter objects placed around or on it. Every surface is triangles
//! with an owner id: [`FLOOR`], [`WALL`], then `OBJECT_BASE + k` for object `k` (0 = main).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::super::furniture::{self, Kind, u};
use super::super::geometry::{Aabb, MeshBuilder, Part, Pose, Tag, bx, cyl, cyl_capped};
use super::ObjectDataParams;
use crate::Mesh;

/// Owner id of floor triangles.
pub const FLOOR: u32 = 0;
/// Owner id of wall triangles.
pub const WALL: u32 = 1;
/// Owner id of object 0 (the main object); object `k` has `OBJECT_BASE + k`.
pub const OBJECT_BASE: u32 = 2;

/// The classes a main object is drawn from (procedural ones; given meshes add theirs).
pub const MAIN_CLASSES: [&str; 15] = [
    "chair",
    "table",
    "desk",
    "cabinet",
    "bed",
    "sofa",
    "bookshelf",
    "counter",
    "refrigerator",
    "toilet",
    "sink",
    "bathtub",
    "otherfurniture",
    "lamp",
    "box",
];

/// An object of the scene in world coordinates.
#[derive(Debug, Clone)]
pub struct SceneObject {
    /// Class name.
    pub class: String,
    /// Triangles in world coordinates.
    pub tris: Vec<[[f32; 3]; 3]>,
    /// World bounding box of the triangles.
    pub aabb: Aabb,
}

impl SceneObject {
    /// Centre of the bounding box (the object's centre for the field targets).
    pub fn centre(&self) -> [f32; 3] {
        std::array::from_fn(|a| (self.aabb.min[a] + self.aabb.max[a]) * 0.5)
    }
}

/// The scene: objects, floor and wall triangles, and the wall plane (`y = wall_y`) if any.
#[derive(Debug, Clone)]
pub struct ObjectScene {
    /// Objects, main first.
    pub objects: Vec<SceneObject>,
    /// Floor triangles (z = 0).
    pub floor: Vec<[[f32; 3]; 3]>,
    /// Wall triangles (facing −y).
    pub wall: Vec<[[f32; 3]; 3]>,
    /// The wall plane's y, if there is a wall.
    pub wall_y: Option<f32>,
    /// Longest side of the main object (scene sizes scale with it).
    pub scale: f32,
}

fn kind_of(class: &str) -> Option<Kind> {
    Some(match class {
        "chair" => Kind::Chair,
        "table" => Kind::Table,
        "desk" => Kind::Desk,
        "cabinet" => Kind::Cabinet,
        "bed" => Kind::Bed,
        "sofa" => Kind::Sofa,
        "bookshelf" => Kind::Bookshelf,
        "counter" => Kind::Counter,
        "refrigerator" => Kind::Refrigerator,
        "toilet" => Kind::Toilet,
        "sink" => Kind::Sink,
        "bathtub" => Kind::Bathtub,
        "otherfurniture" => Kind::OtherFurniture,
        _ => return None,
    })
}

/// Parts of the two classes the room furniture lacks: a floor lamp and a box.
fn extra_parts(class: &str, rng: &mut ChaCha8Rng) -> Vec<Part> {
    if class == "lamp" {
        let h = u(rng, 0.9, 1.7);
        let r = u(rng, 0.12, 0.25);
        let shade = u(rng, 0.18, 0.35);
        vec![
            cyl_capped([0.0, 0.0], u(rng, 0.1, 0.18), 0.0, 0.03, 0),
            cyl([0.0, 0.0], 0.015, 0.03, h - shade, 0),
            cyl_capped([0.0, 0.0], r, h - shade, h, 0),
        ]
    } else {
        let (w, d, h) = (u(rng, 0.2, 0.8), u(rng, 0.2, 0.8), u(rng, 0.15, 0.7));
        vec![bx([-w / 2.0, -d / 2.0, 0.0], [w / 2.0, d / 2.0, h], 0)]
    }
}

/// Parts of a procedural object of `class` in its local frame (footprint centred, on z = 0).
pub fn procedural_parts(class: &str, rng: &mut ChaCha8Rng) -> Vec<Part> {
    match kind_of(class) {
        Some(kind) => furniture::build(kind, rng, 2.6).parts,
        None => extra_parts(class, rng),
    }
}

fn tessellate(parts: &[Part], pose: &Pose, spacing: f32) -> Vec<[[f32; 3]; 3]> {
    let mut mb = MeshBuilder {
        light: [0.0, 0.0, 1.0],
        ..MeshBuilder::default()
    };
    let tag = Tag {
        instance: 0,
        color: [0.0; 3],
    };
    for p in parts {
        mb.add_part(&p.shape, spacing, pose, tag);
    }
    mb.faces
        .iter()
        .map(|f| f.map(|i| mb.vertices[i as usize]))
        .collect()
}

fn aabb_of(tris: &[[[f32; 3]; 3]]) -> Aabb {
    let mut b = Aabb::empty();
    for t in tris {
        for &v in t {
            b.grow(v);
        }
    }
    b
}

/// A given mesh scaled to longest side `size`, footprint centred on the origin, on z = 0,
/// rotated by `yaw` and moved by `t`.
fn place_mesh(mesh: &Mesh, size: f32, yaw: f32, t: [f32; 3]) -> Vec<[[f32; 3]; 3]> {
    let local: Vec<[[f32; 3]; 3]> = mesh
        .faces
        .iter()
        .map(|f| f.map(|i| mesh.vertices[i as usize]))
        .collect();
    let b = aabb_of(&local);
    let longest = (0..3).map(|a| b.size(a)).fold(0.0f32, f32::max).max(1e-9);
    let s = size / longest;
    let shift = [
        (b.min[0] + b.max[0]) * 0.5,
        (b.min[1] + b.max[1]) * 0.5,
        b.min[2],
    ];
    let pose = Pose::new(yaw, t);
    local
        .iter()
        .map(|tri| tri.map(|v| pose.apply(std::array::from_fn(|a| (v[a] - shift[a]) * s))))
        .collect()
}

fn quad(a: [f32; 3], b: [f32; 3], c: [f32; 3], d: [f32; 3]) -> [[[f32; 3]; 3]; 2] {
    [[a, b, c], [a, c, d]]
}

/// Builds a scene around a main object of `class` (procedural) or `mesh` (given).
pub fn build_scene(
    rng: &mut ChaCha8Rng,
    params: &ObjectDataParams,
    class: &str,
    mesh: Option<&Mesh>,
) -> ObjectScene {
    let yaw = u(rng, -std::f32::consts::PI, std::f32::consts::PI);
    let main_tris = match mesh {
        Some(m) => place_mesh(m, u(rng, 0.6, 1.2), yaw, [0.0; 3]),
        None => tessellate(
            &procedural_parts(class, rng),
            &Pose::new(yaw, [0.0; 3]),
            params.tessellation,
        ),
    };
    let main = SceneObject {
        class: class.to_string(),
        aabb: aabb_of(&main_tris),
        tris: main_tris,
    };
    let scale = (0..3).map(|a| main.aabb.size(a)).fold(0.0f32, f32::max);
    let c = main.centre();
    let mut objects = vec![main];
    if rng.random_bool(params.clutter_probability) {
        let n = rng.random_range(1..=params.max_clutter);
        for _ in 0..n {
            if let Some(o) = place_clutter(rng, params, &objects, scale) {
                objects.push(o);
            }
        }
    }
    let half = u(rng, params.floor_side.0, params.floor_side.1) * scale * 0.5;
    let z = 0.0;
    let floor = quad(
        [c[0] - half, c[1] - half, z],
        [c[0] + half, c[1] - half, z],
        [c[0] + half, c[1] + half, z],
        [c[0] - half, c[1] + half, z],
    )
    .to_vec();
    let (mut wall, mut wall_y) = (Vec::new(), None);
    if rng.random_bool(params.wall_probability) {
        let y = objects
            .iter()
            .map(|o| o.aabb.max[1])
            .fold(f32::NEG_INFINITY, f32::max)
            + u(rng, 0.0, 0.03) * scale;
        let w = u(rng, params.wall_width.0, params.wall_width.1) * scale * 0.5;
        let h = u(rng, params.wall_height.0, params.wall_height.1) * scale;
        let x = c[0] + u(rng, -0.2, 0.2) * scale;
        wall = quad(
            [x - w, y, 0.0],
            [x - w, y, h],
            [x + w, y, h],
            [x + w, y, 0.0],
        )
        .to_vec();
        wall_y = Some(y);
    }
    ObjectScene {
        objects,
        floor,
        wall,
        wall_y,
        scale,
    }
}

/// A clutter object on the floor beside the others, or on top of the main object, not
/// intersecting anything placed before; `None` when no free spot was found.
fn place_clutter(
    rng: &mut ChaCha8Rng,
    params: &ObjectDataParams,
    placed: &[SceneObject],
    scale: f32,
) -> Option<SceneObject> {
    let class = if rng.random_bool(0.4) {
        ["chair", "cabinet", "otherfurniture", "table", "lamp"][rng.random_range(0..5)]
    } else {
        "box"
    };
    let parts = procedural_parts(class, rng);
    let local = tessellate(&parts, &Pose::identity(), params.tessellation);
    let lb = aabb_of(&local);
    let main = &placed[0].aabb;
    for _ in 0..20 {
        let yaw = u(rng, -std::f32::consts::PI, std::f32::consts::PI);
        let on_top = class == "box" && rng.random_bool(0.3);
        let t = if on_top {
            [
                u(rng, main.min[0], main.max[0]),
                u(rng, main.min[1], main.max[1]),
                main.max[2],
            ]
        } else {
            let r = u(rng, 0.3, 0.75) * scale + 0.5 * lb.size(0).max(lb.size(1));
            let phi = u(rng, 0.0, std::f32::consts::TAU);
            let mc = placed[0].centre();
            [mc[0] + r * phi.cos(), mc[1] + r * phi.sin(), 0.0]
        };
        let pose = Pose::new(yaw, t);
        let b = pose.transform_aabb(&lb);
        if placed.iter().any(|o| o.aabb.overlaps(&b, 0.0)) {
            continue;
        }
        let tris: Vec<[[f32; 3]; 3]> = local.iter().map(|tr| tr.map(|v| pose.apply(v))).collect();
        return Some(SceneObject {
            class: class.to_string(),
            aabb: aabb_of(&tris),
            tris,
        });
    }
    None
}
