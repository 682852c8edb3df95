//! ScanNet benchmark ground-truth files: one integer per vertex, `nyu40_label * 1000 + instance`,
//! 0 for unannotated vertices. Only evaluation reads these.

use std::io::{BufWriter, Write};
use std::path::Path;

use crate::{Error, Result};

/// The GT value of a vertex of instance `instance` (0-based) with NYU40 class `nyu40`:
/// `nyu40 * 1000 + instance + 1`, as FoundObj and ScanNet's exporters write it.
pub fn gt_value(nyu40: u32, instance: u32) -> u32 {
    nyu40 * 1000 + instance + 1
}

/// Reads a GT file (whitespace-separated integers, one per vertex).
pub fn read_gt(path: &Path) -> Result<Vec<u32>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    text.split_ascii_whitespace()
        .enumerate()
        .map(|(i, tok)| {
            tok.parse::<u32>().map_err(|_| {
                Error::format(
                    path,
                    format!("value {} ({tok:?}) is not a non-negative integer", i + 1),
                )
            })
        })
        .collect()
}

/// Writes a GT file, one value per line.
pub fn write_gt(path: &Path, values: &[u32]) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| Error::io(path, e))?;
    let mut out = BufWriter::new(file);
    for v in values {
        writeln!(out, "{v}").map_err(|e| Error::io(path, e))?;
    }
    out.flush().map_err(|e| Error::io(path, e))
}

/// The 18 NYU40 ids that the ScanNet instance benchmark evaluates (wall, floor and all other
/// classes are void).
pub const VALID_CLASS_IDS: [u32; 18] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 14, 16, 24, 28, 33, 34, 36, 39,
];

/// ScanNet's names of [`VALID_CLASS_IDS`], in the same order.
pub const VALID_CLASS_NAMES: [&str; 18] = [
    "cabinet",
    "bed",
    "chair",
    "sofa",
    "table",
    "door",
    "window",
    "bookshelf",
    "picture",
    "counter",
    "desk",
    "curtain",
    "refrigerator",
    "shower curtain",
    "toilet",
    "sink",
    "bathtub",
    "otherfurniture",
];

/// Whether NYU40 id `nyu40` is one of the evaluated classes.
pub fn is_valid_class(nyu40: u32) -> bool {
    VALID_CLASS_IDS.contains(&nyu40)
}
