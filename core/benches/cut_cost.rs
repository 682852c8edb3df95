//! Cut cost per candidate: K = 1000 superpoints, ~10 adjacency neighbours each, 32-d features,
//! connected candidate regions of 1–50 superpoints. Sparse (from scratch and incremental)
//! against a dense K×K formulation (`mᵀW(1−m)` with W as a dense matrix, per candidate, as the
//! reference's `W·M`), and the bank's verdict.
// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use foundobj_core::cutcost::{AffinityGraph, CostBank, CutCostConfig};
use foundobj_core::{Csr, Features};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const K: usize = 1000;
const DIM: usize = 32;

struct Workload {
    features: Features,
    adjacency: Csr,
    possible: Vec<bool>,
    candidates: Vec<Vec<u32>>,
}

/// Features around 40 prototypes (so that cos > 0.8 happens within a prototype), each
/// superpoint linked to 5 random others in both directions (≈ 10 neighbours), 95 % possible;
/// candidates grown breadth-first from random seeds.
fn workload() -> Workload {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let normal = Normal::new(0.0f32, 1.0).unwrap();
    let protos: Vec<Vec<f32>> = (0..40)
        .map(|_| (0..DIM).map(|_| normal.sample(&mut rng)).collect())
        .collect();
    let mut data = Vec::with_capacity(K * DIM);
    for i in 0..K {
        let p = &protos[(i / 25) % 40];
        data.extend(p.iter().map(|&v| v + 0.3 * normal.sample(&mut rng)));
    }
    let features = Features::new(K, DIM, data).unwrap();
    let mut rows = vec![Vec::new(); K];
    for i in 0..K {
        for _ in 0..5 {
            // Mostly local links (like spatial adjacency), some random.
            let j = if rng.random_bool(0.8) {
                (i as i64 + rng.random_range(-30i64..=30)).rem_euclid(K as i64) as usize
            } else {
                rng.random_range(0..K)
            };
            if j != i {
                rows[i].push(j as u32);
                rows[j].push(i as u32);
            }
        }
    }
    let adjacency = Csr::from_rows(&rows);
    let possible: Vec<bool> = (0..K).map(|_| rng.random_bool(0.95)).collect();
    let candidates = (0..256)
        .map(|_| {
            let target = rng.random_range(1..=50);
            let mut region = vec![rng.random_range(0..K as u32)];
            let mut head = 0;
            while region.len() < target && head < region.len() {
                for &j in &rows[region[head] as usize] {
                    if region.len() < target && !region.contains(&j) {
                        region.push(j);
                    }
                }
                head += 1;
            }
            region
        })
        .collect();
    Workload {
        features,
        adjacency,
        possible,
        candidates,
    }
}

/// W as a dense row-major K×K matrix (taken from the sparse graph) and the degrees.
fn dense(graph: &AffinityGraph) -> (Vec<f64>, Vec<f64>) {
    let mut w = vec![0.0; K * K];
    for i in 0..K {
        let (nbr, wt) = graph.neighbours(i);
        for (&j, &x) in nbr.iter().zip(wt) {
            w[i * K + j as usize] = x;
        }
    }
    let d = (0..K).map(|i| graph.degree(i)).collect();
    (w, d)
}

/// Official cost by the dense formulation: `cut = mᵀ W (1 − m)`, volumes `mᵀD`, `(1−m)ᵀD`.
fn dense_cost(w: &[f64], d: &[f64], possible: &[bool], region: &[u32], m: &mut [f64]) -> f64 {
    m.fill(0.0);
    for &s in region {
        if possible[s as usize] {
            m[s as usize] = 1.0;
        }
    }
    let mut cut = 0.0;
    for i in 0..K {
        let row = &w[i * K..(i + 1) * K];
        let out: f64 = row.iter().zip(m.iter()).map(|(x, mj)| x * (1.0 - mj)).sum();
        cut += m[i] * out;
    }
    let vol_r: f64 = m.iter().zip(d).map(|(a, b)| a * b).sum();
    let total: f64 = d.iter().sum();
    let vol_n = total - vol_r;
    if vol_r == 0.0 || vol_n == 0.0 {
        1.0
    } else {
        cut / (vol_r.min(vol_n) + 1e-10)
    }
}

