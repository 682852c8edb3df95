//! The scoring core on a hand-built scene: gates, the semantic path, banks, errors.

mod common;

use foundobj_core::cutcost::{CutCostConfig, StoreBank, StoreMask};
use foundobj_scoring::Error;
use foundobj_scoring::{Candidate, Gate, RewardRule, SceneBank, ScoringConfig, ScoringCore};

fn semantic_core(config: ScoringConfig) -> ScoringCore {
    let core = ScoringCore::new(ScoringConfig {
        rule: RewardRule::SemanticOnly,
        ..config
    })
    .unwrap();
    core.load_scene("a", common::scene("a", true)).unwrap();
    core.load_scene("plain", common::scene("plain", false))
        .unwrap();
    core
}

fn cand(scene: &str, superpoints: Vec<u32>) -> Candidate {
    Candidate {
        scene: scene.into(),
        superpoints,
    }
}

#[test]
fn a_rule_with_the_geometric_path_needs_a_centre_field() {
    for rule in [RewardRule::Or, RewardRule::And, RewardRule::GeometricOnly] {
        let err = ScoringCore::new(ScoringConfig {
            rule,
            ..Default::default()
        })
        .unwrap_err();
        assert!(matches!(err, Error::FailedPrecondition(_)), "{err}");
        assert!(err.to_string().contains("centre field"), "{err}");
    }
}

#[test]
fn scene_info_counts_possible_superpoints_and_edges() {
    let core = semantic_core(Default::default());
    let info = core.scene_info("a").unwrap();
    assert_eq!(info.num_superpoints, common::FLOOR as usize + 1);
    assert_eq!(
        info.num_possible,
        common::FLOOR as usize,
        "the floor is not possible"
    );
    assert_eq!(info.feature_dim, common::DIM);
    assert!(info.num_edges > 0);
    assert_eq!(core.scene_info("plain").unwrap().feature_dim, 0);
}

#[test]
fn a_whole_object_earns_the_semantic_reward_with_evidence() {
    let core = semantic_core(Default::default());
    let r = core
        .score(&[cand("a", common::object(2))])
        .remove(0)
        .unwrap();
    assert!(r.success);
    assert_eq!(r.reward, 10.0);
    let e = &r.evidence.eligibility;
    assert!(e.eligible && e.failed_gate.is_none());
    assert_eq!(e.voxels, 4 * 250);
    assert_eq!(e.possible_superpoints, 4);
    assert!((e.extent_xy - 0.78).abs() < 1e-4, "{}", e.extent_xy);
    assert!((e.extent_z - 0.48).abs() < 1e-4, "{}", e.extent_z);
    let s = r.evidence.semantic.unwrap();
    assert!(s.pass && !s.degenerate);
    assert_eq!(s.threshold, 0.5);
    assert_eq!(s.bank_rank, Some(1), "a success is stored in the bank");
    assert_eq!(s.bank_len, 1);
    assert!(r.evidence.geometric.is_none());
}

#[test]
fn every_gate_is_named() {
    let core = semantic_core(Default::default());
    let cases = [
        (vec![common::FLOOR], Gate::TooFewVoxels),
        (vec![0], Gate::TooFewSuperpoints),
        ((0..32).collect(), Gate::TooManyVoxels),
        ((0..20).collect(), Gate::ExtentXyTooLarge),
    ];
    for (sp, gate) in cases {
        let r = core.score(&[cand("a", sp.clone())]).remove(0).unwrap();
        assert!(!r.success, "{sp:?}");
        assert_eq!(r.reward, -1.0);
        assert_eq!(r.evidence.eligibility.failed_gate, Some(gate), "{sp:?}");
        assert!(
            r.evidence.semantic.is_none(),
            "ineligible candidates skip both paths"
        );
    }
    // Two strips: 500 voxels but 0.38 m wide.
    let narrow = ScoringCore::new(ScoringConfig {
        rule: RewardRule::SemanticOnly,
        eligibility: foundobj_scoring::EligibilityConfig {
            min_superpoints: 2,
            ..Default::default()
        },
        ..Default::default()
    })
    .unwrap();
    narrow.load_scene("a", common::scene("a", true)).unwrap();
    let r = narrow.score(&[cand("a", vec![0, 1])]).remove(0).unwrap();
    assert_eq!(
        r.evidence.eligibility.failed_gate,
        Some(Gate::ExtentXyTooSmall)
    );
}

