//! ScanNet instance-segmentation AP (the benchmark's `evaluate_semantic_instance.py`) and
//! FoundObj's class-agnostic variant of it, reproduced exactly (REFERENCE §6.2, Appendix A.1).
//!
//! Two entry points:
//! - [`evaluate`] works in memory: per scene the GT value of every vertex
//!   (`nyu40_label * 1000 + instance`, 0 = unannotated) and the predicted masks as vertex lists;
//! - [`evaluate_dirs`] reads the ScanNet benchmark files (`GT_DIR/<scene>.txt`,
//!   `PRED_DIR/<scene>.txt` with lines `<relative mask path> <label id> <confidence>`, one mask
//!   file per line with one integer per vertex) and evaluates them.
//!
//! The protocol, in short: 18 valid NYU40 classes ([`VALID_CLASS_IDS`], names [`CLASS_LABELS`]);
//! every vertex whose `value / 1000` is not a valid class is void; GT instances and predicted
//! masks with fewer than [`MIN_REGION_SIZE`] vertices are dropped (a small GT's overlap with a
//! prediction counts as ignored area); per IoU threshold ([`IOU_THRESHOLDS`]: numpy's
//! `arange(0.5, 0.95, 0.05)` values, then 0.25) and class, GT instances in ascending id order
//! greedily take the first unvisited prediction (in prediction order) with IoU strictly above the
//! threshold; further predictions above the threshold for the same GT are false positives with
//! the lower score (and stay unvisited); an unmatched prediction is a false positive only if at
//! most a `threshold` share of it lies on void or small GT; AP is ScanNet's PR-curve integral over
//! unique scores (0 for a class with GT but no scored example, NaN for a class without GT); the
//! reported numbers are nan-means over classes (and over the nine thresholds 0.50…0.90 for AP).

mod files;
mod protocol;

use std::collections::BTreeMap;

pub use files::{
    EvalScene, GtScope, evaluate_dirs, evaluate_dirs_scoped, read_prediction_dir,
    read_prediction_dir_scoped, read_prediction_file,
};
pub use protocol::{evaluate, precision_recall};

pub use crate::gt::{VALID_CLASS_IDS, VALID_CLASS_NAMES as CLASS_LABELS};

/// The name of the single pooled class in [`EvalMode::ClassAgnostic`] (as FoundObj names it).
pub const CLASS_AGNOSTIC_LABEL: &str = "class_agnostic";

/// GT instances and predicted masks with fewer vertices than this are not evaluated.
pub const MIN_REGION_SIZE: u32 = 100;

/// The IoU thresholds, bit for bit as numpy computes `np.append(np.arange(0.5, 0.95, 0.05), 0.25)`
/// (`0.5 + i * 0.050000000000000044` for i = 0..8, then 0.25). AP averages the first nine.
pub const IOU_THRESHOLDS: [f64; 10] = [
    0.5,
    0.55,
    0.6000000000000001,
    0.6500000000000001,
    0.7000000000000002,
    0.7500000000000002,
    0.8000000000000003,
    0.8500000000000003,
    0.9000000000000004,
    0.25,
];

/// Which classes the evaluation distinguishes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EvalMode {
    /// FoundObj's mode: all GT instances of the 18 valid classes form one class, predicted labels
    /// are ignored.
    ClassAgnostic,
    /// ScanNet's benchmark: the 18 classes separately; a prediction is compared only with GT of
    /// its label, and predictions whose label is not a valid class are dropped.
    PerClass,
}

/// One predicted instance mask.
#[derive(Clone, Debug, PartialEq)]
pub struct PredInstance {
    /// The vertices in the mask: strictly increasing vertex indices.
    pub vertices: Vec<u32>,
    /// The predicted NYU40 label (used only in [`EvalMode::PerClass`]).
    pub label: u32,
    /// The confidence; must be finite.
    pub score: f64,
}

/// The predictions of one scene.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScenePred {
    /// The masks in prediction-file order (the order matters for the greedy matching).
    pub instances: Vec<PredInstance>,
}

/// AP of one class.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ClassAp {
    /// Mean AP over the IoU thresholds 0.50, 0.55, …, 0.90 (NaN when the class has no GT).
    pub ap: f64,
    /// AP at IoU 0.5.
    pub ap50: f64,
    /// AP at IoU 0.25.
    pub ap25: f64,
}

/// One point of a precision-recall curve ([`precision_recall`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PrPoint {
    /// The score threshold: the examples scoring at least this count as positive.
    pub score: f64,
    /// True positives over positives at this threshold.
    pub precision: f64,
    /// True positives over GT instances at this threshold.
    pub recall: f64,
}

/// The result of an evaluation. Serialises with serde (NaN becomes `null` in JSON).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct EvalResult {
    /// Nan-mean of the per-class APs over the thresholds 0.50…0.90.
    pub ap: f64,
    /// Nan-mean of the per-class APs at IoU 0.5.
    pub ap50: f64,
    /// Nan-mean of the per-class APs at IoU 0.25.
    pub ap25: f64,
    /// Per-class APs keyed by [`CLASS_LABELS`] name ([`EvalMode::PerClass`] only; empty, and not
    /// serialised, in [`EvalMode::ClassAgnostic`]).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub per_class: BTreeMap<String, ClassAp>,
}

/// The index in [`VALID_CLASS_IDS`] of NYU40 label `label`, if it is evaluated.
pub fn class_index(label: u32) -> Option<usize> {
    VALID_CLASS_IDS.iter().position(|&c| c == label)
}
