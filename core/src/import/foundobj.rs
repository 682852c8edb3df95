//! FoundObj's processed layout (REFERENCE §1.1–1.4):
//!
//! ```text
//! ROOT/processed_aligns/{train,validation,test}/SSSS_ss.npy    float32 [N, 12] (test: [N, 10])
//! ROOT/superpoints/sceneSSSS_ss_sp.npy                        int [N], ids 0..K-1
//! ROOT/superpoint_neighbors/SSSS_ss.npz                       custom binary (not a zip), optional
//! ROOT/dinov2b14_spfeats/sceneSSSS_ss.{npy,safetensors}       float [M, C], optional; `.pth` must be
//!                                                             converted first (also looked up in
//!                                                             dinov2b14_unscene3dspfeats/)
//! ```
//! Columns of the processed array: x y z r g b nx ny nz segment semantic instance. Ground truth
//! (`semantic * 1000 + instance + 1` for instance ≥ 0) is written to `gt/` from the last two
//! columns; nothing else reads them.

use std::path::{Path, PathBuf};

use crate::csr::Csr;
use crate::dataset::Dataset;
use crate::gt::gt_value;
use crate::mesh::Mesh;
use crate::neighbours::SuperpointGraphs;
use crate::npy::{read_f32, read_i64};
use crate::prepare::{PrepareConfig, features_for, prepare_scene_with};
use crate::scene::Features;
use crate::{Error, Result};

/// Folder names of FoundObj's splits and the dataset splits they become.
const SPLITS: [(&str, &str); 3] = [("train", "train"), ("validation", "val"), ("test", "test")];
/// Folders that may hold the converted DINOv2 superpoint features.
const FEATURE_DIRS: [&str; 2] = ["dinov2b14_spfeats", "dinov2b14_unscene3dspfeats"];

/// One scene of the layout.
#[derive(Debug, Clone)]
pub struct LayoutScene {
    /// `sceneSSSS_ss`.
    pub name: String,
    /// Dataset split (`train`, `val`, `test`).
    pub split: &'static str,
    /// The processed `[N, 12]` array.
    pub points: PathBuf,
}

/// Lists the scenes of a FoundObj data root, sorted by split then name.
pub fn list_scenes(root: &Path) -> Result<Vec<LayoutScene>> {
    let base = root.join("processed_aligns");
    if !base.is_dir() {
        return Err(Error::invalid(format!(
            "{}: no processed_aligns/ folder (is this a FoundObj data root?)",
            root.display()
        )));
    }
    let mut scenes = Vec::new();
    for (folder, split) in SPLITS {
        let dir = base.join(folder);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        let mut names: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "npy"))
            .collect();
        names.sort();
        for points in names {
            let stem = points
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            scenes.push(LayoutScene {
                name: format!("scene{stem}"),
                split,
                points,
            });
        }
    }
    Ok(scenes)
}

/// Parses FoundObj's superpoint neighbour binary: contact lists (section 1) and the dense
/// `M × M` distance adjacency (section 2), both indexed by raw superpoint id.
pub fn read_neighbour_binary(path: &Path) -> Result<SuperpointGraphs> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_neighbour_binary(&bytes, path)
}

