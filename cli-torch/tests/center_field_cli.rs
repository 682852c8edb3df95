//! `synth objects` → `train-center-field` (with `--resume`) → `center-field verify|eval`,
//! end to end through the binary.

use std::path::Path;
use std::process::{Command, Output};

fn foundobj(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_foundobj-torch"))
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "foundobj {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every sample's labels file under `data` (`data/<scene>/<kind>.json`) with its contents.
fn sample_labels(data: &Path) -> Vec<(std::path::PathBuf, serde_json::Value)> {
    let mut out = Vec::new();
    for scene in std::fs::read_dir(data).unwrap() {
        let scene = scene.unwrap().path();
        if !scene.is_dir() {
            continue;
        }
        for file in std::fs::read_dir(scene).unwrap() {
            let file = file.unwrap().path();
            if file.extension().is_some_and(|e| e == "json") {
                let meta = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
                out.push((file, meta));
            }
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn synth_train_verify_eval() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let ckpt = dir.path().join("cf.safetensors");
    foundobj(&[
        "synth",
        "objects",
        "--out",
        s(&data),
        "--samples",
        "3",
        "--seed",
        "4",
    ]);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("objects.json")).unwrap()).unwrap();
    assert_eq!(manifest["scenes"], 3);
    // A second run into the same folder needs --force.
    let again = Command::new(env!("CARGO_BIN_EXE_foundobj-torch"))
        .args(["synth", "objects", "--out", s(&data), "--samples", "1"])
        .output()
        .unwrap();
    assert!(!again.status.success());
    let train = |steps: &str, resume: bool| {
        let mut a = vec![
            "train-center-field",
            "--data",
            s(&data),
            "--config",
            "small",
            "--steps",
            steps,
            "--out",
            s(&ckpt),
            "--batch-size",
            "2",
            "--max-points",
            "256",
            "--checkpoint-every",
            "2",
        ];
        if resume {
            a.push("--resume");
        }
        foundobj(&a);
    };
    train("2", false);
    train("3", true);
    let csv = std::fs::read_to_string(ckpt.with_extension("metrics.csv")).unwrap();
    let steps: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(steps, vec!["1", "2", "3"], "{csv}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ckpt.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(summary["step"], 3);
    assert_eq!(summary["config"]["head"], "gated-centre");
    // The moving average is a checkpoint of its own.
    let ema = dir.path().join("cf.ema.safetensors");
    assert!(ema.exists(), "no moving average beside the checkpoint");
    // A warm start of the reference head from the gated one keeps every tensor but the head.
    let warm = dir.path().join("warm.safetensors");
    let out = foundobj(&[
        "train-center-field",
        "--data",
        s(&data),
        "--head",
        "offset",
        "--init-from",
        s(&ema),
        "--steps",
        "1",
        "--out",
        s(&warm),
        "--batch-size",
        "1",
        "--max-points",
        "64",
        "--ema-decay",
        "0",
    ]);
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        log.contains("2 tensors keep their fresh values: decoder.head.bias, decoder.head.weight"),
        "{log}"
    );
    let warm_summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(warm.with_extension("json")).unwrap())
            .unwrap();
    assert_eq!(warm_summary["config"]["head"], "offset");
    assert!(!dir.path().join("warm.ema.safetensors").exists());
    let scene = data.join("000000");
    let out = foundobj(&[
        "center-field",
        "verify",
        "--checkpoint",
        s(&ckpt),
        "--ply-dir",
        s(&scene),
        "--json",
    ]);
    let rows: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    let plys = std::fs::read_dir(&scene)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_some_and(|x| x == "ply")
        })
        .count();
    assert_eq!(rows.len(), plys);
    for r in &rows {
        assert!(r["file"].as_str().unwrap().ends_with(".ply"));
        assert!(r["pass"].is_boolean() && r["fraction"].is_number() && r["clusters"].is_u64());
        assert!(r["points"].as_u64().unwrap() >= 100);
        let share = r["moved_share"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&share), "{r}");
        if r["clusters"] == 0 {
            assert_eq!(share, 0.0, "{r}");
        }
    }
    let out = foundobj(&[
        "center-field",
        "eval",
        "--checkpoint",
        s(&ckpt),
        "--data",
        s(&data),
        "--json",
    ]);
    let table: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(table["object"]["expected"], "pass");
    assert_eq!(table["crop"]["expected"], "fail");
    let rate = table["object"]["pass_rate"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&rate));
    let agreement = table["object"]["oracle_agreement"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&agreement));
    // The perfect field (each sample's own target): whole objects pass, crops and fragments
    // fail, and it agrees with itself.
    let out = foundobj(&[
        "center-field",
        "eval",
        "--oracle",
        "--data",
        s(&data),
        "--json",
    ]);
    let oracle: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(oracle["object"]["pass_rate"], 1.0, "{oracle}");
    assert_eq!(oracle["crop"]["pass_rate"], 0.0, "{oracle}");
    assert_eq!(oracle["fragment"]["pass_rate"], 0.0, "{oracle}");
    for kind in ["object", "box", "fragment", "crop", "multi"] {
        assert_eq!(oracle[kind]["oracle_agreement"], 1.0, "{oracle}");
    }
    // Requiring every moved point in the one cluster keeps the perfect field's objects and
    // can only fail more multi-object scenes; a share outside [0, 1] is refused by name.
    let strict = [
        "center-field",
        "eval",
        "--oracle",
        "--min-moved-share",
        "1",
        "--data",
        s(&data),
        "--json",
    ];
    let strict: serde_json::Value = serde_json::from_slice(&foundobj(&strict).stdout).unwrap();
    assert_eq!(strict["object"]["pass_rate"], 1.0, "{strict}");
    assert!(
        strict["multi"]["pass_rate"].as_f64().unwrap()
            <= oracle["multi"]["pass_rate"].as_f64().unwrap(),
        "{strict} vs {oracle}"
    );
    let bad = Command::new(env!("CARGO_BIN_EXE_foundobj-torch"))
        .args([
            "center-field",
            "eval",
            "--oracle",
            "--min-moved-share",
            "1.5",
        ])
        .args(["--data", s(&data)])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(stderr.contains("min_moved_share 1.5"), "{stderr}");
    // By class: every kind's samples split over the classes of the scenes' main objects.
    let oracle_with = |flag| ["center-field", "eval", "--oracle", flag, "--data", s(&data)];
    let by_class = oracle_with("--by-class");
    let out = foundobj(&[&by_class[..], &["--json"]].concat());
    let by: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let labels = sample_labels(&data);
    let written: std::collections::BTreeSet<String> = labels
        .iter()
        .map(|(_, meta)| meta["class"].as_str().unwrap().to_string())
        .collect();
    let classes: std::collections::BTreeSet<String> = by["object"]["by_class"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    assert_eq!(classes, written, "{by}");
    for kind in ["object", "box", "fragment", "crop", "multi"] {
        let split = by[kind]["by_class"].as_object().unwrap();
        let total: u64 = split.values().map(|c| c["samples"].as_u64().unwrap()).sum();
        assert_eq!(total, by[kind]["samples"].as_u64().unwrap(), "{kind}: {by}");
    }
    for c in by["object"]["by_class"].as_object().unwrap().values() {
        assert_eq!(c["accuracy"], 1.0, "{by}");
    }
    let text = foundobj(&by_class);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("class (accuracy)"), "{text}");
    assert!(written.iter().all(|c| text.contains(c.as_str())), "{text}");
    // By overlap: the bins hold the main-object overlap every sample file records, and
    // objects, fragments and crops keep to their side of the 0.2 rule.
    let by_overlap = oracle_with("--by-overlap");
    let out = foundobj(&[&by_overlap[..], &["--json"]].concat());
    let by: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let bin = |o: f64| {
        let edges = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8];
        let i = edges.iter().rposition(|&e| o >= e).unwrap();
        match edges.get(i + 1) {
            Some(hi) => format!("[{:.1}, {hi:.1})", edges[i]),
            None => "[0.8, 1]".to_string(),
        }
    };
    let mut expected: std::collections::BTreeMap<(String, String), u64> = Default::default();
    let mut first_object = None;
    for (file, meta) in &labels {
        let kind = meta["kind"].as_str().unwrap().to_string();
        let o = meta["main_overlap"].as_f64().unwrap();
        match kind.as_str() {
            "object" => assert!(o >= 0.2, "{kind} at {o}"),
            "fragment" | "crop" => assert!(o < 0.2, "{kind} at {o}"),
            _ => {}
        }
        if kind == "object" && first_object.is_none() {
            first_object = Some(file.clone());
        }
        *expected.entry((kind, bin(o))).or_default() += 1;
    }
    let mut got = std::collections::BTreeMap::new();
    for kind in ["object", "box", "fragment", "crop", "multi"] {
        for (b, c) in by[kind]["by_overlap"].as_object().unwrap() {
            got.insert(
                (kind.to_string(), b.clone()),
                c["samples"].as_u64().unwrap(),
            );
        }
    }
    assert_eq!(got, expected, "{by}");
    let text = foundobj(&by_overlap);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("overlap (acc.)"), "{text}");
    // A sample file from before the overlap was recorded counts as unrecorded.
    let old = first_object.unwrap();
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&old).unwrap()).unwrap();
    meta.as_object_mut().unwrap().remove("main_overlap");
    std::fs::write(&old, meta.to_string()).unwrap();
    let out = foundobj(&[&by_overlap[..], &["--json"]].concat());
    let by: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        by["object"]["by_overlap"]["unrecorded"]["samples"], 1,
        "{by}"
    );
    // A missing checkpoint is an error naming it.
    let bad = Command::new(env!("CARGO_BIN_EXE_foundobj-torch"))
        .args([
            "center-field",
            "verify",
            "--checkpoint",
            "/nonexistent.safetensors",
            "--ply-dir",
            s(&scene),
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("/nonexistent.safetensors"));
}
