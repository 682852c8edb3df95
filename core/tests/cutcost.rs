//! Cut cost and cost bank: sparse costs against a dense K×K reference, incremental against
//! from-scratch, the bank rules of both variants, degenerate regions, serde, threads.
#![allow(clippy::needless_range_loop)]

use foundobj_core::cutcost::{
    AffinityGraph, BankEntry, BankSnapshot, CostBank, CutCostConfig, CutCostVariant, StoreBank,
    StoreMask,
};
use foundobj_core::{Csr, Features};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A random scene graph: features drawn around a few prototypes (so that many cosines exceed
/// 0.8), some zero rows, a random adjacency (not necessarily symmetric, with duplicates and
/// self-loops), random possible flags.
#[derive(Debug, Clone)]
struct Case {
    features: Features,
    adjacency: Csr,
    possible: Vec<bool>,
}

fn random_case(seed: u64, k: usize) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dim = rng.random_range(2..6);
    let protos: Vec<Vec<f32>> = (0..3)
        .map(|_| (0..dim).map(|_| rng.random_range(-1.0..1.0)).collect())
        .collect();
    let mut data = Vec::with_capacity(k * dim);
    for _ in 0..k {
        if rng.random_bool(0.1) {
            data.extend(std::iter::repeat_n(0.0f32, dim));
            continue;
        }
        let p = &protos[rng.random_range(0..3)];
        let noise: f32 = rng.random_range(0.0..0.6);
        data.extend(p.iter().map(|&v| v + rng.random_range(-noise..=noise)));
    }
    let features = Features::new(k, dim, data).unwrap();
    let density = rng.random_range(0.05..0.6);
    let rows: Vec<Vec<u32>> = (0..k)
        .map(|_| {
            let mut row: Vec<u32> = (0..k as u32).filter(|_| rng.random_bool(density)).collect();
            for _ in 0..2 {
                if rng.random_bool(0.2) {
                    row.push(rng.random_range(0..k as u32));
                }
            }
            row
        })
        .collect();
    let possible = (0..k).map(|_| rng.random_bool(0.85)).collect();
    Case {
        features,
        adjacency: Csr::from_rows(&rows),
        possible,
    }
}

fn random_region(rng: &mut ChaCha8Rng, k: usize) -> Vec<u32> {
    let n = rng.random_range(1..=k.min(8));
    (0..n).map(|_| rng.random_range(0..k as u32)).collect()
}

/// The dense reference: W as a K×K matrix, restricted to possible superpoints.
fn dense_w(case: &Case, config: &CutCostConfig) -> Vec<Vec<f64>> {
    let k = case.features.rows;
    let norm: Vec<f64> = (0..k)
        .map(|i| {
            let n: f64 = case
                .features
                .row(i)
                .iter()
                .map(|&v| f64::from(v).powi(2))
                .sum();
            1.0 / n.sqrt().max(1e-12)
        })
        .collect();
    let mut adj = vec![vec![false; k]; k];
    for i in 0..k {
        for &j in case.adjacency.row(i) {
            adj[i][j as usize] = true;
            adj[j as usize][i] = true;
        }
    }
    let mut w = vec![vec![0.0; k]; k];
    for i in 0..k {
        for j in 0..k {
            if i == j || !adj[i][j] || !case.possible[i] || !case.possible[j] {
                continue;
            }
            let (a, b) = (i.min(j), i.max(j));
            let dot: f64 = case
                .features
                .row(a)
                .iter()
                .zip(case.features.row(b))
                .map(|(&x, &y)| f64::from(x) * f64::from(y))
                .sum();
            let cos = (dot * norm[a] * norm[b]).clamp(-1.0, 1.0);
            w[i][j] = match config.variant {
                CutCostVariant::Official => {
                    f64::from(u8::from((cos as f32) > config.cos_threshold))
                }
                CutCostVariant::Paper => cos.max(0.0),
            };
        }
    }
    w
}

