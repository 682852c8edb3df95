//! The checks `foundobj train` makes before it starts any process: a run that cannot
//! progress fails here, within seconds, with a named error, instead of looping through
//! retries and restarts.
//!
//! - every scene of the training split loads ([`Dataset::validate_scenes`]);
//! - the scenes have the semantic features the reward rule needs; a dataset with none at all
//!   (a user's own scans without images) trains with the geometric-only rule when no rule was
//!   asked for, and the switch is said on the terminal and in `config.toml`;
//! - the centre-field checkpoint of a geometric rule loads with its configuration;
//! - the run folder is writable.

use std::path::Path;

use anyhow::{Context, bail};
use foundobj_core::dataset::Dataset;
use foundobj_scoring::RewardRule;
use foundobj_training::config::training_scenes;

use super::RunConfig;

/// What the preflight changed in the configuration, for the terminal and `config.toml`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Adjustment {
    /// One line saying what was changed and why.
    pub note: String,
}

/// Checks that a run of `config` over `dataset` can start, writing into `out`. `rule_given`
/// says whether the user chose the reward rule (a flag, a `--config` file or the resumed
/// run's own `config.toml`); only a rule left at its default is switched to geometric-only
/// for a dataset without semantic features.
pub fn check(
    config: &mut RunConfig,
    rule_given: bool,
    dataset: &Dataset,
    center_field: Option<&Path>,
    out: &Path,
) -> anyhow::Result<Option<Adjustment>> {
    let scenes = training_scenes(dataset, &config.train.split)?;
    if scenes.is_empty() {
        bail!(
            "dataset {} has no scenes to train on{}",
            dataset.root().display(),
            if config.train.split.is_empty() {
                String::new()
            } else {
                format!(" in split {:?}", config.train.split)
            }
        );
    }
    dataset.validate_scenes(&scenes)?;
    let adjustment = check_features(config, rule_given, dataset, &scenes)?;
    if config.reward.rule.uses_geometric() {
        let path = center_field
            .map(Path::to_path_buf)
            .unwrap_or_else(foundobj_models::center_field::default_checkpoint);
        foundobj_models::center_field::CenterField::load(&path, tch::Device::Cpu).with_context(
            || {
                format!(
                    "the {} rule needs the centre field, and {} does not load",
                    config.reward.rule,
                    path.display()
                )
            },
        )?;
    }
    check_writable(out)?;
    Ok(adjustment)
}

/// The semantic features against the rule.
fn check_features(
    config: &mut RunConfig,
    rule_given: bool,
    dataset: &Dataset,
    scenes: &[String],
) -> anyhow::Result<Option<Adjustment>> {
    let rule = config.reward.rule;
    if !rule.uses_semantic() {
        return Ok(None);
    }
    let without = dataset.without_features(scenes);
    if without.is_empty() {
        return Ok(None);
    }
    if !rule_given && without.len() == scenes.len() {
        config.reward.rule = RewardRule::GeometricOnly;
        return Ok(Some(Adjustment {
            note: format!(
                "dataset {} has no semantic features: training with the geometric-only reward \
                 rule (the centre field alone) instead of the default {rule}",
                dataset.root().display()
            ),
        }));
    }
    const SHOWN: usize = 5;
    let mut names = without[..without.len().min(SHOWN)].join(", ");
    if without.len() > SHOWN {
        names.push_str(&format!(" and {} more", without.len() - SHOWN));
    }
    bail!(
        "{} of {} training scenes have no semantic features ({names}), and the {rule} reward \
         rule needs them: train with --reward-rule geometric-only, or project features onto \
         every scene with `foundobj features project`",
        without.len(),
        scenes.len()
    )
}

/// The run folder exists (or is created) and takes a file.
fn check_writable(out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("the run folder {} cannot be created", out.display()))?;
    let probe = out.join(".preflight");
    std::fs::write(&probe, b"")
        .with_context(|| format!("the run folder {} is not writable", out.display()))?;
    std::fs::remove_file(&probe)
        .with_context(|| format!("the run folder {} is not writable", out.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use foundobj_core::dataset::DatasetManifest;
    use std::collections::BTreeMap;

    fn dataset(dir: &Path, feature_dim: usize, without: &[&str]) -> Dataset {
        let scenes: Vec<String> = ["a", "b"].iter().map(|s| s.to_string()).collect();
        let manifest = DatasetManifest {
            name: "t".into(),
            feature_dim,
            provenance: String::new(),
            splits: BTreeMap::from([("train".to_string(), scenes)]),
            without_features: without.iter().map(|s| s.to_string()).collect(),
            synth_generator: None,
        };
        // The feature check reads only the manifest.
        Dataset::create(dir, manifest).unwrap()
    }

    fn config(rule: RewardRule) -> RunConfig {
        let mut c = super::super::config_from_file(Path::new("d"), None).unwrap();
        c.reward.rule = rule;
        c
    }

    fn names() -> Vec<String> {
        vec!["a".into(), "b".into()]
    }

    #[test]
    fn a_dataset_without_features_switches_a_default_rule_and_refuses_a_chosen_one() {
        let tmp = tempfile::tempdir().unwrap();
        let featureless = dataset(tmp.path(), 0, &[]);
        let mut c = config(RewardRule::SemanticOnly);
        let adj = check_features(&mut c, false, &featureless, &names()).unwrap();
        assert_eq!(c.reward.rule, RewardRule::GeometricOnly);
        assert!(adj.unwrap().note.contains("geometric-only"));

        let mut c = config(RewardRule::Or);
        let e = check_features(&mut c, true, &featureless, &names()).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("2 of 2 training scenes have no semantic features (a, b)")
                && text.contains("the or reward rule")
                && text.contains("--reward-rule geometric-only"),
            "{text}"
        );
        // A geometric rule needs no features.
        let mut c = config(RewardRule::GeometricOnly);
        assert_eq!(
            check_features(&mut c, true, &featureless, &names()).unwrap(),
            None
        );
    }

    #[test]
    fn some_scenes_without_features_are_named_even_for_a_default_rule() {
        let tmp = tempfile::tempdir().unwrap();
        let partial = dataset(tmp.path(), 8, &["b"]);
        let mut c = config(RewardRule::SemanticOnly);
        let e = check_features(&mut c, false, &partial, &names()).unwrap_err();
        assert!(
            e.to_string()
                .contains("1 of 2 training scenes have no semantic features (b)")
        );
        assert_eq!(c.reward.rule, RewardRule::SemanticOnly);
        let full = dataset(&tmp.path().join("full"), 8, &[]);
        assert_eq!(check_features(&mut c, true, &full, &names()).unwrap(), None);
    }
}
