//! The matching and AP computation of ScanNet's `evaluate_semantic_instance.py`
//! (`assign_instances_for_scan`, `evaluate_matches`, `compute_averages`), on vertex lists.

use std::collections::BTreeMap;

use rayon::prelude::*;

use super::{
    CLASS_LABELS, ClassAp, EvalMode, EvalResult, IOU_THRESHOLDS, MIN_REGION_SIZE, PrPoint,
    ScenePred, VALID_CLASS_IDS, class_index,
};
use crate::{Error, Result};

/// Marks a vertex that belongs to no evaluated GT instance (void).
const NO_GT: u32 = u32::MAX;

/// Every GT value of a valid class (label ≤ 39, so value < 40 * 1000) is below this.
const DENSE: usize = 41 * 1000;

/// One GT instance of a scene (any size; small ones matter as ignored area).
#[derive(Debug)]
struct Gt {
    class: usize,
    count: u32,
    /// Predictions of the same class that intersect it: (prediction index, intersection), in
    /// prediction order.
    matched_pred: Vec<(u32, u32)>,
}

/// One evaluated prediction (valid class in per-class mode, at least `MIN_REGION_SIZE` vertices).
#[derive(Debug)]
struct Pred {
    class: usize,
    count: u32,
    score: f64,
    void_intersection: u32,
    /// GT instances of the same class that it intersects: (GT index, intersection), GT order.
    matched_gt: Vec<(u32, u32)>,
}

/// A scene reduced to what the matching needs.
#[derive(Debug)]
struct SceneMatches {
    gts: Vec<Gt>,
    preds: Vec<Pred>,
}

/// Per (class, threshold) the scored examples and hard false negatives.
#[derive(Default)]
struct ClassCurve {
    /// (score, is true positive).
    examples: Vec<(f64, bool)>,
    hard_false_negatives: u64,
    has_gt: bool,
    has_pred: bool,
}

/// Evaluates predictions against GT in memory.
///
/// `scenes` holds per scene the GT value of every vertex (`nyu40_label * 1000 + instance`, 0 for
/// unannotated) and that scene's predictions. Errors ([`Error::InvalidArgument`], naming the scene
/// by its position and the mask by its position): a mask vertex index out of range of the GT
/// array, mask vertices not strictly increasing, a non-finite score.
pub fn evaluate(scenes: &[(&[u32], &ScenePred)], mode: EvalMode) -> Result<EvalResult> {
    let named: Vec<(String, &[u32], &ScenePred)> = scenes
        .iter()
        .enumerate()
        .map(|(i, (gt, pred))| (format!("scene #{i}"), *gt, *pred))
        .collect();
    evaluate_named(&named, mode)
}

/// [`evaluate`] with scene names for the error messages.
pub(super) fn evaluate_named(
    scenes: &[(String, &[u32], &ScenePred)],
    mode: EvalMode,
) -> Result<EvalResult> {
    let matches: Vec<SceneMatches> = scenes
        .par_iter()
        .map(|(name, gt, pred)| assign_scene(name, gt, pred, mode))
        .collect::<Result<_>>()?;
    Ok(summarise(&matches, mode))
}

/// The class-agnostic precision-recall curve at IoU threshold `iou_threshold` (0.5 for the
/// curve behind AP50): one point per unique prediction score, in ascending score order, as
/// [`evaluate`] integrates it (the closing `(recall 0, precision 1)` point is not included).
/// Empty when no scene has GT or no prediction is evaluated. Errors as [`evaluate`].
pub fn precision_recall(
    scenes: &[(&[u32], &ScenePred)],
    iou_threshold: f64,
) -> Result<Vec<PrPoint>> {
    let matches: Vec<SceneMatches> = scenes
        .par_iter()
        .enumerate()
        .map(|(i, (gt, pred))| {
            assign_scene(&format!("scene #{i}"), gt, pred, EvalMode::ClassAgnostic)
        })
        .collect::<Result<_>>()?;
    let curve = collect_curve(&matches, 0, iou_threshold);
    Ok(if curve.has_gt && curve.has_pred {
        curve_points(&curve)
    } else {
        Vec::new()
    })
}

