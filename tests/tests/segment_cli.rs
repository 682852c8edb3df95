//! `foundobj segment` end to end: a 2-iteration single-process run on a tiny synthetic
//! dataset segments its scenes without a reward server; the prediction files parse with
//! `foundobj eval`, every mask is non-empty, no two survive the store's deduplication rules,
//! and a missing run or checkpoint is refused with a message that says so; with a real
//! reward server only accepted regions are written, with the reward's score.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

mod common;
use common::{QUICK_CONFIG, foundobj, run, s, tiny_dataset};

use foundobj_agent::PrepareConfig;
use foundobj_agent::PreparedScene;
use foundobj_agent::augment::AugmentConfig;
use foundobj_core::dataset::Dataset;
use foundobj_training::dedup::{MaskRef, remove_duplications};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// `foundobj segment --run RUN --dataset DATA --out OUT EXTRA…`.
fn segment_args<'a>(
    run: &'a Path,
    data: &'a Path,
    out: &'a Path,
    extra: &[&'a str],
) -> Vec<&'a str> {
    let mut args = vec![
        "segment",
        "--run",
        s(run),
        "--dataset",
        s(data),
        "--out",
        s(out),
    ];
    args.extend_from_slice(extra);
    args
}

/// `OUT/segment.json`.
fn segment_report(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("segment.json")).unwrap()).unwrap()
}

/// The masks of one scene's prediction file, as vertex lists, with their scores.
fn read_masks(pred: &Path, scene: &str, vertices: usize) -> Vec<(Vec<u32>, f64)> {
    let index = std::fs::read_to_string(pred.join(format!("{scene}.txt"))).unwrap();
    index
        .lines()
        .map(|line| {
            let parts: Vec<&str> = line.split_whitespace().collect();
            assert_eq!(parts.len(), 3, "{line}");
            let mask = std::fs::read_to_string(pred.join(parts[0])).unwrap();
            let values: Vec<&str> = mask.lines().collect();
            assert_eq!(values.len(), vertices, "{}", parts[0]);
            let members = values
                .iter()
                .enumerate()
                .filter(|(_, v)| **v != "0")
                .map(|(i, _)| i as u32)
                .collect();
            (members, parts[2].parse().unwrap())
        })
        .collect()
}

