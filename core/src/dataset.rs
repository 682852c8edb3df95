//! Dataset folders (DESIGN §4):
//!
//! ```text
//! DATASET/
//!   dataset.toml                 name, feature dimension, provenance, splits
//!   scenes/<scene>.safetensors   one scene file per scene (see crate::scene_file)
//!   gt/<scene>.txt               optional ground truth, read by evaluation only
//! ```
//!
//! A dataset.toml looks like
//!
//! ```toml
//! name = "scannet-val"
//! feature_dim = 384
//! provenance = "foundobj prepare scannet …"
//! without_features = ["scene0011_01"]
//!
//! [splits]
//! train = ["scene0000_00"]
//! val = ["scene0011_00", "scene0011_01"]
//! ```
//!
//! Scene names are file stems: ASCII letters, digits, `_`, `-` and `.`, not starting with `.`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::atomic::write_atomic;
use crate::scene::Scene;
use crate::scene_file;
use crate::{Error, Result};

/// The manifest's file name inside a dataset folder.
pub const MANIFEST_FILE: &str = "dataset.toml";

/// The contents of `dataset.toml`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DatasetManifest {
    /// Dataset name.
    pub name: String,
    /// Dimension of every scene's `sp_feature`; 0 = no semantic features in this dataset.
    pub feature_dim: usize,
    /// How the dataset was made, e.g. the command line.
    #[serde(default)]
    pub provenance: String,
    /// Named scene lists ("train", "val", …). A scene may appear in several splits.
    #[serde(default)]
    pub splits: BTreeMap<String, Vec<String>>,
    /// Scenes that have no `sp_feature` although `feature_dim > 0`; the semantic reward refuses
    /// them.
    #[serde(default)]
    pub without_features: Vec<String>,
    /// The scan simulator's version, for a dataset `foundobj synth scenes --fidelity scan`
    /// made (its frames are in that version's format).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub synth_generator: Option<String>,
}

/// An open dataset folder: its root and its manifest.
#[derive(Debug, Clone)]
pub struct Dataset {
    root: PathBuf,
    manifest: DatasetManifest,
}

impl Dataset {
    /// Creates a dataset at `root` (created if needed, with `scenes/`) and writes its
    /// `dataset.toml` atomically. Refuses a folder that already holds a `dataset.toml`.
    pub fn create(root: &Path, manifest: DatasetManifest) -> Result<Dataset> {
        let manifest_path = root.join(MANIFEST_FILE);
        check_manifest(&manifest, &manifest_path)?;
        if manifest_path.exists() {
            return Err(Error::invalid(format!(
                "{}: a dataset already exists here (open it instead)",
                manifest_path.display()
            )));
        }
        let scenes = root.join("scenes");
        std::fs::create_dir_all(&scenes).map_err(|e| Error::io(&scenes, e))?;
        let dataset = Dataset {
            root: root.to_path_buf(),
            manifest,
        };
        dataset.save_manifest()?;
        Ok(dataset)
    }

    /// Opens the dataset at `root`: parses and checks `dataset.toml` (errors name it and the
    /// field), and checks that the scene file of every scene listed in a split exists.
    pub fn open(root: &Path) -> Result<Dataset> {
        let manifest_path = root.join(MANIFEST_FILE);
        let text =
            std::fs::read_to_string(&manifest_path).map_err(|e| Error::io(&manifest_path, e))?;
        let manifest: DatasetManifest = toml::from_str(&text)
            .map_err(|e| Error::format(&manifest_path, format!("invalid dataset manifest: {e}")))?;
        check_manifest(&manifest, &manifest_path)?;
        let dataset = Dataset {
            root: root.to_path_buf(),
            manifest,
        };
        for (split, scenes) in &dataset.manifest.splits {
            for scene in scenes {
                let path = dataset.scene_path(scene);
                if !path.is_file() {
                    return Err(Error::format(
                        &manifest_path,
                        format!(
                            "splits.{split} lists scene {scene:?}, but its file {} does not exist",
                            path.display()
                        ),
                    ));
                }
            }
        }
        Ok(dataset)
    }

    /// The dataset folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The manifest.
    pub fn manifest(&self) -> &DatasetManifest {
        &self.manifest
    }

    /// The manifest, for changing it (the feature dimension after a feature projection, for
    /// example); takes effect on disk with [`Dataset::save_manifest`], which checks it.
    pub fn manifest_mut(&mut self) -> &mut DatasetManifest {
        &mut self.manifest
    }

    /// Every scene of every split, sorted, without duplicates.
    pub fn scene_names(&self) -> Vec<String> {
        let mut names: Vec<String> = self.manifest.splits.values().flatten().cloned().collect();
        names.sort();
        names.dedup();
        names
    }