/// `(cost, degenerate)` by the textbook formulas over dense W and a 0/1 mask m.
fn dense_cost(
    w: &[Vec<f64>],
    possible: &[bool],
    region: &[u32],
    config: &CutCostConfig,
) -> (f64, bool) {
    let k = w.len();
    let mut m = vec![0.0; k];
    for &s in region {
        if possible[s as usize] {
            m[s as usize] = 1.0;
        }
    }
    let d: Vec<f64> = w.iter().map(|row| row.iter().sum()).collect();
    let mut cut = 0.0;
    for i in 0..k {
        for j in 0..k {
            cut += m[i] * w[i][j] * (1.0 - m[j]);
        }
    }
    let vol_r: f64 = (0..k).map(|i| m[i] * d[i]).sum();
    let vol_n: f64 = (0..k).map(|i| (1.0 - m[i]) * d[i]).sum();
    match config.variant {
        CutCostVariant::Official => {
            if vol_r == 0.0 || vol_n == 0.0 {
                (1.0, true)
            } else {
                (cut / (vol_r.min(vol_n) + config.denominator_eps), false)
            }
        }
        CutCostVariant::Paper => {
            if vol_r == 0.0 {
                (1.0, true)
            } else {
                (cut / vol_r, false)
            }
        }
    }
}

fn config_for(variant: CutCostVariant) -> CutCostConfig {
    match variant {
        CutCostVariant::Official => CutCostConfig::official(),
        CutCostVariant::Paper => CutCostConfig::paper(),
    }
}

fn variants() -> impl Strategy<Value = CutCostVariant> {
    prop_oneof![Just(CutCostVariant::Official), Just(CutCostVariant::Paper)]
}

