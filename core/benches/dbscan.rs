//! DBSCAN on the geometric-reward workload (6000 shifted points in the unit cube, 70 % in one
//! tight blob, eps 0.05, min_samples = max(⌊0.3·n⌋, 50)), a diffuse variant that fails the
//! dominant-cluster test, and the bunny mesh (eps 0.005, min 12). The grid implementation is
//! compared in the same run with a kiddo k-d tree transcription of scikit-learn's algorithm
//! (radius neighbourhoods of every point, then the stack expansion).
//!
//! Set `FOUNDOBJ_DBSCAN_DUMP=<dir>` to write the workloads as text (`x y z` per line, exact
//! round-trip decimals) for timing scikit-learn on the same points.
// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use foundobj_core::dbscan::{DbscanResult, dbscan};
use foundobj_core::ply::read_ply;
use kiddo::ImmutableKdTree;
use kiddo::dist::SquaredEuclidean;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// `n` points: `blob` of them around a centre with deviation `sigma`, the rest uniform in the
/// unit cube (clipped to it), shuffled.
fn reward_workload(seed: u64, n: usize, blob: f64, sigma: f64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, sigma).unwrap();
    let centre = [0.45, 0.52, 0.38];
    let in_blob = (n as f64 * blob) as usize;
    let mut pts: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            if i < in_blob {
                std::array::from_fn(|a| (centre[a] + normal.sample(&mut rng)).clamp(0.0, 1.0))
            } else {
                std::array::from_fn(|_| rng.random_range(0.0..1.0))
            }
        })
        .collect();
    for i in (1..n).rev() {
        pts.swap(i, rng.random_range(0..=i));
    }
    pts
}

/// scikit-learn's algorithm with kiddo radius queries.
fn kiddo_dbscan(points: &[[f64; 3]], eps: f64, min_samples: usize) -> DbscanResult {
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(points).unwrap();
    let eps2 = eps * eps;
    let neighbourhoods: Vec<Vec<u32>> = points
        .iter()
        .map(|p| {
            let mut v = Vec::new();
            tree.query(p)
                .within::<SquaredEuclidean<f64>>(eps2)
                .unsorted()
                .visit(|item| v.push(item.item));
            v
        })
        .collect();
    let core: Vec<bool> = neighbourhoods
        .iter()
        .map(|nb| nb.len() >= min_samples)
        .collect();
    let mut labels = vec![-1i32; points.len()];
    let mut label = 0;
    let mut stack = Vec::new();
    for start in 0..points.len() {
        if labels[start] != -1 || !core[start] {
            continue;
        }
        stack.push(start as u32);
        while let Some(i) = stack.pop() {
            let i = i as usize;
            if labels[i] != -1 {
                continue;
            }
            labels[i] = label;
            if core[i] {
                stack.extend(
                    neighbourhoods[i]
                        .iter()
                        .filter(|&&v| labels[v as usize] == -1),
                );
            }
        }
        label += 1;
    }
    DbscanResult {
        labels,
        core,
        num_clusters: label as usize,
    }
}

fn dump(dir: &Path, name: &str, points: &[[f64; 3]], eps: f64, min_samples: usize) {
    let text: String = points
        .iter()
        .map(|p| format!("{:?} {:?} {:?}\n", p[0], p[1], p[2]))
        .collect();
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(format!("{name}.eps{eps}_min{min_samples}.txt"));
    std::fs::write(&path, text).unwrap();
    eprintln!("wrote {}", path.display());
}

fn bench(c: &mut Criterion) {
    let bunny: Vec<[f64; 3]> =
        read_ply(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/meshes/bunny.ply"))
            .map(|m| {
                m.vertices
                    .iter()
                    .map(|p| p.map(f64::from))
                    .collect::<Vec<_>>()
            })
            .unwrap_or_default();
    let n = 6000;
    let min = ((0.3 * n as f64) as usize).max(50);
    let cases: Vec<(&str, Vec<[f64; 3]>, f64, usize)> = vec![
        (
            "reward_6000_blob",
            reward_workload(1, n, 0.7, 0.01),
            0.05,
            min,
        ),
        (
            "reward_6000_diffuse",
            reward_workload(2, n, 0.25, 0.05),
            0.05,
            min,
        ),
        ("bunny", bunny, 0.005, 12),
    ];
    let dump_dir = std::env::var_os("FOUNDOBJ_DBSCAN_DUMP");
    let mut group = c.benchmark_group("dbscan");
    for (name, points, eps, min_samples) in &cases {
        if points.is_empty() {
            eprintln!("{name}: no points (fixture missing?), skipped");
            continue;
        }
        let grid = dbscan(points, *eps, *min_samples).unwrap();
        let tree = kiddo_dbscan(points, *eps, *min_samples);
        assert_eq!(grid, tree, "{name}: grid and k-d tree disagree");
        eprintln!(
            "{name}: {} points, {} clusters, cluster sizes {:?}, noise {}",
            points.len(),
            grid.num_clusters,
            &grid.cluster_sizes()[..grid.num_clusters.min(5)],
            grid.num_noise()
        );
        if let Some(dir) = &dump_dir {
            dump(Path::new(dir), name, points, *eps, *min_samples);
        }
        group.throughput(Throughput::Elements(points.len() as u64));
        group.bench_function(format!("{name}/grid"), |b| {
            b.iter(|| black_box(dbscan(points, *eps, *min_samples).unwrap()))
        });
        group.bench_function(format!("{name}/kiddo_sklearn_style"), |b| {
            b.iter(|| black_box(kiddo_dbscan(points, *eps, *min_samples)))
        });
    }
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
