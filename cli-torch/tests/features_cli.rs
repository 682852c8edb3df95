//! `foundobj features project` end to end on rendered RGB-D frames (OpenScene layout) with the
//! built-in `rgb` extractor: scene files get `sp_feature`, dataset.toml the feature dimension,
//! a scene without frames is listed in `without_features`, the unobserved superpoint is zero
//! and flagged in the record, and a second run resumes (skips the done scene).

#[path = "../../models/tests/support/rgbd_scene.rs"]
mod rgbd_scene;

use std::process::Command;

use foundobj_core::dataset::{Dataset, DatasetManifest};
use foundobj_core::features::record::read_record;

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
        let out = Command::new(env!("CARGO_BIN_EXE_foundobj"))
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
