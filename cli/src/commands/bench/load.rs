//! `foundobj bench load`: the load test of the reward server. It starts a real `reward-server`
//! process (gRPC on 127.0.0.1:0 with a shared token, and shared memory), then for a fixed time
//! (and at most a given number of requests) drives it with concurrent clients over both
//! transports sending a mix of valid requests and invalid ones of known kinds, and reports
//! latency percentiles, the status codes by kind, and the server's resident memory over the
//! run. It fails when a valid request failed, an invalid one got
//! another status than its kind's, or memory grew in the second half of the run.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use foundobj_core::dataset::Dataset;
use foundobj_proto::v1 as pb;
use foundobj_reward_client::client::RewardClient;
use foundobj_reward_client::shm::ShmClient;
use foundobj_scoring::RewardRule;
use foundobj_security::{ClientSecurity, Token};
use pb::reward_request::Call;
use rand::{Rng, SeedableRng};
use tonic::Code;

use super::{draw_candidates, percentile, scene_or_first};
use crate::siblings::sibling;

/// Arguments of `bench load`.
#[derive(clap::Args, Debug)]
pub struct LoadArgs {
    /// Dataset the server reads; the scene is loaded before the load starts.
    #[arg(long)]
    dataset: PathBuf,
    /// Scene the valid requests score (default: the dataset's first scene).
    #[arg(long)]
    scene: Option<String>,
    /// Seconds of load.
    #[arg(long, default_value_t = 60.0)]
    duration_s: f64,
    /// Stop after about this many requests in all (spread over the clients; 0: only
    /// --duration-s bounds the run).
    #[arg(long, default_value_t = 0)]
    max_requests: usize,
    /// Concurrent gRPC clients, one connection each.
    #[arg(long, default_value_t = 64)]
    grpc_clients: usize,
    /// Concurrent shared-memory clients.
    #[arg(long, default_value_t = 8)]
    shm_clients: usize,
    /// Share of invalid requests, percent.
    #[arg(long, default_value_t = 20.0)]
    invalid_percent: f64,
    /// The server's reward rule (`or`, `and` and `geometric-only` run the shipped centre
    /// field).
    #[arg(long, default_value = "semantic-only")]
    rule: String,
    /// The server's --max-message-bytes; the oversized requests exceed it by 1 KiB.
    #[arg(long, default_value_t = 1 << 20)]
    max_message_bytes: usize,
    /// Fail when the largest resident set of the run's second half exceeds that of its first
    /// half by more than this, MiB.
    #[arg(long, default_value_t = 64.0)]
    max_rss_growth_mib: f64,
    /// Seed of the request mix.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Seconds of each unloaded phase before the load: one shared-memory client alone, then
    /// all of them alone (their p99 is what the mixed load's is compared with; 0 skips them).
    #[arg(long, default_value_t = 5.0)]
    pub unloaded_s: f64,
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    json: bool,
}

/// What a request is, and so which status it must get.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Score,
    GetBank,
    ListScenes,
    UnknownScene,
    BadSuperpoint,
    DuplicateSuperpoint,
    EmptyCandidate,
    PathSceneId,
    Oversized,
    WrongToken,
}

/// The invalid kinds; the last (a wrong token) is gRPC only.
const INVALID: [Kind; 7] = [
    Kind::UnknownScene,
    Kind::BadSuperpoint,
    Kind::DuplicateSuperpoint,
    Kind::EmptyCandidate,
    Kind::PathSceneId,
    Kind::Oversized,
    Kind::WrongToken,
];

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Score => "score",
            Kind::GetBank => "get_bank",
            Kind::ListScenes => "list_scenes",
            Kind::UnknownScene => "unknown_scene",
            Kind::BadSuperpoint => "superpoint_out_of_range",
            Kind::DuplicateSuperpoint => "duplicate_superpoint",
            Kind::EmptyCandidate => "empty_candidate",
            Kind::PathSceneId => "path_as_scene_id",
            Kind::Oversized => "oversized",
            Kind::WrongToken => "wrong_token",
        }
    }

    fn expected(self) -> Code {
        match self {
            Kind::Score | Kind::GetBank | Kind::ListScenes => Code::Ok,
            Kind::UnknownScene => Code::NotFound,
            Kind::WrongToken => Code::Unauthenticated,
            _ => Code::InvalidArgument,
        }
    }

    fn valid(self) -> bool {
        self.expected() == Code::Ok
    }
}

