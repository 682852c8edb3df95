//! `foundobj train --single-process` and `foundobj export` end to end on a small synthetic
//! dataset: the label-free guarantee (the same pseudo labels with `gt/` removed), resuming,
//! and exporting the pseudo masks so that `foundobj eval` reproduces the run's own AP.

use std::path::Path;

mod common;
use common::{QUICK_CONFIG, foundobj, run, s, tiny_dataset};

fn pseudo_files(run: &Path) -> Vec<(String, String)> {
    let mut files: Vec<(String, String)> = std::fs::read_dir(run.join("pseudo"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().to_string(),
                std::fs::read_to_string(&p).unwrap(),
            )
        })
        .collect();
    files.sort();
    files
}

#[test]
fn label_free_resumable_and_exportable() {
    let tmp = tempfile::tempdir().unwrap();
    let with_gt = tiny_dataset(tmp.path(), 2, 3);
    // The same dataset without ground truth.
    let without_gt = tmp.path().join("without_gt");
    std::fs::create_dir_all(without_gt.join("scenes")).unwrap();
    std::fs::copy(
        with_gt.join("dataset.toml"),
        without_gt.join("dataset.toml"),
    )
    .unwrap();
    for e in std::fs::read_dir(with_gt.join("scenes")).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, without_gt.join("scenes").join(p.file_name().unwrap())).unwrap();
    }
    assert!(with_gt.join("gt").is_dir() && !without_gt.join("gt").exists());
    let config = tmp.path().join("quick.toml");
    std::fs::write(&config, QUICK_CONFIG).unwrap();

    let run_a = tmp.path().join("run_a");
    let run_b = tmp.path().join("run_b");
    let mut summaries = Vec::new();
    for (data, run) in [(&with_gt, &run_a), (&without_gt, &run_b)] {
        let out = foundobj(&[
            "train",
            "--single-process",
            "--dataset",
            s(data),
            "--out",
            s(run),
            "--config",
            s(&config),
            "--iterations",
            "3",
            "--seed",
            "5",
            "--eval-every",
            "1",
        ]);
        summaries.push(String::from_utf8_lossy(&out.stdout).to_string());
    }
    // The summary shows the agent-only AP of every evaluation (only with GT).
    assert!(
        summaries[0].contains("agent-only AP50 by evaluation: ")
            && summaries[0].matches("(it ").count() == 3,
        "{}",
        summaries[0]
    );
    assert!(
        !summaries[1].contains("agent-only AP50"),
        "{}",
        summaries[1]
    );
    let (a, b) = (pseudo_files(&run_a), pseudo_files(&run_b));
    assert_eq!(a, b, "pseudo labels differ with and without gt/");
    let ncut = |run: &Path| std::fs::read_dir(run.join("pseudo/ncut")).unwrap().count();
    assert_eq!(ncut(&run_a), 2);
    assert_eq!(ncut(&run_b), 2);

    // metrics.csv: header with the columns, one row per iteration, AP only with GT.
    let metrics = std::fs::read_to_string(run_a.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    for col in [
        "success_rate",
        "success_rate_at_default",
        "mean_episode_length",
        "mean_return",
        "loss",
        "entropy_seed",
        "entropy_merge",
        "pseudo_masks",
        "iter_per_s",
        "pseudo_ap50",
    ] {
        assert!(header.contains(&col), "metrics.csv lacks {col}");
    }
    assert_eq!(metrics.lines().count(), 4);
    let ap50 = header.iter().position(|c| *c == "pseudo_ap50").unwrap();
    let cell = |text: &str, row: usize| {
        text.lines()
            .nth(row)
            .unwrap()
            .split(',')
            .nth(ap50)
            .unwrap()
            .to_string()
    };
    assert!(!cell(&metrics, 1).is_empty() && !cell(&metrics, 3).is_empty());
    let metrics_b = std::fs::read_to_string(run_b.join("metrics.csv")).unwrap();
    assert!(cell(&metrics_b, 3).is_empty(), "no AP without gt/");
    assert!(run_a.join("eval.json").is_file() && !run_b.join("eval.json").exists());
    assert!(run_a.join("plots/success.png").is_file());
    // The reward diagnostics (evaluation only): every iteration with gt/, never without, and
    // every other column the same either way (they change nothing in training).
    let column = |text: &str, name: &str| -> Vec<String> {
        let i = header.iter().position(|c| *c == name).unwrap();
        text.lines()
            .skip(1)
            .map(|l| l.split(',').nth(i).unwrap().to_string())
            .collect()
    };
    for name in ["accepted_geometric", "accepted_semantic", "accepted_both"] {
        assert!(
            column(&metrics, name).iter().all(|v| !v.is_empty()),
            "{name}"
        );
        assert!(
            column(&metrics_b, name).iter().all(String::is_empty),
            "{name}"
        );
    }
    for name in ["success_rate", "loss", "pseudo_masks", "candidates_scored"] {
        assert_eq!(column(&metrics, name), column(&metrics_b, name), "{name}");
    }
    let eval: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_a.join("eval.json")).unwrap()).unwrap();
    assert_eq!(eval["reward"]["iterations"], 3, "{eval}");
    assert!(
        run_a.join("plots/reward.png").is_file() || eval["reward"]["precision50"]["all"].is_null()
    );

    // Resume to 5 iterations: rows 1..5, checkpoint at 5.
    foundobj(&[
        "train",
        "--single-process",
        "--out",
        s(&run_b),
        "--resume",
        "--iterations",
        "5",
    ]);
    let metrics_b = std::fs::read_to_string(run_b.join("metrics.csv")).unwrap();
    let its: Vec<String> = metrics_b
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().to_string())
        .collect();
    assert_eq!(its, ["1", "2", "3", "4", "5"]);
    let state = std::fs::read_to_string(run_b.join("checkpoints/state.json")).unwrap();
    assert!(state.contains("\"iteration\": 5"), "{state}");
    // A second run into the same folder without --resume is refused.
    let again = run(&[
        "train",
        "--single-process",
        "--dataset",
        s(&with_gt),
        "--out",
        s(&run_a),
    ]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));

    // Export + eval reproduce the run's own evaluation.
    let pred = tmp.path().join("pred");
    foundobj(&["export", "--run", s(&run_a), "--out", s(&pred), "--ply"]);
    assert!(pred.join("ply/scene0000_00.ply").is_file());
    let out = foundobj(&[
        "eval",
        "--gt",
        s(&with_gt.join("gt")),
        "--pred",
        s(&pred),
        "--json",
    ]);
    let exported: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let own: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_a.join("eval.json")).unwrap()).unwrap();
    for key in ["ap", "ap50", "ap25"] {
        let (x, y) = (
            exported[key].as_f64().unwrap(),
            own["pseudo"][key].as_f64().unwrap(),
        );
        assert!((x - y).abs() < 1e-9, "{key}: exported {x}, run {y}");
    }
}
