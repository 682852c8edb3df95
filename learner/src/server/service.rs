//! `LearnerService`: the calls actors make, on state shared with the training loop. The same
//! [`LearnerState`] methods serve gRPC ([`GrpcLearner`]) and shared memory (one envelope per
//! call, see [`LearnerState::handle_envelope`]).

use std::collections::{HashMap, HashSet};
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use foundobj_agent::rollout::Sampled;
use foundobj_agent::wire::trajectory_from_record;
use foundobj_proto::v1 as pb;
use pb::learner_reply::Result as Reply;
use pb::learner_request::Call;
use prost::Message;
use tokio::sync::Notify;
use tokio_stream::Stream;
use tonic::{Request, Response, Status};

use super::policy::PolicyBoard;
use super::tasks::{Failed, FailureReport, Holder, Lookup, RunFailure, TaskBook};

/// What every joining actor is told.
#[derive(Debug, Clone)]
pub struct JoinInfo {
    /// The run's id (its folder name).
    pub run_id: String,
    /// The dataset folder.
    pub dataset: String,
    /// Reward server address for actors that were not given one.
    pub reward_address: String,
    /// The training configuration as TOML.
    pub config_toml: String,
}

/// An accepted task result on its way to the training loop.
#[derive(Debug)]
pub struct Completed {
    /// The task's iteration.
    pub iteration: u64,
    /// The task's index in the plan.
    pub index: usize,
    /// Its trajectories (scene index 0; the learner sets the batch index).
    pub sampled: Sampled,
    /// The actor that delivered it.
    pub actor: String,
    /// The policy version it rolled out with.
    pub policy_version: u64,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Longest a NextTask or GetPolicy call is held open.
const MAX_WAIT: Duration = Duration::from_secs(10);

/// State shared by the transports and the training loop.
#[derive(Debug)]
pub struct LearnerState {
    /// Tasks.
    pub book: Mutex<TaskBook>,
    /// Woken when tasks are queued (or the run finishes).
    pub task_ready: Notify,
    /// Published policy versions.
    pub policies: Mutex<PolicyBoard>,
    /// Set when the run is over: NextTask answers `finished`.
    pub finished: AtomicBool,
    /// How long an actor may hold a task.
    pub deadline: Duration,
    join: JoinInfo,
    completions: Mutex<std::sync::mpsc::Sender<Completed>>,
    actors: Mutex<HashMap<String, (u64, Instant)>>,
    /// Actors NextTask has answered `finished`.
    told_finished: Mutex<HashSet<String>>,
    /// Set when a task failed for good: the training loop stops with it.
    failure: Mutex<Option<RunFailure>>,
}

impl LearnerState {
    /// New state; accepted results go to `completions`.
    pub fn new(
        join: JoinInfo,
        deadline: Duration,
        keep_policies: usize,
        completions: std::sync::mpsc::Sender<Completed>,
    ) -> Self {
        LearnerState {
            book: Mutex::new(TaskBook::starting_at(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(1, |d| d.as_micros() as u64),
            )),
            task_ready: Notify::new(),
            policies: Mutex::new(PolicyBoard::new(keep_policies)),
            finished: AtomicBool::new(false),
            deadline,
            join,
            completions: Mutex::new(completions),
            actors: Mutex::new(HashMap::new()),
            told_finished: Mutex::new(HashSet::new()),
            failure: Mutex::new(None),
        }
    }

    /// Actors seen within `window`.
    pub fn live_actors(&self, window: Duration) -> usize {
        lock(&self.actors)
            .values()
            .filter(|(_, seen)| seen.elapsed() < window)
            .count()
    }

    /// Actors seen within `window` that have not yet been told the run is over (the learner
    /// waits for them before it exits, so that they stop cleanly instead of retrying a
    /// learner that is gone).
    pub fn actors_not_told(&self, window: Duration) -> usize {
        let told = lock(&self.told_finished);
        lock(&self.actors)
            .iter()
            .filter(|(id, (_, seen))| seen.elapsed() < window && !told.contains(*id))
            .count()
    }

