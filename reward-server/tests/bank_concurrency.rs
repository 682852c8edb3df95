//! Many clients over both transports hammer one scene; the bank must end as the sequential
//! run leaves it (paper variant: the lowest-20 bank is order-independent).

mod common;

use foundobj_core::cutcost::CutCostConfig;
use foundobj_proto::v1 as pb;
use foundobj_scoring::{Candidate, RewardRule, ScoringConfig, ScoringCore};
use reward_server::handler::Limits;

fn config() -> ScoringConfig {
    ScoringConfig {
        rule: RewardRule::SemanticOnly,
        cut_cost: CutCostConfig::paper(),
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_clients_leave_the_sequential_bank() {
    let dir = tempfile::tempdir().unwrap();
    let ds = common::dataset(dir.path());
    let t = common::server::start("bank", config(), Some(ds), Limits::default(), None).await;
    let all: Vec<Candidate> = common::windows()
        .into_iter()
        .map(|superpoints| Candidate {
            scene: "a".into(),
            superpoints,
        })
        .collect();

    let sequential = ScoringCore::new(config()).unwrap();
    sequential
        .load_scene("a", common::scene("a", true))
        .unwrap();
    for c in &all {
        sequential.score(std::slice::from_ref(c)).remove(0).unwrap();
    }
    let expected = sequential.bank("a").unwrap();
    assert_eq!(expected.entries.len(), 20);

    let mut c = common::server::connect(&t.grpc).await;
    c.load_scene(pb::LoadSceneRequest {
        scene_id: "a".into(),
        inline: None,
        replace: false,
    })
    .await
    .unwrap();
    // 8 clients (4 per transport), each scoring every candidate 3 times in its own order,
    // in batches of 1 to 5.
    let mut tasks = Vec::new();
    for k in 0..8usize {
        let address = if k % 2 == 0 {
            t.grpc.clone()
        } else {
            t.shm.clone()
        };
        let mut order = all.clone();
        order.rotate_left(k * 9 % all.len());
        if k % 3 == 0 {
            order.reverse();
        }
        tasks.push(tokio::spawn(async move {
            let mut c = common::server::connect(&address).await;
            for round in 0..3 {
                for chunk in order.chunks(1 + (k + round) % 5) {
                    let r = c.score(chunk).await.unwrap();
                    assert_eq!(r.len(), chunk.len());
                }
            }
        }));
    }
    for t in tasks {
        t.await.unwrap();
    }
    let bank = c.get_bank("a").await.unwrap();
    let got: Vec<(Vec<u32>, f64)> = bank
        .entries
        .iter()
        .map(|e| (e.superpoints.clone(), e.cost))
        .collect();
    let want: Vec<(Vec<u32>, f64)> = expected
        .entries
        .iter()
        .map(|e| (e.region.clone(), e.cost))
        .collect();
    assert_eq!(got, want, "the bank equals the sequential result");
    t.server.shutdown().await.unwrap();
}
