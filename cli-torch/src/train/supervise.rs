//! The supervised run: `foundobj train` starts `--reward-servers` reward servers (one by
//! default), the learner and `--actors` actors as child processes (the `reward-server`,
//! `learner` and `actor` binaries beside `foundobj`), shows one progress line from the
//! learner's `status.json`, restarts a crashed process (the learner from its last
//! checkpoint), stops everything cleanly on Ctrl-C, and prints a summary.
//!
//! Children run in their own process group, so Ctrl-C reaches only the supervisor, which
//! then stops the learner first (it checkpoints the last finished iteration), then the
//! actors and the reward server. A second Ctrl-C kills every child's process group before
//! the supervisor exits, and each child is started with a parent-death signal (SIGKILL), so
//! even a supervisor killed with SIGKILL leaves no process behind. Each child's stderr goes
//! to `RUN/logs/NAME.log`; `RUN/processes.json` names the live pids.
//!
//! Restarts follow a budget, like a crash-loop back-off: a process restarted more than
//! `--max-restarts` times within `--restart-window-min` minutes stops the run with the last
//! lines of its log, and restarts after the first in a window wait 1, 2, 4, … s (at most
//! 30 s). Fault injection (the `fail` crate): `FAILPOINTS` reaches every child at every start
//! (a process that crashes at every start); `FOUNDOBJ_FAILPOINTS_<NAME>` (`LEARNER`,
//! `REWARD_SERVER`, `REWARD_SERVER_1`, `ACTOR_0`, …) arms fail points for the first start of
//! that child alone, so that the fault it injects does not recur in its restart (`foundobj
//! bench chaos`). A learner that exits with [`EXIT_RUN_FAILED`] (a task failed the same way twice:
//! retrying cannot fix it) stops the run at once with its reason.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use serde::Serialize;
use serde_json::Value;

use foundobj_process::Transport;
use foundobj_process::threads::{ProcessThreads, ThreadPlan};

use super::{Args, RunConfig};
use foundobj_cli::siblings::sibling;
use foundobj_process::EXIT_RUN_FAILED;
use foundobj_scoring::RewardRule;

/// One supervised child.
struct Proc {
    name: String,
    command: Vec<String>,
    log: PathBuf,
    child: Option<Child>,
    restarts: u32,
    /// When the restarts of the current window happened.
    recent_restarts: VecDeque<Instant>,
    /// When a restart that waits out its back-off is due.
    restart_due: Option<Instant>,
    exited: Option<std::process::ExitStatus>,
}

/// How often a child may be restarted (`--max-restarts` within `--restart-window-min`).
#[derive(Debug, Clone, Copy)]
struct RestartBudget {
    max: u32,
    window: Duration,
}

/// Longest wait before a restart.
const MAX_BACKOFF: Duration = Duration::from_secs(30);

/// The pids (= process group ids) of the children alive now, for the forced exit of a second
/// Ctrl-C.
static CHILDREN: std::sync::Mutex<Vec<i32>> = std::sync::Mutex::new(Vec::new());

fn children() -> std::sync::MutexGuard<'static, Vec<i32>> {
    CHILDREN.lock().unwrap_or_else(|e| e.into_inner())
}

