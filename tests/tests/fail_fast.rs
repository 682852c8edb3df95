//! A run that cannot progress stops at once and says why (issue 31): the preflight of
//! `foundobj train` and `reward-server`, a task every actor fails deterministically, a
//! process that crashes at every start, and no child left behind by a supervisor that exits
//! at once or is killed.

use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use serde_json::Value;

mod common;
use common::{checkpointed_run_config, json, s, tiny_dataset, train};

/// `foundobj synth scenes` without semantic features (a scan without images).
fn featureless_dataset(dir: &Path) -> std::path::PathBuf {
    let out = dir.join("scans");
    common::synth_tiny(
        &out,
        &["--scenes", "2", "--seed", "5", "--feature-dim", "0"],
    );
    out
}

/// A process is gone when it has no /proc entry or is a zombie waiting for its new parent.
fn alive(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        let state = stat.rsplit(')').next().unwrap_or("").trim_start();
        !state.starts_with('Z') && !state.starts_with('X')
    })
}

/// Live processes whose command line names `needle` (a run folder: every child of a run
/// has it, or the dataset, in its arguments), other than `except`.
fn processes_naming(needle: &str, except: &[i32]) -> Vec<(i32, String)> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        if except.contains(&pid) || pid == std::process::id() as i32 || !alive(pid) {
            continue;
        }
        if let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) {
            let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
            if cmd.contains(needle) {
                found.push((pid, cmd));
            }
        }
    }
    found
}

/// Waits up to `limit` for no process to name `needle`; the ones left, if any.
fn wait_no_process(needle: &str, limit: Duration) -> Vec<(i32, String)> {
    let start = Instant::now();
    loop {
        let left = processes_naming(needle, &[]);
        if left.is_empty() || start.elapsed() > limit {
            return left;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).to_string()
}

#[test]
fn a_featureless_dataset_under_a_semantic_rule_is_refused_at_once() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = featureless_dataset(tmp.path());
    for (mode, rule) in [("--actors=1", "semantic-only"), ("--single-process", "or")] {
        let run = tmp.path().join(format!("run-{rule}"));
        let start = Instant::now();
        let out = Command::new(common::bin("foundobj"))
            .args(["train", "--dataset", s(&ds), "--out", s(&run), mode])
            .args(["--reward-rule", rule, "--iterations", "1"])
            .output()
            .unwrap();
        let took = start.elapsed();
        let err = stderr(&out);
        assert!(!out.status.success(), "{err}");
        assert!(
            err.contains("2 of 2 training scenes have no semantic features")
                && err.contains(&format!("the {rule} reward rule needs them"))
                && err.contains("--reward-rule geometric-only"),
            "{err}"
        );
        assert!(took < Duration::from_secs(10), "took {took:?}");
        assert!(!run.join("config.toml").exists(), "nothing is started");
    }
    // The reward server alone refuses the same pairing before it listens.
    let out = Command::new(common::bin("reward-server"))
        .args(["--dataset", s(&ds), "--listen", "127.0.0.1:0"])
        .args(["--rule", "semantic-only"])
        .output()
        .unwrap();
    let err = stderr(&out);
    assert!(!out.status.success());
    assert!(
        err.contains("has no semantic features") && err.contains("--rule geometric-only"),
        "{err}"
    );
}

#[test]
fn a_featureless_dataset_trains_with_the_geometric_rule_when_none_was_asked_for() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = featureless_dataset(tmp.path());
    let run = tmp.path().join("run");
    let out = train(&ds, &run, &checkpointed_run_config(tmp.path(), 2))
        .args(["--single-process", "--iterations", "1"])
        .output()
        .unwrap();
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("has no semantic features: training with the geometric-only reward rule"),
        "{err}"
    );
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        config.starts_with("# dataset ") && config.contains("rule = \"geometric-only\""),
        "{config}"
    );
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 2, "one iteration: {metrics}");
}

