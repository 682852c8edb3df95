//! PLY and scene-file IO on a 150k-vertex mesh / scene.
#![allow(missing_docs)] // `criterion_group!` generates an undocumented function

use std::io::Cursor;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use foundobj_core::ply::{PlyEncoding, read_ply_from, write_ply_to};
use foundobj_core::scene_file::{read_scene, write_scene};
use foundobj_core::{Csr, Features, Mesh, Scene};

/// A 387 × 388 grid (150,156 vertices, ~299k triangles) with colours, alpha and normals.
fn grid_mesh() -> Mesh {
    let (w, h) = (387u32, 388u32);
    let mut m = Mesh::default();
    for y in 0..h {
        for x in 0..w {
            let (fx, fy) = (x as f32 * 0.01, y as f32 * 0.01);
            m.vertices
                .push([fx, fy, (fx * 3.0).sin() * (fy * 2.0).cos() * 0.1]);
        }
    }
    let n = m.vertices.len();
    m.colors = Some(
        (0..n)
            .map(|i| [i as u8, (i / 7) as u8, (i / 13) as u8])
            .collect(),
    );
    m.alpha = Some(vec![255; n]);
    m.normals = Some(vec![[0.0, 0.0, 1.0]; n]);
    for y in 0..h - 1 {
        for x in 0..w - 1 {
            let i = y * w + x;
            m.faces.push([i, i + 1, i + w]);
            m.faces.push([i + 1, i + w + 1, i + w]);
        }
    }
    m
}

fn scene_of(mesh: &Mesh) -> Scene {
    let n = mesh.vertices.len();
    let k = n / 100;
    let superpoint: Vec<u32> = (0..n).map(|i| (i / 100).min(k - 1) as u32).collect();
    let rows: Vec<Vec<u32>> = (0..k)
        .map(|s| {
            [s.wrapping_sub(1), s + 1]
                .into_iter()
                .filter(|&j| j < k)
                .map(|j| j as u32)
                .collect()
        })
        .collect();
    Scene {
        name: "bench".into(),
        xyz: mesh.vertices.clone(),
        rgb: mesh.colors.clone().unwrap_or_default(),
        normal: mesh.normals.clone().unwrap_or_default(),
        superpoint,
        sp_feature: Some(Features::new(k, 64, vec![0.25; k * 64]).unwrap()),
        neighbours: Csr::from_rows(&rows),
        adjacency: Csr::from_rows(&rows),
        faces: Some(mesh.faces.clone()),
    }
}

fn bench(c: &mut Criterion) {
    let mesh = grid_mesh();
    let origin = Path::new("bench.ply");
    let mut g = c.benchmark_group("ply_150k");
    for (name, enc) in [
        ("binary_le", PlyEncoding::BinaryLittleEndian),
        ("binary_be", PlyEncoding::BinaryBigEndian),
        ("ascii", PlyEncoding::Ascii),
    ] {
        let mut bytes = Vec::new();
        write_ply_to(&mut bytes, &mesh, enc).unwrap();
        g.bench_function(format!("read_{name}"), |b| {
            b.iter(|| read_ply_from(Cursor::new(&bytes), origin).unwrap())
        });
        g.bench_function(format!("write_{name}"), |b| {
            b.iter(|| {
                let mut out = Vec::with_capacity(bytes.len());
                write_ply_to(&mut out, &mesh, enc).unwrap();
                out
            })
        });
    }
    g.finish();

    let scene = scene_of(&mesh);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench.safetensors");
    write_scene(&path, &scene).unwrap();
    let mut g = c.benchmark_group("scene_150k");
    g.bench_function("read_scene", |b| b.iter(|| read_scene(&path).unwrap()));
    g.bench_function("write_scene", |b| {
        b.iter(|| write_scene(&path, &scene).unwrap())
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
