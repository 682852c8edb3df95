//! `reward-server`: scores object candidates over gRPC and shared memory (see `--help`).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context;
use clap::builder::TypedValueParser;
use clap::{Parser, ValueEnum};
use foundobj_core::config_file::ConfigText;
use foundobj_core::cutcost::CutCostConfig;
use foundobj_core::dataset::Dataset;
use foundobj_process::LogFormat;
use foundobj_scoring::{RewardRule, ScoringConfig, ScoringCore};
use reward_server::batching::BatchConfig;
use reward_server::handler::{Limits, RewardHandler, SceneCache};
use reward_server::metrics::Metrics;
use reward_server::server::{Listen, RunningServer, ServerOptions};
use reward_server::shm::ShmConfig;

/// Scores object candidates (sets of superpoints) with FoundObj's geometric and semantic
/// rewards, over gRPC (`IP:PORT`) and iceoryx2 shared memory (`shm://NAME`).
#[derive(Parser, Debug)]
#[command(version, about, long_about = None)]
struct Args {
    /// Prepared dataset; LoadScene by id reads scenes from it.
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Where to listen: `127.0.0.1:PORT` (gRPC) or `shm://NAME`; repeat to serve both. A
    /// non-loopback address (e.g. `0.0.0.0:50051`) needs a token (--token-file or
    /// FOUNDOBJ_TOKEN).
    #[arg(long, required = true)]
    listen: Vec<String>,
    /// Prometheus endpoint, e.g. 127.0.0.1:9100 (serves /metrics; port 0 picks one, printed
    /// after the `listening` lines as `metrics http://ADDR/metrics`).
    #[arg(long)]
    metrics_addr: Option<SocketAddr>,
    /// Centre-field checkpoint (safetensors written by the centre-field trainer) for the
    /// geometric reward. Default: the checkpoint shipped in assets/center_field/, whenever
    /// the rule needs the geometric reward.
    #[arg(long)]
    center_field: Option<PathBuf>,
    /// Run the centre field on CUDA device N instead of the CPU.
    #[arg(long)]
    cuda: Option<usize>,
    /// How the rewards combine; `or`, `and` and `geometric-only` use the centre field.
    /// Default: the rule of --config, else `or`.
    #[arg(long, value_parser = rule_parser())]
    rule: Option<RewardRule>,
    /// Cut-cost variant: the released code (`official`) or the paper.
    #[arg(long, value_enum, default_value_t = Variant::Official)]
    variant: Variant,
    /// Scoring configuration: a run's config.toml (its `[reward]` section) or a TOML file of
    /// `ScoringConfig` fields; flags override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Scenes to load at start (ids of --dataset; `all` loads every scene).
    #[arg(long, value_delimiter = ',')]
    preload: Vec<String>,
    /// Most scenes loaded at once (0 = no bound): past it the least recently used scene of
    /// the dataset is unloaded, its bank kept for when it comes back.
    #[arg(long, default_value_t = 256)]
    max_loaded_scenes: usize,
    /// Do not load a scene of --dataset named by Score, GetBank or ResetBank on first use:
    /// such a request is NOT_FOUND until LoadScene (or --preload) loads the scene.
    #[arg(long)]
    no_autoload: bool,
    /// Bank snapshot file: restored on start, written periodically and on shutdown.
    #[arg(long)]
    snapshot: Option<PathBuf>,
    /// Seconds between bank snapshots.
    #[arg(long, default_value_t = 60)]
    snapshot_every: u64,
    /// Most shared-memory clients at once.
    #[arg(long, default_value_t = 64)]
    max_clients: usize,
    /// Largest request, bytes (both transports).
    #[arg(long, default_value_t = 256 << 20)]
    max_message_bytes: usize,
    /// Most candidates per Score request.
    #[arg(long, default_value_t = 4096)]
    max_candidates: usize,
    /// Requests that may wait for the scoring thread before new ones are refused.
    #[arg(long, default_value_t = 1024)]
    queue_depth: usize,
    /// Most candidates per scoring batch.
    #[arg(long, default_value_t = 256)]
    max_batch: usize,
    /// How long a batch waits for more candidates when the centre field runs, µs.
    #[arg(long, default_value_t = 2000)]
    max_wait_us: u64,
    /// libtorch intra-op threads of the centre field (0 = libtorch's default, one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// tokio worker threads of the transports (0 = one per core).
    #[arg(long, default_value_t = 0)]
    io_threads: usize,
    /// Log format.
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
    #[command(flatten)]
    security: foundobj_security::ServerSecurityArgs,
}

