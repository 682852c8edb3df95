//! Felzenszwalb superpoints on a ScanNet-sized mesh (~81k vertices), both edge weights. The
//! mesh is a room of the project's synthetic generator ([`foundobj_core::synth`]), the first
//! seed whose room lands between 78k and 85k vertices, so the figure compares with ScanNet's
//! C++ Segmentator on an 81k-vertex / 154k-face scan.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_main};
use foundobj_core::superpoints::{SegmentParams, segment_mesh};
use foundobj_core::synth::{RoomParams, SynthRoom, generate_room};

/// The first synthetic room of 78k–85k vertices.
fn room() -> SynthRoom {
    let params = RoomParams {
        min_points: 78_000,
        max_points: 97_500,
        ..RoomParams::default()
    };
    (0..100u64)
        .map(|seed| generate_room(seed, &params).expect("default room parameters are valid"))
        .find(|r| (78_000..=85_000).contains(&r.mesh.len()))
        .expect("one of 100 seeds gives a room of 78k–85k vertices")
}

fn bench(c: &mut Criterion) {
    let r = room();
    let mesh = &r.mesh;
    eprintln!(
        "synthetic room: {} vertices, {} faces",
        mesh.len(),
        mesh.faces.len()
    );
    let mut g = c.benchmark_group("segment_mesh_room81k");
    g.sample_size(10).measurement_time(Duration::from_secs(6));
    for (name, params) in [
        ("scannet_0.01_20", SegmentParams::scannet()),
        ("foundobj_0.005_50", SegmentParams::foundobj()),
    ] {
        let segs = segment_mesh(&mesh.vertices, &mesh.faces, mesh.colors.as_deref(), &params)
            .expect("synthetic room is a valid mesh");
        let mut roots = segs.clone();
        roots.sort_unstable();
        roots.dedup();
        eprintln!("{name}: {} segments", roots.len());
        g.bench_function(name, |b| {
            b.iter(|| {
                segment_mesh(
                    black_box(&mesh.vertices),
                    black_box(&mesh.faces),
                    mesh.colors.as_deref(),
                    &params,
                )
            })
        });
    }
    g.finish();
}

#[allow(missing_docs)]
mod group {
    criterion::criterion_group!(benches, super::bench);
}
criterion_main!(group::benches);
