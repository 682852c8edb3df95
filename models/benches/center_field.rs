//! Geometric verification per candidate (normalise, occupancy, forward, gate, DBSCAN) for the
//! `small` and `full` networks at batch 1 and 16, on synthetic object scans.
//!
//! `small` uses the shipped checkpoint when it exists (so the gate opens and DBSCAN runs as
//! in use), `full` random weights with a random head (TRELLIS encoder shapes; no trained
//! decoder exists). One libtorch thread unless `FOUNDOBJ_BENCH_THREADS` says otherwise.

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use foundobj_core::synth::objects::{ObjectDataParams, SampleKind, generate_object_samples};
use foundobj_models::center_field::{CenterField, CenterFieldConfig, default_checkpoint};
use tch::{Device, Kind, Tensor};

fn candidates(n: usize) -> Vec<Vec<[f32; 3]>> {
    let params = ObjectDataParams::default();
    let mut out = Vec::new();
    let mut seed = 0;
    while out.len() < n {
        for s in generate_object_samples(seed, &params, &[]) {
            if matches!(s.kind, SampleKind::Object | SampleKind::Box) && s.points.len() < 6000 {
                out.push(s.points);
            }
        }
        seed += 1;
    }
    out.truncate(n);
    out
}

fn network(name: &str) -> CenterField {
    let shipped = default_checkpoint();
    if name == "small" && shipped.exists() {
        return CenterField::load(&shipped, Device::Cpu).expect("shipped checkpoint loads");
    }
    let net = CenterField::new(CenterFieldConfig::preset(name).unwrap(), 0, Device::Cpu).unwrap();
    tch::no_grad(|| {
        for (n, mut v) in net.var_store().variables() {
            if n.starts_with("decoder.head.") {
                v.copy_(&(Tensor::randn(v.size(), (Kind::Float, Device::Cpu)) * 0.05));
            }
        }
    });
    net
}

fn bench(c: &mut Criterion) {
    let threads = std::env::var("FOUNDOBJ_BENCH_THREADS")
        .ok()
        .and_then(|t| t.parse().ok())
        .unwrap_or(1);
    tch::set_num_threads(threads);
    let cands = candidates(16);
    let mean = cands.iter().map(Vec::len).sum::<usize>() / cands.len();
    let mut group = c.benchmark_group(format!("center_field_verify_{threads}thr_{mean}pts"));
    group.sample_size(10);
    for name in ["small", "full"] {
        let net = network(name);
        for batch in [1usize, 16] {
            let refs: Vec<&[[f32; 3]]> = cands[..batch].iter().map(Vec::as_slice).collect();
            group.throughput(Throughput::Elements(batch as u64));
            group.bench_with_input(BenchmarkId::new(name, batch), &refs, |b, refs| {
                b.iter(|| net.verify_batch(refs).unwrap())
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
