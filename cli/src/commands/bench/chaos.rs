//! `foundobj bench chaos`: a supervised run (`foundobj train`) under a seeded random schedule
//! of faults, checked against the same run without faults.
//!
//! The schedule (printed first, so that a failure replays with the same `--seed`) draws
//! moments over `--seconds` with exponential gaps of mean `--mean-gap-s`, and at each one a
//! process — the learner, a reward server or an actor — and what happens to it: SIGKILL (the
//! supervisor restarts it; the learner resumes from its last checkpoint), or SIGSTOP and,
//! after longer than the task deadline, SIGCONT. Some moments hit two processes at once. Fail
//! points that abort the process inside a write are armed for the first start of the learner
//! (inside its N-th atomic file replace, or between a checkpoint's weights and its
//! `state.json`) and of the reward server (inside its N-th bank-snapshot write).
//!
//! Checks, after the run finished by itself:
//! * **exact** (the default with one actor and one reward server): `metrics.csv` without its
//!   timing, lag and retry columns, the pseudo-label store, the final checkpoint (weights,
//!   optimiser state, `state.json` but its elapsed time) and the reward servers' bank
//!   snapshots are byte for byte the fault-free run's;
//! * **invariants** (always): every iteration once, each with the fault-free run's tasks and
//!   trajectories; the trajectories the last learner process accepted are the ones its rows
//!   count (none twice); `state.json`, the store and `metrics.csv` readable after every kill;
//!   no iceoryx2 entry in `/dev/shm` after the run that was not there before it (shared-
//!   memory runs; a gRPC run creates none); no process of the run alive afterwards.
//!
//! The report (stdout, `--json`, and `chaos.json` in `--out`) gives the faults by kind and
//! target, the recoveries, the lost work and the time against the fault-free run.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use foundobj_process::Transport;
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use serde_json::Value;

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct ChaosArgs {
    /// The dataset (default: data/synthetic, synthesised when absent).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Seed of the fault schedule.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seed of both training runs.
    #[arg(long, default_value_t = 0)]
    pub train_seed: u64,
    /// Length of the schedule, seconds from the start of the run (faults due after the run
    /// has finished are not injected; the report counts them).
    #[arg(long, default_value_t = 180.0)]
    pub seconds: f64,
    /// Mean seconds between two fault moments.
    #[arg(long, default_value_t = 10.0)]
    pub mean_gap_s: f64,
    /// Training iterations of both runs.
    #[arg(long, default_value_t = 20)]
    pub iterations: u64,
    /// Actor processes.
    #[arg(long, default_value_t = 1)]
    pub actors: usize,
    /// Reward server processes.
    #[arg(long, default_value_t = 1)]
    pub reward_servers: usize,
    /// How the processes talk.
    #[arg(long, value_enum, default_value_t = Transport::Shm)]
    pub transport: Transport,
    /// A TOML with `[train]`/`[reward]` settings for both runs (default: `foundobj train`'s,
    /// with a checkpoint every iteration).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seconds an actor may hold a task before it is issued again; stops last longer.
    #[arg(long, default_value_t = 3.0)]
    pub task_deadline_s: f64,
    /// What to check: `exact` (byte for byte against the fault-free run, then the
    /// invariants too) or `invariants`. Default: exact with one actor and one reward
    /// server, else invariants.
    #[arg(long, value_enum)]
    pub expect: Option<Expect>,
    /// `foundobj train --cores` of both runs.
    #[arg(long)]
    pub cores: Option<usize>,
    /// Run the fault-free run at the same time as the chaos run instead of before it (half
    /// the wall time; the time overhead is then measured between two runs sharing the
    /// machine).
    #[arg(long)]
    pub parallel_reference: bool,
    /// Where to keep both runs and `chaos.json` (default: a temporary folder, removed).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// What a chaos run is checked for.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Expect {
    /// The fault-free run's results, byte for byte (and the invariants).
    Exact,
    /// The invariants only.
    Invariants,
}

/// What happens to a process at a fault moment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
enum Action {
    /// SIGKILL.
    Kill,
    /// SIGSTOP, then SIGCONT after `seconds`.
    Stop { seconds: f64 },
}

/// One fault of the schedule.
#[derive(Debug, Clone, Serialize)]
struct Fault {
    at_s: f64,
    /// `learner`, `reward-server`, `reward-server-J`, `actor-I`.
    target: String,
    action: Action,
}

