//! The learner process of a distributed run (DESIGN §1–2): [`serve`] runs the learner's
//! iterations ([`foundobj_training::iteration`]) with their tasks rolled out by actor processes that
//! call `LearnerService` over gRPC and/or shared memory.
//!
//! Per iteration the plan's tasks go into the [`tasks::TaskBook`]; actors take them
//! ([`service::LearnerState::next_task`]), roll out with the policy version the task names
//! (the learner keeps the last `max_policy_lag + 2` versions), and submit; accepted results
//! come back to the loop over a channel and are combined in task order, so the outcome does
//! not depend on which actor ran what or when. Tasks of the next `max_policy_lag` iterations
//! are out while an iteration is optimised.

pub mod policy;
pub mod service;
pub mod tasks;

use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use foundobj_agent::rollout::Sampled;
use foundobj_agent::wire::features_record;
use foundobj_core::dataset::Dataset;
use foundobj_proto::arrays::{f32_bytes, u32_bytes};
use foundobj_proto::v1 as pb;
use foundobj_reward_client::convert;
use foundobj_security::ServerSecurity;
use foundobj_shm::Listen;
use serde::Serialize;

use crate::error::{LearnerError, Result};
use foundobj_core::atomic::write_atomic_bytes;
use foundobj_process::metrics::Exporter;
use foundobj_training::TrainingError;
use foundobj_training::learner::PseudoEval;
use foundobj_training::learner::{Learner, Plan, TransportStats};
use foundobj_training::{RunDir, TrainConfig};
use service::{Completed, GrpcLearner, JoinInfo, LearnerState};

/// How the learner process runs.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    /// The dataset folder (actors read the same one).
    pub dataset: PathBuf,
    /// The run folder.
    pub run: PathBuf,
    /// The training configuration.
    pub config: TrainConfig,
    /// Where to listen: gRPC (port 0 picks one) and/or shared memory.
    pub listen: Vec<Listen>,
    /// The reward server address handed to actors that were not given one.
    pub reward: String,
    /// Continue from the run's last checkpoint.
    pub resume: bool,
    /// How long an actor may hold a task before it is issued again.
    pub task_deadline: Duration,
    /// Wait for this many actors to join before the first iteration.
    pub actors_expected: usize,
    /// tokio worker threads of the transports.
    pub io_threads: usize,
    /// Where to serve `GET /metrics` (none by default).
    pub metrics_addr: Option<std::net::SocketAddr>,
    /// When the run is complete, keep answering for up to this long, until every actor seen
    /// within it has been told the run is over (an actor busy with a rollout, or cut off for a
    /// while, then exits cleanly instead of retrying a learner that has gone).
    pub finish_grace: Duration,
    /// Security and size limits of the gRPC listeners.
    pub grpc: GrpcOptions,
}

/// How the gRPC side authenticates and limits its callers.
#[derive(Debug, Clone)]
pub struct GrpcOptions {
    /// Token, TLS and rate limits (a non-loopback address needs a token).
    pub security: ServerSecurity,
    /// Largest message decoded or encoded, bytes (256 MiB); a larger request is refused with
    /// OUT_OF_RANGE.
    pub max_message_bytes: usize,
}

impl Default for GrpcOptions {
    fn default() -> Self {
        GrpcOptions {
            security: ServerSecurity::default(),
            max_message_bytes: 256 << 20,
        }
    }
}

/// The learner's exit status when the run failed for good ([`LearnerError::TaskFailed`]):
/// `foundobj train` stops the run instead of restarting the learner.
pub use foundobj_process::EXIT_RUN_FAILED;

