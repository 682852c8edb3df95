//! DBSCAN: the scikit-learn fixtures exactly, and a brute-force transcription of
//! scikit-learn's algorithm on random inputs (duplicates, exact-eps distances, min_samples 1,
//! border points between clusters, huge extents).

mod common;

use std::path::Path;

use foundobj_core::dbscan::{DbscanResult, dbscan, dbscan_f32};
use foundobj_core::ply::read_ply;
use proptest::prelude::*;

/// scikit-learn's DBSCAN literally: radius neighbourhoods by `rdist ≤ eps²` (self included),
/// core iff `|N| ≥ min_samples`, then `dbscan_inner`'s stack-based expansion in index order.
fn brute(points: &[[f64; 3]], eps: f64, min_samples: usize) -> DbscanResult {
    let n = points.len();
    let eps2 = eps * eps;
    let neighbourhoods: Vec<Vec<usize>> = (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| {
                    let d: [f64; 3] = std::array::from_fn(|a| points[i][a] - points[j][a]);
                    d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= eps2
                })
                .collect()
        })
        .collect();
    let core: Vec<bool> = neighbourhoods
        .iter()
        .map(|nb| nb.len() >= min_samples)
        .collect();
    let mut labels = vec![-1i32; n];
    let mut label_num = 0;
    let mut stack = Vec::new();
    for start in 0..n {
        if labels[start] != -1 || !core[start] {
            continue;
        }
        let mut i = start;
        loop {
            if labels[i] == -1 {
                labels[i] = label_num;
                if core[i] {
                    for &v in &neighbourhoods[i] {
                        if labels[v] == -1 {
                            stack.push(v);
                        }
                    }
                }
            }
            match stack.pop() {
                Some(v) => i = v,
                None => break,
            }
        }
        label_num += 1;
    }
    DbscanResult {
        labels,
        core,
        num_clusters: label_num as usize,
    }
}

fn read_column<T: std::str::FromStr>(path: &Path) -> Vec<T> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| {
            l.trim()
                .parse()
                .unwrap_or_else(|_| panic!("{}: bad line {l:?}", path.display()))
        })
        .collect()
}

fn check_fixture(mesh: &str, eps: f64, min_samples: usize, clusters: usize, noise: usize) {
    let dir = common::fixtures();
    let vertices = read_ply(&dir.join("meshes").join(format!("{mesh}.ply")))
        .unwrap()
        .vertices;
    let stem = format!("{mesh}.eps{eps}_min{min_samples}");
    let labels: Vec<i32> = read_column(&dir.join("dbscan").join(format!("{stem}.labels.txt")));
    let core: Vec<u8> = read_column(&dir.join("dbscan").join(format!("{stem}.core.txt")));
    let got = dbscan_f32(&vertices, eps, min_samples).unwrap();
    assert_eq!(got.labels.len(), labels.len());
    let wrong: Vec<usize> = (0..labels.len())
        .filter(|&i| got.labels[i] != labels[i])
        .collect();
    assert!(
        wrong.is_empty(),
        "{mesh}: {} labels differ, first at {:?}",
        wrong.len(),
        &wrong[..wrong.len().min(5)]
    );
    let core_ref: Vec<bool> = core.iter().map(|&c| c == 1).collect();
    assert_eq!(got.core, core_ref, "{mesh}: core flags differ");
    assert_eq!(got.num_clusters, clusters);
    assert_eq!(got.num_noise(), noise);
    assert_eq!(
        got.cluster_sizes().iter().sum::<usize>() + noise,
        vertices.len()
    );
}

#[test]
fn bunny_matches_scikit_learn() {
    check_fixture("bunny", 0.005, 12, 14, 453);
}

#[test]
fn chair_matches_scikit_learn() {
    check_fixture("chair24765", 0.03, 8, 10, 364);
}

/// Points on a half-unit lattice (many exact duplicates and distances exactly 0.5, 1, √2/2 …).
fn lattice_points() -> impl Strategy<Value = Vec<[f64; 3]>> {
    prop::collection::vec((0u8..6, 0u8..6, 0u8..3), 1..120).prop_map(|v| {
        v.into_iter()
            .map(|(x, y, z)| [f64::from(x) * 0.5, f64::from(y) * 0.5, f64::from(z) * 0.5])
            .collect()
    })
}

