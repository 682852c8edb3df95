//! `foundobj bench rollout`: the main job's throughput. On this machine (the default) it runs
//! `foundobj train` — the single process, then the supervised run with every `--actors` count
//! over every `--transports` transport — on the same dataset, seeds and iterations, and prints
//! iterations/s and trajectories/s beside the single process's, whether the run reproduced the
//! single process's metrics, and where each iteration's time went (`metrics.csv`'s split:
//! the learner's planning, waiting and update, the rollouts' policy and reward time, the
//! actors' scene preparation, task waits and submissions). With `--netns` (root) it measures
//! the distributed run across network-namespace hosts instead — learner on one, the reward
//! servers on another, one host per actor — for several reward-server counts. The first
//! iteration (start-up, NCut masks, first policy fetch) is left out of every rate.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use foundobj_process::Transport;
use foundobj_process::metrics::time_split;
use foundobj_process::netns::Topology;

use crate::siblings::sibling;
use serde::Serialize;

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct RolloutArgs {
    /// The dataset (default: data/synthetic, synthesised when absent).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Actor counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub actors: Vec<usize>,
    /// Transports of the supervised runs (on this machine).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "shm,grpc")]
    pub transports: Vec<Transport>,
    /// Leave out the single-process run (then no ratio is printed).
    #[arg(long)]
    pub no_single_process: bool,
    /// Reward-server counts to measure (`--netns` only: a run on this machine has one).
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub reward_servers: Vec<usize>,
    /// Iterations per run (the first is not timed).
    #[arg(long, default_value_t = 12)]
    pub iterations: u64,
    /// Rounds of runs on this machine: each configuration once per round; the table gives
    /// each one's median run.
    #[arg(long, default_value_t = 1)]
    pub repeats: usize,
    /// Seed of every run.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// A `[train]` TOML for the runs (default: `foundobj train`'s settings).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Cores the runs may use (`foundobj train --cores`; default: every core).
    #[arg(long)]
    pub cores: Option<usize>,
    /// Run across network-namespace hosts (needs root).
    #[arg(long)]
    pub netns: bool,
    /// libtorch threads per process (`foundobj train --threads`; default: the plan of
    /// `--cores`, and 1 across namespace hosts).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Where to keep the runs and `rollout.json` (default: a temporary folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The columns of `metrics.csv` that do not depend on timing: a run that reproduces the
/// single process has the same values in all of them. The first [`SAMPLED`] are what the
/// rollouts drew and the rewards said; the rest are the update's losses, whose last digits
/// depend on how many threads libtorch's reductions ran on.
const DETERMINISTIC: [&str; 16] = [
    "iteration",
    "tasks",
    "trajectories",
    "kept_trajectories",
    "skipped_anchors",
    "success_rate",
    "success_rate_at_default",
    "mean_return",
    "candidates_scored",
    "pseudo_masks",
    "loss",
    "loss_surrogate",
    "loss_critic",
    "entropy_seed",
    "entropy_merge",
    "approx_kl",
];

/// How many of [`DETERMINISTIC`] describe the sampled trajectories.
const SAMPLED: usize = 10;

/// How a run's deterministic columns compare with the single process's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "kebab-case")]
enum Agreement {
    /// Every cell equal.
    Exact,
    /// The trajectories, verdicts and pseudo masks equal; the losses within 1e-4 (relative,
    /// or two units of the printed last digit) of each other, as libtorch's reductions on
    /// another thread count give them.
    SameTrajectories,
    /// Something else differs.
    No,
}

impl Agreement {
    fn of(a: &[Vec<String>], b: &[Vec<String>]) -> Agreement {
        if a == b {
            return Agreement::Exact;
        }
        let close = |x: &str, y: &str| match (x.parse::<f64>(), y.parse::<f64>()) {
            // Relative, or two units of the last digit metrics.csv prints.
            (Ok(x), Ok(y)) => (x - y).abs() <= (1e-4 * x.abs().max(y.abs())).max(2e-6),
            _ => x == y,
        };
        let same = a.len() == b.len()
            && a.iter().zip(b).all(|(r, s)| {
                r[..SAMPLED] == s[..SAMPLED]
                    && r[SAMPLED..]
                        .iter()
                        .zip(&s[SAMPLED..])
                        .all(|(x, y)| close(x, y))
            });
        if same {
            Agreement::SameTrajectories
        } else {
            Agreement::No
        }
    }

    fn as_str(self) -> &'static str {
        match self {
            Agreement::Exact => "exact",
            Agreement::SameTrajectories => "same trajectories",
            Agreement::No => "no",
        }
    }
}