/// `LABEL_CLASS[l]` is the class index of NYU40 label `l` (labels above 40 are never valid).
fn label_table() -> [u8; 41] {
    let mut table = [u8::MAX; 41];
    for (i, &c) in VALID_CLASS_IDS.iter().enumerate() {
        table[c as usize] = i as u8;
    }
    table
}

/// The class index of a GT value, if its label (`value / 1000`) is valid.
#[inline]
fn gt_class(table: &[u8; 41], value: u32) -> Option<usize> {
    let label = (value / 1000) as usize;
    match table.get(label) {
        Some(&c) if c != u8::MAX => Some(c as usize),
        _ => None,
    }
}

/// `assign_instances_for_scan`: GT instances, per-vertex GT lookup, and the intersections of
/// every prediction with the GT instances of its class.
fn assign_scene(
    name: &str,
    gt_values: &[u32],
    pred: &ScenePred,
    mode: EvalMode,
) -> Result<SceneMatches> {
    let table = label_table();
    // Values of valid classes are below 41 * 1000 (labels 3..=39), so dense tables indexed by
    // value hold the vertex count and then the GT index of every instance.
    let mut count_of = vec![0u32; DENSE];
    for &v in gt_values {
        if let Some(c) = count_of.get_mut(v as usize) {
            *c += 1;
        }
    }
    // Ascending id order, valid classes only.
    let ids: Vec<(u32, u32)> = (0..DENSE as u32)
        .filter(|&v| count_of[v as usize] > 0 && gt_class(&table, v).is_some())
        .map(|v| (v, count_of[v as usize]))
        .collect();
    let mut index_of = count_of;
    index_of.fill(NO_GT);
    for (i, &(id, _)) in ids.iter().enumerate() {
        index_of[id as usize] = i as u32;
    }
    let gt_index: Vec<u32> = gt_values
        .iter()
        .map(|&v| index_of.get(v as usize).copied().unwrap_or(NO_GT))
        .collect();
    let mut gts: Vec<Gt> = ids
        .iter()
        .map(|&(id, count)| Gt {
            class: match mode {
                EvalMode::ClassAgnostic => 0,
                // ids only holds values whose label is valid.
                EvalMode::PerClass => gt_class(&table, id).unwrap_or(0),
            },
            count,
            matched_pred: Vec::new(),
        })
        .collect();

    let n = gt_values.len();
    let mut preds = Vec::new();
    let mut inter = vec![0u32; gts.len()];
    let mut touched: Vec<u32> = Vec::new();
    for (mi, inst) in pred.instances.iter().enumerate() {
        if !inst.score.is_finite() {
            return Err(Error::invalid(format!(
                "{name}, mask #{mi}: score {} is not finite",
                inst.score
            )));
        }
        if let Some(w) = inst.vertices.windows(2).find(|w| w[0] >= w[1]) {
            return Err(Error::invalid(format!(
                "{name}, mask #{mi}: vertex indices are not strictly increasing ({} then {})",
                w[0], w[1]
            )));
        }
        if let Some(&last) = inst.vertices.last()
            && last as usize >= n
        {
            return Err(Error::invalid(format!(
                "{name}, mask #{mi}: vertex index {last} is out of range for {n} GT vertices"
            )));
        }
        let class = match mode {
            EvalMode::ClassAgnostic => 0,
            EvalMode::PerClass => match class_index(inst.label) {
                Some(c) => c,
                None => continue,
            },
        };
        let count = inst.vertices.len();
        if count < MIN_REGION_SIZE as usize {
            continue;
        }
        let mut void_intersection = 0u32;
        for &v in &inst.vertices {
            let g = gt_index[v as usize];
            if g == NO_GT {
                void_intersection += 1;
            } else {
                let c = &mut inter[g as usize];
                if *c == 0 {
                    touched.push(g);
                }
                *c += 1;
            }
        }
        touched.sort_unstable();
        let pi = preds.len() as u32;
        let mut matched_gt = Vec::with_capacity(touched.len());
        for &g in &touched {
            let i = std::mem::take(&mut inter[g as usize]);
            let gt = &mut gts[g as usize];
            if gt.class == class {
                matched_gt.push((g, i));
                gt.matched_pred.push((pi, i));
            }
        }
        touched.clear();
        preds.push(Pred {
            class,
            count: count as u32,
            score: inst.score,
            void_intersection,
            matched_gt,
        });
    }
    Ok(SceneMatches { gts, preds })
}

