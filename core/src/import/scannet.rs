//! Raw ScanNet scans: `<scene>_vh_clean_2.ply`, `<scene>_vh_clean_2.0.010000.segs.json`,
//! `<scene>.aggregation.json` (or `<scene>_vh_clean.aggregation.json`) and `<scene>.txt`
//! (its `axisAlignment` is applied when present).
//!
//! Superpoints are either ScanNet's official segments (what FoundObj evaluates with) or
//! recomputed with FoundObj's Felzenszwalb (what it trains with). Ground truth is written in
//! the benchmark encoding `nyu40 * 1000 + segGroup id + 1` when the user gives
//! `scannetv2-labels.combined.tsv` to map aggregation labels to NYU40 ids.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::dataset::Dataset;
use crate::gt::gt_value;
use crate::ply::read_ply;
use crate::prepare::{PrepareConfig, prepare_scene};
use crate::superpoints::read_segs_json;
use crate::{Error, Result};

/// Which superpoints an imported scan gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScanSuperpoints {
    /// ScanNet's `_vh_clean_2.0.010000.segs.json` segments.
    Official,
    /// Recomputed with the prepare configuration (FoundObj's Felzenszwalb by default).
    Compute,
}

/// The files of one scan folder.
#[derive(Debug, Clone)]
pub struct ScanFiles {
    /// Scene id (the folder name, e.g. `scene0000_00`).
    pub name: String,
    /// `<scene>_vh_clean_2.ply`.
    pub mesh: PathBuf,
    /// `<scene>_vh_clean_2.0.010000.segs.json`, when present.
    pub segs: Option<PathBuf>,
    /// The aggregation file, when present.
    pub aggregation: Option<PathBuf>,
    /// `<scene>.txt` (scan metadata with `axisAlignment`), when present.
    pub meta: Option<PathBuf>,
}

impl ScanFiles {
    /// Finds the files of the scan folder `dir` (named after the scene).
    pub fn locate(dir: &Path) -> Result<ScanFiles> {
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .ok_or_else(|| Error::invalid(format!("{}: not a scan folder", dir.display())))?;
        let existing = |file: String| Some(dir.join(file)).filter(|p| p.is_file());
        let mesh = existing(format!("{name}_vh_clean_2.ply")).ok_or_else(|| {
            Error::invalid(format!(
                "{}: no {name}_vh_clean_2.ply (is this a ScanNet scan folder?)",
                dir.display()
            ))
        })?;
        Ok(ScanFiles {
            mesh,
            segs: existing(format!("{name}_vh_clean_2.0.010000.segs.json")),
            aggregation: existing(format!("{name}.aggregation.json"))
                .or_else(|| existing(format!("{name}_vh_clean.aggregation.json"))),
            meta: existing(format!("{name}.txt")),
            name,
        })
    }
}

/// Reads `axisAlignment = m00 … m33` (row-major 4×4) from a scan's metadata file.
pub fn read_axis_alignment(path: &Path) -> Result<Option<[[f64; 4]; 4]>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_axis_alignment(&text, path)
}

/// [`read_axis_alignment`] on the text of a metadata file; `path` names it in errors.
pub fn parse_axis_alignment(text: &str, path: &Path) -> Result<Option<[[f64; 4]; 4]>> {
    let Some(line) = text
        .lines()
        .find(|l| l.trim_start().starts_with("axisAlignment"))
    else {
        return Ok(None);
    };
    let values: Vec<f64> = line
        .split_once('=')
        .map(|(_, v)| v)
        .unwrap_or("")
        .split_ascii_whitespace()
        .map(|t| t.parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| Error::format(path, "axisAlignment: not a list of numbers"))?;
    if values.len() != 16 {
        return Err(Error::format(
            path,
            format!("axisAlignment: {} values, expected 16", values.len()),
        ));
    }
    let mut m = [[0.0; 4]; 4];
    for (i, v) in values.into_iter().enumerate() {
        m[i / 4][i % 4] = v;
    }
    Ok(Some(m))
}

fn apply_alignment(points: &mut [[f32; 3]], m: &[[f64; 4]; 4]) {
    for p in points {
        let v = [p[0] as f64, p[1] as f64, p[2] as f64, 1.0];
        let out: [f64; 3] = std::array::from_fn(|r| (0..4).map(|c| m[r][c] * v[c]).sum());
        *p = [out[0] as f32, out[1] as f32, out[2] as f32];
    }
}

/// `raw_category → nyu40id` from ScanNet's `scannetv2-labels.combined.tsv`.
pub fn read_label_map(path: &Path) -> Result<HashMap<String, u32>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_label_map(&text, path)
}

