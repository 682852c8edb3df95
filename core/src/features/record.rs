//! The record of one scene's projection, `DATASET/features/<scene>.json`, written after the
//! scene file. It says which extractor made the scene's `sp_feature` (so a rerun with the same
//! extractor skips the scene: the command is resumable per scene), and flags the superpoints
//! that no frame observed: their `sp_feature` rows are zero, as in FoundObj, and
//! `unobserved_superpoints` lists their ids. A scene in which no point was observed at all
//! gets no `sp_feature` and is listed in `dataset.toml`'s `without_features`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::atomic::write_atomic;
use crate::{Error, Result};

/// What a projection did to one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProjectionRecord {
    /// The extractor and its settings (as `Extractor::describe` spells them).
    pub extractor: String,
    /// Feature dimension written.
    pub feature_dim: usize,
    /// Frames found for the scene.
    pub frames: usize,
    /// Frames skipped because ScanNet marked their pose invalid.
    pub frames_invalid_pose: usize,
    /// Frames in which at least one point was visible.
    pub frames_used: usize,
    /// Points in the scene.
    pub points: usize,
    /// Points visible in at least one frame.
    pub points_observed: usize,
    /// Superpoints in the scene.
    pub superpoints: usize,
    /// Ids of the superpoints with no observed point (their feature rows are zero).
    pub unobserved_superpoints: Vec<u32>,
}

/// `DATASET/features/<scene>.json`.
pub fn record_path(dataset_root: &Path, scene: &str) -> PathBuf {
    dataset_root.join("features").join(format!("{scene}.json"))
}

/// Reads the record of `scene`, `Ok(None)` when there is none.
pub fn read_record(dataset_root: &Path, scene: &str) -> Result<Option<ProjectionRecord>> {
    let path = record_path(dataset_root, scene);
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| Error::format(&path, format!("invalid projection record: {e}")))
}

/// Writes the record of `scene` atomically.
pub fn write_record(dataset_root: &Path, scene: &str, record: &ProjectionRecord) -> Result<()> {
    let path = record_path(dataset_root, scene);
    let dir = dataset_root.join("features");
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let text = serde_json::to_string_pretty(record)
        .map_err(|e| Error::format(&path, format!("cannot encode the record: {e}")))?;
    write_atomic(&path, |w| w.write_all(text.as_bytes()))
}
