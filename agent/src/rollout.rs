//! The rollout loop (REFERENCE §2.3, §2.5), batched over all live trajectories of a batch of
//! scenes: label-free anchors, one seed step, up to `max_steps − 1` merge steps, each merged
//! region scored, success (+10) ends a trajectory; most failed trajectories are dropped.
//!
//! Every random choice (anchor subset, seed candidates, neighbour slots, actions, drops) comes
//! from the caller's `ChaCha8Rng`, so a rollout is reproducible from a seed.

use std::time::Instant;

use foundobj_models::policy::{PolicyNet, bernoulli_log_prob, categorical_log_prob};
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::{Device, Kind, Tensor};

use crate::prepared::PreparedScene;
use crate::trajectory::{MergeStep, RolloutBatch, SeedStep, Trajectory};
use crate::{AgentError, Result};
use foundobj_scoring::{Candidate, RewardScorer, RewardVerdict, ScoreError, ScorePhases};

/// Rollout parameters; defaults are the reference's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RolloutConfig {
    /// Trajectories per batch of scenes (50).
    pub trajectories: usize,
    /// Radius of the seed environment around the anchor, metres (1.0).
    pub env_radius: f32,
    /// An anchor is used only if its environment has more superpoints than this (10).
    pub min_environment: usize,
    /// Steps per trajectory, the seed step included (5).
    pub max_steps: usize,
    /// Reward of a successful region (+10).
    pub success_reward: f32,
    /// Reward of every other step (−1).
    pub failure_reward: f32,
    /// Probability of dropping a failed trajectory (0.9) …
    pub drop_failed_probability: f64,
    /// … while more than this many trajectories remain (10).
    pub min_kept: usize,
    /// Take the most likely actions instead of sampling (demo / evaluation).
    pub greedy: bool,
}

impl Default for RolloutConfig {
    fn default() -> Self {
        RolloutConfig {
            trajectories: 50,
            env_radius: 1.0,
            min_environment: 10,
            max_steps: 5,
            success_reward: 10.0,
            failure_reward: -1.0,
            drop_failed_probability: 0.9,
            min_kept: 10,
            greedy: false,
        }
    }
}

/// A scene of the batch with its superpoint features (`[K, d]`, computed without gradient).
#[derive(Debug, Clone, Copy)]
pub struct RolloutScene<'a> {
    /// The prepared scene.
    pub prepared: &'a PreparedScene,
    /// Its superpoint features from the backbone.
    pub features: &'a Tensor,
}

/// A trajectory while it is being sampled.
struct Live {
    scene: usize,
    anchor: u32,
    env: Vec<u32>,
    seed: Option<SeedStep>,
    merges: Vec<MergeStep>,
    rewards: Vec<f32>,
    dones: Vec<bool>,
    region: Vec<u32>,
    frontier: Vec<u32>,
    verdict: Option<RewardVerdict>,
    success_at_default: bool,
    done: bool,
}

/// `np.random.choice(n, k, replace = n < k)`: `k` indices into `0..n`.
fn choose(rng: &mut ChaCha8Rng, n: usize, k: usize) -> Vec<usize> {
    if n >= k {
        sample(rng, n, k).into_vec()
    } else {
        (0..k).map(|_| rng.random_range(0..n)).collect()
    }
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.to_device(Device::Cpu).to_kind(Kind::Float).flatten(0, -1))
        .expect("a float tensor converts to Vec<f32>")
}

