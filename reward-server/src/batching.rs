//! Batching across callers: every transport hands its candidates to one scoring thread, which
//! takes what is queued (up to `max_batch` candidates) and, when the centre field runs, waits
//! up to `max_wait` for more, so that the network sees batches rather than single candidates.

use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use tokio::sync::oneshot;

use crate::metrics::Metrics;
use foundobj_core::cutcost::StoreBank;
use foundobj_reward_client::error::{Error, Result};
use foundobj_scoring::{Candidate, SceneBank, ScorePhases, ScoreResult, ScoringCore};

/// Limits of the batcher.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BatchConfig {
    /// Most candidates scored together (256).
    pub max_batch: usize,
    /// How long a batch waits for more candidates when the geometric path runs, µs (2000).
    /// The semantic path alone never waits: it gains nothing from batching.
    pub max_wait_us: u64,
    /// Requests that may wait in the queue before new ones are refused (1024).
    pub queue_depth: usize,
}

impl Default for BatchConfig {
    fn default() -> Self {
        BatchConfig {
            max_batch: 256,
            max_wait_us: 2000,
            queue_depth: 1024,
        }
    }
}

struct Job {
    candidates: Vec<Candidate>,
    /// The banks the request brought.
    banks: Vec<SceneBank>,
    /// When it was queued.
    queued: Instant,
    reply: oneshot::Sender<Scored>,
}

/// A request's results, in candidate order, and the server's seconds on it by phase.
pub type Scored = (Vec<Result<ScoreResult>>, ScorePhases);

/// The queue in front of the scoring thread. Dropping it lets the thread finish the queued
/// requests and exit.
pub struct Batcher {
    queue: Mutex<Option<SyncSender<Job>>>,
    thread: Mutex<Option<std::thread::JoinHandle<()>>>,
}

impl std::fmt::Debug for Batcher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Batcher").finish_non_exhaustive()
    }
}

impl Batcher {
    /// Starts the scoring thread.
    pub fn start(
        core: Arc<ScoringCore>,
        config: BatchConfig,
        metrics: Arc<Metrics>,
    ) -> Result<Self> {
        if config.max_batch == 0 || config.queue_depth == 0 {
            return Err(Error::invalid(format!(
                "batch config: max_batch ({}) and queue_depth ({}) must be ≥ 1",
                config.max_batch, config.queue_depth
            )));
        }
        let (tx, rx) = std::sync::mpsc::sync_channel(config.queue_depth);
        let thread = std::thread::Builder::new()
            .name("reward-scoring".into())
            .spawn(move || run(&core, &config, &rx, &metrics))
            .map_err(|e| Error::Internal(format!("cannot start the scoring thread: {e}")))?;
        Ok(Batcher {
            queue: Mutex::new(Some(tx)),
            thread: Mutex::new(Some(thread)),
        })
    }

    /// Scores `candidates` in the next batch, those of a scene in `banks` against the bank
    /// brought for it; one result per candidate, in order, and the seconds the request spent
    /// queued and its share (by candidates) of its batch's phases.
    pub async fn score(&self, candidates: Vec<Candidate>, banks: Vec<SceneBank>) -> Result<Scored> {
        let queue = lock(&self.queue).clone().ok_or(Error::ShuttingDown)?;
        let (reply, rx) = oneshot::channel();
        match queue.try_send(Job {
            candidates,
            banks,
            queued: Instant::now(),
            reply,
        }) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                return Err(Error::ResourceExhausted(
                    "reward server queue is full (raise --queue-depth or retry later)".into(),
                ));
            }
            Err(TrySendError::Disconnected(_)) => return Err(Error::ShuttingDown),
        }
        rx.await
            .map_err(|_| Error::Internal("the scoring thread dropped a request".into()))
    }

    /// Stops taking requests and waits until the queued ones are scored.
    pub fn drain(&self) {
        lock(&self.queue).take();
        let thread = lock(&self.thread).take();
        if let Some(t) = thread {
            let _ = t.join();
        }
    }
}

impl Drop for Batcher {
    fn drop(&mut self) {
        self.drain();
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn run(core: &ScoringCore, config: &BatchConfig, rx: &Receiver<Job>, metrics: &Metrics) {
    let wait = core
        .config()
        .rule
        .uses_geometric()
        .then(|| Duration::from_micros(config.max_wait_us));
    while let Ok(first) = rx.recv() {
        let mut total = first.candidates.len();
        let mut jobs = vec![first];
        let deadline = wait.map(|w| Instant::now() + w);
        while total < config.max_batch {
            let next = match deadline {
                Some(d) => rx
                    .recv_timeout(d.saturating_duration_since(Instant::now()))
                    .ok(),
                None => rx.try_recv().ok(),
            };
            let Some(job) = next else { break };
            total += job.candidates.len();
            jobs.push(job);
        }
        metrics.observe_batch(total);
        let sizes: Vec<usize> = jobs.iter().map(|j| j.candidates.len()).collect();
        let all: Vec<Candidate> = jobs
            .iter_mut()
            .flat_map(|j| std::mem::take(&mut j.candidates))
            .collect();
        // Each candidate's brought bank, from its own request.
        let mut banks: Vec<Option<&StoreBank>> = Vec::with_capacity(all.len());
        let mut at = 0;
        for (job, &size) in jobs.iter().zip(&sizes) {
            for c in &all[at..at + size] {
                banks.push(SceneBank::find(&job.banks, &c.scene));
            }
            at += size;
        }
        let started = Instant::now();
        let (scored, phases) = core.score_banked_timed(&all, &banks);
        let mut results = scored.into_iter().map(|r| r.map_err(Error::from));
        let mut queued = 0.0;
        for (job, size) in jobs.into_iter().zip(sizes) {
            let mut mine = phases.share(size as f64 / total.max(1) as f64);
            mine.queue_s = started.saturating_duration_since(job.queued).as_secs_f64();
            queued += mine.queue_s;
            // A caller that went away simply does not get its answer.
            let _ = job
                .reply
                .send((results.by_ref().take(size).collect(), mine));
        }
        metrics.observe_phases(&ScorePhases {
            queue_s: queued,
            ..phases
        });
    }
}
