//! The actor process (DESIGN §1): joins the learner, pulls rollout tasks, keeps the policy
//! versions its tasks name, rebuilds each task's prepared scene from the shared dataset and
//! the task's augmentation seed, samples trajectories with [`run_task`] while a reward server
//! scores the candidates, and submits the compact records. It keeps nothing that cannot be
//! rebuilt: kill it at any moment and the learner re-issues its task.

pub mod link;

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use foundobj_core::Scene;
use foundobj_core::dataset::Dataset;
use foundobj_models::policy::{PolicyConfig, PolicyNet};
use foundobj_proto::arrays::{f32_values, u32_values};
use foundobj_proto::v1 as pb;
use foundobj_reward_client::pool::RewardPool;
use serde::Deserialize;
use tch::Device;
use tch::nn::VarStore;

use crate::{ActorError, Result};
use foundobj_agent::rollout::run_task;
use foundobj_agent::wire::{features_from_record, timing_record, trajectory_record};
use foundobj_agent::{PrepareConfig, PreparedScene, RolloutConfig};
use foundobj_process::metrics::Exporter;
use foundobj_reward_client::{RemoteScorer, convert};
use foundobj_scoring::{SceneBank, WithBanks};
use link::LearnerLink;

/// What the actor needs of the run's training configuration (the learner's `TrainConfig`
/// TOML; other sections are ignored).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default)]
pub struct ActorConfig {
    /// libtorch threads (0 = its default).
    pub threads: usize,
    /// Scene preparation and augmentation.
    pub prepare: PrepareConfig,
    /// Rollouts.
    pub rollout: RolloutConfig,
    /// Policy sizes.
    pub policy: PolicyConfig,
}

/// How an actor runs.
#[derive(Debug, Clone)]
pub struct WorkerOptions {
    /// The learner's address.
    pub learner: String,
    /// The reward servers' addresses (default: the ones the learner names); scenes are
    /// routed to them by [`foundobj_reward_client::pool`]'s rule.
    pub reward: Vec<String>,
    /// The dataset folder (default: the one the learner names).
    pub dataset: Option<PathBuf>,
    /// The actor id (unique in the run).
    pub id: String,
    /// libtorch threads (0 = the run's setting).
    pub threads: usize,
    /// Where to serve `GET /metrics` (none by default).
    pub metrics_addr: Option<std::net::SocketAddr>,
    /// Give up when the learner or the reward server cannot be reached for this long.
    pub give_up_after: Duration,
    /// Token and TLS for the learner and the reward server.
    pub security: foundobj_security::ClientSecurity,
}

/// What an actor did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WorkerSummary {
    /// Tasks rolled out and accepted.
    pub tasks: u64,
    /// Trajectories in them.
    pub trajectories: u64,
    /// Submissions the learner refused (duplicates after a re-issue, mostly).
    pub refused: u64,
}

/// A fresh number per process start.
fn incarnation() -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    nanos ^ (u64::from(std::process::id()) << 40)
}

/// Retries `f` on `Unavailable` errors with exponential backoff (50 ms … 2 s) until
/// `give_up_after` has passed since the first failure.
fn with_retry<T, F: std::future::Future<Output = Result<T>>>(
    runtime: &tokio::runtime::Runtime,
    give_up_after: Duration,
    what: &str,
    f: impl FnMut() -> F,
) -> Result<T> {
    retry_recovering(runtime, give_up_after, what, f, || {})
}

/// [`with_retry`] that calls `recover` (outside the runtime) after every failed attempt, e.g.
/// to reconnect to a learner that restarted.
fn retry_recovering<T, F: std::future::Future<Output = Result<T>>>(
    runtime: &tokio::runtime::Runtime,
    give_up_after: Duration,
    what: &str,
    mut f: impl FnMut() -> F,
    mut recover: impl FnMut(),
) -> Result<T> {
    let start = Instant::now();
    let mut backoff = Duration::from_millis(50);
    loop {
        match runtime.block_on(f()) {
            Err(ActorError::Unavailable(e)) if start.elapsed() < give_up_after => {
                tracing::warn!(error = %e, retry_in_ms = backoff.as_millis() as u64, "{what}");
                std::thread::sleep(backoff);
                backoff = (backoff * 2).min(Duration::from_secs(2));
                recover();
            }
            other => return other,
        }
    }
}