/// [`read_neighbour_binary`] on the bytes of a file; `path` names it in errors.
pub fn parse_neighbour_binary(bytes: &[u8], path: &Path) -> Result<SuperpointGraphs> {
    let mut at = 0usize;
    let mut next = |what: &str| -> Result<u32> {
        let chunk = bytes.get(at..at + 4).ok_or_else(|| {
            Error::format(path, format!("truncated at byte {at} while reading {what}"))
        })?;
        at += 4;
        Ok(u32::from_le_bytes(chunk.try_into().expect("4 bytes")))
    };
    let count = next("the superpoint count")? as usize;
    // Each list takes at least 8 bytes: never reserve more than the file can hold (the count
    // is the file's word, up to 2³² − 1).
    let mut lists: Vec<(u32, Vec<u32>)> = Vec::with_capacity(count.min(bytes.len() / 8));
    for i in 0..count {
        let sp = next("a superpoint id")?;
        let n = next("a neighbour count")? as usize;
        if n > bytes.len() / 4 {
            return Err(Error::format(
                path,
                format!("list {i} claims {n} neighbours"),
            ));
        }
        let ids = (0..n)
            .map(|_| next("a neighbour id"))
            .collect::<Result<Vec<_>>>()?;
        lists.push((sp, ids));
    }
    let m = next("the adjacency size M")? as usize;
    let dense = bytes.get(at..at + m * m).ok_or_else(|| {
        Error::format(
            path,
            format!(
                "adjacency of {m}×{m} bytes is truncated ({} bytes left)",
                bytes.len() - at
            ),
        )
    })?;
    if at + m * m != bytes.len() {
        return Err(Error::format(
            path,
            format!(
                "{} trailing bytes after the adjacency",
                bytes.len() - at - m * m
            ),
        ));
    }
    let mut contact = vec![Vec::new(); m];
    for (sp, ids) in lists {
        if sp as usize >= m || ids.iter().any(|&j| j as usize >= m) {
            return Err(Error::format(
                path,
                format!("neighbour list of superpoint {sp} has ids beyond M = {m}"),
            ));
        }
        contact[sp as usize] = ids;
    }
    let adjacency: Vec<Vec<u32>> = (0..m)
        .map(|i| {
            (0..m as u32)
                .filter(|&j| j as usize != i && dense[i * m + j as usize] != 0)
                .collect()
        })
        .collect();
    Ok(SuperpointGraphs {
        neighbours: Csr::from_rows(&contact),
        adjacency: Csr::from_rows(&adjacency),
    })
}

fn feature_file(root: &Path, name: &str) -> Option<PathBuf> {
    FEATURE_DIRS
        .iter()
        .flat_map(|d| ["npy", "safetensors"].map(|ext| root.join(d).join(format!("{name}.{ext}"))))
        .find(|p| p.is_file())
}

/// Reads a `[M, C]` feature matrix from `.npy` or from a `.safetensors` file's only tensor.
pub fn read_feature_matrix(path: &Path) -> Result<Features> {
    if path.extension().is_some_and(|x| x == "safetensors") {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        return parse_feature_safetensors(&bytes, path);
    }
    let a = read_f32(path)?;
    let [rows, dim] = *a.shape.as_slice() else {
        return Err(Error::array(
            path,
            "features",
            format!("shape {:?}, expected [M, C]", a.shape),
        ));
    };
    Features::new(rows, dim, a.data)
}

/// The `[M, C]` feature matrix of a `.safetensors` file's only tensor, from the file's bytes;
/// `path` names it in errors.
pub fn parse_feature_safetensors(bytes: &[u8], path: &Path) -> Result<Features> {
    let st = safetensors::SafeTensors::deserialize(bytes)
        .map_err(|e| Error::format(path, format!("not a safetensors file: {e}")))?;
    let names = st.names();
    let [name] = names.as_slice() else {
        return Err(Error::format(
            path,
            format!("expected exactly one tensor, found {}", names.len()),
        ));
    };
    let t = st
        .tensor(name)
        .map_err(|e| Error::format(path, e.to_string()))?;
    let [rows, dim] = *t.shape() else {
        return Err(Error::array(
            path,
            name,
            format!("shape {:?}, expected [M, C]", t.shape()),
        ));
    };
    if t.dtype() != safetensors::Dtype::F32 {
        return Err(Error::array(
            path,
            name,
            format!("dtype {:?}, expected F32", t.dtype()),
        ));
    }
    let data = t
        .data()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
        .collect();
    Features::new(rows, dim, data)
}

