//! The binaries installed beside `foundobj`: `foundobj-torch`, which runs the commands that
//! need libtorch (training, the networks, the feature projection), and the processes of a
//! distributed run (`reward-server`, `learner`, `actor`).
//!
//! `foundobj` itself never links libtorch, so the commands that need no network start in
//! milliseconds; a tensor command is parsed here (its `--help` and argument errors too) and
//! then handed to `foundobj-torch` with the same arguments, as git and cargo hand
//! subcommands to `git-*` and `cargo-*` binaries.

use std::ffi::OsStr;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;

use anyhow::{Context, bail};

/// The binary that runs the tensor commands.
pub const TORCH_BINARY: &str = "foundobj-torch";

/// The binary `name` beside this executable (`foundobj-torch`, `reward-server`, `learner`,
/// `actor`).
pub fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the foundobj executable")?;
    let path = exe.with_file_name(name);
    if !path.is_file() {
        bail!(
            "{} not found beside {} (build every binary: `make build`, or `cargo build --release --workspace --bins`)",
            path.display(),
            exe.display()
        );
    }
    Ok(path)
}

/// Replaces this process with `foundobj-torch` and this process's own arguments; returns
/// only the error when that cannot happen. Signals, exit status and the terminal then belong
/// to the tensor command, as if it had been started directly.
pub fn exec_torch() -> anyhow::Error {
    let path = match sibling(TORCH_BINARY) {
        Ok(path) => path,
        Err(e) => return e,
    };
    let error = std::process::Command::new(&path)
        .args(std::env::args_os().skip(1))
        .exec();
    anyhow::Error::new(error).context(format!("starting {}", path.display()))
}

/// Runs `foundobj-torch ARGS` as a child and waits for it: for a light command that needs one
/// tensor step (`synth scenes` projects its simulated feature maps).
pub fn run_torch<S: AsRef<OsStr>>(args: &[S]) -> anyhow::Result<()> {
    let path = sibling(TORCH_BINARY)?;
    let status = std::process::Command::new(&path)
        .args(args)
        .status()
        .with_context(|| format!("starting {}", path.display()))?;
    if !status.success() {
        bail!("{} {} failed ({status})", path.display(), display(args));
    }
    Ok(())
}

fn display<S: AsRef<OsStr>>(args: &[S]) -> String {
    args.iter()
        .map(|a| a.as_ref().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ")
}