/// The drawn schedule.
#[derive(Debug, Clone, Serialize)]
struct Schedule {
    faults: Vec<Fault>,
    /// Fail points per process (the supervisor's `FOUNDOBJ_FAILPOINTS_<NAME>`): armed for
    /// the process's first start.
    failpoints: BTreeMap<String, String>,
}

fn reward_name(j: usize) -> String {
    if j == 0 {
        "reward-server".into()
    } else {
        format!("reward-server-{j}")
    }
}

impl Schedule {
    fn draw(args: &ChaosArgs) -> Schedule {
        let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
        let mut targets = vec!["learner".to_string()];
        targets.extend((0..args.reward_servers).map(reward_name));
        targets.extend((0..args.actors).map(|i| format!("actor-{i}")));
        let mut faults = Vec::new();
        // The first moments after start-up: the processes are loading, nothing to hit yet.
        let mut t = 3.0;
        loop {
            let u: f64 = rng.random_range(f64::EPSILON..1.0);
            t += -u.ln() * args.mean_gap_s;
            if t >= args.seconds {
                break;
            }
            let hits = if rng.random_bool(0.25) && targets.len() > 1 {
                2
            } else {
                1
            };
            let mut hit: Vec<usize> = Vec::new();
            while hit.len() < hits {
                let i = rng.random_range(0..targets.len());
                if !hit.contains(&i) {
                    hit.push(i);
                }
            }
            for i in hit {
                let action = if rng.random_bool(0.6) {
                    Action::Kill
                } else {
                    Action::Stop {
                        seconds: args.task_deadline_s + rng.random_range(1.0..4.0),
                    }
                };
                faults.push(Fault {
                    at_s: (t * 10.0).round() / 10.0,
                    target: targets[i].clone(),
                    action,
                });
            }
        }
        let mut failpoints = BTreeMap::new();
        let learner = if rng.random_bool(0.5) {
            format!(
                "atomic-write-before-rename={}*off->return",
                rng.random_range(3..40)
            )
        } else {
            format!(
                "checkpoint-weights-written={}*off->return",
                rng.random_range(1..args.iterations.clamp(2, 8))
            )
        };
        failpoints.insert("learner".to_string(), learner);
        failpoints.insert(
            reward_name(0),
            format!(
                "atomic-write-before-rename={}*off->return",
                rng.random_range(0..4)
            ),
        );
        Schedule { faults, failpoints }
    }

    fn print(&self, args: &ChaosArgs) {
        eprintln!(
            "chaos schedule (seed {}, {} s, replay: foundobj bench chaos --seed {} --seconds {} \
             --mean-gap-s {} --iterations {} --actors {} --reward-servers {} --transport {}):",
            args.seed,
            args.seconds,
            args.seed,
            args.seconds,
            args.mean_gap_s,
            args.iterations,
            args.actors,
            args.reward_servers,
            args.transport.as_str()
        );
        for (name, spec) in &self.failpoints {
            eprintln!("  first start of {name}: fail points {spec}");
        }
        for f in &self.faults {
            match f.action {
                Action::Kill => eprintln!("  t = {:6.1} s  SIGKILL {}", f.at_s, f.target),
                Action::Stop { seconds } => eprintln!(
                    "  t = {:6.1} s  SIGSTOP {} for {seconds:.1} s",
                    f.at_s, f.target
                ),
            }
        }
    }
}

/// `foundobj train` of one run (`exe` is this `foundobj`), started; its output goes to
/// `dir/name.log`.
fn start_train(
    exe: &Path,
    args: &ChaosArgs,
    dataset: &Path,
    config: &Path,
    run: &Path,
    failpoints: &BTreeMap<String, String>,
) -> anyhow::Result<Child> {
    let _ = std::fs::remove_dir_all(run);
    let log = run.with_extension("log");
    let mut command = Command::new(exe);
    command
        .args(["train", "--dataset", &dataset.to_string_lossy()])
        .args(["--out", &run.to_string_lossy()])
        .args(["--config", &config.to_string_lossy()])
        .args(["--iterations", &args.iterations.to_string()])
        .args(["--seed", &args.train_seed.to_string(), "--eval-every", "0"])
        .args(["--actors", &args.actors.to_string()])
        .args(["--reward-servers", &args.reward_servers.to_string()])
        .args(["--transport", args.transport.as_str()])
        .args(["--task-deadline-s", &args.task_deadline_s.to_string()])
        // Chaos restarts far more often than a crash-looping process would; the back-off
        // (1, 2, 4 … 30 s between restarts within the window) is for crash loops, not for
        // injected faults, so the window is short.
        .args(["--max-restarts", "100000", "--restart-window-min", "0.5"])
        .env_remove("FAILPOINTS");
    if let Some(c) = args.cores {
        command.args(["--cores", &c.to_string()]);
    }
    for (name, spec) in failpoints {
        command.env(foundobj_process::child_failpoints_variable(name), spec);
    }
    let file =
        std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    command
        .stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file)
        .spawn()
        .context("starting foundobj train")
}

