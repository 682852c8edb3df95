//! `foundobj bench rollout`: rollout throughput of the distributed run for several actor and
//! reward-server counts — on loopback, or (`--netns`, root) across network-namespace hosts
//! (learner on one, the reward servers on another, one host per actor). Each configuration
//! is a fresh run of `--iterations` iterations; the first iteration (start-up, NCut masks,
//! first policy fetch) is left out of the rates.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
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
    #[arg(long, value_delimiter = ',', default_value = "1,2,4")]
    pub actors: Vec<usize>,
    /// Reward-server counts to measure.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub reward_servers: Vec<usize>,
    /// Iterations per configuration (the first is not timed).
    #[arg(long, default_value_t = 4)]
    pub iterations: u64,
    /// A `[train]` TOML for the runs (default: the reference's settings).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run across network-namespace hosts (needs root).
    #[arg(long)]
    pub netns: bool,
    /// libtorch threads per process.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Where to keep the runs and `rollout.json` (default: a temporary folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One measured configuration.
#[derive(Debug, Clone, Serialize)]
struct Row {
    actors: usize,
    reward_servers: usize,
    trajectories_per_s: f64,
    candidates_per_s: f64,
    seconds_per_iteration: f64,
    efficiency: f64,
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

/// Runs one configuration and returns (trajectories/s, candidates/s, s/iteration).
fn measure(
    args: &RolloutArgs,
    dataset: &Path,
    dir: &Path,
    topology: Option<&Topology>,
    actors: usize,
    rewards: usize,
) -> anyhow::Result<(f64, f64, f64)> {
    let run = dir.join(format!("a{actors}-r{rewards}"));
    let _ = std::fs::remove_dir_all(&run);
    std::fs::create_dir_all(&run)?;
    let host_ip = |i: usize| topology.map_or("127.0.0.1".to_string(), |t| t.hosts()[i].ip.clone());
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
        let mut c = match topology {
            Some(t) => t.command(host, &binary.to_string_lossy()),
            None => Command::new(binary),
        };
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
                .args(["--threads", &args.threads.to_string()])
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
    let text = std::fs::read_to_string(run.join("metrics.csv"))?;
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
            .context("metrics column")
    };
    let (e, t, c) = (
        col("elapsed_s")?,
        col("trajectories")?,
        col("candidates_scored")?,
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap_or(0.0)).collect())
        .collect();
    if rows.len() < 2 {
        bail!("need at least 2 iterations to time one");
    }
    let seconds = rows[rows.len() - 1][e] - rows[0][e];
    let trajectories: f64 = rows[1..].iter().map(|r| r[t]).sum();
    let candidates: f64 = rows[1..].iter().map(|r| r[c]).sum();
    Ok((
        trajectories / seconds,
        candidates / seconds,
        seconds / (rows.len() - 1) as f64,
    ))
}

/// Runs the benchmark.
pub fn run(args: RolloutArgs) -> anyhow::Result<()> {
    let dataset = args
        .dataset
        .clone()
        .unwrap_or_else(|| PathBuf::from(crate::commands::train::DEFAULT_DATASET));
    if !dataset.join("dataset.toml").is_file() {
        bail!(
            "{} is not a dataset (make one with `foundobj synth scenes`)",
            dataset.display()
        );
    }
    let dataset = dataset.canonicalize()?;
    let tmp = tempfile_dir()?;
    let dir = args.out.clone().unwrap_or_else(|| tmp.clone());
    std::fs::create_dir_all(&dir)?;
    let max_actors = args.actors.iter().copied().max().unwrap_or(1);
    let topology = if args.netns {
        Topology::available().map_err(|e| anyhow::anyhow!("--netns: {e}"))?;
        Some(Topology::create(
            &format!("fb{}", std::process::id() % 100_000),
            78,
            2 + max_actors,
        )?)
    } else {
        None
    };
    let mut rows: Vec<Row> = Vec::new();
    for &r in &args.reward_servers {
        for &a in &args.actors {
            eprintln!("measuring {a} actor(s), {r} reward server(s) …");
            let (tps, cps, spi) = measure(&args, &dataset, &dir, topology.as_ref(), a, r)?;
            let single = rows
                .iter()
                .find(|x| x.actors == 1 && x.reward_servers == r)
                .map_or(tps, |x| x.trajectories_per_s);
            rows.push(Row {
                actors: a,
                reward_servers: r,
                trajectories_per_s: tps,
                candidates_per_s: cps,
                seconds_per_iteration: spi,
                efficiency: tps / (a as f64 * single),
            });
        }
    }
    println!(
        "| actors | reward servers | trajectories/s | candidates/s | s/iteration | parallel efficiency |"
    );
    println!("|---:|---:|---:|---:|---:|---:|");
    for r in &rows {
        println!(
            "| {} | {} | {:.1} | {:.1} | {:.2} | {:.2} |",
            r.actors,
            r.reward_servers,
            r.trajectories_per_s,
            r.candidates_per_s,
            r.seconds_per_iteration,
            r.efficiency
        );
    }
    println!(
        "({}; {} cores on this machine)",
        if args.netns {
            "across network-namespace hosts"
        } else {
            "on loopback"
        },
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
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