/// `status.json`: what the run is doing, rewritten after every iteration.
#[derive(Debug, Clone, Serialize)]
pub struct Status {
    /// `training`, `done`, or `failed` (then `error` says why).
    pub state: &'static str,
    /// Why the run failed (absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Iterations completed.
    pub iteration: u64,
    /// Iterations the run is configured for.
    pub iterations: u64,
    /// Training time, seconds.
    pub elapsed_s: f64,
    /// Success rate of the last iteration's trajectories.
    pub success_rate: Option<f64>,
    /// Their success rate at the semantic default threshold (independent of the banks).
    pub success_rate_at_default: Option<f64>,
    /// Mean return of the last iteration.
    pub mean_return: Option<f64>,
    /// Policy lag of the last iteration (mean).
    pub lag: Option<f64>,
    /// Trajectories per second in the last iteration.
    pub trajectories_per_s: Option<f64>,
    /// Pseudo masks in the store.
    pub pseudo_masks: usize,
    /// Actors seen in the last 30 s.
    pub actors: usize,
    /// Tasks issued again by this learner process.
    pub tasks_reissued: u64,
    /// Duplicate submissions dropped by this learner process.
    pub submissions_duplicate: u64,
    /// Malformed submissions refused by this learner process.
    pub submissions_rejected: u64,
    /// Submissions naming a task this learner process never issued (e.g. from before a
    /// restart).
    pub submissions_unknown: u64,
    /// Trajectories accepted from actors by this learner process (since `resumed_from`).
    pub trajectories_received: u64,
    /// The iteration this learner process started from (0, or the checkpoint it resumed).
    pub resumed_from: u64,
}

