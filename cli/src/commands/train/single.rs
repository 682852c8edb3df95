//! `foundobj train --single-process`: the learner, its rollouts and the reward scoring core
//! in this one process.

use std::path::Path;

use anyhow::Context;
use foundobj_actor::remote::{score_error, scoring_candidate, verdict};
use foundobj_actor::{Candidate, RewardScorer, RewardVerdict, ScoreError};
use foundobj_core::dataset::Dataset;
use foundobj_learner::train::{BankPersistence, Trainer, training_scenes};
use foundobj_learner::{LearnerError, Result as LearnerResult};
use reward_server::scoring::{self, RewardRule, ScoringCore};

use super::{Args, RunConfig};

/// The scoring core behind the actor's trait.
pub struct CoreScorer(pub ScoringCore);

impl RewardScorer for CoreScorer {
    fn score(&self, candidates: &[Candidate]) -> Vec<Result<RewardVerdict, ScoreError>> {
        let converted: Vec<scoring::Candidate> = candidates.iter().map(scoring_candidate).collect();
        self.0
            .score(&converted)
            .into_iter()
            .map(|r| r.map(|s| verdict(&s)).map_err(score_error))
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

/// The scoring core of `config.reward` (with the centre field of `center_field`, default the
/// shipped `small` checkpoint, when the rule runs the geometric path), holding every training
/// scene of `config.train.split`.
pub fn in_process_scorer(
    config: &RunConfig,
    dataset: &Dataset,
    center_field: Option<&Path>,
) -> anyhow::Result<CoreScorer> {
    let core = if config.reward.rule == RewardRule::SemanticOnly {
        ScoringCore::new(config.reward.clone())
    } else {
        let path = center_field
            .map(Path::to_path_buf)
            .unwrap_or_else(foundobj_models::center_field::default_checkpoint);
        let field = foundobj_models::center_field::CenterField::load(&path, tch::Device::Cpu)
            .with_context(|| format!("loading the centre field {}", path.display()))?;
        ScoringCore::with_center_field(config.reward.clone(), field)
    }
    .context("building the scoring core")?;
    for name in training_scenes(dataset, &config.train.split)? {
        let scene = dataset.load_scene(&name)?;
        core.load_scene(&name, scene)
            .with_context(|| format!("loading scene {name} into the scoring core"))?;
    }
    Ok(CoreScorer(core))
}

/// Trains in this process.
pub fn run(args: &Args, out: &Path, config: &RunConfig, dataset: Dataset) -> anyhow::Result<()> {
    let scorer = in_process_scorer(config, &dataset, args.center_field.as_deref())?;
    let mut trainer = Trainer::new(
        dataset,
        out,
        config.train.clone(),
        &scorer,
        Some(&scorer),
        args.resume,
    )?;
    eprintln!(
        "training {} → {} from iteration {} to {}",
        config.dataset.display(),
        out.display(),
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
            "success rate {} → {} (at the default threshold {} → {}); pseudo masks {}; {} it/s \
             (last)",
            f(first, "success_rate"),
            f(last, "success_rate"),
            f(first, "success_rate_at_default"),
            f(last, "success_rate_at_default"),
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