/// `evaluate_matches` + `compute_averages`.
fn summarise(scenes: &[SceneMatches], mode: EvalMode) -> EvalResult {
    let num_classes = match mode {
        EvalMode::ClassAgnostic => 1,
        EvalMode::PerClass => VALID_CLASS_IDS.len(),
    };
    // ap[class][threshold]
    let ap: Vec<[f64; IOU_THRESHOLDS.len()]> = (0..num_classes)
        .into_par_iter()
        .map(|class| {
            let mut row = [0.0; IOU_THRESHOLDS.len()];
            for (oi, &th) in IOU_THRESHOLDS.iter().enumerate() {
                row[oi] = class_ap(&collect_curve(scenes, class, th));
            }
            row
        })
        .collect();

    let nine = IOU_THRESHOLDS.len() - 1;
    let o50 = 0;
    let o25 = IOU_THRESHOLDS.len() - 1;
    let all: Vec<f64> = ap
        .iter()
        .flat_map(|row| row[..nine].iter().copied())
        .collect();
    let at = |oi: usize| ap.iter().map(|row| row[oi]).collect::<Vec<f64>>();
    let mut per_class = BTreeMap::new();
    if mode == EvalMode::PerClass {
        for (class, row) in ap.iter().enumerate() {
            per_class.insert(
                CLASS_LABELS[class].to_string(),
                ClassAp {
                    ap: row[..nine].iter().sum::<f64>() / nine as f64,
                    ap50: row[o50],
                    ap25: row[o25],
                },
            );
        }
    }
    EvalResult {
        ap: nanmean(&all),
        ap50: nanmean(&at(o50)),
        ap25: nanmean(&at(o25)),
        per_class,
    }
}

/// numpy's `nanmean` (NaN when every value is NaN).
fn nanmean(values: &[f64]) -> f64 {
    let (sum, n) = values
        .iter()
        .filter(|v| !v.is_nan())
        .fold((0.0, 0usize), |(s, n), &v| (s + v, n + 1));
    if n == 0 { f64::NAN } else { sum / n as f64 }
}

#[inline]
fn iou(inter: u32, gt_count: u32, pred_count: u32) -> f64 {
    f64::from(inter) / (u64::from(gt_count) + u64::from(pred_count) - u64::from(inter)) as f64
}