/// A joined actor: its link to the learner (made anew after a failed call) and its scorer.
struct Session<'a> {
    options: &'a WorkerOptions,
    runtime: tokio::runtime::Runtime,
    link: std::cell::RefCell<LearnerLink>,
    incarnation: u64,
    scorer: RemoteScorer,
    /// What `/metrics` serves.
    exporter: Exporter,
}

impl Session<'_> {
    /// A fresh link to the learner.
    fn connect(&self) -> impl std::future::Future<Output = Result<LearnerLink>> + '_ {
        LearnerLink::connect(
            &self.options.learner,
            Duration::from_secs(5),
            &self.options.security,
        )
    }

    /// After a failed call the link is made anew: a restarted learner is a new server (a new
    /// shared-memory service, a new WatchPolicy stream).
    fn reconnect(&self) {
        if let Ok(fresh) = self.runtime.block_on(self.connect()) {
            let _guard = self.runtime.enter();
            fresh.watch(&self.options.id);
            *self.link.borrow_mut() = fresh;
        }
    }
}

/// Runs an actor until the learner says the run is over or `stop` is set.
pub fn run(options: &WorkerOptions, stop: &AtomicBool) -> Result<WorkerSummary> {
    let (session, worker) = join(options)?;
    work(&session, worker, stop)
}

/// Connects to the learner and joins the run, then to the reward servers it names.
fn join(options: &WorkerOptions) -> Result<(Session<'_>, Worker)> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .thread_name("actor-io")
        .build()
        .map_err(|e| ActorError::Unavailable(format!("tokio runtime: {e}")))?;
    let exporter = Exporter::new("foundobj_actor").map_err(|e| ActorError::Setup(e.to_string()))?;
    if let Some(addr) = options.metrics_addr {
        let local = foundobj_process::metrics::spawn(runtime.handle(), addr, exporter.renderer())
            .map_err(|e| ActorError::Setup(format!("metrics endpoint {addr}: {e}")))?;
        println!("metrics http://{local}/metrics");
    }
    let give_up = options.give_up_after;
    let incarnation = incarnation();
    let connect =
        || LearnerLink::connect(&options.learner, Duration::from_secs(5), &options.security);
    let link = std::cell::RefCell::new(with_retry(
        &runtime,
        give_up,
        "connecting to the learner",
        connect,
    )?);
    let hostname = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_default();
    let join = with_retry(&runtime, give_up, "joining the learner", || {
        let mut link = link.borrow().clone();
        let request = pb::JoinRequest {
            actor_id: options.id.clone(),
            hostname: hostname.clone(),
            threads: options.threads as u32,
            incarnation,
        };
        async move { link.join(request).await }
    })?;
    let config: ActorConfig = toml::from_str(&join.config_toml)
        .map_err(|e| ActorError::Setup(format!("the learner's configuration: {e}")))?;
    let threads = if options.threads > 0 {
        options.threads
    } else {
        config.threads
    };
    foundobj_models::device::set_compute_threads(threads);
    {
        let _guard = runtime.enter();
        link.borrow().watch(&options.id);
    }
    let reward_addresses: Vec<String> = if options.reward.is_empty() {
        join.reward_address
            .split(',')
            .filter(|a| !a.is_empty())
            .map(String::from)
            .collect()
    } else {
        options.reward.clone()
    };
    if reward_addresses.is_empty() {
        return Err(ActorError::Setup(
            "no reward server: pass one, or start the learner with one".into(),
        ));
    }
    let pool = with_retry(
        &runtime,
        give_up,
        "connecting to the reward servers",
        || async {
            RewardPool::connect(
                &reward_addresses,
                Duration::from_secs(60),
                1 << 30,
                &options.security,
            )
            .await
            .map_err(|e| ActorError::Unavailable(e.to_string()))
        },
    )?;
    {
        let _guard = runtime.enter();
        pool.spawn_refresh(Duration::from_secs(30));
    }
    let reward_address = reward_addresses.join(",");
    let dataset_dir = options
        .dataset
        .clone()
        .unwrap_or_else(|| PathBuf::from(&join.dataset));
    let dataset = Dataset::open(&dataset_dir)
        .map_err(|e| ActorError::Setup(format!("dataset {}: {e}", dataset_dir.display())))?;
    tracing::info!(actor = %options.id, run = %join.run_id, reward = %reward_address, dataset = %dataset_dir.display(), "joined");
    let scorer = RemoteScorer::new(pool, runtime.handle().clone());
    let worker = Worker {
        config,
        dataset,
        policies: BTreeMap::new(),
        scenes: HashMap::new(),
    };
    Ok((
        Session {
            options,
            runtime,
            link,
            incarnation,
            scorer,
            exporter,
        },
        worker,
    ))
}