    /// The scenes of split `name`; an unknown split is an [`Error::InvalidArgument`] naming the
    /// known ones.
    pub fn split(&self, name: &str) -> Result<&[String]> {
        self.manifest
            .splits
            .get(name)
            .map(Vec::as_slice)
            .ok_or_else(|| {
                let known: Vec<&str> = self.manifest.splits.keys().map(String::as_str).collect();
                Error::invalid(format!(
                    "dataset {:?} has no split {name:?} (its splits: {})",
                    self.manifest.name,
                    if known.is_empty() {
                        "none".to_string()
                    } else {
                        known.join(", ")
                    }
                ))
            })
    }

    /// The scene file of `scene`: `scenes/<scene>.safetensors` under the root.
    pub fn scene_path(&self, scene: &str) -> PathBuf {
        self.root
            .join("scenes")
            .join(format!("{scene}.safetensors"))
    }

    /// Whether `scene` has semantic features: the dataset has a feature dimension and the
    /// scene is not listed in `without_features`.
    pub fn has_features(&self, scene: &str) -> bool {
        self.manifest.feature_dim > 0 && !self.manifest.without_features.iter().any(|s| s == scene)
    }

    /// The scenes of `names` without semantic features ([`Dataset::has_features`] false), in
    /// order: what a preflight names when the reward rule needs the features.
    pub fn without_features<'a>(&self, names: &'a [String]) -> Vec<&'a str> {
        names
            .iter()
            .filter(|s| !self.has_features(s))
            .map(String::as_str)
            .collect()
    }

    /// Loads `scene` with [`scene_file::read_scene`] and checks it against the manifest: the
    /// scene must be listed in a split, its file's name must match, and its feature dimension
    /// must be `feature_dim` (no features at all when [`Dataset::has_features`] is false).
    pub fn load_scene(&self, scene: &str) -> Result<Scene> {
        if !self.manifest.splits.values().flatten().any(|s| s == scene) {
            return Err(Error::invalid(format!(
                "dataset {:?} ({}) has no scene {scene:?} in any split",
                self.manifest.name,
                self.root.display()
            )));
        }
        let path = self.scene_path(scene);
        let loaded = scene_file::read_scene(&path)?;
        if loaded.name != scene {
            return Err(Error::array(
                &path,
                "__metadata__",
                format!("scene name {:?}, expected {scene:?}", loaded.name),
            ));
        }
        self.check_features(&loaded, &path)?;
        Ok(loaded)
    }

    /// Loads every scene of `names` with [`Dataset::load_scene`] (the preflight of a command
    /// that will read them all): an [`Error::InvalidArgument`] naming every scene that does not
    /// load and why, so that a run does not fail on its seventh scene after minutes of work.
    pub fn validate_scenes(&self, names: &[String]) -> Result<()> {
        let failures: Vec<String> = names
            .iter()
            .filter_map(|name| {
                self.load_scene(name)
                    .err()
                    .map(|e| format!("scene {name}: {e}"))
            })
            .collect();
        if failures.is_empty() {
            return Ok(());
        }
        const SHOWN: usize = 5;
        let mut message = format!(
            "{} of {} scenes of dataset {:?} ({}) do not load: {}",
            failures.len(),
            names.len(),
            self.manifest.name,
            self.root.display(),
            failures[..failures.len().min(SHOWN)].join("; ")
        );
        if failures.len() > SHOWN {
            message.push_str(&format!("; and {} more", failures.len() - SHOWN));
        }
        Err(Error::invalid(message))
    }

    /// Writes `scene` to `scenes/<scene.name>.safetensors` after the checks of
    /// [`Dataset::load_scene`] (valid name, feature dimension). The scene is not added to a
    /// split: see [`Dataset::add_to_split`].
    pub fn write_scene(&self, scene: &Scene) -> Result<()> {
        check_scene_name(&scene.name)
            .map_err(|problem| Error::invalid(format!("scene name {:?}: {problem}", scene.name)))?;
        let path = self.scene_path(&scene.name);
        self.check_features(scene, &path)?;
        let dir = self.root.join("scenes");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        scene_file::write_scene(&path, scene)
    }

    /// Adds `scene` to split `split` (created when new), unless it is already there. Takes
    /// effect on disk with [`Dataset::save_manifest`], which also checks the name.
    pub fn add_to_split(&mut self, split: &str, scene: &str) {
        let list = self.manifest.splits.entry(split.to_string()).or_default();
        if !list.iter().any(|s| s == scene) {
            list.push(scene.to_string());
        }
    }

    /// Lists `scene` in `without_features` (a scene with no `sp_feature` in a dataset that has
    /// features), unless it is already there. Takes effect on disk with
    /// [`Dataset::save_manifest`].
    pub fn mark_without_features(&mut self, scene: &str) {
        if !self.manifest.without_features.iter().any(|s| s == scene) {
            self.manifest.without_features.push(scene.to_string());
        }
    }

    /// Checks the manifest and writes `dataset.toml` atomically.
    pub fn save_manifest(&self) -> Result<()> {
        let path = self.root.join(MANIFEST_FILE);
        check_manifest(&self.manifest, &path)?;
        let text = toml::to_string(&self.manifest)
            .map_err(|e| Error::format(&path, format!("cannot encode the manifest: {e}")))?;
        write_atomic(&path, |w| w.write_all(text.as_bytes()))
    }

    /// The ground-truth file `gt/<scene>.txt`, when it exists (for evaluation only).
    pub fn gt_path(&self, scene: &str) -> Option<PathBuf> {
        let path = self.root.join("gt").join(format!("{scene}.txt"));
        path.is_file().then_some(path)
    }

    /// The GT values of `scene` from `gt/<scene>.txt` (for evaluation only), `None` when the
    /// dataset has none for it. Errors when the file does not hold one value per point of a
    /// scene of `points` points.
    pub fn read_gt(&self, scene: &str, points: usize) -> Result<Option<Vec<u32>>> {
        let Some(path) = self.gt_path(scene) else {
            return Ok(None);
        };
        let values = crate::gt::read_gt(&path)?;
        if values.len() != points {
            return Err(Error::format(
                &path,
                format!("{} values for a scene of {points} points", values.len()),
            ));
        }
        Ok(Some(values))
    }

    /// Writes the ScanNet benchmark GT of `scene` (one value per vertex) to `gt/<scene>.txt`,
    /// creating `gt/` when needed. Only importers call this; nothing that trains reads it.
    pub fn write_gt(&self, scene: &str, values: &[u32]) -> Result<()> {
        check_scene_name(scene)
            .map_err(|problem| Error::invalid(format!("scene name {scene:?}: {problem}")))?;
        let dir = self.root.join("gt");
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        crate::gt::write_gt(&dir.join(format!("{scene}.txt")), values)
    }

    fn check_features(&self, scene: &Scene, path: &Path) -> Result<()> {
        let dim = self.manifest.feature_dim;
        match (&scene.sp_feature, self.has_features(&scene.name)) {
            (Some(f), true) if f.dim == dim => Ok(()),
            (None, false) => Ok(()),
            (Some(f), true) => Err(Error::array(
                path,
                "sp_feature",
                format!(
                    "feature dimension {}, dataset.toml says feature_dim = {dim}",
                    f.dim
                ),
            )),
            (None, true) => Err(Error::array(
                path,
                "sp_feature",
                format!(
                    "missing, but dataset.toml has feature_dim = {dim} and does not list the \
                     scene in without_features"
                ),
            )),
            (Some(f), false) => Err(Error::array(
                path,
                "sp_feature",
                if dim == 0 {
                    format!(
                        "present (dimension {}), but dataset.toml has feature_dim = 0",
                        f.dim
                    )
                } else {
                    format!(
                        "present (dimension {}), but dataset.toml lists the scene in \
                         without_features",
                        f.dim
                    )
                },
            )),
        }
    }
}