fn graph_of(case: &Case, config: &CutCostConfig) -> AffinityGraph {
    AffinityGraph::build(&case.features, &case.adjacency, &case.possible, config).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn sparse_cost_matches_dense_formula(seed in any::<u64>(), k in 1usize..24, variant in variants()) {
        let case = random_case(seed, k);
        let config = config_for(variant);
        let graph = graph_of(&case, &config);
        let w = dense_w(&case, &config);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        for _ in 0..8 {
            let region = random_region(&mut rng, k);
            let stats = graph.stats(&region).unwrap();
            let (cost, degenerate) = dense_cost(&w, &case.possible, &region, &config);
            prop_assert_eq!(stats.degenerate, degenerate, "region {:?}", region);
            prop_assert!((stats.cost - cost).abs() <= 1e-9, "region {:?}: {} vs {}", region, stats.cost, cost);
            prop_assert!((0.0..=1.0).contains(&stats.cost));
            if variant == CutCostVariant::Official {
                prop_assert!(stats.cost < 1.0 || degenerate);
            }
        }
    }

    #[test]
    fn incremental_matches_from_scratch(seed in any::<u64>(), k in 1usize..40, variant in variants()) {
        let case = random_case(seed, k);
        let config = config_for(variant);
        let graph = graph_of(&case, &config);
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xadd);
        let mut region = graph.region();
        let mut all = Vec::new();
        for _ in 0..rng.random_range(1..10) {
            let chunk: Vec<u32> = (0..rng.random_range(1..=5)).map(|_| rng.random_range(0..k as u32)).collect();
            let predicted = region.stats_with(&graph, &chunk).unwrap();
            region.add(&graph, &chunk).unwrap();
            all.extend_from_slice(&chunk);
            let inc = region.stats(&graph).unwrap();
            let scratch = graph.stats(&all).unwrap();
            prop_assert_eq!(inc.degenerate, scratch.degenerate);
            prop_assert_eq!(inc.possible_members, scratch.possible_members);
            prop_assert!((inc.cost - scratch.cost).abs() <= 1e-9, "{} vs {}", inc.cost, scratch.cost);
            prop_assert!((inc.cut - scratch.cut).abs() <= 1e-9);
            prop_assert!((inc.vol_r - scratch.vol_r).abs() <= 1e-9);
            prop_assert!((predicted.cost - inc.cost).abs() <= 1e-9);
            prop_assert!((region.cost(&graph) - scratch.cost).abs() <= 1e-9);
        }
        let mut distinct = all.clone();
        distinct.sort_unstable();
        distinct.dedup();
        let mut members = region.members().to_vec();
        members.sort_unstable();
        prop_assert_eq!(members, distinct);
    }

    #[test]
    fn paper_bank_keeps_the_lowest_costs(seed in any::<u64>(), size in 1usize..6) {
        let case = random_case(seed, 20);
        let config = CutCostConfig { bank_size: size, ..CutCostConfig::paper() };
        let graph = graph_of(&case, &config);
        let bank = CostBank::new(config).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xba);
        let mut seen: Vec<(Vec<u32>, f64)> = Vec::new();
        for _ in 0..40 {
            let mut region = random_region(&mut rng, 20);
            let before = bank.entries();
            let v = bank.judge(&graph, &region).unwrap();
            region.sort_unstable();
            region.dedup();
            let stored = before.iter().any(|e| e.region == region);
            let max = if before.len() < size { f64::INFINITY } else { before.last().unwrap().cost };
            prop_assert_eq!(v.ok, !v.degenerate && (stored || v.cost < max));
            prop_assert_eq!(v.entered_bank, v.ok && !stored);
            if !v.degenerate && !seen.iter().any(|(r, _)| *r == region) {
                seen.push((region, v.cost));
            }
        }
        let mut expected: Vec<f64> = seen.iter().map(|s| s.1).collect();
        expected.sort_by(f64::total_cmp);
        expected.truncate(size);
        let got: Vec<f64> = bank.entries().iter().map(|e| e.cost).collect();
        prop_assert_eq!(got, expected);
    }

    #[test]
    fn official_bank_keeps_top_scores(seed in any::<u64>(), size in 1usize..6) {
        let case = random_case(seed, 20);
        let config = CutCostConfig { bank_size: size, ..CutCostConfig::official() };
        let graph = graph_of(&case, &config);
        let bank = CostBank::new(config).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0f);
        let mut best: Vec<(Vec<u32>, f64)> = Vec::new();
        for _ in 0..40 {
            let mut region = random_region(&mut rng, 20);
            let score = f64::from(rng.random_range(0u8..12)) * 0.5;
            let kept = bank.record(&graph, &region, score).unwrap();
            region.sort_unstable();
            region.dedup();
            let degenerate = graph.stats(&region).unwrap().degenerate;
            prop_assert!(!(degenerate && kept));
            prop_assert_eq!(kept, bank.entries().iter().any(|e| e.region == region));
            if degenerate {
                continue;
            }
            match best.iter_mut().find(|(r, _)| *r == region) {
                Some(b) => b.1 = b.1.max(score),
                None => best.push((region, score)),
            }
        }
        let mut expected: Vec<f64> = best.iter().map(|b| b.1).collect();
        expected.sort_by(|a, b| b.total_cmp(a));
        expected.truncate(size);
        let got: Vec<f64> = bank.entries().iter().map(|e| e.score).collect();
        prop_assert_eq!(got, expected);
    }
}

/// A path graph 0–1–…–(k−1) whose features are all equal (every edge has weight 1).
fn path(k: usize, config: &CutCostConfig) -> AffinityGraph {
    let rows: Vec<Vec<u32>> = (0..k as u32)
        .map(|i| {
            [i.checked_sub(1), (i + 1 < k as u32).then_some(i + 1)]
                .into_iter()
                .flatten()
                .collect()
        })
        .collect();
    let features = Features::new(k, 2, vec![1.0; 2 * k]).unwrap();
    AffinityGraph::build(&features, &Csr::from_rows(&rows), &vec![true; k], config).unwrap()
}

