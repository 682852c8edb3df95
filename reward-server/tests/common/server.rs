//! Starts a real reward server (gRPC on 127.0.0.1:0 and an iceoryx2 service) in the test.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use foundobj_core::dataset::Dataset;
use foundobj_reward_client::client::RewardClient;
use foundobj_scoring::{ScoringConfig, ScoringCore};
use reward_server::batching::BatchConfig;
use reward_server::handler::{Limits, RewardHandler};
use reward_server::metrics::Metrics;
use reward_server::server::{Listen, RunningServer, ServerOptions};

/// A running server and how to reach it.
pub struct TestServer {
    pub server: RunningServer,
    pub grpc: String,
    pub shm: String,
}

/// A unique shm name for this process and `tag`.
pub fn shm_name(tag: &str) -> String {
    format!("fotest-{}-{tag}", std::process::id())
}

pub async fn start(
    tag: &str,
    config: ScoringConfig,
    dataset: Option<Dataset>,
    limits: Limits,
    snapshot: Option<&Path>,
) -> TestServer {
    let core = ScoringCore::new(config).unwrap();
    start_core(tag, core, dataset, limits, BatchConfig::default(), snapshot).await
}

pub async fn start_core(
    tag: &str,
    core: ScoringCore,
    dataset: Option<Dataset>,
    limits: Limits,
    batch: BatchConfig,
    snapshot: Option<&Path>,
) -> TestServer {
    let handler = RewardHandler::new(
        Arc::new(core),
        dataset,
        batch,
        limits,
        Arc::new(Metrics::new().unwrap()),
    )
    .unwrap();
    serve(tag, handler, snapshot).await
}

/// Serves `handler` over gRPC on 127.0.0.1:0 and shared memory.
pub async fn serve(tag: &str, handler: RewardHandler, snapshot: Option<&Path>) -> TestServer {
    let handler = Arc::new(handler);
    let name = shm_name(tag);
    let server = RunningServer::start(
        handler,
        ServerOptions {
            listen: vec![
                Listen::Grpc("127.0.0.1:0".parse().unwrap()),
                Listen::Shm(name.clone()),
            ],
            metrics_addr: Some("127.0.0.1:0".parse().unwrap()),
            snapshot_path: snapshot.map(Path::to_path_buf),
            ..ServerOptions::default()
        },
    )
    .await
    .unwrap();
    let grpc = format!("http://{}", server.grpc_addrs()[0]);
    TestServer {
        server,
        grpc,
        shm: format!("shm://{name}"),
    }
}

pub async fn connect(address: &str) -> RewardClient {
    RewardClient::connect(
        address,
        Duration::from_secs(10),
        512 << 20,
        &Default::default(),
    )
    .await
    .unwrap()
}
