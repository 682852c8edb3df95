//! ScanNet instance AP: agreement with the reference evaluator's numbers on the fixtures,
//! protocol properties, and named errors for malformed benchmark files.

mod common;

use std::path::Path;

use foundobj_core::eval::{
    CLASS_LABELS, EvalMode, PredInstance, ScenePred, VALID_CLASS_IDS, evaluate, evaluate_dirs,
    read_prediction_dir,
};
use foundobj_core::{Error, gt::gt_value};
use proptest::prelude::*;

fn expected() -> serde_json::Value {
    let path = common::fixtures().join("eval/expected.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn check_fixture(set: &str) {
    let exp = expected();
    let dir = common::fixtures().join("eval").join(set);
    for (mode, key) in [
        (EvalMode::ClassAgnostic, "class_agnostic"),
        (EvalMode::PerClass, "per_class_scannet18"),
    ] {
        let r = evaluate_dirs(&dir.join("gt"), &dir.join("pred"), mode).unwrap();
        let e = &exp[set][key];
        for (got, name) in [(r.ap, "AP"), (r.ap50, "AP50"), (r.ap25, "AP25")] {
            let want = e[name].as_f64().unwrap();
            assert!(
                (got - want).abs() < 1e-9,
                "{set} {key} {name}: got {got:.17}, reference {want:.17}"
            );
        }
        match mode {
            EvalMode::ClassAgnostic => assert!(r.per_class.is_empty()),
            EvalMode::PerClass => assert_eq!(r.per_class.len(), 18),
        }
    }
}

#[test]
fn synth_s0_matches_reference() {
    check_fixture("synth_s0");
}

#[test]
fn synth_perfect_matches_reference() {
    check_fixture("synth_perfect");
}

#[test]
fn per_class_mean_is_nanmean_of_class_rows() {
    let dir = common::fixtures().join("eval/synth_s0");
    let r = evaluate_dirs(&dir.join("gt"), &dir.join("pred"), EvalMode::PerClass).unwrap();
    let valid: Vec<f64> = r
        .per_class
        .values()
        .map(|c| c.ap50)
        .filter(|v| !v.is_nan())
        .collect();
    assert!(!valid.is_empty());
    let mean = valid.iter().sum::<f64>() / valid.len() as f64;
    assert!((mean - r.ap50).abs() < 1e-12);
    for name in CLASS_LABELS {
        assert!(r.per_class.contains_key(name), "{name}");
    }
}

#[test]
fn directory_and_memory_apis_agree() {
    let dir = common::fixtures().join("eval/synth_s0");
    let scenes = read_prediction_dir(&dir.join("gt"), &dir.join("pred")).unwrap();
    assert_eq!(scenes.len(), 3);
    let refs: Vec<(&[u32], &ScenePred)> =
        scenes.iter().map(|s| (s.gt.as_slice(), &s.pred)).collect();
    for mode in [EvalMode::ClassAgnostic, EvalMode::PerClass] {
        let a = evaluate(&refs, mode).unwrap();
        let b = evaluate_dirs(&dir.join("gt"), &dir.join("pred"), mode).unwrap();
        // Debug form, so that NaN classes compare equal.
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }
}

// ---------------------------------------------------------------- synthetic scenes

/// A scene: GT values per vertex from instance sizes (class index into VALID_CLASS_IDS or a void
/// label), vertices shuffled by `perm`.
#[derive(Clone, Debug)]
struct Synth {
    gt: Vec<u32>,
    /// Per GT instance, its vertices (sorted), its NYU40 label.
    instances: Vec<(Vec<u32>, u32)>,
}

fn synth(sizes: &[(usize, u32)], void: usize, perm: &[usize]) -> Synth {
    let n = sizes.iter().map(|s| s.0).sum::<usize>() + void;
    assert_eq!(perm.len(), n);
    let mut gt = vec![0u32; n];
    let mut instances = Vec::new();
    let mut k = 0;
    for (inst, &(size, label)) in sizes.iter().enumerate() {
        let mut verts: Vec<u32> = perm[k..k + size].iter().map(|&v| v as u32).collect();
        verts.sort_unstable();
        for &v in &verts {
            gt[v as usize] = gt_value(label, inst as u32);
        }
        instances.push((verts, label));
        k += size;
    }
    for (j, &v) in perm[k..].iter().enumerate() {
        gt[v] = if j % 2 == 0 { gt_value(1, 0) } else { 0 }; // wall, unannotated
    }
    Synth { gt, instances }
}

fn perfect_preds(s: &Synth) -> ScenePred {
    ScenePred {
        instances: s
            .instances
            .iter()
            .enumerate()
            .map(|(i, (v, label))| PredInstance {
                vertices: v.clone(),
                label: *label,
                score: 0.5 + 0.01 * (i % 7) as f64,
            })
            .collect(),
    }
}

fn instances_strategy() -> impl Strategy<Value = (Vec<(usize, u32)>, usize, u64)> {
    (
        prop::collection::vec((100usize..400, 0usize..18), 1..6),
        0usize..300,
        any::<u64>(),
    )
        .prop_map(|(sizes, void, seed)| {
            (
                sizes
                    .into_iter()
                    .map(|(s, c)| (s, VALID_CLASS_IDS[c]))
                    .collect(),
                void,
                seed,
            )
        })
}

fn permutation(n: usize, seed: u64) -> Vec<usize> {
    use rand::SeedableRng;
    use rand::seq::SliceRandom;
    let mut p: Vec<usize> = (0..n).collect();
    p.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    p
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn perfect_predictions_give_ap_one((sizes, void, seed) in instances_strategy()) {
        let n = sizes.iter().map(|s| s.0).sum::<usize>() + void;
        let s = synth(&sizes, void, &permutation(n, seed));
        let p = perfect_preds(&s);
        for mode in [EvalMode::ClassAgnostic, EvalMode::PerClass] {
            let r = evaluate(&[(&s.gt, &p)], mode).unwrap();
            // Distinct scores: the step widths sum to 1 up to rounding.
            for v in [r.ap, r.ap50, r.ap25] {
                prop_assert!((v - 1.0).abs() < 1e-12, "{:?}", r);
            }
        }
    }

    /// Reordering vertices (consistently in GT and masks) and renumbering instances (keeping
    /// their id order and classes) change nothing.
    #[test]
    fn invariant_to_vertex_order_and_instance_numbering(
        (sizes, void, seed) in instances_strategy(),
        seed2 in any::<u64>(),
        offset in 0u32..500,
    ) {
        let n = sizes.iter().map(|s| s.0).sum::<usize>() + void;
        let s = synth(&sizes, void, &permutation(n, seed));
        // Noisy predictions: halves, unions of neighbours and shifted masks.
        let mut preds = Vec::new();
        for (i, (v, label)) in s.instances.iter().enumerate() {
            let half: Vec<u32> = v[..v.len() / 2 + 40].to_vec();
            preds.push(PredInstance { vertices: half, label: *label, score: 0.1 + 0.05 * i as f64 });
            if let Some((w, _)) = s.instances.get(i + 1) {
                let mut u: Vec<u32> = v.iter().chain(w.iter()).copied().collect();
                u.sort_unstable();
                preds.push(PredInstance { vertices: u, label: *label, score: 0.3 });
            }
            preds.push(PredInstance { vertices: v.clone(), label: *label, score: 0.3 });
        }
        let pred = ScenePred { instances: preds };
        let perm = permutation(n, seed2);
        let gt2: Vec<u32> = {
            let mut g = vec![0; n];
            for (v, &val) in s.gt.iter().enumerate() {
                // Instance ids shifted by a constant: same order, same classes.
                g[perm[v]] = if val % 1000 != 0 && val / 1000 != 1 { val + offset } else { val };
            }
            g
        };
        let pred2 = ScenePred {
            instances: pred.instances.iter().map(|p| {
                let mut v: Vec<u32> = p.vertices.iter().map(|&x| perm[x as usize] as u32).collect();
                v.sort_unstable();
                PredInstance { vertices: v, label: p.label, score: p.score }
            }).collect(),
        };
        for mode in [EvalMode::ClassAgnostic, EvalMode::PerClass] {
            let a = evaluate(&[(&s.gt, &pred)], mode).unwrap();
            let b = evaluate(&[(&gt2, &pred2)], mode).unwrap();
            prop_assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
    }

    #[test]
    fn no_predictions_give_zero_and_classes_without_gt_nan((sizes, void, seed) in instances_strategy()) {
        let n = sizes.iter().map(|s| s.0).sum::<usize>() + void;
        let s = synth(&sizes, void, &permutation(n, seed));
        let empty = ScenePred::default();
        let r = evaluate(&[(&s.gt, &empty)], EvalMode::ClassAgnostic).unwrap();
        prop_assert_eq!((r.ap, r.ap50, r.ap25), (0.0, 0.0, 0.0));
        let r = evaluate(&[(&s.gt, &empty)], EvalMode::PerClass).unwrap();
        prop_assert_eq!((r.ap, r.ap50, r.ap25), (0.0, 0.0, 0.0));
        for (ci, name) in CLASS_LABELS.iter().enumerate() {
            let has = sizes.iter().any(|&(_, l)| l == VALID_CLASS_IDS[ci]);
            let c = r.per_class[*name];
            if has {
                prop_assert_eq!((c.ap, c.ap50, c.ap25), (0.0, 0.0, 0.0));
            } else {
                prop_assert!(c.ap.is_nan() && c.ap50.is_nan() && c.ap25.is_nan());
            }
        }
    }
}

/// Builds one scene: GT instances by (label, range of vertices).
fn scene(n: usize, inst: &[(u32, std::ops::Range<u32>)]) -> Vec<u32> {
    let mut gt = vec![0u32; n];
    for (i, (label, r)) in inst.iter().enumerate() {
        for v in r.clone() {
            gt[v as usize] = gt_value(*label, i as u32);
        }
    }
    gt
}

fn mask(r: std::ops::Range<u32>, label: u32, score: f64) -> PredInstance {
    PredInstance {
        vertices: r.collect(),
        label,
        score,
    }
}

#[test]
fn class_without_gt_is_nan_even_with_predictions_and_its_fps_do_not_count() {
    let gt = scene(1000, &[(5, 0..200)]);
    let pred = ScenePred {
        instances: vec![mask(0..200, 5, 0.9), mask(300..500, 7, 0.99)],
    };
    let r = evaluate(&[(&gt, &pred)], EvalMode::PerClass).unwrap();
    assert_eq!(r.ap, 1.0);
    assert!(r.per_class["table"].ap.is_nan());
    assert_eq!(r.per_class["chair"].ap, 1.0);
    // Class-agnostic: the second mask lies on unannotated vertices (void) -> ignored.
    let r = evaluate(&[(&gt, &pred)], EvalMode::ClassAgnostic).unwrap();
    assert_eq!(r.ap, 1.0);
}

#[test]
fn duplicate_match_is_fp_with_lower_score_and_void_predictions_are_ignored() {
    let gt = scene(1000, &[(5, 0..200)]);
    // Exact match (0.4) and a near duplicate (0.8, IoU 190/200 > 0.9): one TP at 0.8, one FP
    // at 0.4 -> thresholds 0.4: p 1/2 r 1; 0.8: p 1 r 1 -> AP = 1 (widths 0, 1/2, 1/2).
    let pred = ScenePred {
        instances: vec![mask(0..200, 5, 0.4), mask(0..190, 5, 0.8)],
    };
    let r = evaluate(&[(&gt, &pred)], EvalMode::ClassAgnostic).unwrap();
    assert_eq!(r.ap50, 1.0);
    assert_eq!(r.ap, 1.0);
    // The GT keeps the higher score whichever mask matched first, so swapping the scores
    // gives the same curve.
    let pred_rev = ScenePred {
        instances: vec![mask(0..200, 5, 0.8), mask(0..190, 5, 0.4)],
    };
    assert_eq!(
        evaluate(&[(&gt, &pred_rev)], EvalMode::ClassAgnostic).unwrap(),
        r
    );
    // A partial mask (IoU 0.25) of a matched GT is an FP, but one scoring below every TP costs
    // nothing; a high-scoring mask on void vertices is ignored.
    let gt2 = scene(1000, &[(5, 0..200), (5, 400..600)]);
    let fp_on_object = ScenePred {
        instances: vec![
            mask(0..200, 5, 0.5),
            mask(400..450, 5, 0.1),
            mask(400..560, 5, 0.9),
        ],
    };
    let r2 = evaluate(&[(&gt2, &fp_on_object)], EvalMode::ClassAgnostic).unwrap();
    assert_eq!(r2.ap50, 1.0);
    let fp_void = ScenePred {
        instances: vec![mask(0..200, 5, 0.5), mask(700..900, 5, 0.99)],
    };
    let r3 = evaluate(&[(&gt, &fp_void)], EvalMode::ClassAgnostic).unwrap();
    assert_eq!(r3.ap, 1.0);
    let fp_real = ScenePred {
        instances: vec![mask(0..200, 5, 0.5), mask(200..450, 5, 0.99)],
    };
    let gt3 = scene(1000, &[(5, 0..200), (3, 200..220)]);
    // 200..450 hits 20 vertices of a small (<100) GT and 230 void ones: ignored share 1 -> ignored.
    assert_eq!(
        evaluate(&[(&gt3, &fp_real)], EvalMode::ClassAgnostic)
            .unwrap()
            .ap,
        1.0
    );
    let gt4 = scene(1000, &[(5, 0..200), (3, 200..450)]);
    // Against a 250-vertex GT it is a true positive of that GT instead.
    let r4 = evaluate(&[(&gt4, &fp_real)], EvalMode::ClassAgnostic).unwrap();
    assert_eq!(r4.ap, 1.0);
    // Per class, a chair prediction on a cabinet: a real FP that outranks the TP.
    let r5 = evaluate(&[(&gt4, &fp_real)], EvalMode::PerClass).unwrap();
    assert!(r5.per_class["chair"].ap50 < 1.0, "{r5:?}");
}

#[test]
fn small_predictions_and_small_gt_are_dropped() {
    // GT of 99 vertices is not evaluated; a class with only it has no GT -> NaN overall.
    let gt = scene(500, &[(5, 0..99)]);
    let pred = ScenePred {
        instances: vec![mask(0..99, 5, 0.9)],
    };
    let r = evaluate(&[(&gt, &pred)], EvalMode::ClassAgnostic).unwrap();
    assert!(r.ap.is_nan() && r.ap50.is_nan() && r.ap25.is_nan());
    // A 99-vertex prediction of a 100-vertex GT is skipped -> AP 0 (GT, no prediction).
    let gt = scene(500, &[(5, 0..100)]);
    let pred = ScenePred {
        instances: vec![mask(0..99, 5, 0.9)],
    };
    let r = evaluate(&[(&gt, &pred)], EvalMode::ClassAgnostic).unwrap();
    assert_eq!((r.ap, r.ap50, r.ap25), (0.0, 0.0, 0.0));
}

#[test]
fn all_predictions_ignored_gives_zero_not_a_crash() {
    // ScanNet PR #26 case: GT and predictions but every prediction ignored.
    let gt = scene(1000, &[(5, 0..200)]);
    let pred = ScenePred {
        instances: vec![mask(500..700, 5, 0.9)],
    };
    let r = evaluate(&[(&gt, &pred)], EvalMode::ClassAgnostic).unwrap();
    assert_eq!((r.ap, r.ap50, r.ap25), (0.0, 0.0, 0.0));
}

#[test]
fn in_memory_errors_name_scene_and_mask() {
    let gt = scene(300, &[(5, 0..200)]);
    let bad_index = ScenePred {
        instances: vec![mask(0..200, 5, 0.5), mask(200..301, 5, 0.5)],
    };
    let e = evaluate(
        &[(&gt, &ScenePred::default()), (&gt, &bad_index)],
        EvalMode::PerClass,
    )
    .unwrap_err();
    assert!(matches!(e, Error::InvalidArgument(_)));
    let msg = e.to_string();
    assert!(
        msg.contains("scene #1") && msg.contains("mask #1") && msg.contains("300"),
        "{msg}"
    );
    let nan = ScenePred {
        instances: vec![mask(0..200, 5, f64::NAN)],
    };
    let msg = evaluate(&[(&gt, &nan)], EvalMode::ClassAgnostic)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("mask #0") && msg.contains("not finite"),
        "{msg}"
    );
    let unsorted = ScenePred {
        instances: vec![PredInstance {
            vertices: vec![3, 2],
            label: 5,
            score: 0.1,
        }],
    };
    assert!(evaluate(&[(&gt, &unsorted)], EvalMode::ClassAgnostic).is_err());
}

// ---------------------------------------------------------------- files

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

fn lines(values: impl IntoIterator<Item = u32>) -> String {
    values.into_iter().map(|v| format!("{v}\n")).collect()
}

/// A GT dir with one scene of 300 vertices (chair 0..200) and a pred dir.
fn bench_dirs(pred_list: &str) -> tempfile::TempDir {
    let t = tempfile::tempdir().unwrap();
    write(
        &t.path().join("gt/s0.txt"),
        &lines(scene(300, &[(5, 0..200)])),
    );
    write(
        &t.path().join("pred/pred_mask/a.txt"),
        &lines((0..300).map(|v| u32::from(v < 200))),
    );
    write(
        &t.path().join("pred/pred_mask/short.txt"),
        &lines([0u32; 299]),
    );
    write(
        &t.path().join("pred/pred_mask/bad.txt"),
        &(lines([0u32; 150]) + "x\n" + &lines([0u32; 149])),
    );
    write(&t.path().join("pred/s0.txt"), pred_list);
    t
}

fn run(t: &tempfile::TempDir) -> foundobj_core::Result<foundobj_core::eval::EvalResult> {
    evaluate_dirs(
        &t.path().join("gt"),
        &t.path().join("pred"),
        EvalMode::PerClass,
    )
}

#[test]
fn prediction_files_parse_like_scannet() {
    let t = bench_dirs("pred_mask/a.txt 5.0 0.7\n\npred_mask/./a.txt 5 0.2\n");
    let scenes = read_prediction_dir(&t.path().join("gt"), &t.path().join("pred")).unwrap();
    // The same mask twice is one prediction with the last values.
    assert_eq!(scenes[0].pred.instances.len(), 1);
    assert_eq!(scenes[0].pred.instances[0].score, 0.2);
    assert_eq!(
        scenes[0].pred.instances[0].vertices,
        (0..200).collect::<Vec<u32>>()
    );
    assert_eq!(run(&t).unwrap().ap, 1.0);
    // A GT scene without prediction file counts as a scene without predictions.
    write(
        &t.path().join("gt/s1.txt"),
        &lines(scene(300, &[(5, 0..200)])),
    );
    let r = run(&t).unwrap();
    // One TP (p 1, r 1/2) and one hard FN: widths [1/4, 1/4] -> AP 1/2.
    assert_eq!((r.ap, r.ap50, r.ap25), (0.5, 0.5, 0.5));
    // Scoped to the predicted scenes, s1 is left out and s0 alone is perfect.
    let scoped = foundobj_core::eval::evaluate_dirs_scoped(
        &t.path().join("gt"),
        &t.path().join("pred"),
        EvalMode::PerClass,
        foundobj_core::eval::GtScope::Predicted,
    )
    .unwrap();
    assert_eq!((scoped.ap, scoped.ap50, scoped.ap25), (1.0, 1.0, 1.0));
}

#[test]
fn malformed_prediction_files_give_named_errors() {
    let cases: [(&str, &[&str]); 6] = [
        (
            "pred_mask/short.txt 5 0.5\n",
            &["short.txt", "299 lines", "300 vertices"],
        ),
        ("pred_mask/bad.txt 5 0.5\n", &["bad.txt", "line 151"]),
        ("pred_mask/a.txt 5\n", &["s0.txt", "line 1"]),
        (
            "pred_mask/a.txt 5 0.5\npred_mask/a.txt five 0.5\n",
            &["s0.txt", "line 2", "label"],
        ),
        (
            "pred_mask/a.txt 5 nan\n",
            &["s0.txt", "line 1", "not finite"],
        ),
        ("../outside.txt 5 0.5\n", &["s0.txt", "line 1", "inside"]),
    ];
    for (list, needles) in cases {
        let t = bench_dirs(list);
        let e = run(&t).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, Error::Format { .. }), "{list:?}: {msg}");
        for n in needles {
            assert!(msg.contains(n), "{list:?}: {msg} lacks {n}");
        }
    }
    let t = bench_dirs("pred_mask/missing.txt 5 0.5\n");
    let msg = run(&t).unwrap_err().to_string();
    assert!(msg.contains("missing.txt"), "{msg}");
    // A prediction file without GT scene.
    let t = bench_dirs("pred_mask/a.txt 5 0.5\n");
    write(&t.path().join("pred/s9.txt"), "pred_mask/a.txt 5 0.5\n");
    let msg = run(&t).unwrap_err().to_string();
    assert!(msg.contains("s9.txt"), "{msg}");
}

