//! `foundobj bench`: whole-system figures. `bench reward` measures the round trip to a
//! running reward server over one transport; `bench load` ([`load`]) is the reward server's
//! load test; `bench quality` ([`quality`]) is the segmentation-quality table; `bench chaos`
//! ([`chaos`]) runs the main job under a random schedule of faults.

pub mod chaos;
pub mod load;
pub mod quality;
pub mod rollout;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Subcommand;
use foundobj_core::dataset::Dataset;
use foundobj_proto::v1 as pb;
use foundobj_reward_client::client::RewardClient;
use foundobj_reward_client::shm::{ShmClient, parse_address};
use pb::reward_request::Call;
use rand::{Rng, SeedableRng};

/// Benchmarks.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Round trip (p50/p99) and candidates/s of Score requests to a running reward server.
    Reward(RewardArgs),
    /// Throughput of the main job: `foundobj train` in one process and with 1, 2 actors over
    /// shared memory and gRPC, with the time split per iteration (`--netns`: the distributed
    /// run across network-namespace hosts).
    Rollout(rollout::RolloutArgs),
    /// Load test of a reward server started here: concurrent gRPC and shared-memory clients
    /// with valid and invalid requests; latency, status codes by kind, resident memory.
    Load(load::LoadArgs),
    /// The segmentation-quality table: superpoints, NCut, the full method and its ablations
    /// on the same train and held-out scenes (report.md, report.json, PR and training curves,
    /// rendered scenes).
    Quality(quality::QualityArgs),
    /// The main job under a seeded random schedule of kills and stops of every process,
    /// checked against the same run without faults (exactness with one actor, invariants
    /// with several).
    Chaos(chaos::ChaosArgs),
}

use foundobj_process::Transport;

/// `scene`, or the dataset's first scene when none is named.
pub fn scene_or_first(ds: &Dataset, scene: Option<&str>) -> anyhow::Result<String> {
    match scene {
        Some(s) => Ok(s.to_string()),
        None => ds
            .scene_names()
            .into_iter()
            .next()
            .context("the dataset has no scenes"),
    }
}

/// Arguments of `bench reward`.
#[derive(clap::Args, Debug)]
pub struct RewardArgs {
    /// Transport to measure (`shm` needs `--server shm://NAME`, `grpc` `HOST:PORT`).
    #[arg(long, value_enum)]
    transport: Transport,
    /// Server address (default: shm://foundobj or 127.0.0.1:50051).
    #[arg(long)]
    server: Option<String>,
    /// Dataset the server reads (read here too, to draw connected candidates).
    #[arg(long)]
    dataset: PathBuf,
    /// Scene to score (default: the dataset's first scene).
    #[arg(long)]
    scene: Option<String>,
    /// Timed requests.
    #[arg(long, default_value_t = 2000)]
    requests: usize,
    /// Untimed requests first.
    #[arg(long, default_value_t = 200)]
    warmup: usize,
    /// Candidates per request.
    #[arg(long, default_value_t = 1)]
    batch: usize,
    /// Superpoints per candidate: grown over the adjacency from a random seed superpoint.
    #[arg(long, default_value_t = 4)]
    candidate_size: usize,
    /// Seed of the candidate draw.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Print one JSON object instead of the table row.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    security: foundobj_security::ClientSecurityArgs,
}

/// Connected superpoint sets of `scene`, grown breadth-first over its distance adjacency.
fn draw_candidates(
    scene: &foundobj_core::Scene,
    n: usize,
    size: usize,
    seed: u64,
) -> Vec<Vec<u32>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let k = scene.num_superpoints();
    (0..n)
        .map(|_| {
            let start = rng.random_range(0..k as u32);
            let mut set = vec![start];
            let mut i = 0;
            while set.len() < size && i < set.len() {
                for &j in scene.adjacency.row(set[i] as usize) {
                    if set.len() < size && !set.contains(&j) {
                        set.push(j);
                    }
                }
                i += 1;
            }
            set
        })
        .collect()
}

fn percentile(sorted: &[Duration], q: f64) -> Duration {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Runs the command.
pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Reward(args) => reward(args),
        Command::Rollout(args) => rollout::run(args),
        Command::Load(args) => load::run(args),
        Command::Chaos(args) => chaos::run(args),
        // It trains the agent: the tensor binary runs it.
        Command::Quality(_) => Err(crate::siblings::exec_torch()),
    }
}