fn bench(c: &mut Criterion) {
    let wl = workload();
    let official = CutCostConfig::official();
    let paper = CutCostConfig::paper();
    let g_off = AffinityGraph::build(&wl.features, &wl.adjacency, &wl.possible, &official).unwrap();
    let g_pap = AffinityGraph::build(&wl.features, &wl.adjacency, &wl.possible, &paper).unwrap();
    eprintln!(
        "cut_cost workload: K = {K}, adjacency nnz {} (≈{:.1}/row), official edges {}, paper edges {}, {} candidates, mean |R| {:.1}",
        wl.adjacency.id.len(),
        wl.adjacency.id.len() as f64 / K as f64,
        g_off.num_edges(),
        g_pap.num_edges(),
        wl.candidates.len(),
        wl.candidates.iter().map(Vec::len).sum::<usize>() as f64 / wl.candidates.len() as f64
    );
    let n = wl.candidates.len() as u64;

    let mut group = c.benchmark_group("cut_cost_per_candidate");
    group.throughput(Throughput::Elements(n));
    group.bench_function("build_graph_official", |b| {
        b.iter(|| {
            AffinityGraph::build(&wl.features, &wl.adjacency, &wl.possible, &official).unwrap()
        })
    });
    group.bench_function("sparse_official", |b| {
        b.iter(|| {
            for r in &wl.candidates {
                black_box(g_off.cost(r).unwrap());
            }
        })
    });
    group.bench_function("sparse_paper", |b| {
        b.iter(|| {
            for r in &wl.candidates {
                black_box(g_pap.cost(r).unwrap());
            }
        })
    });
    let (w, d) = dense(&g_off);
    let mut m = vec![0.0; K];
    // Same answers as the sparse path (checked once here, outside the timing).
    for r in &wl.candidates {
        let a = dense_cost(&w, &d, &wl.possible, r, &mut m);
        let b = g_off.cost(r).unwrap();
        assert!((a - b).abs() < 1e-9, "dense {a} vs sparse {b}");
    }
    group.bench_function("dense_kxk_official", |b| {
        b.iter(|| {
            for r in &wl.candidates {
                black_box(dense_cost(&w, &d, &wl.possible, r, &mut m));
            }
        })
    });
    group.finish();

    // Incremental: a grown region (the first 45 of each candidate) plus 1–5 more superpoints.
    let bases: Vec<_> = wl
        .candidates
        .iter()
        .filter(|r| r.len() == 50)
        .map(|r| {
            let mut region = g_off.region();
            region.add(&g_off, &r[..45]).unwrap();
            (region, r[45..].to_vec())
        })
        .collect();
    let mut group = c.benchmark_group("cut_cost_incremental");
    group.throughput(Throughput::Elements(bases.len() as u64));
    for extra in [1usize, 3, 5] {
        group.bench_with_input(BenchmarkId::new("stats_with", extra), &extra, |b, &e| {
            b.iter(|| {
                for (region, more) in &bases {
                    black_box(region.stats_with(&g_off, &more[..e]).unwrap());
                }
            })
        });
        group.bench_with_input(
            BenchmarkId::new("clone_add_cost", extra),
            &extra,
            |b, &e| {
                b.iter(|| {
                    for (region, more) in &bases {
                        let mut r = region.clone();
                        r.add(&g_off, &more[..e]).unwrap();
                        black_box(r.cost(&g_off));
                    }
                })
            },
        );
    }
    group.finish();

    // Verdicts against a full official bank (threshold recomputed from 20 masks per call) and
    // a batch (threshold once).
    let bank = CostBank::new(official.clone()).unwrap();
    for (i, r) in wl
        .candidates
        .iter()
        .filter(|r| r.len() >= 10)
        .take(20)
        .enumerate()
    {
        bank.record(&g_off, r, i as f64).unwrap();
    }
    let mut group = c.benchmark_group("cost_bank");
    group.throughput(Throughput::Elements(n));
    group.bench_function("judge_official_full_bank", |b| {
        b.iter(|| {
            for r in &wl.candidates {
                black_box(bank.judge(&g_off, r).unwrap());
            }
        })
    });
    group.bench_function("judge_batch_official_full_bank", |b| {
        b.iter(|| black_box(bank.judge_batch(&g_off, &wl.candidates).unwrap()))
    });
    group.finish();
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
