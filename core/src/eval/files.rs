//! The ScanNet instance-benchmark files: `GT_DIR/<scene>.txt` (one GT value per vertex),
//! `PRED_DIR/<scene>.txt` (lines `<relative mask path> <label id> <confidence>`) and the mask
//! files it names (one integer per vertex, non-zero = in the mask).
//!
//! Parsing reads whole files as bytes and scans them without per-line allocation; the mask files
//! of a scene (and the scenes) are read in parallel.
//!
//! Which scenes are evaluated: every `GT_DIR/*.txt`. A prediction file without a GT file is an
//! error (as in ScanNet's script). A GT scene without a prediction file is evaluated with no
//! predictions (its GT instances are false negatives) and logged as a warning; ScanNet's and
//! FoundObj's scripts would silently leave such a scene out, which inflates AP. A prediction
//! folder without any prediction file is an error (ScanNet: "No result files found").
//!
//! Like ScanNet's reader (a dict keyed by the mask's absolute path), a mask path listed twice in
//! one prediction file is one prediction, at its first position, with the label and confidence
//! of its last line. Differences from ScanNet's reader, all lenient: blank lines are skipped and
//! fields may be separated by any ASCII whitespace.

use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};

use rayon::prelude::*;

use super::protocol::evaluate_named;
use super::{EvalMode, EvalResult, PredInstance, ScenePred};
use crate::{Error, Result};

/// The file ScanNet's script writes into the prediction folder; never a prediction file.
const RESULT_FILE: &str = "semantic_instance_evaluation.txt";

/// One scene read from the benchmark files.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalScene {
    /// The scene name (file stem, e.g. `scene0011_00`).
    pub name: String,
    /// The GT value of every vertex.
    pub gt: Vec<u32>,
    /// Its predictions (empty when the prediction folder has no file for it).
    pub pred: ScenePred,
}

/// Reads every scene of `gt_dir` with its predictions from `pred_dir` and evaluates them.
pub fn evaluate_dirs(gt_dir: &Path, pred_dir: &Path, mode: EvalMode) -> Result<EvalResult> {
    evaluate_dirs_scoped(gt_dir, pred_dir, mode, GtScope::All)
}

/// Which GT scenes an evaluation covers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GtScope {
    /// Every scene of the GT folder (one without a prediction file has no predictions): the
    /// benchmark's rule.
    All,
    /// Only the GT scenes that have a prediction file (e.g. a held-out split's predictions
    /// against a dataset's whole `gt/`).
    Predicted,
}

/// [`evaluate_dirs`] over the GT scenes `scope` names.
pub fn evaluate_dirs_scoped(
    gt_dir: &Path,
    pred_dir: &Path,
    mode: EvalMode,
    scope: GtScope,
) -> Result<EvalResult> {
    let scenes = read_prediction_dir_scoped(gt_dir, pred_dir, scope)?;
    let refs: Vec<(String, &[u32], &ScenePred)> = scenes
        .iter()
        .map(|s| (s.name.clone(), s.gt.as_slice(), &s.pred))
        .collect();
    evaluate_named(&refs, mode)
}

/// Reads every `gt_dir/<scene>.txt` and the predictions `pred_dir/<scene>.txt` of each, in
/// scene-name order (see the module documentation for missing files).
pub fn read_prediction_dir(gt_dir: &Path, pred_dir: &Path) -> Result<Vec<EvalScene>> {
    read_prediction_dir_scoped(gt_dir, pred_dir, GtScope::All)
}

