//! `actor`: a rollout worker of a distributed run (see `--help`).

use foundobj_process as process;

use std::path::PathBuf;
use std::time::Duration;

use actor::worker::{WorkerOptions, run};
use clap::Parser;

/// Joins a learner, pulls rollout tasks, samples trajectories with the seed and merge
/// policies, has a reward server score the candidates, and submits the trajectories.
/// Stateless: kill it at any time and its task is issued again.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// The learner: `http://HOST:PORT`, `https://HOST:PORT` (with --tls-ca) or `shm://NAME`.
    #[arg(long)]
    learner: String,
    /// A reward server: `http://HOST:PORT`, `shm://NAME`, or `dns://HOST:PORT` (every address
    /// HOST resolves to, re-resolved every 30 s); repeat for several. Each scene is scored at
    /// one of them, chosen by rendezvous hashing of its id (default: the learner's list).
    #[arg(long)]
    reward: Vec<String>,
    /// The dataset folder (default: the path the learner names).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Actor id, unique in the run (default: `HOSTNAME-PID`).
    #[arg(long)]
    id: Option<String>,
    /// libtorch threads (0 = the run's setting).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Exit with an error when the learner or the reward server cannot be reached for this
    /// many seconds.
    #[arg(long, default_value_t = 60.0)]
    give_up_after_s: f64,
    /// Prometheus endpoint, e.g. 127.0.0.1:9102 (serves /metrics: seconds by phase, tasks,
    /// trajectories, refused submissions; port 0 picks one, printed as
    /// `metrics http://ADDR/metrics`).
    #[arg(long)]
    metrics_addr: Option<std::net::SocketAddr>,
    /// Log format.
    #[arg(long, value_enum, default_value_t = process::LogFormat::Text)]
    log_format: process::LogFormat,
    #[command(flatten)]
    security: foundobj_security::ClientSecurityArgs,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    process::init_tracing(args.log_format);
    let _failpoints = process::failpoints();
    // For the tests of the supervisor's restart budget: `FAILPOINTS=actor-start=panic`.
    fail::fail_point!("actor-start");
    let stop = process::stop_on_signals()?;
    let security = args.security.load()?;
    let id = args.id.unwrap_or_else(|| {
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|h| h.trim().to_string())
            .unwrap_or_else(|_| "actor".into());
        format!("{host}-{}", std::process::id())
    });
    let summary = run(
        &WorkerOptions {
            learner: args.learner,
            reward: args.reward,
            dataset: args.dataset,
            id,
            threads: args.threads,
            metrics_addr: args.metrics_addr,
            give_up_after: Duration::from_secs_f64(args.give_up_after_s.max(0.0)),
            security,
        },
        &stop,
    )?;
    println!(
        "tasks {} trajectories {} refused {}",
        summary.tasks, summary.trajectories, summary.refused
    );
    Ok(())
}
