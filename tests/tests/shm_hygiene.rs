//! Shared-memory hygiene: a reward server killed with SIGKILL leaves iceoryx2 resources in
//! /dev/shm; the next server started on the same name removes them, and a clean stop leaves
//! /dev/shm as it was before the first start. The same for an actor killed during a shm run:
//! its restarted successor frees the dead node, and after the run nothing is left. (One test
//! in this binary: it counts /dev/shm entries, which parallel tests would disturb.)

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

mod common;
use common::{json, tiny_dataset, train};

fn iox2_entries() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n.starts_with("iox2"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn start(name: &str) -> Child {
    let mut child = Command::new(common::bin("reward-server"))
        .args([
            "--listen",
            &format!("shm://{name}"),
            "--rule",
            "semantic-only",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with("listening shm://"), "{line}");
    child
}

#[test]
fn a_killed_server_leaves_nothing_after_the_next_start() {
    let name = format!("fohyg-{}", std::process::id());
    let before = iox2_entries();
    let mut first = start(&name);
    kill(Pid::from_raw(first.id() as i32), Signal::SIGKILL).unwrap();
    first.wait().unwrap();
    let left = iox2_entries();
    assert!(
        left.len() > before.len(),
        "SIGKILL left nothing behind? {left:?}"
    );
    let mut second = start(&name);
    kill(Pid::from_raw(second.id() as i32), Signal::SIGTERM).unwrap();
    assert!(second.wait().unwrap().success());
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(
        iox2_entries(),
        before,
        "iceoryx2 resources left in /dev/shm"
    );

    // A supervised shm run in which one actor is killed with SIGKILL and restarted.
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny_dataset(tmp.path(), 2, 3);
    let cfg = common::small_run_config(tmp.path());
    let run = tmp.path().join("run");
    let child = train(&ds, &run, &cfg)
        .args(["--iterations", "5", "--actors", "2"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    let victim = loop {
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "the run did not start"
        );
        let it = json(&run.join("status.json"))
            .and_then(|v| v["iteration"].as_u64())
            .unwrap_or(0);
        if it >= 1
            && let Some(pid) =
                json(&run.join("processes.json")).and_then(|p| p["actors"][0].as_u64())
        {
            break pid;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    kill(Pid::from_raw(victim as i32), Signal::SIGKILL).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        json(&run.join("summary.json")).unwrap()["actor_restarts"]
            .as_u64()
            .unwrap()
            >= 1
    );
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(
        iox2_entries(),
        before,
        "a killed actor's iceoryx2 resources were left"
    );
}
