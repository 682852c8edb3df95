//! `foundobj` starts without libtorch: its dynamic dependencies name no torch library, every
//! command's `--help` comes from it alone, and the tensor commands still run, handed to
//! `foundobj-torch`. A change that gives the `foundobj` package a tensor dependency fails
//! here.

mod common;

use std::path::Path;
use std::process::Command;

use object::read::elf::{Dyn, ElfFile64, FileHeader};
use object::{Endianness, elf};

/// The `DT_NEEDED` entries of the ELF file at `path`.
fn needed(path: &Path) -> Vec<String> {
    let data = std::fs::read(path).unwrap();
    let file = ElfFile64::<Endianness>::parse(&*data).unwrap();
    let endian = file.endian();
    let header = file.elf_header();
    let sections = header.sections(endian, &*data).unwrap();
    let (dynamic, link) = sections
        .dynamic(endian, &*data)
        .unwrap()
        .expect("a dynamically linked executable");
    let strings = sections.strings(endian, &*data, link).unwrap();
    dynamic
        .iter()
        .filter(|d| d.d_tag(endian) == elf::DT_NEEDED)
        .map(|d| {
            let name = d.string(endian, strings).unwrap();
            String::from_utf8_lossy(name).into_owned()
        })
        .collect()
}

fn links_torch(libs: &[String]) -> bool {
    libs.iter()
        .any(|l| l.contains("torch") || l.contains("c10") || l.contains("gomp"))
}

#[test]
fn foundobj_links_no_torch_library_and_foundobj_torch_does() {
    let light = needed(&common::bin("foundobj"));
    assert!(!links_torch(&light), "foundobj links libtorch: {light:?}");
    // The check sees libtorch where it is linked.
    let heavy = needed(&common::bin("foundobj-torch"));
    assert!(links_torch(&heavy), "foundobj-torch: {heavy:?}");
}

/// `foundobj` run with only its own folder: `foundobj-torch` is not beside it, so anything
/// that reaches for the tensor binary fails and says so.
fn alone(dir: &Path) -> std::path::PathBuf {
    let exe = dir.join("foundobj");
    std::fs::copy(common::bin("foundobj"), &exe).unwrap();
    exe
}

#[test]
fn help_of_every_command_and_light_commands_need_no_tensor_binary() {
    let dir = tempfile::tempdir().unwrap();
    let exe = alone(dir.path());
    let run = |args: &[&str]| Command::new(&exe).args(args).output().unwrap();
    let version = run(&["--version"]);
    assert!(version.status.success());
    assert!(String::from_utf8_lossy(&version.stdout).starts_with("foundobj "));
    for command in [
        "synth",
        "prepare",
        "baseline",
        "inspect",
        "superpoints",
        "eval",
        "dbscan",
        "center-field",
        "features",
        "train-center-field",
        "score",
        "bench",
        "train",
        "config",
        "export",
        "segment",
    ] {
        let out = run(&[command, "--help"]);
        assert!(
            out.status.success(),
            "{command} --help: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stdout).contains("Usage: foundobj "));
    }
    // A light command runs here…
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/eval/synth_s0");
    let eval = run(&[
        "eval",
        "--gt",
        fixtures.join("gt").to_str().unwrap(),
        "--pred",
        fixtures.join("pred").to_str().unwrap(),
        "--json",
    ]);
    assert!(
        eval.status.success(),
        "{}",
        String::from_utf8_lossy(&eval.stderr)
    );
    // …and a tensor command names the binary it needs.
    let train = run(&["config", "show"]);
    assert!(!train.status.success());
    let err = String::from_utf8_lossy(&train.stderr);
    assert!(err.contains("foundobj-torch not found beside"), "{err}");
}

#[test]
fn tensor_commands_are_handed_to_foundobj_torch() {
    // `config show` loads the run configuration types, which live with the networks.
    let out = Command::new(common::bin("foundobj"))
        .args(["config", "show"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("[train]"));
}
