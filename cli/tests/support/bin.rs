//! Running a foundobj binary from a CLI test, shared by the tests of `cli/` (`foundobj`) and
//! `cli-torch/` (`foundobj-torch`, which takes every `foundobj` command line).

use std::path::Path;
use std::process::{Command, Output};

/// `exe ARGS`, its output captured.
pub fn run(exe: &str, args: &[&str]) -> Output {
    Command::new(exe).args(args).output().unwrap()
}

/// `exe ARGS`, which must succeed; its standard output.
pub fn ok(exe: &str, args: &[&str]) -> String {
    let out = run(exe, args);
    assert!(
        out.status.success(),
        "foundobj {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// `p` as a command-line argument.
pub fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}
