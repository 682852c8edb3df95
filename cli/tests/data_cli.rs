//! The data commands of the `foundobj` binary end to end: synth → inspect → baselines → eval,
//! superpoints and dbscan on the reference fixtures, and their errors. (Scanned rooms, whose
//! features `foundobj-torch` projects, are tested with it: `cli-torch/tests/features_cli.rs`.)

#[path = "support/bin.rs"]
mod bin;

use std::path::{Path, PathBuf};

use bin::path;

fn fixtures() -> PathBuf {
    std::env::var_os("FOUNDOBJ_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures"))
}

/// The binary under test.
const FOUNDOBJ: &str = env!("CARGO_BIN_EXE_foundobj");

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
    bin::ok(FOUNDOBJ, &synth);
    let again = bin::run(FOUNDOBJ, &synth);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));

    let inspect = bin::ok(FOUNDOBJ, &["inspect", path(&data)]);
    assert!(
        inspect.contains("scene0000_00") && inspect.contains("scene0001_00"),
        "{inspect}"
    );
    assert!(inspect.contains("all scenes valid"), "{inspect}");

    let mut ap50 = Vec::new();
    for baseline in ["ncut", "superpoints"] {
        let pred = dir.path().join(baseline);
        bin::ok(
            FOUNDOBJ,
            &[
                "baseline",
                baseline,
                "--dataset",
                path(&data),
                "--out",
                path(&pred),
            ],
        );
        assert!(pred.join("scene0000_00.txt").is_file());
        let gt = data.join("gt");
        let json = bin::ok(
            FOUNDOBJ,
            &["eval", "--gt", path(&gt), "--pred", path(&pred), "--json"],
        );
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

    // The same synthesis with one scene, over the existing folder.
    let mut one = synth.to_vec();
    let scenes = one.iter().position(|a| *a == "--scenes").unwrap() + 1;
    one[scenes] = "1";
    one.push("--force");
    bin::ok(FOUNDOBJ, &one);
    let inspect = bin::ok(FOUNDOBJ, &["inspect", path(&data)]);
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
    bin::ok(
        FOUNDOBJ,
        &["superpoints", "--mesh", path(&mesh), "--out", path(&out)],
    );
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
    bin::ok(
        FOUNDOBJ,
        &[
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
        ],
    );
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
    let out = bin::run(
        FOUNDOBJ,
        &[
            "dbscan",
            "--points",
            path(&txt),
            "--eps",
            "0.1",
            "--min-samples",
            "2",
            "--out",
            path(&labels),
        ],
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("bad.txt:2") && err.contains("3 coordinates"),
        "{err}"
    );
}
