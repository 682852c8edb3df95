//! The single-process training loop (DESIGN §1 learner + actor in one process, §6 run folder).
//!
//! Per iteration: pick a batch of scenes, draw each scene's augmentation from a seed, compute
//! superpoint features without gradient, roll out trajectories (reward from the given
//! scorer), build the memories, take the PPO step with the features recomputed with gradient
//! from the same augmentation, merge the successful regions into the pseudo-label store, and
//! log a row of `metrics.csv`. Every random draw of iteration `i` comes from a seed derived
//! from `(config.seed, i)`, so a resumed run draws what an uninterrupted one would have.
//!
//! Ground truth is read only by [`Trainer::evaluate`], which never feeds back into training.

use std::path::{Path, PathBuf};
use std::time::Instant;

use foundobj_actor::augment::AugmentConfig;
use foundobj_actor::{
    PrepareConfig, PreparedScene, RewardScorer, RolloutConfig, RolloutScene, rollout,
};
use foundobj_core::Scene;
use foundobj_core::dataset::Dataset;
use foundobj_core::eval::{EvalMode, EvalResult, evaluate};
use foundobj_core::gt::read_gt;
use foundobj_core::ncut::{NcutConfig, ncut_masks};
use foundobj_core::superpoint_stats::SuperpointStats;
use foundobj_models::backbone::{Backbone, BackboneConfig, BackboneInput};
use foundobj_models::device::DeviceSpec;
use foundobj_models::policy::{PolicyConfig, PolicyNet};
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Tensor};

use crate::auxiliary::{AuxConfig, LabelledEdges, edge_loss, labelled_edges};
use crate::checkpoint::{CheckpointState, Checkpoints};
use crate::error::{LearnerError, Result};
use crate::memory::Memories;
use crate::metrics::{MetricsLog, MetricsRow};
use crate::plots::write_plots;
use crate::ppo::PpoConfig;
use crate::predictions::{MaskSet, scene_predictions};
use crate::pseudo::{PseudoConfig, PseudoMask, PseudoStore};
use crate::update::{FeatureSource, ppo_update};

/// Everything a training run is configured with; defaults are the reference's where it has
/// one. Serialised as the run's `config.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// Seed of every random draw (0).
    pub seed: u64,
    /// Training iterations (1000).
    pub iterations: u64,
    /// Scenes per iteration (5).
    pub scenes_per_batch: usize,
    /// Train on this split of the dataset; empty = every scene (the default: pseudo labels
    /// are made for every scene the run is given).
    pub split: String,
    /// Save a checkpoint every this many iterations (10; the final one is always saved).
    pub checkpoint_every: u64,
    /// Evaluate the pseudo masks against `gt/` after iteration 1, every this many iterations
    /// and at the end (0 = only at the end). Evaluation never feeds back into training.
    pub eval_every: u64,
    /// Stop after this much training time, seconds (0 = no limit; `iterations` still caps).
    pub max_seconds: f64,
    /// libtorch intra-op threads (0 = libtorch's default).
    pub threads: usize,
    /// `cpu`, `cuda`, `cuda:N` or `auto`.
    pub device: String,
    /// Scene preparation and augmentation.
    pub prepare: PrepareConfig,
    /// Rollouts.
    pub rollout: RolloutConfig,
    /// Policy sizes.
    pub policy: PolicyConfig,
    /// Backbone sizes.
    pub backbone: BackboneConfig,
    /// PPO.
    pub ppo: PpoConfig,
    /// Pseudo-label store rules.
    pub pseudo: PseudoConfig,
    /// NCut masks used for deduplication (REFERENCE §5).
    pub ncut: NcutConfig,
    /// Auxiliary pseudo-label loss on the backbone.
    pub aux: AuxConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            seed: 0,
            iterations: 1000,
            scenes_per_batch: 5,
            split: String::new(),
            checkpoint_every: 10,
            eval_every: 0,
            max_seconds: 0.0,
            threads: 0,
            device: "cpu".into(),
            prepare: PrepareConfig {
                augment: AugmentConfig::default(),
                ..PrepareConfig::default()
            },
            rollout: RolloutConfig::default(),
            policy: PolicyConfig::default(),
            backbone: BackboneConfig::default(),
            ppo: PpoConfig::default(),
            pseudo: PseudoConfig::default(),
            ncut: NcutConfig::default(),
            aux: AuxConfig::default(),
        }
    }
}

