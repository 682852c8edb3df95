//! Task bookkeeping of the distributed run: every task has an id and, once handed out, a
//! holder and a deadline. A task whose holder misses the deadline, or whose holder's process
//! is known to have restarted (a join with a new incarnation), goes back to the front of the
//! queue; the first valid submission of a task closes it, and any later one is a duplicate.
//! Every refusal is counted per iteration with its kind.

use std::collections::{HashMap, VecDeque};
use std::sync::Arc;
use std::time::{Duration, Instant};

use foundobj_agent::wire::RecordLimits;
use foundobj_proto::v1 as pb;

/// The process that holds a task.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Holder {
    /// Actor id.
    pub actor: String,
    /// The actor process's incarnation.
    pub incarnation: u64,
}

/// An open task.
#[derive(Debug, Clone)]
pub struct OpenTask {
    /// The message actors receive (task id filled in).
    pub message: Arc<pb::RolloutTask>,
    /// The task's index in its iteration's plan.
    pub index: usize,
    /// What its trajectory records must agree with.
    pub limits: RecordLimits,
    /// Who holds it now.
    pub holder: Option<Holder>,
    /// When the holder's time runs out.
    pub deadline: Option<Instant>,
    /// Times it was handed out.
    pub handed_out: u32,
    /// Actors' reports that they cannot roll it out (see [`TaskBook::fail`]).
    pub failures: Vec<FailureReport>,
}

/// An actor's report that it cannot roll out a task and that retrying will not help (the
/// reward server refused its candidates for good, its scene does not load, …).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FailureReport {
    /// The reporting actor.
    pub actor: String,
    /// The failure's class (`INVALID_ARGUMENT`, `NOT_FOUND`, `FAILED_PRECONDITION`,
    /// `UNAUTHENTICATED`, `INVALID_TASK`).
    pub code: String,
    /// What went wrong.
    pub message: String,
}

/// A task that failed for good: the run cannot progress past its iteration.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunFailure {
    /// The task id.
    pub task: u64,
    /// Its iteration.
    pub iteration: u64,
    /// Its scene.
    pub scene: String,
    /// Every report on it, oldest first.
    pub reports: Vec<FailureReport>,
}

impl std::fmt::Display for RunFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let last = self.reports.last();
        let mut actors: Vec<&str> = self.reports.iter().map(|r| r.actor.as_str()).collect();
        actors.dedup();
        write!(
            f,
            "task {} of iteration {} (scene {}) failed {} times ({}), and retrying cannot fix it: {}: {}",
            self.task,
            self.iteration,
            self.scene,
            self.reports.len(),
            actors.join(", "),
            last.map_or("", |r| r.code.as_str()),
            last.map_or("", |r| r.message.as_str()),
        )
    }
}

/// What a failure report leads to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Failed {
    /// The first report: the task goes back to the front of the queue for one more try.
    Retry,
    /// The task failed again: the run must stop.
    Fatal(RunFailure),
    /// The task is not open (closed, or not of this run): the report changes nothing.
    NotOpen,
}

/// Reports on one task after which the run is failed: two actors, or one actor twice, met
/// the same permanent error.
pub const FAILURES_TO_FAIL_THE_RUN: usize = 2;

impl OpenTask {
    /// The iteration the task belongs to.
    pub fn iteration(&self) -> u64 {
        self.message.iteration
    }
}

/// Refusals and re-issues of one iteration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Tasks handed out again after a missed deadline or a restarted holder.
    pub reissued: u64,
    /// Submissions of an already closed task.
    pub duplicates: u64,
    /// Submissions refused as malformed.
    pub rejected: u64,
}

/// What a submission's task id refers to.
#[derive(Debug, Clone)]
pub enum Lookup {
    /// An open task (a copy of its bookkeeping).
    Open(OpenTask),
    /// A task that was already closed by an earlier submission.
    Duplicate,
    /// No task of this run has this id.
    Unknown,
}

