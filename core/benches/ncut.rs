//! NCut initial masks (REFERENCE §5) of one prepared synthetic room (~80k points, several
//! hundred superpoints, simulated 32-d semantic features): the whole iterative bipartition with
//! its connected-component split and filters, as `foundobj baseline ncut` runs it per scene.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_main};
use foundobj_core::ncut::{NcutConfig, ncut_masks};
use foundobj_core::prepare::{PrepareConfig, prepare_scene};
use foundobj_core::synth::{FeatureParams, RoomParams, generate_room, simulate_sp_features};

fn bench(c: &mut Criterion) {
    let room = generate_room(1, &RoomParams::default()).expect("default room parameters are valid");
    let mut scene = prepare_scene("bench", &room.mesh, None, &PrepareConfig::default())
        .expect("a synthetic room prepares")
        .scene;
    let k = scene.num_superpoints();
    scene.sp_feature = Some(
        simulate_sp_features(&room, &scene.superpoint, k, &FeatureParams::default(), 7)
            .expect("features for every superpoint"),
    );
    let config = NcutConfig::default();
    let masks = ncut_masks(&scene, &config).expect("NCut runs on a valid scene");
    eprintln!(
        "room: {} points, {k} superpoints, {} NCut masks",
        scene.num_points(),
        masks.len()
    );
    let mut g = c.benchmark_group("ncut");
    g.sample_size(10).measurement_time(Duration::from_secs(5));
    g.bench_function(format!("room_{k}sp"), |b| {
        b.iter(|| ncut_masks(black_box(&scene), &config).unwrap())
    });
    g.finish();
}

#[allow(missing_docs)]
mod group {
    criterion::criterion_group!(benches, super::bench);
}
criterion_main!(group::benches);