/// One measured run.
#[derive(Debug, Clone, Serialize)]
struct Row {
    /// `single-process`, `shm`, `grpc`, or `netns`.
    run: String,
    actors: usize,
    reward_servers: usize,
    iterations_per_s: f64,
    /// Iterations/s of every run of the configuration (the row is the median one).
    iterations_per_s_runs: Vec<f64>,
    trajectories_per_s: f64,
    candidates_per_s: f64,
    seconds_per_iteration: f64,
    /// Iterations/s against the single process's.
    versus_single: Option<f64>,
    /// How the deterministic columns compare with the single process's.
    same_metrics: Option<Agreement>,
    /// Trajectories/s against `actors` times the one-actor run's (`--netns`).
    efficiency: Option<f64>,
    /// Mean seconds per timed iteration of each split column.
    split: std::collections::BTreeMap<String, f64>,
}

/// What a run's `metrics.csv` says.
struct Measured {
    iterations_per_s: f64,
    trajectories_per_s: f64,
    candidates_per_s: f64,
    seconds_per_iteration: f64,
    split: std::collections::BTreeMap<String, f64>,
    /// The deterministic columns' cells, row by row.
    deterministic: Vec<Vec<String>>,
}

/// Reads the rates, the split and the deterministic cells of `run`'s `metrics.csv`.
fn measured(run: &Path) -> anyhow::Result<Measured> {
    let path = run.join("metrics.csv");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .context("empty metrics.csv")?
        .split(',')
        .collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| *h == n)
            .with_context(|| format!("{}: no column {n}", path.display()))
    };
    let cells: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    if cells.len() < 2 {
        bail!("{}: need at least 2 iterations to time one", path.display());
    }
    let value = |row: &[&str], c: usize| row.get(c).and_then(|v| v.parse::<f64>().ok());
    let (e, t, c) = (
        col("elapsed_s")?,
        col("trajectories")?,
        col("candidates_scored")?,
    );
    let timed = &cells[1..];
    let n = timed.len() as f64;
    let seconds =
        value(&cells[cells.len() - 1], e).unwrap_or(0.0) - value(&cells[0], e).unwrap_or(0.0);
    if seconds <= 0.0 {
        bail!(
            "{}: no training time between the first and the last iteration",
            path.display()
        );
    }
    let sum = |c: usize| {
        timed
            .iter()
            .filter_map(|r| value(r, c))
            .fold(0.0, |a, v| a + v)
    };
    // A phase the run does not have (the actors' in one process) stays out of the split.
    let mut split = std::collections::BTreeMap::new();
    for name in time_split() {
        let c = col(name)?;
        if timed.iter().any(|r| value(r, c).is_some()) {
            split.insert(name.to_string(), sum(c) / n);
        }
    }
    let deterministic_columns: Vec<usize> = DETERMINISTIC
        .iter()
        .map(|n| col(n))
        .collect::<anyhow::Result<_>>()?;
    let deterministic = cells
        .iter()
        .map(|r| {
            deterministic_columns
                .iter()
                .map(|&i| r.get(i).copied().unwrap_or("").to_string())
                .collect()
        })
        .collect();
    Ok(Measured {
        iterations_per_s: n / seconds,
        trajectories_per_s: sum(t) / seconds,
        candidates_per_s: sum(c) / seconds,
        seconds_per_iteration: seconds / n,
        split,
        deterministic,
    })
}