/// Samples trajectories over `scenes` with `policy`, scoring merged regions with `scorer`:
/// [`select_anchors`], [`sample_trajectories`] and [`finish_batch`] in one.
pub fn rollout(
    policy: &PolicyNet,
    scenes: &[RolloutScene<'_>],
    scorer: &dyn RewardScorer,
    config: &RolloutConfig,
    rng: &mut ChaCha8Rng,
) -> Result<RolloutBatch> {
    let prepared: Vec<&PreparedScene> = scenes.iter().map(|s| s.prepared).collect();
    let anchors = select_anchors(&prepared, config, rng);
    let sampled = sample_trajectories(policy, scenes, &anchors, scorer, config, rng)?;
    Ok(finish_batch(sampled, config, rng))
}

/// The anchors of one batch (REFERENCE §2.3): `config.trajectories` of the scenes'
/// label-free "possible" superpoints, drawn without replacement (all of them when fewer), as
/// `(scene index, superpoint)`.
pub fn select_anchors(
    scenes: &[&PreparedScene],
    config: &RolloutConfig,
    rng: &mut ChaCha8Rng,
) -> Vec<(usize, u32)> {
    let anchors: Vec<(usize, u32)> = scenes
        .iter()
        .enumerate()
        .flat_map(|(i, s)| s.possible_ids().into_iter().map(move |a| (i, a)))
        .collect();
    if anchors.len() > config.trajectories {
        sample(rng, anchors.len(), config.trajectories)
            .into_iter()
            .map(|i| anchors[i])
            .collect()
    } else {
        anchors
    }
}

/// Trajectories grown from given anchors, before any is dropped.
#[derive(Debug, Clone, Default)]
pub struct Sampled {
    /// One trajectory per anchor whose environment was large enough, in anchor order.
    pub trajectories: Vec<Trajectory>,
    /// Anchors skipped because their environment was too small.
    pub skipped: usize,
    /// Candidates sent to the scorer.
    pub candidates_scored: usize,
    /// Where the time went.
    pub timing: RolloutTiming,
}

impl Sampled {
    /// Appends `other` (its trajectories after these).
    pub fn extend(&mut self, other: Sampled) {
        self.trajectories.extend(other.trajectories);
        self.skipped += other.skipped;
        self.candidates_scored += other.candidates_scored;
        self.timing.add(&other.timing);
    }
}

/// Seconds of rollout work by phase. [`run_tasks`] fills the policy and reward phases; an
/// actor adds what happens around a task (scene preparation, waiting for the task,
/// submitting). Summed over an iteration's tasks they are `metrics.csv`'s `rollout_*_s` and
/// `actor_*_s` columns.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RolloutTiming {
    /// Policy forwards and sampling.
    pub policy_s: f64,
    /// Waiting for the scorer's verdicts (in a lockstep call, each task's share by candidates).
    pub reward_s: f64,
    /// Preparing the task's scene for the rollout (an actor; the learner times its own apart).
    pub prepare_s: f64,
    /// Waiting for the task (an actor asking the learner).
    pub task_wait_s: f64,
    /// Submitting the previous task's results (an actor).
    pub submit_s: f64,
    /// The scorer's own seconds by phase (a reward server's queue, gates, centre field and
    /// cut cost; in process the same but the queue), within `reward_s`.
    pub server: ScorePhases,
}

impl RolloutTiming {
    /// Adds `other` phase by phase.
    pub fn add(&mut self, other: &RolloutTiming) {
        self.policy_s += other.policy_s;
        self.reward_s += other.reward_s;
        self.prepare_s += other.prepare_s;
        self.task_wait_s += other.task_wait_s;
        self.submit_s += other.submit_s;
        self.server.add(&other.server);
    }
}

