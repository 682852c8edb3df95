//! Importers: ScanNet scan folders, FoundObj's processed layout, plain PLY files, and the
//! built-in synthetic rooms. Each turns its input into prepared scenes of a [`crate::dataset`]
//! folder, keeping the input's vertex order and count so that predictions can be exported per
//! original vertex. Ground truth, when an input has it, goes to `gt/` and nowhere else.

pub mod foundobj;
pub mod plain;
pub mod scannet;
pub mod synthetic;

use std::path::Path;

use crate::dataset::{Dataset, DatasetManifest};
use crate::{Error, Result};

/// Opens the dataset at `root`, or creates it (named after the folder) when it does not exist.
/// `feature_dim` is the semantic feature dimension of the scenes about to be added (0: none);
/// a new dataset takes it; an existing one must have the same dimension when features come.
pub fn open_or_create(root: &Path, feature_dim: usize, provenance: &str) -> Result<Dataset> {
    if root.join("dataset.toml").is_file() {
        let dataset = Dataset::open(root)?;
        let have = dataset.manifest().feature_dim;
        if feature_dim > 0 && have != feature_dim {
            return Err(Error::invalid(format!(
                "{}: dataset has {have}-d features, the imported scenes {feature_dim}-d",
                root.display()
            )));
        }
        Ok(dataset)
    } else {
        let name = root
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "dataset".into());
        Dataset::create(
            root,
            DatasetManifest {
                name,
                feature_dim,
                provenance: provenance.to_string(),
                splits: Default::default(),
                without_features: Vec::new(),
                synth_generator: None,
            },
        )
    }
}
