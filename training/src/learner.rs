//! One training iteration split into what the learner does before and after the rollouts,
//! so that the same code serves the single-process run and the distributed one:
//!
//! * [`Learner::plan`] picks a batch of scenes, draws each scene's augmentation from a seed,
//!   computes the superpoint features without gradient, selects the label-free anchors and
//!   cuts them into one [`TaskSpec`] per scene, each with its own sampling seed;
//! * the tasks are rolled out — in this process ([`crate::trainer::Trainer`]) or by actor
//!   processes (the learner process's server) — with [`foundobj_agent::rollout::run_task`];
//! * [`Learner::optimise`] takes the sampled trajectories in task order, drops failed ones,
//!   builds the memories, takes the PPO step with the features recomputed with gradient from
//!   the same augmentation, merges the successful regions into the pseudo-label store and logs
//!   a row of `metrics.csv`.
//!
//! Every random draw of iteration `i` comes from a seed derived from `(config.seed, i)`, and
//! results are combined in task order whatever order they arrive in, so a run is reproducible
//! from its seed. Ground truth is read only by [`Learner::evaluate`].
//!
//! A run resumed from a checkpoint continues the interrupted run exactly: the optimiser's
//! moments are in the checkpoint, and the iterations that were planned before the
//! checkpoint's update (policy lag) are planned again with the weights and banks they had
//! ([`crate::checkpoint::PendingPlan`]).

use std::collections::{BTreeMap, VecDeque};
use std::time::Instant;

use foundobj_agent::rollout::{Sampled, finish_batch, select_anchors};
use foundobj_agent::{PreparedScene, Trajectory, wire};
use foundobj_core::Scene;
use foundobj_core::dataset::Dataset;
use foundobj_core::eval::{EvalMode, EvalResult, evaluate};
use foundobj_core::gt::read_gt;
use foundobj_core::ncut::ncut_masks;
use foundobj_core::superpoint_stats::SuperpointStats;
use foundobj_models::backbone::{Backbone, BackboneInput};
use foundobj_models::optim::{AdamW, AdamWParams};
use foundobj_models::policy::PolicyNet;
use foundobj_models::weights;
use foundobj_scoring::SceneBank;
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use tch::nn;
use tch::{Device, Tensor};

use crate::auxiliary::{LabelledEdges, edge_loss, labelled_edges};
use crate::checkpoint::{CheckpointState, Checkpoints, PendingPlan, weights_file};
use crate::config::{TrainConfig, mix, training_scenes};
use crate::diagnostics::{RewardDiagnostics, RewardSummary, SceneObjects};
use crate::error::{Result, TrainingError};
use crate::memory::Memories;
use crate::metrics::{MetricsLog, MetricsRow};
use crate::predictions::{MaskSet, scene_predictions};
use crate::pseudo::{PseudoMask, PseudoStore};
use crate::run_dir::RunDir;
use crate::update::{FeatureSource, ppo_update};

/// The reward scorer's state that must survive a restart (its cost banks), as opaque JSON.
pub trait BankPersistence {
    /// A snapshot of every bank.
    fn snapshot(&self) -> Result<String>;
    /// Restores a snapshot taken by [`BankPersistence::snapshot`].
    fn restore(&self, snapshot: &str) -> Result<()>;
}

/// Loads every variable of `vars` from safetensors `bytes` (read from `path`).
fn load_weights(vars: &nn::VarStore, path: &std::path::Path, bytes: &[u8]) -> Result<()> {
    weights::load(vars, "", bytes)
        .map_err(|e| TrainingError::Corrupt(format!("{}: {e}", path.display())))
}

/// Pseudo-mask AP, agent ∪ NCut and agent only.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PseudoEval {
    /// Scenes with ground truth that were evaluated.
    pub scenes: usize,
    /// Agent and NCut masks (the training targets).
    pub pseudo: EvalResult,
    /// The agent's masks only.
    pub agent: EvalResult,
    /// How right the reward was over the run (accepted regions against GT objects;
    /// [`crate::diagnostics`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reward: Option<RewardSummary>,
}

/// The var-store prefix of the policy parameters (what actors receive).
pub const POLICY_PREFIX: &str = "policy.";