/// Samples one trajectory from each anchor `(scene index, superpoint)` of `anchors` with
/// `policy`, scoring merged regions with `scorer`. Nothing is dropped here.
pub fn sample_trajectories(
    policy: &PolicyNet,
    scenes: &[RolloutScene<'_>],
    anchors: &[(usize, u32)],
    scorer: &dyn RewardScorer,
    config: &RolloutConfig,
    rng: &mut ChaCha8Rng,
) -> Result<Sampled> {
    check_inputs(policy, scenes, anchors, config)?;
    let mut group = Group::start(scenes, anchors, config, rng.clone());
    tch::no_grad(|| run_groups(policy, std::slice::from_mut(&mut group), scorer, config))?;
    *rng = group.rng.clone();
    Ok(group.finish())
}

/// The checks of [`sample_trajectories`]: a step at least, features of the policy's width for
/// every scene, anchors of scenes of the batch and in range.
fn check_inputs(
    policy: &PolicyNet,
    scenes: &[RolloutScene<'_>],
    anchors: &[(usize, u32)],
    config: &RolloutConfig,
) -> Result<()> {
    if config.max_steps == 0 {
        return Err(AgentError::Rollout("rollout: max_steps must be ≥ 1".into()));
    }
    let dim = policy.config().dim;
    for s in scenes {
        let size = s.features.size();
        if size != [s.prepared.num_superpoints() as i64, dim] {
            return Err(AgentError::Rollout(format!(
                "scene {}: features of shape {size:?}, expected [{}, {dim}]",
                s.prepared.name,
                s.prepared.num_superpoints()
            )));
        }
    }
    for &(scene, anchor) in anchors {
        let Some(s) = scenes.get(scene) else {
            return Err(AgentError::Rollout(format!(
                "anchor of scene index {scene}, but the batch has {} scene(s)",
                scenes.len()
            )));
        };
        if anchor as usize >= s.prepared.num_superpoints() {
            return Err(AgentError::Rollout(format!(
                "scene {}: anchor {anchor} out of range (the scene has {} superpoints)",
                s.prepared.name,
                s.prepared.num_superpoints()
            )));
        }
    }
    Ok(())
}

/// Trajectories sampled from one random stream over a batch of scenes: one rollout task, or
/// the whole batch of [`sample_trajectories`].
struct Group<'s> {
    scenes: &'s [RolloutScene<'s>],
    live: Vec<Live>,
    rng: ChaCha8Rng,
    batch: Sampled,
}

impl<'s> Group<'s> {
    /// The live trajectories of `anchors` (those with a large enough environment).
    fn start(
        scenes: &'s [RolloutScene<'s>],
        anchors: &[(usize, u32)],
        config: &RolloutConfig,
        rng: ChaCha8Rng,
    ) -> Self {
        let mut skipped = 0;
        let mut live: Vec<Live> = Vec::new();
        for &(scene, anchor) in anchors {
            let env = scenes[scene]
                .prepared
                .environment(anchor, config.env_radius);
            if env.len() <= config.min_environment {
                skipped += 1;
                continue;
            }
            live.push(Live {
                scene,
                anchor,
                env,
                seed: None,
                merges: Vec::new(),
                rewards: Vec::new(),
                dones: Vec::new(),
                region: Vec::new(),
                frontier: Vec::new(),
                verdict: None,
                success_at_default: false,
                done: false,
            });
        }
        Group {
            scenes,
            live,
            rng,
            batch: Sampled {
                skipped,
                ..Sampled::default()
            },
        }
    }

    /// The sampled trajectories.
    fn finish(self) -> Sampled {
        let mut batch = self.batch;
        batch.trajectories = self
            .live
            .into_iter()
            .map(|t| Trajectory {
                scene: t.scene,
                anchor: t.anchor,
                seed: t.seed.expect("every live trajectory took its seed step"),
                merges: t.merges,
                rewards: t.rewards,
                dones: t.dones,
                region: t.region,
                verdict: t.verdict,
                success_at_default: t.success_at_default,
            })
            .collect();
        batch
    }
}