/// Takes tasks until the learner says the run is over or `stop` is set.
fn work(session: &Session<'_>, mut worker: Worker, stop: &AtomicBool) -> Result<WorkerSummary> {
    let Session {
        options,
        runtime,
        link,
        incarnation,
        scorer,
        exporter,
    } = session;
    let (options, incarnation) = (*options, *incarnation);
    let give_up = options.give_up_after;
    let reconnect = || session.reconnect();
    let mut summary = WorkerSummary::default();
    // A task that rolling out again cannot fix goes back to the learner with its reason; any
    // other error ends the actor (the supervisor restarts it).
    let fail_task = |task: &pb::RolloutTask, e: ActorError| -> Result<()> {
        let failure = permanent_failure(&e).ok_or(e)?;
        report_failure(
            runtime,
            give_up,
            link,
            reconnect,
            task,
            options,
            incarnation,
            failure,
        )
    };
    // Since the last submission ended (the wait for the next task), and how long it took.
    let mut idle_since = Instant::now();
    let mut last_submit_s = 0.0;
    while !stop.load(Ordering::Acquire) {
        let request = pb::NextTaskRequest {
            actor_id: options.id.clone(),
            incarnation,
            wait_ms: 2000,
        };
        let response = retry_recovering(
            runtime,
            give_up,
            "asking for a task",
            || {
                let mut link = link.borrow().clone();
                let request = request.clone();
                async move { link.next_task(request).await }
            },
            reconnect,
        )?;
        use pb::next_task_response::Result as R;
        let task = match response.result {
            Some(R::Task(t)) => t,
            Some(R::Wait(_)) | None => continue,
            Some(R::Finished(_)) => break,
        };
        let started = Instant::now();
        let policy_version = task.policy_version;
        if !worker.policies.contains_key(&policy_version) {
            let weights = retry_recovering(
                runtime,
                give_up,
                "fetching the policy",
                || {
                    let mut link = link.borrow().clone();
                    async move { link.policy(policy_version, Duration::from_secs(5)).await }
                },
                reconnect,
            );
            let added = match weights {
                Ok(w) => worker.add_policy(policy_version, &w),
                Err(ActorError::NotFound(e)) => {
                    tracing::warn!(task = task.task_id, error = %e, "task skipped");
                    continue;
                }
                Err(e) => return Err(e),
            };
            if let Err(e) = added {
                fail_task(&task, e)?;
                continue;
            }
        }
        let task_wait_s = idle_since.elapsed().as_secs_f64();
        // A reward server that fails (restarting, say) is waited for: the same task is rolled
        // out again from its seed, up to the give-up time. A failure that rolling out again
        // cannot fix goes back to the learner with the task.
        let retry_start = Instant::now();
        let rolled = loop {
            match worker.roll_out(&task, scorer) {
                Err(ActorError::Scorer(e))
                    if !e.is_permanent() && retry_start.elapsed() < give_up =>
                {
                    tracing::warn!(task = task.task_id, error = %e, "reward server failed; rolling out again");
                    std::thread::sleep(Duration::from_millis(500));
                }
                other => break other,
            }
        };
        let sampled = match rolled {
            Ok(mut s) => {
                s.timing.task_wait_s = task_wait_s;
                s.timing.submit_s = last_submit_s;
                s
            }
            Err(e) => {
                fail_task(&task, e)?;
                continue;
            }
        };
        let batch = pb::TrajectoryBatch {
            task_id: task.task_id,
            actor_id: options.id.clone(),
            policy_version,
            trajectories: sampled.trajectories.iter().map(trajectory_record).collect(),
            incarnation,
            skipped: sampled.skipped as u32,
            candidates_scored: sampled.candidates_scored as u32,
            seconds: started.elapsed().as_secs_f64(),
            failure: None,
            timing: Some(timing_record(&sampled.timing)),
        };
        let submitting = Instant::now();
        let ack = submit(
            runtime,
            give_up,
            link,
            reconnect,
            &batch,
            "submitting trajectories",
        )?;
        last_submit_s = submitting.elapsed().as_secs_f64();
        idle_since = Instant::now();
        export_task(exporter, &sampled.timing, last_submit_s);
        if ack.accepted {
            summary.tasks += 1;
            summary.trajectories += batch.trajectories.len() as u64;
            exporter.count("tasks", 1.0);
            exporter.count("trajectories", batch.trajectories.len() as f64);
        } else {
            summary.refused += 1;
            exporter.count("refused", 1.0);
            tracing::warn!(task = task.task_id, reason = %ack.reason, "submission refused");
        }
    }
    tracing::info!(actor = %options.id, tasks = summary.tasks, trajectories = summary.trajectories, "actor done");
    Ok(summary)
}