#[test]
fn bad_candidates_are_invalid_arguments_naming_the_problem() {
    let core = semantic_core(Default::default());
    let cases = [
        (cand("a", vec![]), "no superpoints"),
        (cand("a", vec![1, 2, 1]), "appears more than once"),
        (cand("a", vec![1, 999]), "out of range"),
        (cand("plain", vec![1, 2, 3]), "no semantic features"),
    ];
    for (c, needle) in cases {
        let err = core.check(std::slice::from_ref(&c)).unwrap_err();
        assert!(matches!(err, Error::InvalidArgument(_)), "{err}");
        assert!(
            err.to_string().contains(needle),
            "{err} should say {needle}"
        );
        assert!(err.to_string().contains("candidate 0"), "{err}");
        let scored = core.score(&[c]).remove(0).unwrap_err();
        assert!(scored.to_string().contains(needle), "{scored}");
    }
    let err = core.check(&[cand("nowhere", vec![1])]).unwrap_err();
    assert!(matches!(err, Error::NotFound(_)), "{err}");
    assert!(
        core.bank("a").unwrap().entries.is_empty(),
        "errors change nothing"
    );
}

#[test]
fn the_official_bank_fills_and_then_sets_the_threshold() {
    let core = semantic_core(Default::default());
    let results = core.score(
        &common::windows()
            .into_iter()
            .map(|w| cand("a", w))
            .collect::<Vec<_>>(),
    );
    let results: Vec<_> = results.into_iter().map(Result::unwrap).collect();
    let bank = core.bank("a").unwrap();
    assert_eq!(bank.entries.len(), 20);
    let threshold = core.bank_threshold("a").unwrap();
    let largest = bank.entries.iter().map(|e| e.cost).fold(f64::MIN, f64::max);
    assert_eq!(threshold, largest, "a full bank's bar is its largest cost");
    // Every success was judged against the bar in force at its time.
    for r in &results {
        let s = r.evidence.semantic.as_ref().unwrap();
        assert_eq!(r.success, s.pass);
        assert_eq!(s.pass, !s.degenerate && s.cost <= s.threshold);
    }
    assert_eq!(core.reset_bank(Some("a")).unwrap(), 1);
    assert!(core.bank("a").unwrap().entries.is_empty());
}

#[test]
fn success_at_the_default_threshold_does_not_tighten_with_the_bank() {
    let core = semantic_core(Default::default());
    let windows: Vec<_> = common::windows()
        .into_iter()
        .map(|w| cand("a", w))
        .collect();
    // Fill the bank, then judge the same regions again against its tighter bar.
    core.score(&windows);
    let threshold = core.bank_threshold("a").unwrap();
    assert!(
        threshold < 0.5,
        "the full bank tightens the bar: {threshold}"
    );
    let results: Vec<_> = core
        .score(&windows)
        .into_iter()
        .map(Result::unwrap)
        .collect();
    let mut only_at_default = 0;
    for r in &results {
        let s = r.evidence.semantic.as_ref().unwrap();
        assert_eq!(s.pass_at_default, !s.degenerate && s.cost <= 0.5);
        assert_eq!(r.success_at_default, s.pass_at_default);
        assert!(!r.success || r.success_at_default, "{r:?}");
        only_at_default += usize::from(r.success_at_default && !r.success);
    }
    assert!(
        only_at_default > 0,
        "some regions pass the default bar but not the bank's"
    );
}