/// The scored examples of one class at one IoU threshold, over all scenes.
fn collect_curve(scenes: &[SceneMatches], class: usize, th: f64) -> ClassCurve {
    let mut curve = ClassCurve::default();
    let mut visited: Vec<bool> = Vec::new();
    for scene in scenes {
        visited.clear();
        visited.resize(scene.preds.len(), false);
        if scene.preds.iter().any(|p| p.class == class) {
            curve.has_pred = true;
        }
        for gt in scene.gts.iter() {
            if gt.class != class || gt.count < MIN_REGION_SIZE {
                continue;
            }
            curve.has_gt = true;
            let mut score: Option<f64> = None;
            for &(pi, inter) in &gt.matched_pred {
                if visited[pi as usize] {
                    continue;
                }
                let pred = &scene.preds[pi as usize];
                if iou(inter, gt.count, pred.count) > th {
                    match score {
                        // A second match: the lower score is a false positive; the duplicate
                        // stays unvisited.
                        Some(s) => {
                            curve.examples.push((s.min(pred.score), false));
                            score = Some(s.max(pred.score));
                        }
                        None => {
                            score = Some(pred.score);
                            visited[pi as usize] = true;
                        }
                    }
                }
            }
            match score {
                Some(s) => curve.examples.push((s, true)),
                None => curve.hard_false_negatives += 1,
            }
        }
        for pred in scene.preds.iter().filter(|p| p.class == class) {
            let found_gt = pred
                .matched_gt
                .iter()
                .any(|&(g, inter)| iou(inter, scene.gts[g as usize].count, pred.count) > th);
            if found_gt {
                continue;
            }
            let mut ignore = u64::from(pred.void_intersection);
            for &(g, inter) in &pred.matched_gt {
                // (GT ids below 1000 cannot have a valid label, so only small GT adds here.)
                if scene.gts[g as usize].count < MIN_REGION_SIZE {
                    ignore += u64::from(inter);
                }
            }
            let proportion_ignore = ignore as f64 / f64::from(pred.count);
            if proportion_ignore <= th {
                curve.examples.push((pred.score, false));
            }
        }
    }
    curve
}

/// ScanNet's AP of a PR curve (with FoundObj's fix for an empty example list: AP 0).
fn class_ap(curve: &ClassCurve) -> f64 {
    if !curve.has_gt {
        return f64::NAN;
    }
    if !curve.has_pred {
        return 0.0;
    }
    let points = curve_points(curve);
    let mut precision: Vec<f64> = points.iter().map(|p| p.precision).collect();
    let mut recall: Vec<f64> = points.iter().map(|p| p.recall).collect();
    precision.push(1.0);
    recall.push(0.0);
    // recall_for_conv = [r0, r0, r1, …, r_last, 0]; step widths = convolve(.., [-0.5, 0, 0.5]).
    let mut padded = Vec::with_capacity(recall.len() + 2);
    padded.push(recall[0]);
    padded.extend_from_slice(&recall);
    padded.push(0.0);
    precision
        .iter()
        .zip(padded.windows(3))
        .map(|(p, w)| p * (0.5 * w[0] + -0.5 * w[2]))
        .sum()
}