/// Clumps and scattered points with continuous coordinates.
fn cloud_points() -> impl Strategy<Value = Vec<[f64; 3]>> {
    prop::collection::vec(
        (
            0u8..4,
            -1.0f64..1.0,
            -1.0f64..1.0,
            -1.0f64..1.0,
            prop::bool::weighted(0.1),
        ),
        1..250,
    )
    .prop_map(|v| {
        let centres = [
            [0.0, 0.0, 0.0],
            [0.3, 0.0, 0.1],
            [1.0, 1.0, 1.0],
            [-0.5, 0.8, 0.2],
        ];
        let mut out: Vec<[f64; 3]> = Vec::with_capacity(v.len());
        for (c, x, y, z, dup) in v {
            if dup && !out.is_empty() {
                out.push(out[out.len() / 2]);
                continue;
            }
            let s = if c == 3 { 1.5 } else { 0.08 };
            let m = centres[c as usize];
            out.push([m[0] + s * x, m[1] + s * y, m[2] + s * z]);
        }
        out
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn lattice_matches_brute_force(
        points in lattice_points(),
        // Lattice distances exactly: eps on a boundary (√0.5, 1, √1.5) must count as a neighbour.
        eps in prop::sample::select(vec![0.5, std::f64::consts::FRAC_1_SQRT_2, 1.0, 1.5f64.sqrt(), 1.5, 0.25]),
        min_samples in 1usize..10,
    ) {
        let got = dbscan(&points, eps, min_samples).unwrap();
        prop_assert_eq!(got, brute(&points, eps, min_samples));
    }

    #[test]
    fn clouds_match_brute_force(points in cloud_points(), eps in 0.005f64..0.4, min_samples in 1usize..16) {
        let got = dbscan(&points, eps, min_samples).unwrap();
        let want = brute(&points, eps, min_samples);
        prop_assert_eq!(&got, &want);
        if min_samples == 1 {
            prop_assert_eq!(got.num_noise(), 0);
            prop_assert!(got.core.iter().all(|&c| c));
        }
    }
}

#[test]
fn exact_eps_distance_is_a_neighbour() {
    let points = [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]];
    let r = dbscan(&points, 0.5, 2).unwrap();
    assert_eq!(r.core, vec![true, true]);
    assert_eq!(r.labels, vec![0, 0]);
    let r = dbscan(&points, 0.4999999, 2).unwrap();
    assert_eq!(r.labels, vec![-1, -1]);
    assert_eq!(r.num_clusters, 0);
}

#[test]
fn border_point_joins_the_cluster_seeded_first() {
    // Two dense clumps 2 apart; a lone point in the middle is within eps = 1 of one core
    // point of each clump but is not core itself.
    let clump = |x: f64| (0..5).map(move |i| [x + 0.01 * f64::from(i), 0.0, 0.0]);
    let mut points: Vec<[f64; 3]> = clump(-0.04).chain(clump(2.0)).collect();
    points.push([1.0, 0.0, 0.0]);
    let r = dbscan(&points, 1.0, 4).unwrap();
    assert_eq!(r.num_clusters, 2);
    assert!(!r.core[10]);
    assert_eq!(r.labels[10], 0);
    assert_eq!(r, brute(&points, 1.0, 4));
    // Same points, second clump first: it is now cluster 0 and the border point follows it.
    let mut swapped: Vec<[f64; 3]> = points[5..10].to_vec();
    swapped.extend_from_slice(&points[..5]);
    swapped.push(points[10]);
    let r = dbscan(&swapped, 1.0, 4).unwrap();
    assert_eq!(r.labels[0], 0);
    assert_eq!(r.labels[5], 1);
    assert_eq!(r.labels[10], 0);
    // Border index below every core index does not matter either.
    let mut first: Vec<[f64; 3]> = vec![points[10]];
    first.extend_from_slice(&points[..10]);
    let r = dbscan(&first, 1.0, 4).unwrap();
    assert_eq!(r.labels[0], 0);
    assert_eq!(r, brute(&first, 1.0, 4));
}

#[test]
fn duplicates_count_separately() {
    let points = vec![[1.0, 2.0, 3.0]; 5];
    assert!(dbscan(&points, 1e-9, 5).unwrap().core.iter().all(|&c| c));
    assert_eq!(dbscan(&points, 1e-9, 6).unwrap().num_noise(), 5);
}

#[test]
fn huge_extent_and_tiny_eps_stay_exact() {
    // 1e7 m across with eps 1 mm: cells are enlarged and the sparse cell index is used.
    let mut points = Vec::new();
    let mut state = 12345u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for c in 0..40 {
        let centre = [next() * 1e7, next() * 1e7, next() * 1e3];
        for _ in 0..(c % 7 + 1) {
            points.push([
                centre[0] + next() * 1e-3,
                centre[1] + next() * 1e-3,
                centre[2] + next() * 1e-3,
            ]);
        }
    }
    for min_samples in [1, 2, 3, 5] {
        assert_eq!(
            dbscan(&points, 1e-3, min_samples).unwrap(),
            brute(&points, 1e-3, min_samples)
        );
    }
}

#[test]
fn empty_input_gives_empty_result() {
    let r = dbscan(&[], 0.1, 3).unwrap();
    assert!(r.labels.is_empty() && r.core.is_empty() && r.num_clusters == 0);
}

#[test]
fn bad_arguments_are_errors() {
    let pts = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
    for eps in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = dbscan(&pts, eps, 2).unwrap_err().to_string();
        assert!(e.contains("eps"), "{e}");
    }
    assert!(
        dbscan(&pts, 0.1, 0)
            .unwrap_err()
            .to_string()
            .contains("min_samples")
    );
    let bad = [[0.0, 0.0, 0.0], [0.0, f64::NAN, 0.0]];
    let e = dbscan(&bad, 0.1, 2).unwrap_err().to_string();
    assert!(e.contains("point 1"), "{e}");
    let e = dbscan_f32(&[[0.0, 0.0, f32::INFINITY]], 0.1, 2)
        .unwrap_err()
        .to_string();
    assert!(e.contains("point 0"), "{e}");
}