/// [`read_label_map`] on the text of a label table; `path` names it in errors.
pub fn parse_label_map(text: &str, path: &Path) -> Result<HashMap<String, u32>> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split('\t').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| Error::format(path, format!("header has no `{name}` column")))
    };
    let (raw, nyu) = (col("raw_category")?, col("nyu40id")?);
    let mut map = HashMap::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let fields: Vec<&str> = line.split('\t').collect();
        let (Some(r), Some(n)) = (fields.get(raw), fields.get(nyu)) else {
            return Err(Error::format(
                path,
                format!("line {}: too few columns", i + 2),
            ));
        };
        let id = if n.trim().is_empty() {
            0
        } else {
            n.trim().parse().map_err(|_| {
                Error::format(
                    path,
                    format!("line {}: nyu40id {n:?} is not an integer", i + 2),
                )
            })?
        };
        map.insert(r.trim().to_string(), id);
    }
    Ok(map)
}

#[derive(Deserialize)]
struct Aggregation {
    #[serde(rename = "segGroups")]
    seg_groups: Vec<SegGroup>,
}

#[derive(Deserialize)]
struct SegGroup {
    id: u32,
    label: String,
    segments: Vec<u32>,
}

/// Benchmark GT per vertex from the aggregation file, the segment ids and the label map.
/// Labels missing from the map are unannotated (0), as in ScanNet's own export.
pub fn scan_gt(
    aggregation: &Path,
    seg_indices: &[u32],
    labels: &HashMap<String, u32>,
) -> Result<Vec<u32>> {
    let text = std::fs::read_to_string(aggregation).map_err(|e| Error::io(aggregation, e))?;
    parse_scan_gt(&text, aggregation, seg_indices, labels)
}

/// [`scan_gt`] on the text of an aggregation file; `aggregation` names it in errors.
pub fn parse_scan_gt(
    text: &str,
    aggregation: &Path,
    seg_indices: &[u32],
    labels: &HashMap<String, u32>,
) -> Result<Vec<u32>> {
    let agg: Aggregation = serde_json::from_str(text)
        .map_err(|e| Error::format(aggregation, format!("aggregation JSON: {e}")))?;
    let mut group_of_segment: HashMap<u32, (u32, u32)> = HashMap::new();
    for g in &agg.seg_groups {
        let nyu = labels.get(g.label.as_str()).copied().unwrap_or(0);
        for &s in &g.segments {
            group_of_segment.insert(s, (nyu, g.id));
        }
    }
    Ok(seg_indices
        .iter()
        .map(|s| match group_of_segment.get(s) {
            Some(&(nyu, id)) if nyu > 0 => gt_value(nyu, id),
            _ => 0,
        })
        .collect())
}

/// Imports one scan folder into `dataset` (split `split`); writes `gt/<scene>.txt` when the
/// scan has an aggregation file and `labels` is given. Returns the scene name.
pub fn import_scan(
    dataset: &mut Dataset,
    dir: &Path,
    split: &str,
    superpoints: ScanSuperpoints,
    labels: Option<&HashMap<String, u32>>,
    config: &PrepareConfig,
) -> Result<String> {
    let files = ScanFiles::locate(dir)?;
    let mut mesh = read_ply(&files.mesh)?;
    if let Some(meta) = &files.meta
        && let Some(m) = read_axis_alignment(meta)?
    {
        apply_alignment(&mut mesh.vertices, &m);
        // Normals follow the aligned faces; stored ones would be in the old frame.
        mesh.normals = None;
    }
    let segs = match &files.segs {
        Some(path) => {
            let segs = read_segs_json(path)?;
            if segs.len() != mesh.len() {
                return Err(Error::format(
                    path,
                    format!(
                        "{} segIndices for a mesh of {} vertices",
                        segs.len(),
                        mesh.len()
                    ),
                ));
            }
            Some(segs)
        }
        None => None,
    };
    let given = match superpoints {
        ScanSuperpoints::Official => Some(segs.as_deref().ok_or_else(|| {
            Error::invalid(format!(
                "{}: official superpoints asked for, but {}_vh_clean_2.0.010000.segs.json is missing",
                dir.display(),
                files.name
            ))
        })?),
        ScanSuperpoints::Compute => None,
    };
    let prepared = prepare_scene(&files.name, &mesh, given, config)?;
    dataset.mark_without_features(&files.name);
    dataset.write_scene(&prepared.scene)?;
    if let (Some(agg), Some(labels), Some(segs)) = (&files.aggregation, labels, &segs) {
        let gt = scan_gt(agg, segs, labels)?;
        dataset.write_gt(&files.name, &gt)?;
    }
    dataset.add_to_split(split, &files.name);
    dataset.save_manifest()?;
    Ok(files.name)
}