/// One answered request.
#[derive(Clone, Copy)]
struct Sample {
    kind: Kind,
    code: Code,
    micros: u64,
}

/// What every client needs to build requests.
struct Workload {
    scene: String,
    num_superpoints: u32,
    candidates: Vec<Vec<u32>>,
    invalid: f64,
    oversized_len: usize,
    end: Instant,
    per_client: usize,
}

fn candidate(scene: &str, superpoints: Vec<u32>) -> pb::Candidate {
    pb::Candidate {
        scene_id: scene.to_string(),
        superpoints,
    }
}

impl Workload {
    /// One of the drawn connected candidates.
    fn some(&self, rng: &mut impl Rng) -> Vec<u32> {
        self.candidates[rng.random_range(0..self.candidates.len())].clone()
    }

    fn pick(&self, rng: &mut impl Rng, grpc: bool) -> Kind {
        if rng.random_bool(self.invalid) {
            let n = if grpc {
                INVALID.len()
            } else {
                INVALID.len() - 1
            };
            INVALID[rng.random_range(0..n)]
        } else {
            match rng.random_range(0..10) {
                0 => Kind::GetBank,
                1 => Kind::ListScenes,
                _ => Kind::Score,
            }
        }
    }

    fn call(&self, kind: Kind, rng: &mut impl Rng) -> Call {
        let score = |c: Vec<pb::Candidate>| {
            Call::Score(pb::ScoreRequest {
                candidates: c,
                ..Default::default()
            })
        };
        match kind {
            Kind::Score => {
                let n = rng.random_range(1..=4);
                let mut c = Vec::with_capacity(n);
                for _ in 0..n {
                    c.push(candidate(&self.scene, self.some(rng)));
                }
                score(c)
            }
            Kind::GetBank => Call::GetBank(pb::GetBankRequest {
                scene_id: self.scene.clone(),
            }),
            Kind::ListScenes | Kind::WrongToken => Call::ListScenes(pb::ListScenesRequest {}),
            Kind::UnknownScene => score(vec![candidate("no-such-scene", self.some(rng))]),
            Kind::BadSuperpoint => score(vec![candidate(
                &self.scene,
                vec![0, self.num_superpoints + 7],
            )]),
            Kind::DuplicateSuperpoint => {
                let s = self.some(rng)[0];
                score(vec![candidate(&self.scene, vec![s, s])])
            }
            Kind::EmptyCandidate => score(vec![candidate(&self.scene, Vec::new())]),
            Kind::PathSceneId => {
                const IDS: [&str; 4] = ["../../etc/passwd", "/etc/passwd", "scenes/../x", ".."];
                Call::LoadScene(pb::LoadSceneRequest {
                    scene_id: IDS[rng.random_range(0..IDS.len())].into(),
                    inline: None,
                    replace: true,
                })
            }
            Kind::Oversized => score(vec![candidate(
                &"x".repeat(self.oversized_len),
                self.some(rng),
            )]),
        }
    }
}

/// A shared-memory client: requests back to back until the end of the run, each a blocking
/// call from this client's own thread, as an actor makes them. (Awaiting them on the runtime
/// that drives the 64 gRPC clients measured that runtime's queue: a shared-memory answer
/// waited for a worker to poll its task, and p99 read 40 times the unloaded one.)
fn shm_client(work: Arc<Workload>, client: Arc<Mutex<ShmClient>>, seed: u64) -> Vec<Sample> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut samples = Vec::new();
    let client = client.lock().unwrap_or_else(|e| e.into_inner());
    while Instant::now() < work.end && samples.len() < work.per_client {
        let kind = work.pick(&mut rng, false);
        let request = pb::RewardRequest {
            call: Some(work.call(kind, &mut rng)),
        };
        let start = Instant::now();
        let result = client.call(&request);
        let micros = start.elapsed().as_micros() as u64;
        let code = match result {
            Ok(_) => Code::Ok,
            Err(e) => e.code(),
        };
        samples.push(Sample { kind, code, micros });
    }
    samples
}