/// `--rule`: the scoring core's own names, listed in `--help`.
fn rule_parser() -> impl clap::builder::TypedValueParser<Value = RewardRule> {
    clap::builder::PossibleValuesParser::new(RewardRule::NAMES)
        .map(|name| name.parse().expect("one of the rule names"))
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Variant {
    Official,
    Paper,
}

fn scoring_config(args: &Args) -> anyhow::Result<ScoringConfig> {
    // A run's config.toml (its `[reward]` section) or bare `ScoringConfig` fields.
    let mut config: ScoringConfig = match &args.config {
        Some(path) => ConfigText::read(path)?
            .section::<ScoringConfig>("reward", true)?
            .unwrap_or_default(),
        None => ScoringConfig::default(),
    };
    // A flag given overrides the file; a flag not given does not.
    if let Some(rule) = args.rule {
        config.rule = rule;
    }
    if matches!(args.variant, Variant::Paper) {
        config.cut_cost = CutCostConfig {
            bank_size: config.cut_cost.bank_size,
            ..CutCostConfig::paper()
        };
    }
    Ok(config)
}

/// Preflight: a dataset with no semantic features at all cannot serve a rule that needs them
/// (every candidate would be refused); a dataset with some scenes without them is served, and
/// those scenes named in the log.
fn check_features(dataset: &Dataset, rule: RewardRule) -> anyhow::Result<()> {
    if !rule.uses_semantic() {
        return Ok(());
    }
    let names = dataset.scene_names();
    let without = dataset.without_features(&names);
    if !names.is_empty() && without.len() == names.len() {
        anyhow::bail!(
            "dataset {} has no semantic features, and the {rule} rule needs them: start the \
             server with --rule geometric-only, or project features with `foundobj features \
             project`",
            dataset.root().display()
        );
    }
    if !without.is_empty() {
        tracing::warn!(
            scenes = ?without,
            "these scenes have no semantic features: the {rule} rule refuses their candidates"
        );
    }
    Ok(())
}

/// Resolves on the first SIGINT or SIGTERM. The handlers are installed when this is called
/// (before the server announces itself), so a signal right after start-up is not lost.
fn terminated() -> anyhow::Result<impl std::future::Future<Output = ()>> {
    use tokio::signal::unix::{SignalKind, signal};
    let mut term = signal(SignalKind::terminate()).context("installing the SIGTERM handler")?;
    let mut int = signal(SignalKind::interrupt()).context("installing the SIGINT handler")?;
    Ok(async move {
        tokio::select! {
            _ = int.recv() => {}
            _ = term.recv() => {}
        }
    })
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let mut runtime = tokio::runtime::Builder::new_multi_thread();
    if args.io_threads > 0 {
        runtime.worker_threads(args.io_threads);
    }
    foundobj_models::device::set_compute_threads(args.threads);
    runtime
        .enable_all()
        .build()
        .context("starting the tokio runtime")?
        .block_on(serve(args))
}

async fn serve(args: Args) -> anyhow::Result<()> {
    // The fail points FAILPOINTS names (none when unset; the fail-fast tests set it).
    let _failpoints = fail::FailScenario::setup();
    let stop = terminated()?;
    foundobj_process::init_tracing(args.log_format);
    let security = args.security.load()?;
    let listen = args
        .listen
        .iter()
        .map(|s| s.parse::<Listen>())
        .collect::<Result<Vec<_>, _>>()?;
    // Refuse an unsafe address before the (possibly slow) model and dataset loading.
    for l in &listen {
        if let Listen::Grpc(addr) = l {
            security.check_listen(*addr)?;
        }
    }
    let config = scoring_config(&args)?;
    let dataset = match &args.dataset {
        Some(dir) => {
            Some(Dataset::open(dir).with_context(|| format!("opening dataset {}", dir.display()))?)
        }
        None => None,
    };
    if let Some(ds) = &dataset {
        check_features(ds, config.rule)?;
    }
    tracing::info!(rule = %config.rule, "reward rule");
    let center_field = args.center_field.clone().or_else(|| {
        config
            .rule
            .uses_geometric()
            .then(foundobj_models::center_field::default_checkpoint)
    });
    let core = match &center_field {
        Some(path) => {
            // Checked here: libtorch panics on a CUDA device it does not have.
            use foundobj_models::device::ResolveDevice;
            let device = args
                .cuda
                .map_or(foundobj_models::device::DeviceSpec::Cpu, |i| {
                    foundobj_models::device::DeviceSpec::Cuda(i)
                })
                .resolve()
                .context("--cuda")?;
            let cf = foundobj_models::center_field::CenterField::load(path, device)
                .with_context(|| format!("loading the centre field {}", path.display()))?;
            ScoringCore::with_center_field(config, cf)
        }
        None => ScoringCore::new(config),
    };
    let core = Arc::new(core.context("starting the scoring core")?);
    if let Some(ds) = &dataset {
        let ids = if args.preload.iter().any(|s| s == "all") {
            ds.scene_names()
        } else {
            args.preload.clone()
        };
        for id in ids {
            let scene = ds
                .load_scene(&id)
                .with_context(|| format!("preloading scene {id}"))?;
            core.load_scene_from(&id, scene, foundobj_scoring::SceneSource::Dataset)?;
        }
    } else if !args.preload.is_empty() {
        anyhow::bail!("--preload needs --dataset");
    }
    let metrics = Arc::new(Metrics::new()?);
    metrics.set_scenes(core.scenes().len());
    let handler = Arc::new(
        RewardHandler::new(
            core,
            dataset,
            BatchConfig {
                max_batch: args.max_batch,
                max_wait_us: args.max_wait_us,
                queue_depth: args.queue_depth,
            },
            Limits {
                max_message_bytes: args.max_message_bytes,
                max_candidates_per_request: args.max_candidates,
            },
            metrics,
        )?
        .with_scene_cache(SceneCache {
            autoload: !args.no_autoload,
            max_loaded: args.max_loaded_scenes,
        }),
    );
    let server = RunningServer::start(
        handler,
        ServerOptions {
            listen,
            metrics_addr: args.metrics_addr,
            snapshot_path: args.snapshot.clone(),
            snapshot_every: Duration::from_secs(args.snapshot_every),
            shm: ShmConfig {
                max_clients: args.max_clients,
                ..ShmConfig::default()
            },
            security,
            ..ServerOptions::default()
        },
    )
    .await?;
    for addr in server.grpc_addrs() {
        // The bound address on stdout, so that scripts using port 0 can read it.
        println!("listening grpc://{addr}");
    }
    for l in &args.listen {
        if l.starts_with("shm://") {
            println!("listening {l}");
        }
    }
    if let Some(addr) = server.metrics_addr() {
        println!("metrics http://{addr}/metrics");
    }
    stop.await;
    tracing::info!("shutting down: draining requests");
    server.shutdown().await?;
    tracing::info!("reward server stopped");
    Ok(())
}
