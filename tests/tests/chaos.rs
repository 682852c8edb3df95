//! Chaos: `foundobj bench chaos` runs the supervised training under a seeded random schedule
//! of SIGKILLs and SIGSTOP/SIGCONTs of every process kind (with overlaps, and fail points that
//! abort the learner and the reward server inside a write) and checks the run it leaves
//! behind against the same run without faults:
//!
//! * one actor, one reward server, over gRPC: byte for byte the fault-free run's metrics
//!   (timing, lag and retry columns aside), pseudo-label store, final checkpoint and bank
//!   snapshots;
//! * two actors, two reward servers, over shared memory: every iteration once and complete,
//!   no trajectory counted twice, the state readable after every kill, nothing left in /dev/shm, no
//!   orphans.
//!
//! The two run at the same time, each with its fault-free run beside it
//! (`--parallel-reference`): the gRPC runs create nothing in /dev/shm, so the shared-memory
//! check sees its own entries only. `FOUNDOBJ_CHAOS_SECONDS`
//! lengthens or shortens both schedules (default 180 s), `FOUNDOBJ_CHAOS_SEED` picks the
//! schedules' seed (default 1).

use std::process::Command;

use serde_json::Value;

mod common;
use common::{checkpointed_run_config, s, tiny_dataset};

fn env_or(name: &str, default: &str) -> String {
    std::env::var(name).unwrap_or_else(|_| default.to_string())
}

/// `foundobj bench chaos` with `flags` on a tiny dataset; its JSON report.
fn chaos(flags: &[&str]) -> Value {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny_dataset(tmp.path(), 2, 5);
    let cfg = checkpointed_run_config(tmp.path(), 1);
    let out = tmp.path().join("chaos");
    let seconds = env_or("FOUNDOBJ_CHAOS_SECONDS", "180");
    let seed = env_or("FOUNDOBJ_CHAOS_SEED", "1");
    let output = Command::new(common::bin("foundobj"))
        .args(["bench", "chaos", "--dataset", s(&ds), "--config", s(&cfg)])
        .args(["--out", s(&out), "--json", "--seconds", &seconds])
        .args(["--seed", &seed, "--parallel-reference"])
        .args(flags)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "foundobj bench chaos {flags:?} failed:\n{stderr}"
    );
    eprintln!("{stderr}");
    let report: Value = serde_json::from_slice(&output.stdout).expect("a JSON report");
    eprintln!(
        "chaos {flags:?}: injected {}, by kind {}, not reached {}, restarts learner {} reward \
         {} actor {}, re-issued {}, {:.0} s against {:.0} s fault-free",
        report["injected"].as_array().map_or(0, Vec::len),
        report["by_kind"],
        report["not_reached"],
        report["learner_restarts"],
        report["reward_server_restarts"],
        report["actor_restarts"],
        report["tasks_reissued"],
        report["chaos_wall_s"].as_f64().unwrap_or(0.0),
        report["reference_wall_s"].as_f64().unwrap_or(0.0)
    );
    report
}

/// The faults of `report` that found their process, by kind (`kill`, `stop`) and target
/// prefix (`learner`, `reward-server`, `actor`).
fn hits(report: &Value, kind: &str, target: &str) -> usize {
    report["injected"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|i| {
            !i["pid"].is_null()
                && i["action"]["kind"] == kind
                && i["target"].as_str().unwrap().starts_with(target)
        })
        .count()
}

fn assert_every_kind_was_hit(report: &Value) {
    let scaled = env_or("FOUNDOBJ_CHAOS_SECONDS", "180") != "180";
    for target in ["learner", "reward-server", "actor"] {
        let n = hits(report, "kill", target) + hits(report, "stop", target);
        // A shorter schedule than the default may miss a kind; the default's seed hits all.
        assert!(
            scaled || n > 0,
            "the schedule never hit a {target}: {report}"
        );
    }
    // The run lasts about as long as the schedule: most faults come while it is running.
    let due = report["injected"].as_array().unwrap().len();
    let late = report["not_reached"].as_u64().unwrap() as usize;
    assert!(
        scaled || late * 3 <= due + late,
        "{late} of {} faults came after the run had finished: {report}",
        due + late
    );
    assert!(report["passed"].as_bool().unwrap(), "{report}");
    assert_eq!(report["violations"].as_array().unwrap().len(), 0);
}

#[test]
fn one_actor_under_chaos_ends_exactly_as_without_faults() {
    let report = chaos(&[
        "--iterations",
        "150",
        "--actors",
        "1",
        "--transport",
        "grpc",
        "--expect",
        "exact",
    ]);
    assert_every_kind_was_hit(&report);
    assert_eq!(
        report["differences"].as_array().unwrap().len(),
        0,
        "{report}"
    );
    assert!(
        report["learner_restarts"].as_u64().unwrap() >= 1,
        "{report}"
    );
}

#[test]
fn two_actors_and_two_reward_servers_keep_the_invariants() {
    let report = chaos(&[
        "--iterations",
        "150",
        "--actors",
        "2",
        "--reward-servers",
        "2",
        "--transport",
        "shm",
        "--expect",
        "invariants",
    ]);
    assert_every_kind_was_hit(&report);
    assert!(
        report["reward_server_restarts"].as_u64().unwrap() >= 1,
        "{report}"
    );
}
