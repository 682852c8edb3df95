//! PPO on tiny environments whose optimal policy is known, through the real policy network,
//! GAE, memories and update step. Flipping the advantage sign makes the policy learn the worst
//! action (the tests fail); removing the clip lets one update move the policy far beyond the
//! trust region (the clip test fails).

use foundobj_models::optim::{AdamW, AdamWParams, Sgd};
use foundobj_models::policy::{PolicyConfig, PolicyNet};
use foundobj_training::gae::gae;
use foundobj_training::memory::{Memories, MergeSample, SeedSample};
use foundobj_training::ppo::PpoConfig;
use foundobj_training::update::{FeatureSource, ppo_update};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tch::{Device, Kind, Tensor, nn};

const GOOD_SEED: usize = 3;
const GOOD_MERGES: [u32; 2] = [2, 5];

struct Fixed(Tensor);

impl FeatureSource for Fixed {
    fn features(&mut self) -> Vec<Tensor> {
        vec![self.0.shallow_clone()]
    }
    fn auxiliary_loss(&mut self, _features: &[Tensor]) -> Option<Tensor> {
        None
    }
}

/// libtorch's generator is global and the tests of this binary run in parallel threads:
/// seeding and drawing the initial weights happen under one lock, so every test starts from
/// the same network whatever the interleaving.
static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn setup() -> (nn::VarStore, PolicyNet, Tensor) {
    let _rng = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    tch::manual_seed(1);
    let vs = nn::VarStore::new(Device::Cpu);
    let policy = PolicyNet::new(
        &vs.root(),
        PolicyConfig {
            dim: 16,
            heads: 2,
            ffn_hidden: 32,
            merge_layers: 2,
            seed_candidates: 6,
            merge_neighbours: 6,
        },
    );
    let features = Tensor::randn([8, 16], (Kind::Float, Device::Cpu));
    (vs, policy, features)
}

/// One-step bandit over 6 seed candidates (superpoints 0..6): +10 for superpoint 3, else −1.
fn seed_probability(policy: &PolicyNet, features: &Tensor) -> Tensor {
    let tokens = features.narrow(0, 0, 6).unsqueeze(0);
    tch::no_grad(|| policy.seed(&tokens))
        .logits
        .softmax(-1, Kind::Float)
}

fn seed_memory(
    policy: &PolicyNet,
    features: &Tensor,
    rng: &mut ChaCha8Rng,
    config: &PpoConfig,
    sign: f32,
    good: usize,
) -> Memories {
    let tokens = features.narrow(0, 0, 6).unsqueeze(0);
    let out = tch::no_grad(|| policy.seed(&tokens));
    let probs = Vec::<f32>::try_from(out.logits.softmax(-1, Kind::Float).flatten(0, -1)).unwrap();
    let logp =
        Vec::<f32>::try_from(out.logits.log_softmax(-1, Kind::Float).flatten(0, -1)).unwrap();
    let value = out.value.double_value(&[0]) as f32;
    let mut memories = Memories::default();
    for _ in 0..32 {
        let mut u: f32 = rng.random();
        let mut a = 5;
        for (i, p) in probs.iter().enumerate() {
            u -= p;
            if u < 0.0 {
                a = i;
                break;
            }
        }
        let r = if a == good { 10.0 } else { -1.0 };
        let g = gae(&[r], &[value], &[true], config.gamma, config.lambda);
        memories.seed.push(SeedSample {
            scene: 0,
            candidates: (0..6).collect(),
            action: a,
            old_log_prob: logp[a],
            old_value: value,
            advantage: sign * g.advantages[0],
            target: g.targets[0],
        });
    }
    memories.normalise(config.advantage_eps);
    memories
}

fn train_seed(sign: f32) -> f64 {
    let (vs, policy, features) = setup();
    let config = PpoConfig {
        epochs: 4,
        minibatches: 1,
        minibatch_size: 32,
        ..PpoConfig::default()
    };
    let mut opt = AdamW::new(
        &vs,
        AdamWParams {
            lr: 3e-3,
            ..AdamWParams::default()
        },
    );
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut source = Fixed(features.shallow_clone());
    for _ in 0..60 {
        let memories = seed_memory(&policy, &features, &mut rng, &config, sign, GOOD_SEED);
        ppo_update(&policy, &mut opt, &memories, &mut source, &config, &mut rng);
    }
    seed_probability(&policy, &features).double_value(&[0, GOOD_SEED as i64])
}

#[test]
fn the_seed_policy_learns_the_rewarded_superpoint() {
    let p = train_seed(1.0);
    assert!(p > 0.9, "P(good seed) = {p}");
    let flipped = train_seed(-1.0);
    assert!(
        flipped < 0.1,
        "with the advantage sign flipped P(good seed) = {flipped}"
    );
}

/// One-step merge bandit: region = superpoint 0, neighbours 1..7; +10 iff exactly {2, 5} are
/// merged, else −1. The optimal policy merges 2 and 5 and nothing else.
fn merge_probabilities(policy: &PolicyNet, features: &Tensor) -> Vec<f32> {
    let tokens = features.narrow(0, 0, 7).unsqueeze(0);
    let out = tch::no_grad(|| policy.merge(&tokens));
    Vec::<f32>::try_from(out.logits.sigmoid().flatten(0, -1)).unwrap()
}