#[test]
fn iou_equal_to_threshold_does_not_match() {
    // IoU exactly 100/200 = 0.5: no match at 0.5 (strict >), a match at 0.25.
    let gt = scene(1000, &[(5, 0..200)]);
    let pred = ScenePred {
        instances: vec![mask(0..100, 5, 0.5)],
    };
    let r = evaluate(&[(&gt, &pred)], EvalMode::ClassAgnostic).unwrap();
    assert_eq!((r.ap, r.ap50, r.ap25), (0.0, 0.0, 1.0));
}

#[test]
fn ignored_share_equal_to_threshold_is_a_false_positive() {
    // P1: 100 void vertices and 100 of chair B (IoU 0.2): ignored share exactly 0.5.
    // At 0.5 it is an FP above the TP: p [1/2, 0, 1], r [1/2, 0, 0] -> AP 1/8.
    // At 0.25 it is ignored: one TP, one hard FN -> AP 1/2.
    let gt = scene(1000, &[(5, 0..200), (5, 300..700)]);
    let pred = ScenePred {
        instances: vec![mask(0..200, 5, 0.5), mask(200..400, 5, 0.9)],
    };
    let r = evaluate(&[(&gt, &pred)], EvalMode::ClassAgnostic).unwrap();
    assert_eq!(r.ap50, 0.125);
    assert_eq!(r.ap25, 0.5);
}

#[test]
fn duplicate_stays_unvisited_and_can_match_a_later_gt() {
    // At 0.25, P1 (IoU 1/3 with both GT) is a duplicate FP of A (score 0.5) and then the TP of
    // B (score 0.5, a tie with its own FP). Examples 0.5 F, 0.5 T, 0.9 T:
    // p [2/3, 1, 1], r [1, 1/2, 0], widths [1/4, 1/2, 1/4] -> AP 11/12.
    let gt = scene(1000, &[(5, 0..200), (5, 200..400)]);
    let pred = ScenePred {
        instances: vec![mask(0..200, 5, 0.9), mask(100..300, 5, 0.5)],
    };
    for mode in [EvalMode::ClassAgnostic, EvalMode::PerClass] {
        let r = evaluate(&[(&gt, &pred)], mode).unwrap();
        assert!((r.ap25 - 11.0 / 12.0).abs() < 1e-15, "{r:?}");
    }
}
