//! The geometric path with a real (randomly initialised, small) centre-field network built in
//! the test: evidence, batching across callers, and identical results over both transports.

mod common;

use foundobj_models::center_field::{CenterField, CenterFieldConfig};
use foundobj_proto::v1 as pb;
use foundobj_scoring::{Candidate, RewardRule, ScoringConfig, ScoringCore};
use reward_server::batching::BatchConfig;
use reward_server::handler::Limits;

/// A small real network: random weights from a fixed seed, so the test does not depend on the
/// shipped checkpoint.
fn network() -> CenterField {
    let config = CenterFieldConfig {
        grid: 8,
        channels: vec![4, 8],
        width: 16,
        heads: 2,
        attention_blocks: 1,
        ..CenterFieldConfig::small()
    };
    CenterField::new(config, 3, tch::Device::Cpu).unwrap()
}

fn core(rule: RewardRule) -> ScoringCore {
    ScoringCore::with_center_field(
        ScoringConfig {
            rule,
            ..Default::default()
        },
        network(),
    )
    .unwrap()
}

fn cands(sets: &[Vec<u32>]) -> Vec<Candidate> {
    sets.iter()
        .map(|s| Candidate {
            scene: "a".into(),
            superpoints: s.clone(),
        })
        .collect()
}

#[test]
fn every_rule_combines_the_paths_that_ran() {
    let sets = common::windows();
    let mut verdicts = Vec::new();
    for rule in [
        RewardRule::Or,
        RewardRule::And,
        RewardRule::GeometricOnly,
        RewardRule::SemanticOnly,
    ] {
        let c = core(rule);
        c.load_scene("a", common::scene("a", true)).unwrap();
        let results: Vec<_> = c
            .score(&cands(&sets))
            .into_iter()
            .map(Result::unwrap)
            .collect();
        for r in &results {
            let g = r.evidence.geometric.as_ref();
            let s = r.evidence.semantic.as_ref();
            assert_eq!(g.is_some(), rule.uses_geometric(), "{rule:?}");
            assert_eq!(s.is_some(), rule.uses_semantic(), "{rule:?}");
            if let Some(g) = g {
                assert_eq!(
                    g.points, r.evidence.eligibility.voxels,
                    "one point per voxel"
                );
                assert!(g.skipped.is_none());
                assert_eq!(g.pass, g.clusters == 1);
            }
            assert_eq!(
                r.success,
                rule.combine(g.map(|g| g.pass), s.map(|s| s.pass))
            );
            assert_eq!(r.reward, if r.success { 10.0 } else { -1.0 });
        }
        verdicts.push(results);
    }
    // The geometric verdicts do not depend on the rule (same network, same points).
    let geo = |i: usize| -> Vec<_> {
        verdicts[i]
            .iter()
            .map(|r| r.evidence.geometric.clone())
            .collect()
    };
    assert_eq!(geo(0), geo(1));
    assert_eq!(geo(0), geo(2));
}

#[test]
fn the_centre_field_runs_once_per_distinct_candidate() {
    let sets = common::windows();
    let cached = core(RewardRule::GeometricOnly);
    cached.load_scene("a", common::scene("a", true)).unwrap();
    let fresh = ScoringCore::with_center_field(
        ScoringConfig {
            rule: RewardRule::GeometricOnly,
            geometric_cache: 0,
            ..Default::default()
        },
        network(),
    )
    .unwrap();
    fresh.load_scene("a", common::scene("a", true)).unwrap();
    let geometric = |c: &ScoringCore, sets: &[Vec<u32>]| -> Vec<_> {
        c.score(&cands(sets))
            .into_iter()
            .map(|r| r.unwrap().evidence.geometric)
            .collect()
    };
    // Every set twice in one call (the second copy reversed: the same set), then again.
    let twice: Vec<Vec<u32>> = sets
        .iter()
        .cloned()
        .chain(sets.iter().map(|s| s.iter().rev().copied().collect()))
        .collect();
    let expected = geometric(&fresh, &twice);
    assert_eq!(geometric(&cached, &twice), expected);
    let (copied, ran) = cached.geometric_counts();
    assert_eq!(ran, sets.len() as u64, "one forward per distinct set");
    assert_eq!(copied, sets.len() as u64);
    assert_eq!(geometric(&cached, &sets), expected[..sets.len()]);
    assert_eq!(cached.geometric_counts(), (2 * sets.len() as u64, ran));
    // A scene replaced under the same id is a new scene to the cache.
    cached.load_scene("a", common::scene("a", true)).unwrap();
    geometric(&cached, &sets[..1]);
    assert_eq!(cached.geometric_counts().1, ran + 1);
    assert_eq!(fresh.geometric_counts(), (0, 2 * sets.len() as u64));
}