#[test]
fn segments_a_trained_run_and_refuses_missing_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tiny_dataset(tmp.path(), 2, 3);
    let config = tmp.path().join("quick.toml");
    std::fs::write(&config, QUICK_CONFIG).unwrap();
    let run_dir = tmp.path().join("run");
    foundobj(&[
        "train",
        "--single-process",
        "--dataset",
        s(&data),
        "--out",
        s(&run_dir),
        "--config",
        s(&config),
        "--iterations",
        "2",
        "--seed",
        "5",
    ]);

    let pred = tmp.path().join("pred");
    let out = foundobj(&segment_args(&run_dir, &data, &pred, &["--ply"]));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("s per scene"), "{stdout}");
    let report = segment_report(&pred);
    assert_eq!(report["checkpoint_iteration"], 2);
    let scenes = report["scenes"].as_array().unwrap();
    assert_eq!(scenes.len(), 2);

    let dataset = Dataset::open(&data).unwrap();
    let prepare = PrepareConfig {
        augment: AugmentConfig {
            enabled: false,
            ..AugmentConfig::default()
        },
        ..PrepareConfig::default()
    };
    for entry in scenes {
        let name = entry["scene"].as_str().unwrap();
        assert!(entry["seconds"].as_f64().unwrap() > 0.0);
        assert!(pred.join(format!("ply/{name}.ply")).is_file());
        let scene = dataset.load_scene(name).unwrap();
        let masks = read_masks(&pred, name, scene.num_points());
        assert_eq!(masks.len() as u64, entry["masks"].as_u64().unwrap());
        assert!(!masks.is_empty(), "{name}: no masks");
        assert!(masks.windows(2).all(|w| w[0].1 >= w[1].1), "best first");
        // Back to superpoints (every mask is a union of whole superpoints), then the store's
        // rules with voxel areas: every written mask survives them.
        let mut sets: Vec<Vec<u32>> = Vec::new();
        for (vertices, _) in &masks {
            assert!(!vertices.is_empty(), "{name}: an empty mask");
            let mut sp: Vec<u32> = vertices
                .iter()
                .map(|&v| scene.superpoint[v as usize])
                .collect();
            sp.sort_unstable();
            sp.dedup();
            let members = scene.superpoint_members();
            let size: usize = sp.iter().map(|&k| members.row(k as usize).len()).sum();
            assert_eq!(size, vertices.len(), "{name}: a mask cuts a superpoint");
            sets.push(sp);
        }
        let prepared = PreparedScene::new(&scene, 0, &prepare).unwrap();
        let refs: Vec<MaskRef<'_>> = sets
            .iter()
            .zip(&masks)
            .map(|(sp, (_, score))| MaskRef {
                superpoints: sp,
                score: *score,
            })
            .collect();
        let keep = remove_duplications(&refs, &prepared.sp_voxels, 0.5, 0.8);
        assert!(keep.iter().all(|&k| k), "{name}: duplicates were written");
    }
    let out = foundobj(&[
        "eval",
        "--gt",
        s(&data.join("gt")),
        "--pred",
        s(&pred),
        "--json",
    ]);
    let ap: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in ["ap", "ap50", "ap25"] {
        let v = ap[key].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&v), "{key} = {v}");
    }

    // --with-ncut: every mask of `foundobj baseline ncut` is written, ranked above the
    // agent's, and the agent's masks that remain duplicate none of them.
    let with_ncut = tmp.path().join("pred-ncut");
    foundobj(&segment_args(&run_dir, &data, &with_ncut, &["--with-ncut"]));
    let ncut = tmp.path().join("ncut");
    foundobj(&["baseline", "ncut", "--dataset", s(&data), "--out", s(&ncut)]);
    let report = segment_report(&with_ncut);
    for entry in report["scenes"].as_array().unwrap() {
        let name = entry["scene"].as_str().unwrap();
        let scene = dataset.load_scene(name).unwrap();
        let masks = read_masks(&with_ncut, name, scene.num_points());
        let baseline = read_masks(&ncut, name, scene.num_points());
        assert!(!baseline.is_empty(), "{name}: NCut found nothing");
        assert_eq!(
            entry["ncut_candidates"].as_u64().unwrap(),
            baseline.len() as u64
        );
        let (top, rest) = masks.split_at(baseline.len());
        let mut top: Vec<&Vec<u32>> = top.iter().map(|(v, _)| v).collect();
        let mut expected: Vec<&Vec<u32>> = baseline.iter().map(|(v, _)| v).collect();
        top.sort();
        expected.sort();
        assert_eq!(top, expected, "{name}: the NCut masks rank first");
        assert!(rest.iter().all(|(_, score)| *score < 100.0), "{name}");
    }

    // With a reward server: trajectories stop on success, only accepted regions are masks,
    // scored by the reward's pseudo-label score (1 − cost for the semantic-only rule).
    let mut server = Command::new(common::bin("reward-server"))
        .args(["--dataset", s(&data), "--listen", "127.0.0.1:0"])
        .args(["--rule", "semantic-only"])
        .env_remove("FOUNDOBJ_TOKEN")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(server.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let address = line
        .trim()
        .strip_prefix("listening grpc://")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    let rewarded = tmp.path().join("rewarded");
    let out = run(&segment_args(
        &run_dir,
        &data,
        &rewarded,
        &["--reward", &address, "--score", "reward", "--best-of", "4"],
    ));
    kill(Pid::from_raw(server.id() as i32), Signal::SIGTERM).unwrap();
    server.wait().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut accepted = 0;
    for name in ["scene0000_00", "scene0001_00"] {
        let scene = dataset.load_scene(name).unwrap();
        for (vertices, score) in read_masks(&rewarded, name, scene.num_points()) {
            assert!(!vertices.is_empty());
            assert!(score > 0.0 && score <= 1.0, "{name}: reward score {score}");
            accepted += 1;
        }
    }
    assert!(accepted > 0, "the reward server accepted no region");
    // The reward score without a reward server is refused.
    let out = run(&segment_args(
        &run_dir,
        &data,
        &rewarded,
        &["--score", "reward"],
    ));
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--reward"));

    // A folder that is not a run.
    let nowhere = tmp.path().join("nowhere");
    let out = run(&segment_args(&nowhere, &data, &pred, &[]));
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("config.toml"), "{stderr}");
    // A run without a checkpoint.
    let bare = tmp.path().join("bare");
    std::fs::create_dir_all(&bare).unwrap();
    std::fs::copy(run_dir.join("config.toml"), bare.join("config.toml")).unwrap();
    let out = run(&segment_args(&bare, &data, &pred, &[]));
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("no checkpoint"), "{stderr}");
    assert!(
        !bare.join("checkpoints").exists(),
        "nothing is created in the run"
    );
    // An unknown scene.
    let out = run(&segment_args(
        &run_dir,
        &data,
        &pred,
        &["--scenes", "scene0000_00,nope"],
    ));
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no scene \"nope\""));
}