fn train_merge(sign: f32) -> Vec<f32> {
    let (vs, policy, features) = setup();
    let config = PpoConfig {
        epochs: 4,
        minibatches: 1,
        minibatch_size: 64,
        ..PpoConfig::default()
    };
    let mut opt = AdamW::new(
        &vs,
        AdamWParams {
            lr: 3e-3,
            ..AdamWParams::default()
        },
    );
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut source = Fixed(features.shallow_clone());
    for _ in 0..80 {
        let tokens = features.narrow(0, 0, 7).unsqueeze(0);
        let out = tch::no_grad(|| policy.merge(&tokens));
        let probs = Vec::<f32>::try_from(out.logits.sigmoid().flatten(0, -1)).unwrap();
        let value = out.value.double_value(&[0]) as f32;
        let mut memories = Memories::default();
        for _ in 0..64 {
            let actions: Vec<bool> = probs.iter().map(|&p| rng.random::<f32>() < p).collect();
            let log_probs: Vec<f32> = actions
                .iter()
                .zip(&probs)
                .map(|(&a, &p)| if a { p.ln() } else { (1.0 - p).ln() })
                .collect();
            let merged: Vec<u32> = (1..7u32).filter(|&j| actions[j as usize]).collect();
            let r = if merged == GOOD_MERGES { 10.0 } else { -1.0 };
            let g = gae(&[r], &[value], &[true], config.gamma, config.lambda);
            memories.merge.push(MergeSample {
                scene: 0,
                region: vec![0],
                weights: vec![1.0],
                neighbours: (1..7).collect(),
                actions,
                old_log_probs: log_probs,
                old_value: value,
                advantage: sign * g.advantages[0],
                target: g.targets[0],
            });
        }
        memories.normalise(config.advantage_eps);
        ppo_update(&policy, &mut opt, &memories, &mut source, &config, &mut rng);
    }
    merge_probabilities(&policy, &features)
}

#[test]
fn the_merge_policy_learns_which_neighbours_to_merge() {
    let p = train_merge(1.0);
    for j in 1..7 {
        let good = GOOD_MERGES.contains(&(j as u32));
        if good {
            assert!(p[j] > 0.85, "P(merge {j}) = {} ({p:?})", p[j]);
        } else {
            assert!(p[j] < 0.15, "P(merge {j}) = {} ({p:?})", p[j]);
        }
    }
    let flipped = train_merge(-1.0);
    let optimal: f32 = (1..7)
        .map(|j| {
            if GOOD_MERGES.contains(&(j as u32)) {
                flipped[j]
            } else {
                1.0 - flipped[j]
            }
        })
        .product();
    assert!(
        optimal < 0.05,
        "flipped sign still found the optimum: {flipped:?}"
    );
}

/// One PPO update of many epochs with a large step on one batch; returns P(good) before and
/// after, and the update's clip fraction.
fn one_long_update(clip: f64) -> (f64, f64, f64) {
    let (vs, policy, features) = setup();
    let config = PpoConfig {
        epochs: 100,
        minibatches: 1,
        minibatch_size: 32,
        critic_coef: 0.0,
        entropy_coef: 0.0,
        clip,
        ..PpoConfig::default()
    };
    let probs = Vec::<f64>::try_from(seed_probability(&policy, &features).flatten(0, -1)).unwrap();
    // The candidate of median probability is the rewarded one.
    let mut order: Vec<usize> = (0..6).collect();
    order.sort_by(|&a, &b| probs[a].total_cmp(&probs[b]));
    let good = order[3];
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let memories = seed_memory(&policy, &features, &mut rng, &config, 1.0, good);
    assert!(memories.seed.iter().any(|s| s.action == good));
    // Plain gradient descent: no momentum to carry the update past the point where the
    // clipped gradient vanishes.
    let mut opt = Sgd::new(&vs, 0.05);
    let mut source = Fixed(features.shallow_clone());
    let stats = ppo_update(&policy, &mut opt, &memories, &mut source, &config, &mut rng);
    let after = seed_probability(&policy, &features).double_value(&[0, good as i64]);
    (probs[good], after, stats.clip_fraction)
}

#[test]
fn the_clip_bounds_how_far_one_update_moves_the_policy() {
    // The clipped surrogate stops pushing a transition once its ratio leaves [0.8, 1.2] in
    // its advantage's direction, so P(good) grows by a bounded amount; with the clip
    // effectively off the same update drives it close to 1. Critic and entropy terms are off
    // so only the surrogate moves the shared token head.
    let (before, clipped, fraction) = one_long_update(0.2);
    let (_, unclipped, _) = one_long_update(1e9);
    eprintln!("{before} → clipped {clipped}, unclipped {unclipped}, clip fraction {fraction}");
    assert!(
        clipped > before * 1.05,
        "the update still improves: {before} → {clipped}"
    );
    // Pushing the unrewarded actions down stops once their ratios fall below 1 − ε = 0.8,
    // so their total mass stays near ≥ 0.8·(1 − before); allow some overshoot of the last
    // gradient steps (0.7).
    assert!(
        clipped < 1.0 - 0.7 * (1.0 - before),
        "one clipped update moved P(good) from {before} to {clipped}"
    );
    assert!(unclipped > 0.9, "unclipped: {before} → {unclipped}");
    assert!(fraction > 0.3, "many ratios end up clipped: {fraction}");
}