/// Waits for a run; fails with its log's tail unless it succeeded.
fn finish(mut child: Child, run: &Path, what: &str) -> anyhow::Result<()> {
    let status = child.wait()?;
    if !status.success() {
        let log = run.with_extension("log");
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(20).collect();
        bail!(
            "the {what} run failed ({status}); the end of {}:\n{}",
            log.display(),
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        );
    }
    Ok(())
}

/// The live pid of process `target` in `run/processes.json`.
fn pid_of(run: &Path, target: &str) -> Option<u32> {
    let p = read_json(&run.join("processes.json"))?;
    let id = |v: &Value| v.as_u64().map(|p| p as u32);
    if target == "learner" {
        return id(&p["learner"]);
    }
    if let Some(i) = target.strip_prefix("actor-") {
        return id(&p["actors"][i.parse::<usize>().ok()?]);
    }
    let j = match target.strip_prefix("reward-server-") {
        Some(j) => j.parse::<usize>().ok()?,
        None => 0,
    };
    id(&p["reward_servers"][j])
}

/// Every pid `run/processes.json` names now.
fn pids(run: &Path) -> Vec<u32> {
    let Some(p) = read_json(&run.join("processes.json")) else {
        return Vec::new();
    };
    let mut all = vec![p["learner"].clone()];
    for key in ["reward_servers", "actors"] {
        all.extend(p[key].as_array().cloned().unwrap_or_default());
    }
    all.iter()
        .filter_map(|v| v.as_u64().map(|p| p as u32))
        .collect()
}

fn read_json(path: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// Whether process `pid` exists (and is not a zombie).
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit_once(')')
                .map(|(_, rest)| !rest.trim_start().starts_with('Z'))
        })
        .unwrap_or(false)
}

/// The iceoryx2 entries of `/dev/shm`.
fn shm_entries() -> BTreeSet<String> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n.starts_with("iox2"))
                .collect()
        })
        .unwrap_or_default()
}

/// A problem if the run's persistent state does not read: `state.json`, every store file,
/// `metrics.csv`.
fn unreadable(run: &Path) -> Option<String> {
    let state = run.join("checkpoints/state.json");
    if state.exists() && read_json(&state).is_none() {
        return Some(format!("{} does not parse", state.display()));
    }
    if let Ok(dir) = std::fs::read_dir(run.join("pseudo")) {
        for entry in dir.flatten() {
            let path = entry.path();
            if path.extension().is_some_and(|e| e == "json") && read_json(&path).is_none() {
                return Some(format!("{} does not parse", path.display()));
            }
        }
    }
    let metrics = run.join("metrics.csv");
    if let Ok(text) = std::fs::read_to_string(&metrics) {
        let width = text.lines().next().map_or(0, |h| h.split(',').count());
        if let Some((i, _)) = text
            .lines()
            .enumerate()
            .find(|(_, l)| l.split(',').count() != width)
        {
            return Some(format!("{} line {} is torn", metrics.display(), i + 1));
        }
    }
    None
}

/// One injected (or skipped) fault.
#[derive(Debug, Clone, Serialize)]
struct Injected {
    #[serde(flatten)]
    fault: Fault,
    /// The pid it hit, or none when the process was not running at that moment.
    pid: Option<u32>,
    /// Seconds into the run it happened.
    done_at_s: f64,
}

/// What [`drive`] saw.
struct Driven {
    /// Every fault of the schedule that came due, injected or not.
    injected: Vec<Injected>,
    /// Faults due after the run had finished.
    not_reached: usize,
    /// Every pid `processes.json` named during the run.
    seen: BTreeSet<u32>,
    /// State that did not read after a kill of the learner.
    problems: Vec<String>,
}

