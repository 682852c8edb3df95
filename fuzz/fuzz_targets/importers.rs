//! The importers' file parsers on arbitrary contents. The first byte picks the parser, the rest
//! is the file: ScanNet's segs.json, aggregation.json (with a fixed label map and segment list),
//! scannetv2-labels.combined.tsv and scan metadata (axisAlignment); FoundObj's superpoint
//! neighbour binary, safetensors feature matrix and `.npy` arrays. None may panic; what they
//! accept must hold together (lengths, ranges).
#![no_main]

use std::collections::HashMap;
use std::path::Path;

use foundobj_core::import::foundobj::{parse_feature_safetensors, parse_neighbour_binary};
use foundobj_core::import::scannet::{parse_axis_alignment, parse_label_map, parse_scan_gt};
use foundobj_core::npy::{read_f32_from, read_i64_from};
use foundobj_core::superpoints::parse_segs_json;
use libfuzzer_sys::fuzz_target;

/// Segment ids of the vertices the aggregation is applied to.
const SEGMENTS: [u32; 8] = [0, 1, 2, 3, 7, 42, 1000, u32::MAX];

fn labels() -> HashMap<String, u32> {
    HashMap::from([
        ("chair".to_string(), 5),
        ("table".to_string(), 7),
        ("wall".to_string(), 1),
        ("unmapped".to_string(), 0),
    ])
}

fuzz_target!(|data: &[u8]| {
    let Some((&which, file)) = data.split_first() else {
        return;
    };
    let text = || std::str::from_utf8(file).ok();
    match which % 8 {
        0 => {
            let _ = parse_segs_json(file, Path::new("fuzz.segs.json"));
        }
        1 => {
            if let Some(text) = text()
                && let Ok(gt) = parse_scan_gt(
                    text,
                    Path::new("fuzz.aggregation.json"),
                    &SEGMENTS,
                    &labels(),
                )
            {
                assert_eq!(gt.len(), SEGMENTS.len(), "one GT value per vertex");
            }
        }
        2 => {
            if let Some(text) = text() {
                let _ = parse_label_map(text, Path::new("fuzz.tsv"));
            }
        }
        3 => {
            if let Some(text) = text() {
                let _ = parse_axis_alignment(text, Path::new("fuzz.txt"));
            }
        }
        4 => {
            if let Ok(g) = parse_neighbour_binary(file, Path::new("fuzz.npz")) {
                let m = g.adjacency.rows();
                assert_eq!(g.neighbours.rows(), m, "both graphs have M rows");
                g.adjacency.check(m).expect("a well-formed adjacency");
                g.neighbours.check(m).expect("well-formed contact lists");
            }
        }
        5 => {
            if let Ok(f) = parse_feature_safetensors(file, Path::new("fuzz.safetensors")) {
                assert_eq!(f.data.len(), f.rows * f.dim, "features are rows × dim");
            }
        }
        6 => {
            if let Ok(a) = read_f32_from(file, Path::new("fuzz.npy")) {
                assert_eq!(a.data.len(), a.shape.iter().product::<usize>());
            }
        }
        _ => {
            if let Ok(a) = read_i64_from(file, Path::new("fuzz.npy")) {
                assert_eq!(a.data.len(), a.shape.iter().product::<usize>());
            }
        }
    }
});
