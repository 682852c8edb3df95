//! Graceful shutdown writes the bank snapshot and releases the shared memory; the next server
//! restores the banks.

mod common;

use std::time::Duration;

use foundobj_proto::v1 as pb;
use foundobj_reward_client::shm::ShmClient;
use foundobj_scoring::{Candidate, RewardRule, ScoringConfig};
use reward_server::handler::Limits;

fn semantic() -> ScoringConfig {
    ScoringConfig {
        rule: RewardRule::SemanticOnly,
        ..Default::default()
    }
}

fn load() -> pb::LoadSceneRequest {
    pb::LoadSceneRequest {
        scene_id: "a".into(),
        inline: None,
        replace: false,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn banks_survive_a_restart_and_shared_memory_is_released() {
    let dir = tempfile::tempdir().unwrap();
    let snapshot = dir.path().join("banks.json");
    let data = dir.path().join("data");
    let t = common::server::start(
        "restart",
        semantic(),
        Some(common::dataset(&data)),
        Limits::default(),
        Some(&snapshot),
    )
    .await;
    let mut c = common::server::connect(&t.shm).await;
    c.load_scene(load()).await.unwrap();
    let candidates: Vec<Candidate> = (0..5)
        .map(|o| Candidate {
            scene: "a".into(),
            superpoints: common::object(o),
        })
        .collect();
    c.score(&candidates).await.unwrap();
    let before = c.get_bank("a").await.unwrap();
    assert_eq!(before.entries.len(), 5);
    let name = t.shm.trim_start_matches("shm://").to_string();
    drop(c);
    t.server.shutdown().await.unwrap();
    assert!(snapshot.is_file(), "the final snapshot is written");
    let gone =
        tokio::task::spawn_blocking(move || ShmClient::connect(&name, Duration::from_secs(1)))
            .await
            .unwrap();
    assert!(
        gone.is_err(),
        "the shared-memory service is gone after shutdown"
    );

    let ds = foundobj_core::dataset::Dataset::open(&data).unwrap();
    let t = common::server::start(
        "restart2",
        semantic(),
        Some(ds),
        Limits::default(),
        Some(&snapshot),
    )
    .await;
    let mut c = common::server::connect(&t.grpc).await;
    c.load_scene(load()).await.unwrap();
    assert_eq!(
        c.get_bank("a").await.unwrap(),
        before,
        "the bank is restored on load"
    );
    t.server.shutdown().await.unwrap();
}
