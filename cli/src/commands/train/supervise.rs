//! The supervised run: `foundobj train` starts one reward server, the learner and `--actors`
//! actors as child processes (the `reward-server`, `learner` and `actor` binaries beside
//! `foundobj`), shows one progress line from the learner's `status.json`, restarts a crashed
//! actor or reward server, stops everything cleanly on Ctrl-C, and prints a summary.
//!
//! Children run in their own process group, so Ctrl-C reaches only the supervisor, which
//! then stops the learner first (it checkpoints the last finished iteration), then the
//! actors and the reward server. Each child's stderr goes to `RUN/logs/NAME.log`;
//! `RUN/processes.json` names the live pids.

use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use serde::Serialize;
use serde_json::Value;

use super::{Args, RunConfig, Transport};
use reward_server::scoring::RewardRule;

/// One supervised child.
struct Proc {
    name: String,
    command: Vec<String>,
    log: PathBuf,
    child: Option<Child>,
    restarts: u32,
    exited: Option<std::process::ExitStatus>,
}

/// The binary `name` beside this executable.
fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("locating the foundobj executable")?;
    let path = exe.with_file_name(name);
    if !path.is_file() {
        bail!(
            "{} not found beside {} (build every binary: `cargo build --release -p foundobj`)",
            path.display(),
            exe.display()
        );
    }
    Ok(path)
}

impl Proc {
    fn new(name: &str, binary: &str, args: Vec<String>, logs: &Path) -> anyhow::Result<Self> {
        let mut command = vec![sibling(binary)?.to_string_lossy().to_string()];
        command.extend(args);
        Ok(Proc {
            name: name.to_string(),
            command,
            log: logs.join(format!("{name}.log")),
            child: None,
            restarts: 0,
            exited: None,
        })
    }