/// Runs the schedule against the run started as `child` until the run ends (or `timeout`
/// passes: an error).
fn drive(
    schedule: &Schedule,
    child: &mut Child,
    run: &Path,
    timeout: Duration,
) -> anyhow::Result<Driven> {
    let start = Instant::now();
    let mut injected = Vec::new();
    let mut seen = BTreeSet::new();
    let mut problems = Vec::new();
    // (when, pid) of stopped processes to continue.
    let mut stopped: Vec<(Instant, u32)> = Vec::new();
    let mut next = 0;
    let mut finished = false;
    while !finished {
        std::thread::sleep(Duration::from_millis(50));
        seen.extend(pids(run));
        let now = Instant::now();
        stopped.retain(|&(due, pid)| {
            if due <= now {
                let _ = kill(Pid::from_raw(pid as i32), Signal::SIGCONT);
                false
            } else {
                true
            }
        });
        while next < schedule.faults.len()
            && start.elapsed().as_secs_f64() >= schedule.faults[next].at_s
        {
            let fault = &schedule.faults[next];
            next += 1;
            let pid = pid_of(run, &fault.target).filter(|&p| alive(p));
            if let Some(p) = pid {
                let target = Pid::from_raw(p as i32);
                match fault.action {
                    Action::Kill => {
                        let _ = kill(target, Signal::SIGCONT);
                        let _ = kill(target, Signal::SIGKILL);
                        if fault.target == "learner" {
                            std::thread::sleep(Duration::from_millis(100));
                            if let Some(p) = unreadable(run) {
                                problems.push(format!("after killing the learner: {p}"));
                            }
                        }
                    }
                    Action::Stop { seconds } => {
                        let _ = kill(target, Signal::SIGSTOP);
                        stopped.push((now + Duration::from_secs_f64(seconds), p));
                    }
                }
            }
            injected.push(Injected {
                fault: fault.clone(),
                pid,
                done_at_s: start.elapsed().as_secs_f64(),
            });
        }
        finished = child.try_wait()?.is_some();
        if !finished && start.elapsed() > timeout {
            for (_, pid) in &stopped {
                let _ = kill(Pid::from_raw(*pid as i32), Signal::SIGCONT);
            }
            // SIGTERM: the supervisor stops its children and exits.
            let _ = kill(Pid::from_raw(child.id() as i32), Signal::SIGTERM);
            bail!(
                "the chaos run did not finish within {:.0} s (see {})",
                timeout.as_secs_f64(),
                run.join("logs").display()
            );
        }
    }
    // A process stopped when the run ended must not stay stopped.
    for (_, pid) in stopped {
        let _ = kill(Pid::from_raw(pid as i32), Signal::SIGCONT);
    }
    Ok(Driven {
        injected,
        not_reached: schedule.faults.len() - next,
        seen,
        problems,
    })
}

/// Columns of `metrics.csv` that depend on timing, on policy lag or on retries.
fn varies(column: &str) -> bool {
    column.ends_with("_s")
        || column.ends_with("_per_s")
        || column.starts_with("lag_")
        || matches!(
            column,
            "tasks_reissued"
                | "submissions_duplicate"
                | "submissions_rejected"
                | "actors"
                | "iter_per_s"
        )
}

/// A `metrics.csv`: its header and rows.
fn metrics(run: &Path) -> anyhow::Result<(Vec<String>, Vec<Vec<String>>)> {
    let path = run.join("metrics.csv");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header = lines
        .next()
        .context("empty metrics.csv")?
        .split(',')
        .map(String::from)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    Ok((header, rows))
}