/// One rollout task: trajectories from `anchors` of one scene of the batch.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskSpec {
    /// The scene's index in the batch.
    pub batch_index: usize,
    /// Scene id.
    pub scene_id: String,
    /// Seed of the scene's augmentation.
    pub augment_seed: u64,
    /// Anchor superpoints, one trajectory each.
    pub anchors: Vec<u32>,
    /// Seed of the trajectory sampling.
    pub seed: u64,
    /// The scene's cost bank as the pseudo-label store made it when the task was planned
    /// (`train.pseudo.feed_banks`); the rollout brings it to the scorer. `None`: the
    /// scorer's own bank.
    pub bank: Option<SceneBank>,
}

/// An iteration whose tasks are out: what [`Learner::optimise`] needs once they are back.
pub struct Plan {
    /// The iteration (1-based).
    pub iteration: u64,
    /// The policy version (updates applied) the features were computed with; the tasks roll
    /// out with this version.
    pub policy_version: u64,
    /// The tasks, in the order their results must be given to [`Learner::optimise`].
    pub tasks: Vec<TaskSpec>,
    picks: Vec<usize>,
    prepared: Vec<PreparedScene>,
    inputs: Vec<BackboneInput>,
    features: Vec<Tensor>,
    rng: ChaCha8Rng,
    planned_at: Instant,
    timing: PlanTiming,
    /// The policy weights of `policy_version` when it is not the learner's current one (an
    /// iteration planned again after a resume).
    replayed_policy: Option<Vec<u8>>,
}

/// Seconds of the learner's work on one iteration outside the update.
#[derive(Debug, Clone, Copy, Default)]
struct PlanTiming {
    /// The whole plan (scene choice, preparation, features, anchors).
    plan_s: f64,
    /// Preparing the picked scenes.
    prepare_s: f64,
    /// The backbone's features (no gradient).
    features_s: f64,
    /// Waiting for the tasks' results (in one process: rolling them out).
    wait_s: f64,
}

impl std::fmt::Debug for Plan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Plan")
            .field("iteration", &self.iteration)
            .field("policy_version", &self.policy_version)
            .field("tasks", &self.tasks.len())
            .finish_non_exhaustive()
    }
}

impl Plan {
    /// The prepared scene and the features of task `task`.
    pub fn task_scene(&self, task: usize) -> (&PreparedScene, &Tensor) {
        let b = self.tasks[task].batch_index;
        (&self.prepared[b], &self.features[b])
    }

    /// Counts `seconds` of waiting for (or, in one process, running) the plan's rollouts
    /// (`metrics.csv`'s `wait_s`).
    pub fn add_wait(&mut self, seconds: f64) {
        self.timing.wait_s += seconds;
    }

    /// The weights of the policy version the tasks roll out with (safetensors bytes), when
    /// the learner's current policy is a newer one: the plan of an iteration that a resumed
    /// run plans again as the interrupted run had planned it.
    pub fn replayed_policy(&self) -> Option<&[u8]> {
        self.replayed_policy.as_deref()
    }

    /// What a trajectory record of task `task` must agree with.
    pub fn record_limits(&self, task: usize, config: &TrainConfig) -> wire::RecordLimits {
        wire::RecordLimits {
            num_superpoints: self.task_scene(task).0.num_superpoints(),
            seed_candidates: config.policy.seed_candidates as usize,
            merge_neighbours: config.policy.merge_neighbours as usize,
            max_steps: config.rollout.max_steps,
        }
    }
}

/// How the rollouts of an iteration went on the transport (distributed runs only).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TransportStats {
    /// Policy versions between the rollouts and the update they feed: min, mean, max over
    /// the iteration's tasks.
    pub lag: (f64, f64, f64),
    /// Tasks issued again after their actor died or missed the deadline.
    pub reissued: u64,
    /// Submissions dropped as late duplicates.
    pub duplicates: u64,
    /// Submissions refused as malformed or unknown.
    pub rejected: u64,
    /// Actors that delivered results in this iteration.
    pub actors: u64,
}

/// The learner's state: networks, optimiser, pseudo-label store, metrics and checkpoints.
pub struct Learner<'a> {
    config: TrainConfig,
    dataset: Dataset,
    run: RunDir,
    scenes: Vec<Scene>,
    sp_voxels: Vec<Vec<u32>>,
    device: Device,
    vars: nn::VarStore,
    backbone: Backbone,
    policy: PolicyNet,
    optimiser: AdamW,
    store: PseudoStore,
    metrics: MetricsLog,
    checkpoints: Checkpoints,
    banks: Option<&'a dyn BankPersistence>,
    iteration: u64,
    planned: u64,
    elapsed_s: f64,
    last_finish: Instant,
    gt: Option<Vec<(usize, Vec<u32>)>>,
    /// The GT objects of every training scene (evaluation only, [`crate::diagnostics`]);
    /// loaded on first use.
    objects: Option<Vec<Option<SceneObjects>>>,
    /// The plans not optimised yet: iteration, policy version, each task's bank.
    live: VecDeque<(u64, u64, Vec<Option<SceneBank>>)>,
    /// Every variable's weights at the policy versions of the live plans (for a checkpoint
    /// to keep them).
    version_weights: BTreeMap<u64, Vec<u8>>,
    /// The pending plans of the checkpoint this run resumed from, to plan again.
    replay: VecDeque<PendingPlan>,
}