    /// Starts the process; with `wait_listening`, waits (up to `timeout`) for its
    /// `listening …` line on stdout and returns the addresses it printed.
    fn start(&mut self, wait_listening: usize, timeout: Duration) -> anyhow::Result<Vec<String>> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .with_context(|| format!("opening {}", self.log.display()))?;
        let mut child = Command::new(&self.command[0])
            .args(&self.command[1..])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(log)
            .process_group(0)
            .spawn()
            .with_context(|| format!("starting {}", self.command[0]))?;
        let stdout = child.stdout.take().expect("piped");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Some(address) = line.strip_prefix("listening ") {
                    let _ = tx.send(address.to_string());
                }
            }
        });
        self.child = Some(child);
        self.exited = None;
        let deadline = Instant::now() + timeout;
        let mut addresses = Vec::new();
        while addresses.len() < wait_listening {
            let left = deadline.saturating_duration_since(Instant::now());
            match rx.recv_timeout(left.min(Duration::from_millis(200))) {
                Ok(a) => addresses.push(a),
                Err(_) if left.is_zero() => {
                    bail!(
                        "{} did not start within {timeout:?}; see {}",
                        self.name,
                        self.log.display()
                    )
                }
                Err(_) => {
                    if let Some(status) = self.poll() {
                        bail!(
                            "{} exited during start-up ({status}); see {}:\n{}",
                            self.name,
                            self.log.display(),
                            tail(&self.log)
                        );
                    }
                }
            }
        }
        Ok(addresses)
    }

    fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// The exit status, once the process has exited.
    fn poll(&mut self) -> Option<std::process::ExitStatus> {
        if self.exited.is_none()
            && let Some(child) = &mut self.child
            && let Ok(Some(status)) = child.try_wait()
        {
            self.exited = Some(status);
        }
        self.exited
    }

    fn signal(&self, signal: Signal) {
        if self.exited.is_none()
            && let Some(pid) = self.pid()
        {
            let _ = kill(Pid::from_raw(pid as i32), signal);
        }
    }

    /// SIGTERM, then SIGKILL after `grace`; waits for the exit.
    fn stop(&mut self, grace: Duration) {
        self.signal(Signal::SIGTERM);
        let deadline = Instant::now() + grace;
        while self.poll().is_none() && self.child.is_some() {
            if Instant::now() > deadline {
                self.signal(Signal::SIGKILL);
                if let Some(c) = &mut self.child {
                    self.exited = c.wait().ok();
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Prints a line above the progress bar (also when stderr is not a terminal, where the bar
/// is hidden).
fn say(bar: &ProgressBar, line: impl AsRef<str>) {
    bar.suspend(|| eprintln!("{}", line.as_ref()));
}

/// The last lines of a log file.
fn tail(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(15)..].join("\n")
}

/// A free loopback port (for a gRPC child that must keep its address across restarts).
fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

#[derive(Serialize)]
struct Processes {
    supervisor: u32,
    reward_server: Option<u32>,
    learner: Option<u32>,
    actors: Vec<Option<u32>>,
}

fn write_processes(
    out: &Path,
    reward: &Proc,
    learner: &Proc,
    actors: &[Proc],
) -> anyhow::Result<()> {
    let p = Processes {
        supervisor: std::process::id(),
        reward_server: reward.pid(),
        learner: learner.pid(),
        actors: actors.iter().map(Proc::pid).collect(),
    };
    foundobj_learner::pseudo::write_atomic(
        &out.join("processes.json"),
        serde_json::to_string_pretty(&p)?.as_bytes(),
    )?;
    Ok(())
}

fn read_status(out: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(out.join("status.json")).ok()?).ok()
}

fn num(v: &Value, key: &str) -> Option<f64> {
    v.get(key).and_then(Value::as_f64)
}

/// Most restarts of one child before the run is given up.
const MAX_RESTARTS: u32 = 20;

/// Runs the supervised training.
pub fn run(args: &Args, out: &Path, config: &RunConfig) -> anyhow::Result<()> {
    if args.actors == 0 {
        bail!("--actors must be at least 1");
    }
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let stop = foundobj::process::stop_on_signals()?;
    let tag = format!("foundobj-{}", std::process::id());
    let dataset = config.dataset.display().to_string();

    // The reward server.
    let reward_toml = out.join("reward.toml");
    std::fs::write(&reward_toml, toml::to_string(&config.reward)?)
        .with_context(|| format!("writing {}", reward_toml.display()))?;
    let reward_listen = match args.transport {
        Transport::Shm => format!("shm://{tag}-reward"),
        Transport::Grpc => format!("127.0.0.1:{}", free_port()?),
    };
    let mut reward_args = vec![
        "--dataset".into(),
        dataset.clone(),
        "--listen".into(),
        reward_listen.clone(),
        "--preload".into(),
        "all".into(),
        "--config".into(),
        reward_toml.display().to_string(),
        "--rule".into(),
        config.reward.rule.to_string(),
        "--snapshot".into(),
        out.join("banks.json").display().to_string(),
    ];
    if config.reward.rule != RewardRule::SemanticOnly
        && let Some(cf) = &args.center_field
    {
        reward_args.extend(["--center-field".into(), cf.display().to_string()]);
    }
    let mut reward = Proc::new("reward-server", "reward-server", reward_args, &logs)?;
    let reward_address = match args.transport {
        Transport::Shm => reward_listen.clone(),
        Transport::Grpc => format!("http://{reward_listen}"),
    };

    // The learner.
    let learner_listen = match args.transport {
        Transport::Shm => format!("shm://{tag}-learner"),
        // A fixed port: a restarted learner must be where the actors look for it.
        Transport::Grpc => format!("127.0.0.1:{}", free_port()?),
    };
    let mut learner_args = vec![
        "--dataset".into(),
        dataset.clone(),
        "--run".into(),
        out.display().to_string(),
        "--listen".into(),
        learner_listen,
        "--reward".into(),
        reward_address.clone(),
        "--task-deadline-s".into(),
        args.task_deadline_s.to_string(),
    ];
    if args.resume {
        learner_args.push("--resume".into());
    }
    let mut learner = Proc::new("learner", "learner", learner_args, &logs)?;

    let start = Instant::now();
    reward.start(1, Duration::from_secs(300))?;
    let learner_address = match learner.start(1, Duration::from_secs(300)) {
        Ok(a) => a[0].replace("grpc://", "http://"),
        Err(e) => {
            reward.stop(Duration::from_secs(5));
            return Err(e);
        }
    };
    let threads = config.train.threads.to_string();
    let mut actors: Vec<Proc> = (0..args.actors)
        .map(|i| {
            Proc::new(
                &format!("actor-{i}"),
                "actor",
                vec![
                    "--learner".into(),
                    learner_address.clone(),
                    "--reward".into(),
                    reward_address.clone(),
                    "--dataset".into(),
                    dataset.clone(),
                    "--id".into(),
                    format!("actor-{i}"),
                    "--threads".into(),
                    threads.clone(),
                ],
                &logs,
            )
        })
        .collect::<anyhow::Result<_>>()?;
    for a in &mut actors {
        a.start(0, Duration::ZERO)?;
    }
    write_processes(out, &reward, &learner, &actors)?;
    eprintln!(
        "training {} → {} with {} actor(s) over {}; logs in {}",
        dataset,
        out.display(),
        args.actors,
        match args.transport {
            Transport::Shm => "shared memory",
            Transport::Grpc => "gRPC",
        },
        logs.display()
    );

    let bar = ProgressBar::new(config.train.iterations).with_style(
        ProgressStyle::with_template("{prefix} [{bar:25}] {pos}/{len} it {elapsed} {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix("train");
    let mut interrupted = false;
    let outcome: anyhow::Result<()> = loop {
        std::thread::sleep(Duration::from_millis(250));
        if let Some(s) = read_status(out) {
            bar.set_position(num(&s, "iteration").unwrap_or(0.0) as u64);
            let f = |k: &str, p: usize| num(&s, k).map_or("-".into(), |v| format!("{v:.p$}"));
            bar.set_message(format!(
                "success {} ({} at τ₀) reward {} lag {} traj/s {} actors {} pseudo {}",
                f("success_rate", 2),
                f("success_rate_at_default", 2),
                f("mean_return", 2),
                f("lag", 1),
                f("trajectories_per_s", 1),
                f("actors", 0),
                f("pseudo_masks", 0)
            ));
        }
        if stop.load(Ordering::Acquire) && !interrupted {
            interrupted = true;
            say(
                &bar,
                "stopping: the learner checkpoints the last finished iteration",
            );
            learner.signal(Signal::SIGTERM);
        }
        if let Some(status) = learner.poll() {
            if status.success() {
                break Ok(());
            }
            if interrupted || learner.restarts >= MAX_RESTARTS {
                break Err(anyhow::anyhow!(
                    "the learner failed ({status}); see {}:\n{}",
                    learner.log.display(),
                    tail(&learner.log)
                ));
            }
            // Resume from the last checkpoint (or start again when there is none yet); the
            // actors reconnect to the same address and old tasks are refused by id.
            let resumable = out.join("checkpoints/state.json").is_file();
            say(
                &bar,
                format!(
                    "learner exited ({status}); restarting it {}",
                    if resumable {
                        "from its last checkpoint"
                    } else {
                        "from the start"
                    }
                ),
            );
            learner.restarts += 1;
            if resumable && !learner.command.iter().any(|a| a == "--resume") {
                learner.command.push("--resume".into());
            }
            if let Err(e) = learner.start(1, Duration::from_secs(300)) {
                break Err(e);
            }
            write_processes(out, &reward, &learner, &actors)?;
        }
        if let Some(status) = reward.poll() {
            if reward.restarts >= MAX_RESTARTS {
                break Err(anyhow::anyhow!(
                    "the reward server keeps failing ({status})"
                ));
            }
            say(
                &bar,
                format!("reward server exited ({status}); restarting it"),
            );
            reward.restarts += 1;
            if let Err(e) = reward.start(1, Duration::from_secs(300)) {
                break Err(e);
            }
            write_processes(out, &reward, &learner, &actors)?;
        }
        for a in &mut actors {
            match a.poll() {
                Some(status) if !status.success() && !interrupted => {
                    if a.restarts >= MAX_RESTARTS {
                        say(
                            &bar,
                            format!("{} keeps failing ({status}); not restarted", a.name),
                        );
                        continue;
                    }
                    say(&bar, format!("{} exited ({status}); restarting it", a.name));
                    a.restarts += 1;
                    a.start(0, Duration::ZERO)?;
                }
                _ => {}
            }
        }
        write_processes(out, &reward, &learner, &actors)?;
    };
    bar.finish_and_clear();
    // The learner has told the actors the run is over; give them a moment, then stop them.
    let settle = Instant::now() + Duration::from_secs(5);
    while actors.iter_mut().any(|a| a.poll().is_none()) && Instant::now() < settle {
        std::thread::sleep(Duration::from_millis(50));
    }
    for a in &mut actors {
        a.stop(Duration::from_secs(5));
    }
    learner.stop(Duration::from_secs(30));
    reward.stop(Duration::from_secs(10));
    let _ = std::fs::remove_file(out.join("processes.json"));
    outcome?;
    summarise(
        out,
        &actors,
        &reward,
        &learner,
        start.elapsed(),
        interrupted,
    )
}

/// Prints the summary and writes `summary.json`.
fn summarise(
    out: &Path,
    actors: &[Proc],
    reward: &Proc,
    learner: &Proc,
    wall: Duration,
    interrupted: bool,
) -> anyhow::Result<()> {
    let status = read_status(out).unwrap_or(Value::Null);
    let eval: Value = std::fs::read_to_string(out.join("eval.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let restarts: u32 = actors.iter().map(|a| a.restarts).sum();
    let summary = serde_json::json!({
        "iterations": status.get("iteration"),
        "interrupted": interrupted,
        "wall_s": wall.as_secs_f64(),
        "actor_restarts": restarts,
        "reward_server_restarts": reward.restarts,
        "learner_restarts": learner.restarts,
        "status": status,
        "eval": eval,
    });
    foundobj_learner::pseudo::write_atomic(
        &out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    let f = |v: &Value, k: &str| num(v, k).map_or("-".into(), |x| format!("{x:.3}"));
    let n = |v: &Value, k: &str| {
        v.get(k)
            .and_then(Value::as_u64)
            .map_or("-".into(), |x| x.to_string())
    };
    println!(
        "{} iterations in {:.0} s{}: success rate {} (last; {} at the default threshold), \
         pseudo masks {}, trajectories {}, tasks re-issued {}, duplicates dropped {}, \
         actor restarts {restarts}",
        n(&status, "iteration"),
        wall.as_secs_f64(),
        if interrupted { " (interrupted)" } else { "" },
        f(&status, "success_rate"),
        f(&status, "success_rate_at_default"),
        n(&status, "pseudo_masks"),
        n(&status, "trajectories_received"),
        n(&status, "tasks_reissued"),
        n(&status, "submissions_duplicate"),
    );
    if let (Some(p), Some(a)) = (eval.get("pseudo"), eval.get("agent")) {
        println!(
            "pseudo masks (agent + NCut) on {} scenes: AP {} AP50 {} AP25 {}; agent only: AP {} AP50 {} AP25 {}",
            eval.get("scenes").and_then(Value::as_u64).unwrap_or(0),
            f(p, "ap"),
            f(p, "ap50"),
            f(p, "ap25"),
            f(a, "ap"),
            f(a, "ap50"),
            f(a, "ap25")
        );
    }
    println!("run folder: {}", out.display());
    Ok(())
}
