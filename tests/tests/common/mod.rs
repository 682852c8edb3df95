//! Helpers the cross-process suites share: the binaries, a tiny synthetic dataset, JSON
//! files, paths.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use serde_json::Value;

/// The workspace binary `name` (`foundobj`, `foundobj-torch`, `reward-server`, `learner`, `actor`) of the
/// profile these tests were built with: `cargo test --workspace` builds every one of them
/// first (each process crate has integration tests of its own, which makes cargo build its
/// binary).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable's path");
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let path = exe
        .parent()
        .and_then(Path::parent)
        .expect("a test executable under target/<profile>/deps")
        .join(name);
    assert!(
        path.is_file(),
        "{} is missing: build the binaries first (`cargo test --workspace` or `cargo build --workspace --bins`)",
        path.display()
    );
    path
}

/// A path as `&str` (the tests' paths are UTF-8).
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A quick single-process training configuration: 2 scenes per batch, 12 trajectories.
pub const QUICK_CONFIG: &str = r#"
[train]
scenes_per_batch = 2
checkpoint_every = 2

[train.rollout]
trajectories = 12
min_kept = 4
"#;

/// Writes `DIR/cfg.toml`, a small distributed-run configuration (2 scenes per batch, 12
/// trajectories, one libtorch thread per process so that runs are exact) and returns its path.
pub fn small_run_config(dir: &Path) -> PathBuf {
    let cfg = dir.join("cfg.toml");
    std::fs::write(
        &cfg,
        "[train]\nscenes_per_batch = 2\nthreads = 1\n[train.rollout]\ntrajectories = 12\nmin_kept = 4\n",
    )
    .unwrap();
    cfg
}

/// Writes `DIR/cfg.toml`: [`small_run_config`]'s run with a checkpoint every `every`
/// iterations (what the fault suites kill between), and returns its path.
pub fn checkpointed_run_config(dir: &Path, every: u64) -> PathBuf {
    let cfg = dir.join("cfg.toml");
    std::fs::write(
        &cfg,
        format!(
            "[train]\nscenes_per_batch = 2\ncheckpoint_every = {every}\nthreads = 1\n\
             [train.rollout]\ntrajectories = 12\nmin_kept = 4\n"
        ),
    )
    .unwrap();
    cfg
}

/// `foundobj ARGS`, whatever its exit status.
pub fn run(args: &[&str]) -> Output {
    Command::new(bin("foundobj")).args(args).output().unwrap()
}

/// `foundobj ARGS`, which must succeed.
pub fn foundobj(args: &[&str]) -> Output {
    let out = run(args);
    assert!(
        out.status.success(),
        "foundobj {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `foundobj synth scenes --out OUT ARGS…` with the parts generator's small rooms (12–16 k
/// points), which the plumbing suites use; panics with the command's stderr on failure.
pub fn synth_tiny(out: &Path, args: &[&str]) {
    let output = Command::new(bin("foundobj"))
        .args(["synth", "scenes", "--out", s(out)])
        .args(args)
        .args([
            "--fidelity",
            "parts",
            "--min-points",
            "12000",
            "--max-points",
            "16000",
        ])
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "foundobj synth scenes failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
}

/// `foundobj synth scenes` of `scenes` small rooms (12–16 k points) with `seed` at `dir/ds`.
pub fn tiny_dataset(dir: &Path, scenes: usize, seed: u64) -> PathBuf {
    let out = dir.join("ds");
    synth_tiny(
        &out,
        &["--scenes", &scenes.to_string(), "--seed", &seed.to_string()],
    );
    out
}

/// `foundobj train --dataset DS --out RUN --config CFG`, for a test to add flags to.
pub fn train(ds: &Path, run: &Path, cfg: &Path) -> Command {
    let mut command = Command::new(bin("foundobj"));
    command.args([
        "train",
        "--dataset",
        s(ds),
        "--out",
        s(run),
        "--config",
        s(cfg),
    ]);
    command
}

/// A JSON file, if it exists and parses.
pub fn json(path: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}
