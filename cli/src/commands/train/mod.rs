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

pub mod preflight;
pub mod single;
mod supervise;

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use foundobj_core::dataset::Dataset;
use foundobj_learner::train::TrainConfig;
use reward_server::scoring::{RewardRule, ScoringConfig};
use serde::{Deserialize, Serialize};

/// The dataset `foundobj train` uses, and synthesises when it is absent.
pub const DEFAULT_DATASET: &str = "data/synthetic";

/// How the processes of a supervised run talk.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Transport {
    /// iceoryx2 shared memory.
    Shm,
    /// gRPC over loopback.
    Grpc,
}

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
    /// libtorch threads per process (0 = its default).
    #[arg(long)]
    pub threads: Option<usize>,
    /// How many iterations the rollouts may run ahead of the updates.
    #[arg(long)]
    pub max_policy_lag: Option<u64>,
    /// Reward rule: or, and, geometric-only, semantic-only (the default). The geometric rules
    /// run the centre field of --center-field.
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

/// The run's config.toml.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The dataset folder.
    pub dataset: PathBuf,
    /// The training loop.
    #[serde(default)]
    pub train: TrainConfig,
    /// The reward scoring core.
    #[serde(default = "default_reward")]
    pub reward: ScoringConfig,
}

impl RunConfig {
    /// Reads the config.toml of the run folder `run` (what `export` and `segment` start from).
    pub fn read(run: &foundobj_learner::train::RunDir) -> anyhow::Result<Self> {
        let path = run.config();
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "reading {} (is {} a run written by foundobj train?)",
                path.display(),
                run.root.display()
            )
        })?;
        toml::from_str(&text).with_context(|| format!("{}: invalid", path.display()))
    }
}

/// The reward section's default: the reference's scoring with the semantic-only rule (the
/// geometric rules cost a centre-field forward per eligible candidate, slow on a CPU).
pub fn default_reward() -> ScoringConfig {
    ScoringConfig {
        rule: RewardRule::SemanticOnly,
        ..ScoringConfig::default()
    }
}

/// A partial config file: every section optional.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfigFile {
    dataset: Option<PathBuf>,
    #[serde(default)]
    train: Option<TrainConfig>,
    #[serde(default)]
    reward: Option<ScoringConfig>,
}

fn read_toml(path: &Path) -> anyhow::Result<ConfigFile> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("{}: invalid configuration", path.display()))
}

/// The configuration of a run over `dataset` that `file` (a `--config` TOML file, its
/// dataset ignored) describes, `foundobj train`'s defaults for what it leaves out.
pub fn config_from_file(dataset: &Path, file: Option<&Path>) -> anyhow::Result<RunConfig> {
    let (train, reward) = match file.map(read_toml).transpose()? {
        Some(f) => (f.train, f.reward),
        None => (None, None),
    };
    Ok(RunConfig {
        dataset: dataset.to_path_buf(),
        train: train.unwrap_or_default(),
        reward: reward.unwrap_or_else(default_reward),
    })
}

/// Whether the TOML file at `path` sets `reward.rule`.
fn sets_rule(path: &Path) -> bool {
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| toml::from_str::<toml::Table>(&t).ok())
        .is_some_and(|t| {
            t.get("reward")
                .and_then(toml::Value::as_table)
                .is_some_and(|r| r.contains_key("rule"))
        })
}

