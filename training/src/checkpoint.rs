//! Checkpoints: the weights of the backbone and the policies (safetensors) plus a small JSON
//! state (iteration, elapsed time, the reward banks, the pseudo-label store's agent masks),
//! committed atomically: the weights go to
//! a new file, then `state.json` (which names it) is replaced, then older weight files are
//! removed. A kill at any moment leaves a `state.json` whose weight file exists.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::nn::VarStore;

use crate::error::{Result, TrainingError};
use crate::pseudo::PseudoMask;
use foundobj_core::atomic::{replace_atomic, write_atomic_bytes};

/// What `state.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    /// Iterations completed.
    pub iteration: u64,
    /// Training time so far, seconds.
    pub elapsed_s: f64,
    /// The weight file, relative to the checkpoint folder.
    pub weights: String,
    /// The reward scorer's banks (opaque JSON), when it keeps any.
    pub banks: Option<String>,
    /// The pseudo-label store's agent masks per scene at this iteration, so that a resumed
    /// run drops the masks of the iterations it redoes (absent in older checkpoints).
    #[serde(default)]
    pub pseudo: Option<BTreeMap<String, Vec<PseudoMask>>>,
}

/// The checkpoint folder of a run.
#[derive(Debug, Clone)]
pub struct Checkpoints {
    dir: PathBuf,
}

impl Checkpoints {
    /// `dir` (created if needed).
    pub fn new(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| TrainingError::io(dir, e))?;
        Ok(Checkpoints {
            dir: dir.to_path_buf(),
        })
    }

    /// Saves `vars` and commits `state` (whose `weights` field is filled in here).
    pub fn save(&self, vars: &VarStore, mut state: CheckpointState) -> Result<()> {
        let name = format!("weights-{:08}.safetensors", state.iteration);
        let path = self.dir.join(&name);
        replace_atomic(&path, |tmp| -> Result<()> { Ok(vars.save(tmp)?) })?;
        // Crash-safety tests kill the process here: new weights, old state.json.
        fail::fail_point!("checkpoint-weights-written", |_| std::process::abort());
        state.weights = name.clone();
        let text = serde_json::to_string_pretty(&state)
            .map_err(|e| TrainingError::Encode(format!("cannot encode checkpoint state: {e}")))?;
        write_atomic_bytes(&self.dir.join("state.json"), text.as_bytes())?;
        let entries = std::fs::read_dir(&self.dir).map_err(|e| TrainingError::io(&self.dir, e))?;
        for entry in entries.flatten() {
            let file = entry.file_name().to_string_lossy().to_string();
            if file.starts_with("weights-") && file != name {
                let _ = std::fs::remove_file(entry.path());
            }
        }
        Ok(())
    }

    /// The committed state, if any.
    pub fn state(&self) -> Result<Option<CheckpointState>> {
        let path = self.dir.join("state.json");
        if !path.is_file() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path).map_err(|e| TrainingError::io(&path, e))?;
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| TrainingError::Corrupt(format!("{}: {e}", path.display())))
    }

    /// Loads the committed weights into `vars` and returns the state.
    pub fn load(&self, vars: &mut VarStore) -> Result<CheckpointState> {
        let state = self.state()?.ok_or_else(|| {
            TrainingError::MissingCheckpoint(format!(
                "{}: no checkpoint to resume from",
                self.dir.display()
            ))
        })?;
        vars.load(self.dir.join(&state.weights))?;
        Ok(state)
    }
}
