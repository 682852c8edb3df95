//! Checkpoints: the weights of the backbone and the policies and the optimiser's moments
//! (safetensors) plus a small JSON state (iteration, elapsed time, the reward banks, the
//! pseudo-label store's agent masks, the iterations already planned), committed atomically:
//! the weights and the moments go to new files, then `state.json` (which names them) is
//! replaced, then the files it no longer names are removed. A kill at any moment leaves a
//! `state.json` whose files exist.
//!
//! With a policy lag, the iterations after the checkpoint's were planned (and rolled out)
//! before its update, with older weights and older banks: [`PendingPlan`] keeps what a resumed
//! run needs to plan them again exactly as they were, so that it continues the run it
//! interrupted bit for bit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::nn::VarStore;

use crate::error::{Result, TrainingError};
use crate::pseudo::PseudoMask;
use foundobj_core::atomic::{replace_atomic, write_atomic_bytes};
use foundobj_models::optim::AdamW;
use foundobj_scoring::SceneBank;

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
    /// The optimiser's state file, relative to the checkpoint folder (absent in older
    /// checkpoints: a resume from one starts with fresh moments).
    #[serde(default)]
    pub optimizer: Option<String>,
    /// The iterations planned before this checkpoint's update and not yet optimised.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pending: Vec<PendingPlan>,
}

/// An iteration that was planned, but not optimised, when a checkpoint was taken: what
/// planning it again needs besides its seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PendingPlan {
    /// The iteration.
    pub iteration: u64,
    /// The policy version it was planned (and rolled out) with.
    pub policy_version: u64,
    /// The weights of that version, relative to the checkpoint folder.
    pub weights: String,
    /// Each task's bank as the pseudo-label store gave it then.
    pub banks: Vec<Option<SceneBank>>,
}

/// The weight file of policy version (= iteration) `version`.
pub fn weights_file(version: u64) -> String {
    format!("weights-{version:08}.safetensors")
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

    /// The path of `file` in the checkpoint folder.
    pub fn path(&self, file: &str) -> PathBuf {
        self.dir.join(file)
    }

    /// Saves `vars` and `optimiser` and commits `state` (whose `weights` and `optimizer`
    /// fields are filled in here). `pending` gives the weights of each of `state.pending`'s
    /// versions (written unless their file exists).
    pub fn save(
        &self,
        vars: &VarStore,
        optimiser: &AdamW,
        pending: &[(u64, &[u8])],
        mut state: CheckpointState,
    ) -> Result<()> {
        for (version, bytes) in pending {
            let path = self.dir.join(weights_file(*version));
            if !path.is_file() {
                write_atomic_bytes(&path, bytes)?;
            }
        }
        let name = weights_file(state.iteration);
        let path = self.dir.join(&name);
        replace_atomic(&path, |tmp| -> Result<()> { Ok(vars.save(tmp)?) })?;
        let opt_name = format!("optimizer-{:08}.safetensors", state.iteration);
        replace_atomic(&self.dir.join(&opt_name), |tmp| -> Result<()> {
            optimiser
                .save(tmp)
                .map_err(|e| TrainingError::Encode(format!("saving the optimiser: {e}")))
        })?;
        // Crash-safety tests kill the process here: new weights, old state.json.
        fail::fail_point!("checkpoint-weights-written", |_| std::process::abort());
        state.weights = name.clone();
        state.optimizer = Some(opt_name.clone());
        let text = serde_json::to_string_pretty(&state)
            .map_err(|e| TrainingError::Encode(format!("cannot encode checkpoint state: {e}")))?;
        write_atomic_bytes(&self.dir.join("state.json"), text.as_bytes())?;
        let mut keep: Vec<&str> = vec![&name, &opt_name];
        keep.extend(state.pending.iter().map(|p| p.weights.as_str()));
        let entries = std::fs::read_dir(&self.dir).map_err(|e| TrainingError::io(&self.dir, e))?;
        for entry in entries.flatten() {
            let file = entry.file_name().to_string_lossy().to_string();
            if (file.starts_with("weights-") || file.starts_with("optimizer-"))
                && !keep.contains(&file.as_str())
            {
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