/// Runs `foundobj train` with `mode`'s flags into `dir/name`; its output goes to
/// `dir/name.log`.
fn train(
    args: &RolloutArgs,
    dataset: &Path,
    dir: &Path,
    name: &str,
    mode: &[String],
) -> anyhow::Result<PathBuf> {
    let run = dir.join(name);
    let _ = std::fs::remove_dir_all(&run);
    let log = dir.join(format!("{name}.log"));
    let exe = std::env::current_exe().context("locating the foundobj binary")?;
    let mut command = Command::new(exe);
    command
        .args(["train", "--dataset", &dataset.to_string_lossy()])
        .args(["--out", &run.to_string_lossy()])
        .args(["--iterations", &args.iterations.to_string()])
        .args(["--seed", &args.seed.to_string(), "--eval-every", "0"])
        .args(mode);
    if let Some(c) = &args.config {
        command.args(["--config", &c.to_string_lossy()]);
    }
    if let Some(c) = args.cores {
        command.args(["--cores", &c.to_string()]);
    }
    if let Some(t) = args.threads {
        command.args(["--threads", &t.to_string()]);
    }
    let file =
        std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
    let status = command
        .stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file)
        .status()
        .context("starting foundobj train")?;
    if !status.success() {
        bail!(
            "foundobj train ({name}) failed ({status}); see {}",
            log.display()
        );
    }
    Ok(run)
}

/// The runs on this machine: the single process and every transport × actor count, in
/// `--repeats` rounds (each configuration once per round, so that a faster or slower spell of
/// a shared machine falls on all of them alike); each configuration's row is its median run
/// by iterations/s.
fn local_rows(args: &RolloutArgs, dataset: &Path, dir: &Path) -> anyhow::Result<Vec<Row>> {
    // (run, actors, flags of foundobj train).
    let mut configs: Vec<(&str, usize, Vec<String>)> = Vec::new();
    if !args.no_single_process {
        configs.push(("single-process", 1, vec!["--single-process".into()]));
    }
    for &transport in &args.transports {
        let name = match transport {
            Transport::Shm => "shm",
            Transport::Grpc => "grpc",
        };
        for &a in &args.actors {
            let flags = vec![
                "--actors".to_string(),
                a.to_string(),
                "--transport".into(),
                name.into(),
            ];
            configs.push((name, a, flags));
        }
    }
    let repeats = args.repeats.max(1);
    let mut runs: Vec<Vec<Measured>> = configs.iter().map(|_| Vec::new()).collect();
    for round in 0..repeats {
        for (i, (run, actors, flags)) in configs.iter().enumerate() {
            eprintln!(
                "round {}/{repeats}: {run}{} …",
                round + 1,
                if *run == "single-process" {
                    String::new()
                } else {
                    format!(", {actors} actor(s)")
                }
            );
            let mut name = match *run {
                "single-process" => run.to_string(),
                _ => format!("{run}-a{actors}"),
            };
            if repeats > 1 {
                name.push_str(&format!("-r{}", round + 1));
            }
            let folder = train(args, dataset, dir, &name, flags)?;
            runs[i].push(measured(&folder)?);
        }
    }
    let median = |ms: &[Measured]| -> usize {
        let mut order: Vec<usize> = (0..ms.len()).collect();
        order.sort_by(|&x, &y| ms[x].iterations_per_s.total_cmp(&ms[y].iterations_per_s));
        order[(order.len() - 1) / 2]
    };
    let single = (!args.no_single_process).then(|| &runs[0]);
    let mut rows = Vec::new();
    for ((run, actors, _), ms) in configs.iter().zip(&runs) {
        let m = &ms[median(ms)];
        let versus = |s: &[Measured]| m.iterations_per_s / s[median(s)].iterations_per_s;
        // Every run against the single process's first: the weakest agreement counts.
        let same = |s: &[Measured]| {
            ms.iter()
                .map(|r| Agreement::of(&s[0].deterministic, &r.deterministic))
                .max()
                .unwrap_or(Agreement::Exact)
        };
        let is_single = *run == "single-process";
        rows.push(Row {
            run: run.to_string(),
            actors: *actors,
            reward_servers: usize::from(!is_single),
            iterations_per_s: m.iterations_per_s,
            iterations_per_s_runs: ms.iter().map(|r| r.iterations_per_s).collect(),
            trajectories_per_s: m.trajectories_per_s,
            candidates_per_s: m.candidates_per_s,
            seconds_per_iteration: m.seconds_per_iteration,
            versus_single: single.filter(|_| !is_single).map(|s| versus(s)),
            same_metrics: single.filter(|_| !is_single).map(|s| same(s)),
            efficiency: None,
            split: m.split.clone(),
        });
    }
    Ok(rows)
}

struct Kill(Vec<Child>);