/// Imports one scene of the layout into `dataset`; returns whether it has features.
pub fn import_scene(
    dataset: &mut Dataset,
    root: &Path,
    scene: &LayoutScene,
    config: &PrepareConfig,
) -> Result<bool> {
    let a = read_f32(&scene.points)?;
    let [n, cols] = *a.shape.as_slice() else {
        return Err(Error::array(
            &scene.points,
            "points",
            format!("shape {:?}, expected [N, 12]", a.shape),
        ));
    };
    if cols < 9 {
        return Err(Error::array(
            &scene.points,
            "points",
            format!("{cols} columns, expected 12 (or 10 for test)"),
        ));
    }
    let row = |i: usize| &a.data[i * cols..(i + 1) * cols];
    let colour = |v: f32| v.round().clamp(0.0, 255.0) as u8;
    let mesh = Mesh {
        vertices: (0..n).map(|i| [row(i)[0], row(i)[1], row(i)[2]]).collect(),
        colors: Some(
            (0..n)
                .map(|i| [colour(row(i)[3]), colour(row(i)[4]), colour(row(i)[5])])
                .collect(),
        ),
        alpha: None,
        normals: Some((0..n).map(|i| [row(i)[6], row(i)[7], row(i)[8]]).collect()),
        faces: Vec::new(),
    };
    let sp_path = root
        .join("superpoints")
        .join(format!("{}_sp.npy", scene.name));
    let labels = if sp_path.is_file() {
        let sp = read_i64(&sp_path)?;
        if sp.data.len() != n {
            return Err(Error::array(
                &sp_path,
                "superpoints",
                format!("{} ids for {n} points", sp.data.len()),
            ));
        }
        if let Some(i) = sp.data.iter().position(|&s| s < 0 || s > u32::MAX as i64) {
            return Err(Error::array(
                &sp_path,
                "superpoints",
                format!("point {i} has id {}", sp.data[i]),
            ));
        }
        Some(sp.data.iter().map(|&s| s as u32).collect::<Vec<u32>>())
    } else {
        None
    };
    let stem = scene.name.trim_start_matches("scene");
    let nb_path = root
        .join("superpoint_neighbors")
        .join(format!("{stem}.npz"));
    let graphs = match (&labels, nb_path.is_file()) {
        (Some(_), true) => Some(read_neighbour_binary(&nb_path)?),
        _ => None,
    };
    let prepared = prepare_scene_with(
        &scene.name,
        &mesh,
        labels.as_deref(),
        graphs.as_ref(),
        config,
    )?;
    let mut out = prepared.scene.clone();
    let with_features = match (feature_file(root, &scene.name), &labels) {
        (Some(path), Some(_)) => {
            out.sp_feature = Some(features_for(&prepared, &read_feature_matrix(&path)?)?);
            true
        }
        _ => false,
    };
    if !with_features {
        dataset.mark_without_features(&scene.name);
    }
    dataset.write_scene(&out)?;
    if cols >= 12 {
        let gt: Vec<u32> = (0..n)
            .map(|i| {
                let (sem, inst) = (row(i)[10], row(i)[11]);
                if inst >= 0.0 && sem > 0.0 {
                    gt_value(sem as u32, inst as u32)
                } else {
                    0
                }
            })
            .collect();
        dataset.write_gt(&scene.name, &gt)?;
    }
    dataset.add_to_split(scene.split, &scene.name);
    Ok(with_features)
}

/// The feature dimension of the layout's converted DINOv2 files (0 when there are none);
/// every scene's file must agree.
pub fn feature_dim(root: &Path, scenes: &[LayoutScene]) -> Result<usize> {
    let mut dim = 0;
    for s in scenes {
        if let Some(path) = feature_file(root, &s.name) {
            let d = read_feature_matrix(&path)?.dim;
            if dim != 0 && d != dim {
                return Err(Error::array(
                    &path,
                    "features",
                    format!("{d} columns, other scenes have {dim}"),
                ));
            }
            dim = d;
        }
    }
    Ok(dim)
}