impl TrainConfig {
    /// Checks what the networks and the loop need.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(LearnerError::Invalid(format!("train config: {m}")));
        if self.scenes_per_batch == 0 {
            return bad("scenes_per_batch must be ≥ 1".into());
        }
        if self.backbone.dim != self.policy.dim {
            return bad(format!(
                "backbone.dim {} differs from policy.dim {}",
                self.backbone.dim, self.policy.dim
            ));
        }
        if self.policy.heads <= 0 || self.policy.dim % self.policy.heads != 0 {
            return bad(format!(
                "policy.dim {} is not divisible by policy.heads {}",
                self.policy.dim, self.policy.heads
            ));
        }
        if self.policy.seed_candidates <= 0 || self.policy.merge_neighbours <= 0 {
            return bad("policy.seed_candidates and policy.merge_neighbours must be ≥ 1".into());
        }
        if self.rollout.max_steps == 0 {
            return bad("rollout.max_steps must be ≥ 1".into());
        }
        if self.ppo.minibatch_size == 0 {
            return bad("ppo.minibatch_size must be ≥ 1".into());
        }
        if self.aux.temperature.is_nan() || self.aux.temperature <= 0.0 {
            return bad("aux.temperature must be > 0".into());
        }
        self.device
            .parse::<DeviceSpec>()
            .map_err(|e| LearnerError::Invalid(format!("train config: device: {e}")))?;
        Ok(())
    }
}

/// The reward scorer's state that must survive a restart (its cost banks), as opaque JSON.
pub trait BankPersistence {
    /// A snapshot of every bank.
    fn snapshot(&self) -> Result<String>;
    /// Restores a snapshot taken by [`BankPersistence::snapshot`].
    fn restore(&self, snapshot: &str) -> Result<()>;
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
}

/// Paths of a run folder.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The folder.
    pub root: PathBuf,
}

impl RunDir {
    /// `config.toml`.
    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }
    /// `checkpoints/`.
    pub fn checkpoints(&self) -> PathBuf {
        self.root.join("checkpoints")
    }
    /// `pseudo/`.
    pub fn pseudo(&self) -> PathBuf {
        self.root.join("pseudo")
    }
    /// `metrics.csv`.
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.csv")
    }
    /// `plots/`.
    pub fn plots(&self) -> PathBuf {
        self.root.join("plots")
    }
    /// `eval.json`.
    pub fn eval(&self) -> PathBuf {
        self.root.join("eval.json")
    }
}

/// The learner, actor and reward in one process.
pub struct Trainer<'a> {
    config: TrainConfig,
    dataset: Dataset,
    run: RunDir,
    scenes: Vec<Scene>,
    sp_voxels: Vec<Vec<u32>>,
    device: Device,
    vars: nn::VarStore,
    backbone: Backbone,
    policy: PolicyNet,
    optimiser: nn::Optimizer,
    store: PseudoStore,
    metrics: MetricsLog,
    checkpoints: Checkpoints,
    scorer: &'a dyn RewardScorer,
    banks: Option<&'a dyn BankPersistence>,
    iteration: u64,
    elapsed_s: f64,
    gt: Option<Vec<(usize, Vec<u32>)>>,
}

/// splitmix64 of `a` and `b`: independent seeds per iteration and scene.
pub fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The scenes a run trains on: `split`, or every scene when it is empty.
pub fn training_scenes(dataset: &Dataset, split: &str) -> Result<Vec<String>> {
    Ok(if split.is_empty() {
        dataset.scene_names()
    } else {
        dataset.split(split)?.to_vec()
    })
}