/// Runs `groups` in lockstep: every group draws from its own stream and runs its own policy
/// forwards exactly as it would alone; the candidates of all groups at a merge step go to
/// `scorer` in one call.
fn run_groups(
    policy: &PolicyNet,
    groups: &mut [Group<'_>],
    scorer: &dyn RewardScorer,
    config: &RolloutConfig,
) -> Result<()> {
    for g in groups.iter_mut().filter(|g| !g.live.is_empty()) {
        let start = Instant::now();
        seed_step(policy, g.scenes, &mut g.live, config, &mut g.rng);
        g.batch.timing.policy_s += start.elapsed().as_secs_f64();
    }
    for step in 1..config.max_steps {
        let mut proposals: Vec<(Vec<usize>, usize)> = Vec::with_capacity(groups.len());
        let mut candidates = Vec::new();
        for g in groups.iter_mut() {
            let start = Instant::now();
            let (active, mine) = propose_merges(policy, g.scenes, &mut g.live, config, &mut g.rng);
            g.batch.timing.policy_s += start.elapsed().as_secs_f64();
            g.batch.candidates_scored += mine.len();
            proposals.push((active, mine.len()));
            candidates.extend(mine);
        }
        if candidates.is_empty() {
            break;
        }
        let start = Instant::now();
        let verdicts = scorer.score(&candidates);
        let reward_s = start.elapsed().as_secs_f64();
        let server = scorer.take_phases();
        let total = candidates.len() as f64;
        for (g, (_, n)) in groups.iter_mut().zip(&proposals) {
            let share = *n as f64 / total;
            g.batch.timing.reward_s += reward_s * share;
            g.batch.timing.server.add(&server.share(share));
        }
        if verdicts.len() != candidates.len() {
            return Err(AgentError::Scorer(ScoreError::Unavailable(format!(
                "{} verdicts for {} candidates",
                verdicts.len(),
                candidates.len()
            ))));
        }
        let mut verdicts = verdicts.into_iter();
        for (g, (active, n)) in groups.iter_mut().zip(proposals) {
            let mine: Vec<_> = verdicts.by_ref().take(n).collect();
            settle_merges(g.scenes, &mut g.live, &active, mine, step, config)?;
        }
    }
    Ok(())
}

/// A rollout task's inputs (see [`run_task`]).
#[derive(Debug, Clone, Copy)]
pub struct TaskInput<'a> {
    /// The task's prepared scene.
    pub prepared: &'a PreparedScene,
    /// Its superpoint features.
    pub features: &'a Tensor,
    /// Anchor superpoints, one trajectory each.
    pub anchors: &'a [u32],
    /// Seed of the trajectory sampling.
    pub seed: u64,
}

