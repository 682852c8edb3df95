//! A run's configuration, `config.toml`: the dataset, the training loop's `[train]` section
//! and the reward scoring core's `[reward]` section. One type ([`RunConfig`]) and one reader
//! ([`read`]) for every process that takes it: `foundobj train`, the learner, the reward
//! server, `export`, `segment` and `config show|check`.
//!
//! A file may leave anything out (its defaults fill in, [`ConfigFile`]); a file of bare
//! `[train]` or `[reward]` fields at top level (what `learner --config` and `reward-server
//! --config` took before there was one file) still reads, as the section its reader names.
//! The parsing itself is [`foundobj_core::config_file`]'s, which the reward server uses for
//! its `[reward]` section alone.

use std::path::{Path, PathBuf};

pub use foundobj_core::config_file::ConfigError;
use foundobj_core::config_file::ConfigText;
use foundobj_scoring::ScoringConfig;
use serde::{Deserialize, Serialize};

use crate::config::TrainConfig;
use crate::run_dir::RunDir;

/// The run's config.toml, every default filled in.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The dataset folder.
    pub dataset: PathBuf,
    /// The training loop.
    #[serde(default)]
    pub train: TrainConfig,
    /// The reward scoring core.
    #[serde(default)]
    pub reward: ScoringConfig,
}

impl RunConfig {
    /// Reads the config.toml of the run folder `run` (what `export` and `segment` start from).
    pub fn read(run: &RunDir) -> Result<Self, ConfigError> {
        let path = run.config();
        if !path.is_file() {
            return Err(ConfigError::Io {
                path: path.clone(),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!("is {} a run written by foundobj train?", run.root.display()),
                ),
            });
        }
        let file = read(&path, Section::Train)?;
        let dataset = file.dataset.clone().ok_or_else(|| ConfigError::Invalid {
            path: path.clone(),
            message: "missing field `dataset`".into(),
        })?;
        Ok(file.into_config(dataset))
    }

    /// The configuration as TOML (what a run's config.toml holds).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a run configuration encodes as TOML")
    }

    /// Checks every value (the training loop's and the scoring core's own checks).
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.train.validate().map_err(|e| e.to_string())?;
        self.reward.validate().map_err(|e| e.to_string())
    }
}

/// A configuration file as written: every part optional.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile {
    /// The dataset folder.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dataset: Option<PathBuf>,
    /// The `[train]` section.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub train: Option<TrainConfig>,
    /// The `[reward]` section.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reward: Option<ScoringConfig>,
    /// Whether the file sets `reward.rule` itself (rather than leaving it to the default).
    #[serde(skip)]
    pub sets_rule: bool,
}

impl ConfigFile {
    /// The configuration over `dataset` this file describes, defaults for what it leaves out.
    pub fn into_config(self, dataset: PathBuf) -> RunConfig {
        RunConfig {
            dataset,
            train: self.train.unwrap_or_default(),
            reward: self.reward.unwrap_or_default(),
        }
    }
}

/// Which section a file of bare fields (no `dataset`, `[train]` or `[reward]`) holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Section {
    /// `TrainConfig` fields (the learner's `--config`).
    Train,
    /// `ScoringConfig` fields (the reward server's `--config`).
    Reward,
}

/// Reads the configuration file at `path`: a run's config.toml (any of `dataset`, `[train]`,
/// `[reward]`), or bare fields of `bare`'s section.
pub fn read(path: &Path, bare: Section) -> Result<ConfigFile, ConfigError> {
    of_text(&ConfigText::read(path)?, bare)
}

/// [`read`] of a text (errors name `origin`).
pub fn parse(origin: &Path, text: &str, bare: Section) -> Result<ConfigFile, ConfigError> {
    of_text(&ConfigText::parse(origin, text.to_string())?, bare)
}

fn of_text(text: &ConfigText, bare: Section) -> Result<ConfigFile, ConfigError> {
    if text.is_sectioned() {
        let mut file: ConfigFile = text.whole()?;
        file.sets_rule = text.sets("reward", "rule", false);
        return Ok(file);
    }
    Ok(ConfigFile {
        train: text.section("train", bare == Section::Train)?,
        reward: text.section("reward", bare == Section::Reward)?,
        sets_rule: text.sets("reward", "rule", bare == Section::Reward),
        ..ConfigFile::default()
    })
}

/// [`read`], then every value checked ([`RunConfig::validate`]): what `foundobj config check`
/// runs. A file that names no dataset is checked as it is: `validate` looks at the `[train]`
/// and `[reward]` values, never at the dataset path.
pub fn check(path: &Path, bare: Section) -> Result<RunConfig, ConfigError> {
    let file = read(path, bare)?;
    let dataset = file.dataset.clone().unwrap_or_default();
    let config = file.into_config(dataset);
    config.validate().map_err(|message| ConfigError::Value {
        path: path.to_path_buf(),
        message,
    })?;
    Ok(config)
}

#[cfg(test)]
mod tests {
    use super::*;
    use foundobj_scoring::RewardRule;

    #[test]
    fn sections_bare_fields_and_the_rule_flag() {
        let f = parse(
            Path::new("t.toml"),
            "dataset = \"d\"\n[reward]\nrule = \"or\"\n",
            Section::Train,
        )
        .unwrap();
        assert_eq!(f.dataset.as_deref(), Some(Path::new("d")));
        assert!(f.sets_rule);
        assert_eq!(f.reward.unwrap().rule, RewardRule::Or);
        let f = parse(Path::new("t.toml"), "[train]\nseed = 3\n", Section::Reward).unwrap();
        assert!(!f.sets_rule);
        assert_eq!(f.train.unwrap().seed, 3);
        let f = parse(Path::new("t.toml"), "seed = 4\n", Section::Train).unwrap();
        assert_eq!(f.train.unwrap().seed, 4);
        let f = parse(Path::new("t.toml"), "rule = \"and\"\n", Section::Reward).unwrap();
        assert!(f.sets_rule);
        assert_eq!(f.reward.unwrap().rule, RewardRule::And);
        let c = parse(Path::new("t.toml"), "", Section::Train)
            .unwrap()
            .into_config(PathBuf::from("x"));
        assert_eq!(
            c.reward.rule,
            RewardRule::Or,
            "the reference's rule by default"
        );
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let e = parse(Path::new("t.toml"), "[train]\nsede = 3\n", Section::Train)
            .unwrap_err()
            .to_string();
        assert!(e.contains("sede"), "{e}");
        let e = parse(Path::new("t.toml"), "bogus = 1\n", Section::Reward)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
        // A partial cut-cost section keeps the other defaults; a typo in it is named.
        let f = parse(
            Path::new("t.toml"),
            "[reward.cut_cost]\nbank_size = 10\n",
            Section::Train,
        )
        .unwrap();
        let cut = f.reward.unwrap().cut_cost;
        assert_eq!(cut.bank_size, 10);
        assert_eq!(cut.default_threshold, 0.5);
        let e = parse(
            Path::new("t.toml"),
            "[reward.cut_cost]\nbank_sise = 10\n",
            Section::Train,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("bank_sise"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("c.toml");
        std::fs::write(&path, "[train]\nscenes_per_batch = 0\n").unwrap();
        let e = check(&path, Section::Train).unwrap_err().to_string();
        assert!(
            e.contains("c.toml") && e.contains("scenes_per_batch"),
            "{e}"
        );
    }
}
