//! The data commands of the `foundobj` binary end to end: synth → inspect → baselines → eval,
//! superpoints and dbscan on the reference fixtures, and their errors; scanned rooms with
//! their frames, projected features and realism report.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use foundobj_core::dataset::Dataset;

fn fixtures() -> PathBuf {
    std::env::var_os("FOUNDOBJ_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures"))
}

fn foundobj(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_foundobj"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = foundobj(args);
    assert!(
        out.status.success(),
        "foundobj {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn synth_inspect_baselines_eval() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("synth");
    let synth = [
        "synth",
        "scenes",
        "--out",
        path(&data),
        "--scenes",
        "2",
        "--seed",
        "3",
        "--fidelity",
        "parts",
        "--min-points",
        "20000",
        "--max-points",
        "25000",
    ];
    ok(&synth);
    let again = foundobj(&synth);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));

    let inspect = ok(&["inspect", path(&data)]);
    assert!(
        inspect.contains("scene0000_00") && inspect.contains("scene0001_00"),
        "{inspect}"
    );
    assert!(inspect.contains("all scenes valid"), "{inspect}");

    let mut ap50 = Vec::new();
    for baseline in ["ncut", "superpoints"] {
        let pred = dir.path().join(baseline);
        ok(&[
            "baseline",
            baseline,
            "--dataset",
            path(&data),
            "--out",
            path(&pred),
        ]);
        assert!(pred.join("scene0000_00.txt").is_file());
        let gt = data.join("gt");
        let json = ok(&["eval", "--gt", path(&gt), "--pred", path(&pred), "--json"]);
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        for key in ["ap", "ap50", "ap25"] {
            let x = v[key].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&x), "{baseline} {key} = {x}");
        }
        ap50.push(v["ap50"].as_f64().unwrap());
    }
    // The semantic NCut masks must beat single superpoints by far on these rooms.
    assert!(
        ap50[0] > ap50[1] + 0.1,
        "ncut AP50 {} vs superpoints {}",
        ap50[0],
        ap50[1]
    );

    ok(&[
        "synth",
        "scenes",
        "--out",
        path(&data),
        "--scenes",
        "1",
        "--seed",
        "3",
        "--fidelity",
        "parts",
        "--min-points",
        "20000",
        "--max-points",
        "25000",
        "--force",
    ]);
    let inspect = ok(&["inspect", path(&data)]);
    assert!(
        !inspect.contains("scene0001_00"),
        "--force must replace the dataset: {inspect}"
    );
}

#[test]
fn superpoints_reproduce_the_segmentator_fixture() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bunny.segs.json");
    let mesh = fixtures().join("meshes/bunny.ply");
    ok(&["superpoints", "--mesh", path(&mesh), "--out", path(&out)]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let segs: Vec<u64> = v["segIndices"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_u64().unwrap())
        .collect();
    let expected: Vec<u64> =
        std::fs::read_to_string(fixtures().join("segmentator/bunny.k0.01_m20.canon.txt"))
            .unwrap()
            .split_whitespace()
            .map(|s| s.parse().unwrap())
            .collect();
    assert_eq!(segs.len(), expected.len());
    // Same partition: the map from our ids to the fixture's is a bijection.
    let mut fwd = std::collections::HashMap::new();
    let mut back = std::collections::HashMap::new();
    for (&a, &b) in segs.iter().zip(&expected) {
        assert_eq!(*fwd.entry(a).or_insert(b), b);
        assert_eq!(*back.entry(b).or_insert(a), a);
    }
    assert_eq!(fwd.len(), 80);
}

#[test]
fn dbscan_reproduces_scikit_learn_and_rejects_bad_files() {
    let dir = tempfile::tempdir().unwrap();
    let (labels, core) = (dir.path().join("labels.txt"), dir.path().join("core.txt"));
    let mesh = fixtures().join("meshes/chair24765.ply");
    ok(&[
        "dbscan",
        "--points",
        path(&mesh),
        "--eps",
        "0.03",
        "--min-samples",
        "8",
        "--out",
        path(&labels),
        "--core-out",
        path(&core),
    ]);
    for (ours, theirs) in [(&labels, "labels"), (&core, "core")] {
        let expected = fixtures().join(format!("dbscan/chair24765.eps0.03_min8.{theirs}.txt"));
        let read = |p: &Path| -> Vec<i64> {
            std::fs::read_to_string(p)
                .unwrap()
                .split_whitespace()
                .map(|s| s.parse().unwrap())
                .collect()
        };
        assert_eq!(read(ours), read(&expected), "{theirs}");
    }

    let txt = dir.path().join("bad.txt");
    std::fs::write(&txt, "0 0 0\n1 2\n").unwrap();
    let out = foundobj(&[
        "dbscan",
        "--points",
        path(&txt),
        "--eps",
        "0.1",
        "--min-samples",
        "2",
        "--out",
        path(&labels),
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.txt:2") && err.contains("3 coordinates"),
        "{err}"
    );
}

/// `foundobj synth scenes --fidelity scan` end to end: rooms scanned and fused, frames and
/// simulated feature maps on disk, the scenes' features projected from them, the realism
/// report within its bands, and a dataset from another generator version refused.
#[test]
fn scanned_rooms_get_projected_features_and_a_realism_report_in_band() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("scan");
    ok(&[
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
    ]);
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

    let report: serde_json::Value = serde_json::from_str(&ok(&[
        "synth",
        "report",
        "--dataset",
        path(&data),
        "--json",
    ]))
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
    let text = ok(&["synth", "report", "--dataset", path(&data)]);
    assert!(text.contains("NCut on "), "{text}");
    assert!(
        text.contains("superpoints straddling") && text.contains("NCut baseline"),
        "{text}"
    );

    // The projection is resumable: a second run skips every scene.
    let frames = data.join("frames");
    let project = || {
        foundobj(&[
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
        ])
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
    ok(&[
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
    ]);
    assert_eq!(Dataset::open(&plain).unwrap().manifest().feature_dim, 0);
    let scene_frames = plain.join("frames").join("scene0000_00");
    assert!(scene_frames.join("depth").is_dir() && !scene_frames.join("features").exists());
    let text = ok(&["synth", "report", "--dataset", path(&plain)]);
    assert!(
        text.contains("NCut baseline: needs semantic features"),
        "{text}"
    );
    // The parts generator's size flags are refused for a scan rather than ignored.
    let out = foundobj(&[
        "synth",
        "scenes",
        "--out",
        path(&dir.path().join("sized")),
        "--min-points",
        "20000",
    ]);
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