impl<'a> Learner<'a> {
    /// Sets up a run in `run.root` over `dataset`: a fresh one, or (with `resume`) the last
    /// checkpoint of an existing one. `banks` (the in-process scorer's cost banks) are saved
    /// with every checkpoint and restored on resume.
    pub fn new(
        dataset: Dataset,
        run: RunDir,
        config: TrainConfig,
        banks: Option<&'a dyn BankPersistence>,
        resume: bool,
    ) -> Result<Self> {
        config.validate()?;
        let device = config.compute_device()?;
        let names = training_scenes(&dataset, &config.split)?;
        if names.is_empty() {
            return Err(TrainingError::Config(format!(
                "dataset {} has no scenes to train on",
                dataset.root().display()
            )));
        }
        let scenes = names
            .iter()
            .map(|n| dataset.load_scene(n))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let sp_voxels = scenes
            .iter()
            .map(|s| SuperpointStats::compute(s, config.prepare.voxel).voxels)
            .collect();
        tch::manual_seed(mix(config.seed, 0x1417) as i64);
        let mut vars = nn::VarStore::new(device);
        let backbone = Backbone::new(&(vars.root() / "backbone"), config.backbone);
        let policy = PolicyNet::new(&(vars.root() / "policy"), config.policy);
        let checkpoints = Checkpoints::new(&run.checkpoints())?;
        // A run killed before its first checkpoint resumes from the start (its config and any
        // committed pseudo labels are kept).
        let resume = resume
            && {
                let committed = checkpoints.state()?.is_some();
                if !committed {
                    tracing::warn!(run = %run.root.display(), "no checkpoint yet: resuming from the start");
                }
                committed
            };
        let mut optimiser = AdamW::new(
            &vars,
            AdamWParams {
                lr: config.ppo.learning_rate,
                weight_decay: config.ppo.weight_decay,
                ..AdamWParams::default()
            },
        );
        let (iteration, elapsed_s, pseudo, replay) = if resume {
            let state = checkpoints.load(&mut vars)?;
            if let (Some(b), Some(snapshot)) = (banks, &state.banks) {
                b.restore(snapshot)?;
            }
            match &state.optimizer {
                Some(file) => optimiser.load(&checkpoints.path(file)).map_err(|e| {
                    TrainingError::Corrupt(format!("checkpoint optimiser state: {e}"))
                })?,
                None => tracing::warn!(
                    "the checkpoint has no optimiser state (an older version wrote it): the \
                     resumed run starts with fresh moments"
                ),
            }
            for p in &state.pending {
                if !checkpoints.path(&p.weights).is_file() {
                    return Err(TrainingError::Corrupt(format!(
                        "checkpoint: iteration {} was planned with {}, which is missing",
                        p.iteration, p.weights
                    )));
                }
            }
            (
                state.iteration,
                state.elapsed_s,
                state.pseudo,
                state.pending.into(),
            )
        } else {
            (0, 0.0, None, VecDeque::new())
        };
        let mut store = PseudoStore::open(&run.pseudo(), config.pseudo)?;
        if let Some(masks) = pseudo {
            // The masks committed after the checkpoint belong to iterations that are redone.
            store.restore(masks)?;
        }
        if config.pseudo.ncut_dedup {
            for scene in &scenes {
                if store.ncut_masks(&scene.name).is_none() && scene.sp_feature.is_some() {
                    let masks = ncut_masks(scene, &config.ncut)?
                        .into_iter()
                        .map(|m| PseudoMask {
                            superpoints: m.superpoints,
                            score: config.pseudo.ncut_score,
                            semantic: true,
                            iteration: 0,
                        })
                        .collect();
                    store.set_ncut(&scene.name, masks)?;
                }
            }
        }
        let metrics = MetricsLog::open(&run.metrics(), resume.then_some(iteration))?;
        Ok(Learner {
            config,
            dataset,
            run,
            scenes,
            sp_voxels,
            device,
            vars,
            backbone,
            policy,
            optimiser,
            store,
            metrics,
            checkpoints,
            banks,
            iteration,
            planned: iteration,
            elapsed_s,
            last_finish: Instant::now(),
            gt: None,
            objects: None,
            live: VecDeque::new(),
            version_weights: BTreeMap::new(),
            replay,
        })
    }

