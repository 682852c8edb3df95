//! Geometric verification per candidate (normalise, occupancy, forward, gate, DBSCAN) for the
//! `small` and `full` networks at batch 1 and 16, on synthetic object scans, and the network
//! alone (`<name>_field`: occupancy and forward at batch 16, no gate or DBSCAN).
//!
//! `small` uses the shipped checkpoint when it exists (so the gate opens and DBSCAN runs as
//! in use), `full` random weights with a random head (TRELLIS encoder shapes; no trained
//! decoder exists). One libtorch thread unless `FOUNDOBJ_BENCH_THREADS` says otherwise.
//!
//! Set `FOUNDOBJ_CF_DUMP=<dir>` to write the 16 candidates (`candidate_NN.txt`, `x y z` per
//! line, exact round-trip decimals) and the `small` network's verdicts (`verdicts.txt`, `pass
//! clusters` per line) for timing the PyTorch statement of the same network on the same points
//! (`scripts/bench-reference.sh`).

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use std::path::Path;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use foundobj_core::synth::objects::{ObjectDataParams, SampleKind, generate_object_samples};
use foundobj_models::center_field::verify::normalise;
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

fn dump(dir: &Path, cands: &[Vec<[f32; 3]>], net: &CenterField) {
    std::fs::create_dir_all(dir).expect("dump dir");
    for (i, c) in cands.iter().enumerate() {
        let text: String = c
            .iter()
            .map(|p| format!("{} {} {}\n", p[0], p[1], p[2]))
            .collect();
        std::fs::write(dir.join(format!("candidate_{i:02}.txt")), text).expect("dump");
    }
    let refs: Vec<&[[f32; 3]]> = cands.iter().map(Vec::as_slice).collect();
    let verdicts: String = net
        .verify_batch(&refs)
        .unwrap()
        .iter()
        .map(|v| format!("{} {}\n", v.pass, v.clusters))
        .collect();
    std::fs::write(dir.join("verdicts.txt"), verdicts).expect("dump");
}

fn bench(c: &mut Criterion) {
    let threads = std::env::var("FOUNDOBJ_BENCH_THREADS")
        .ok()
        .and_then(|t| t.parse().ok())
        .unwrap_or(1);
    tch::set_num_threads(threads);
    let cands = candidates(16);
    let mean = cands.iter().map(Vec::len).sum::<usize>() / cands.len();
    // The network alone (occupancy and forward of normalised sets, no gate or DBSCAN), the
    // part to set beside PyTorch's.
    let unit: Vec<Vec<[f32; 3]>> = cands.iter().map(|c| normalise(c).unwrap()).collect();
    let sets: Vec<&[[f32; 3]]> = unit.iter().map(Vec::as_slice).collect();
    let mut group = c.benchmark_group(format!("center_field_verify_{threads}thr_{mean}pts"));
    group.sample_size(10);
    for name in ["small", "full"] {
        let net = network(name);
        if let (Some(dir), "small") = (std::env::var_os("FOUNDOBJ_CF_DUMP"), name) {
            dump(Path::new(&dir), &cands, &net);
        }
        for batch in [1usize, 16] {
            let refs: Vec<&[[f32; 3]]> = cands[..batch].iter().map(Vec::as_slice).collect();
            group.throughput(Throughput::Elements(batch as u64));
            group.bench_with_input(BenchmarkId::new(name, batch), &refs, |b, refs| {
                b.iter(|| net.verify_batch(refs).unwrap())
            });
        }
        group.throughput(Throughput::Elements(sets.len() as u64));
        group.bench_with_input(
            BenchmarkId::new(format!("{name}_field"), 16),
            &sets,
            |b, s| b.iter(|| net.predict(s)),
        );
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
