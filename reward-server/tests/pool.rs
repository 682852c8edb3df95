//! Two real reward servers behind one pool: scenes are routed by rendezvous hashing (the same
//! scene always to the same server, both servers used), an unreachable address is left out,
//! and a `dns://` address resolves to the servers behind a name.

mod common;

use std::time::Duration;

use foundobj_proto::v1 as pb;
use foundobj_reward_client::pool::RewardPool;
use foundobj_scoring::{Candidate, RewardRule, ScoringConfig};
use reward_server::handler::Limits;

fn semantic() -> ScoringConfig {
    ScoringConfig {
        rule: RewardRule::SemanticOnly,
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scenes_are_routed_to_one_server_each() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = common::dataset(tmp.path());
    let a = common::server::start(
        "pool-a",
        semantic(),
        Some(ds.clone()),
        Limits::default(),
        None,
    )
    .await;
    let b = common::server::start("pool-b", semantic(), Some(ds), Limits::default(), None).await;
    // A closed port: left out at connect time.
    let dead = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("http://{}", l.local_addr().unwrap())
    };
    let addresses = vec![a.grpc.clone(), b.grpc.clone(), dead];
    let pool = RewardPool::connect(
        &addresses,
        Duration::from_secs(5),
        64 << 20,
        &Default::default(),
    )
    .await
    .unwrap();
    let mut endpoints = pool.endpoints();
    endpoints.sort();
    let mut live = vec![a.grpc.clone(), b.grpc.clone()];
    live.sort();
    assert_eq!(endpoints, live);

    // Many scene ids spread over both servers, each always to the same one.
    let owners: Vec<String> = (0..64)
        .map(|i| pool.route(&format!("scene{i:04}_00")).unwrap().0)
        .collect();
    assert!(
        owners.contains(&a.grpc) && owners.contains(&b.grpc),
        "{owners:?}"
    );
    for (i, o) in owners.iter().enumerate() {
        assert_eq!(&pool.route(&format!("scene{i:04}_00")).unwrap().0, o);
    }

    // Scoring through the routed client: the scene is loaded and its bank grows on the
    // owning server only.
    let (owner, mut client) = pool.route("a").unwrap();
    client
        .load_scene(pb::LoadSceneRequest {
            scene_id: "a".into(),
            ..Default::default()
        })
        .await
        .unwrap();
    let candidates: Vec<Candidate> = common::windows()
        .into_iter()
        .map(|superpoints| Candidate {
            scene: "a".into(),
            superpoints,
        })
        .collect();
    let results = client.score(&candidates).await.unwrap();
    assert_eq!(results.len(), candidates.len());
    let other = if owner == a.grpc { &b.grpc } else { &a.grpc };
    let mut other = common::server::connect(other).await;
    // The other server loads a from its dataset when asked (autoload), with an empty bank.
    assert!(
        other.get_bank("a").await.unwrap().entries.is_empty(),
        "the other server's bank for a is empty"
    );
    assert!(!client.get_bank("a").await.unwrap().entries.is_empty());

    // dns://localhost:PORT resolves to the server on 127.0.0.1 (a ::1 address, if localhost
    // has one, is unreachable and left out).
    let port = a.grpc.rsplit(':').next().unwrap();
    let pool = RewardPool::connect(
        &[format!("dns://localhost:{port}")],
        Duration::from_secs(5),
        64 << 20,
        &Default::default(),
    )
    .await
    .unwrap();
    assert_eq!(pool.endpoints(), [format!("http://127.0.0.1:{port}")]);
    pool.refresh().await.unwrap();
    assert_eq!(pool.endpoints().len(), 1);

    // Nothing reachable at all: an error that says so.
    let closed = {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        format!("http://{}", l.local_addr().unwrap())
    };
    let err = RewardPool::connect(
        &[closed],
        Duration::from_secs(2),
        1 << 20,
        &Default::default(),
    )
    .await
    .unwrap_err();
    assert!(
        err.to_string().contains("no reward server answers"),
        "{err}"
    );
}