/// The effective configuration of a run from the flags, `--config` and (with `--resume`)
/// the run's own config.toml, and whether the reward rule was chosen (by a flag or a file)
/// rather than left at its default.
fn effective_config(args: &Args, out: &Path) -> anyhow::Result<(RunConfig, bool)> {
    let run_config = out.join("config.toml");
    let (file, rule_given) = if args.resume {
        if !run_config.is_file() {
            bail!(
                "--resume: {} does not exist (is {} a run folder?)",
                run_config.display(),
                out.display()
            );
        }
        (Some(read_toml(&run_config)?), true)
    } else {
        let given = args.config.as_deref().is_some_and(sets_rule);
        (args.config.as_deref().map(read_toml).transpose()?, given)
    };
    let rule_given = rule_given || args.reward_rule.is_some();
    let (file_dataset, train, reward) = match file {
        Some(f) => (f.dataset, f.train, f.reward),
        None => (None, None, None),
    };
    let dataset = match (&args.dataset, file_dataset) {
        (Some(d), _) => d.clone(),
        (None, Some(d)) => d,
        (None, None) => PathBuf::from(DEFAULT_DATASET),
    };
    let mut config = RunConfig {
        dataset,
        train: train.unwrap_or_default(),
        reward: reward.unwrap_or_else(default_reward),
    };
    if let Some(n) = args.iterations {
        config.train.iterations = n;
    }
    if let Some(s) = args.seed {
        config.train.seed = s;
    }
    if let Some(e) = args.eval_every {
        config.train.eval_every = e;
    }
    if let Some(m) = args.max_minutes {
        config.train.max_seconds = m * 60.0;
    }
    if let Some(t) = args.threads {
        config.train.threads = t;
    }
    if let Some(lag) = args.max_policy_lag {
        config.train.max_policy_lag = lag;
    }
    if let Some(rule) = &args.reward_rule {
        config.reward.rule = rule
            .parse()
            .map_err(|e| anyhow::anyhow!("--reward-rule: {e}"))?;
    }
    Ok((config, rule_given))
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let out = args.out.clone().unwrap_or_else(default_run_dir);
    let (mut config, rule_given) = effective_config(&args, &out)?;
    let run_config = out.join("config.toml");
    if !args.resume && run_config.exists() {
        bail!(
            "{} already holds a run (config.toml exists): pass --resume to continue it, or \
             choose another --out",
            out.display()
        );
    }
    if !config.dataset.join("dataset.toml").is_file() {
        if config.dataset == Path::new(DEFAULT_DATASET) {
            synthesise_builtin(&config.dataset)?;
        } else {
            bail!(
                "{} is not a dataset (no dataset.toml); make one with `foundobj synth scenes` \
                 or `foundobj prepare`",
                config.dataset.display()
            );
        }
    }
    let dataset = Dataset::open(&config.dataset)
        .with_context(|| format!("opening dataset {}", config.dataset.display()))?;
    let adjustment = preflight::check(
        &mut config,
        rule_given,
        &dataset,
        args.center_field.as_deref(),
        &out,
    )?;
    let mut text = String::new();
    if let Some(a) = &adjustment {
        eprintln!("{}", a.note);
        tracing::info!(note = %a.note, "configuration adjusted");
        text.push_str(&format!("# {}\n", a.note));
    }
    text.push_str(&toml::to_string(&config).context("encoding config.toml")?);
    foundobj_core::atomic::write_atomic_bytes(&run_config, text.as_bytes())?;
    if args.single_process {
        single::run(&args, &out, &config, dataset)
    } else {
        supervise::run(&args, &out, &config)
    }
}

/// Writes the built-in synthetic dataset (`foundobj synth scenes` with its defaults) at `at`:
/// what `train` does when `data/synthetic` is absent.
pub fn synthesise_builtin(at: &Path) -> anyhow::Result<()> {
    eprintln!(
        "no dataset at {}: synthesising the built-in one",
        at.display()
    );
    super::synth::run(super::synth::Command::Scenes(
        super::synth::ScenesArgs::default_at(at.to_path_buf()),
    ))
}

/// `runs/train-YYYYMMDD-HHMMSS` (UTC).
fn default_run_dir() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let (days, rest) = (secs / 86_400, secs % 86_400);
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    PathBuf::from(format!(
        "runs/train-{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        rest / 3600,
        rest / 60 % 60,
        rest % 60
    ))
}
