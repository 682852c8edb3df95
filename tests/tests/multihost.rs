//! The distributed run across separate network hosts: network namespaces joined by veth links
//! to one bridge — the learner on one host, two reward servers on another, an actor on each of
//! two more — over gRPC between those addresses. Midway one actor host's link goes down for a
//! few seconds and comes back; the run must complete with every accepted trajectory counted
//! once, and both actors must exit cleanly. Needs root (CAP_NET_ADMIN); elsewhere the test says
//! why and does nothing.

use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use foundobj_process::netns::Topology;

mod common;
use common::{json, s, tiny_dataset};

fn bin(name: &str) -> String {
    common::bin(name).to_str().unwrap().to_string()
}

/// Kills the processes when the test ends, however it ends.
struct Procs(Vec<Child>);

impl Drop for Procs {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

const TOKEN: &str = "multihost-test-token";

#[test]
fn a_run_across_namespace_hosts_survives_a_link_flap() {
    if let Err(e) = Topology::available() {
        eprintln!("SKIPPED: network namespaces cannot be created here ({e}); run as root");
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny_dataset(tmp.path(), 2, 3);
    let cfg = common::small_run_config(tmp.path());
    let topology = Topology::create(&format!("fo{}", std::process::id() % 100_000), 77, 4).unwrap();
    let h = topology.hosts();
    let (learner_ip, reward_ip) = (h[0].ip.clone(), h[1].ip.clone());
    let logs = tmp.path().join("logs");
    std::fs::create_dir_all(&logs).unwrap();
    let log = |name: &str| std::fs::File::create(logs.join(format!("{name}.log"))).unwrap();
    let mut procs = Procs(Vec::new());
    let spawn = |host: usize, name: &str, program: &str, args: Vec<String>| -> Child {
        topology
            .command(host, &bin(program))
            .args(args)
            .env("FOUNDOBJ_TOKEN", TOKEN)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log(name))
            .spawn()
            .unwrap()
    };
    let mut rewards = Vec::new();
    for (i, port) in [50061, 50062].into_iter().enumerate() {
        let args = vec![
            "--dataset".into(),
            s(&ds).into(),
            "--listen".into(),
            format!("{reward_ip}:{port}"),
            "--rule".into(),
            "semantic-only".into(),
        ];
        procs
            .0
            .push(spawn(1, &format!("reward-{i}"), "reward-server", args));
        rewards.push(format!("http://{reward_ip}:{port}"));
    }
    let run = tmp.path().join("run");
    let mut learner_args = vec![
        "--dataset".into(),
        s(&ds).into(),
        "--run".into(),
        s(&run).into(),
        "--config".into(),
        s(&cfg).into(),
        "--listen".into(),
        format!("{learner_ip}:50071"),
        "--iterations".into(),
        "6".into(),
        "--task-deadline-s".into(),
        "4".into(),
    ];
    for r in &rewards {
        learner_args.extend(["--reward".into(), r.clone()]);
    }
    let mut learner = spawn(0, "learner", "learner", learner_args);
    for (i, host) in [2, 3].into_iter().enumerate() {
        let args = vec![
            "--learner".into(),
            format!("http://{learner_ip}:50071"),
            "--dataset".into(),
            s(&ds).into(),
            "--id".into(),
            format!("actor-{i}"),
            "--give-up-after-s".into(),
            "30".into(),
        ];
        procs
            .0
            .push(spawn(host, &format!("actor-{i}"), "actor", args));
    }
    // Once training is under way, cut actor host 2 off for 6 s, then reconnect it.
    let start = Instant::now();
    let mut flapped = false;
    let status = loop {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the run did not finish; logs in {}",
            logs.display()
        );
        if let Some(st) = learner.try_wait().unwrap() {
            break st;
        }
        let it = json(&run.join("status.json"))
            .and_then(|s| s["iteration"].as_u64())
            .unwrap_or(0);
        if it >= 2 && !flapped {
            topology.set_link(2, false).unwrap();
            std::thread::sleep(Duration::from_secs(6));
            topology.set_link(2, true).unwrap();
            flapped = true;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let learner_log = std::fs::read_to_string(logs.join("learner.log")).unwrap_or_default();
    assert!(status.success(), "learner failed:\n{learner_log}");
    assert!(flapped, "the run ended before the link could be taken down");
    let st = json(&run.join("status.json")).unwrap();
    assert_eq!(st["state"], "done");
    assert_eq!(st["iteration"], 6);
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|c| *c == "trajectories").unwrap();
    let sampled: u64 = metrics
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(col).unwrap().parse::<u64>().unwrap())
        .sum();
    assert_eq!(st["trajectories_received"].as_u64().unwrap(), sampled);
    assert_eq!(metrics.lines().count(), 7);
    // Both actors finish cleanly: the learner waits (--finish-grace-s) until each actor it
    // has seen has been told the run is over, so the flapped one, whose task was re-issued
    // while it was cut off, hears it too instead of retrying a learner that has gone.
    let deadline = Instant::now() + Duration::from_secs(30);
    for (i, actor) in procs.0[2..4].iter_mut().enumerate() {
        loop {
            if let Some(st) = actor.try_wait().unwrap() {
                let log = std::fs::read_to_string(logs.join(format!("actor-{i}.log")))
                    .unwrap_or_default();
                assert!(st.success(), "actor-{i} failed:\n{log}");
                break;
            }
            assert!(Instant::now() < deadline, "actor-{i} did not exit");
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    if std::env::var_os("FOUNDOBJ_TEST_DEBUG").is_some() {
        eprintln!(
            "{}",
            std::fs::read_to_string(logs.join("actor-0.log")).unwrap_or_default()
        );
    }
    eprintln!(
        "multi-host run: {} tasks re-issued, {} duplicates dropped",
        st["tasks_reissued"], st["submissions_duplicate"]
    );
}
