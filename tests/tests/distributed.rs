//! The distributed run as real processes: `foundobj train` starts a reward server, the
//! learner and two actors, over shared memory and over loopback gRPC; one actor is killed
//! with SIGKILL mid-run and must be restarted, and at the end every trajectory the learner
//! accepted is counted exactly once in metrics.csv (with a shared token in FOUNDOBJ_TOKEN,
//! which the gRPC run then requires). With one actor and a fixed seed, the
//! distributed run gives the metrics of `--single-process`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use serde_json::Value;

mod common;
use common::{json, s, tiny_dataset};

fn foundobj() -> Command {
    Command::new(common::bin("foundobj"))
}

/// Small batches and few trajectories: an iteration takes about a second.
const CONFIG: &str = r#"
[train]
scenes_per_batch = 2
checkpoint_every = 2
threads = 1

[train.rollout]
trajectories = 12
min_kept = 4
"#;

fn dataset(dir: &Path) -> PathBuf {
    std::fs::write(dir.join("cfg.toml"), CONFIG).unwrap();
    tiny_dataset(dir, 2, 3)
}

/// metrics.csv as (header, rows).
fn metrics(run: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

fn column(run: &Path, name: &str) -> Vec<String> {
    let (header, rows) = metrics(run);
    let i = header.iter().position(|h| h == name).unwrap();
    rows.into_iter().map(|r| r[i].clone()).collect()
}

fn kill_an_actor_mid_run(transport: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path());
    let run = tmp.path().join("run");
    let iterations = 6;
    let mut child = foundobj()
        .args(["train", "--dataset", s(&ds), "--out", s(&run)])
        .args(["--config", s(&tmp.path().join("cfg.toml"))])
        .args(["--iterations", &iterations.to_string(), "--actors", "2"])
        .args(["--transport", transport, "--task-deadline-s", "20"])
        // Over gRPC the run is authenticated: the reward server and the learner require the
        // token they inherit, and the actors send it to both.
        .env("FOUNDOBJ_TOKEN", "distributed-test-token-0123456789")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the run is under way, then kill one actor.
    let start = Instant::now();
    let victim = loop {
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "the run did not start"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "foundobj train exited early"
        );
        let it = json(&run.join("status.json"))
            .and_then(|s| s["iteration"].as_u64())
            .unwrap_or(0);
        if it >= 1
            && let Some(p) = json(&run.join("processes.json"))
            && let Some(pid) = p["actors"][0].as_u64()
        {
            break pid;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    kill(Pid::from_raw(victim as i32), Signal::SIGKILL).unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "foundobj train failed:\n{stderr}");
    assert!(
        stderr.contains("actor-0 exited"),
        "no restart reported:\n{stderr}"
    );

    let summary = json(&run.join("summary.json")).unwrap();
    assert!(
        summary["actor_restarts"].as_u64().unwrap() >= 1,
        "{summary}"
    );
    let status = &summary["status"];
    assert_eq!(status["iteration"], iterations);
    assert_eq!(status["state"], "done");
    // Every iteration is there once, each with all its tasks' trajectories.
    let its = column(&run, "iteration");
    let expected: Vec<String> = (1..=iterations).map(|i| i.to_string()).collect();
    assert_eq!(its, expected);
    let sampled: u64 = column(&run, "trajectories")
        .iter()
        .map(|v| v.parse::<u64>().unwrap())
        .sum();
    // Trajectories accepted from actors = trajectories the iterations used: a lost task would
    // stall its iteration, a double-counted one would make the left side larger.
    assert_eq!(status["trajectories_received"].as_u64().unwrap(), sampled);
    assert!(sampled > 0);
    for (tasks, skipped) in column(&run, "tasks")
        .iter()
        .zip(column(&run, "skipped_anchors"))
    {
        assert_eq!(tasks, "2");
        assert!(!skipped.is_empty());
    }
    // The run folder is complete and the processes are gone.
    assert!(run.join("checkpoints/state.json").is_file());
    assert!(run.join("eval.json").is_file());
    assert!(!run.join("processes.json").exists());
    assert!(kill(Pid::from_raw(victim as i32), None).is_err());
}

#[test]
fn shared_memory_run_survives_a_killed_actor() {
    kill_an_actor_mid_run("shm");
}

#[test]
fn grpc_run_survives_a_killed_actor() {
    kill_an_actor_mid_run("grpc");
}