fn store(regions: &[(&[u32], f64)], store_masks: usize) -> StoreBank {
    StoreBank {
        masks: regions
            .iter()
            .map(|(r, s)| StoreMask {
                region: r.to_vec(),
                score: *s,
            })
            .collect(),
        store_masks,
    }
}

#[test]
fn a_bank_fed_from_the_store_tightens_only_when_the_store_holds_exactly_bank_size_masks() {
    let config = CutCostConfig {
        bank_size: 2,
        ..CutCostConfig::official()
    };
    let graph = path(12, &config);
    // Costs on the path: a 2-run in the middle cuts 2 edges of vol 4 → 0.5; a 4-run at the
    // end cuts 1 edge of vol 7 → 1/7.
    let masks: &[(&[u32], f64)] = &[(&[0, 1, 2, 3], 0.9), (&[8, 9, 10, 11], 0.8)];
    let full = CostBank::from_store(config.clone(), &graph, &store(masks, 2)).unwrap();
    let tight = full.threshold(&graph).unwrap();
    assert!((tight - 1.0 / 7.0).abs() < 1e-9, "{tight}");
    // A store that also holds a non-semantic mask keeps the default bar (the reference counts
    // every stored mask).
    let mixed = CostBank::from_store(config.clone(), &graph, &store(masks, 3)).unwrap();
    assert_eq!(mixed.threshold(&graph).unwrap(), 0.5);
    // Judging changes nothing.
    let before = full.snapshot();
    let v = full.assess_batch(&graph, &[vec![5u32, 6]]).unwrap();
    assert!(!v[0].ok && !v[0].entered_bank);
    assert_eq!(full.snapshot(), before);
    assert_eq!(before.store_masks, Some(2));
    // The best masks by score, at most bank_size.
    let three: &[(&[u32], f64)] = &[(&[0, 1, 2], 0.1), (&[3, 4, 5], 0.7), (&[6, 7, 8], 0.4)];
    let bank = CostBank::from_store(config.clone(), &graph, &store(three, 3)).unwrap();
    let scores: Vec<f64> = bank.entries().iter().map(|e| e.score).collect();
    assert_eq!(scores, vec![0.7, 0.4]);
    // A mask out of range is refused with its index.
    let bad: &[(&[u32], f64)] = &[(&[0, 1], 0.5), (&[99], 0.5)];
    let e = CostBank::from_store(config, &graph, &store(bad, 2)).unwrap_err();
    assert!(e.to_string().contains("mask 1"), "{e}");
}

#[test]
fn a_paper_bank_fed_from_the_store_rewards_what_would_be_in_it() {
    let config = CutCostConfig {
        bank_size: 2,
        ..CutCostConfig::paper()
    };
    let graph = path(12, &config);
    let masks: &[(&[u32], f64)] = &[(&[0, 1, 2, 3], 0.5), (&[5, 6], 0.5), (&[8, 9, 10, 11], 0.5)];
    let bank = CostBank::from_store(config.clone(), &graph, &store(masks, 3)).unwrap();
    // The two lowest costs are kept: the end runs.
    let regions: Vec<Vec<u32>> = bank.entries().into_iter().map(|e| e.region).collect();
    assert_eq!(regions, vec![vec![0, 1, 2, 3], vec![8, 9, 10, 11]]);
    let bar = bank.threshold(&graph).unwrap();
    let v = bank
        .assess_batch(
            &graph,
            &[vec![0u32, 1, 2, 3], vec![0, 1, 2, 3, 4], vec![5, 6]],
        )
        .unwrap();
    // Stored → ok; a lower cost than the bar → ok; a higher one → not.
    assert!(v[0].ok);
    assert!(v[1].cost < bar && v[1].ok);
    assert!(v[2].cost > bar && !v[2].ok);
    assert_eq!(bank.len(), 2, "judging inserts nothing");
    // Not full: everything that is not degenerate would enter.
    let half = CostBank::from_store(config, &graph, &store(&masks[..1], 1)).unwrap();
    assert!(half.assess_batch(&graph, &[vec![5u32, 6]]).unwrap()[0].ok);
}