/// Why `name` cannot be a scene name, if it cannot: a scene name is one file name under
/// `scenes/` (ASCII letters, digits, `_`, `-`, `.`, not starting with `.`), so it can hold no
/// path separator, no `..` component, no absolute path and no NUL. Servers check ids from
/// requests with it before they go near the file system.
pub fn check_scene_name(name: &str) -> std::result::Result<(), String> {
    if name.is_empty() {
        return Err("empty".into());
    }
    if name.starts_with('.') {
        return Err("starts with '.'".into());
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.')))
    {
        return Err(format!(
            "character {c:?} is not allowed (ASCII letters, digits, '_', '-', '.')"
        ));
    }
    Ok(())
}

/// Checks a manifest's fields; errors name `path` (dataset.toml) and the field.
fn check_manifest(m: &DatasetManifest, path: &Path) -> Result<()> {
    let bad = |field: &str, problem: String| {
        Err(Error::format(path, format!("field {field}: {problem}")))
    };
    if m.name.trim().is_empty() {
        return bad("name", "empty".into());
    }
    for (split, scenes) in &m.splits {
        if split.is_empty() {
            return bad("splits", "a split has an empty name".into());
        }
        let mut seen = std::collections::HashSet::new();
        for scene in scenes {
            if let Err(problem) = check_scene_name(scene) {
                return bad(
                    &format!("splits.{split}"),
                    format!("scene {scene:?}: {problem}"),
                );
            }
            if !seen.insert(scene.as_str()) {
                return bad(
                    &format!("splits.{split}"),
                    format!("scene {scene:?} listed twice"),
                );
            }
        }
    }
    for scene in &m.without_features {
        if let Err(problem) = check_scene_name(scene) {
            return bad("without_features", format!("scene {scene:?}: {problem}"));
        }
    }
    Ok(())
}