#[test]
/// With the banks fed from the learner's store (the default), nothing a task draws or is told
/// depends on which actor ran it or when: one actor and two give the single-process metrics.
fn one_or_two_actors_give_the_single_process_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path());
    let cfg = tmp.path().join("cfg.toml");
    let train = |out: &Path, extra: &[&str]| {
        let o = foundobj()
            .args([
                "train",
                "--dataset",
                s(&ds),
                "--out",
                s(out),
                "--config",
                s(&cfg),
            ])
            .args(["--iterations", "3", "--seed", "11"])
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let single = tmp.path().join("single");
    train(&single, &["--single-process"]);
    for actors in ["1", "2"] {
        let distributed = tmp.path().join(format!("distributed-{actors}"));
        train(&distributed, &["--actors", actors]);
        for name in [
            "iteration",
            "tasks",
            "trajectories",
            "kept_trajectories",
            "skipped_anchors",
            "success_rate",
            "success_rate_at_default",
            "mean_return",
            "candidates_scored",
            "loss",
            "loss_surrogate",
            "loss_critic",
            "entropy_seed",
            "entropy_merge",
            "approx_kl",
            "pseudo_masks",
            "pseudo_ap50",
        ] {
            assert_eq!(
                column(&single, name),
                column(&distributed, name),
                "metrics.csv column {name} differs with {actors} actor(s)"
            );
        }
        assert_eq!(column(&distributed, "lag_max"), ["0", "1", "1"]);
        // Every iteration says where its time went: the learner's phases, the rollouts' and
        // (only from actors) the actors' own; the reward server's phases come with its answers.
        let positive = |run: &Path, name: &str| {
            column(run, name)
                .iter()
                .all(|v| v.parse::<f64>().is_ok_and(|x| x > 0.0))
        };
        for name in [
            "plan_s",
            "features_s",
            "wait_s",
            "update_s",
            "rollout_policy_s",
            "rollout_reward_s",
            "score_eligibility_s",
            "score_cut_cost_s",
        ] {
            assert!(positive(&single, name), "single process: {name}");
            assert!(positive(&distributed, name), "{actors} actor(s): {name}");
        }
        for name in ["actor_prepare_s", "actor_task_wait_s", "score_queue_s"] {
            assert!(positive(&distributed, name), "{actors} actor(s): {name}");
            assert!(
                column(&single, name)
                    .iter()
                    .all(|v| v.is_empty() || v == "0"),
                "single process: {name}"
            );
        }
    }
}

/// `bench rollout`: the single process and one actor over shared memory on the same dataset
/// and seed, with the same thread counts (the test's `threads = 1`): the table says the
/// actor's run reproduced the single process exactly, and rollout.json has the split.
#[test]
fn bench_rollout_compares_the_distributed_run_with_the_single_process() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path());
    let out = tmp.path().join("bench");
    let o = foundobj()
        .args(["bench", "rollout", "--dataset", s(&ds), "--out", s(&out)])
        .args(["--config", s(&tmp.path().join("cfg.toml"))])
        .args(["--iterations", "3", "--actors", "1", "--transports", "shm"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let row = stdout
        .lines()
        .find(|l| l.starts_with("| shm | 1 |"))
        .unwrap_or_else(|| panic!("no shm row in\n{stdout}"));
    assert!(row.contains("| exact |"), "{row}");
    assert!(
        stdout.lines().any(|l| l.starts_with("| single-process |")),
        "{stdout}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("rollout.json")).unwrap()).unwrap();
    let rows = json.as_array().unwrap();
    assert_eq!(rows.len(), 2);
    for r in rows {
        assert!(r["iterations_per_s"].as_f64().unwrap() > 0.0, "{r}");
        assert!(r["split"]["update_s"].as_f64().unwrap() > 0.0, "{r}");
    }
    assert!(rows[0]["split"].get("actor_prepare_s").is_none());
    assert!(rows[1]["split"]["actor_prepare_s"].as_f64().unwrap() > 0.0);
    assert_eq!(rows[1]["same_metrics"], "exact");
}

#[test]
fn ctrl_c_stops_every_process_and_keeps_the_last_iteration() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path());
    let run = tmp.path().join("run");
    let child = foundobj()
        .args(["train", "--dataset", s(&ds), "--out", s(&run)])
        .args(["--config", s(&tmp.path().join("cfg.toml"))])
        .args(["--iterations", "500", "--actors", "2"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let pids: Vec<u64> = loop {
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "the run did not start"
        );
        let it = json(&run.join("status.json"))
            .and_then(|s| s["iteration"].as_u64())
            .unwrap_or(0);
        if it >= 2
            && let Some(p) = json(&run.join("processes.json"))
        {
            let mut pids: Vec<u64> = p["actors"]
                .as_array()
                .unwrap()
                .iter()
                .filter_map(Value::as_u64)
                .collect();
            pids.extend(p["learner"].as_u64());
            pids.extend(p["reward_server"].as_u64());
            break pids;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    kill(Pid::from_raw(child.id() as i32), Signal::SIGINT).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = json(&run.join("summary.json")).unwrap();
    assert_eq!(summary["interrupted"], true);
    let done = summary["status"]["iteration"].as_u64().unwrap();
    assert!((2..500).contains(&done), "{summary}");
    let state = json(&run.join("checkpoints/state.json")).unwrap();
    assert_eq!(state["iteration"].as_u64(), Some(done));
    assert_eq!(column(&run, "iteration").len() as u64, done);
    for pid in pids {
        assert!(
            kill(Pid::from_raw(pid as i32), None).is_err(),
            "process {pid} still runs"
        );
    }
}
