//! A small synthetic scene with rendered RGB-D frames from known poses: a wall with a box in
//! front of it, seen by three cameras. The box occludes part of the wall from camera 0; a
//! floor patch behind the cameras is seen by none. Shared by the projection tests and bench.
// Included (`#[path]`) by several test and bench targets; each uses a part of it.
#![allow(dead_code)]

use std::path::Path;

use foundobj_core::features::camera::{Intrinsics, Pose};
use foundobj_core::features::image_io::{write_color, write_depth};
use foundobj_core::features::render::{RenderedFrame, look_at, render};
use foundobj_core::synth::objects::raycast::RayCaster;
use foundobj_core::{Csr, Scene};

/// Owner colours: wall, box front, rest of the box.
pub const COLORS: [[u8; 3]; 3] = [[200, 60, 60], [60, 60, 200], [60, 200, 60]];
/// Superpoint of the floor patch behind the cameras, which no camera sees.
pub const HIDDEN_SUPERPOINT: u32 = 4;

/// The scene, its surface owner per point, and its frames.
pub struct RgbdScene {
    /// The prepared scene (empty neighbour graphs).
    pub scene: Scene,
    /// Surface owner of every point (index into [`COLORS`]).
    pub owner: Vec<u32>,
    /// Shared intrinsics of colour and depth.
    pub k: Intrinsics,
    /// Frame `(width, height)`.
    pub size: (u32, u32),
    /// Camera eyes, poses and rendered frames.
    pub frames: Vec<([f64; 3], Pose, RenderedFrame)>,
    /// The ray caster over the scene's triangles.
    pub caster: RayCaster,
}

/// A parallelogram face: origin, two edges, owner.
type Face = ([f32; 3], [f32; 3], [f32; 3], u32);

fn quad(o: [f32; 3], a: [f32; 3], b: [f32; 3]) -> [[[f32; 3]; 3]; 2] {
    let p = |s: f32, t: f32| std::array::from_fn(|i| o[i] + s * a[i] + t * b[i]);
    [
        [p(0.0, 0.0), p(1.0, 0.0), p(1.0, 1.0)],
        [p(0.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)],
    ]
}

/// Builds the scene with points every `spacing` metres on each face and `size` frames.
pub fn build(spacing: f32, size: (u32, u32)) -> RgbdScene {
    let (x0, x1, y0, y1, z0, z1) = (-0.3f32, 0.3, 0.8, 1.6, 0.4, 1.0);
    let faces: Vec<Face> = vec![
        ([-1.5, 2.0, 0.0], [3.0, 0.0, 0.0], [0.0, 0.0, 1.5], 0), // wall
        ([x0, y0, z0], [x1 - x0, 0.0, 0.0], [0.0, 0.0, z1 - z0], 1), // box front
        ([x0, y1, z0], [x1 - x0, 0.0, 0.0], [0.0, 0.0, z1 - z0], 2), // box back
        ([x0, y0, z0], [0.0, y1 - y0, 0.0], [0.0, 0.0, z1 - z0], 2), // left side
        ([x1, y0, z0], [0.0, y1 - y0, 0.0], [0.0, 0.0, z1 - z0], 2), // right side
        ([x0, y0, z1], [x1 - x0, 0.0, 0.0], [0.0, y1 - y0, 0.0], 2), // top
        ([x0, y0, z0], [x1 - x0, 0.0, 0.0], [0.0, y1 - y0, 0.0], 2), // bottom
        ([-0.5, -2.6, 0.0], [1.0, 0.0, 0.0], [0.0, 0.4, 0.0], 2), // floor behind the cameras
    ];
    let mut tris = Vec::new();
    let mut tri_owner = Vec::new();
    let mut xyz = Vec::new();
    let mut owner = Vec::new();
    let mut superpoint = Vec::new();
    let mut normal = Vec::new();
    for (f, &(o, a, b, own)) in faces.iter().enumerate() {
        for t in quad(o, a, b) {
            tris.push(t);
            tri_owner.push(own);
        }
        let len = |v: [f32; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let (na, nb) = (
            (len(a) / spacing).round() as usize,
            (len(b) / spacing).round() as usize,
        );
        let n = {
            let c = [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ];
            let l = len(c);
            [c[0] / l, c[1] / l, c[2] / l]
        };
        for i in 0..=na {
            for j in 0..=nb {
                let (s, t) = (i as f32 / na as f32, j as f32 / nb as f32);
                let p: [f32; 3] = std::array::from_fn(|c| o[c] + s * a[c] + t * b[c]);
                xyz.push(p);
                owner.push(own);
                normal.push(n);
                superpoint.push(match f {
                    0 if p[0] < -0.5 => 0,
                    0 if p[0] < 0.5 => 1,
                    0 => 2,
                    1 => 3,
                    7 => HIDDEN_SUPERPOINT,
                    _ => 5,
                });
            }
        }
    }
    let k = Intrinsics {
        fx: 0.6 * size.0 as f64,
        fy: 0.6 * size.0 as f64,
        cx: (size.0 as f64 - 1.0) / 2.0,
        cy: (size.1 as f64 - 1.0) / 2.0,
    };
    let caster = RayCaster::new(tris, tri_owner);
    let cameras = [
        ([0.0, -1.0, 0.7], [0.0, 2.0, 0.7]),
        ([1.6, -0.6, 0.9], [-0.1, 2.0, 0.6]),
        ([-1.4, -0.8, 1.1], [0.2, 2.0, 0.7]),
    ];
    let frames = cameras
        .iter()
        .map(|&(eye, target)| {
            let pose = look_at(eye, target);
            let frame = render(&caster, &COLORS, &pose, &k, size);
            (eye, pose, frame)
        })
        .collect();
    let sps = 6;
    let scene = Scene {
        name: "scene0000_00".into(),
        rgb: owner.iter().map(|&o| COLORS[o as usize]).collect(),
        xyz,
        normal,
        superpoint,
        sp_feature: None,
        neighbours: Csr::from_rows(&vec![Vec::<u32>::new(); sps]),
        adjacency: Csr::from_rows(&vec![Vec::<u32>::new(); sps]),
        faces: None,
    };
    RgbdScene {
        scene,
        owner,
        k,
        size,
        frames,
        caster,
    }
}

/// Writes the frames in OpenScene's `scannet_2d` layout under `root`: `intrinsics.txt` and
/// `<scene>/{color,depth,pose}/<i>.{png,png,txt}` (depth in millimetres).
pub fn write_frames(root: &Path, s: &RgbdScene) {
    let dir = root.join(&s.scene.name);
    for sub in ["color", "depth", "pose"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    let k = &s.k;
    std::fs::write(
        root.join("intrinsics.txt"),
        format!(
            "{} 0 {} 0\n0 {} {} 0\n0 0 1 0\n0 0 0 1\n",
            k.fx, k.cx, k.fy, k.cy
        ),
    )
    .unwrap();
    for (i, (_, pose, frame)) in s.frames.iter().enumerate() {
        write_color(&dir.join("color").join(format!("{i}.png")), &frame.color).unwrap();
        write_depth(
            &dir.join("depth").join(format!("{i}.png")),
            &frame.depth,
            1000.0,
        )
        .unwrap();
        let m = pose.0;
        let text: String = (0..4)
            .map(|r| {
                (0..4)
                    .map(|c| format!("{:.17}", m[(r, c)]))
                    .collect::<Vec<_>>()
                    .join(" ")
                    + "\n"
            })
            .collect();
        std::fs::write(dir.join("pose").join(format!("{i}.txt")), text).unwrap();
    }
}
