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
use foundobj_cli::commands::train::{Args, DEFAULT_DATASET, synthesise_builtin};
use foundobj_core::dataset::Dataset;
pub use foundobj_training::run_config::RunConfig;
use foundobj_training::run_config::{self, ConfigFile, Section};

/// The configuration of a run over `dataset` that `file` (a `--config` TOML file, its
/// dataset ignored) describes, `foundobj train`'s defaults for what it leaves out.
pub fn config_from_file(dataset: &Path, file: Option<&Path>) -> anyhow::Result<RunConfig> {
    let file = match file {
        Some(path) => run_config::read(path, Section::Train)?,
        None => ConfigFile::default(),
    };
    Ok(file.into_config(dataset.to_path_buf()))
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
        (run_config::read(&run_config, Section::Train)?, true)
    } else {
        let file = match &args.config {
            Some(path) => run_config::read(path, Section::Train)?,
            None => ConfigFile::default(),
        };
        let given = file.sets_rule;
        (file, given)
    };
    let rule_given = rule_given || args.reward_rule.is_some();
    let dataset = match (&args.dataset, &file.dataset) {
        (Some(d), _) => d.clone(),
        (None, Some(d)) => d.clone(),
        (None, None) => PathBuf::from(DEFAULT_DATASET),
    };
    let mut config = file.into_config(dataset);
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
    text.push_str(&config.to_toml());
    foundobj_core::atomic::write_atomic_bytes(&run_config, text.as_bytes())?;
    if args.single_process {
        if config.train.threads == 0
            && let Some(cores) = args.cores
        {
            config.train.threads = cores.max(1);
        }
        single::run(&args, &out, &config, dataset)
    } else {
        supervise::run(&args, &out, &config)
    }
}

/// The agent-only AP50 of every evaluation of a run, for the final summary: `agent-only AP50
/// by evaluation: 0.003 (it 1) → 0.078 (it 50)`; `None` before any evaluation.
pub fn agent_ap50_history(rows: &[foundobj_training::metrics::MetricsRow]) -> Option<String> {
    let points = foundobj_training::metrics::series(rows, "agent_ap50");
    if points.is_empty() {
        return None;
    }
    let steps: Vec<String> = points
        .iter()
        .map(|(it, ap)| format!("{ap:.3} (it {it})"))
        .collect();
    Some(format!(
        "agent-only AP50 by evaluation: {}",
        steps.join(" → ")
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