    /// The run's configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The run folder.
    pub fn run_dir(&self) -> &RunDir {
        &self.run
    }

    /// Iterations completed (= the policy version: updates applied).
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// The last iteration planned.
    pub fn planned(&self) -> u64 {
        self.planned
    }

    /// Training time so far, seconds.
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed_s
    }

    /// The pseudo-label store.
    pub fn store(&self) -> &PseudoStore {
        &self.store
    }

    /// The metrics so far.
    pub fn metrics(&self) -> &MetricsLog {
        &self.metrics
    }

    /// The policy network (the rollouts of an in-process run use it).
    pub fn policy(&self) -> &PolicyNet {
        &self.policy
    }

    /// A policy network with the weights of [`Learner::policy_weights`]' `bytes` (the
    /// rollouts of a replayed plan in this process, [`Plan::replayed_policy`]).
    pub fn policy_from(&self, bytes: &[u8]) -> Result<(nn::VarStore, PolicyNet)> {
        let vars = nn::VarStore::new(self.device);
        let policy = PolicyNet::new(&(vars.root() / "policy"), self.config.policy);
        weights::load(&vars, POLICY_PREFIX, bytes)
            .map_err(|e| TrainingError::Corrupt(format!("a replayed policy version: {e}")))?;
        Ok((vars, policy))
    }

    /// The policy parameters as safetensors bytes (what actors load).
    pub fn policy_weights(&self) -> Result<Vec<u8>> {
        foundobj_models::weights::encode(&self.vars, POLICY_PREFIX, None)
            .map_err(|e| TrainingError::Encode(format!("encoding the policy weights: {e}")))
    }

    /// Whether training should stop: `config.iterations` done or `config.max_seconds` spent.
    pub fn done(&self) -> bool {
        let limit = self.config.max_seconds;
        self.iteration >= self.config.iterations || (limit > 0.0 && self.elapsed_s >= limit)
    }

    /// Plans the next iteration: scenes, augmentations, features (no gradient) and tasks.
    /// After a resume, the iterations the checkpoint lists as pending are planned with the
    /// weights and banks they had.
    pub fn plan(&mut self) -> Result<Plan> {
        let it = self.planned + 1;
        let replay = match self.replay.front() {
            Some(r) if r.iteration == it => self.replay.pop_front(),
            _ => None,
        };
        let Some(replay) = replay else {
            let version = self.iteration;
            if !self.version_weights.contains_key(&version) {
                let now = self.all_weights()?;
                self.version_weights.insert(version, now);
            }
            return self.plan_with(version, None);
        };
        let current = self.all_weights()?;
        let path = self.checkpoints.path(&replay.weights);
        let then = std::fs::read(&path).map_err(|e| TrainingError::io(&path, e))?;
        load_weights(&self.vars, &path, &then)?;
        let planned = self
            .plan_with(replay.policy_version, Some(&replay.banks))
            .and_then(|mut plan| {
                plan.replayed_policy = Some(self.policy_weights()?);
                Ok(plan)
            });
        load_weights(&self.vars, &path, &current)?;
        self.version_weights.insert(replay.policy_version, then);
        planned
    }

    /// Every variable's weights as safetensors bytes.
    fn all_weights(&self) -> Result<Vec<u8>> {
        weights::encode(&self.vars, "", None)
            .map_err(|e| TrainingError::Encode(format!("encoding the weights: {e}")))
    }

    /// [`Learner::plan`] with the current weights, as policy version `version`, the tasks'
    /// banks from `banks` when given (else from the pseudo-label store).
    fn plan_with(&mut self, version: u64, banks: Option<&[Option<SceneBank>]>) -> Result<Plan> {
        let planned_at = Instant::now();
        let it = self.planned + 1;
        let seed = mix(self.config.seed, it);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = self.scenes.len();
        let picks = sample(&mut rng, n, self.config.scenes_per_batch.min(n)).into_vec();
        let preparing = Instant::now();
        let prepared: Vec<PreparedScene> = picks
            .iter()
            .map(|&s| {
                PreparedScene::new(
                    &self.scenes[s],
                    mix(seed, s as u64 + 1),
                    &self.config.prepare,
                )
            })
            .collect::<std::result::Result<_, _>>()?;
        let inputs: Vec<BackboneInput> = prepared
            .iter()
            .map(|p| p.backbone_input(self.device))
            .collect::<std::result::Result<_, _>>()?;
        let prepare_s = preparing.elapsed().as_secs_f64();
        let featuring = Instant::now();
        let features: Vec<Tensor> =
            tch::no_grad(|| inputs.iter().map(|i| self.backbone.forward(i)).collect());
        let features_s = featuring.elapsed().as_secs_f64();
        let refs: Vec<&PreparedScene> = prepared.iter().collect();
        let anchors = select_anchors(&refs, &self.config.rollout, &mut rng);
        let tasks: Vec<TaskSpec> = prepared
            .iter()
            .enumerate()
            .filter_map(|(b, p)| {
                let mine: Vec<u32> = anchors
                    .iter()
                    .filter(|(s, _)| *s == b)
                    .map(|&(_, a)| a)
                    .collect();
                (!mine.is_empty()).then(|| TaskSpec {
                    batch_index: b,
                    scene_id: p.name.clone(),
                    augment_seed: p.seed,
                    anchors: mine,
                    seed: mix(seed, 0x7a5c_0000 + b as u64),
                    bank: self.config.pseudo.feed_banks.then(|| SceneBank {
                        scene: p.name.clone(),
                        bank: self.store.bank(&p.name),
                    }),
                })
            })
            .collect();
        let tasks = match banks {
            Some(banks) if banks.len() == tasks.len() => tasks
                .into_iter()
                .zip(banks)
                .map(|(t, bank)| TaskSpec {
                    bank: bank.clone(),
                    ..t
                })
                .collect(),
            Some(banks) => {
                return Err(TrainingError::Corrupt(format!(
                    "checkpoint: iteration {it} was planned with {} task(s), now {}",
                    banks.len(),
                    tasks.len()
                )));
            }
            None => tasks,
        };
        self.planned = it;
        self.live
            .push_back((it, version, tasks.iter().map(|t| t.bank.clone()).collect()));
        Ok(Plan {
            iteration: it,
            policy_version: version,
            tasks,
            picks,
            prepared,
            inputs,
            features,
            rng,
            planned_at,
            timing: PlanTiming {
                plan_s: planned_at.elapsed().as_secs_f64(),
                prepare_s,
                features_s,
                wait_s: 0.0,
            },
            replayed_policy: None,
        })
    }

    /// Finishes `plan` with the sampled trajectories of its tasks (in task order): drops,
    /// PPO step, pseudo-label store, metrics row.
    pub fn optimise(
        &mut self,
        plan: Plan,
        results: Vec<Sampled>,
        transport: Option<TransportStats>,
    ) -> Result<()> {
        if plan.iteration != self.iteration + 1 {
            return Err(TrainingError::Protocol(format!(
                "iteration {} finished after iteration {}",
                plan.iteration, self.iteration
            )));
        }
        if results.len() != plan.tasks.len() {
            return Err(TrainingError::Protocol(format!(
                "iteration {}: {} task result(s) for {} task(s)",
                plan.iteration,
                results.len(),
                plan.tasks.len()
            )));
        }
        let Plan {
            iteration: it,
            tasks,
            picks,
            prepared,
            inputs,
            mut rng,
            planned_at,
            timing,
            ..
        } = plan;
        let mut sampled = Sampled::default();
        for (task, mut result) in tasks.iter().zip(results) {
            for t in &mut result.trajectories {
                t.scene = task.batch_index;
            }
            sampled.extend(result);
        }
        let rollout_s = planned_at.elapsed().as_secs_f64();
        let rollout_timing = sampled.timing;
        let batch = finish_batch(sampled, &self.config.rollout, &mut rng);

        let update_start = Instant::now();
        let memories =
            Memories::from_trajectories(&batch.trajectories, &prepared, &self.config.ppo);
        let aux_edges = (self.config.aux.weight > 0.0).then(|| self.aux_edges(&picks));
        let mut source = BackboneSource {
            backbone: &self.backbone,
            inputs: &inputs,
            aux_weight: self.config.aux.weight,
            aux_temperature: self.config.aux.temperature,
            edges: aux_edges,
        };
        let stats = ppo_update(
            &self.policy,
            &mut self.optimiser,
            &memories,
            &mut source,
            &self.config.ppo,
            &mut rng,
        );
        let update_s = update_start.elapsed().as_secs_f64();

        let storing = Instant::now();
        let new_masks = self.collect_pseudo_masks(&batch.trajectories, &picks, it)?;
        let store_s = storing.elapsed().as_secs_f64();
        let diagnosing = Instant::now();
        let diagnostics = self.diagnose(&batch.trajectories, &picks)?;
        let diagnostics_s = diagnosing.elapsed().as_secs_f64();
        let seconds = self.last_finish.elapsed().as_secs_f64();
        self.last_finish = Instant::now();
        self.elapsed_s += seconds;
        self.iteration = it;
        self.live.retain(|(i, _, _)| *i > it);
        let live = &self.live;
        self.version_weights
            .retain(|v, _| live.iter().any(|(_, version, _)| version == v));

        let (masks, semantic) = self.store.counts();
        let mut row = MetricsRow::default();
        let sampled = batch.sampled as f64;
        row.set("iteration", it as f64);
        row.set("elapsed_s", self.elapsed_s);
        row.set("scenes", picks.len() as f64);
        row.set("tasks", tasks.len() as f64);
        row.set("trajectories", sampled);
        row.set("kept_trajectories", batch.trajectories.len() as f64);
        row.set("skipped_anchors", batch.skipped as f64);
        if batch.sampled > 0 {
            row.set("success_rate", batch.successes as f64 / sampled);
            row.set(
                "success_rate_at_default",
                batch.successes_at_default as f64 / sampled,
            );
            row.set("mean_episode_length", batch.mean_length);
            row.set("mean_return", batch.mean_return);
            row.set("mean_step_reward", batch.mean_return / batch.mean_length);
        }
        row.set("candidates_scored", batch.candidates_scored as f64);
        if stats.steps > 0 {
            row.set("loss", stats.loss);
            row.set("loss_surrogate", stats.surrogate);
            row.set("loss_critic", stats.critic);
            row.set("loss_aux", stats.auxiliary);
            row.set("entropy_seed", stats.entropy_seed);
            row.set("entropy_merge", stats.entropy_merge);
            row.set("clip_fraction", stats.clip_fraction);
            row.set("approx_kl", stats.approx_kl);
        }
        if let Some(d) = &diagnostics {
            for (column, value) in d.columns() {
                row.set(&column, value);
            }
        }
        row.set("pseudo_new", new_masks as f64);
        row.set("pseudo_masks", masks as f64);
        row.set("pseudo_semantic", semantic as f64);
        row.set("rollout_s", rollout_s);
        row.set("update_s", update_s);
        row.set("iter_per_s", 1.0 / seconds);
        row.set("trajectories_per_s", sampled / seconds);
        row.set("candidates_per_s", batch.candidates_scored as f64 / seconds);
        row.set("plan_s", timing.plan_s);
        row.set("prepare_s", timing.prepare_s);
        row.set("features_s", timing.features_s);
        row.set("wait_s", timing.wait_s);
        row.set("store_s", store_s);
        row.set("diagnostics_s", diagnostics_s);
        row.set("rollout_policy_s", rollout_timing.policy_s);
        row.set("rollout_reward_s", rollout_timing.reward_s);
        row.set("score_queue_s", rollout_timing.server.queue_s);
        row.set("score_eligibility_s", rollout_timing.server.eligibility_s);
        row.set("score_center_field_s", rollout_timing.server.center_field_s);
        row.set("score_cut_cost_s", rollout_timing.server.cut_cost_s);
        if transport.is_some() {
            row.set("actor_prepare_s", rollout_timing.prepare_s);
            row.set("actor_task_wait_s", rollout_timing.task_wait_s);
            row.set("actor_submit_s", rollout_timing.submit_s);
        }
        if let Some(t) = transport {
            row.set("lag_min", t.lag.0);
            row.set("lag_mean", t.lag.1);
            row.set("lag_max", t.lag.2);
            row.set("tasks_reissued", t.reissued as f64);
            row.set("submissions_duplicate", t.duplicates as f64);
            row.set("submissions_rejected", t.rejected as f64);
            row.set("actors", t.actors as f64);
        }
        tracing::info!(
            iteration = it,
            success_rate = row.get("success_rate").unwrap_or(f64::NAN),
            trajectories = batch.sampled,
            pseudo_masks = masks,
            seconds,
            "iteration done"
        );
        self.metrics.push(row)?;
        Ok(())
    }

    /// Merges the accepted regions of `trajectories` (batch index `b` is scene `picks[b]`)
    /// into the pseudo-label store; the number of masks it added.
    fn collect_pseudo_masks(
        &mut self,
        trajectories: &[Trajectory],
        picks: &[usize],
        it: u64,
    ) -> Result<usize> {
        let mut new_masks = 0;
        for (b, &s) in picks.iter().enumerate() {
            let candidates: Vec<PseudoMask> = trajectories
                .iter()
                .filter(|t| t.scene == b)
                .filter_map(|t| {
                    let v = t.verdict?;
                    v.pseudo_score().map(|score| PseudoMask {
                        superpoints: t.region.clone(),
                        score,
                        semantic: v.semantic_ok,
                        iteration: it,
                    })
                })
                .collect();
            if candidates.is_empty() {
                continue;
            }
            let name = self.scenes[s].name.clone();
            new_masks += self
                .store
                .update(&name, candidates, &self.sp_voxels[s])?
                .added;
        }
        Ok(new_masks)
    }

    /// The reward's precision and recall this iteration against the GT objects of the picked
    /// scenes (`None` when none of them has GT). Evaluation only: reads `gt/`, changes nothing.
    fn diagnose(
        &mut self,
        trajectories: &[Trajectory],
        picks: &[usize],
    ) -> Result<Option<RewardDiagnostics>> {
        if !self.config.diagnostics {
            return Ok(None);
        }
        if self.objects.is_none() {
            self.load_gt()?;
            let mut objects: Vec<Option<SceneObjects>> = vec![None; self.scenes.len()];
            for (i, labels) in self.gt.as_ref().expect("loaded above") {
                objects[*i] = Some(SceneObjects::new(labels));
            }
            self.objects = Some(objects);
        }
        let all = self.objects.as_ref().expect("filled above");
        let objects: Vec<Option<&SceneObjects>> = picks.iter().map(|&s| all[s].as_ref()).collect();
        if objects.iter().all(Option::is_none) {
            return Ok(None);
        }
        let scenes: Vec<&Scene> = picks.iter().map(|&s| &self.scenes[s]).collect();
        Ok(Some(RewardDiagnostics::of(trajectories, &scenes, &objects)))
    }

    /// Saves a checkpoint now.
    pub fn checkpoint(&self) -> Result<()> {
        let banks = match self.banks {
            Some(b) => Some(b.snapshot()?),
            None => None,
        };
        let mut pending = Vec::new();
        let mut files = Vec::new();
        for (iteration, version, banks) in &self.live {
            let bytes = self.version_weights.get(version).ok_or_else(|| {
                TrainingError::Protocol(format!(
                    "iteration {iteration} was planned with version {version}, whose weights \
                     are not kept"
                ))
            })?;
            if !files.iter().any(|(v, _)| v == version) {
                files.push((*version, bytes.as_slice()));
            }
            pending.push(PendingPlan {
                iteration: *iteration,
                policy_version: *version,
                weights: weights_file(*version),
                banks: banks.clone(),
            });
        }
        self.checkpoints.save(
            &self.vars,
            &self.optimiser,
            &files,
            CheckpointState {
                iteration: self.iteration,
                elapsed_s: self.elapsed_s,
                weights: String::new(),
                banks,
                pseudo: Some(self.store.agent_masks().clone()),
                optimizer: None,
                pending,
            },
        )
    }

    /// Evaluates the pseudo masks into the last metrics row (when GT exists).
    pub fn evaluate_into_metrics(&mut self) -> Result<Option<PseudoEval>> {
        let result = self.evaluate()?;
        if let Some(r) = &result {
            self.metrics.amend_last(&[
                ("pseudo_ap", r.pseudo.ap),
                ("pseudo_ap50", r.pseudo.ap50),
                ("pseudo_ap25", r.pseudo.ap25),
                ("agent_ap", r.agent.ap),
                ("agent_ap50", r.agent.ap50),
                ("agent_ap25", r.agent.ap25),
            ])?;
        }
        Ok(result)
    }

    /// Reads `gt/` of every training scene that has it, once (evaluation and diagnostics only).
    fn load_gt(&mut self) -> Result<()> {
        if self.gt.is_none() {
            let mut gt = Vec::new();
            for (i, s) in self.scenes.iter().enumerate() {
                if let Some(path) = self.dataset.gt_path(&s.name) {
                    gt.push((i, read_gt(&path)?));
                }
            }
            self.gt = Some(gt);
        }
        Ok(())
    }

    /// Class-agnostic AP of the stored pseudo masks on the training scenes that have GT
    /// (`None` when none has). Reads `gt/` — evaluation only.
    pub fn evaluate(&mut self) -> Result<Option<PseudoEval>> {
        self.load_gt()?;
        let gt = self.gt.as_ref().expect("loaded above");
        if gt.is_empty() {
            return Ok(None);
        }
        let ncut_score = self.config.pseudo.ncut_score;
        let eval_set = |set: MaskSet| -> Result<EvalResult> {
            let preds: Vec<_> = gt
                .iter()
                .map(|(i, _)| scene_predictions(&self.store, &self.scenes[*i], set, ncut_score))
                .collect();
            let pairs: Vec<(&[u32], &_)> = gt
                .iter()
                .zip(&preds)
                .map(|((_, g), p)| (g.as_slice(), p))
                .collect();
            Ok(evaluate(&pairs, EvalMode::ClassAgnostic)?)
        };
        Ok(Some(PseudoEval {
            scenes: gt.len(),
            pseudo: eval_set(MaskSet::AgentAndNcut)?,
            agent: eval_set(MaskSet::Agent)?,
            reward: crate::diagnostics::summarise(self.metrics.rows()),
        }))
    }

    /// After an iteration: evaluation and checkpoint + plots as configured.
    pub fn after_iteration(&mut self) -> Result<()> {
        let it = self.iteration;
        let every = self.config.eval_every;
        if every > 0 && (it == 1 || it.is_multiple_of(every)) && it < self.config.iterations {
            let evaluating = Instant::now();
            self.evaluate_into_metrics()?;
            self.metrics
                .amend_last(&[("eval_s", evaluating.elapsed().as_secs_f64())])?;
        }
        if self.config.checkpoint_every > 0 && it.is_multiple_of(self.config.checkpoint_every) {
            let saving = Instant::now();
            self.checkpoint()?;
            crate::plots::write_plots(&self.run.plots(), self.metrics.rows())?;
            // Timed into the row after the checkpoint holds it: a resumed run's row keeps
            // the column empty, as the checkpoint's copy of the run had it.
            self.metrics
                .amend_last(&[("checkpoint_s", saving.elapsed().as_secs_f64())])?;
        }
        Ok(())
    }

    /// The end of a run: final checkpoint, evaluation (into `eval.json` when GT exists) and
    /// plots.
    pub fn conclude(&mut self) -> Result<Option<PseudoEval>> {
        self.checkpoint()?;
        let result = self.evaluate_into_metrics()?;
        if let Some(r) = &result {
            let text = serde_json::to_string_pretty(r)
                .map_err(|e| TrainingError::Encode(format!("cannot encode eval.json: {e}")))?;
            foundobj_core::atomic::write_atomic_bytes(&self.run.eval(), text.as_bytes())?;
        }
        crate::plots::write_plots(&self.run.plots(), self.metrics.rows())?;
        Ok(result)
    }

    /// Labelled contact edges of the picked scenes from the stored masks.
    fn aux_edges(&self, picks: &[usize]) -> Vec<LabelledEdges> {
        picks
            .iter()
            .map(|&s| {
                let scene = &self.scenes[s];
                let k = scene.num_superpoints();
                let mut owner: Vec<Option<usize>> = vec![None; k];
                let ncut = self.store.ncut_masks(&scene.name).unwrap_or(&[]);
                for (m, mask) in self.store.masks(&scene.name).iter().chain(ncut).enumerate() {
                    for &sp in &mask.superpoints {
                        if let Some(slot) = owner.get_mut(sp as usize)
                            && slot.is_none()
                        {
                            *slot = Some(m);
                        }
                    }
                }
                let edges: Vec<(u32, u32)> = (0..k)
                    .flat_map(|i| {
                        scene
                            .neighbours
                            .row(i)
                            .iter()
                            .filter(move |&&j| (j as usize) > i)
                            .map(move |&j| (i as u32, j))
                    })
                    .collect();
                labelled_edges(&edges, &owner)
            })
            .collect()
    }
}

/// Recomputes the batch's features with gradient through the backbone.
struct BackboneSource<'b> {
    backbone: &'b Backbone,
    inputs: &'b [BackboneInput],
    aux_weight: f64,
    aux_temperature: f64,
    edges: Option<Vec<LabelledEdges>>,
}

impl FeatureSource for BackboneSource<'_> {
    fn features(&mut self) -> Vec<Tensor> {
        self.inputs
            .iter()
            .map(|i| self.backbone.forward(i))
            .collect()
    }

    fn auxiliary_loss(&mut self, features: &[Tensor]) -> Option<Tensor> {
        let edges = self.edges.as_ref()?;
        edge_loss(features, edges, self.aux_temperature).map(|l| l * self.aux_weight)
    }
}