/// Adds a rolled-out task's seconds by phase to the actor's `/metrics` (`submit_s`: this
/// task's submission, just timed).
fn export_task(exporter: &Exporter, t: &foundobj_agent::rollout::RolloutTiming, submit_s: f64) {
    for (phase, seconds) in [
        ("task_wait", t.task_wait_s),
        ("prepare", t.prepare_s),
        ("policy", t.policy_s),
        ("reward", t.reward_s),
        ("submit", submit_s),
        ("score_queue", t.server.queue_s),
        ("score_eligibility", t.server.eligibility_s),
        ("score_center_field", t.server.center_field_s),
        ("score_cut_cost", t.server.cut_cost_s),
    ] {
        exporter.add_seconds(phase, seconds);
    }
}

/// The report of a task failure that rolling out again cannot fix: a permanent refusal by the
/// reward server, or a task this actor cannot use (its scene does not load, its features or
/// policy do not fit). `None` for a transient failure.
fn permanent_failure(e: &ActorError) -> Option<pb::TaskFailure> {
    match e {
        ActorError::Scorer(s) if s.is_permanent() => Some(pb::TaskFailure {
            code: s.code().to_string(),
            message: s.message().to_string(),
        }),
        ActorError::Task(m) => Some(pb::TaskFailure {
            code: "INVALID_TASK".to_string(),
            message: m.clone(),
        }),
        _ => None,
    }
}

/// Tells the learner that `task` failed for good (it decides whether to issue the task once
/// more or to fail the run).
#[allow(clippy::too_many_arguments)]
fn report_failure(
    runtime: &tokio::runtime::Runtime,
    give_up: Duration,
    link: &std::cell::RefCell<LearnerLink>,
    reconnect: impl FnMut(),
    task: &pb::RolloutTask,
    options: &WorkerOptions,
    incarnation: u64,
    failure: pb::TaskFailure,
) -> Result<()> {
    tracing::error!(task = task.task_id, scene = %task.scene_id, code = %failure.code, error = %failure.message, "the task cannot be rolled out; reporting it to the learner");
    let batch = pb::TrajectoryBatch {
        task_id: task.task_id,
        actor_id: options.id.clone(),
        policy_version: task.policy_version,
        incarnation,
        failure: Some(failure),
        ..Default::default()
    };
    let ack = submit(
        runtime,
        give_up,
        link,
        reconnect,
        &batch,
        "reporting a failed task",
    )?;
    tracing::warn!(task = task.task_id, reason = %ack.reason, "the learner took the report");
    Ok(())
}

/// Submits `batch` to the learner, retrying (and reconnecting) while it is unavailable.
fn submit(
    runtime: &tokio::runtime::Runtime,
    give_up: Duration,
    link: &std::cell::RefCell<LearnerLink>,
    reconnect: impl FnMut(),
    batch: &pb::TrajectoryBatch,
    what: &str,
) -> Result<pb::SubmitAck> {
    retry_recovering(
        runtime,
        give_up,
        what,
        || {
            let mut link = link.borrow().clone();
            let batch = batch.clone();
            async move { link.submit(batch).await }
        },
        reconnect,
    )
}