fn reward(args: RewardArgs) -> anyhow::Result<()> {
    if args.requests == 0 || args.batch == 0 || args.candidate_size == 0 {
        bail!("--requests, --batch and --candidate-size must be ≥ 1");
    }
    let server = args.server.clone().unwrap_or_else(|| match args.transport {
        Transport::Shm => "shm://foundobj".into(),
        Transport::Grpc => "127.0.0.1:50051".into(),
    });
    if (args.transport == Transport::Shm) != parse_address(&server).is_some() {
        bail!(
            "--transport {:?} does not match --server {server}",
            args.transport
        );
    }
    let ds = Dataset::open(&args.dataset)?;
    let scene_id = scene_or_first(&ds, args.scene.as_deref())?;
    let scene = ds.load_scene(&scene_id)?;
    let total = args.warmup + args.requests;
    let sets = draw_candidates(&scene, total * args.batch, args.candidate_size, args.seed);
    let requests: Vec<pb::RewardRequest> = sets
        .chunks(args.batch)
        .map(|chunk| pb::RewardRequest {
            call: Some(Call::Score(pb::ScoreRequest {
                candidates: chunk
                    .iter()
                    .map(|s| pb::Candidate {
                        scene_id: scene_id.clone(),
                        superpoints: s.clone(),
                    })
                    .collect(),
                ..Default::default()
            })),
        })
        .collect();
    let timeout = Duration::from_secs(30);
    let security = args.security.load()?;
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    // Load the scene (a no-op when it is loaded).
    runtime.block_on(async {
        let mut c = RewardClient::connect(&server, timeout, 256 << 20, &security).await?;
        c.load_scene(pb::LoadSceneRequest {
            scene_id: scene_id.clone(),
            inline: None,
            replace: false,
        })
        .await?;
        anyhow::Ok(())
    })?;
    let mut times = Vec::with_capacity(args.requests);
    let mut successes = 0usize;
    let started;
    match args.transport {
        Transport::Shm => {
            let name = parse_address(&server).unwrap_or_default();
            let client = ShmClient::connect(name, timeout)?;
            for r in &requests[..args.warmup] {
                client.call(r)?;
            }
            started = Instant::now();
            for r in &requests[args.warmup..] {
                let t = Instant::now();
                let reply = client.call(r)?;
                times.push(t.elapsed());
                successes += count_successes(&reply);
            }
        }
        Transport::Grpc => {
            let mut client = runtime.block_on(RewardClient::connect(
                &server,
                timeout,
                256 << 20,
                &security,
            ))?;
            for r in &requests[..args.warmup] {
                runtime.block_on(client.call(r.call.clone().context("empty request")?))?;
            }
            started = Instant::now();
            for r in &requests[args.warmup..] {
                let call = r.call.clone().context("empty request")?;
                let t = Instant::now();
                let reply = runtime.block_on(client.call(call))?;
                times.push(t.elapsed());
                successes += count_successes(&reply);
            }
        }
    }
    let wall = started.elapsed();
    times.sort();
    let p50 = percentile(&times, 0.50);
    let p99 = percentile(&times, 0.99);
    let mean = times.iter().sum::<Duration>() / times.len() as u32;
    let candidates = args.requests * args.batch;
    let rate = candidates as f64 / wall.as_secs_f64();
    let transport = match args.transport {
        Transport::Shm => "shm",
        Transport::Grpc => "grpc",
    };
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "transport": transport,
                "server": server,
                "scene": scene_id,
                "requests": args.requests,
                "batch": args.batch,
                "candidate_size": args.candidate_size,
                "p50_us": p50.as_secs_f64() * 1e6,
                "p99_us": p99.as_secs_f64() * 1e6,
                "mean_us": mean.as_secs_f64() * 1e6,
                "candidates_per_s": rate,
                "successes": successes,
            })
        );
    } else {
        println!("transport  batch  requests  p50_us  p99_us  mean_us  candidates/s  successes");
        println!(
            "{transport:<9}  {:>5}  {:>8}  {:>6.1}  {:>6.1}  {:>7.1}  {:>12.0}  {successes:>9}",
            args.batch,
            args.requests,
            p50.as_secs_f64() * 1e6,
            p99.as_secs_f64() * 1e6,
            mean.as_secs_f64() * 1e6,
            rate
        );
    }
    Ok(())
}

fn count_successes(reply: &pb::reward_reply::Result) -> usize {
    match reply {
        pb::reward_reply::Result::Score(s) => s.results.iter().filter(|r| r.success).count(),
        _ => 0,
    }
}