/// Kills the process group of every child still registered (the forced exit).
fn kill_children() {
    for &pid in children().iter() {
        let _ = nix::sys::signal::killpg(Pid::from_raw(pid), Signal::SIGKILL);
    }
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
            recent_restarts: VecDeque::new(),
            restart_due: None,
            exited: None,
        })
    }

    /// Books a restart against `budget`: the time it may start (after the back-off), or the
    /// error that stops the run when the budget is spent.
    fn book_restart(
        &mut self,
        budget: RestartBudget,
        status: ExitStatus,
    ) -> anyhow::Result<Instant> {
        let now = Instant::now();
        while self
            .recent_restarts
            .front()
            .is_some_and(|&t| now.duration_since(t) > budget.window)
        {
            self.recent_restarts.pop_front();
        }
        if self.recent_restarts.len() as u32 >= budget.max {
            bail!(
                "{} exited ({status}) after {} restarts within {:.0} min (--max-restarts {} \
                 --restart-window-min {}); the last lines of {}:\n{}",
                self.name,
                self.recent_restarts.len(),
                budget.window.as_secs_f64() / 60.0,
                budget.max,
                budget.window.as_secs_f64() / 60.0,
                self.log.display(),
                tail(&self.log)
            );
        }
        let backoff = match self.recent_restarts.len() {
            0 => Duration::ZERO,
            n => Duration::from_secs(1 << (n - 1).min(5)).min(MAX_BACKOFF),
        };
        self.recent_restarts.push_back(now);
        self.restarts += 1;
        Ok(now + backoff)
    }

    /// The last line of the child's log (the reason it exited, as often as not).
    fn last_log_line(&self) -> String {
        tail(&self.log)
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("")
            .chars()
            .take(160)
            .collect()
    }

    /// Starts the process; with `wait_listening`, waits (up to `timeout`) for its
    /// `listening …` line on stdout and returns the addresses it printed.
    fn start(&mut self, wait_listening: usize, timeout: Duration) -> anyhow::Result<Vec<String>> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)
            .with_context(|| format!("opening {}", self.log.display()))?;
        let supervisor = std::process::id();
        let mut command = Command::new(&self.command[0]);
        let (policy, value) = ThreadPlan::WAIT_POLICY;
        if std::env::var_os(policy).is_none() {
            command.env(policy, value);
        }
        if self.restarts == 0
            && let Some(spec) =
                std::env::var_os(foundobj_process::child_failpoints_variable(&self.name))
        {
            command.env("FAILPOINTS", spec);
        }
        command
            .args(&self.command[1..])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(log)
            .process_group(0);
        // SAFETY: between fork and exec the hook calls only async-signal-safe functions
        // (prctl, getppid) and allocates nothing.
        unsafe {
            command.pre_exec(move || {
                // The child dies with the supervisor (with the thread that started it: every
                // child is started from the supervising thread). A supervisor that died before
                // the signal was armed leaves the child to init: it exits at once.
                nix::sys::prctl::set_pdeathsig(Signal::SIGKILL).map_err(std::io::Error::from)?;
                if nix::unistd::getppid().as_raw() as u32 != supervisor {
                    return Err(std::io::Error::other("the supervisor is gone"));
                }
                Ok(())
            });
        }
        let mut child = command
            .spawn()
            .with_context(|| format!("starting {}", self.command[0]))?;
        children().push(child.id() as i32);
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
            let pid = child.id() as i32;
            children().retain(|&p| p != pid);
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
                    let pid = c.id() as i32;
                    children().retain(|&p| p != pid);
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
    const LINES: usize = 15;
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let mut from = lines.len().saturating_sub(LINES);
    // A panic's message, not the frames of its backtrace, says why the process died.
    if let Some(panic) = lines[lines.len().saturating_sub(200)..]
        .iter()
        .rposition(|l| l.contains("panicked at"))
    {
        from = from.min(lines.len().saturating_sub(200) + panic);
    }
    lines[from..(from + LINES).min(lines.len())].join("\n")
}

/// A free loopback port (for a gRPC child that must keep its address across restarts).
fn free_port() -> anyhow::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port())
}

#[derive(Serialize)]
struct ProcessesFile {
    supervisor: u32,
    /// The first reward server (the only one unless `--reward-servers` says otherwise).
    reward_server: Option<u32>,
    reward_servers: Vec<Option<u32>>,
    learner: Option<u32>,
    actors: Vec<Option<u32>>,
}