/// Every task refused for good — by the reward server (its INVALID_ARGUMENT travels over
/// shared memory to the actor), or by the actor itself (a task it cannot use) — ends the
/// supervised run with the refusal's own words, and nothing is restarted or left running.
#[test]
fn a_task_every_actor_fails_for_good_ends_the_supervised_run_with_its_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny_dataset(tmp.path(), 2, 3);
    for (failpoint, reason) in [
        (
            "reward-score=return(the scene is refused)",
            "INVALID_ARGUMENT: scene scene000",
        ),
        (
            "actor-roll-out=return(the scene is unusable)",
            "INVALID_TASK: the scene is unusable",
        ),
    ] {
        let run = tmp.path().join(failpoint.split('=').next().unwrap());
        supervised_run_fails(
            &ds,
            &run,
            &checkpointed_run_config(tmp.path(), 2),
            failpoint,
            reason,
        );
    }
}

fn supervised_run_fails(ds: &Path, run: &Path, cfg: &Path, failpoint: &str, reason: &str) {
    let start = Instant::now();
    let out = train(ds, run, cfg)
        .args(["--actors", "2", "--iterations", "3"])
        .env("FAILPOINTS", failpoint)
        .output()
        .unwrap();
    let err = stderr(&out);
    let why = failpoint.split(['(', ')']).nth(1).unwrap();
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("the run failed and retrying cannot fix it")
            && err.contains("failed 2 times")
            && err.contains(reason)
            && err.contains(why),
        "{err}"
    );
    assert!(
        start.elapsed() < Duration::from_secs(60),
        "{:?}",
        start.elapsed()
    );
    let status = json(&run.join("status.json")).unwrap();
    assert_eq!(status["state"], "failed", "{status}");
    assert!(status["error"].as_str().unwrap().contains(why), "{status}");
    let summary = json(&run.join("summary.json")).unwrap();
    assert!(
        summary["error"].as_str().unwrap().contains(why),
        "{summary}"
    );
    assert_eq!(
        summary["actor_restarts"], 0,
        "no actor was restarted: {summary}"
    );
    assert_eq!(summary["learner_restarts"], 0, "{summary}");
    assert_eq!(wait_no_process(s(run), Duration::from_secs(5)), vec![]);
}

