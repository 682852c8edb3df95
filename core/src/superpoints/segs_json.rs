//! ScanNet's `*.segs.json` superpoint files.

use std::io::{BufWriter, Write};
use std::path::Path;

use crate::{Error, Result};

#[derive(serde::Serialize)]
struct Params {
    #[serde(rename = "kThresh")]
    k_thresh: f32,
    #[serde(rename = "segMinVerts")]
    seg_min_verts: u32,
}

#[derive(serde::Serialize)]
struct SegsOut<'a> {
    params: Params,
    #[serde(rename = "sceneId")]
    scene_id: &'a str,
    #[serde(rename = "segIndices")]
    seg_indices: &'a [u32],
}

/// Writes `{"params":{"kThresh":…,"segMinVerts":…},"sceneId":…,"segIndices":[…]}` (ScanNet's
/// layout and key order, compact, no trailing newline) to `path`.
pub fn write_segs_json(
    path: &Path,
    k_thresh: f32,
    seg_min_verts: u32,
    scene_id: &str,
    seg_indices: &[u32],
) -> Result<()> {
    if !k_thresh.is_finite() {
        return Err(Error::invalid(format!(
            "write_segs_json {}: kThresh {k_thresh} is not finite",
            path.display()
        )));
    }
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut w = BufWriter::new(file);
    let doc = SegsOut {
        params: Params {
            k_thresh,
            seg_min_verts,
        },
        scene_id,
        seg_indices,
    };
    serde_json::to_writer(&mut w, &doc)
        .map_err(|e| Error::format(path, format!("writing JSON: {e}")))?;
    w.flush().map_err(|e| Error::io(path, e))
}

/// Reads the `segIndices` array of a ScanNet `*.segs.json` file (other keys are ignored).
/// Errors name the file and what is wrong: unparsable JSON, a missing or non-array
/// `segIndices`, or an entry that is not an integer in `0..=u32::MAX` (with its position).
pub fn read_segs_json(path: &Path) -> Result<Vec<u32>> {
    let text = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_segs_json(&text, path)
}

/// [`read_segs_json`] on the bytes of a file; `path` names it in errors.
pub fn parse_segs_json(text: &[u8], path: &Path) -> Result<Vec<u32>> {
    let doc: serde_json::Value = serde_json::from_slice(text)
        .map_err(|e| Error::format(path, format!("not valid JSON: {e}")))?;
    let obj = doc
        .as_object()
        .ok_or_else(|| Error::format(path, "top level is not a JSON object"))?;
    let arr = obj
        .get("segIndices")
        .ok_or_else(|| Error::format(path, "missing key `segIndices`"))?
        .as_array()
        .ok_or_else(|| Error::format(path, "`segIndices` is not an array"))?;
    arr.iter()
        .enumerate()
        .map(|(i, v)| {
            v.as_u64()
                .and_then(|x| u32::try_from(x).ok())
                .ok_or_else(|| {
                    Error::format(
                        path,
                        format!("`segIndices[{i}]` = {v} is not an integer in 0..=4294967295"),
                    )
                })
        })
        .collect()
}