impl Drop for Kill {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Runs one configuration across the namespace hosts by hand (learner, reward servers,
/// actors) and reads its `metrics.csv`.
fn measure_netns(
    args: &RolloutArgs,
    dataset: &Path,
    dir: &Path,
    topology: &Topology,
    actors: usize,
    rewards: usize,
) -> anyhow::Result<Measured> {
    let run = dir.join(format!("a{actors}-r{rewards}"));
    let _ = std::fs::remove_dir_all(&run);
    std::fs::create_dir_all(&run)?;
    let host_ip = |i: usize| topology.hosts()[i].ip.clone();
    // Across namespace hosts the servers bind non-loopback addresses, which needs a token:
    // the caller's FOUNDOBJ_TOKEN, or one made for this run.
    let token = std::env::var("FOUNDOBJ_TOKEN").unwrap_or_else(|_| {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos());
        format!(
            "bench-{:032x}",
            xxhash_rust::xxh3::xxh3_128(&nanos.to_le_bytes())
        )
    });
    let command = |host: usize, program: &str| -> anyhow::Result<Command> {
        let binary = sibling(program)?;
        let mut c = topology.command(host, &binary.to_string_lossy());
        c.env("FOUNDOBJ_TOKEN", &token);
        Ok(c)
    };
    let log = |name: &str| std::fs::File::create(run.join(format!("{name}.log")));
    let mut procs = Kill(Vec::new());
    let base = 40_000 + (std::process::id() % 10_000) as u16;
    let mut reward_addresses = Vec::new();
    for r in 0..rewards {
        let listen = format!("{}:{}", host_ip(1), base + 1 + r as u16);
        procs.0.push(
            command(1, "reward-server")?
                .args(["--dataset", &dataset.to_string_lossy(), "--listen", &listen])
                .args(["--preload", "all", "--rule", "semantic-only"])
                .stdout(Stdio::null())
                .stderr(log(&format!("reward-{r}"))?)
                .spawn()?,
        );
        reward_addresses.push(format!("http://{listen}"));
    }
    let learner_listen = format!("{}:{}", host_ip(0), base);
    let mut learner = command(0, "learner")?;
    learner
        .args([
            "--dataset",
            &dataset.to_string_lossy(),
            "--run",
            &run.to_string_lossy(),
        ])
        .args([
            "--listen",
            &learner_listen,
            "--iterations",
            &args.iterations.to_string(),
        ])
        .args(["--actors-expected", &actors.to_string()]);
    if let Some(c) = &args.config {
        learner.args(["--config", &c.to_string_lossy()]);
    }
    for r in &reward_addresses {
        learner.args(["--reward", r]);
    }
    let mut learner = learner
        .stdout(Stdio::null())
        .stderr(log("learner")?)
        .spawn()
        .context("starting the learner")?;
    for a in 0..actors {
        procs.0.push(
            command(2 + a, "actor")?
                .args(["--learner", &format!("http://{learner_listen}")])
                .args([
                    "--dataset",
                    &dataset.to_string_lossy(),
                    "--id",
                    &format!("actor-{a}"),
                ])
                .args(["--threads", &args.threads.unwrap_or(1).to_string()])
                .stdout(Stdio::null())
                .stderr(log(&format!("actor-{a}"))?)
                .spawn()?,
        );
    }
    let start = Instant::now();
    let status = loop {
        if let Some(s) = learner.try_wait()? {
            break s;
        }
        if start.elapsed() > Duration::from_secs(3600) {
            let _ = learner.kill();
            bail!("configuration a{actors}-r{rewards} did not finish within an hour");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    if !status.success() {
        bail!(
            "the learner failed; see {}",
            run.join("learner.log").display()
        );
    }
    measured(&run)
}

/// The runs across namespace hosts: every reward-server count × actor count.
fn netns_rows(args: &RolloutArgs, dataset: &Path, dir: &Path) -> anyhow::Result<Vec<Row>> {
    Topology::available().map_err(|e| anyhow::anyhow!("--netns: {e}"))?;
    let max_actors = args.actors.iter().copied().max().unwrap_or(1);
    let topology = Topology::create(
        &format!("fb{}", std::process::id() % 100_000),
        78,
        2 + max_actors,
    )?;
    let mut rows: Vec<Row> = Vec::new();
    for &r in &args.reward_servers {
        for &a in &args.actors {
            eprintln!("measuring {a} actor(s), {r} reward server(s) across namespace hosts …");
            let m = measure_netns(args, dataset, dir, &topology, a, r)?;
            let one = rows
                .iter()
                .find(|x| x.actors == 1 && x.reward_servers == r)
                .map_or(m.trajectories_per_s, |x| x.trajectories_per_s);
            rows.push(Row {
                run: "netns".into(),
                actors: a,
                reward_servers: r,
                iterations_per_s: m.iterations_per_s,
                iterations_per_s_runs: vec![m.iterations_per_s],
                trajectories_per_s: m.trajectories_per_s,
                candidates_per_s: m.candidates_per_s,
                seconds_per_iteration: m.seconds_per_iteration,
                versus_single: None,
                same_metrics: None,
                efficiency: Some(m.trajectories_per_s / (a as f64 * one)),
                split: m.split,
            });
        }
    }
    Ok(rows)
}

/// Prints the throughput table and the split table of `rows`.
fn print_tables(rows: &[Row], netns: bool) {
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2}"));
    println!(
        "| run | actors | reward servers | iterations/s | runs (iterations/s) | trajectories/s | candidates/s | s/iteration | × single process | same metrics | parallel efficiency |"
    );
    println!("|---|---:|---:|---:|---|---:|---:|---:|---:|---|---:|");
    for r in rows {
        let each: Vec<String> = r
            .iterations_per_s_runs
            .iter()
            .map(|v| format!("{v:.3}"))
            .collect();
        println!(
            "| {} | {} | {} | {:.3} | {} | {:.1} | {:.1} | {:.3} | {} | {} | {} |",
            r.run,
            r.actors,
            r.reward_servers,
            r.iterations_per_s,
            each.join(" "),
            r.trajectories_per_s,
            r.candidates_per_s,
            r.seconds_per_iteration,
            opt(r.versus_single),
            r.same_metrics.map_or("-", Agreement::as_str),
            opt(r.efficiency),
        );
    }
    println!();
    println!(
        "Seconds per iteration by phase (means over the timed iterations; metrics.csv's columns):"
    );
    println!();
    let names: Vec<&str> = time_split().map(|c| c.trim_end_matches("_s")).collect();
    println!("| run | actors | {} |", names.join(" | "));
    println!("|---|---:|{}", "---:|".repeat(names.len()));
    for r in rows {
        let cells: Vec<String> = time_split()
            .map(|c| {
                r.split
                    .get(c)
                    .map_or("-".to_string(), |v| format!("{v:.3}"))
            })
            .collect();
        println!("| {} | {} | {} |", r.run, r.actors, cells.join(" | "));
    }
    println!(
        "({}; {} cores on this machine. plan … update: the learner; rollout_policy, \
         rollout_reward: the rollouts' policy forwards and reward round trips (summed over \
         tasks, in one process run by the learner, in a run by the actors in parallel); \
         actor_*: the actors' scene rebuilds, task waits and submissions, summed over tasks)",
        if netns {
            "across network-namespace hosts"
        } else {
            "on this machine"
        },
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
}

/// The dataset of a benchmark that runs `foundobj train`: `given`, or the built-in one
/// (synthesised when absent); absolute.
pub fn resolve_dataset(given: Option<&Path>) -> anyhow::Result<PathBuf> {
    let dataset = given.map_or_else(
        || PathBuf::from(crate::commands::train::DEFAULT_DATASET),
        Path::to_path_buf,
    );
    if !dataset.join("dataset.toml").is_file() {
        if given.is_none() {
            crate::commands::train::synthesise_builtin(&dataset)?;
        } else {
            bail!(
                "{} is not a dataset (make one with `foundobj synth scenes`)",
                dataset.display()
            );
        }
    }
    Ok(dataset.canonicalize()?)
}

/// Runs the benchmark.
pub fn run(args: RolloutArgs) -> anyhow::Result<()> {
    let dataset = resolve_dataset(args.dataset.as_deref())?;
    let tmp = tempfile_dir()?;
    let dir = args.out.clone().unwrap_or_else(|| tmp.clone());
    std::fs::create_dir_all(&dir)?;
    let rows = if args.netns {
        netns_rows(&args, &dataset, &dir)?
    } else {
        local_rows(&args, &dataset, &dir)?
    };
    print_tables(&rows, args.netns);
    std::fs::write(
        dir.join("rollout.json"),
        serde_json::to_string_pretty(&rows)?,
    )?;
    if args.out.is_none() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    Ok(())
}

fn tempfile_dir() -> anyhow::Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("foundobj-bench-rollout-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