/// The differences between the two runs' results (empty: byte for byte the same).
fn differences(reference: &Path, chaos: &Path) -> anyhow::Result<Vec<String>> {
    let mut found = Vec::new();
    let (header, a) = metrics(reference)?;
    let (other, b) = metrics(chaos)?;
    if header != other {
        found.push("metrics.csv: the headers differ".into());
    } else if a.len() != b.len() {
        found.push(format!("metrics.csv: {} rows against {}", b.len(), a.len()));
    } else {
        for (i, column) in header.iter().enumerate() {
            if varies(column) {
                continue;
            }
            if let Some(r) = (0..a.len()).find(|&r| a[r].get(i) != b[r].get(i)) {
                found.push(format!(
                    "metrics.csv: {column} of iteration {} is {} against {}",
                    r + 1,
                    b[r].get(i).map_or("", String::as_str),
                    a[r].get(i).map_or("", String::as_str)
                ));
            }
        }
    }
    let files = |dir: &Path| -> BTreeSet<String> {
        std::fs::read_dir(dir)
            .map(|d| {
                d.flatten()
                    .map(|e| e.file_name().to_string_lossy().to_string())
                    .filter(|n| !n.starts_with(".tmp-"))
                    .collect()
            })
            .unwrap_or_default()
    };
    let same_bytes = |rel: &str, found: &mut Vec<String>| {
        if std::fs::read(reference.join(rel)).ok() != std::fs::read(chaos.join(rel)).ok() {
            found.push(format!("{rel} differs"));
        }
    };
    let pseudo = files(&reference.join("pseudo"));
    if pseudo != files(&chaos.join("pseudo")) {
        found.push("pseudo/: other files".into());
    }
    for f in &pseudo {
        same_bytes(&format!("pseudo/{f}"), &mut found);
    }
    let state = |run: &Path| -> Option<Value> {
        let mut s = read_json(&run.join("checkpoints/state.json"))?;
        s.as_object_mut()?.remove("elapsed_s");
        Some(s)
    };
    let (sa, sb) = (state(reference), state(chaos));
    if sa.is_none() || sa != sb {
        found.push("checkpoints/state.json differs (elapsed time aside)".into());
    }
    if let Some(s) = &sa {
        for key in ["weights", "optimizer"] {
            if let Some(file) = s[key].as_str() {
                same_bytes(&format!("checkpoints/{file}"), &mut found);
            }
        }
    }
    // A bank snapshot the chaos run's server did not write (killed inside its last write by
    // a fail point) has nothing to compare.
    for f in files(reference) {
        if f.starts_with("banks") && f.ends_with(".json") && chaos.join(&f).is_file() {
            same_bytes(&f, &mut found);
        }
    }
    Ok(found)
}

/// The invariant checks of a finished chaos run; the problems found.
fn invariants(reference: &Path, chaos: &Path) -> anyhow::Result<Vec<String>> {
    let mut found = Vec::new();
    let (header, a) = metrics(reference)?;
    let (other, b) = metrics(chaos)?;
    let col = |h: &[String], n: &str| h.iter().position(|c| c == n);
    let iterations: Vec<&str> = b.iter().map(|r| r[0].as_str()).collect();
    let expected: Vec<String> = (1..=a.len()).map(|i| i.to_string()).collect();
    if iterations != expected.iter().map(String::as_str).collect::<Vec<_>>() {
        found.push(format!(
            "metrics.csv's iterations are {iterations:?}, not 1..={} once each",
            a.len()
        ));
    }
    for column in ["tasks", "trajectories"] {
        if let (Some(i), Some(j)) = (col(&header, column), col(&other, column)) {
            for (r, (x, y)) in a.iter().zip(&b).enumerate() {
                if x.get(i) != y.get(j) {
                    found.push(format!(
                        "iteration {}: {column} {} against the fault-free run's {}",
                        r + 1,
                        y.get(j).map_or("", String::as_str),
                        x.get(i).map_or("", String::as_str)
                    ));
                }
            }
        }
    }
    let summary = read_json(&chaos.join("summary.json")).context("reading summary.json")?;
    let status = &summary["status"];
    let resumed_from = status["resumed_from"].as_u64().unwrap_or(0);
    let t = col(&other, "trajectories").context("metrics.csv has no trajectories column")?;
    let counted: u64 = b
        .iter()
        .filter(|r| r[0].parse::<u64>().unwrap_or(0) > resumed_from)
        .filter_map(|r| r.get(t)?.parse::<u64>().ok())
        .sum();
    let received = status["trajectories_received"].as_u64().unwrap_or(0);
    if received != counted {
        found.push(format!(
            "the last learner process accepted {received} trajectories, its rows count {counted}"
        ));
    }
    if let Some(p) = unreadable(chaos) {
        found.push(format!("after the run: {p}"));
    }
    Ok(found)
}

