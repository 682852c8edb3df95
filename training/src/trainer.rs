//! The single-process run: the learner's iterations ([`crate::learner`]) with their rollout
//! tasks run in this process against an in-process reward scorer.
//!
//! Policy lag is the same as in the distributed run: the tasks of iteration `i + L`
//! (`L = max_policy_lag`) are planned and rolled out before the update of iteration `i`, with
//! the policy and backbone of that moment, so that a distributed run with one actor draws and
//! scores exactly what this loop does.

use std::collections::VecDeque;
use std::path::Path;

use foundobj_agent::rollout::{Sampled, TaskInput, run_task, run_tasks};
use foundobj_core::dataset::Dataset;
use foundobj_scoring::{RewardScorer, SceneBank, WithBanks};

use crate::config::TrainConfig;
use crate::error::Result;
use crate::learner::{BankPersistence, Learner, Plan, PseudoEval};
use crate::metrics::MetricsLog;
use crate::pseudo::PseudoStore;
use crate::run_dir::RunDir;

/// The learner, its rollouts and the reward scorer in one process.
pub struct Trainer<'a> {
    learner: Learner<'a>,
    scorer: &'a dyn RewardScorer,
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
        let run = RunDir {
            root: run_dir.to_path_buf(),
        };
        Ok(Trainer {
            learner: Learner::new(dataset, run, config, banks, resume)?,
            scorer,
        })
    }

    /// Iterations completed.
    pub fn iteration(&self) -> u64 {
        self.learner.iteration()
    }

    /// The pseudo-label store.
    pub fn store(&self) -> &PseudoStore {
        self.learner.store()
    }

    /// The metrics so far.
    pub fn metrics(&self) -> &MetricsLog {
        self.learner.metrics()
    }

    /// Runs until `config.iterations` iterations are done, `config.max_seconds` of training
    /// time have passed, or `stop` says so (checked between iterations), checkpointing,
    /// evaluating and plotting as configured; a final checkpoint, evaluation (when GT exists)
    /// and plots are written at the end.
    pub fn run(&mut self, stop: &dyn Fn() -> bool) -> Result<Option<PseudoEval>> {
        let mut queue: VecDeque<(Plan, Vec<Sampled>)> = VecDeque::new();
        while !self.learner.done() && !stop() {
            let config = self.learner.config();
            let ahead =
                (self.learner.iteration() + 1 + config.max_policy_lag).min(config.iterations);
            while self.learner.planned() < ahead {
                let mut plan = self.learner.plan()?;
                let rolling = std::time::Instant::now();
                let results = self.roll_out(&plan)?;
                plan.add_wait(rolling.elapsed().as_secs_f64());
                queue.push_back((plan, results));
            }
            let (plan, results) = queue
                .pop_front()
                .expect("the iteration after the last finished one is planned");
            self.learner.optimise(plan, results, None)?;
            self.learner.after_iteration()?;
        }
        self.learner.conclude()
    }

    /// The plan's tasks, rolled out here: in lockstep, every merge step of all tasks scored
    /// in one call, when every task brings its bank (then a verdict does not depend on the
    /// order of the calls, and the result is the task-by-task one); else task by task.
    fn roll_out(&self, plan: &Plan) -> Result<Vec<Sampled>> {
        let config = self.learner.config();
        let replayed = match plan.replayed_policy() {
            Some(bytes) => Some(self.learner.policy_from(bytes)?),
            None => None,
        };
        let policy = replayed
            .as_ref()
            .map_or(self.learner.policy(), |(_, policy)| policy);
        if plan.tasks.iter().all(|t| t.bank.is_some()) {
            let banks: Vec<SceneBank> = plan.tasks.iter().filter_map(|t| t.bank.clone()).collect();
            let scorer = WithBanks {
                inner: self.scorer,
                banks: &banks,
            };
            let tasks: Vec<TaskInput<'_>> = (0..plan.tasks.len())
                .map(|i| {
                    let (prepared, features) = plan.task_scene(i);
                    TaskInput {
                        prepared,
                        features,
                        anchors: &plan.tasks[i].anchors,
                        seed: plan.tasks[i].seed,
                    }
                })
                .collect();
            return Ok(run_tasks(policy, &tasks, &scorer, &config.rollout)?);
        }
        (0..plan.tasks.len())
            .map(|i| {
                let (prepared, features) = plan.task_scene(i);
                let task = &plan.tasks[i];
                let banks = task.bank.as_slice();
                let scorer = WithBanks {
                    inner: self.scorer,
                    banks,
                };
                Ok(run_task(
                    policy,
                    prepared,
                    features,
                    &task.anchors,
                    task.seed,
                    &scorer,
                    &config.rollout,
                )?)
            })
            .collect()
    }
}