#[test]
fn path_graph_costs() {
    let official = CutCostConfig::official();
    let g = path(10, &official);
    assert_eq!(g.num_edges(), 9);
    // {3,4,5}: cut 2, vol_R 6, vol_¬R 12.
    assert!((g.cost(&[3, 4, 5]).unwrap() - 2.0 / (6.0 + 1e-10)).abs() < 1e-12);
    // {0..4}: cut 1, vol_R 9, vol_¬R 9.
    assert!((g.cost(&[0, 1, 2, 3, 4]).unwrap() - 1.0 / (9.0 + 1e-10)).abs() < 1e-12);
    let paper = CutCostConfig::paper();
    let g = path(10, &paper);
    assert!((g.cost(&[3, 4, 5]).unwrap() - 2.0 / 6.0).abs() < 1e-12);
}

#[test]
fn official_threshold_is_default_until_the_bank_is_full() {
    let config = CutCostConfig::official();
    let g = path(100, &config);
    let bank = CostBank::new(config.clone()).unwrap();
    assert_eq!(bank.threshold(&g).unwrap(), 0.5);
    // 20 disjoint runs of 4 superpoints at 0, 5, 10, …: interior runs cost 2/8; the first 1/7.
    let regions: Vec<Vec<u32>> = (0..20).map(|r| (5 * r..5 * r + 4).collect()).collect();
    for (i, r) in regions.iter().enumerate().take(19) {
        assert!(bank.record(&g, r, i as f64).unwrap());
        assert_eq!(bank.threshold(&g).unwrap(), 0.5, "after {} masks", i + 1);
    }
    assert!(bank.record(&g, &regions[19], 19.0).unwrap());
    let expected = 2.0 / (8.0 + 1e-10);
    assert!((bank.threshold(&g).unwrap() - expected).abs() < 1e-12);
    // Verdicts use it: a run of 2 interior superpoints costs 2/4 = 0.5 > 0.25.
    let v = bank.judge(&g, &[50, 51]).unwrap();
    assert!(!v.ok && !v.entered_bank && (v.threshold - expected).abs() < 1e-12);
    let v = bank.judge(&g, &(40..50).collect::<Vec<_>>()).unwrap();
    assert!(v.ok, "{v:?}");
    // A 21st mask with a higher score evicts the lowest score; still 20, threshold still set.
    assert!(
        bank.record(&g, &[80, 81, 82, 83, 84, 85, 86, 87], 100.0)
            .unwrap()
    );
    assert_eq!(bank.len(), 20);
    assert_eq!(bank.entries()[0].score, 100.0);
    assert!(!bank.entries().iter().any(|e| e.score == 0.0));
    assert!((bank.threshold(&g).unwrap() - expected).abs() < 1e-12);
    // A costlier mask with a high score raises the threshold (the cached value is dropped).
    assert!(bank.record(&g, &[60, 61, 62], 50.0).unwrap());
    assert!((bank.threshold(&g).unwrap() - 2.0 / (6.0 + 1e-10)).abs() < 1e-12);
    let batch = bank
        .judge_batch(&g, &[vec![50, 51], vec![52, 53, 54]])
        .unwrap();
    assert_eq!(batch[0], bank.judge(&g, &[50, 51]).unwrap());
    assert_eq!(batch[1], bank.judge(&g, &[52, 53, 54]).unwrap());
    assert!(!batch[0].ok && batch[1].ok);

    // Recomputed with the current W: with the edge 46–47 gone (other features there), the
    // run 45..49 costs more; the threshold follows.
    let mut feats = vec![1.0f32; 200];
    for i in 47..100 {
        feats[2 * i] = -1.0;
    }
    let rows: Vec<Vec<u32>> = (0..100u32)
        .map(|i| {
            [i.checked_sub(1), (i + 1 < 100).then_some(i + 1)]
                .into_iter()
                .flatten()
                .collect()
        })
        .collect();
    let g2 = AffinityGraph::build(
        &Features::new(100, 2, feats).unwrap(),
        &Csr::from_rows(&rows),
        &[true; 100],
        &config,
    )
    .unwrap();
    let t2 = bank.threshold(&g2).unwrap();
    let worst = bank
        .entries()
        .iter()
        .map(|e| g2.cost(&e.region).unwrap())
        .fold(0.0, f64::max);
    assert_eq!(t2, worst);
    assert!(t2 > expected);
}

