//! `foundobj train`: the agent's training run (DESIGN §6). By default it launches and
//! supervises the distributed run on this machine ([`supervise`]): one reward server, the
//! learner and `--actors` actor processes, over shared memory (or loopback gRPC).
//! `--single-process` runs the learner, the rollouts and the reward scoring core in this one
//! process ([`single`]); with one actor and the same seed both give the same metrics.
//!
//! The run folder gets `config.toml` (the effective configuration: the dataset, the
//! `[train]` section and the reward server's `[reward]` section), `checkpoints/`, `pseudo/`,
//! `metrics.csv`, `plots/`, `status.json` and, when the dataset has `gt/`, `eval.json` with the
//! AP of the pseudo masks; a supervised run adds `logs/`, `processes.json` and `summary.json`.
//!
//! The arguments live here; the command runs in `foundobj-torch`, which links libtorch.

use std::path::{Path, PathBuf};

/// The dataset `foundobj train` uses, and synthesises when it is absent.
pub const DEFAULT_DATASET: &str = "data/synthetic";

pub use foundobj_process::Transport;

/// Arguments.
#[derive(clap::Args, Debug)]
#[command(after_help = "\
Without --dataset the built-in synthetic dataset (data/synthetic, synthesised on first use) is \
used. Flags given on the command line override config.toml values; with --resume the run's own \
config.toml is read and training continues from its last checkpoint, its pseudo-label store \
and metrics.csv. Ctrl-C stops the run cleanly: the learner checkpoints the last finished \
iteration and every process exits.")]
pub struct Args {
    /// Run learner, actor and reward scoring in this process.
    #[arg(long)]
    pub single_process: bool,
    /// The dataset folder (default: data/synthetic, synthesised when absent).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// The run folder to write (default: runs/train-<date>-<time>).
    #[arg(long, value_name = "RUN")]
    pub out: Option<PathBuf>,
    /// Continue the run in --out from its last checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// A TOML file with `[train]` and `[reward]` settings (see a run's config.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Actor processes.
    #[arg(long, default_value_t = 2)]
    pub actors: usize,
    /// Reward server processes (a supervised run); scenes are spread over them by
    /// rendezvous hashing of their ids, as actors do with any list of reward servers.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub reward_servers: usize,
    /// How the processes talk.
    #[arg(long, value_enum, default_value_t = Transport::Shm)]
    pub transport: Transport,
    /// Training iterations (total, including resumed ones).
    #[arg(long)]
    pub iterations: Option<u64>,
    /// Seed of every random draw.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Evaluate the pseudo masks against gt/ after iteration 1 and every N iterations
    /// (0 = only at the end). Evaluation never feeds back into training.
    #[arg(long, value_name = "N")]
    pub eval_every: Option<u64>,
    /// Stop after this many minutes of training (the final checkpoint, evaluation and plots
    /// follow).
    #[arg(long)]
    pub max_minutes: Option<f64>,
    /// libtorch threads of the learner and of every actor, overriding the plan of --cores
    /// (0 = libtorch's default, one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// The cores the run may use (default: every core of this machine). The processes' threads
    /// are planned to fit them: one compute and one I/O thread each, the cores left over to the
    /// learner and the reward server (`foundobj_process::threads`); `--single-process` runs
    /// libtorch on N threads.
    #[arg(long, value_name = "N")]
    pub cores: Option<usize>,
    /// How many iterations the rollouts may run ahead of the updates.
    #[arg(long)]
    pub max_policy_lag: Option<u64>,
    /// Reward rule: or (the reference's, the default), and, geometric-only, semantic-only.
    /// The geometric rules run the centre field of --center-field. A dataset without semantic
    /// features trains with geometric-only unless a rule is given.
    #[arg(long)]
    pub reward_rule: Option<String>,
    /// Centre-field checkpoint for the geometric rules (default: the `small` checkpoint
    /// shipped in assets/center_field/).
    #[arg(long, value_name = "CKPT")]
    pub center_field: Option<PathBuf>,
    /// Seconds an actor may hold a task before it is issued again.
    #[arg(long, default_value_t = 120.0)]
    pub task_deadline_s: f64,
    /// Restart budget of a supervised run: a process restarted more than N times within
    /// --restart-window-min minutes stops the run with the last lines of its log.
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub max_restarts: u32,
    /// The window of --max-restarts, minutes.
    #[arg(long, value_name = "M", default_value_t = 10.0)]
    pub restart_window_min: f64,
}

/// Writes the built-in synthetic dataset (`foundobj synth scenes` with its defaults) at `at`:
/// what `train` does when `data/synthetic` is absent.
pub fn synthesise_builtin(at: &Path) -> anyhow::Result<()> {
    eprintln!(
        "no dataset at {}: synthesising the built-in one",
        at.display()
    );
    crate::commands::synth::run(crate::commands::synth::Command::Scenes(
        crate::commands::synth::ScenesArgs::default_at(at.to_path_buf()),
    ))
}
