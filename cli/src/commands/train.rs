//! `foundobj train`: the agent's training run (DESIGN §6). `--single-process` runs the
//! learner, the rollouts and the reward scoring core in this one process.
//!
//! The run folder gets `config.toml` (the effective configuration: the dataset, the
//! `[train]` section and the reward server's `[reward]` section), `checkpoints/`, `pseudo/`,
//! `metrics.csv`, `plots/` and, when the dataset has `gt/`, `eval.json` with the AP of the
//! pseudo masks.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use foundobj_actor::{Candidate, RewardScorer, RewardVerdict};
use foundobj_core::dataset::Dataset;
use foundobj_learner::train::{BankPersistence, TrainConfig, Trainer, training_scenes};
use foundobj_learner::{LearnerError, Result as LearnerResult};
use reward_server::scoring::{self, RewardRule, ScoringConfig, ScoringCore};
use serde::{Deserialize, Serialize};

/// Arguments.
#[derive(clap::Args, Debug)]
#[command(after_help = "\
Only --single-process exists so far (the multi-process run with separate actors and reward \
servers comes later). Flags given on the command line override config.toml values; with \
--resume the run's own config.toml is read and training continues from its last checkpoint, \
its pseudo-label store and metrics.csv.")]
pub struct Args {
    /// Run learner, actor and reward scoring in this process.
    #[arg(long)]
    pub single_process: bool,
    /// The dataset folder (required unless --resume).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// The run folder to write.
    #[arg(long, value_name = "RUN")]
    pub out: PathBuf,
    /// Continue the run in --out from its last checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// A TOML file with `[train]` and `[reward]` settings (see a run's config.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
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
    /// libtorch threads (0 = its default).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Reward rule: or, and, geometric-only, semantic-only (the default). The geometric rules
    /// run the centre field of --center-field.
    #[arg(long)]
    pub reward_rule: Option<String>,
    /// Centre-field checkpoint for the geometric rules (default: the `small` checkpoint
    /// shipped in assets/center_field/).
    #[arg(long, value_name = "CKPT")]
    pub center_field: Option<PathBuf>,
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

/// The reward section's default: the reference's scoring with the semantic-only rule (the
/// geometric rules cost a centre-field forward per eligible candidate, slow on a CPU).
fn default_reward() -> ScoringConfig {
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

/// The scoring core behind the actor's trait.
pub struct CoreScorer(pub ScoringCore);

impl RewardScorer for CoreScorer {
    fn score(&self, candidates: &[Candidate]) -> Vec<Result<RewardVerdict, String>> {
        let converted: Vec<scoring::Candidate> = candidates
            .iter()
            .map(|c| scoring::Candidate {
                scene: c.scene.clone(),
                superpoints: c.superpoints.clone(),
            })
            .collect();
        self.0
            .score(&converted)
            .into_iter()
            .map(|r| {
                r.map(|s| RewardVerdict {
                    success: s.success,
                    semantic_ok: s.evidence.semantic.as_ref().is_some_and(|e| e.pass),
                    geometric_ok: s.evidence.geometric.as_ref().is_some_and(|e| e.pass),
                    cost: s.evidence.semantic.as_ref().map_or(1.0, |e| e.cost),
                    s3d: s
                        .evidence
                        .geometric
                        .as_ref()
                        .map_or(0.0, |e| f64::from(e.dominant_fraction)),
                })
                .map_err(|e| e.to_string())
            })
            .collect()
    }
}

impl BankPersistence for CoreScorer {
    fn snapshot(&self) -> LearnerResult<String> {
        serde_json::to_string(&self.0.snapshot_banks())
            .map_err(|e| LearnerError::Format(format!("cannot encode the cost banks: {e}")))
    }

    fn restore(&self, snapshot: &str) -> LearnerResult<()> {
        let banks = serde_json::from_str(snapshot)
            .map_err(|e| LearnerError::Format(format!("checkpoint cost banks: {e}")))?;
        self.0
            .restore_banks(banks)
            .map_err(|e| LearnerError::Invalid(format!("restoring the cost banks: {e}")))
    }
}

/// The effective configuration of a run from the flags, `--config` and (with `--resume`)
/// the run's own config.toml.
fn effective_config(args: &Args) -> anyhow::Result<RunConfig> {
    let run_config = args.out.join("config.toml");
    let file = if args.resume {
        if !run_config.is_file() {
            bail!(
                "--resume: {} does not exist (is {} a run folder?)",
                run_config.display(),
                args.out.display()
            );
        }
        Some(read_toml(&run_config)?)
    } else {
        args.config.as_deref().map(read_toml).transpose()?
    };
    let (file_dataset, train, reward) = match file {
        Some(f) => (f.dataset, f.train, f.reward),
        None => (None, None, None),
    };
    let dataset = match (&args.dataset, file_dataset) {
        (Some(d), _) => d.clone(),
        (None, Some(d)) => d,
        (None, None) => bail!("--dataset is required (or a config file that names one)"),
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
    if let Some(rule) = &args.reward_rule {
        config.reward.rule = rule
            .parse()
            .map_err(|e| anyhow::anyhow!("--reward-rule: {e}"))?;
    }
    Ok(config)
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !args.single_process {
        bail!(
            "only --single-process training is implemented so far (learner, actors and reward \
             scoring in one process); pass --single-process"
        );
    }
    let config = effective_config(&args)?;
    let run_config = args.out.join("config.toml");
    if !args.resume && run_config.exists() {
        bail!(
            "{} already holds a run (config.toml exists): pass --resume to continue it, or \
             choose another --out",
            args.out.display()
        );
    }
    let dataset = Dataset::open(&config.dataset)
        .with_context(|| format!("opening dataset {}", config.dataset.display()))?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let text = toml::to_string(&config).context("encoding config.toml")?;
    foundobj_learner::pseudo::write_atomic(&run_config, text.as_bytes())?;

    let core = if config.reward.rule == RewardRule::SemanticOnly {
        ScoringCore::new(config.reward.clone())
    } else {
        let path = args
            .center_field
            .clone()
            .unwrap_or_else(foundobj_models::center_field::default_checkpoint);
        let field = foundobj_models::center_field::CenterField::load(&path, tch::Device::Cpu)
            .with_context(|| format!("loading the centre field {}", path.display()))?;
        ScoringCore::with_center_field(config.reward.clone(), field)
    }
    .context("building the scoring core")?;
    for name in training_scenes(&dataset, &config.train.split)? {
        let scene = dataset.load_scene(&name)?;
        core.load_scene(&name, scene)
            .with_context(|| format!("loading scene {name} into the scoring core"))?;
    }
    let scorer = CoreScorer(core);
    let mut trainer = Trainer::new(
        dataset,
        &args.out,
        config.train.clone(),
        &scorer,
        Some(&scorer),
        args.resume,
    )?;
    eprintln!(
        "training {} → {} from iteration {} to {}",
        config.dataset.display(),
        args.out.display(),
        trainer.iteration(),
        config.train.iterations
    );
    let result = trainer.run(&|| false)?;
    let rows = trainer.metrics().rows();
    if let (Some(first), Some(last)) = (rows.first(), rows.last()) {
        let f = |r: &foundobj_learner::metrics::MetricsRow, c: &str| {
            r.get(c).map_or("-".to_string(), |v| format!("{v:.3}"))
        };
        eprintln!(
            "success rate {} → {}; pseudo masks {}; {} it/s (last)",
            f(first, "success_rate"),
            f(last, "success_rate"),
            f(last, "pseudo_masks"),
            f(last, "iter_per_s")
        );
    }
    if let Some(r) = result {
        println!(
            "pseudo masks (agent + NCut) on {} scenes: AP {:.3} AP50 {:.3} AP25 {:.3}; agent only: AP {:.3} AP50 {:.3} AP25 {:.3}",
            r.scenes,
            r.pseudo.ap,
            r.pseudo.ap50,
            r.pseudo.ap25,
            r.agent.ap,
            r.agent.ap50,
            r.agent.ap25
        );
    }
    Ok(())
}