/// A reward server with no dataset cannot load a scene by id (FAILED_PRECONDITION): the actor
/// reports the task instead of rolling it out again, and the learner fails the run with the
/// reward server's own message after the second report.
#[test]
fn a_reward_server_refusal_ends_the_run_with_the_servers_message() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny_dataset(tmp.path(), 2, 4);
    let run = tmp.path().join("run");
    let spawn = |bin: std::path::PathBuf, args: &[&str]| -> Child {
        Command::new(bin)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let first_line = |child: &mut Child| -> String {
        use std::io::BufRead;
        let mut line = String::new();
        std::io::BufReader::new(child.stdout.as_mut().unwrap())
            .read_line(&mut line)
            .unwrap();
        line.trim()
            .strip_prefix("listening ")
            .unwrap()
            .replace("grpc://", "http://")
    };
    /// Killed however the test ends.
    struct Reward(Child);
    impl Drop for Reward {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let mut reward = Reward(spawn(
        common::bin("reward-server"),
        &["--listen", "127.0.0.1:0", "--rule", "semantic-only"],
    ));
    let reward_addr = first_line(&mut reward.0);
    std::fs::create_dir_all(&run).unwrap();
    let cfg = checkpointed_run_config(tmp.path(), 2);
    let mut learner = spawn(
        common::bin("learner"),
        &[
            "--dataset",
            s(&ds),
            "--run",
            s(&run),
            "--listen",
            "127.0.0.1:0",
            "--reward",
            &reward_addr,
            "--config",
            s(&cfg),
            "--iterations",
            "2",
            "--finish-grace-s",
            "5",
        ],
    );
    let learner_addr = first_line(&mut learner);
    let actor = spawn(
        common::bin("actor"),
        &["--learner", &learner_addr, "--id", "a0", "--threads", "1"],
    );
    let start = Instant::now();
    let learner_out = learner.wait_with_output().unwrap();
    let actor_out = actor.wait_with_output().unwrap();
    drop(reward);
    let err = stderr(&learner_out);
    assert_eq!(learner_out.status.code(), Some(3), "{err}");
    assert!(start.elapsed() < Duration::from_secs(60));
    assert!(
        err.contains("the run cannot progress")
            && err.contains("failed 2 times (a0)")
            && err.contains("FAILED_PRECONDITION"),
        "{err}"
    );
    let status = json(&run.join("status.json")).unwrap();
    assert_eq!(status["state"], "failed", "{status}");
    // The actor reported, was told the run is over, and exited cleanly without retrying.
    let actor_err = stderr(&actor_out);
    assert!(actor_out.status.success(), "{actor_err}");
    assert!(
        actor_err.contains("reporting it to the learner")
            && !actor_err.contains("rolling out again"),
        "{actor_err}"
    );
}

#[test]
fn a_process_that_crashes_at_every_start_ends_the_run_after_its_restart_budget() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny_dataset(tmp.path(), 2, 6);
    let run = tmp.path().join("run");
    let start = Instant::now();
    let out = train(&ds, &run, &checkpointed_run_config(tmp.path(), 2))
        .args(["--actors", "1", "--iterations", "2"])
        .args(["--max-restarts", "2", "--restart-window-min", "5"])
        .env("FAILPOINTS", "actor-start=panic(crashing at start)")
        .output()
        .unwrap();
    let err = stderr(&out);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("actor-0 exited")
            && err.contains("after 2 restarts within 5 min (--max-restarts 2")
            && err.contains("crashing at start"),
        "{err}"
    );
    assert!(
        start.elapsed() < Duration::from_secs(60),
        "{:?}",
        start.elapsed()
    );
    let summary = json(&run.join("summary.json")).unwrap();
    assert_eq!(summary["actor_restarts"], 2, "{summary}");
    assert_eq!(wait_no_process(s(&run), Duration::from_secs(5)), vec![]);
}

/// Starts a supervised run that keeps its children busy, and returns it with their pids once
/// every child is up and an iteration is under way.
// The caller waits for the returned child (the lint cannot follow it out of the function).
#[allow(clippy::zombie_processes)]
fn busy_run(dir: &Path) -> (Child, std::path::PathBuf, Vec<i32>) {
    let ds = tiny_dataset(dir, 2, 7);
    let run = dir.join("run");
    let mut child = train(&ds, &run, &checkpointed_run_config(dir, 2))
        .args(["--actors", "2", "--iterations", "1000"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the run did not start");
        }
        let status = json(&run.join("status.json")).unwrap_or(Value::Null);
        if let Some(p) = json(&run.join("processes.json"))
            && status["iteration"].as_u64().unwrap_or(0) >= 1
        {
            let mut pids: Vec<i32> = [&p["reward_server"], &p["learner"]]
                .into_iter()
                .chain(p["actors"].as_array().unwrap())
                .filter_map(Value::as_i64)
                .map(|p| p as i32)
                .collect();
            pids.sort_unstable();
            if pids.len() == 4 && pids.iter().all(|&p| alive(p)) {
                return (child, run, pids);
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn two_interrupts_leave_no_child_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let (mut child, run, pids) = busy_run(tmp.path());
    let supervisor = Pid::from_raw(child.id() as i32);
    kill(supervisor, Signal::SIGINT).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    kill(supervisor, Signal::SIGINT).unwrap();
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    let left = wait_no_process(s(&run), Duration::from_secs(5));
    assert_eq!(left, vec![], "children {pids:?} left behind");
}

#[test]
fn a_killed_supervisor_leaves_no_child_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let (mut child, run, pids) = busy_run(tmp.path());
    child.kill().unwrap();
    child.wait().unwrap();
    let left = wait_no_process(s(&run), Duration::from_secs(5));
    assert_eq!(left, vec![], "children {pids:?} left behind");
}