#[test]
fn official_threshold_needs_more_than_two_possible_superpoints_each() {
    let config = CutCostConfig {
        bank_size: 3,
        ..CutCostConfig::official()
    };
    let g = path(30, &config);
    let bank = CostBank::new(config).unwrap();
    bank.record(&g, &[2, 3, 4], 1.0).unwrap();
    bank.record(&g, &[10, 11, 12], 1.0).unwrap();
    bank.record(&g, &[20, 21], 1.0).unwrap();
    assert_eq!(bank.len(), 3);
    assert_eq!(bank.threshold(&g).unwrap(), 0.5);
    bank.record(&g, &[24, 25, 26], 2.0).unwrap();
    assert!((bank.threshold(&g).unwrap() - 2.0 / (6.0 + 1e-10)).abs() < 1e-12);
}

#[test]
fn degenerate_regions_never_pass() {
    // Superpoints 0..4 have zero features: no edges. 4..8 form a clique of equal features.
    let k = 8;
    let mut data = vec![0.0f32; 2 * k];
    for i in 4..k {
        data[2 * i] = 1.0;
    }
    let features = Features::new(k, 2, data).unwrap();
    let rows: Vec<Vec<u32>> = (0..k as u32)
        .map(|i| (0..k as u32).filter(|&j| j != i).collect())
        .collect();
    let adjacency = Csr::from_rows(&rows);
    for variant in [CutCostVariant::Official, CutCostVariant::Paper] {
        // A lenient default threshold: only the degenerate rule can reject.
        let config = CutCostConfig {
            default_threshold: 1.0,
            ..config_for(variant)
        };
        let g = AffinityGraph::build(&features, &adjacency, &[true; 8], &config).unwrap();
        let s = g.stats(&[0, 1, 2]).unwrap();
        assert!(
            s.degenerate && s.cut == 0.0 && s.vol_r == 0.0 && s.cost == 1.0,
            "{variant:?} {s:?}"
        );
        let bank = CostBank::new(config).unwrap();
        let v = bank.judge(&g, &[0, 1, 2]).unwrap();
        assert!(
            !v.ok && !v.entered_bank && v.degenerate && v.cost == 1.0,
            "{variant:?} {v:?}"
        );
        assert!(!bank.record(&g, &[0, 1, 2], 5.0).unwrap());
        assert!(bank.is_empty());
        // The whole connected part 4..8 (plus an edgeless superpoint).
        let whole = g.stats(&[3, 4, 5, 6, 7]).unwrap();
        assert_eq!(whole.cut, 0.0);
        assert_eq!(whole.vol_not_r, 0.0);
        let v = bank.judge(&g, &[3, 4, 5, 6, 7]).unwrap();
        match variant {
            CutCostVariant::Official => assert!(whole.degenerate && whole.cost == 1.0 && !v.ok),
            CutCostVariant::Paper => assert!(!whole.degenerate && whole.cost == 0.0 && v.ok),
        }
        // An ordinary region passes under the lenient threshold.
        assert!(bank.judge(&g, &[4, 5]).unwrap().ok);
    }
}

