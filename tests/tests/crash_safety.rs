//! Kills inside the write paths (fail points that abort the process, as SIGKILL would): in a
//! checkpoint between the new weights and the new state.json, and in the atomic replace that
//! every state file goes through (config, checkpoint state, pseudo-label store, status)
//! between writing the new bytes and renaming them into place. After each kill the previous
//! good state loads: the run resumes and completes, and its pseudo labels export.

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::{checkpointed_run_config, json, s, tiny_dataset};

fn train(ds: &Path, run: &Path, cfg: &Path, failpoints: Option<&str>, resume: bool) -> Output {
    let mut c = Command::new(common::bin("foundobj"));
    c.args([
        "train",
        "--single-process",
        "--dataset",
        s(ds),
        "--out",
        s(run),
    ])
    .args(["--config", s(cfg), "--iterations", "4"]);
    if resume {
        c.arg("--resume");
    }
    match failpoints {
        Some(f) => c.env("FAILPOINTS", f),
        None => c.env_remove("FAILPOINTS"),
    };
    c.output().unwrap()
}

fn iterations(run: &Path) -> Vec<String> {
    std::fs::read_to_string(run.join("metrics.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().to_string())
        .collect()
}

/// Resumes (or, when the kill came before config.toml existed, starts again) and checks the
/// run completes with every iteration once and its pseudo labels export.
fn recover(ds: &Path, run: &Path, cfg: &Path) {
    let resume = run.join("config.toml").is_file();
    let out = train(ds, run, cfg, None, resume);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(iterations(run), ["1", "2", "3", "4"]);
    // The final checkpoint records exactly the store's agent masks, none from a later
    // iteration (a resume puts this record back).
    let state = json(&run.join("checkpoints/state.json")).unwrap();
    let recorded = state["pseudo"].as_object().unwrap();
    let mut on_disk = 0;
    for entry in std::fs::read_dir(run.join("pseudo")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            let file = json(&path).unwrap();
            let scene = file["scene"].as_str().unwrap();
            assert_eq!(recorded[scene], file["masks"], "{scene}");
            on_disk += 1;
        }
    }
    assert_eq!(recorded.len(), on_disk);
    for masks in recorded.values() {
        for m in masks.as_array().unwrap() {
            assert!(m["iteration"].as_u64().unwrap() <= 4);
        }
    }
    let export = Command::new(common::bin("foundobj"))
        .args([
            "export",
            "--run",
            s(run),
            "--out",
            s(&run.with_extension("pred")),
        ])
        .output()
        .unwrap();
    assert!(
        export.status.success(),
        "{}",
        String::from_utf8_lossy(&export.stderr)
    );
}

#[test]
fn a_kill_inside_a_checkpoint_leaves_the_previous_one() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny_dataset(tmp.path(), 2, 3);
    let cfg = checkpointed_run_config(tmp.path(), 1);
    let run = tmp.path().join("run");
    let out = train(
        &ds,
        &run,
        &cfg,
        Some("checkpoint-weights-written=1*off->return"),
        false,
    );
    assert!(!out.status.success(), "the fail point did not fire");
    let state = json(&run.join("checkpoints/state.json")).unwrap();
    assert_eq!(state["iteration"], 1);
    let weights = state["weights"].as_str().unwrap();
    assert!(run.join("checkpoints").join(weights).is_file());
    assert!(
        run.join("checkpoints/weights-00000002.safetensors")
            .is_file()
    );
    recover(&ds, &run, &cfg);
    assert_eq!(
        json(&run.join("checkpoints/state.json")).unwrap()["iteration"],
        4
    );
}

#[test]
fn a_kill_inside_any_atomic_write_leaves_loadable_state() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny_dataset(tmp.path(), 2, 3);
    let cfg = checkpointed_run_config(tmp.path(), 1);
    // The 1st write is config.toml; later ones are the store, checkpoint states, NCut masks.
    for skip in [0, 3, 9] {
        let run = tmp.path().join(format!("run{skip}"));
        let point = format!("atomic-write-before-rename={skip}*off->return");
        let out = train(&ds, &run, &cfg, Some(&point), false);
        assert!(!out.status.success(), "write {} did not abort", skip + 1);
        recover(&ds, &run, &cfg);
    }
}