    fn seen(&self, actor: &str, incarnation: u64) {
        lock(&self.actors).insert(actor.to_string(), (incarnation, Instant::now()));
    }

    /// The task failure that stops the run, once one has been reported often enough.
    pub fn failure(&self) -> Option<RunFailure> {
        lock(&self.failure).clone()
    }

    /// Marks the run over and wakes every waiting call.
    pub fn finish(&self) {
        self.finished.store(true, Ordering::Release);
        self.task_ready.notify_waiters();
    }

    /// Join.
    pub fn join(&self, r: &pb::JoinRequest) -> Result<pb::JoinResponse, Status> {
        if r.actor_id.is_empty() {
            return Err(Status::invalid_argument("Join: actor_id is empty"));
        }
        let requeued = lock(&self.book).actor_restarted(&r.actor_id, r.incarnation);
        if requeued > 0 {
            tracing::warn!(actor = %r.actor_id, requeued, "actor restarted; its tasks are issued again");
            self.task_ready.notify_waiters();
        }
        self.seen(&r.actor_id, r.incarnation);
        tracing::info!(actor = %r.actor_id, host = %r.hostname, incarnation = r.incarnation, "actor joined");
        let version = lock(&self.policies).range().map_or(0, |(_, newest)| newest);
        Ok(pb::JoinResponse {
            run_id: self.join.run_id.clone(),
            dataset: self.join.dataset.clone(),
            policy_version: version,
            reward_address: self.join.reward_address.clone(),
            config_toml: self.join.config_toml.clone(),
        })
    }