/// The gRPC side: LearnerService, health and reflection on `listener` until `shutdown`.
/// LearnerService and reflection go through the guard of `options.security` (token, rate
/// limit); health does not, so that probes need no token. No request names a file: the
/// learner reads and writes only its own run folder and dataset.
pub async fn serve_grpc(
    state: Arc<LearnerState>,
    listener: tokio::net::TcpListener,
    options: GrpcOptions,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::result::Result<(), foundobj_security::ServeError> {
    use pb::learner_service_server::LearnerServiceServer;
    let limit = options.max_message_bytes;
    let service = LearnerServiceServer::new(GrpcLearner(state))
        .max_decoding_message_size(limit)
        .max_encoding_message_size(limit);
    foundobj_security::serve(
        &options.security,
        service,
        pb::FILE_DESCRIPTOR_SET,
        listener,
        None,
        shutdown,
    )
    .await
}

/// The tasks of `plan` as messages, queued in the book.
fn queue_plan(state: &LearnerState, plan: &Plan, config: &TrainConfig) {
    if let Some(weights) = plan.replayed_policy() {
        // An iteration planned again after a resume rolls out with the older version it had.
        state
            .policies
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(plan.policy_version, weights.to_vec().into());
    }
    let mut book = state.book.lock().unwrap_or_else(|e| e.into_inner());
    for (i, task) in plan.tasks.iter().enumerate() {
        let (prepared, features) = plan.task_scene(i);
        let message = pb::RolloutTask {
            task_id: 0,
            scene_id: task.scene_id.clone(),
            seed: task.seed,
            policy_version: plan.policy_version,
            feature_dim: config.policy.dim as u32,
            features: features_record(features).into(),
            anchors: u32_bytes(task.anchors.iter().copied()).into(),
            augment_seed: task.augment_seed,
            iteration: plan.iteration,
            deadline_ms: 0,
            bank: task.bank.as_ref().map(convert::scene_bank),
            sp_voxels: u32_bytes(prepared.sp_voxels.iter().copied()).into(),
            sp_centroids: f32_bytes(prepared.sp_centroid.iter().flatten().copied()).into(),
        };
        book.add(message, i, plan.record_limits(i, config));
    }
    drop(book);
    state.task_ready.notify_waiters();
}

/// Results of one iteration as they arrive.
#[derive(Default)]
struct Arrivals {
    results: BTreeMap<usize, Sampled>,
    actors: HashSet<String>,
    versions: Vec<u64>,
}

/// Runs the learner process until the run is done or `stop` is set (then the last completed
/// iteration is checkpointed). Prints `listening grpc://ADDR` / `listening shm://NAME` on
/// stdout for every transport once it serves.
pub fn serve(options: ServeOptions, stop: Arc<AtomicBool>) -> Result<Option<PseudoEval>> {
    // Refuse a bad or unsafe address before the (slow) model loading.
    for listen in &options.listen {
        if let Listen::Grpc(addr) = listen {
            options
                .grpc
                .security
                .check_listen(*addr)
                .map_err(|e| LearnerError::Address(e.to_string()))?;
        }
    }
    let dataset = Dataset::open(&options.dataset)?;
    let run = RunDir {
        root: options.run.clone(),
    };
    std::fs::create_dir_all(&run.root).map_err(|e| TrainingError::io(&run.root, e))?;
    let config = options.config.clone();
    let mut learner = Learner::new(dataset, run.clone(), config.clone(), None, options.resume)?;
    let (tx, rx) = std::sync::mpsc::channel::<Completed>();
    let config_toml = toml::to_string(&config)
        .map_err(|e| TrainingError::Encode(format!("encoding the configuration: {e}")))?;
    let state = Arc::new(LearnerState::new(
        JoinInfo {
            run_id: run
                .root
                .file_name()
                .map_or_else(|| "run".into(), |n| n.to_string_lossy().to_string()),
            dataset: options.dataset.display().to_string(),
            reward_address: options.reward.clone(),
            config_toml,
        },
        options.task_deadline,
        config.max_policy_lag as usize + 2,
        tx,
    ));
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(options.io_threads.max(1))
        .enable_all()
        .thread_name("learner-io")
        .build()
        .map_err(LearnerError::Runtime)?;
    let exporter = foundobj_process::metrics::Exporter::new("foundobj_learner")
        .map_err(|e| LearnerError::Metrics(e.to_string()))?;
    let (shutdown_tx, shutdown_rx) = tokio::sync::watch::channel(false);
    let mut servers = Vec::new();
    let mut shm_servers = Vec::new();
    for listen in &options.listen {
        let addr = match listen {
            Listen::Grpc(addr) => *addr,
            Listen::Shm(name) => {
                let handler = Arc::new(ShmLearner(state.clone()));
                let server = foundobj_shm::ShmServer::start(
                    name,
                    "learner",
                    handler,
                    runtime.handle().clone(),
                    foundobj_shm::ShmConfig::default(),
                )?;
                println!("listening shm://{name}");
                shm_servers.push(server);
                continue;
            }
        };
        let listener = runtime
            .block_on(tokio::net::TcpListener::bind(addr))
            .map_err(|source| LearnerError::Listen { addr, source })?;
        let local = listener
            .local_addr()
            .map_err(|source| LearnerError::Listen { addr, source })?;
        println!("listening grpc://{local}");
        let mut rx = shutdown_rx.clone();
        servers.push(runtime.spawn(serve_grpc(
            state.clone(),
            listener,
            options.grpc.clone(),
            async move {
                let _ = rx.wait_for(|&s| s).await;
            },
        )));
    }
    if let Some(addr) = options.metrics_addr {
        let local = foundobj_process::metrics::spawn(runtime.handle(), addr, exporter.renderer())
            .map_err(|e| LearnerError::Metrics(format!("{addr}: {e}")))?;
        println!("metrics http://{local}/metrics");
    }
    use std::io::Write;
    let _ = std::io::stdout().flush();

    while state.live_actors(Duration::from_secs(3600)) < options.actors_expected
        && !stop.load(Ordering::Acquire)
    {
        std::thread::sleep(Duration::from_millis(100));
    }
    let result = drive(&mut learner, &state, &rx, &stop, &exporter);
    // Tell the actors, wait (a completed run only) until each has heard it, then stop serving.
    state.finish();
    let finishing = Instant::now();
    // A complete run, or one that failed for good: the actors should stop, not retry.
    let over =
        (result.is_ok() && learner.done()) || matches!(result, Err(LearnerError::TaskFailed(_)));
    while over
        && !stop.load(Ordering::Acquire)
        && finishing.elapsed() < options.finish_grace
        && state.actors_not_told(options.finish_grace) > 0
    {
        std::thread::sleep(Duration::from_millis(100));
    }
    if state.actors_not_told(options.finish_grace) > 0 && learner.done() {
        tracing::warn!(
            actors = state.actors_not_told(options.finish_grace),
            "stopping before every actor heard that the run is over"
        );
    }
    std::thread::sleep(Duration::from_millis(300));
    let _ = shutdown_tx.send(true);
    for s in servers {
        match runtime.block_on(s) {
            Ok(Err(e)) => tracing::warn!(error = %e, "gRPC server"),
            Err(e) => tracing::warn!(error = %e, "gRPC server task"),
            Ok(Ok(())) => {}
        }
    }
    for s in shm_servers {
        if let Err(e) = s.stop(Duration::from_secs(1)) {
            tracing::warn!(error = %e, "shared-memory server");
        }
    }
    result
}

/// Counters of this learner process for `status.json` (the refusals come from the book).
#[derive(Default)]
struct Totals {
    trajectories: u64,
    resumed_from: u64,
}

fn write_status(
    learner: &Learner<'_>,
    state: &LearnerState,
    st: &'static str,
    totals: &Totals,
) -> Result<()> {
    write_status_with(learner, state, st, None, totals)
}

fn write_status_with(
    learner: &Learner<'_>,
    state: &LearnerState,
    st: &'static str,
    error: Option<String>,
    totals: &Totals,
) -> Result<()> {
    let last = learner.metrics().rows().last();
    let get = |c: &str| last.and_then(|r| r.get(c));
    let (book, unknown) = {
        let b = state.book.lock().unwrap_or_else(|e| e.into_inner());
        (b.totals(), b.unknown())
    };
    let status = Status {
        state: st,
        error,
        iteration: learner.iteration(),
        iterations: learner.config().iterations,
        elapsed_s: learner.elapsed_s(),
        success_rate: get("success_rate"),
        success_rate_at_default: get("success_rate_at_default"),
        mean_return: get("mean_return"),
        lag: get("lag_mean"),
        trajectories_per_s: get("trajectories_per_s"),
        pseudo_masks: learner.store().counts().0,
        actors: state.live_actors(Duration::from_secs(30)),
        tasks_reissued: book.reissued,
        submissions_duplicate: book.duplicates,
        submissions_rejected: book.rejected,
        submissions_unknown: unknown,
        trajectories_received: totals.trajectories,
        resumed_from: totals.resumed_from,
    };
    let text = serde_json::to_string_pretty(&status)
        .map_err(|e| TrainingError::Encode(format!("encoding status.json: {e}")))?;
    Ok(write_atomic_bytes(
        &learner.run_dir().root.join("status.json"),
        text.as_bytes(),
    )?)
}

/// Publishes the learner's current policy as version `iteration`.
fn publish(learner: &Learner<'_>, state: &LearnerState) -> Result<()> {
    let weights = learner.policy_weights()?;
    state
        .policies
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .publish(learner.iteration(), weights.into());
    Ok(())
}

/// The training loop of the learner process; a run that fails for good
/// ([`LearnerError::TaskFailed`]) says so in `status.json` (`state = "failed"`, `error`).
fn drive(
    learner: &mut Learner<'_>,
    state: &LearnerState,
    rx: &std::sync::mpsc::Receiver<Completed>,
    stop: &AtomicBool,
    exporter: &Exporter,
) -> Result<Option<PseudoEval>> {
    let mut totals = Totals {
        resumed_from: learner.iteration(),
        ..Totals::default()
    };
    let result = drive_iterations(learner, state, rx, stop, &mut totals, exporter);
    if let Err(e @ LearnerError::TaskFailed(_)) = &result {
        write_status_with(learner, state, "failed", Some(e.to_string()), &totals)?;
    }
    result
}

/// The iterations of [`drive`].
fn drive_iterations(
    learner: &mut Learner<'_>,
    state: &LearnerState,
    rx: &std::sync::mpsc::Receiver<Completed>,
    stop: &AtomicBool,
    totals: &mut Totals,
    exporter: &Exporter,
) -> Result<Option<PseudoEval>> {
    publish(learner, state)?;
    let mut plans: VecDeque<Plan> = VecDeque::new();
    let mut arrivals: HashMap<u64, Arrivals> = HashMap::new();
    write_status(learner, state, "training", totals)?;
    'run: while !learner.done() && !stop.load(Ordering::Acquire) {
        let config = learner.config();
        let ahead = (learner.iteration() + 1 + config.max_policy_lag).min(config.iterations);
        while learner.planned() < ahead {
            let plan = learner.plan()?;
            queue_plan(state, &plan, learner.config());
            plans.push_back(plan);
        }
        let mut plan = plans.pop_front().expect("the next iteration is planned");
        let it = plan.iteration;
        // Wait for every task of this iteration.
        let waiting = Instant::now();
        loop {
            let have = arrivals.get(&it).map_or(0, |a| a.results.len());
            if have == plan.tasks.len() {
                break;
            }
            if stop.load(Ordering::Acquire) {
                break 'run;
            }
            if let Some(failure) = state.failure() {
                return Err(LearnerError::TaskFailed(failure));
            }
            match rx.recv_timeout(Duration::from_millis(200)) {
                Ok(c) => {
                    let a = arrivals.entry(c.iteration).or_default();
                    totals.trajectories += c.sampled.trajectories.len() as u64;
                    a.actors.insert(c.actor);
                    a.versions.push(c.policy_version);
                    a.results.insert(c.index, c.sampled);
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    let mut book = state.book.lock().unwrap_or_else(|e| e.into_inner());
                    if book.expire(Instant::now()) > 0 {
                        drop(book);
                        state.task_ready.notify_waiters();
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(LearnerError::TasksClosed);
                }
            }
        }
        plan.add_wait(waiting.elapsed().as_secs_f64());
        let a = arrivals.remove(&it).unwrap_or_default();
        let counters = state
            .book
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .counters(it);
        let lags: Vec<f64> = a
            .versions
            .iter()
            .map(|&v| learner.iteration().saturating_sub(v) as f64)
            .collect();
        let stats = TransportStats {
            lag: if lags.is_empty() {
                (0.0, 0.0, 0.0)
            } else {
                (
                    lags.iter().copied().fold(f64::INFINITY, f64::min),
                    lags.iter().sum::<f64>() / lags.len() as f64,
                    lags.iter().copied().fold(0.0, f64::max),
                )
            },
            reissued: counters.reissued,
            duplicates: counters.duplicates,
            rejected: counters.rejected,
            actors: a.actors.len() as u64,
        };
        let results: Vec<Sampled> = a.results.into_values().collect();
        learner.optimise(plan, results, Some(stats))?;
        publish(learner, state)?;
        learner.after_iteration()?;
        if let Some(row) = learner.metrics().rows().last() {
            export_row(exporter, row);
        }
        write_status(learner, state, "training", totals)?;
    }
    let evaluation = learner.conclude()?;
    write_status(learner, state, "done", totals)?;
    Ok(evaluation)
}

/// Adds a finished iteration's `metrics.csv` row to the learner's `/metrics`: its time split
/// as phase seconds, its counts as events, its state as values.
fn export_row(exporter: &Exporter, row: &foundobj_training::metrics::MetricsRow) {
    for column in foundobj_process::metrics::time_split() {
        if let Some(v) = row.get(column) {
            exporter.add_seconds(column.trim_end_matches("_s"), v);
        }
    }
    exporter.count("iterations", 1.0);
    for column in [
        "trajectories",
        "candidates_scored",
        "pseudo_new",
        "tasks_reissued",
        "submissions_duplicate",
        "submissions_rejected",
    ] {
        if let Some(v) = row.get(column) {
            exporter.count(column, v);
        }
    }
    for column in [
        "iteration",
        "elapsed_s",
        "success_rate",
        "mean_return",
        "pseudo_masks",
        "lag_mean",
        "actors",
        "iter_per_s",
    ] {
        if let Some(v) = row.get(column) {
            exporter.set(column, v);
        }
    }
}

/// The shared-memory side: one `LearnerRequest` envelope per call.
struct ShmLearner(Arc<LearnerState>);

impl foundobj_shm::ShmHandler for ShmLearner {
    fn handle(&self, request: Vec<u8>) -> foundobj_shm::BoxReply {
        let state = self.0.clone();
        Box::pin(async move { state.handle_envelope(&request).await })
    }
}
