//! Scenes load on first use (issue 30): a fresh server without `--preload` answers Score,
//! GetBank and ResetBank on any scene of its dataset at once, keeps at most `max_loaded`
//! scenes (the least recently used one is unloaded, its bank kept and restored when the
//! scene comes back), and names malformed scene ids INVALID_ARGUMENT, unknown ones NOT_FOUND.

mod common;

use std::sync::Arc;

use foundobj_core::dataset::{Dataset, DatasetManifest};
use foundobj_scoring::{Candidate, ScoringConfig, ScoringCore};
use reward_server::batching::BatchConfig;
use reward_server::handler::{Limits, RewardHandler, SceneCache};
use reward_server::metrics::Metrics;

fn dataset(root: &std::path::Path) -> Dataset {
    let mut ds = Dataset::create(
        root,
        DatasetManifest {
            name: "autoload".into(),
            feature_dim: common::DIM,
            provenance: "reward-server tests".into(),
            splits: Default::default(),
            without_features: Vec::new(),
            synth_generator: None,
        },
    )
    .unwrap();
    for name in ["a", "b", "c"] {
        ds.write_scene(&common::scene(name, true)).unwrap();
        ds.add_to_split("train", name);
    }
    ds.save_manifest().unwrap();
    ds
}

async fn server(tag: &str, ds: Dataset, cache: SceneCache) -> common::server::TestServer {
    let config = ScoringConfig {
        rule: foundobj_scoring::RewardRule::SemanticOnly,
        ..ScoringConfig::default()
    };
    let handler = RewardHandler::new(
        Arc::new(ScoringCore::new(config).unwrap()),
        Some(ds),
        BatchConfig::default(),
        Limits::default(),
        Arc::new(Metrics::new().unwrap()),
    )
    .unwrap()
    .with_scene_cache(cache);
    common::server::serve(tag, handler, None).await
}

fn candidates(scene: &str) -> Vec<Candidate> {
    common::windows()
        .into_iter()
        .map(|superpoints| Candidate {
            scene: scene.into(),
            superpoints,
        })
        .collect()
}

async fn loaded(c: &mut foundobj_reward_client::client::RewardClient) -> Vec<String> {
    let mut ids: Vec<String> = c
        .list_scenes()
        .await
        .unwrap()
        .loaded
        .into_iter()
        .map(|s| s.scene_id)
        .collect();
    ids.sort();
    ids
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scenes_load_on_first_use_and_the_least_recently_used_is_unloaded_with_its_bank_kept() {
    let dir = tempfile::tempdir().unwrap();
    let t = server(
        "autoload",
        dataset(dir.path()),
        SceneCache {
            autoload: true,
            max_loaded: 2,
        },
    )
    .await;
    for address in [t.grpc.clone(), t.shm.clone()] {
        let mut c = common::server::connect(&address).await;
        c.reset_bank(None).await.unwrap();
        assert!(c.list_scenes().await.unwrap().available.len() == 3);
        // Score on a scene nobody loaded: it loads, and its bank fills.
        let results = c.score(&candidates("a")).await.unwrap();
        assert_eq!(results.len(), common::windows().len());
        let bank_a = c.get_bank("a").await.unwrap();
        assert!(!bank_a.entries.is_empty(), "the bank of a holds masks");
        assert_eq!(bank_a.bank_capacity, 20);
        // GetBank and ResetBank load scenes too; a third scene unloads the oldest, a.
        c.get_bank("b").await.unwrap();
        assert_eq!(c.reset_bank(Some("c")).await.unwrap(), 1);
        assert_eq!(loaded(&mut c).await, ["b", "c"]);
        // a comes back with the bank it had (and b, now the oldest, goes).
        let again = c.get_bank("a").await.unwrap();
        assert_eq!(again.entries, bank_a.entries, "{address}");
        assert_eq!(again.threshold, bank_a.threshold);
        assert_eq!(loaded(&mut c).await, ["a", "c"]);
    }

    // Malformed ids are the caller's mistake; a well-formed unknown one is not found.
    let mut c = common::server::connect(&t.grpc).await;
    fn code<T>(r: reward_server::Result<T>) -> foundobj_reward_client::Error {
        r.map(|_| ()).unwrap_err()
    }
    let e = code(
        c.score(&[Candidate {
            scene: String::new(),
            superpoints: vec![1, 2, 3],
        }])
        .await,
    );
    assert!(
        matches!(&e, foundobj_reward_client::Error::InvalidArgument(m) if m.contains("candidate 0: scene_id is empty")),
        "{e:?}"
    );
    let e = code(c.get_bank("").await);
    assert!(
        matches!(e, foundobj_reward_client::Error::InvalidArgument(_)),
        "{e:?}"
    );
    let e = code(c.get_bank("../a").await);
    assert!(
        matches!(e, foundobj_reward_client::Error::InvalidArgument(_)),
        "{e:?}"
    );
    let e = code(c.get_bank("zzz").await);
    assert!(
        matches!(&e, foundobj_reward_client::Error::NotFound(m) if m.contains("not in the dataset")),
        "{e:?}"
    );
    t.server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_autoload_a_scene_must_be_loaded_first() {
    let dir = tempfile::tempdir().unwrap();
    let t = server(
        "no-autoload",
        dataset(dir.path()),
        SceneCache {
            autoload: false,
            max_loaded: 0,
        },
    )
    .await;
    let mut c = common::server::connect(&t.grpc).await;
    let e = c.get_bank("a").await.unwrap_err();
    assert!(
        matches!(&e, foundobj_reward_client::Error::NotFound(m) if m.contains("load it with LoadScene")),
        "{e:?}"
    );
    c.load_scene(foundobj_proto::v1::LoadSceneRequest {
        scene_id: "a".into(),
        ..Default::default()
    })
    .await
    .unwrap();
    c.get_bank("a").await.unwrap();
    t.server.shutdown().await.unwrap();
}