/// A gRPC client: requests back to back until the end of the run.
async fn client(
    work: Arc<Workload>,
    mut good: RewardClient,
    mut bad: Option<RewardClient>,
    seed: u64,
) -> Vec<Sample> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut samples = Vec::new();
    while Instant::now() < work.end && samples.len() < work.per_client {
        let kind = work.pick(&mut rng, bad.is_some());
        let call = work.call(kind, &mut rng);
        let client = match (kind, bad.as_mut()) {
            (Kind::WrongToken, Some(b)) => b,
            _ => &mut good,
        };
        let start = Instant::now();
        let result = client.call(call).await;
        let micros = start.elapsed().as_micros() as u64;
        let code = match result {
            Ok(pb::reward_reply::Result::Error(s)) => Code::from(s.code),
            Ok(_) => Code::Ok,
            Err(e) => e.code(),
        };
        samples.push(Sample { kind, code, micros });
    }
    samples
}

/// `VmRSS` and `VmHWM` of process `pid`, KiB.
fn memory_kib(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
            .unwrap_or(0)
    };
    (field("VmRSS:"), field("VmHWM:"))
}

fn mib(kib: u64) -> f64 {
    kib as f64 / 1024.0
}

/// Latency figures of `samples`, µs.
fn latency(samples: &[&Sample]) -> serde_json::Value {
    if samples.is_empty() {
        return serde_json::json!(null);
    }
    let mut t: Vec<Duration> = samples
        .iter()
        .map(|s| Duration::from_micros(s.micros))
        .collect();
    t.sort();
    serde_json::json!({
        "p50_us": percentile(&t, 0.50).as_micros() as u64,
        "p99_us": percentile(&t, 0.99).as_micros() as u64,
        "max_us": t[t.len() - 1].as_micros() as u64,
    })
}

/// The reward server under test: a child process, stopped (SIGTERM, then killed) on drop.
struct Server {
    child: std::process::Child,
    grpc: String,
}