/// The task queue and the record of closed tasks.
#[derive(Debug)]
pub struct TaskBook {
    next_id: u64,
    pending: VecDeque<u64>,
    open: HashMap<u64, OpenTask>,
    /// Closed task ids and their iterations.
    closed: HashMap<u64, u64>,
    counters: HashMap<u64, Counters>,
    unknown: u64,
}

impl Default for TaskBook {
    fn default() -> Self {
        TaskBook {
            next_id: 1,
            pending: VecDeque::new(),
            open: HashMap::new(),
            closed: HashMap::new(),
            counters: HashMap::new(),
            unknown: 0,
        }
    }
}

impl TaskBook {
    /// An empty book whose first task id is `first_id` (ids then count up). A learner that
    /// restarts must not reuse the ids of its previous process, or a late submission of an old
    /// task would close a new one: the server starts from the clock in microseconds.
    pub fn starting_at(first_id: u64) -> Self {
        TaskBook {
            next_id: first_id.max(1),
            ..TaskBook::default()
        }
    }

    /// Queues `message` (its `task_id` is assigned here) as task `index` of its iteration.
    pub fn add(&mut self, mut message: pb::RolloutTask, index: usize, limits: RecordLimits) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        message.task_id = id;
        self.counters.entry(message.iteration).or_default();
        self.open.insert(
            id,
            OpenTask {
                message: Arc::new(message),
                index,
                limits,
                holder: None,
                deadline: None,
                handed_out: 0,
                failures: Vec::new(),
            },
        );
        self.pending.push_back(id);
        id
    }

    fn requeue(&mut self, id: u64) {
        if let Some(task) = self.open.get_mut(&id) {
            task.holder = None;
            task.deadline = None;
            if !self.pending.contains(&id) {
                self.pending.push_front(id);
            }
        }
    }

    /// Puts every handed-out task whose deadline is before `now` back at the front of the
    /// queue; returns how many.
    pub fn expire(&mut self, now: Instant) -> usize {
        let late: Vec<u64> = self
            .open
            .iter()
            .filter(|(_, t)| t.deadline.is_some_and(|d| d < now))
            .map(|(&id, _)| id)
            .collect();
        for &id in &late {
            tracing::warn!(task = id, "task deadline missed; it will be issued again");
            self.requeue(id);
        }
        late.len()
    }

    /// Puts the tasks held by earlier incarnations of `actor` back at the front of the
    /// queue (the process that held them is gone); returns how many.
    pub fn actor_restarted(&mut self, actor: &str, incarnation: u64) -> usize {
        let orphans: Vec<u64> = self
            .open
            .iter()
            .filter(|(_, t)| {
                t.holder
                    .as_ref()
                    .is_some_and(|h| h.actor == actor && h.incarnation != incarnation)
            })
            .map(|(&id, _)| id)
            .collect();
        for &id in &orphans {
            self.requeue(id);
        }
        orphans.len()
    }

    /// Hands the first queued task to `holder` with `deadline` from `now` (expired tasks
    /// first go back to the queue).
    pub fn take(
        &mut self,
        holder: Holder,
        deadline: Duration,
        now: Instant,
    ) -> Option<Arc<pb::RolloutTask>> {
        self.expire(now);
        let id = self.pending.pop_front()?;
        let task = self.open.get_mut(&id).expect("queued tasks are open");
        if task.handed_out > 0 {
            self.counters
                .entry(task.message.iteration)
                .or_default()
                .reissued += 1;
        }
        task.handed_out += 1;
        task.holder = Some(holder);
        task.deadline = Some(now + deadline);
        Some(task.message.clone())
    }

    /// What `task_id` refers to; duplicates (against their iteration) and unknown ids are
    /// counted here.
    pub fn lookup(&mut self, task_id: u64) -> Lookup {
        if let Some(t) = self.open.get(&task_id) {
            return Lookup::Open(t.clone());
        }
        if let Some(&iteration) = self.closed.get(&task_id) {
            self.count_duplicate(iteration);
            return Lookup::Duplicate;
        }
        self.unknown += 1;
        Lookup::Unknown
    }

    /// Counts a duplicate submission against `iteration`.
    pub fn count_duplicate(&mut self, iteration: u64) {
        self.counters.entry(iteration).or_default().duplicates += 1;
    }

    /// Closes `task_id` with an accepted submission; `None` if it was not open (another
    /// submission closed it first).
    pub fn close(&mut self, task_id: u64) -> Option<OpenTask> {
        let task = self.open.remove(&task_id)?;
        self.pending.retain(|&id| id != task_id);
        self.closed.insert(task_id, task.message.iteration);
        Some(task)
    }

    /// Refuses a malformed submission of open task `task_id`: counted, and the task goes back
    /// to the front of the queue.
    pub fn refuse(&mut self, task_id: u64) {
        if let Some(t) = self.open.get(&task_id) {
            self.counters
                .entry(t.message.iteration)
                .or_default()
                .rejected += 1;
            self.requeue(task_id);
        }
    }

    /// Records `report` against open task `task_id`: the first report puts the task back at
    /// the front of the queue, the [`FAILURES_TO_FAIL_THE_RUN`]th fails the run.
    pub fn fail(&mut self, task_id: u64, report: FailureReport) -> Failed {
        let Some(task) = self.open.get_mut(&task_id) else {
            return Failed::NotOpen;
        };
        task.failures.push(report);
        if task.failures.len() >= FAILURES_TO_FAIL_THE_RUN {
            return Failed::Fatal(RunFailure {
                task: task_id,
                iteration: task.message.iteration,
                scene: task.message.scene_id.clone(),
                reports: task.failures.clone(),
            });
        }
        self.requeue(task_id);
        Failed::Retry
    }

    /// The counters of `iteration`.
    pub fn counters(&self, iteration: u64) -> Counters {
        self.counters.get(&iteration).copied().unwrap_or_default()
    }

    /// The counters summed over every iteration, including refusals that arrived after their
    /// iteration was finished.
    pub fn totals(&self) -> Counters {
        self.counters
            .values()
            .fold(Counters::default(), |t, c| Counters {
                reissued: t.reissued + c.reissued,
                duplicates: t.duplicates + c.duplicates,
                rejected: t.rejected + c.rejected,
            })
    }

    /// Submissions naming a task id this run never issued.
    pub fn unknown(&self) -> u64 {
        self.unknown
    }

    /// Tasks not closed yet.
    pub fn open_tasks(&self) -> usize {
        self.open.len()
    }

    /// Tasks waiting to be handed out.
    pub fn queued(&self) -> usize {
        self.pending.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: RecordLimits = RecordLimits {
        num_superpoints: 10,
        seed_candidates: 4,
        merge_neighbours: 2,
        max_steps: 5,
    };

    fn task(iteration: u64) -> pb::RolloutTask {
        pb::RolloutTask {
            iteration,
            scene_id: "s".into(),
            ..Default::default()
        }
    }

    fn holder(actor: &str, incarnation: u64) -> Holder {
        Holder {
            actor: actor.into(),
            incarnation,
        }
    }

    const DEADLINE: Duration = Duration::from_secs(10);

    #[test]
    fn tasks_go_out_in_order_once_each() {
        let mut book = TaskBook::default();
        let a = book.add(task(1), 0, LIMITS);
        let b = book.add(task(1), 1, LIMITS);
        assert_ne!(a, b);
        let now = Instant::now();
        assert_eq!(book.take(holder("x", 1), DEADLINE, now).unwrap().task_id, a);
        assert_eq!(book.take(holder("y", 1), DEADLINE, now).unwrap().task_id, b);
        assert!(book.take(holder("x", 1), DEADLINE, now).is_none());
        assert_eq!(book.counters(1), Counters::default());
        assert_eq!(book.open_tasks(), 2);
    }

    #[test]
    fn a_task_that_fails_twice_fails_the_run_and_once_is_retried_first() {
        let mut book = TaskBook::default();
        let id = book.add(task(2), 0, LIMITS);
        let other = book.add(task(2), 1, LIMITS);
        let now = Instant::now();
        book.take(holder("a", 1), DEADLINE, now).unwrap();
        let report = |actor: &str| FailureReport {
            actor: actor.into(),
            code: "INVALID_ARGUMENT".into(),
            message: "scene \"s\" has no semantic features".into(),
        };
        // The first report puts the task back at the front, ahead of the other task.
        assert_eq!(book.fail(id, report("a")), Failed::Retry);
        assert_eq!(
            book.take(holder("b", 1), DEADLINE, now).unwrap().task_id,
            id
        );
        let Failed::Fatal(failure) = book.fail(id, report("b")) else {
            panic!("the second report must fail the run");
        };
        assert_eq!((failure.task, failure.iteration), (id, 2));
        assert_eq!(failure.scene, "s");
        assert_eq!(failure.reports, vec![report("a"), report("b")]);
        let text = failure.to_string();
        assert!(
            text.contains("failed 2 times (a, b)") && text.contains("INVALID_ARGUMENT: scene"),
            "{text}"
        );
        // A report on a closed or unknown task changes nothing.
        assert!(book.close(other).is_some());
        assert_eq!(book.fail(other, report("a")), Failed::NotOpen);
        assert_eq!(book.fail(999_999, report("a")), Failed::NotOpen);
        // Failure reports are not counted as malformed submissions.
        assert_eq!(book.counters(2).rejected, 0);
    }

    #[test]
    fn a_missed_deadline_reissues_and_the_late_copy_is_a_duplicate() {
        let mut book = TaskBook::default();
        let id = book.add(task(3), 0, LIMITS);
        let t0 = Instant::now();
        book.take(holder("slow", 1), DEADLINE, t0).unwrap();
        assert!(book.take(holder("fast", 1), DEADLINE, t0).is_none());
        let later = t0 + DEADLINE + Duration::from_millis(1);
        let again = book.take(holder("fast", 1), DEADLINE, later).unwrap();
        assert_eq!(again.task_id, id);
        assert_eq!(book.counters(3).reissued, 1);
        assert!(matches!(book.lookup(id), Lookup::Open(_)));
        assert!(book.close(id).is_some());
        // The slow actor wakes up and submits the same task: dropped by id and counted.
        assert!(matches!(book.lookup(id), Lookup::Duplicate));
        assert!(book.close(id).is_none());
        assert_eq!(book.counters(3).duplicates, 1);
        assert_eq!(book.open_tasks(), 0);
    }

    #[test]
    fn a_restarted_actor_gives_its_tasks_back_at_once() {
        let mut book = TaskBook::default();
        let a = book.add(task(1), 0, LIMITS);
        let b = book.add(task(1), 1, LIMITS);
        let now = Instant::now();
        book.take(holder("x", 1), DEADLINE, now).unwrap();
        book.take(holder("y", 1), DEADLINE, now).unwrap();
        assert_eq!(
            book.actor_restarted("x", 1),
            0,
            "same incarnation: nothing lost"
        );
        assert_eq!(book.actor_restarted("x", 2), 1);
        let t = book.take(holder("x", 2), DEADLINE, now).unwrap();
        assert_eq!(t.task_id, a);
        assert_eq!(book.counters(1).reissued, 1);
        assert!(book.close(b).is_some());
        assert!(book.close(a).is_some());
    }

    #[test]
    fn refused_submissions_requeue_and_unknown_ids_are_counted() {
        let mut book = TaskBook::default();
        let id = book.add(task(2), 0, LIMITS);
        let now = Instant::now();
        book.take(holder("x", 1), DEADLINE, now).unwrap();
        book.refuse(id);
        assert_eq!(book.counters(2).rejected, 1);
        assert_eq!(book.queued(), 1);
        assert!(matches!(book.lookup(999), Lookup::Unknown));
        assert_eq!(book.unknown(), 1);
        // An early close of a queued task removes it from the queue too.
        assert!(book.close(id).is_some());
        assert_eq!(book.queued(), 0);
        assert!(book.take(holder("x", 1), DEADLINE, now).is_none());
    }
}
