//! `foundobj config show|check`: the effective configuration with every default, and named
//! errors for a bad file.

use std::process::{Command, Output};

fn foundobj(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_foundobj-torch"))
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

#[test]
fn show_fills_every_default_in_and_its_output_checks_clean() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("partial.toml");
    std::fs::write(&file, "[train]\nseed = 5\n\n[reward]\nrule = \"or\"\n").unwrap();
    let shown = foundobj(&["config", "show", "--config", file.to_str().unwrap()]);
    assert!(shown.status.success(), "{}", stderr(&shown));
    let text = stdout(&shown);
    for expected in [
        "dataset = \"data/synthetic\"",
        "seed = 5",
        "rule = \"or\"",
        "[train.rollout]",
        "[reward.cut_cost]",
    ] {
        assert!(
            text.contains(expected),
            "{expected:?} missing from:\n{text}"
        );
    }
    // What show prints is a complete config.toml that check accepts as it is.
    let full = tmp.path().join("full.toml");
    std::fs::write(&full, &text).unwrap();
    let checked = foundobj(&["config", "check", full.to_str().unwrap()]);
    assert!(checked.status.success(), "{}", stderr(&checked));
    assert!(
        stdout(&checked).contains("ok (rule or"),
        "{}",
        stdout(&checked)
    );
    // No flags: train's own defaults (the reference's `or` rule, the bank fed from the
    // pseudo-label store).
    let defaults = stdout(&foundobj(&["config", "show"]));
    assert!(defaults.contains("rule = \"or\""), "{defaults}");
    assert!(defaults.contains("feed_banks = true"), "{defaults}");
}

#[test]
fn check_names_the_file_and_the_problem() {
    let tmp = tempfile::tempdir().unwrap();
    let typo = tmp.path().join("typo.toml");
    std::fs::write(&typo, "[train]\nsede = 3\n").unwrap();
    let out = foundobj(&["config", "check", typo.to_str().unwrap()]);
    assert!(!out.status.success());
    let e = stderr(&out);
    assert!(
        e.contains("typo.toml") && e.contains("unknown field `sede`"),
        "{e}"
    );

    let range = tmp.path().join("range.toml");
    std::fs::write(&range, "[train]\nscenes_per_batch = 0\n").unwrap();
    let out = foundobj(&["config", "check", range.to_str().unwrap()]);
    assert!(!out.status.success());
    let e = stderr(&out);
    assert!(
        e.contains("range.toml") && e.contains("scenes_per_batch"),
        "{e}"
    );

    // Bare reward-server fields, as the deploy files hold them.
    let bare = tmp.path().join("reward.toml");
    std::fs::write(&bare, "rule = \"and\"\n").unwrap();
    let out = foundobj(&[
        "config",
        "check",
        "--bare",
        "reward",
        bare.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("rule and"), "{}", stdout(&out));
    let out = foundobj(&["config", "check", bare.to_str().unwrap()]);
    assert!(!out.status.success(), "rule is not a [train] field");

    let missing = foundobj(&[
        "config",
        "show",
        "--run",
        tmp.path().join("nope").to_str().unwrap(),
    ]);
    assert!(!missing.status.success());
    assert!(
        stderr(&missing).contains("foundobj train"),
        "{}",
        stderr(&missing)
    );
}
