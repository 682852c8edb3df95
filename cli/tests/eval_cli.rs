//! The `foundobj eval` binary on the reference fixtures: JSON and table output, errors.

use std::path::PathBuf;
use std::process::Command;

fn fixtures() -> PathBuf {
    let dir = std::env::var_os("FOUNDOBJ_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures"));
    assert!(
        dir.join("README.md").is_file(),
        "fixtures not found at {}",
        dir.display()
    );
    dir
}

fn eval(extra: &[&str]) -> std::process::Output {
    let set = fixtures().join("eval/synth_s0");
    Command::new(env!("CARGO_BIN_EXE_foundobj"))
        .arg("eval")
        .arg("--gt")
        .arg(set.join("gt"))
        .arg("--pred")
        .arg(set.join("pred"))
        .args(extra)
        .output()
        .unwrap()
}

fn expected(key: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(fixtures().join("eval/expected.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["synth_s0"][key].clone()
}

#[test]
fn json_class_agnostic_has_exactly_three_keys() {
    let out = eval(&["--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let obj = v.as_object().unwrap();
    let mut keys: Vec<&str> = obj.keys().map(String::as_str).collect();
    keys.sort();
    assert_eq!(keys, ["ap", "ap25", "ap50"]);
    let e = expected("class_agnostic");
    for (k, ek) in [("ap", "AP"), ("ap50", "AP50"), ("ap25", "AP25")] {
        let got = v[k].as_f64().unwrap();
        assert!((got - e[ek].as_f64().unwrap()).abs() < 1e-9, "{k}: {got}");
    }
}

#[test]
fn json_per_class_has_18_classes_and_null_for_nan() {
    let out = eval(&["--json", "--per-class"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let per = v["per_class"].as_object().unwrap();
    assert_eq!(per.len(), 18);
    // synth_s0 has no chair GT.
    assert!(per["chair"]["ap"].is_null());
    assert!(per["cabinet"]["ap50"].is_f64());
    let got = v["ap"].as_f64().unwrap();
    let want = expected("per_class_scannet18")["AP"].as_f64().unwrap();
    assert!((got - want).abs() < 1e-9, "{got} vs {want}");
}

#[test]
fn table_lists_classes_with_per_class() {
    let out = eval(&["--per-class"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("shower curtain") && text.contains("average"),
        "{text}"
    );
    let want = expected("per_class_scannet18")["AP50"].as_f64().unwrap();
    assert!(text.contains(&format!("{want:.3}")), "{text}");
    let out = eval(&[]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("class-agnostic") && !text.contains("cabinet"),
        "{text}"
    );
}

#[test]
fn missing_folder_is_an_error_naming_it() {
    let out = Command::new(env!("CARGO_BIN_EXE_foundobj"))
        .args([
            "eval",
            "--gt",
            "/nonexistent/gt",
            "--pred",
            "/nonexistent/pred",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/gt"));
}