/// Several rollout tasks in lockstep: each samples exactly as [`run_task`] would (its own
/// seed, its own policy forwards), and every merge step's candidates of all tasks go to
/// `scorer` in one call, so that a scorer that batches (the centre field) sees them together.
/// Gives what `run_task` gives task by task whenever the scorer's verdict on a candidate does
/// not depend on the other candidates of its call or on earlier calls (banks brought with the
/// call, the centre field; not a bank the scorer fills as it scores).
pub fn run_tasks(
    policy: &PolicyNet,
    tasks: &[TaskInput<'_>],
    scorer: &dyn RewardScorer,
    config: &RolloutConfig,
) -> Result<Vec<Sampled>> {
    let scenes: Vec<[RolloutScene<'_>; 1]> = tasks
        .iter()
        .map(|t| {
            [RolloutScene {
                prepared: t.prepared,
                features: t.features,
            }]
        })
        .collect();
    let anchors: Vec<Vec<(usize, u32)>> = tasks
        .iter()
        .map(|t| t.anchors.iter().map(|&a| (0, a)).collect())
        .collect();
    let mut groups = Vec::with_capacity(tasks.len());
    for ((t, scenes), anchors) in tasks.iter().zip(&scenes).zip(&anchors) {
        check_inputs(policy, scenes, anchors, config)?;
        groups.push(Group::start(
            scenes,
            anchors,
            config,
            ChaCha8Rng::seed_from_u64(t.seed),
        ));
    }
    tch::no_grad(|| run_groups(policy, &mut groups, scorer, config))?;
    Ok(groups.into_iter().map(Group::finish).collect())
}

/// t = 0: the seed policy picks one superpoint of every trajectory's environment.
fn seed_step(
    policy: &PolicyNet,
    scenes: &[RolloutScene<'_>],
    live: &mut [Live],
    config: &RolloutConfig,
    rng: &mut ChaCha8Rng,
) {
    let pc = *policy.config();
    let n = pc.seed_candidates as usize;
    let picks: Vec<Vec<u32>> = live
        .iter()
        .map(|t| {
            choose(rng, t.env.len(), n)
                .into_iter()
                .map(|i| t.env[i])
                .collect()
        })
        .collect();
    let tokens: Vec<Tensor> = live
        .iter()
        .zip(&picks)
        .map(|(t, p)| gather(scenes[t.scene].features, p))
        .collect();
    let out = policy.seed(&Tensor::stack(&tokens, 0));
    let probs = to_vec(&out.logits.softmax(-1, Kind::Float));
    let values = to_vec(&out.value);
    let actions: Vec<i64> = (0..live.len())
        .map(|b| {
            let row = &probs[b * n..(b + 1) * n];
            if config.greedy {
                argmax(row) as i64
            } else {
                sample_categorical(rng, row) as i64
            }
        })
        .collect();
    let device = out.logits.device();
    let log_probs = to_vec(&categorical_log_prob(
        &out.logits,
        &Tensor::from_slice(&actions).to_device(device),
    ));
    for (b, t) in live.iter_mut().enumerate() {
        let action = actions[b] as usize;
        let seed = picks[b][action];
        t.seed = Some(SeedStep {
            candidates: picks[b].clone(),
            action,
            log_prob: log_probs[b],
            value: values[b],
        });
        t.region = vec![seed];
        t.rewards.push(config.failure_reward);
        t.frontier = scenes[t.scene].prepared.frontier(&t.region);
        t.done = config.max_steps == 1 || t.frontier.is_empty();
        t.dones.push(t.done);
    }
}

/// Step `step` ≥ 1, first half: the merge policy grows every region still going. Returns the
/// indices of those trajectories and their new regions as candidates, in that order (none,
/// and nothing drawn, when no trajectory was left to grow).
fn propose_merges(
    policy: &PolicyNet,
    scenes: &[RolloutScene<'_>],
    live: &mut [Live],
    config: &RolloutConfig,
    rng: &mut ChaCha8Rng,
) -> (Vec<usize>, Vec<Candidate>) {
    let m = policy.config().merge_neighbours as usize;
    let active: Vec<usize> = (0..live.len()).filter(|&i| !live[i].done).collect();
    if active.is_empty() {
        return (active, Vec::new());
    }
    let slots: Vec<Vec<u32>> = active
        .iter()
        .map(|&i| {
            let f = &live[i].frontier;
            choose(rng, f.len(), m).into_iter().map(|j| f[j]).collect()
        })
        .collect();
    let tokens: Vec<Tensor> = active
        .iter()
        .zip(&slots)
        .map(|(&i, s)| {
            let t = &live[i];
            let prepared = scenes[t.scene].prepared;
            let features = scenes[t.scene].features;
            let region = region_token(features, &t.region, &prepared.region_weights(&t.region));
            Tensor::cat(&[region.unsqueeze(0), gather(features, s)], 0)
        })
        .collect();
    let out = policy.merge(&Tensor::stack(&tokens, 0));
    let probs = to_vec(&out.logits.sigmoid());
    let values = to_vec(&out.value);
    let actions: Vec<bool> = probs
        .iter()
        .map(|&p| {
            if config.greedy {
                p > 0.5
            } else {
                rng.random::<f32>() < p
            }
        })
        .collect();
    let action_tensor = Tensor::from_slice(
        &actions
            .iter()
            .map(|&a| if a { 1f32 } else { 0.0 })
            .collect::<Vec<_>>(),
    )
    .view([active.len() as i64, (m + 1) as i64])
    .to_device(out.logits.device());
    let log_probs = to_vec(&bernoulli_log_prob(&out.logits, &action_tensor));
    let mut candidates = Vec::with_capacity(active.len());
    for (b, &i) in active.iter().enumerate() {
        let row = b * (m + 1)..(b + 1) * (m + 1);
        let t = &mut live[i];
        let mut region = t.region.clone();
        for (j, &s) in slots[b].iter().enumerate() {
            if actions[row.start + 1 + j] {
                region.push(s);
            }
        }
        region.sort_unstable();
        region.dedup();
        t.merges.push(MergeStep {
            region: std::mem::replace(&mut t.region, region),
            neighbours: slots[b].clone(),
            actions: actions[row.clone()].to_vec(),
            log_probs: log_probs[row].to_vec(),
            value: values[b],
        });
        candidates.push(Candidate {
            scene: scenes[t.scene].prepared.name.clone(),
            superpoints: t.region.clone(),
        });
    }
    (active, candidates)
}

/// Step `step` ≥ 1, second half: the verdicts on the regions [`propose_merges`] grew for the
/// trajectories `active`, in that order.
fn settle_merges(
    scenes: &[RolloutScene<'_>],
    live: &mut [Live],
    active: &[usize],
    verdicts: Vec<std::result::Result<RewardVerdict, ScoreError>>,
    step: usize,
    config: &RolloutConfig,
) -> Result<()> {
    for (&i, verdict) in active.iter().zip(verdicts) {
        let verdict = verdict.map_err(|e| {
            AgentError::Scorer(e.context(format_args!(
                "scene {}, region {:?}",
                scenes[live[i].scene].prepared.name, live[i].region
            )))
        })?;
        let t = &mut live[i];
        let success = verdict.success();
        t.success_at_default |= verdict.success_at_default;
        t.verdict = Some(verdict);
        t.rewards.push(if success {
            config.success_reward
        } else {
            config.failure_reward
        });
        t.done = success || step + 1 == config.max_steps;
        if !t.done {
            t.frontier = scenes[t.scene].prepared.frontier(&t.region);
            t.done = t.frontier.is_empty();
        }
        t.dones.push(t.done);
    }
    Ok(())
}

/// One rollout task: a trajectory from each of `anchors` of one scene, sampled from `seed`.
/// The learner's in-process rollouts and the actor processes both run tasks through here, so
/// that the same task gives the same trajectories wherever it runs.
pub fn run_task(
    policy: &PolicyNet,
    prepared: &PreparedScene,
    features: &Tensor,
    anchors: &[u32],
    seed: u64,
    scorer: &dyn RewardScorer,
    config: &RolloutConfig,
) -> Result<Sampled> {
    let task = TaskInput {
        prepared,
        features,
        anchors,
        seed,
    };
    Ok(run_tasks(policy, &[task], scorer, config)?.remove(0))
}

/// Closes a batch: the statistics over every sampled trajectory, then failed trajectories
/// dropped with probability `drop_failed_probability` while more than `min_kept` remain.
pub fn finish_batch(
    sampled: Sampled,
    config: &RolloutConfig,
    rng: &mut ChaCha8Rng,
) -> RolloutBatch {
    let trajectories = sampled.trajectories;
    let mut batch = RolloutBatch {
        skipped: sampled.skipped,
        candidates_scored: sampled.candidates_scored,
        ..RolloutBatch::default()
    };
    if trajectories.is_empty() {
        return batch;
    }
    batch.sampled = trajectories.len();
    batch.successes = trajectories.iter().filter(|t| t.success()).count();
    batch.successes_at_default = trajectories.iter().filter(|t| t.success_at_default).count();
    batch.mean_length =
        trajectories.iter().map(|t| t.len()).sum::<usize>() as f64 / trajectories.len() as f64;
    batch.mean_return = trajectories
        .iter()
        .map(|t| t.rewards.iter().map(|&r| r as f64).sum::<f64>())
        .sum::<f64>()
        / trajectories.len() as f64;
    let mut remaining = trajectories.len();
    for t in trajectories {
        if remaining > config.min_kept
            && !t.success()
            && rng.random::<f64>() < config.drop_failed_probability
        {
            remaining -= 1;
            continue;
        }
        batch.trajectories.push(t);
    }
    batch
}

/// Rows `ids` of `features`.
pub fn gather(features: &Tensor, ids: &[u32]) -> Tensor {
    let idx: Vec<i64> = ids.iter().map(|&i| i as i64).collect();
    features.index_select(0, &Tensor::from_slice(&idx).to_device(features.device()))
}

/// The region token: `Σ w_i · features[region_i]`.
pub fn region_token(features: &Tensor, region: &[u32], weights: &[f32]) -> Tensor {
    let w = Tensor::from_slice(weights)
        .to_device(features.device())
        .unsqueeze(1);
    (gather(features, region) * w).sum_dim_intlist(0, false, Kind::Float)
}

fn argmax(row: &[f32]) -> usize {
    row.iter()
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |best, (i, &p)| {
            if p > best.1 { (i, p) } else { best }
        })
        .0
}

fn sample_categorical(rng: &mut ChaCha8Rng, probs: &[f32]) -> usize {
    let total: f64 = probs.iter().map(|&p| p as f64).sum();
    let mut u = rng.random::<f64>() * total;
    for (i, &p) in probs.iter().enumerate() {
        u -= p as f64;
        if u < 0.0 {
            return i;
        }
    }
    probs.len() - 1
}
