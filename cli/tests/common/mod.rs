//! Helpers the CLI integration tests share: a tiny synthetic dataset, JSON files, paths.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use serde_json::Value;

/// A path as `&str` (the tests' paths are UTF-8).
pub fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `foundobj synth scenes` of `scenes` small rooms (12–16 k points) with `seed` at `dir/ds`.
pub fn tiny_dataset(dir: &Path, scenes: usize, seed: u64) -> PathBuf {
    let out = dir.join("ds");
    let status = Command::new(env!("CARGO_BIN_EXE_foundobj"))
        .args(["synth", "scenes", "--out", s(&out)])
        .args(["--scenes", &scenes.to_string(), "--seed", &seed.to_string()])
        .args(["--min-points", "12000", "--max-points", "16000"])
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "foundobj synth scenes failed");
    out
}

/// A JSON file, if it exists and parses.
pub fn json(path: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}