#[test]
fn impossible_superpoints_contribute_nothing() {
    let config = CutCostConfig::official();
    let k = 6;
    let features = Features::new(k, 2, vec![1.0; 2 * k]).unwrap();
    let rows: Vec<Vec<u32>> = (0..k as u32)
        .map(|i| (0..k as u32).filter(|&j| j != i).collect())
        .collect();
    let possible = [true, true, false, true, true, true];
    let g = AffinityGraph::build(&features, &Csr::from_rows(&rows), &possible, &config).unwrap();
    assert!(!g.is_possible(2));
    assert_eq!(g.degree(2), 0.0);
    assert_eq!(g.num_edges(), 10);
    let with = g.stats(&[0, 1, 2]).unwrap();
    let without = g.stats(&[0, 1]).unwrap();
    assert_eq!(with, without);
    assert_eq!(with.possible_members, 2);
    let mut r = g.region();
    r.add(&g, &[2, 0, 2, 1]).unwrap();
    assert_eq!(r.members(), &[2, 0, 1]);
    assert_eq!(r.stats(&g).unwrap(), without);
}

#[test]
fn errors_name_the_problem() {
    let config = CutCostConfig::official();
    let features = Features::new(3, 2, vec![1.0; 6]).unwrap();
    let adj = Csr::from_rows(&[vec![1u32], vec![0], vec![]]);
    let short = Csr::from_rows(&[vec![1u32], vec![0]]);
    let e = AffinityGraph::build(&features, &short, &[true; 3], &config).unwrap_err();
    assert!(e.to_string().contains("adjacency has 2 rows"), "{e}");
    let e = AffinityGraph::build(&features, &adj, &[true; 2], &config).unwrap_err();
    assert!(e.to_string().contains("2 possible flags"), "{e}");
    let bad = Csr::from_rows(&[vec![7u32], vec![0], vec![]]);
    assert!(AffinityGraph::build(&features, &bad, &[true; 3], &config).is_err());
    let nan = Features::new(3, 2, vec![1.0, f32::NAN, 1.0, 1.0, 1.0, 1.0]).unwrap();
    let e = AffinityGraph::build(&nan, &adj, &[true; 3], &config).unwrap_err();
    assert!(e.to_string().contains("row 0 column 1"), "{e}");
    let bad_config = CutCostConfig {
        cos_threshold: 2.0,
        ..config.clone()
    };
    assert!(AffinityGraph::build(&features, &adj, &[true; 3], &bad_config).is_err());

    let g = AffinityGraph::build(&features, &adj, &[true; 3], &config).unwrap();
    assert!(
        g.cost(&[])
            .unwrap_err()
            .to_string()
            .contains("empty region")
    );
    assert!(
        g.cost(&[0, 3])
            .unwrap_err()
            .to_string()
            .contains("id 3 is out of range 0..3")
    );
    let other = AffinityGraph::build(&features, &adj, &[true; 3], &config).unwrap();
    let mut r = g.region();
    assert!(r.add(&other, &[0]).is_err());
    assert!(r.add(&g, &[0, 9]).is_err());
    assert!(r.members().is_empty(), "a failed add adds nothing");
    assert!(r.stats(&g).is_err());
    let paper_bank = CostBank::new(CutCostConfig::paper()).unwrap();
    assert!(
        paper_bank
            .judge(&g, &[0])
            .unwrap_err()
            .to_string()
            .contains("variant")
    );
    let bank = CostBank::new(config).unwrap();
    assert!(bank.record(&g, &[0, 1], f64::NAN).is_err());
    assert!(
        CostBank::new(CutCostConfig {
            bank_size: 0,
            ..CutCostConfig::default()
        })
        .is_err()
    );
}

