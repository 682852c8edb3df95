//! `learner`: the learner process of a distributed run (see `--help`).

use foundobj_process as process;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use foundobj_training::run_config::{self, ConfigFile, Section};
use learner::server::{GrpcOptions, ServeOptions, serve};

/// Owns the backbone, the policies, PPO, the pseudo-label store and checkpoints of a run,
/// and hands rollout tasks to actor processes over gRPC (`HOST:PORT`) and/or iceoryx2 shared
/// memory (`shm://NAME`). Prints `listening grpc://ADDR` / `listening shm://NAME` on stdout.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// The dataset folder (actors read the same one).
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// The run folder (config.toml, checkpoints/, pseudo/, metrics.csv, status.json).
    #[arg(long)]
    run: PathBuf,
    /// Where to listen: `127.0.0.1:PORT` (gRPC; port 0 picks one) or `shm://NAME`; repeat
    /// to serve both. A non-loopback address (e.g. `0.0.0.0:50052`) needs a token
    /// (--token-file or FOUNDOBJ_TOKEN).
    #[arg(long, required = true)]
    listen: Vec<foundobj_shm::Listen>,
    /// The reward server(s) actors should use unless they are given some (repeat for
    /// several; see `actor --help` for the address forms and the routing rule).
    #[arg(long)]
    reward: Vec<String>,
    /// Training configuration: the `[train]` section of a run's config.toml, or a file of
    /// `TrainConfig` fields at top level.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Continue the run in --run from its last checkpoint (with its own config.toml).
    #[arg(long)]
    resume: bool,
    /// Training iterations (total, including resumed ones).
    #[arg(long)]
    iterations: Option<u64>,
    /// Seed of every random draw.
    #[arg(long)]
    seed: Option<u64>,
    /// libtorch intra-op threads (overrides the configuration's `threads`; 0 = libtorch's
    /// default, one per core).
    #[arg(long)]
    threads: Option<usize>,
    /// tokio worker threads of the transports.
    #[arg(long, default_value_t = 2)]
    io_threads: usize,
    /// Wait for this many actors to join before the first iteration.
    #[arg(long, default_value_t = 0)]
    actors_expected: usize,
    /// Seconds an actor may hold a task before it is issued again.
    #[arg(long, default_value_t = 120.0)]
    task_deadline_s: f64,
    /// When the run is complete, keep answering for up to this many seconds, until every
    /// actor seen in that time has been told the run is over (so it exits cleanly).
    #[arg(long, default_value_t = 30.0)]
    finish_grace_s: f64,
    /// Largest gRPC message received or sent, bytes.
    #[arg(long, default_value_t = 256 << 20)]
    max_message_bytes: usize,
    /// Prometheus endpoint, e.g. 127.0.0.1:9101 (serves /metrics: the time split by phase,
    /// trajectories, re-issued tasks, the last iteration's values; port 0 picks one, printed
    /// as `metrics http://ADDR/metrics`).
    #[arg(long)]
    metrics_addr: Option<std::net::SocketAddr>,
    /// Log format.
    #[arg(long, value_enum, default_value_t = process::LogFormat::Text)]
    log_format: process::LogFormat,
    #[command(flatten)]
    security: foundobj_security::ServerSecurityArgs,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    process::init_tracing(args.log_format);
    let _failpoints = process::failpoints();
    let stop = process::stop_on_signals()?;
    let security = args.security.load()?;
    let run_config = args.run.join("config.toml");
    let file = if args.resume && run_config.is_file() {
        run_config::read(&run_config, Section::Train)?
    } else if let Some(path) = &args.config {
        run_config::read(path, Section::Train)?
    } else if run_config.is_file() {
        run_config::read(&run_config, Section::Train)?
    } else {
        ConfigFile::default()
    };
    let file_dataset = file.dataset;
    let mut train = file.train.unwrap_or_default();
    if let Some(n) = args.iterations {
        train.iterations = n;
    }
    if let Some(s) = args.seed {
        train.seed = s;
    }
    if let Some(t) = args.threads {
        train.threads = t;
    }
    let dataset = args
        .dataset
        .clone()
        .or(file_dataset)
        .context("--dataset is required (or a config.toml in --run that names one)")?;
    std::fs::create_dir_all(&args.run)
        .with_context(|| format!("creating {}", args.run.display()))?;
    if !run_config.is_file() {
        // What the learner knows of the run: the dataset and the training loop.
        let text = toml::to_string(&ConfigFile {
            dataset: Some(dataset.clone()),
            train: Some(train.clone()),
            ..ConfigFile::default()
        })?;
        foundobj_core::atomic::write_atomic_bytes(&run_config, text.as_bytes())?;
    }
    let result = match serve(
        ServeOptions {
            dataset,
            run: args.run.clone(),
            config: train,
            listen: args.listen.clone(),
            reward: args.reward.join(","),
            resume: args.resume,
            task_deadline: Duration::from_secs_f64(args.task_deadline_s.max(0.1)),
            actors_expected: args.actors_expected,
            io_threads: args.io_threads.max(1),
            metrics_addr: args.metrics_addr,
            finish_grace: Duration::from_secs_f64(args.finish_grace_s.max(0.0)),
            grpc: GrpcOptions {
                security,
                max_message_bytes: args.max_message_bytes,
            },
        },
        stop,
    ) {
        Ok(r) => r,
        Err(e @ learner::LearnerError::TaskFailed(_)) => {
            // Retrying cannot fix it: a distinct status tells the supervisor not to restart.
            tracing::error!(error = %e, "the run failed");
            eprintln!("learner: {e}");
            std::process::exit(process::EXIT_RUN_FAILED);
        }
        Err(e) => return Err(e.into()),
    };
    if let Some(r) = result {
        tracing::info!(
            ap = r.pseudo.ap,
            ap50 = r.pseudo.ap50,
            ap25 = r.pseudo.ap25,
            "pseudo masks evaluated"
        );
    }
    Ok(())
}
