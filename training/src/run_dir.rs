//! The run folder (DESIGN §6): where a run keeps its config.toml, checkpoints, pseudo labels,
//! metrics, plots and evaluation.

use std::path::PathBuf;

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