    /// NextTask: a task, or `wait` after up to `wait_ms`, or `finished`.
    pub async fn next_task(&self, r: &pb::NextTaskRequest) -> pb::NextTaskResponse {
        use pb::next_task_response::Result as R;
        self.seen(&r.actor_id, r.incarnation);
        let holder = Holder {
            actor: r.actor_id.clone(),
            incarnation: r.incarnation,
        };
        let until = Instant::now() + Duration::from_millis(u64::from(r.wait_ms)).min(MAX_WAIT);
        loop {
            let notified = self.task_ready.notified();
            tokio::pin!(notified);
            notified.as_mut().enable();
            if self.finished.load(Ordering::Acquire) {
                lock(&self.told_finished).insert(r.actor_id.clone());
                return pb::NextTaskResponse {
                    result: Some(R::Finished(pb::Empty {})),
                };
            }
            let task = lock(&self.book).take(holder.clone(), self.deadline, Instant::now());
            if let Some(task) = task {
                let mut message = (*task).clone();
                message.deadline_ms = self.deadline.as_millis().min(u128::from(u32::MAX)) as u32;
                return pb::NextTaskResponse {
                    result: Some(R::Task(message)),
                };
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() || tokio::time::timeout(left, notified).await.is_err() {
                return pb::NextTaskResponse {
                    result: Some(R::Wait(pb::Empty {})),
                };
            }
        }
    }

    /// SubmitTrajectories: checked, decoded, and handed to the training loop once per task.
    pub fn submit(&self, batch: pb::TrajectoryBatch) -> pb::SubmitAck {
        let refuse = |reason: String| {
            tracing::warn!(task = batch.task_id, actor = %batch.actor_id, %reason, "submission dropped");
            pb::SubmitAck {
                accepted: false,
                reason,
            }
        };
        self.seen(&batch.actor_id, batch.incarnation);
        if self.finished.load(Ordering::Acquire) {
            return refuse("the run is over".into());
        }
        if let Some(failure) = &batch.failure {
            return self.task_failed(&batch, failure);
        }
        let task = match lock(&self.book).lookup(batch.task_id) {
            Lookup::Open(t) => t,
            Lookup::Duplicate => {
                return refuse(format!("task {} was already submitted", batch.task_id));
            }
            Lookup::Unknown => {
                return refuse(format!("task {} is not a task of this run", batch.task_id));
            }
        };
        if batch.policy_version != task.message.policy_version {
            lock(&self.book).refuse(batch.task_id);
            self.task_ready.notify_waiters();
            return refuse(format!(
                "task {} was rolled out with policy version {}, not {}",
                batch.task_id, batch.policy_version, task.message.policy_version
            ));
        }
        let anchors = foundobj_proto::arrays::u32_values(&task.message.anchors).unwrap_or_default();
        if batch.trajectories.len() + batch.skipped as usize != anchors.len() {
            lock(&self.book).refuse(batch.task_id);
            self.task_ready.notify_waiters();
            return refuse(format!(
                "task {}: {} trajectories + {} skipped anchors for {} anchors",
                batch.task_id,
                batch.trajectories.len(),
                batch.skipped,
                anchors.len()
            ));
        }
        let decoded: Result<Vec<_>, _> = batch
            .trajectories
            .iter()
            .map(|t| trajectory_from_record(t, 0, &task.limits))
            .collect();
        let trajectories = match decoded {
            Ok(t) => t,
            Err(e) => {
                lock(&self.book).refuse(batch.task_id);
                self.task_ready.notify_waiters();
                return refuse(format!("task {}: {e}", batch.task_id));
            }
        };
        let Some(task) = lock(&self.book).close(batch.task_id) else {
            lock(&self.book).count_duplicate(task.iteration());
            return refuse(format!("task {} was already submitted", batch.task_id));
        };
        let completed = Completed {
            iteration: task.iteration(),
            index: task.index,
            sampled: Sampled {
                trajectories,
                skipped: batch.skipped as usize,
                candidates_scored: batch.candidates_scored as usize,
                timing: batch
                    .timing
                    .as_ref()
                    .map(foundobj_agent::wire::timing_from_record)
                    .unwrap_or_default(),
            },
            actor: batch.actor_id.clone(),
            policy_version: batch.policy_version,
        };
        if lock(&self.completions).send(completed).is_err() {
            return refuse("the learner is shutting down".into());
        }
        pb::SubmitAck {
            accepted: true,
            reason: String::new(),
        }
    }

    /// An actor's report that it cannot roll out a task: the task is tried once more, and a
    /// second report fails the run (the training loop reads [`LearnerState::failure`]).
    fn task_failed(&self, batch: &pb::TrajectoryBatch, failure: &pb::TaskFailure) -> pb::SubmitAck {
        tracing::warn!(
            task = batch.task_id,
            actor = %batch.actor_id,
            code = %failure.code,
            message = %failure.message,
            "an actor cannot roll out a task"
        );
        let report = FailureReport {
            actor: batch.actor_id.clone(),
            code: failure.code.clone(),
            message: failure.message.clone(),
        };
        let outcome = lock(&self.book).fail(batch.task_id, report);
        let reason = match outcome {
            Failed::Retry => {
                self.task_ready.notify_waiters();
                format!("task {} failed; it is issued once more", batch.task_id)
            }
            Failed::Fatal(run_failure) => {
                tracing::error!(%run_failure, "failing the run");
                let reason = format!("the run is failing: {run_failure}");
                lock(&self.failure).get_or_insert(run_failure);
                reason
            }
            Failed::NotOpen => format!("task {} is not open", batch.task_id),
        };
        pb::SubmitAck {
            accepted: false,
            reason,
        }
    }

    /// GetPolicy: version `v`, waiting up to `wait_ms` for it to be published.
    pub async fn get_policy(&self, r: &pb::GetPolicyRequest) -> Result<pb::PolicyUpdate, Status> {
        let mut rx = lock(&self.policies).subscribe();
        let until = Instant::now() + Duration::from_millis(u64::from(r.wait_ms)).min(MAX_WAIT);
        loop {
            let (found, range) = {
                let board = lock(&self.policies);
                (board.get(r.version), board.range())
            };
            if let Some(weights) = found {
                return Ok(pb::PolicyUpdate {
                    version: r.version,
                    weights,
                });
            }
            if let Some((oldest, _)) = range
                && r.version < oldest
            {
                return Err(Status::not_found(format!(
                    "policy version {} is no longer kept (oldest kept: {oldest})",
                    r.version
                )));
            }
            let left = until.saturating_duration_since(Instant::now());
            if left.is_zero() || tokio::time::timeout(left, rx.changed()).await.is_err() {
                return Err(Status::unavailable(format!(
                    "policy version {} is not published yet",
                    r.version
                )));
            }
        }
    }

    /// One shared-memory call: a `LearnerRequest` in, a `LearnerReply` out.
    pub async fn handle_envelope(&self, bytes: &[u8]) -> Vec<u8> {
        let result = match pb::LearnerRequest::decode(bytes) {
            Err(e) => Err(Status::invalid_argument(format!(
                "malformed request ({} bytes): {e}",
                bytes.len()
            ))),
            Ok(request) => match request.call {
                Some(Call::Join(r)) => self.join(&r).map(Reply::Join),
                Some(Call::NextTask(r)) => Ok(Reply::NextTask(self.next_task(&r).await)),
                Some(Call::Submit(b)) => Ok(Reply::Submit(self.submit(b))),
                Some(Call::GetPolicy(r)) => self.get_policy(&r).await.map(Reply::Policy),
                None => Err(Status::invalid_argument("empty request")),
            },
        };
        let result = result.unwrap_or_else(|s| {
            Reply::Error(pb::RpcStatus {
                code: s.code() as i32,
                message: s.message().to_string(),
            })
        });
        pb::LearnerReply {
            result: Some(result),
        }
        .encode_to_vec()
    }
}

/// `LearnerService` over gRPC.
#[derive(Debug, Clone)]
pub struct GrpcLearner(pub Arc<LearnerState>);

type PolicyStream = Pin<Box<dyn Stream<Item = Result<pb::PolicyUpdate, Status>> + Send>>;

#[tonic::async_trait]
impl pb::learner_service_server::LearnerService for GrpcLearner {
    async fn join(
        &self,
        r: Request<pb::JoinRequest>,
    ) -> Result<Response<pb::JoinResponse>, Status> {
        self.0.join(r.get_ref()).map(Response::new)
    }

