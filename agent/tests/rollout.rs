//! Rollouts on a small hand-made scene with the real policy network and a scorer that
//! rewards regions of at least three superpoints.

use foundobj_agent::rollout::{TaskInput, run_task, run_tasks};
use foundobj_agent::{PrepareConfig, PreparedScene, RolloutConfig, RolloutScene, rollout};
use foundobj_core::Scene;
use foundobj_core::csr::Csr;
use foundobj_models::policy::{PolicyConfig, PolicyNet, bernoulli_log_prob, categorical_log_prob};
use foundobj_scoring::{Candidate, RewardScorer, RewardVerdict, SceneBank, ScoreError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Mutex;
use tch::{Device, Kind, Tensor, nn};

/// A `side × side` grid of 0.25 m square superpoints at height 0.6 m, 4-connected.
fn grid_scene(side: usize) -> Scene {
    let mut scene = Scene {
        name: "grid".into(),
        ..Scene::default()
    };
    let mut rows = Vec::new();
    for gy in 0..side {
        for gx in 0..side {
            let sp = (gy * side + gx) as u32;
            for i in 0..10 {
                for j in 0..10 {
                    scene.xyz.push([
                        gx as f32 * 0.25 + i as f32 * 0.025,
                        gy as f32 * 0.25 + j as f32 * 0.025,
                        0.6,
                    ]);
                    scene.rgb.push([100 + 10 * (sp % 10) as u8, 80, 60]);
                    scene.normal.push([0.0, 0.0, 1.0]);
                    scene.superpoint.push(sp);
                }
            }
            let mut nb = Vec::new();
            if gx > 0 {
                nb.push(sp - 1);
            }
            if gx + 1 < side {
                nb.push(sp + 1);
            }
            if gy > 0 {
                nb.push(sp - side as u32);
            }
            if gy + 1 < side {
                nb.push(sp + side as u32);
            }
            rows.push(nb);
        }
    }
    scene.neighbours = Csr::from_rows(&rows);
    scene.adjacency = Csr::from_rows(&rows);
    scene
}

struct AtLeastThree {
    seen: Mutex<Vec<Candidate>>,
}

impl RewardScorer for AtLeastThree {
    fn score_with_banks(
        &self,
        candidates: &[Candidate],
        _banks: &[SceneBank],
    ) -> Vec<Result<RewardVerdict, ScoreError>> {
        self.seen.lock().unwrap().extend_from_slice(candidates);
        candidates
            .iter()
            .map(|c| {
                Ok(RewardVerdict {
                    success: c.superpoints.len() >= 3,
                    semantic_ok: c.superpoints.len() >= 3,
                    geometric_ok: false,
                    cost: 0.1,
                    s3d: 0.0,
                    success_at_default: c.superpoints.len() >= 3,
                })
            })
            .collect()
    }
}

/// Preparation that keeps every superpoint of the test grids possible.
fn every_superpoint_possible() -> PrepareConfig {
    PrepareConfig {
        filter: foundobj_core::superpoint_stats::PossibleFilter {
            min_voxels: 1,
            height_min: -1.0,
            ..foundobj_core::superpoint_stats::PossibleFilter::agent()
        },
        ..PrepareConfig::default()
    }
}

fn small_policy() -> (nn::VarStore, PolicyNet) {
    tch::manual_seed(11);
    let vs = nn::VarStore::new(Device::Cpu);
    let config = PolicyConfig {
        dim: 16,
        heads: 2,
        ffn_hidden: 16,
        merge_layers: 1,
        seed_candidates: 20,
        merge_neighbours: 6,
    };
    let net = PolicyNet::new(&vs.root(), config);
    (vs, net)
}

#[test]
fn trajectories_follow_the_reference_rules_and_replay_exactly() {
    let scene = grid_scene(6);
    let config = every_superpoint_possible();
    let prepared = PreparedScene::new(&scene, 5, &config).unwrap();
    assert_eq!(prepared.possible_ids().len(), 36);
    let (_vs, policy) = small_policy();
    let features = Tensor::randn([36, 16], (Kind::Float, Device::Cpu));
    let scenes = [RolloutScene {
        prepared: &prepared,
        features: &features,
    }];
    let scorer = AtLeastThree {
        seen: Mutex::new(Vec::new()),
    };
    let rc = RolloutConfig {
        trajectories: 12,
        env_radius: 0.8,
        ..RolloutConfig::default()
    };
    let batch = rollout(
        &policy,
        &scenes,
        &scorer,
        &rc,
        &mut ChaCha8Rng::seed_from_u64(1),
    )
    .unwrap();
    assert!(batch.sampled + batch.skipped == 12);
    assert!(batch.sampled > 0);
    assert!(batch.trajectories.len() >= batch.sampled.min(rc.min_kept));
    assert_eq!(
        batch.candidates_scored,
        scorer.seen.lock().unwrap().len(),
        "every merge step is scored once"
    );
    for t in &batch.trajectories {
        assert_eq!(t.rewards.len(), 1 + t.merges.len());
        assert_eq!(t.dones.len(), t.rewards.len());
        assert!(*t.dones.last().unwrap());
        assert!(t.dones[..t.dones.len() - 1].iter().all(|d| !d));
        assert!(t.len() <= rc.max_steps);
        assert_eq!(t.rewards[0], -1.0, "the seed step is never rewarded");
        assert_eq!(t.seed.candidates.len(), 20);
        let seed = t.seed.candidates[t.seed.action];
        // Environment: within 0.8 m of the anchor.
        let (a, s) = (
            prepared.sp_centroid[t.anchor as usize],
            prepared.sp_centroid[seed as usize],
        );
        assert!(((a[0] - s[0]).powi(2) + (a[1] - s[1]).powi(2)).sqrt() <= 0.8 + 1e-5);
        let mut region = vec![seed];
        for m in &t.merges {
            assert_eq!(m.region, region);
            let frontier = prepared.frontier(&region);
            assert!(m.neighbours.iter().all(|n| frontier.contains(n)));
            assert_eq!(m.actions.len(), 7);
            for (j, &n) in m.neighbours.iter().enumerate() {
                if m.actions[1 + j] {
                    region.push(n);
                }
            }
            region.sort_unstable();
            region.dedup();
        }
        assert_eq!(t.region, region);
        let success = region.len() >= 3;
        assert_eq!(t.success(), success && !t.merges.is_empty());
        assert_eq!(*t.rewards.last().unwrap() == 10.0, t.success());
        // Old log-probs are the policy's.
        let tokens = features.index_select(
            0,
            &Tensor::from_slice(
                &t.seed
                    .candidates
                    .iter()
                    .map(|&c| c as i64)
                    .collect::<Vec<_>>(),
            ),
        );
        let out = tch::no_grad(|| policy.seed(&tokens.unsqueeze(0)));
        let lp = categorical_log_prob(&out.logits, &Tensor::from_slice(&[t.seed.action as i64]));
        assert!((lp.double_value(&[0]) - t.seed.log_prob as f64).abs() < 1e-5);
        assert!((out.value.double_value(&[0]) - t.seed.value as f64).abs() < 1e-5);
    }
    // Merge log-probs of the first merge step of the first trajectory with one.
    if let Some(t) = batch.trajectories.iter().find(|t| !t.merges.is_empty()) {
        let m = &t.merges[0];
        let w = prepared.region_weights(&m.region);
        let region = foundobj_agent::rollout::region_token(&features, &m.region, &w);
        let tokens = Tensor::cat(
            &[
                region.unsqueeze(0),
                foundobj_agent::rollout::gather(&features, &m.neighbours),
            ],
            0,
        );
        let out = tch::no_grad(|| policy.merge(&tokens.unsqueeze(0)));
        let a = Tensor::from_slice(
            &m.actions
                .iter()
                .map(|&a| a as i32 as f32)
                .collect::<Vec<_>>(),
        )
        .unsqueeze(0);
        let lp = Vec::<f32>::try_from(bernoulli_log_prob(&out.logits, &a).flatten(0, -1)).unwrap();
        for (x, y) in lp.iter().zip(&m.log_probs) {
            assert!((x - y).abs() < 1e-5);
        }
    }
    // Same seed, same rollout.
    let again = rollout(
        &policy,
        &scenes,
        &scorer,
        &rc,
        &mut ChaCha8Rng::seed_from_u64(1),
    )
    .unwrap();
    assert_eq!(again.trajectories, batch.trajectories);
}

#[test]
fn small_environments_are_skipped_and_bad_features_refused() {
    let scene = grid_scene(3);
    let config = every_superpoint_possible();
    let prepared = PreparedScene::new(&scene, 5, &config).unwrap();
    let (_vs, policy) = small_policy();
    let features = Tensor::randn([9, 16], (Kind::Float, Device::Cpu));
    let scorer = AtLeastThree {
        seen: Mutex::new(Vec::new()),
    };
    let scenes = [RolloutScene {
        prepared: &prepared,
        features: &features,
    }];
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    // 9 superpoints in all: no environment has more than 10.
    let batch = rollout(
        &policy,
        &scenes,
        &scorer,
        &RolloutConfig::default(),
        &mut rng,
    )
    .unwrap();
    assert_eq!(batch.sampled, 0);
    assert_eq!(batch.skipped, 9);
    let wrong = Tensor::randn([9, 8], (Kind::Float, Device::Cpu));
    let scenes = [RolloutScene {
        prepared: &prepared,
        features: &wrong,
    }];
    let err = rollout(
        &policy,
        &scenes,
        &scorer,
        &RolloutConfig::default(),
        &mut rng,
    )
    .unwrap_err();
    assert!(err.to_string().contains("expected [9, 16]"), "{err}");
}

#[test]
fn preparation_is_reproducible_from_the_seed() {
    let scene = grid_scene(4);
    let config = PrepareConfig::default();
    let a = PreparedScene::new(&scene, 9, &config).unwrap();
    let b = PreparedScene::new(&scene, 9, &config).unwrap();
    let c = PreparedScene::new(&scene, 10, &config).unwrap();
    assert_eq!(a.sp_centroid, b.sp_centroid);
    let (ia, ib) = (
        a.backbone_input(Device::Cpu).unwrap(),
        b.backbone_input(Device::Cpu).unwrap(),
    );
    assert!(ia.voxel_features.equal(&ib.voxel_features));
    // An actor's preparation: the same superpoint statistics and graph, no backbone input.
    let r = PreparedScene::for_rollout(&scene, 9, &config).unwrap();
    assert_eq!(r.sp_centroid, a.sp_centroid);
    assert_eq!(r.sp_voxels, a.sp_voxels);
    assert_eq!(r.possible, a.possible);
    assert_eq!(r.possible_neighbours, a.possible_neighbours);
    assert_eq!(r.num_backbone_voxels(), 0);
    let e = r.backbone_input(Device::Cpu).unwrap_err().to_string();
    assert!(e.contains("prepared for rollouts only"), "{e}");
    // From the statistics a task brings: the same again, and a mismatch named.
    let t = PreparedScene::from_stats(
        &scene,
        9,
        &config,
        a.sp_voxels.clone(),
        a.sp_centroid.clone(),
    )
    .unwrap();
    assert_eq!(t.sp_height, a.sp_height);
    assert_eq!(t.possible, a.possible);
    assert_eq!(t.possible_neighbours, a.possible_neighbours);
    assert_eq!(t.augmentation, a.augmentation);
    let e = PreparedScene::from_stats(&scene, 9, &config, vec![1; 3], a.sp_centroid.clone())
        .unwrap_err()
        .to_string();
    assert!(e.contains("statistics of 3"), "{e}");
    assert_ne!(a.sp_centroid, c.sp_centroid);
    // 100 points of 2.5 cm spacing per superpoint: sizes counted on 2 cm voxels, capped input.
    assert!(a.sp_voxels.iter().all(|&v| v > 50));
    assert_eq!(a.num_backbone_voxels(), 16 * 64);
    // Heights: the grid is flat, so every superpoint sits at the min-shifted height 0.
    assert!(a.sp_height.iter().all(|&h| h.abs() < 1e-4));
}

/// Counts its calls, otherwise [`AtLeastThree`].
struct Counting {
    inner: AtLeastThree,
    calls: Mutex<usize>,
}

impl RewardScorer for Counting {
    fn score_with_banks(
        &self,
        candidates: &[Candidate],
        banks: &[SceneBank],
    ) -> Vec<Result<RewardVerdict, ScoreError>> {
        *self.calls.lock().unwrap() += 1;
        self.inner.score_with_banks(candidates, banks)
    }
}

#[test]
fn tasks_in_lockstep_sample_what_each_task_samples_alone_in_fewer_calls() {
    let config = every_superpoint_possible();
    let scenes: Vec<PreparedScene> = (0..3)
        .map(|i| {
            let mut scene = grid_scene(5 + i);
            scene.name = format!("s{i}");
            PreparedScene::new(&scene, i as u64, &config).unwrap()
        })
        .collect();
    let (_vs, policy) = small_policy();
    let features: Vec<Tensor> = scenes
        .iter()
        .map(|p| Tensor::randn([p.num_superpoints() as i64, 16], (Kind::Float, Device::Cpu)))
        .collect();
    let anchors: Vec<Vec<u32>> = scenes
        .iter()
        .map(|p| p.possible_ids().iter().step_by(3).copied().collect())
        .collect();
    let rc = RolloutConfig {
        env_radius: 0.8,
        ..RolloutConfig::default()
    };
    let tasks: Vec<TaskInput<'_>> = (0..3)
        .map(|i| TaskInput {
            prepared: &scenes[i],
            features: &features[i],
            anchors: &anchors[i],
            seed: 40 + i as u64,
        })
        .collect();
    let counting = || Counting {
        inner: AtLeastThree {
            seen: Mutex::new(Vec::new()),
        },
        calls: Mutex::new(0),
    };
    let (together, apart) = (counting(), counting());
    let lockstep = run_tasks(&policy, &tasks, &together, &rc).unwrap();
    for (t, sampled) in tasks.iter().zip(&lockstep) {
        let alone = run_task(
            &policy, t.prepared, t.features, t.anchors, t.seed, &apart, &rc,
        )
        .unwrap();
        assert_eq!(sampled.trajectories, alone.trajectories);
        assert_eq!(sampled.candidates_scored, alone.candidates_scored);
        assert!(sampled.candidates_scored > 0);
    }
    let (calls_together, calls_apart) = (
        *together.calls.lock().unwrap(),
        *apart.calls.lock().unwrap(),
    );
    assert!(
        calls_together < calls_apart && calls_together < rc.max_steps,
        "{calls_together} calls in lockstep, {calls_apart} task by task"
    );
}