#[test]
fn a_brought_bank_sets_the_bar_and_no_bank_of_the_core_changes() {
    let core = semantic_core(Default::default());
    let windows: Vec<Vec<u32>> = common::windows();
    // What the windows cost against an empty bank.
    let judged: Vec<(f64, bool)> = ScoringCore::score(
        &semantic_core(ScoringConfig {
            update_banks: false,
            ..Default::default()
        }),
        &windows
            .iter()
            .map(|w| cand("a", w.clone()))
            .collect::<Vec<_>>(),
    )
    .into_iter()
    .map(|r| {
        let s = r.unwrap().evidence.semantic.unwrap();
        (s.cost, s.degenerate)
    })
    .collect();
    let costs: Vec<f64> = judged.iter().map(|j| j.0).collect();
    // A store of 20 windows, all semantic: the bar is their largest cost.
    let chosen: Vec<usize> = (0..windows.len())
        .filter(|&i| !judged[i].1)
        .take(20)
        .collect();
    assert_eq!(chosen.len(), 20);
    let stored: Vec<StoreMask> = chosen
        .iter()
        .map(|&i| StoreMask {
            region: windows[i].clone(),
            score: 0.5,
        })
        .collect();
    let bar = chosen.iter().map(|&i| costs[i]).fold(f64::MIN, f64::max);
    let brought = SceneBank {
        scene: "a".into(),
        bank: StoreBank {
            masks: stored,
            store_masks: 20,
        },
    };
    let candidates: Vec<Candidate> = windows.iter().map(|w| cand("a", w.clone())).collect();
    let results = core.score_with_banks(&candidates, std::slice::from_ref(&brought));
    for (r, cost) in results.into_iter().zip(&costs) {
        let s = r.unwrap().evidence.semantic.unwrap();
        assert_eq!(s.threshold, bar);
        assert_eq!(s.cost, *cost);
        assert_eq!(s.pass, !s.degenerate && s.cost <= bar);
        assert_eq!(s.bank_len, 20);
    }
    assert!(
        core.bank("a").unwrap().entries.is_empty(),
        "the core's own bank is untouched"
    );
    // A store with a non-semantic mask beside them keeps the default bar.
    let mut mixed = brought.clone();
    mixed.bank.store_masks = 21;
    let r = core
        .score_with_banks(&candidates[..1], &[mixed])
        .remove(0)
        .unwrap();
    assert_eq!(r.evidence.semantic.unwrap().threshold, 0.5);
    // A brought bank that names a superpoint the scene lacks is refused by name.
    let mut bad = brought;
    bad.bank.masks[3].region = vec![10_000];
    let e = core
        .score_with_banks(&candidates[..1], &[bad])
        .remove(0)
        .unwrap_err();
    assert!(matches!(e, Error::InvalidArgument(_)), "{e}");
    assert!(e.to_string().contains("mask 3"), "{e}");
}

#[test]
fn read_only_banks_stay_empty_and_snapshots_round_trip() {
    let core = semantic_core(ScoringConfig {
        update_banks: false,
        ..Default::default()
    });
    core.score(&[cand("a", common::object(0))])
        .remove(0)
        .unwrap();
    assert!(core.bank("a").unwrap().entries.is_empty());

    let paper = semantic_core(ScoringConfig {
        cut_cost: CutCostConfig::paper(),
        ..Default::default()
    });
    for w in common::windows() {
        paper.score(&[cand("a", w)]).remove(0).unwrap();
    }
    let banks = paper.snapshot_banks();
    assert_eq!(banks["a"].entries.len(), 20);
    let fresh = ScoringCore::new(ScoringConfig {
        rule: RewardRule::SemanticOnly,
        cut_cost: CutCostConfig::paper(),
        ..Default::default()
    })
    .unwrap();
    fresh.restore_banks(banks.clone()).unwrap();
    fresh.load_scene("a", common::scene("a", true)).unwrap();
    assert_eq!(
        fresh.bank("a").unwrap(),
        banks["a"],
        "a pending snapshot applies on load"
    );
    // A snapshot of the other variant is refused.
    let official = semantic_core(Default::default());
    assert!(official.restore_banks(banks).is_err());
}

#[test]
fn a_scoring_config_with_bad_verification_thresholds_is_refused_by_name() {
    let text = "rule = \"semantic-only\"\n[verify]\nmin_moved_share = 1.5\n";
    let config: ScoringConfig = toml::from_str(text).unwrap();
    assert_eq!(config.verify.min_moved_share, 1.5);
    let Err(err) = ScoringCore::new(config) else {
        panic!("a moved share of 1.5 was accepted");
    };
    assert!(matches!(err, Error::InvalidArgument(_)), "{err}");
    assert!(err.to_string().contains("min_moved_share 1.5"), "{err}");
    let ok: ScoringConfig = toml::from_str("[verify]\nmin_moved_share = 0.9\n").unwrap();
    assert!(ok.validate().is_ok());
}
