//! Plain PLY meshes or point clouds: everything is computed, there are no semantic features
//! (the scene is listed in `without_features`) and no ground truth.

use std::path::Path;

use crate::dataset::Dataset;
use crate::ply::read_ply;
use crate::prepare::{PrepareConfig, prepare_scene};
use crate::{Error, Result};

/// Imports `ply` as scene `name` (default: the file stem) into `dataset`, in `split`.
pub fn import_ply(
    dataset: &mut Dataset,
    ply: &Path,
    name: Option<&str>,
    split: &str,
    config: &PrepareConfig,
) -> Result<String> {
    let name = match name {
        Some(n) => n.to_string(),
        None => ply
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .ok_or_else(|| {
                Error::invalid(format!(
                    "{}: cannot name a scene after this path",
                    ply.display()
                ))
            })?,
    };
    let mesh = read_ply(ply)?;
    let prepared = prepare_scene(&name, &mesh, None, config)?;
    dataset.mark_without_features(&name);
    dataset.write_scene(&prepared.scene)?;
    dataset.add_to_split(split, &name);
    dataset.save_manifest()?;
    Ok(name)
}