impl<'a> Trainer<'a> {
    /// Sets up a run in `run_dir` over `dataset`: a fresh one, or (with `resume`) the last
    /// checkpoint of an existing one. `scorer` must know every training scene.
    pub fn new(
        dataset: Dataset,
        run_dir: &Path,
        config: TrainConfig,
        scorer: &'a dyn RewardScorer,
        banks: Option<&'a dyn BankPersistence>,
        resume: bool,
    ) -> Result<Self> {
        config.validate()?;
        if config.threads > 0 {
            tch::set_num_threads(config.threads as i32);
        }
        let device = config
            .device
            .parse::<DeviceSpec>()
            .and_then(DeviceSpec::resolve)
            .map_err(|e| LearnerError::Invalid(format!("device: {e}")))?;
        let run = RunDir {
            root: run_dir.to_path_buf(),
        };
        let names = training_scenes(&dataset, &config.split)?;
        if names.is_empty() {
            return Err(LearnerError::Invalid(format!(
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
        let (iteration, elapsed_s) = if resume {
            let state = checkpoints.load(&mut vars)?;
            if let (Some(b), Some(snapshot)) = (banks, &state.banks) {
                b.restore(snapshot)?;
            }
            (state.iteration, state.elapsed_s)
        } else {
            (0, 0.0)
        };
        let optimiser = nn::AdamW {
            wd: config.ppo.weight_decay,
            ..Default::default()
        }
        .build(&vars, config.ppo.learning_rate)?;
        let mut store = PseudoStore::open(&run.pseudo(), config.pseudo)?;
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
        Ok(Trainer {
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
            scorer,
            banks,
            iteration,
            elapsed_s,
            gt: None,
        })
    }

    /// Iterations completed.
    pub fn iteration(&self) -> u64 {
        self.iteration
    }

    /// The pseudo-label store.
    pub fn store(&self) -> &PseudoStore {
        &self.store
    }

    /// The metrics so far.
    pub fn metrics(&self) -> &MetricsLog {
        &self.metrics
    }

    /// Runs until `config.iterations` iterations are done, `config.max_seconds` of training
    /// time have passed, or `stop` says so (checked between iterations), checkpointing,
    /// evaluating and plotting as configured; a final checkpoint, evaluation (when GT exists)
    /// and plots are written at the end.
    pub fn run(&mut self, stop: &dyn Fn() -> bool) -> Result<Option<PseudoEval>> {
        let limit = self.config.max_seconds;
        while self.iteration < self.config.iterations
            && !(limit > 0.0 && self.elapsed_s >= limit)
            && !stop()
        {
            self.step()?;
            let it = self.iteration;
            let every = self.config.eval_every;
            if every > 0 && (it == 1 || it.is_multiple_of(every)) && it < self.config.iterations {
                self.evaluate_into_metrics()?;
            }
            if self.config.checkpoint_every > 0 && it.is_multiple_of(self.config.checkpoint_every) {
                self.checkpoint()?;
                write_plots(&self.run.plots(), self.metrics.rows())?;
            }
        }
        self.checkpoint()?;
        let result = self.evaluate_into_metrics()?;
        if let Some(r) = &result {
            let text = serde_json::to_string_pretty(r)
                .map_err(|e| LearnerError::Format(format!("cannot encode eval.json: {e}")))?;
            crate::pseudo::write_atomic(&self.run.eval(), text.as_bytes())?;
        }
        write_plots(&self.run.plots(), self.metrics.rows())?;
        Ok(result)
    }

    /// Saves a checkpoint now.
    pub fn checkpoint(&self) -> Result<()> {
        let banks = match self.banks {
            Some(b) => Some(b.snapshot()?),
            None => None,
        };
        self.checkpoints.save(
            &self.vars,
            CheckpointState {
                iteration: self.iteration,
                elapsed_s: self.elapsed_s,
                weights: String::new(),
                banks,
            },
        )
    }

    fn evaluate_into_metrics(&mut self) -> Result<Option<PseudoEval>> {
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

    /// Class-agnostic AP of the stored pseudo masks on the training scenes that have GT
    /// (`None` when none has). Reads `gt/` — evaluation only.
    pub fn evaluate(&mut self) -> Result<Option<PseudoEval>> {
        if self.gt.is_none() {
            let mut gt = Vec::new();
            for (i, s) in self.scenes.iter().enumerate() {
                if let Some(path) = self.dataset.gt_path(&s.name) {
                    gt.push((i, read_gt(&path)?));
                }
            }
            self.gt = Some(gt);
        }
        let gt = self.gt.as_ref().expect("filled above");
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
        }))
    }

    /// One training iteration.
    pub fn step(&mut self) -> Result<()> {
        let start = Instant::now();
        let it = self.iteration + 1;
        let seed = self.config.seed;
        let mut rng = ChaCha8Rng::seed_from_u64(mix(seed, it));
        let n = self.scenes.len();
        let picks = sample(&mut rng, n, self.config.scenes_per_batch.min(n)).into_vec();
        let prepared: Vec<PreparedScene> = picks
            .iter()
            .map(|&s| {
                PreparedScene::new(
                    &self.scenes[s],
                    mix(mix(seed, it), s as u64 + 1),
                    &self.config.prepare,
                )
            })
            .collect::<std::result::Result<_, _>>()?;
        let inputs: Vec<BackboneInput> = prepared
            .iter()
            .map(|p| p.backbone_input(self.device))
            .collect();
        let features: Vec<Tensor> =
            tch::no_grad(|| inputs.iter().map(|i| self.backbone.forward(i)).collect());
        let rollout_scenes: Vec<RolloutScene<'_>> = prepared
            .iter()
            .zip(&features)
            .map(|(p, f)| RolloutScene {
                prepared: p,
                features: f,
            })
            .collect();
        let batch = rollout(
            &self.policy,
            &rollout_scenes,
            self.scorer,
            &self.config.rollout,
            &mut rng,
        )?;
        let rollout_s = start.elapsed().as_secs_f64();

        let update_start = Instant::now();
        let memories =
            Memories::from_trajectories(&batch.trajectories, &prepared, &self.config.ppo);
        let aux_edges = if self.config.aux.weight > 0.0 {
            Some(self.aux_edges(&picks))
        } else {
            None
        };
        let mut source = BackboneSource {
            backbone: &self.backbone,
            inputs: &inputs,
            aux: self.config.aux,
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

        let mut new_masks = 0;
        for (b, &s) in picks.iter().enumerate() {
            let candidates: Vec<PseudoMask> = batch
                .trajectories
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
        let seconds = start.elapsed().as_secs_f64();
        self.elapsed_s += seconds;
        self.iteration = it;

        let (masks, semantic) = self.store.counts();
        let mut row = MetricsRow::default();
        let sampled = batch.sampled as f64;
        row.set("iteration", it as f64);
        row.set("elapsed_s", self.elapsed_s);
        row.set("scenes", picks.len() as f64);
        row.set("trajectories", sampled);
        row.set("kept_trajectories", batch.trajectories.len() as f64);
        row.set("skipped_anchors", batch.skipped as f64);
        if batch.sampled > 0 {
            row.set("success_rate", batch.successes as f64 / sampled);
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
        row.set("pseudo_new", new_masks as f64);
        row.set("pseudo_masks", masks as f64);
        row.set("pseudo_semantic", semantic as f64);
        row.set("rollout_s", rollout_s);
        row.set("update_s", update_s);
        row.set("iter_per_s", 1.0 / seconds);
        row.set("trajectories_per_s", sampled / seconds);
        row.set("candidates_per_s", batch.candidates_scored as f64 / seconds);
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
    aux: AuxConfig,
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
        edge_loss(features, edges, self.aux.temperature).map(|l| l * self.aux.weight)
    }
}
