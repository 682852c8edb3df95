//! Fault injection on a real supervised run (`foundobj train`, shared memory, two actors):
//! the learner is killed with SIGKILL mid-run and comes back from its last checkpoint, an
//! actor is stopped with SIGSTOP past its task deadline and continued (its late submission is
//! dropped as a duplicate or unknown task), and the reward server is killed and restarted from
//! its bank snapshot. At the end every iteration is in metrics.csv exactly once, the last
//! learner process counted each trajectory it accepted once, and the checkpoints and the
//! pseudo-label store load.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use serde_json::Value;

mod common;
use common::{checkpointed_run_config, json, s, tiny_dataset, train};

fn signal(pid: u64, sig: Signal) {
    let _ = kill(Pid::from_raw(pid as i32), sig);
}

#[test]
fn the_run_survives_killed_and_stopped_processes() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny_dataset(tmp.path(), 2, 3);
    let cfg = checkpointed_run_config(tmp.path(), 1);
    let run = tmp.path().join("run");
    let iterations = 9u64;
    let child = train(&ds, &run, &cfg)
        .args(["--iterations", &iterations.to_string(), "--actors", "2"])
        .args(["--task-deadline-s", "3"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let status = || json(&run.join("status.json")).unwrap_or(Value::Null);
    let pid = |role: &str| -> Option<u64> {
        let p = json(&run.join("processes.json"))?;
        match role {
            "actor-1" => p["actors"][1].as_u64(),
            r => p[r].as_u64(),
        }
    };
    let start = Instant::now();
    let wait_for = |what: &str, cond: &dyn Fn(&Value) -> bool| {
        loop {
            assert!(
                start.elapsed() < Duration::from_secs(400),
                "timed out waiting for {what}"
            );
            if cond(&status()) {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    let it = |v: &Value| v["iteration"].as_u64().unwrap_or(0);

    // 1. The learner dies mid-run.
    wait_for("iteration 2", &|v| it(v) >= 2);
    let first_learner = pid("learner").unwrap();
    signal(first_learner, Signal::SIGKILL);
    wait_for("the resumed learner", &|v| {
        v["resumed_from"].as_u64().unwrap_or(0) >= 1 && it(v) > v["resumed_from"].as_u64().unwrap()
    });
    assert_ne!(pid("learner"), Some(first_learner));

    // 2. An actor freezes past its deadline and wakes up.
    let actor = pid("actor-1").unwrap();
    signal(actor, Signal::SIGSTOP);
    std::thread::sleep(Duration::from_secs(5));
    signal(actor, Signal::SIGCONT);

    // 3. The reward server dies.
    let resumed = status()["resumed_from"].as_u64().unwrap();
    wait_for("two more iterations", &|v| it(v) >= resumed + 3);
    let reward = pid("reward_server").unwrap();
    signal(reward, Signal::SIGKILL);

    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "foundobj train failed:\n{stderr}");
    let summary = json(&run.join("summary.json")).unwrap();
    assert!(
        summary["learner_restarts"].as_u64().unwrap() >= 1,
        "{summary}"
    );
    assert!(
        summary["reward_server_restarts"].as_u64().unwrap() >= 1,
        "{summary}"
    );
    let st = &summary["status"];
    assert_eq!(st["iteration"], iterations);
    assert_eq!(st["state"], "done");

    // Every iteration once; the last learner process's trajectories counted once.
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|c| *c == n).unwrap();
    let rows: Vec<Vec<&str>> = metrics
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let its: Vec<u64> = rows
        .iter()
        .map(|r| r[col("iteration")].parse().unwrap())
        .collect();
    assert_eq!(its, (1..=iterations).collect::<Vec<_>>());
    let resumed_from = st["resumed_from"].as_u64().unwrap();
    let received: u64 = rows
        .iter()
        .filter(|r| r[col("iteration")].parse::<u64>().unwrap() > resumed_from)
        .map(|r| r[col("trajectories")].parse::<u64>().unwrap())
        .sum();
    assert_eq!(st["trajectories_received"].as_u64().unwrap(), received);
    // Dropped submissions are counted with their kind, not lost silently.
    let dropped = st["submissions_duplicate"].as_u64().unwrap()
        + st["submissions_unknown"].as_u64().unwrap()
        + st["submissions_rejected"].as_u64().unwrap();
    eprintln!(
        "faults survived: learner restarts {}, reward-server restarts {}, actor restarts {}, tasks re-issued {}, \
         dropped submissions {dropped}",
        summary["learner_restarts"],
        summary["reward_server_restarts"],
        summary["actor_restarts"],
        st["tasks_reissued"]
    );

    // Checkpoints and the pseudo-label store load: export reads both.
    let state = json(&run.join("checkpoints/state.json")).unwrap();
    assert_eq!(state["iteration"], iterations);
    let pred = tmp.path().join("pred");
    let export = Command::new(common::bin("foundobj"))
        .args(["export", "--run", s(&run), "--out", s(&pred)])
        .output()
        .unwrap();
    assert!(
        export.status.success(),
        "{}",
        String::from_utf8_lossy(&export.stderr)
    );
}