/// [`read_prediction_dir`] over the GT scenes `scope` names.
pub fn read_prediction_dir_scoped(
    gt_dir: &Path,
    pred_dir: &Path,
    scope: GtScope,
) -> Result<Vec<EvalScene>> {
    let gt_scenes = list_txt(gt_dir)?;
    if gt_scenes.is_empty() {
        return Err(Error::invalid(format!(
            "GT folder {} holds no <scene>.txt files",
            gt_dir.display()
        )));
    }
    let pred_scenes: Vec<String> = list_txt(pred_dir)?
        .into_iter()
        .filter(|s| format!("{s}.txt") != RESULT_FILE)
        .collect();
    if pred_scenes.is_empty() {
        return Err(Error::invalid(format!(
            "prediction folder {} holds no <scene>.txt prediction files",
            pred_dir.display()
        )));
    }
    for s in &pred_scenes {
        if gt_scenes.binary_search(s).is_err() {
            return Err(Error::invalid(format!(
                "prediction file {} has no GT file {}",
                pred_dir.join(format!("{s}.txt")).display(),
                gt_dir.join(format!("{s}.txt")).display()
            )));
        }
    }
    let gt_scenes = match scope {
        GtScope::All => gt_scenes,
        GtScope::Predicted => pred_scenes.clone(),
    };
    gt_scenes
        .par_iter()
        .map(|name| {
            let gt = crate::gt::read_gt(&gt_dir.join(format!("{name}.txt")))?;
            let pred = if pred_scenes.binary_search(name).is_ok() {
                read_prediction_file(pred_dir, name, gt.len())?
            } else {
                tracing::warn!(
                    scene = %name,
                    "no prediction file in {}: evaluated as a scene without predictions",
                    pred_dir.display()
                );
                ScenePred::default()
            };
            Ok(EvalScene {
                name: name.clone(),
                gt,
                pred,
            })
        })
        .collect()
}

/// Reads `pred_dir/<scene>.txt` and its mask files, each of which must have `num_vertices` lines.
pub fn read_prediction_file(
    pred_dir: &Path,
    scene: &str,
    num_vertices: usize,
) -> Result<ScenePred> {
    let list_path = pred_dir.join(format!("{scene}.txt"));
    let bytes = std::fs::read(&list_path).map_err(|e| Error::io(&list_path, e))?;
    let entries = parse_prediction_list(&bytes, &list_path, pred_dir)?;
    let instances = entries
        .into_par_iter()
        .map(|(mask_path, label, score)| {
            let bytes = std::fs::read(&mask_path).map_err(|e| Error::io(&mask_path, e))?;
            let vertices = parse_mask(&bytes, &mask_path, num_vertices)?;
            Ok(PredInstance {
                vertices,
                label,
                score,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(ScenePred { instances })
}

/// The stems of the regular `*.txt` files directly in `dir`, sorted.
fn list_txt(dir: &Path) -> Result<Vec<String>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let path = entry.path();
        if !path.is_file() {
            continue;
        }
        let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        if let Some(stem) = name.strip_suffix(".txt") {
            out.push(stem.to_string());
        }
    }
    out.sort();
    Ok(out)
}

/// The lines of a prediction list: (mask path, label, confidence), deduplicated like ScanNet's
/// dict (first position, last values).
fn parse_prediction_list(
    bytes: &[u8],
    path: &Path,
    pred_dir: &Path,
) -> Result<Vec<(PathBuf, u32, f64)>> {
    let mut entries: Vec<(PathBuf, u32, f64)> = Vec::new();
    let mut seen: HashMap<PathBuf, usize> = HashMap::new();
    for (ln, line) in bytes.split(|&b| b == b'\n').enumerate() {
        let line_no = ln + 1;
        let bad = |what: String| Error::format(path, format!("line {line_no}: {what}"));
        let text = std::str::from_utf8(line).map_err(|_| bad("not UTF-8".into()))?;
        let mut fields = text.split_ascii_whitespace();
        let Some(rel) = fields.next() else {
            continue; // blank line
        };
        let (Some(label), Some(conf), None) = (fields.next(), fields.next(), fields.next()) else {
            return Err(bad(format!(
                "expected `<relative mask path> <label id> <confidence>`, got {:?}",
                text.trim()
            )));
        };
        let rel_path = normalise_relative(Path::new(rel)).ok_or_else(|| {
            bad(format!(
                "mask path {rel:?} is not a relative path inside the prediction folder"
            ))
        })?;
        // ScanNet: int(float(label)).
        let label_f: f64 = label
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| bad(format!("label id {label:?} is not a number")))?;
        let label_t = label_f.trunc();
        // Labels outside u32 can never be a valid class; map them to one that is not.
        let label_id = if (0.0..=f64::from(u32::MAX)).contains(&label_t) {
            label_t as u32
        } else {
            u32::MAX
        };
        let score: f64 = conf
            .parse()
            .map_err(|_| bad(format!("confidence {conf:?} is not a number")))?;
        if !score.is_finite() {
            return Err(bad(format!("confidence {conf:?} is not finite")));
        }
        let mask_path = pred_dir.join(rel_path);
        match seen.get(&mask_path) {
            Some(&i) => {
                entries[i].1 = label_id;
                entries[i].2 = score;
            }
            None => {
                seen.insert(mask_path.clone(), entries.len());
                entries.push((mask_path, label_id, score));
            }
        }
    }
    Ok(entries)
}

/// `rel` with `.` removed and `..` resolved, if it is relative and stays inside its base.
fn normalise_relative(rel: &Path) -> Option<PathBuf> {
    let mut out = PathBuf::new();
    for c in rel.components() {
        match c {
            Component::Normal(p) => out.push(p),
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    return None;
                }
            }
            Component::RootDir | Component::Prefix(_) => return None,
        }
    }
    if out.as_os_str().is_empty() {
        None
    } else {
        Some(out)
    }
}