/// The precision and recall of `curve` at every unique score, ascending (ScanNet's
/// `evaluate_matches` curve before its closing point).
fn curve_points(curve: &ClassCurve) -> Vec<PrPoint> {
    let mut examples = curve.examples.clone();
    examples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = examples.len() as u64;
    // cumsum[i] = true positives among examples[..i]
    let mut cumsum = Vec::with_capacity(examples.len() + 1);
    cumsum.push(0u64);
    for &(_, t) in &examples {
        cumsum.push(cumsum[cumsum.len() - 1] + u64::from(t));
    }
    let total_tp = cumsum[examples.len()];
    let mut points = Vec::with_capacity(examples.len());
    // Unique thresholds by first index: the sums depend only on which examples score at least
    // the threshold, so the order of tied scores does not matter.
    for i in 0..examples.len() {
        if i > 0 && examples[i].0 == examples[i - 1].0 {
            continue;
        }
        let below = cumsum[i];
        let tp = total_tp - below;
        let fp = n - i as u64 - tp;
        let fn_ = below + curve.hard_false_negatives;
        points.push(PrPoint {
            score: examples[i].0,
            precision: tp as f64 / (tp + fp) as f64,
            recall: tp as f64 / (tp + fn_) as f64,
        });
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_match_numpy_arange() {
        let delta = (0.5f64 + 0.05) - 0.5;
        assert_eq!(delta, 0.050000000000000044);
        for (i, &th) in IOU_THRESHOLDS[..9].iter().enumerate() {
            let v = if i == 0 { 0.5 } else { 0.5 + i as f64 * delta };
            assert_eq!(v, th, "threshold {i}");
        }
        assert_eq!(IOU_THRESHOLDS[9], 0.25);
    }

    #[test]
    fn ap_of_a_single_true_positive_is_one() {
        let curve = ClassCurve {
            examples: vec![(0.3, true)],
            hard_false_negatives: 0,
            has_gt: true,
            has_pred: true,
        };
        assert_eq!(class_ap(&curve), 1.0);
    }

    #[test]
    fn empty_examples_with_gt_and_pred_give_zero() {
        let curve = ClassCurve {
            examples: vec![],
            hard_false_negatives: 2,
            has_gt: true,
            has_pred: true,
        };
        assert_eq!(class_ap(&curve), 0.0);
    }

    #[test]
    fn pr_points_of_the_hand_computed_curve() {
        // As below: thresholds 0.1 → (2/3, 2/3), 0.5 → (1, 2/3), 0.9 → (1, 1/3).
        let curve = ClassCurve {
            examples: vec![(0.9, true), (0.1, false), (0.5, true)],
            hard_false_negatives: 1,
            has_gt: true,
            has_pred: true,
        };
        let points = curve_points(&curve);
        let got: Vec<(f64, f64, f64)> = points
            .iter()
            .map(|p| (p.score, p.precision, p.recall))
            .collect();
        assert_eq!(
            got,
            vec![
                (0.1, 2.0 / 3.0, 2.0 / 3.0),
                (0.5, 1.0, 2.0 / 3.0),
                (0.9, 1.0, 1.0 / 3.0)
            ]
        );
    }

    #[test]
    fn pr_curve_of_scenes_ranks_masks_by_score() {
        // One GT instance of 200 vertices (label 5) and 200 void vertices; a mask equal to the
        // GT scored 0.9 and one scored 0.2 that is half on the GT (IoU 1/3), half on void.
        let mut gt = vec![5001u32; 200];
        gt.extend(vec![0u32; 200]);
        let hit = crate::eval::PredInstance {
            vertices: (0..200).collect(),
            label: 1,
            score: 0.9,
        };
        let miss = crate::eval::PredInstance {
            vertices: (100..300).collect(),
            label: 1,
            score: 0.2,
        };
        let pred = ScenePred {
            instances: vec![hit, miss],
        };
        let points = precision_recall(&[(&gt, &pred)], 0.5).unwrap();
        // 0.2: TP + FP (a void share of 0.5 ≤ 0.5 does not excuse it) → p 1/2, r 1;
        // 0.9: p 1, r 1.
        let got: Vec<(f64, f64, f64)> = points
            .iter()
            .map(|p| (p.score, p.precision, p.recall))
            .collect();
        assert_eq!(got, vec![(0.2, 0.5, 1.0), (0.9, 1.0, 1.0)]);
        assert!(
            precision_recall(&[(&gt, &ScenePred::default())], 0.5)
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn ap_hand_computed_curve() {
        // Scores ascending: FP 0.1, TP 0.5, TP 0.9; one hard FN.
        // thresholds 0.1: tp 2 fp 1 fn 1 -> p 2/3 r 2/3; 0.5: p 1 r 2/3; 0.9: p 1 r 1/3; (1, 0)
        // recall_for_conv [2/3, 2/3, 2/3, 1/3, 0, 0] -> widths [0, 1/6, 1/3, 1/6]
        let curve = ClassCurve {
            examples: vec![(0.9, true), (0.1, false), (0.5, true)],
            hard_false_negatives: 1,
            has_gt: true,
            has_pred: true,
        };
        let expected = 1.0 / 6.0 + 1.0 / 3.0 + 1.0 / 6.0;
        assert!((class_ap(&curve) - expected).abs() < 1e-15);
    }
}