impl Server {
    /// Starts `reward-server` on `dataset` with `rule`, serving `scene` (preloaded) on
    /// 127.0.0.1:0 and `shm://shm_name`, requiring `token`; returns once it listens.
    fn start(
        dataset: &std::path::Path,
        scene: &str,
        rule: RewardRule,
        shm_name: &str,
        token: &str,
        max_message_bytes: usize,
    ) -> anyhow::Result<Self> {
        use std::io::BufRead;
        let mut child = std::process::Command::new(sibling("reward-server")?)
            .arg("--dataset")
            .arg(dataset)
            .args([
                "--listen",
                "127.0.0.1:0",
                "--listen",
                &format!("shm://{shm_name}"),
            ])
            .args(["--rule", &rule.to_string(), "--preload", scene])
            .args(["--max-message-bytes", &max_message_bytes.to_string()])
            .env("FOUNDOBJ_TOKEN", token)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::inherit())
            .spawn()
            .context("starting reward-server")?;
        let stdout = child.stdout.take().context("reward-server's stdout")?;
        let mut server = Server {
            child,
            grpc: String::new(),
        };
        for line in std::io::BufReader::new(stdout).lines() {
            let line = line?;
            if let Some(addr) = line.strip_prefix("listening grpc://") {
                server.grpc = format!("http://{addr}");
            }
            if line.starts_with("listening shm://") {
                break;
            }
        }
        if server.grpc.is_empty() {
            bail!("reward-server exited before it listened (see its log above)");
        }
        Ok(server)
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let pid = nix::unistd::Pid::from_raw(self.child.id() as i32);
        let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The load's clients: `--grpc-clients` over gRPC (each with a second connection that sends
/// a wrong token) and `--shm-clients` over shared memory.
async fn connect_clients(
    args: &LoadArgs,
    grpc: &str,
    shm_name: &str,
    token: &Token,
) -> anyhow::Result<Vec<(RewardClient, Option<RewardClient>, &'static str)>> {
    let timeout = Duration::from_secs(30);
    let max = args.max_message_bytes * 4;
    let right = ClientSecurity::new(Some(token.clone()), None);
    let wrong = ClientSecurity::new(
        Some(Token::parse("load-wrong-token-0000000000", "bench load")?),
        None,
    );
    let mut clients = Vec::new();
    for _ in 0..args.grpc_clients {
        clients.push((
            RewardClient::connect(grpc, timeout, max, &right).await?,
            Some(RewardClient::connect(grpc, timeout, max, &wrong).await?),
            "grpc",
        ));
    }
    for _ in 0..args.shm_clients {
        let address = format!("shm://{shm_name}");
        clients.push((
            RewardClient::connect(&address, timeout, max, &right).await?,
            None,
            "shm",
        ));
    }
    Ok(clients)
}

/// Runs the load test.
pub fn run(args: LoadArgs) -> anyhow::Result<()> {
    if args.grpc_clients + args.shm_clients == 0 || args.duration_s <= 0.0 {
        bail!("--duration-s must be > 0 and there must be at least one client");
    }
    if !(0.0..=100.0).contains(&args.invalid_percent) {
        bail!("--invalid-percent must be within 0..100");
    }
    let rule: RewardRule = args
        .rule
        .parse()
        .map_err(|e| anyhow::anyhow!("--rule: {e}"))?;
    let ds = Dataset::open(&args.dataset)?;
    let scene_id = scene_or_first(&ds, args.scene.as_deref())?;
    let scene = ds.load_scene(&scene_id)?;
    let num_superpoints = scene.num_superpoints() as u32;
    let candidates = draw_candidates(&scene, 4096, 4, args.seed);

    let token_text = format!(
        "load-{:016x}{:016x}",
        rand::rng().random::<u64>(),
        rand::rng().random::<u64>()
    );
    let token = Token::parse(&token_text, "bench load")?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let shm_name = format!("foundobj-load-{}", std::process::id());
    let server = Server::start(
        &args.dataset,
        &scene_id,
        rule,
        &shm_name,
        &token_text,
        args.max_message_bytes,
    )?;
    let pid = server.pid();
    let report = runtime.block_on(async {
        let grpc = server.grpc.clone();
        let clients = connect_clients(&args, &grpc, &shm_name, &token).await?;
        // The unloaded phases: one shared-memory client, then all of them, with no gRPC load.
        let shm: Vec<Arc<Mutex<ShmClient>>> = clients
            .iter()
            .filter_map(|(c, _, _)| match c {
                RewardClient::Shm(s) => Some(s.clone()),
                RewardClient::Grpc(_) => None,
            })
            .collect();
        let alone = |n: usize| {
            let work = Arc::new(Workload {
                scene: scene_id.clone(),
                num_superpoints,
                candidates: candidates.clone(),
                invalid: args.invalid_percent / 100.0,
                oversized_len: args.max_message_bytes + 1024,
                end: Instant::now() + Duration::from_secs_f64(args.unloaded_s),
                per_client: usize::MAX,
            });
            let threads: Vec<_> = shm
                .iter()
                .take(n)
                .enumerate()
                .map(|(i, c)| {
                    let (work, c) = (work.clone(), c.clone());
                    let seed = args.seed.wrapping_mul(1000).wrapping_add(500 + i as u64);
                    std::thread::spawn(move || shm_client(work, c, seed))
                })
                .collect();
            let samples: Vec<Sample> = threads
                .into_iter()
                .flat_map(|t| t.join().unwrap_or_default())
                .collect();
            let valid: Vec<&Sample> = samples.iter().filter(|s| s.kind.valid()).collect();
            latency(&valid)
        };
        let unloaded = if args.unloaded_s > 0.0 && !shm.is_empty() {
            serde_json::json!({ "one_client": alone(1), "all_clients": alone(shm.len()) })
        } else {
            serde_json::json!(null)
        };
        let (rss_before, _) = memory_kib(pid);
        let start = Instant::now();
        let duration = Duration::from_secs_f64(args.duration_s);
        let work = Arc::new(Workload {
            scene: scene_id.clone(),
            num_superpoints,
            candidates,
            invalid: args.invalid_percent / 100.0,
            oversized_len: args.max_message_bytes + 1024,
            end: start + duration,
            per_client: match args.max_requests {
                0 => usize::MAX,
                n => n.div_ceil(args.grpc_clients + args.shm_clients),
            },
        });
        // Resident memory four times a second.
        let rss_samples: Arc<Mutex<Vec<(f64, u64)>>> = Arc::default();
        let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let sampler = {
            let rss_samples = rss_samples.clone();
            let done = done.clone();
            tokio::spawn(async move {
                while !done.load(std::sync::atomic::Ordering::Acquire) {
                    let (rss, _) = memory_kib(pid);
                    rss_samples
                        .lock()
                        .unwrap_or_else(|e| e.into_inner())
                        .push((start.elapsed().as_secs_f64(), rss));
                    tokio::time::sleep(Duration::from_millis(250)).await;
                }
            })
        };
        let mut tasks = Vec::new();
        let mut threads = Vec::new();
        for (i, (good, bad, transport)) in clients.into_iter().enumerate() {
            let work = work.clone();
            let seed = args.seed.wrapping_mul(1000).wrapping_add(i as u64);
            match good {
                RewardClient::Shm(shm) => {
                    threads.push(std::thread::spawn(move || shm_client(work, shm, seed)));
                }
                good => tasks.push(tokio::spawn(async move {
                    (transport, client(work, good, bad, seed).await)
                })),
            }
        }
        let mut by_transport: BTreeMap<&str, Vec<Sample>> = BTreeMap::new();
        for t in tasks {
            let (transport, samples) = t.await?;
            by_transport.entry(transport).or_default().extend(samples);
        }
        for t in threads {
            let samples = tokio::task::spawn_blocking(move || t.join())
                .await?
                .map_err(|_| anyhow::anyhow!("a shared-memory client panicked"))?;
            by_transport.entry("shm").or_default().extend(samples);
        }
        let wall = start.elapsed().as_secs_f64();
        done.store(true, std::sync::atomic::Ordering::Release);
        sampler.await?;
        let (rss_end, hwm) = memory_kib(pid);
        let rss = rss_samples
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        let mut report = summarise(&args, &by_transport, wall, rss_before, rss_end, hwm, &rss);
        report["shm_unloaded"] = unloaded;
        anyhow::Ok(report)
    })?;
    drop(server);
    let ok = report["ok"].as_bool().unwrap_or(false);
    if args.json {
        println!("{report}");
    } else {
        print_tables(&report);
    }
    if !ok {
        bail!(
            "the load test failed: {} valid requests failed, {} invalid ones got another status \
             than their kind's, resident memory grew {:.1} MiB in the second half (limit {} MiB)",
            report["valid_failed"],
            report["unexpected_status"],
            report["rss_mib"]["second_half_growth"]
                .as_f64()
                .unwrap_or(0.0),
            args.max_rss_growth_mib
        );
    }
    Ok(())
}

fn summarise(
    args: &LoadArgs,
    by_transport: &BTreeMap<&str, Vec<Sample>>,
    wall: f64,
    rss_before: u64,
    rss_end: u64,
    hwm: u64,
    rss: &[(f64, u64)],
) -> serde_json::Value {
    let mut transports = serde_json::Map::new();
    let mut kinds: BTreeMap<Kind, (u64, u64, BTreeMap<String, u64>)> = BTreeMap::new();
    let mut errors_by_code: BTreeMap<String, u64> = BTreeMap::new();
    let (mut valid_failed, mut unexpected, mut total) = (0u64, 0u64, 0u64);
    for (transport, samples) in by_transport {
        let valid: Vec<&Sample> = samples.iter().filter(|s| s.kind.valid()).collect();
        let invalid: Vec<&Sample> = samples.iter().filter(|s| !s.kind.valid()).collect();
        let failed = valid.iter().filter(|s| s.code != Code::Ok).count();
        transports.insert(
            transport.to_string(),
            serde_json::json!({
                "requests": samples.len(),
                "valid": valid.len(),
                "valid_failed": failed,
                "valid_latency": latency(&valid),
                "invalid": invalid.len(),
                "invalid_latency": latency(&invalid),
            }),
        );
        for s in samples {
            total += 1;
            let entry = kinds.entry(s.kind).or_default();
            entry.0 += 1;
            if s.code == s.kind.expected() {
                entry.1 += 1;
            } else {
                *entry.2.entry(format!("{:?}", s.code)).or_default() += 1;
                if s.kind.valid() {
                    valid_failed += 1;
                } else {
                    unexpected += 1;
                }
            }
            if s.code != Code::Ok {
                *errors_by_code.entry(format!("{:?}", s.code)).or_default() += 1;
            }
        }
    }
    let kinds: serde_json::Map<String, serde_json::Value> = kinds
        .into_iter()
        .map(|(k, (count, as_expected, other))| {
            (
                k.name().to_string(),
                serde_json::json!({
                    "expected": format!("{:?}", k.expected()),
                    "count": count,
                    "as_expected": as_expected,
                    "other": other,
                }),
            )
        })
        .collect();
    let half = wall / 2.0;
    let max_in = |keep: &dyn Fn(f64) -> bool| {
        rss.iter()
            .filter(|(t, _)| keep(*t))
            .map(|&(_, r)| r)
            .max()
            .unwrap_or(0)
    };
    let first = max_in(&|t| t < half);
    let second = max_in(&|t| t >= half);
    let growth = mib(second.saturating_sub(first));
    let ok = valid_failed == 0 && unexpected == 0 && growth <= args.max_rss_growth_mib;
    serde_json::json!({
        "duration_s": wall,
        "grpc_clients": args.grpc_clients,
        "shm_clients": args.shm_clients,
        "invalid_percent": args.invalid_percent,
        "rule": args.rule,
        "requests": total,
        "requests_per_s": total as f64 / wall,
        "transports": transports,
        "kinds": kinds,
        "errors_by_code": errors_by_code,
        "valid_failed": valid_failed,
        "unexpected_status": unexpected,
        "rss_mib": {
            "before_load": mib(rss_before),
            "first_half_max": mib(first),
            "second_half_max": mib(second),
            "second_half_growth": growth,
            "end": mib(rss_end),
            "peak": mib(hwm),
        },
        "ok": ok,
    })
}

fn print_tables(r: &serde_json::Value) {
    println!(
        "{} requests in {:.1} s ({:.0}/s), {} gRPC + {} shm clients, {}% invalid, rule {}",
        r["requests"],
        r["duration_s"].as_f64().unwrap_or(0.0),
        r["requests_per_s"].as_f64().unwrap_or(0.0),
        r["grpc_clients"],
        r["shm_clients"],
        r["invalid_percent"],
        r["rule"].as_str().unwrap_or("")
    );
    println!("transport  requests  valid  failed  p50_us  p99_us  max_us  invalid  inv_p50_us");
    if let Some(t) = r["transports"].as_object() {
        for (name, v) in t {
            let l = &v["valid_latency"];
            println!(
                "{name:<9}  {:>8}  {:>5}  {:>6}  {:>6}  {:>6}  {:>6}  {:>7}  {:>10}",
                v["requests"],
                v["valid"],
                v["valid_failed"],
                l["p50_us"],
                l["p99_us"],
                l["max_us"],
                v["invalid"],
                v["invalid_latency"]["p50_us"]
            );
        }
    }
    let p99 = |v: &serde_json::Value| v["p99_us"].as_f64();
    if let (Some(one), Some(all), Some(loaded)) = (
        p99(&r["shm_unloaded"]["one_client"]),
        p99(&r["shm_unloaded"]["all_clients"]),
        p99(&r["transports"]["shm"]["valid_latency"]),
    ) {
        println!(
            "shm p99 unloaded: {one:.0} µs (1 client alone), {all:.0} µs ({} clients alone); \
             under the load {loaded:.0} µs = {:.1}× and {:.1}×",
            r["shm_clients"],
            loaded / one.max(1.0),
            loaded / all.max(1.0)
        );
    }
    println!("kind                     expected          count  as_expected  other");
    if let Some(k) = r["kinds"].as_object() {
        for (name, v) in k {
            println!(
                "{name:<23}  {:<16}  {:>5}  {:>11}  {}",
                v["expected"].as_str().unwrap_or(""),
                v["count"],
                v["as_expected"],
                v["other"]
            );
        }
    }
    let m = &r["rss_mib"];
    println!(
        "RSS MiB: before {:.1}, first-half max {:.1}, second-half max {:.1}, end {:.1}, peak {:.1}",
        m["before_load"].as_f64().unwrap_or(0.0),
        m["first_half_max"].as_f64().unwrap_or(0.0),
        m["second_half_max"].as_f64().unwrap_or(0.0),
        m["end"].as_f64().unwrap_or(0.0),
        m["peak"].as_f64().unwrap_or(0.0)
    );
}