    async fn next_task(
        &self,
        r: Request<pb::NextTaskRequest>,
    ) -> Result<Response<pb::NextTaskResponse>, Status> {
        Ok(Response::new(self.0.next_task(r.get_ref()).await))
    }

    async fn submit_trajectories(
        &self,
        r: Request<pb::TrajectoryBatch>,
    ) -> Result<Response<pb::SubmitAck>, Status> {
        Ok(Response::new(self.0.submit(r.into_inner())))
    }

    type WatchPolicyStream = PolicyStream;

    async fn watch_policy(
        &self,
        r: Request<pb::WatchPolicyRequest>,
    ) -> Result<Response<Self::WatchPolicyStream>, Status> {
        let state = self.0.clone();
        let mut after = r.get_ref().after_version;
        let (tx, rx) = tokio::sync::mpsc::channel(4);
        tokio::spawn(async move {
            let mut latest = lock(&state.policies).subscribe();
            loop {
                latest.borrow_and_update();
                let updates = lock(&state.policies).newer(after);
                for (version, weights) in updates {
                    if tx
                        .send(Ok(pb::PolicyUpdate { version, weights }))
                        .await
                        .is_err()
                    {
                        return;
                    }
                    after = Some(version);
                }
                tokio::select! {
                    changed = latest.changed() => if changed.is_err() { return },
                    _ = tx.closed() => return,
                }
            }
        });
        Ok(Response::new(Box::pin(
            tokio_stream::wrappers::ReceiverStream::new(rx),
        )))
    }

    async fn get_policy(
        &self,
        r: Request<pb::GetPolicyRequest>,
    ) -> Result<Response<pb::PolicyUpdate>, Status> {
        self.0.get_policy(r.get_ref()).await.map(Response::new)
    }
}
