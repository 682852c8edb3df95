//! `foundobj bench quality` end to end on a tiny synthetic dataset with a tiny budget and a
//! subset of rows: report.json parses with every row asked for and finite numbers, a row with
//! the same configuration shares its run, report.md holds the table, the PNGs decode; a
//! dataset without a `val` split, an unknown row and a zero budget are refused clearly.

mod common;

use std::path::Path;

use common::{QUICK_CONFIG, json, run as foundobj, s, synth_tiny, tiny_dataset};

/// `foundobj bench quality --dataset DATASET --out OUT EXTRA…`, whatever its exit status.
fn quality(dataset: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["bench", "quality", "--dataset", s(dataset), "--out", s(out)];
    args.extend_from_slice(extra);
    foundobj(&args)
}

fn png_size(path: &Path) -> (u32, u32) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    // IHDR: width and height, big-endian, at bytes 16..24.
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    (w, h)
}

#[test]
fn writes_the_table_and_refuses_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tiny_dataset(tmp.path(), 4, 3);
    let config = tmp.path().join("bench.toml");
    std::fs::write(&config, QUICK_CONFIG).unwrap();
    let out = tmp.path().join("report");
    let rows = "superpoints,ncut,full,semantic-only,cut-cost-official,bank-20";
    let run = quality(
        &data,
        &out,
        &["--budget", "0.01", "--rows", rows, "--config", s(&config)],
    );
    assert!(
        run.status.success(),
        "bench quality failed:\n{}",
        String::from_utf8_lossy(&run.stderr)
    );

    let report = json(&out.join("report.json")).expect("report.json parses");
    let got: Vec<&str> = report["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert_eq!(got, rows.split(',').collect::<Vec<_>>());
    assert_eq!(report["train_scenes"].as_array().unwrap().len(), 3);
    assert_eq!(report["heldout_scenes"].as_array().unwrap().len(), 1);
    for row in report["rows"].as_array().unwrap() {
        let name = row["name"].as_str().unwrap();
        for split in ["train", "heldout"] {
            for col in ["ap", "ap50", "ap25"] {
                let v = row[split][col].as_f64();
                assert!(
                    v.is_some_and(|v| v.is_finite() && (0.0..=1.0).contains(&v)),
                    "{name} {split} {col}: {}",
                    row[split][col]
                );
            }
            assert!(row[split]["masks"].as_u64().is_some(), "{name} {split}");
        }
        assert!(row["heldout_s_per_scene"].as_f64().unwrap().is_finite());
        if row["kind"] == "trained" {
            assert!(row["training_s"].as_f64().unwrap() > 0.0, "{name}");
            assert!(row["config"]["train"]["split"] == "train", "{name}");
        }
    }
    let by_name = |n: &str| {
        report["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == n)
            .unwrap()
            .clone()
    };
    // Budget 0.01: full 2 iterations (200 · 0.01), ablations 1 (at least one).
    assert_eq!(by_name("full")["iterations"], 2);
    assert_eq!(by_name("semantic-only")["iterations"], 1);
    // The default rule is the reference's `or`; bank size 20 and the official cut cost are
    // its defaults: one run.
    assert_eq!(by_name("full")["config"]["reward"]["rule"], "or");
    assert_eq!(by_name("bank-20")["reuses"], "cut-cost-official");
    assert_eq!(by_name("bank-20")["run"], "runs/cut-cost-official");
    assert!(by_name("semantic-only")["reuses"].is_null());
    assert!(by_name("cut-cost-official")["reuses"].is_null());
    // The default held-out inference: the row's reward judges, and every NCut mask is kept.
    assert_eq!(report["heldout"], "reward-ncut");
    assert_eq!(report["best_of"], 4);
    assert!(
        by_name("full")["heldout"]["masks"].as_u64().unwrap()
            >= by_name("ncut")["heldout"]["masks"].as_u64().unwrap()
    );
    // Superpoints are masks on every scene.
    assert!(by_name("superpoints")["heldout"]["masks"].as_u64().unwrap() > 0);
    assert!(!by_name("full")["curves"].as_array().unwrap().is_empty());

    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("| row | train AP |"), "{md}");
    for name in rows.split(',') {
        assert!(md.contains(&format!("(`{name}`)")), "{name} missing:\n{md}");
    }
    assert!(md.contains("same run as `cut-cost-official`"), "{md}");
    assert!(md.contains("](pr_curves.png)") && md.contains("](training_curves.png)"));
    for png in ["pr_curves.png", "training_curves.png"] {
        let (w, h) = png_size(&out.join(png));
        assert!(w > 100 && h > 100, "{png}: {w}×{h}");
    }
    let scenes = report["figures"]["scenes"].as_array().unwrap();
    assert_eq!(scenes.len(), 1);
    let (w, h) = png_size(&out.join(scenes[0].as_str().unwrap()));
    assert!(w > 2 * h, "three panels side by side: {w}×{h}");
    for run in ["full", "semantic-only"] {
        let dir = out.join("runs").join(run);
        assert!(dir.join("config.toml").is_file() && dir.join("metrics.csv").is_file());
        assert!(json(&dir.join("heldout.json")).is_some(), "{run}");
    }
    assert!(
        !out.join("runs/bank-20").exists(),
        "a reused run has no folder of its own"
    );

    // A second run into the same folder is refused without --force.
    let again = quality(&data, &out, &["--rows", "superpoints"]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--force"));

    // A dataset without a val split.
    let no_val = tmp.path().join("noval");
    synth_tiny(&no_val, &["--scenes", "1", "--val-scenes", "0"]);
    let refused = quality(&no_val, &tmp.path().join("r2"), &["--rows", "superpoints"]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("\"val\""), "{err}");
    assert!(!tmp.path().join("r2/report.json").exists());

    // Unknown rows and a zero budget.
    let refused = quality(&data, &tmp.path().join("r3"), &["--rows", "full,nope"]);
    assert!(String::from_utf8_lossy(&refused.stderr).contains("unknown row \"nope\""));
    let refused = quality(&data, &tmp.path().join("r3"), &["--budget", "0"]);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--budget"));
}