/// The report.
#[derive(Debug, Serialize)]
struct Report {
    seed: u64,
    seconds: f64,
    actors: usize,
    reward_servers: usize,
    transport: String,
    expect: Expect,
    iterations: u64,
    schedule: Schedule,
    injected: Vec<Injected>,
    /// Faults due after the run had finished.
    not_reached: usize,
    /// Injected faults by kind and target (`kill learner`, `stop actor-0`, …).
    by_kind: BTreeMap<String, usize>,
    /// Faults that found their process not running (between a kill and its restart).
    missed: usize,
    learner_restarts: u64,
    reward_server_restarts: u64,
    actor_restarts: u64,
    tasks_reissued: u64,
    submissions_dropped: u64,
    /// Seconds of the fault-free run and of the chaos run, and their ratio.
    reference_wall_s: f64,
    chaos_wall_s: f64,
    overhead: f64,
    /// What differs from the fault-free run (`exact` only).
    differences: Vec<String>,
    /// Broken invariants.
    violations: Vec<String>,
    passed: bool,
}

/// Runs the benchmark.
pub fn run(args: ChaosArgs) -> anyhow::Result<()> {
    if args.actors == 0 || args.reward_servers == 0 || args.iterations == 0 {
        bail!("--actors, --reward-servers and --iterations must be at least 1");
    }
    let positive = |x: f64| x.is_finite() && x > 0.0;
    if !positive(args.seconds) || !positive(args.mean_gap_s) {
        bail!("--seconds and --mean-gap-s must be positive numbers of seconds");
    }
    // Resolved once: a rebuild during a long benchmark replaces the file, and this process's
    // own path then reads as "… (deleted)".
    let exe = std::env::current_exe().context("locating the foundobj binary")?;
    let dataset = super::rollout::resolve_dataset(args.dataset.as_deref())?;
    let tmp = std::env::temp_dir().join(format!("foundobj-bench-chaos-{}", std::process::id()));
    let dir = args.out.clone().unwrap_or_else(|| tmp.clone());
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let dir = dir.canonicalize()?;
    let config = match &args.config {
        Some(c) => c.clone(),
        None => {
            let c = dir.join("chaos.toml");
            std::fs::write(&c, "[train]\ncheckpoint_every = 1\n")?;
            c
        }
    };
    let expect = args
        .expect
        .unwrap_or(if args.actors == 1 && args.reward_servers == 1 {
            Expect::Exact
        } else {
            Expect::Invariants
        });
    let schedule = Schedule::draw(&args);
    schedule.print(&args);

    let reference = dir.join("reference");
    let mut shm_before = shm_entries();
    let started = Instant::now();
    let reference_child =
        start_train(&exe, &args, &dataset, &config, &reference, &BTreeMap::new())?;
    let (mut reference_child, mut reference_wall_s) = if args.parallel_reference {
        (Some(reference_child), None)
    } else {
        finish(reference_child, &reference, "fault-free")?;
        let wall = started.elapsed().as_secs_f64();
        eprintln!("fault-free run: {wall:.1} s");
        shm_before = shm_entries();
        (None, Some(wall))
    };

    let chaos = dir.join("chaos");
    let started = Instant::now();
    let mut child = start_train(&exe, &args, &dataset, &config, &chaos, &schedule.failpoints)?;
    // Long enough for the faults' downtime and the restarts' back-off, short enough that a
    // run that cannot recover fails the check instead of hanging it.
    let timeout = Duration::from_secs_f64(
        args.seconds + 120.0 + reference_wall_s.map_or(3.0 * args.seconds + 600.0, |w| 10.0 * w),
    );
    let driven = drive(&schedule, &mut child, &chaos, timeout);
    if driven.is_err() {
        let deadline = Instant::now() + Duration::from_secs(60);
        while child.try_wait()?.is_none() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = child.kill();
    }
    let Driven {
        injected,
        not_reached,
        seen,
        problems: mut violations,
    } = driven?;
    finish(child, &chaos, "chaos")?;
    let chaos_wall_s = started.elapsed().as_secs_f64();
    if let Some(c) = reference_child.take() {
        finish(c, &reference, "fault-free")?;
        reference_wall_s =
            read_json(&reference.join("summary.json")).and_then(|s| s["wall_s"].as_f64());
    }
    let reference_wall_s = reference_wall_s.unwrap_or(f64::NAN);

    // Orphans: give a process that is exiting a moment.
    let deadline = Instant::now() + Duration::from_secs(10);
    while seen.iter().any(|&p| alive(p)) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(100));
    }
    let orphans: Vec<u32> = seen.iter().copied().filter(|&p| alive(p)).collect();
    if !orphans.is_empty() {
        violations.push(format!("processes of the run still alive: {orphans:?}"));
    }
    // Entries of processes that died before the run may be cleaned up by it; what the run
    // created must all be gone.
    let left: Vec<String> = shm_entries().difference(&shm_before).cloned().collect();
    if args.transport == Transport::Shm && !left.is_empty() {
        violations.push(format!(
            "/dev/shm: the run left {} iceoryx2 entries behind: {left:?}",
            left.len()
        ));
    }
    violations.extend(invariants(&reference, &chaos)?);
    let differences = match expect {
        Expect::Exact => differences(&reference, &chaos)?,
        Expect::Invariants => Vec::new(),
    };

    let summary = read_json(&chaos.join("summary.json")).unwrap_or(Value::Null);
    let n = |v: &Value| v.as_u64().unwrap_or(0);
    let mut by_kind = BTreeMap::new();
    for i in injected.iter().filter(|i| i.pid.is_some()) {
        let kind = match i.fault.action {
            Action::Kill => "kill",
            Action::Stop { .. } => "stop",
        };
        *by_kind
            .entry(format!("{kind} {}", i.fault.target))
            .or_insert(0) += 1;
    }
    let status = &summary["status"];
    let report = Report {
        seed: args.seed,
        seconds: args.seconds,
        actors: args.actors,
        reward_servers: args.reward_servers,
        transport: args.transport.as_str().to_string(),
        expect,
        iterations: args.iterations,
        missed: injected.iter().filter(|i| i.pid.is_none()).count(),
        schedule,
        injected,
        not_reached,
        by_kind,
        learner_restarts: n(&summary["learner_restarts"]),
        reward_server_restarts: n(&summary["reward_server_restarts"]),
        actor_restarts: n(&summary["actor_restarts"]),
        tasks_reissued: n(&status["tasks_reissued"]),
        submissions_dropped: n(&status["submissions_duplicate"])
            + n(&status["submissions_unknown"])
            + n(&status["submissions_rejected"]),
        reference_wall_s,
        chaos_wall_s,
        overhead: chaos_wall_s / reference_wall_s - 1.0,
        passed: violations.is_empty() && differences.is_empty(),
        differences,
        violations,
    };
    std::fs::write(
        dir.join("chaos.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_report(&report);
    }
    let passed = report.passed;
    if args.out.is_none() && passed {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    if !passed {
        bail!(
            "the chaos run broke {} check(s) (the runs are in {}): {}",
            report.violations.len() + report.differences.len(),
            dir.display(),
            report
                .violations
                .iter()
                .chain(&report.differences)
                .cloned()
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    Ok(())
}

fn print_report(r: &Report) {
    let hit = r.injected.len() - r.missed;
    println!(
        "chaos seed {}: {hit} faults injected ({} found their process down, {} after the run \
         ended): {}",
        r.seed,
        r.missed,
        r.not_reached,
        r.by_kind
            .iter()
            .map(|(k, n)| format!("{k} ×{n}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "recoveries: learner restarts {}, reward-server restarts {}, actor restarts {}, tasks \
         re-issued {}, late or unknown submissions dropped {}",
        r.learner_restarts,
        r.reward_server_restarts,
        r.actor_restarts,
        r.tasks_reissued,
        r.submissions_dropped
    );
    println!(
        "time: {:.1} s against {:.1} s fault-free ({:+.0} %)",
        r.chaos_wall_s,
        r.reference_wall_s,
        100.0 * r.overhead
    );
    match r.expect {
        Expect::Exact if r.differences.is_empty() => println!(
            "exact: metrics.csv (timing, lag and retry columns aside), the pseudo-label store, \
             the final checkpoint and the bank snapshots equal the fault-free run's"
        ),
        Expect::Exact => println!("NOT exact: {}", r.differences.join("; ")),
        Expect::Invariants => {}
    }
    if r.violations.is_empty() {
        println!(
            "invariants hold: every iteration once and complete, no trajectory counted twice, \
             the state readable after every kill, nothing left in /dev/shm, no process left"
        );
    } else {
        println!("invariants broken: {}", r.violations.join("; "));
    }
}
