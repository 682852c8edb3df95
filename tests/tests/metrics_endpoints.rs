//! `/metrics` on every process of a run (DESIGN §7): a reward server, a learner and an actor
//! started by hand with `--metrics-addr 127.0.0.1:0` each serve Prometheus text with their
//! share of the time split while the run goes on.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{s, tiny_dataset};

/// Killed however the test ends.
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `bin` with `args`; the lines it prints before its `metrics` line, and that URL.
fn start(bin: &str, args: &[&str]) -> (Killed, Vec<String>, String) {
    let mut child = Command::new(common::bin(bin))
        .args(args)
        .args(["--metrics-addr", "127.0.0.1:0"])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut before = Vec::new();
    let url = loop {
        let line = lines.next().expect("a metrics line").unwrap();
        if let Some(url) = line.strip_prefix("metrics ") {
            break url.to_string();
        }
        before.push(line);
    };
    // Keep reading so that the process never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines {});
    (Killed(child), before, url)
}

/// `GET url` (`http://HOST:PORT/metrics`): the body.
fn get(url: &str) -> String {
    let rest = url.strip_prefix("http://").unwrap();
    let (host, path) = rest.split_once('/').unwrap();
    let mut stream = std::net::TcpStream::connect(host).unwrap();
    write!(
        stream,
        "GET /{path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut out = String::new();
    stream.read_to_string(&mut out).unwrap();
    assert!(out.starts_with("HTTP/1.1 200"), "{out}");
    out.split_once("\r\n\r\n").unwrap().1.to_string()
}

/// The value of the sample `name` (`metric{label="…"}`) in a Prometheus text body.
fn sample(body: &str, name: &str) -> Option<f64> {
    body.lines()
        .find_map(|l| l.strip_prefix(name)?.trim().parse().ok())
}

#[test]
fn every_process_serves_its_time_split_on_metrics() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny_dataset(tmp.path(), 2, 5);
    let cfg = common::small_run_config(tmp.path());
    let run = tmp.path().join("run");
    let (_reward, listening, reward_metrics) = start(
        "reward-server",
        &[
            "--dataset",
            s(&ds),
            "--listen",
            "127.0.0.1:0",
            "--rule",
            "semantic-only",
        ],
    );
    let reward = listening[0]
        .strip_prefix("listening ")
        .unwrap()
        .replace("grpc://", "http://");
    let (_learner, listening, learner_metrics) = start(
        "learner",
        &[
            "--dataset",
            s(&ds),
            "--run",
            s(&run),
            "--listen",
            "127.0.0.1:0",
            "--reward",
            &reward,
            "--config",
            s(&cfg),
            "--iterations",
            "500",
        ],
    );
    let learner = listening[0]
        .strip_prefix("listening ")
        .unwrap()
        .replace("grpc://", "http://");
    let (_actor, _, actor_metrics) = start("actor", &["--learner", &learner, "--id", "a0"]);

    // Once two iterations are done, every process has counted its phases.
    let start = Instant::now();
    let learner_body = loop {
        let body = get(&learner_metrics);
        if sample(&body, "foundobj_learner_events_total{event=\"iterations\"}").unwrap_or(0.0)
            >= 2.0
        {
            break body;
        }
        assert!(start.elapsed() < Duration::from_secs(120), "{body}");
        std::thread::sleep(Duration::from_millis(200));
    };
    for phase in [
        "plan",
        "wait",
        "update",
        "rollout_policy",
        "rollout_reward",
        "actor_prepare",
    ] {
        let v = sample(
            &learner_body,
            &format!("foundobj_learner_phase_seconds_total{{phase=\"{phase}\"}}"),
        );
        assert!(
            v.is_some_and(|v| v > 0.0),
            "learner phase {phase}: {learner_body}"
        );
    }
    assert!(
        sample(
            &learner_body,
            "foundobj_learner_events_total{event=\"trajectories\"}"
        )
        .unwrap()
            > 0.0
    );
    let actor_body = get(&actor_metrics);
    for phase in ["task_wait", "prepare", "policy", "reward", "submit"] {
        let v = sample(
            &actor_body,
            &format!("foundobj_actor_phase_seconds_total{{phase=\"{phase}\"}}"),
        );
        assert!(
            v.is_some_and(|v| v > 0.0),
            "actor phase {phase}: {actor_body}"
        );
    }
    assert!(sample(&actor_body, "foundobj_actor_events_total{event=\"tasks\"}").unwrap() >= 2.0);
    let reward_body = get(&reward_metrics);
    for phase in ["queue", "eligibility", "cut_cost"] {
        let v = sample(
            &reward_body,
            &format!("reward_phase_seconds_total{{phase=\"{phase}\"}}"),
        );
        assert!(
            v.is_some_and(|v| v > 0.0),
            "reward server phase {phase}: {reward_body}"
        );
    }
}
