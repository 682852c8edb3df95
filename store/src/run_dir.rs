//! The run folder (DESIGN §6): where a run keeps its config.toml, checkpoints, pseudo labels,
//! metrics, plots and evaluation.

use std::path::PathBuf;

use foundobj_core::config_file::ConfigText;
use foundobj_core::dataset::Dataset;
use serde::Deserialize;

use crate::error::{Result, StoreError};
use crate::pseudo::PseudoConfig;

/// Paths of a run folder.
#[derive(Debug, Clone)]
pub struct RunDir {
    /// The folder.
    pub root: PathBuf,
}

impl RunDir {
    /// `config.toml`.
    pub fn config(&self) -> PathBuf {
        self.root.join("config.toml")
    }
    /// `checkpoints/`.
    pub fn checkpoints(&self) -> PathBuf {
        self.root.join("checkpoints")
    }
    /// `pseudo/`.
    pub fn pseudo(&self) -> PathBuf {
        self.root.join("pseudo")
    }
    /// `metrics.csv`.
    pub fn metrics(&self) -> PathBuf {
        self.root.join("metrics.csv")
    }
    /// `plots/`.
    pub fn plots(&self) -> PathBuf {
        self.root.join("plots")
    }
    /// `eval.json`.
    pub fn eval(&self) -> PathBuf {
        self.root.join("eval.json")
    }
}

/// What a run's outputs are read with, out of its config.toml: the dataset, the split it
/// trained on and the pseudo-label store's rules. The rest of the file (the training loop's
/// and the reward's settings, read by `foundobj-training`) is not parsed here, so that
/// `export` needs no model crate.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutline {
    /// The dataset folder.
    pub dataset: PathBuf,
    /// `train.split` (empty = every scene).
    pub split: String,
    /// `train.pseudo`.
    pub pseudo: PseudoConfig,
}

#[derive(Deserialize)]
struct OutlineFile {
    dataset: Option<PathBuf>,
    #[serde(default)]
    train: OutlineTrain,
}

#[derive(Deserialize, Default)]
struct OutlineTrain {
    #[serde(default)]
    split: String,
    #[serde(default)]
    pseudo: PseudoConfig,
}

impl RunDir {
    /// The [`RunOutline`] of the run's config.toml.
    pub fn outline(&self) -> Result<RunOutline> {
        let path = self.config();
        if !path.is_file() {
            return Err(StoreError::io(
                &path,
                std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!(
                        "is {} a run written by foundobj train?",
                        self.root.display()
                    ),
                ),
            ));
        }
        let text = ConfigText::read(&path).map_err(|e| StoreError::Corrupt(e.to_string()))?;
        // `dataset` is a top-level key and `[train]` a table in every run's file; other keys
        // are left to the full reader.
        let file: OutlineFile = text
            .whole()
            .map_err(|e| StoreError::Corrupt(e.to_string()))?;
        let dataset = file.dataset.ok_or_else(|| {
            StoreError::Corrupt(format!("{}: missing field `dataset`", path.display()))
        })?;
        Ok(RunOutline {
            dataset,
            split: file.train.split,
            pseudo: file.train.pseudo,
        })
    }
}

/// The scenes a run trains on: `split`, or every scene when it is empty.
pub fn training_scenes(dataset: &Dataset, split: &str) -> Result<Vec<String>> {
    Ok(if split.is_empty() {
        dataset.scene_names()
    } else {
        dataset.split(split)?.to_vec()
    })
}