#[test]
fn bank_serde_round_trip_and_restore_checks() {
    for variant in [CutCostVariant::Official, CutCostVariant::Paper] {
        let config = CutCostConfig {
            bank_size: 4,
            ..config_for(variant)
        };
        let g = path(40, &config);
        let bank = CostBank::new(config.clone()).unwrap();
        for r in 0..6u32 {
            let region: Vec<u32> = (5 * r..5 * r + 2 + r % 3).collect();
            bank.record(&g, &region, f64::from(r)).unwrap();
        }
        let json = serde_json::to_string(&bank).unwrap();
        let back: CostBank = serde_json::from_str(&json).unwrap();
        assert_eq!(back.entries(), bank.entries());
        assert_eq!(back.config(), bank.config());
        assert_eq!(back.threshold(&g).unwrap(), bank.threshold(&g).unwrap());
        let snap: BankSnapshot =
            serde_json::from_str(&serde_json::to_string(&bank.snapshot()).unwrap()).unwrap();
        assert_eq!(snap, bank.snapshot());
        assert!(json.contains(match variant {
            CutCostVariant::Official => "\"official\"",
            CutCostVariant::Paper => "\"paper\"",
        }));

        bank.reset();
        assert!(bank.is_empty());
        bank.restore(snap.clone()).unwrap();
        assert_eq!(bank.entries(), back.entries());

        let mut wrong = snap.clone();
        wrong.config.bank_size = 5;
        assert!(bank.restore(wrong).is_err());
        let mut too_many = snap.clone();
        too_many.entries.push(BankEntry {
            region: vec![1],
            cost: 0.1,
            score: 0.0,
        });
        assert!(bank.restore(too_many.clone()).is_err());
        assert!(
            serde_json::from_str::<CostBank>(&serde_json::to_string(&too_many).unwrap()).is_err()
        );
        assert_eq!(
            bank.entries(),
            back.entries(),
            "failed restores change nothing"
        );
    }
}

#[test]
fn banks_are_shared_between_threads() {
    let case = random_case(7, 60);
    for variant in [CutCostVariant::Official, CutCostVariant::Paper] {
        let config = CutCostConfig {
            bank_size: 5,
            ..config_for(variant)
        };
        let graph = graph_of(&case, &config);
        let bank = CostBank::new(config).unwrap();
        let per_thread: Vec<Vec<(Vec<u32>, f64)>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..4u64)
                .map(|t| {
                    let (bank, graph) = (&bank, &graph);
                    s.spawn(move || {
                        let mut rng = ChaCha8Rng::seed_from_u64(100 + t);
                        let mut done = Vec::new();
                        for i in 0..50 {
                            // Distinct regions per thread: each contains superpoint t·10 + i % 10 … unique tag.
                            let mut region = random_region(&mut rng, 60);
                            region.push((t * 15) as u32 + (i % 15) as u32);
                            let score = rng.random_range(0.0..1.0);
                            let v = bank.judge(graph, &region).unwrap();
                            if variant == CutCostVariant::Official && v.ok {
                                bank.record(graph, &region, score).unwrap();
                            }
                            region.sort_unstable();
                            region.dedup();
                            if !v.degenerate && (variant == CutCostVariant::Paper || v.ok) {
                                done.push((
                                    region,
                                    if variant == CutCostVariant::Paper {
                                        v.cost
                                    } else {
                                        score
                                    },
                                ));
                            }
                        }
                        done
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let mut best: Vec<(Vec<u32>, f64)> = Vec::new();
        for (region, key) in per_thread.into_iter().flatten() {
            match best.iter_mut().find(|(r, _)| *r == region) {
                Some(b) if variant == CutCostVariant::Official => b.1 = b.1.max(key),
                Some(_) => {}
                None => best.push((region, key)),
            }
        }
        let entries = bank.entries();
        assert_eq!(entries.len(), best.len().min(5));
        match variant {
            CutCostVariant::Paper => {
                let mut costs: Vec<f64> = best.iter().map(|b| b.1).collect();
                costs.sort_by(f64::total_cmp);
                costs.truncate(5);
                assert_eq!(entries.iter().map(|e| e.cost).collect::<Vec<_>>(), costs);
            }
            CutCostVariant::Official => {
                // Concurrent judges see different thresholds, but every success is recorded.
                let mut scores: Vec<f64> = best.iter().map(|b| b.1).collect();
                scores.sort_by(|a, b| b.total_cmp(a));
                scores.truncate(5);
                assert_eq!(entries.iter().map(|e| e.score).collect::<Vec<_>>(), scores);
            }
        }
    }
}