fn write_processes(out: &Path, procs: &Processes) -> anyhow::Result<()> {
    let p = ProcessesFile {
        supervisor: std::process::id(),
        reward_server: procs.rewards.first().and_then(Proc::pid),
        reward_servers: procs.rewards.iter().map(Proc::pid).collect(),
        learner: procs.learner.pid(),
        actors: procs.actors.iter().map(Proc::pid).collect(),
    };
    foundobj_core::atomic::write_atomic_bytes(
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

/// The processes of a supervised run.
struct Processes {
    rewards: Vec<Proc>,
    learner: Proc,
    actors: Vec<Proc>,
}

/// The reward servers and the learner of a run, not started yet; the reward servers'
/// addresses for the actors.
fn plan_processes(
    args: &Args,
    out: &Path,
    config: &RunConfig,
    plan: &ThreadPlan,
    logs: &Path,
) -> anyhow::Result<(Vec<Proc>, Proc, Vec<String>)> {
    let tag = format!("foundobj-{}", std::process::id());
    let dataset = config.dataset.display().to_string();
    // The children log as this process does (`foundobj --log-format`).
    let log_format = foundobj_process::log_format().as_str();
    let reward_toml = out.join("reward.toml");
    std::fs::write(&reward_toml, toml::to_string(&config.reward)?)
        .with_context(|| format!("writing {}", reward_toml.display()))?;
    let mut rewards = Vec::new();
    let mut reward_addresses = Vec::new();
    for j in 0..args.reward_servers.max(1) {
        // The first server keeps the names of a run with one.
        let suffix = if j == 0 {
            String::new()
        } else {
            format!("-{j}")
        };
        let reward_listen = match args.transport {
            Transport::Shm => format!("shm://{tag}-reward{suffix}"),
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
            out.join(format!("banks{suffix}.json"))
                .display()
                .to_string(),
            "--log-format".into(),
            log_format.into(),
        ];
        if config.reward.rule != RewardRule::SemanticOnly
            && let Some(cf) = &args.center_field
        {
            reward_args.extend(["--center-field".into(), cf.display().to_string()]);
        }
        reward_args.extend([
            "--threads".into(),
            plan.reward_server.compute.to_string(),
            "--io-threads".into(),
            plan.reward_server.io.to_string(),
        ]);
        let name = format!("reward-server{suffix}");
        rewards.push(Proc::new(&name, "reward-server", reward_args, logs)?);
        reward_addresses.push(match args.transport {
            Transport::Shm => reward_listen,
            Transport::Grpc => format!("http://{reward_listen}"),
        });
    }
    let learner_listen = match args.transport {
        Transport::Shm => format!("shm://{tag}-learner"),
        // A fixed port: a restarted learner must be where the actors look for it.
        Transport::Grpc => format!("127.0.0.1:{}", free_port()?),
    };
    let mut learner_args = vec![
        "--dataset".into(),
        dataset,
        "--run".into(),
        out.display().to_string(),
        "--listen".into(),
        learner_listen,
        "--task-deadline-s".into(),
        args.task_deadline_s.to_string(),
        "--threads".into(),
        compute_threads(config, plan.learner).to_string(),
        "--io-threads".into(),
        plan.learner.io.to_string(),
        "--log-format".into(),
        log_format.into(),
    ];
    for address in &reward_addresses {
        learner_args.extend(["--reward".into(), address.clone()]);
    }
    if args.resume {
        learner_args.push("--resume".into());
    }
    let learner = Proc::new("learner", "learner", learner_args, logs)?;
    Ok((rewards, learner, reward_addresses))
}

/// The threads of the run's processes on the cores of `--cores` (default: this machine's).
fn thread_plan(args: &Args) -> ThreadPlan {
    let cores = args.cores.unwrap_or_else(ThreadPlan::available_cores);
    ThreadPlan::new(cores, args.actors, args.reward_servers.max(1))
}

/// A process's libtorch threads: `--threads` (the configuration's `threads`) when set, else
/// the plan's.
fn compute_threads(config: &RunConfig, planned: ProcessThreads) -> usize {
    match config.train.threads {
        0 => planned.compute,
        n => n,
    }
}

/// Starts the reward server, the learner and the actors.
fn start_processes(
    args: &Args,
    out: &Path,
    config: &RunConfig,
    logs: &Path,
) -> anyhow::Result<Processes> {
    let plan = thread_plan(args);
    eprintln!(
        "threads on {} core(s): learner {}, reward server {}, {} actor(s) {} each{}",
        plan.cores,
        compute_threads(config, plan.learner),
        plan.reward_server.compute,
        args.actors,
        compute_threads(config, plan.actor),
        if config.train.threads > 0 {
            " (--threads)"
        } else {
            ""
        }
    );
    let (mut rewards, mut learner, reward_addresses) =
        plan_processes(args, out, config, &plan, logs)?;
    let stop_rewards = |rewards: &mut [Proc]| {
        for r in rewards {
            r.stop(Duration::from_secs(5));
        }
    };
    for j in 0..rewards.len() {
        if let Err(e) = rewards[j].start(1, Duration::from_secs(300)) {
            stop_rewards(&mut rewards[..j]);
            return Err(e);
        }
    }
    let learner_address = match learner.start(1, Duration::from_secs(300)) {
        Ok(a) => a[0].replace("grpc://", "http://"),
        Err(e) => {
            stop_rewards(&mut rewards);
            return Err(e);
        }
    };
    let threads = compute_threads(config, plan.actor).to_string();
    let dataset = config.dataset.display().to_string();
    let mut actors: Vec<Proc> = (0..args.actors)
        .map(|i| {
            Proc::new(
                &format!("actor-{i}"),
                "actor",
                [
                    "--learner".into(),
                    learner_address.clone(),
                    "--dataset".into(),
                    dataset.clone(),
                    "--id".into(),
                    format!("actor-{i}"),
                    "--threads".into(),
                    threads.clone(),
                    "--log-format".into(),
                    foundobj_process::log_format().as_str().into(),
                ]
                .into_iter()
                .chain(
                    reward_addresses
                        .iter()
                        .flat_map(|a| ["--reward".to_string(), a.clone()]),
                )
                .collect(),
                logs,
            )
        })
        .collect::<anyhow::Result<_>>()?;
    for a in &mut actors {
        a.start(0, Duration::ZERO)?;
    }
    let procs = Processes {
        rewards,
        learner,
        actors,
    };
    write_processes(out, &procs)?;
    Ok(procs)
}

/// The progress line's text from `status.json`, with the restarts and the last error while
/// the run is still trying.
fn progress_message(s: &Value, restarts: u32, last_error: Option<&str>) -> String {
    let f = |k: &str, p: usize| num(s, k).map_or("-".into(), |v| format!("{v:.p$}"));
    let mut message = format!(
        "success {} ({} at τ₀) reward {} lag {} traj/s {} actors {} pseudo {}",
        f("success_rate", 2),
        f("success_rate_at_default", 2),
        f("mean_return", 2),
        f("lag", 1),
        f("trajectories_per_s", 1),
        f("actors", 0),
        f("pseudo_masks", 0)
    );
    if restarts > 0 {
        message.push_str(&format!(" restarts {restarts}"));
        if let Some(e) = last_error {
            message.push_str(&format!(" (last: {e})"));
        }
    }
    message
}

/// What the supervising loop tracks between ticks.
struct Watch {
    budget: RestartBudget,
    interrupted: bool,
    last_error: Option<String>,
}

impl Watch {
    /// Handles a child that exited with `status` (not the learner finishing): books and
    /// schedules its restart, or stops the run when the budget is spent.
    fn exited(
        &mut self,
        bar: &ProgressBar,
        p: &mut Proc,
        status: ExitStatus,
    ) -> anyhow::Result<()> {
        let last = p.last_log_line();
        self.last_error = Some(format!("{}: {status}: {last}", p.name));
        let due = p.book_restart(self.budget, status)?;
        let wait = due.saturating_duration_since(Instant::now());
        say(
            bar,
            format!(
                "{} exited ({status}); restarting it{}",
                p.name,
                if wait.is_zero() {
                    String::new()
                } else {
                    format!(" in {:.0} s", wait.as_secs_f64())
                }
            ),
        );
        p.restart_due = Some(due);
        Ok(())
    }

    /// One tick of the supervising loop: `Some(result)` when the run is over.
    fn tick(
        &mut self,
        bar: &ProgressBar,
        out: &Path,
        procs: &mut Processes,
    ) -> Option<anyhow::Result<()>> {
        let now = Instant::now();
        let Processes {
            rewards,
            learner,
            actors,
        } = procs;
        if learner.restart_due.is_none()
            && let Some(status) = learner.poll()
        {
            if status.success() {
                return Some(Ok(()));
            }
            if status.code() == Some(EXIT_RUN_FAILED) {
                let why = read_status(out)
                    .and_then(|s| s.get("error").and_then(Value::as_str).map(String::from))
                    .unwrap_or_else(|| tail(&learner.log));
                return Some(Err(anyhow::anyhow!(
                    "the run failed and retrying cannot fix it: {why}"
                )));
            }
            if self.interrupted {
                return Some(Err(anyhow::anyhow!(
                    "the learner failed ({status}); see {}:\n{}",
                    learner.log.display(),
                    tail(&learner.log)
                )));
            }
            if let Err(e) = self.exited(bar, learner, status) {
                return Some(Err(e));
            }
        }
        if self.interrupted && learner.restart_due.is_some() {
            // Ctrl-C while the learner waits out its back-off: nothing to stop, nothing to
            // restart.
            return Some(Err(anyhow::anyhow!(
                "interrupted while the learner was waiting to be restarted; see {}:\n{}",
                learner.log.display(),
                tail(&learner.log)
            )));
        }
        if learner.restart_due.is_some_and(|t| t <= now) {
            learner.restart_due = None;
            // Resume from the last checkpoint (or start again when there is none yet); the
            // actors reconnect to the same address and old tasks are refused by id.
            if out.join("checkpoints/state.json").is_file()
                && !learner.command.iter().any(|a| a == "--resume")
            {
                learner.command.push("--resume".into());
            }
            if let Err(e) = learner.start(1, Duration::from_secs(300)) {
                return Some(Err(e));
            }
        }
        for reward in rewards.iter_mut() {
            if reward.restart_due.is_none()
                && let Some(status) = reward.poll()
                && let Err(e) = self.exited(bar, reward, status)
            {
                return Some(Err(e));
            }
            if reward.restart_due.is_some_and(|t| t <= now) {
                reward.restart_due = None;
                if let Err(e) = reward.start(1, Duration::from_secs(300)) {
                    return Some(Err(e));
                }
            }
        }
        for a in actors.iter_mut() {
            if a.restart_due.is_none()
                && !self.interrupted
                && let Some(status) = a.poll()
                && !status.success()
                && let Err(e) = self.exited(bar, a, status)
            {
                return Some(Err(e));
            }
            if a.restart_due.is_some_and(|t| t <= now && !self.interrupted) {
                a.restart_due = None;
                if let Err(e) = a.start(0, Duration::ZERO) {
                    return Some(Err(e));
                }
            }
        }
        None
    }
}

/// Runs the supervised training.
pub fn run(args: &Args, out: &Path, config: &RunConfig) -> anyhow::Result<()> {
    if args.actors == 0 {
        bail!("--actors must be at least 1");
    }
    if args.reward_servers == 0 {
        bail!("--reward-servers must be at least 1");
    }
    if !args.restart_window_min.is_finite() || args.restart_window_min < 0.0 {
        bail!("--restart-window-min must be a number of minutes ≥ 0");
    }
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let stop = foundobj_process::stop_on_signals_then(kill_children)?;
    let start = Instant::now();
    let mut procs = start_processes(args, out, config, &logs)?;
    eprintln!(
        "training {} → {} with {} actor(s) and {} reward server(s) over {}, reward rule {}; \
         logs in {}",
        config.dataset.display(),
        out.display(),
        args.actors,
        args.reward_servers,
        match args.transport {
            Transport::Shm => "shared memory",
            Transport::Grpc => "gRPC",
        },
        config.reward.rule,
        logs.display()
    );
    let bar = ProgressBar::new(config.train.iterations).with_style(
        ProgressStyle::with_template("{prefix} [{bar:25}] {pos}/{len} it {elapsed} {msg}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix("train");
    let mut watch = Watch {
        budget: RestartBudget {
            max: args.max_restarts,
            window: Duration::from_secs_f64(args.restart_window_min.max(0.0) * 60.0),
        },
        interrupted: false,
        last_error: None,
    };
    let outcome: anyhow::Result<()> = loop {
        std::thread::sleep(Duration::from_millis(250));
        if let Some(s) = read_status(out) {
            bar.set_position(num(&s, "iteration").unwrap_or(0.0) as u64);
            let restarts = procs.rewards.iter().map(|r| r.restarts).sum::<u32>()
                + procs.learner.restarts
                + procs.actors.iter().map(|a| a.restarts).sum::<u32>();
            bar.set_message(progress_message(&s, restarts, watch.last_error.as_deref()));
        }
        if stop.load(Ordering::Acquire) && !watch.interrupted {
            watch.interrupted = true;
            say(
                &bar,
                "stopping: the learner checkpoints the last finished iteration",
            );
            procs.learner.signal(Signal::SIGTERM);
        }
        if let Some(result) = watch.tick(&bar, out, &mut procs) {
            break result;
        }
        write_processes(out, &procs)?;
    };
    bar.finish_and_clear();
    let Processes {
        mut rewards,
        mut learner,
        mut actors,
    } = procs;
    // The learner has told the actors the run is over; give them a moment, then stop them.
    let settle = Instant::now() + Duration::from_secs(5);
    while actors.iter_mut().any(|a| a.poll().is_none()) && Instant::now() < settle {
        std::thread::sleep(Duration::from_millis(50));
    }
    for a in &mut actors {
        a.stop(Duration::from_secs(5));
    }
    learner.stop(Duration::from_secs(30));
    for reward in &mut rewards {
        reward.stop(Duration::from_secs(10));
    }
    let _ = std::fs::remove_file(out.join("processes.json"));
    let procs = Processes {
        rewards,
        learner,
        actors,
    };
    let error = outcome.as_ref().err().map(|e| format!("{e:#}"));
    summarise(
        out,
        &procs,
        start.elapsed(),
        watch.interrupted,
        error.as_deref(),
    )?;
    outcome
}

/// Writes `summary.json` (with `error` when the run failed) and, for a run that did not fail,
/// prints the summary.
fn summarise(
    out: &Path,
    procs: &Processes,
    wall: Duration,
    interrupted: bool,
    error: Option<&str>,
) -> anyhow::Result<()> {
    let Processes {
        rewards,
        learner,
        actors,
    } = procs;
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
        "reward_server_restarts": rewards.iter().map(|r| r.restarts).sum::<u32>(),
        "learner_restarts": learner.restarts,
        "status": status,
        "eval": eval,
        "error": error,
    });
    foundobj_core::atomic::write_atomic_bytes(
        &out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    if error.is_some() {
        return Ok(());
    }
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
    if let Some(history) = foundobj_training::metrics::read_rows(&out.join("metrics.csv"))
        .ok()
        .and_then(|rows| super::agent_ap50_history(&rows))
    {
        println!("{history}");
    }
    println!("run folder: {}", out.display());
    Ok(())
}
