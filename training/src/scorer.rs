//! The scoring core in this process, as `foundobj train --single-process`, `bench quality`
//! and `segment --reward` use it: built from a run's `[reward]` section, holding the training
//! scenes, its banks saved with the checkpoints.

use std::path::Path;

use foundobj_core::dataset::Dataset;
use foundobj_models::center_field::{CenterField, default_checkpoint};
use foundobj_scoring::{RewardRule, ScoringCore};

use crate::config::training_scenes;
use crate::error::{Result, TrainingError};
use crate::learner::BankPersistence;
use crate::run_config::RunConfig;

impl BankPersistence for ScoringCore {
    fn snapshot(&self) -> Result<String> {
        serde_json::to_string(&self.snapshot_banks())
            .map_err(|e| TrainingError::Encode(format!("cannot encode the cost banks: {e}")))
    }

    fn restore(&self, snapshot: &str) -> Result<()> {
        let banks = serde_json::from_str(snapshot)
            .map_err(|e| TrainingError::Corrupt(format!("checkpoint cost banks: {e}")))?;
        self.restore_banks(banks)
            .map_err(|e| TrainingError::Scorer(format!("restoring the cost banks: {e}")))
    }
}

/// The scoring core of `config.reward` (with the centre field of `center_field`, default the
/// shipped `small` checkpoint, when the rule runs the geometric path), holding every training
/// scene of `config.train.split`.
pub fn in_process_scorer(
    config: &RunConfig,
    dataset: &Dataset,
    center_field: Option<&Path>,
) -> Result<ScoringCore> {
    let core = if config.reward.rule == RewardRule::SemanticOnly {
        ScoringCore::new(config.reward.clone())
    } else {
        let path = center_field
            .map(Path::to_path_buf)
            .unwrap_or_else(default_checkpoint);
        let field = CenterField::load(&path, tch::Device::Cpu).map_err(|e| {
            TrainingError::Scorer(format!("loading the centre field {}: {e}", path.display()))
        })?;
        ScoringCore::with_center_field(config.reward.clone(), field)
    }
    .map_err(|e| TrainingError::Scorer(format!("building the scoring core: {e}")))?;
    for name in training_scenes(dataset, &config.train.split)? {
        let scene = dataset.load_scene(&name)?;
        core.load_scene(&name, scene).map_err(|e| {
            TrainingError::Scorer(format!("loading scene {name} into the scoring core: {e}"))
        })?;
    }
    Ok(core)
}
