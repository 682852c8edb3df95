//! Felzenszwalb superpoints on a ScanNet-sized mesh (~81k vertices, ~154k faces), both edge
//! weights. The mesh is a deterministic synthetic room generated here: a tessellated floor,
//! four walls and a few boxes, with millimetre vertex noise and per-vertex colour jitter.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_main};
use foundobj_core::superpoints::{SegmentParams, segment_mesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A room-like mesh: vertices, colours and faces.
struct Room {
    vertices: Vec<[f32; 3]>,
    colors: Vec<[u8; 3]>,
    faces: Vec<[u32; 3]>,
}

impl Room {
    /// Adds a tessellated rectangle `o + s·u + t·v`, `s, t ∈ [0, 1]`, with `nu × nv` quads
    /// (two triangles each, alternating diagonals), noise of ±`noise` metres along `u × v`
    /// and colour `rgb` jittered by ±6.
    #[allow(clippy::too_many_arguments)]
    fn rect(
        &mut self,
        rng: &mut ChaCha8Rng,
        o: [f32; 3],
        u: [f32; 3],
        v: [f32; 3],
        nu: u32,
        nv: u32,
        rgb: [u8; 3],
        noise: f32,
    ) {
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let n = n.map(|x| x / len);
        let base = self.vertices.len() as u32;
        for j in 0..=nv {
            for i in 0..=nu {
                let (s, t) = (i as f32 / nu as f32, j as f32 / nv as f32);
                let e = rng.random_range(-noise..=noise);
                self.vertices.push(std::array::from_fn(|d| {
                    o[d] + s * u[d] + t * v[d] + e * n[d]
                }));
                self.colors
                    .push(rgb.map(|c| (c as i32 + rng.random_range(-6..=6)).clamp(0, 255) as u8));
            }
        }
        let id = |i: u32, j: u32| base + j * (nu + 1) + i;
        for j in 0..nv {
            for i in 0..nu {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                if (i + j) % 2 == 0 {
                    self.faces.push([a, b, c]);
                    self.faces.push([a, c, d]);
                } else {
                    self.faces.push([a, b, d]);
                    self.faces.push([b, c, d]);
                }
            }
        }
    }

    /// An axis-aligned box standing on the floor (five faces, no bottom), 2.5 cm tessellation.
    fn cuboid(&mut self, rng: &mut ChaCha8Rng, min: [f32; 2], size: [f32; 3], rgb: [u8; 3]) {
        let q = |x: f32| ((x / 0.025).round() as u32).max(1);
        let [x0, y0] = min;
        let [sx, sy, sz] = size;
        let (x1, y1) = (x0 + sx, y0 + sy);
        let nz = 0.001;
        self.rect(
            rng,
            [x0, y0, sz],
            [sx, 0.0, 0.0],
            [0.0, sy, 0.0],
            q(sx),
            q(sy),
            rgb,
            nz,
        );
        self.rect(
            rng,
            [x0, y0, 0.0],
            [sx, 0.0, 0.0],
            [0.0, 0.0, sz],
            q(sx),
            q(sz),
            rgb,
            nz,
        );
        self.rect(
            rng,
            [x1, y1, 0.0],
            [-sx, 0.0, 0.0],
            [0.0, 0.0, sz],
            q(sx),
            q(sz),
            rgb,
            nz,
        );
        self.rect(
            rng,
            [x1, y0, 0.0],
            [0.0, sy, 0.0],
            [0.0, 0.0, sz],
            q(sy),
            q(sz),
            rgb,
            nz,
        );
        self.rect(
            rng,
            [x0, y1, 0.0],
            [0.0, -sy, 0.0],
            [0.0, 0.0, sz],
            q(sy),
            q(sz),
            rgb,
            nz,
        );
    }
}

/// The deterministic synthetic room (80,494 vertices, 156,196 faces).
fn room() -> Room {
    let mut rng = ChaCha8Rng::seed_from_u64(20240613);
    let mut r = Room {
        vertices: Vec::new(),
        colors: Vec::new(),
        faces: Vec::new(),
    };
    let (w, d, h) = (6.0f32, 5.0f32, 2.6f32);
    let noise = 0.002;
    r.rect(
        &mut rng,
        [0.0; 3],
        [w, 0.0, 0.0],
        [0.0, d, 0.0],
        205,
        170,
        [150, 120, 90],
        noise,
    );
    let wall = [200, 200, 190];
    r.rect(
        &mut rng,
        [0.0; 3],
        [0.0, 0.0, h],
        [w, 0.0, 0.0],
        118,
        50,
        wall,
        noise,
    );
    r.rect(
        &mut rng,
        [w, d, 0.0],
        [0.0, 0.0, h],
        [-w, 0.0, 0.0],
        118,
        50,
        wall,
        noise,
    );
    r.rect(
        &mut rng,
        [0.0, d, 0.0],
        [0.0, 0.0, h],
        [0.0, -d, 0.0],
        98,
        50,
        wall,
        noise,
    );
    r.rect(
        &mut rng,
        [w, 0.0, 0.0],
        [0.0, 0.0, h],
        [0.0, d, 0.0],
        98,
        50,
        wall,
        noise,
    );
    r.cuboid(&mut rng, [0.5, 0.5], [1.2, 0.6, 0.75], [120, 60, 40]); // table
    r.cuboid(&mut rng, [2.5, 3.0], [0.5, 0.5, 0.45], [40, 60, 160]); // chair
    r.cuboid(&mut rng, [4.0, 1.0], [0.8, 0.4, 1.8], [90, 90, 90]); // cabinet
    r.cuboid(&mut rng, [1.0, 3.5], [1.8, 0.9, 0.5], [160, 40, 40]); // bed
    r
}

fn bench(c: &mut Criterion) {
    let r = room();
    eprintln!(
        "synthetic room: {} vertices, {} faces",
        r.vertices.len(),
        r.faces.len()
    );
    let mut g = c.benchmark_group("segment_mesh_room81k");
    g.sample_size(10).measurement_time(Duration::from_secs(6));
    for (name, params) in [
        ("scannet_0.01_20", SegmentParams::scannet()),
        ("foundobj_0.005_50", SegmentParams::foundobj()),
    ] {
        let segs = segment_mesh(&r.vertices, &r.faces, Some(&r.colors), &params)
            .expect("synthetic room is a valid mesh");
        let mut roots = segs.clone();
        roots.sort_unstable();
        roots.dedup();
        eprintln!("{name}: {} segments", roots.len());
        g.bench_function(name, |b| {
            b.iter(|| {
                segment_mesh(
                    black_box(&r.vertices),
                    black_box(&r.faces),
                    Some(&r.colors),
                    &params,
                )
            })
        });
    }
    g.finish();
}

/// The criterion group (a module so the macro's generated function can go undocumented).
#[allow(missing_docs)]
mod group {
    criterion::criterion_group!(benches, super::bench);
}
criterion_main!(group::benches);