/// Four lines `d\n` as one little-endian word: the newline bytes.
const NL_MASK: u64 = 0xFF00_FF00_FF00_FF00;
const NL_BITS: u64 = 0x0A00_0A00_0A00_0A00;
/// The high nibbles of the digit bytes, which are 3 for ASCII digits.
const HI_MASK: u64 = 0x00F0_00F0_00F0_00F0;
const HI_BITS: u64 = 0x0030_0030_0030_0030;
/// The low nibbles of the digit bytes (the digit values).
const LO_MASK: u64 = 0x000F_000F_000F_000F;
/// Whether the 64 bytes `block` are 32 lines `"0\n"` (inline word compares, no memcmp call).
#[inline(always)]
fn is_zero_block(block: &[u8]) -> bool {
    let mut diff = 0u64;
    for chunk in block.chunks_exact(8) {
        let mut word = [0u8; 8];
        word.copy_from_slice(chunk);
        diff |= u64::from_le_bytes(word) ^ FOUR_ZEROS;
    }
    diff == 0
}
/// `"0\n0\n0\n0\n"`.
const FOUR_ZEROS: u64 = u64::from_le_bytes(*b"0\n0\n0\n0\n");

/// The vertex indices (line numbers from 0) whose integer is non-zero. The file must have
/// exactly `num_vertices` lines (a last line without newline counts; `\r\n` is accepted).
pub(super) fn parse_mask(bytes: &[u8], path: &Path, num_vertices: usize) -> Result<Vec<u32>> {
    let mut vertices = Vec::new();
    let mut line = 0usize;
    let mut i = 0usize;
    let len = bytes.len();
    while i < len {
        // Fastest path: 32 lines "0\n" at once (most of a mask file).
        if bytes.get(i..i + 64).is_some_and(is_zero_block) {
            line += 32;
            i += 64;
            continue;
        }
        // Fast path: four single-digit lines at once.
        if let Some(chunk) = bytes.get(i..i + 8) {
            let mut word = [0u8; 8];
            word.copy_from_slice(chunk);
            let w = u64::from_le_bytes(word);
            if w == FOUR_ZEROS {
                line += 4;
                i += 8;
                continue;
            }
            let lo = w & LO_MASK;
            if w & NL_MASK == NL_BITS
                && w & HI_MASK == HI_BITS
                && (lo + 0x0006_0006_0006_0006) & 0x0010_0010_0010_0010 == 0
            {
                for k in 0..4 {
                    if (lo >> (16 * k)) & 0xF != 0 {
                        vertices.push((line + k) as u32);
                    }
                }
                line += 4;
                i += 8;
                continue;
            }
        }
        // General line.
        let end = bytes[i..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(len, |p| i + p);
        let text = bytes[i..end].trim_ascii();
        let digits = match text.first() {
            Some(b'+' | b'-') => &text[1..],
            _ => text,
        };
        if digits.is_empty() || !digits.iter().all(u8::is_ascii_digit) {
            return Err(Error::format(
                path,
                format!(
                    "line {}: {:?} is not an integer",
                    line + 1,
                    String::from_utf8_lossy(text)
                ),
            ));
        }
        if digits.iter().any(|&d| d != b'0') {
            vertices.push(line as u32);
        }
        line += 1;
        i = end + 1;
    }
    if line != num_vertices {
        return Err(Error::format(
            path,
            format!("mask has {line} lines but the scene's GT has {num_vertices} vertices"),
        ));
    }
    Ok(vertices)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str, n: usize) -> Result<Vec<u32>> {
        parse_mask(s.as_bytes(), Path::new("m.txt"), n)
    }

    #[test]
    fn mask_fast_and_slow_paths_agree() {
        let bits = [0u8, 1, 0, 0, 3, 0, 0, 0, 0, 9, 1, 1, 0, 0, 0, 1, 1];
        let text: String = bits.iter().map(|b| format!("{b}\n")).collect();
        let expected: Vec<u32> = (0..bits.len() as u32)
            .filter(|&i| bits[i as usize] != 0)
            .collect();
        assert_eq!(parse(&text, bits.len()).unwrap(), expected);
        // No trailing newline, CRLF, multi-digit and signed values (slow path).
        let crlf: String = bits.iter().map(|b| format!("{b}\r\n")).collect();
        assert_eq!(parse(&crlf, bits.len()).unwrap(), expected);
        assert_eq!(parse(text.trim_end(), bits.len()).unwrap(), expected);
        assert_eq!(parse("00\n-1\n10\n+0\n", 4).unwrap(), vec![1, 2]);
    }

    #[test]
    fn mask_long_files_with_zero_blocks() {
        // Long zero runs (64-byte blocks), isolated ones at block edges, a CRLF line.
        let n = 1000;
        let ones = [0usize, 31, 32, 63, 64, 65, 500, 998, 999];
        let mut text = String::new();
        for v in 0..n {
            let d = if ones.contains(&v) { "1" } else { "0" };
            text += d;
            text += if v == 700 { "\r\n" } else { "\n" };
        }
        let expected: Vec<u32> = ones.iter().map(|&v| v as u32).collect();
        assert_eq!(parse(&text, n).unwrap(), expected);
        assert!(parse(&text, n + 1).is_err());
    }

    #[test]
    fn mask_errors_name_line_and_counts() {
        let e = parse("0\n1\nx\n0\n", 4).unwrap_err().to_string();
        assert!(e.contains("m.txt") && e.contains("line 3"), "{e}");
        let e = parse("0\n\n1\n", 3).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        let e = parse("0\n1\n0\n", 5).unwrap_err().to_string();
        assert!(e.contains("3 lines") && e.contains("5 vertices"), "{e}");
    }

    #[test]
    fn relative_paths_stay_inside() {
        assert_eq!(
            normalise_relative(Path::new("./a/../b/c.txt")),
            Some(PathBuf::from("b/c.txt"))
        );
        assert_eq!(normalise_relative(Path::new("../c.txt")), None);
        assert_eq!(normalise_relative(Path::new("/abs/c.txt")), None);
    }
}
