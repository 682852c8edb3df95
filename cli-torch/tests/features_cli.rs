//! `foundobj features project` end to end on rendered RGB-D frames (OpenScene layout) with the
//! built-in `rgb` extractor: scene files get `sp_feature`, dataset.toml the feature dimension,
//! a scene without frames is listed in `without_features`, the unobserved superpoint is zero
//! and flagged in the record, and a second run resumes (skips the done scene); and scanned
//! rooms (`synth scenes --fidelity scan`) with their frames, simulated maps, projected features
//! and realism report.

#[path = "../../models/tests/support/rgbd_scene.rs"]
mod rgbd_scene;

#[path = "../../cli/tests/support/bin.rs"]
mod bin;

use std::process::Command;

use bin::path;
use foundobj_core::dataset::{Dataset, DatasetManifest};
use foundobj_core::features::record::read_record;

/// The binary under test (`foundobj-torch` takes every `foundobj` command line).
const FOUNDOBJ: &str = env!("CARGO_BIN_EXE_foundobj-torch");

#[test]
fn project_writes_features_and_resumes() {
    let dir = tempfile::tempdir().unwrap();
    let s = rgbd_scene::build(0.04, (64, 48));
    let frames = dir.path().join("frames");
    rgbd_scene::write_frames(&frames, &s);
    let root = dir.path().join("data");
    let mut dataset = Dataset::create(
        &root,
        DatasetManifest {
            name: "rgbd".into(),
            feature_dim: 0,
            provenance: "test".into(),
            splits: Default::default(),
            without_features: Vec::new(),
            synth_generator: None,
        },
    )
    .unwrap();
    let mut other = s.scene.clone();
    other.name = "scene0001_00".into();
    for scene in [&s.scene, &other] {
        dataset.write_scene(scene).unwrap();
        dataset.add_to_split("train", &scene.name);
    }
    dataset.save_manifest().unwrap();

    let run = || {
        let out = Command::new(env!("CARGO_BIN_EXE_foundobj-torch"))
            .args(["features", "project", "--dataset"])
            .arg(&root)
            .arg("--frames")
            .arg(&frames)
            .args(["--extractor", "rgb", "--rgb-patch", "4", "--device", "cpu"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "features project failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let first = run();
    assert!(
        first.contains("1 scene(s) projected, 0 already done, 1 without features"),
        "{first}"
    );

    let dataset = Dataset::open(&root).unwrap();
    assert_eq!(dataset.manifest().feature_dim, 6);
    assert_eq!(dataset.manifest().without_features, vec!["scene0001_00"]);
    let scene = dataset.load_scene("scene0000_00").unwrap();
    let f = scene.sp_feature.unwrap();
    assert_eq!((f.rows, f.dim), (6, 6));
    let hidden = rgbd_scene::HIDDEN_SUPERPOINT as usize;
    assert!(f.row(hidden).iter().all(|&x| x == 0.0));
    for sp in (0..6).filter(|&sp| sp != hidden) {
        assert!(
            f.row(sp).iter().any(|&x| x != 0.0),
            "superpoint {sp} has no feature"
        );
    }
    let record = read_record(&root, "scene0000_00").unwrap().unwrap();
    assert_eq!(
        record.unobserved_superpoints,
        vec![rgbd_scene::HIDDEN_SUPERPOINT]
    );
    assert_eq!(record.feature_dim, 6);
    assert!(
        dataset
            .load_scene("scene0001_00")
            .unwrap()
            .sp_feature
            .is_none()
    );

    let second = run();
    assert!(
        second.contains("0 scene(s) projected, 1 already done"),
        "{second}"
    );
}

/// `foundobj synth scenes --fidelity scan` end to end: rooms scanned and fused, frames and
/// simulated feature maps on disk, the scenes' features projected from them, the realism
/// report within its bands, and a dataset from another generator version refused.
#[test]
fn scanned_rooms_get_projected_features_and_a_realism_report_in_band() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("scan");
    bin::ok(
        FOUNDOBJ,
        &[
            "synth",
            "scenes",
            "--out",
            path(&data),
            "--scenes",
            "3",
            "--fidelity",
            "scan",
            "--scan-frames",
            "48",
        ],
    );
    let dataset = Dataset::open(&data).unwrap();
    assert_eq!(dataset.manifest().feature_dim, 32);
    assert_eq!(
        dataset.manifest().synth_generator.as_deref(),
        Some("scan-1")
    );
    for name in dataset.scene_names() {
        let scene = dataset.load_scene(&name).unwrap();
        let f = scene.sp_feature.as_ref().expect("projected features");
        assert_eq!((f.rows, f.dim), (scene.num_superpoints(), 32));
        assert!(data.join("frames").join(&name).join("features").is_dir());
        assert!(data.join("features").join(format!("{name}.json")).is_file());
    }

    let report: serde_json::Value = serde_json::from_str(&bin::ok(
        FOUNDOBJ,
        &["synth", "report", "--dataset", path(&data), "--json"],
    ))
    .unwrap();
    let straddling = report["straddling_superpoints"].as_f64().unwrap();
    assert!(straddling >= 0.03, "straddling {straddling}");
    let share = |kind: &str| {
        report["cosine"]
            .as_array()
            .unwrap()
            .iter()
            .find(|k| k["kind"] == kind)
            .map(|k| k["above_threshold"].as_f64().unwrap())
    };
    let same = share("same_instance").expect("adjacent pairs on one object");
    assert!(
        (0.6..=0.97).contains(&same),
        "same instance above 0.8: {same}"
    );
    let unrelated = share("unrelated").expect("adjacent pairs of unrelated classes");
    assert!(unrelated < 0.15, "unrelated above 0.8: {unrelated}");
    assert!(report["ncut"]["ap50"].as_f64().unwrap() > 0.0);
    let text = bin::ok(FOUNDOBJ, &["synth", "report", "--dataset", path(&data)]);
    assert!(text.contains("NCut on "), "{text}");
    assert!(
        text.contains("superpoints straddling") && text.contains("NCut baseline"),
        "{text}"
    );

    // The projection is resumable: a second run skips every scene.
    let frames = data.join("frames");
    let project = || {
        bin::run(
            FOUNDOBJ,
            &[
                "features",
                "project",
                "--dataset",
                path(&data),
                "--frames",
                path(&frames),
                "--extractor",
                "precomputed",
                "--device",
                "cpu",
            ],
        )
    };
    let out = project();
    assert!(out.status.success());
    let rerun = String::from_utf8(out.stdout).unwrap();
    assert!(
        rerun.contains("0 scene(s) projected, 3 already done"),
        "{rerun}"
    );

    // Without images: frames but no maps, no features, and a report without NCut.
    let plain = dir.path().join("plain");
    bin::ok(
        FOUNDOBJ,
        &[
            "synth",
            "scenes",
            "--out",
            path(&plain),
            "--scenes",
            "1",
            "--feature-dim",
            "0",
            "--scan-frames",
            "24",
        ],
    );
    assert_eq!(Dataset::open(&plain).unwrap().manifest().feature_dim, 0);
    let scene_frames = plain.join("frames").join("scene0000_00");
    assert!(scene_frames.join("depth").is_dir() && !scene_frames.join("features").exists());
    let text = bin::ok(FOUNDOBJ, &["synth", "report", "--dataset", path(&plain)]);
    assert!(
        text.contains("NCut baseline: needs semantic features"),
        "{text}"
    );
    // The parts generator's size flags are refused for a scan rather than ignored.
    let out = bin::run(
        FOUNDOBJ,
        &[
            "synth",
            "scenes",
            "--out",
            path(&dir.path().join("sized")),
            "--min-points",
            "20000",
        ],
    );
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--fidelity parts"));

    // A dataset from another generator version is refused, with the command to regenerate.
    let manifest = data.join("dataset.toml");
    let text = std::fs::read_to_string(&manifest).unwrap();
    std::fs::write(&manifest, text.replace("\"scan-1\"", "\"scan-0\"")).unwrap();
    let out = project();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("scan-0") && err.contains("foundobj synth scenes --out"),
        "{err}"
    );
}