/// The actor's caches: policy versions and scenes.
struct Worker {
    config: ActorConfig,
    dataset: Dataset,
    policies: BTreeMap<u64, (VarStore, PolicyNet)>,
    scenes: HashMap<String, Scene>,
}

impl Worker {
    fn add_policy(&mut self, version: u64, weights: &[u8]) -> Result<()> {
        let vars = VarStore::new(Device::Cpu);
        let policy = PolicyNet::new(&(vars.root() / "policy"), self.config.policy);
        foundobj_models::weights::load(&vars, "policy.", weights)
            .map_err(|e| ActorError::Task(format!("policy version {version}: {e}")))?;
        self.policies.insert(version, (vars, policy));
        while self.policies.len() > 3 {
            self.policies.pop_first();
        }
        Ok(())
    }

    /// The task's prepared scene: from the superpoint statistics it brings, or rebuilt from
    /// the augmentation seed when it brings none.
    fn prepare(&self, task: &pb::RolloutTask) -> Result<PreparedScene> {
        let scene = &self.scenes[&task.scene_id];
        let config = &self.config.prepare;
        if task.sp_voxels.is_empty() && task.sp_centroids.is_empty() {
            return Ok(PreparedScene::for_rollout(
                scene,
                task.augment_seed,
                config,
            )?);
        }
        let bad = |what: &str| ActorError::Task(format!("task {}: ragged {what}", task.task_id));
        let voxels = u32_values(&task.sp_voxels).ok_or_else(|| bad("superpoint voxels"))?;
        let flat = f32_values(&task.sp_centroids).ok_or_else(|| bad("superpoint centroids"))?;
        if flat.len() % 3 != 0 {
            return Err(bad("superpoint centroids"));
        }
        let centroids = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        PreparedScene::from_stats(scene, task.augment_seed, config, voxels, centroids)
            .map_err(|e| ActorError::Task(format!("task {}: {e}", task.task_id)))
    }

    fn roll_out(
        &mut self,
        task: &pb::RolloutTask,
        scorer: &RemoteScorer,
    ) -> Result<foundobj_agent::rollout::Sampled> {
        // For the fail-fast tests: `FAILPOINTS=actor-roll-out=return(WHY)` makes every task
        // unusable, a deterministic failure the learner must end the run with.
        fail::fail_point!("actor-roll-out", |why: Option<String>| Err(
            ActorError::Task(why.unwrap_or_else(|| "fail point actor-roll-out".into()))
        ));
        let id = &task.scene_id;
        if !self.scenes.contains_key(id) {
            let scene = self
                .dataset
                .load_scene(id)
                .map_err(|e| ActorError::Task(format!("task {}: scene {id}: {e}", task.task_id)))?;
            self.scenes.insert(id.clone(), scene);
        }
        let preparing = Instant::now();
        let prepared = self.prepare(task)?;
        let prepare_s = preparing.elapsed().as_secs_f64();
        let (_, policy) = &self.policies[&task.policy_version];
        let dim = policy.config().dim as usize;
        if task.feature_dim as usize != dim {
            return Err(ActorError::Task(format!(
                "task {}: features of dimension {}, the policy takes {dim}",
                task.task_id, task.feature_dim
            )));
        }
        let features = features_from_record(&task.features, prepared.num_superpoints(), dim)?;
        let anchors = u32_values(&task.anchors)
            .ok_or_else(|| ActorError::Task(format!("task {}: ragged anchors", task.task_id)))?;
        // The scene's bank as the learner's store made it: brought with every Score call.
        let banks: Vec<SceneBank> = task.bank.iter().map(convert::scene_bank_back).collect();
        let scorer = WithBanks {
            inner: scorer,
            banks: &banks,
        };
        let mut sampled = run_task(
            policy,
            &prepared,
            &features,
            &anchors,
            task.seed,
            &scorer,
            &self.config.rollout,
        )?;
        sampled.timing.prepare_s = prepare_s;
        Ok(sampled)
    }
}