#[test]
fn candidates_too_large_for_the_centre_field_skip_it() {
    // The test scene's eligible candidates are under 6000 voxels: lower the gate instead.
    let narrow = ScoringCore::with_center_field(
        ScoringConfig {
            eligibility: foundobj_scoring::EligibilityConfig {
                center_field_max_voxels_exclusive: 900,
                ..Default::default()
            },
            ..Default::default()
        },
        network(),
    )
    .unwrap();
    narrow.load_scene("a", common::scene("a", true)).unwrap();
    let r = narrow
        .score(&cands(&[common::object(0)]))
        .remove(0)
        .unwrap();
    let g = r.evidence.geometric.unwrap();
    assert!(!g.pass);
    assert!(g.skipped.unwrap().contains("1000 voxels"), "names the size");
    assert!(!r.evidence.eligibility.center_field_eligible);
    assert!(
        r.evidence.semantic.is_some(),
        "the semantic path still runs"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn geometric_scoring_is_batched_across_callers_and_identical_over_both_transports() {
    let dir = tempfile::tempdir().unwrap();
    let ds = common::dataset(dir.path());
    let batch = BatchConfig {
        max_wait_us: 200_000,
        ..Default::default()
    };
    let t = common::server::start_core(
        "geo",
        core(RewardRule::Or),
        Some(ds),
        Limits::default(),
        batch,
        None,
    )
    .await;
    let mut grpc = common::server::connect(&t.grpc).await;
    let mut shm = common::server::connect(&t.shm).await;
    grpc.load_scene(pb::LoadSceneRequest {
        scene_id: "a".into(),
        inline: None,
        replace: false,
    })
    .await
    .unwrap();
    let sets = common::windows();
    let by_grpc = grpc.score(&cands(&sets)).await.unwrap();
    grpc.reset_bank(Some("a")).await.unwrap();
    let by_shm = shm.score(&cands(&sets)).await.unwrap();
    assert_eq!(by_grpc, by_shm);
    let direct = core(RewardRule::Or);
    direct.load_scene("a", common::scene("a", true)).unwrap();
    let direct: Vec<_> = direct
        .score(&cands(&sets))
        .into_iter()
        .map(Result::unwrap)
        .collect();
    assert_eq!(direct, by_grpc, "the server scores as the in-process core");

    // Six callers with one candidate each, at once: the 200 ms window gathers them.
    let mut tasks = Vec::new();
    for (k, set) in sets.iter().take(6).enumerate() {
        let address = if k % 2 == 0 {
            t.grpc.clone()
        } else {
            t.shm.clone()
        };
        let set = set.clone();
        tasks.push(tokio::spawn(async move {
            let mut c = common::server::connect(&address).await;
            c.score(&cands(&[set])).await.unwrap()
        }));
    }
    for task in tasks {
        assert_eq!(task.await.unwrap().len(), 1);
    }
    let m = t.server.handler().metrics().render();
    let count: f64 = m
        .lines()
        .find_map(|l| l.strip_prefix("reward_batch_candidates_count "))
        .unwrap()
        .parse()
        .unwrap();
    // Two whole-request batches before, then the six single candidates in fewer than six.
    assert!(count < 2.0 + 6.0, "{m}");
    let sum: f64 = m
        .lines()
        .find_map(|l| l.strip_prefix("reward_batch_candidates_sum "))
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(sum, (2 * sets.len() + 6) as f64);
    t.server.shutdown().await.unwrap();
}
