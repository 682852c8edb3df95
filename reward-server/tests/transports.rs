//! A real server on 127.0.0.1:0 and a real iceoryx2 service: both transports give identical
//! results, every bad input is a precise error, and the server keeps serving.

mod common;

use foundobj_proto::v1 as pb;
use foundobj_reward_client::Error;
use foundobj_reward_client::convert::{f32_bytes, scene_data};
use foundobj_scoring::{Candidate, RewardRule, ScoringConfig};
use reward_server::handler::Limits;

fn semantic() -> ScoringConfig {
    ScoringConfig {
        rule: RewardRule::SemanticOnly,
        ..Default::default()
    }
}

fn cands(scene: &str, sets: &[Vec<u32>]) -> Vec<Candidate> {
    sets.iter()
        .map(|s| Candidate {
            scene: scene.into(),
            superpoints: s.clone(),
        })
        .collect()
}

fn load(id: &str) -> pb::LoadSceneRequest {
    pb::LoadSceneRequest {
        scene_id: id.into(),
        inline: None,
        replace: false,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn both_transports_give_identical_results_and_banks() {
    let dir = tempfile::tempdir().unwrap();
    let ds = common::dataset(dir.path());
    let t = common::server::start("same", semantic(), Some(ds), Limits::default(), None).await;
    let mut grpc = common::server::connect(&t.grpc).await;
    let mut shm = common::server::connect(&t.shm).await;

    let info = grpc.load_scene(load("a")).await.unwrap();
    assert_eq!(info.source, "dataset");
    assert_eq!(info.num_superpoints, common::FLOOR + 1);
    let listed = shm.list_scenes().await.unwrap();
    assert_eq!(listed.loaded.len(), 1);
    assert_eq!(listed.available, vec!["a".to_string(), "plain".to_string()]);

    let candidates = cands("a", &common::windows());
    let by_grpc = grpc.score(&candidates).await.unwrap();
    let bank_grpc = grpc.get_bank("a").await.unwrap();
    assert_eq!(bank_grpc.entries.len(), 20);
    assert_eq!(shm.reset_bank(Some("a")).await.unwrap(), 1);
    assert!(grpc.get_bank("a").await.unwrap().entries.is_empty());
    let by_shm = shm.score(&candidates).await.unwrap();
    let bank_shm = shm.get_bank("a").await.unwrap();
    assert_eq!(
        by_grpc, by_shm,
        "identical results over gRPC and shared memory"
    );
    assert_eq!(bank_grpc, bank_shm);
    assert_eq!(by_grpc.len(), candidates.len());
    assert!(by_grpc.iter().any(|r| r.success) && by_grpc.iter().any(|r| !r.success));

    // The same results as the in-process core.
    let core = foundobj_scoring::ScoringCore::new(semantic()).unwrap();
    core.load_scene("a", common::scene("a", true)).unwrap();
    let direct: Vec<_> = core
        .score(&candidates)
        .into_iter()
        .map(Result::unwrap)
        .collect();
    assert_eq!(direct, by_shm);

    // Metrics saw both transports.
    let metrics = reqwest_free_get(t.server.metrics_addr().unwrap()).await;
    assert!(
        metrics
            .contains("reward_requests_total{code=\"Ok\",method=\"Score\",transport=\"grpc\"} 1"),
        "{metrics}"
    );
    assert!(
        metrics.contains("reward_candidates_total{transport=\"shm\"} 75"),
        "{metrics}"
    );
    assert!(
        metrics.contains("reward_bank_entries{scene=\"a\"} 20"),
        "{metrics}"
    );
    t.server.shutdown().await.unwrap();
}

/// GET /metrics over a plain TCP socket (HTTP/1.1, connection close).
async fn reqwest_free_get(addr: std::net::SocketAddr) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    s.write_all(b"GET /metrics HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).await.unwrap();
    assert!(out.starts_with("HTTP/1.1 200"), "{out}");
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_input_is_a_precise_error_on_both_transports_and_the_server_keeps_serving() {
    let dir = tempfile::tempdir().unwrap();
    let ds = common::dataset(dir.path());
    let limits = Limits {
        max_message_bytes: 4 << 20,
        max_candidates_per_request: 100,
    };
    let t = common::server::start("errors", semantic(), Some(ds), limits, None).await;
    for address in [t.grpc.clone(), t.shm.clone()] {
        let mut c = common::server::connect(&address).await;
        c.load_scene(load("a")).await.unwrap();
        c.load_scene(load("plain")).await.unwrap();
        let invalid = |e: Error, needle: &str| {
            assert_eq!(e.code(), tonic::Code::InvalidArgument, "{address}: {e}");
            assert!(
                e.to_string().contains(needle),
                "{address}: `{e}` should name {needle:?}"
            );
        };
        let e = c
            .score(&cands("nowhere", &[vec![1, 2, 3]]))
            .await
            .unwrap_err();
        assert_eq!(e.code(), tonic::Code::NotFound, "{address}: {e}");
        assert!(e.to_string().contains("nowhere"), "{e}");
        let e = c.load_scene(load("nowhere")).await.unwrap_err();
        assert_eq!(e.code(), tonic::Code::NotFound, "{address}: {e}");
        invalid(
            c.score(&cands("a", &[vec![]])).await.unwrap_err(),
            "no superpoints",
        );
        invalid(
            c.score(&cands("a", &[vec![1, 2, 3], vec![4, 4, 5]]))
                .await
                .unwrap_err(),
            "candidate 1: superpoint id 4 appears more than once",
        );
        invalid(
            c.score(&cands("a", &[vec![1, 77]])).await.unwrap_err(),
            "superpoint id 77 is out of range 0..41",
        );
        invalid(
            c.score(&cands("plain", &[vec![1, 2, 3]]))
                .await
                .unwrap_err(),
            "no semantic features",
        );
        invalid(
            c.score(&cands("a", &vec![vec![1, 2, 3]; 101]))
                .await
                .unwrap_err(),
            "101 candidates exceed the limit of 100",
        );

        let mut nan = common::scene("up", true);
        nan.xyz[17][1] = f32::NAN;
        let e = c
            .load_scene(pb::LoadSceneRequest {
                scene_id: "up".into(),
                inline: Some(scene_data(&nan)),
                replace: true,
            })
            .await
            .unwrap_err();
        invalid(e, "point 17 has a non-finite coordinate");

        let mut data = scene_data(&common::scene("up", true));
        data.feature_dim = 8;
        data.features = f32_bytes(vec![0.5; 41 * 8]).into();
        let e = c
            .load_scene(pb::LoadSceneRequest {
                scene_id: "up".into(),
                inline: Some(data),
                replace: true,
            })
            .await
            .unwrap_err();
        invalid(
            e,
            "feature dimension mismatch: 8, the server's dataset uses 16",
        );

        let mut data = scene_data(&common::scene("up", true));
        data.features = f32_bytes(vec![0.5; 41 * 16 - 3]).into();
        let e = c
            .load_scene(pb::LoadSceneRequest {
                scene_id: "up".into(),
                inline: Some(data),
                replace: true,
            })
            .await
            .unwrap_err();
        invalid(e, "feature dimension mismatch");

        // 5 MiB of padding in one request: over the 4 MiB limit.
        let big = vec![Candidate {
            scene: "a".repeat(5 << 20),
            superpoints: vec![1, 2, 3],
        }];
        invalid(
            c.score(&big).await.unwrap_err(),
            "exceeds the limit of 4194304 bytes",
        );

        // Still serving, and the errors left the bank alone.
        let ok = c.score(&cands("a", &[common::object(1)])).await.unwrap();
        assert!(ok[0].success, "{address}");
        let bank = c.get_bank("a").await.unwrap();
        assert_eq!(bank.entries.len(), 1, "{address}");
        c.reset_bank(None).await.unwrap();
    }
    // A valid inline upload works (and computes the adjacency when it is left out).
    let mut c = common::server::connect(&t.grpc).await;
    let mut data = scene_data(&common::scene("up", true));
    data.adj_offset = Default::default();
    data.adj_id = Default::default();
    let info = c
        .load_scene(pb::LoadSceneRequest {
            scene_id: "up".into(),
            inline: Some(data),
            replace: true,
        })
        .await
        .unwrap();
    assert_eq!(info.source, "inline");
    assert!(info.num_edges > 0, "adjacency computed from the points");
    t.server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn health_and_reflection_answer_for_grpcurl() {
    use tonic_health::pb::health_check_response::ServingStatus;
    use tonic_health::pb::{HealthCheckRequest, health_client::HealthClient};
    use tonic_reflection::pb::v1::ServerReflectionRequest;
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
    use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;

    let t = common::server::start("meta", semantic(), None, Limits::default(), None).await;
    let channel = tonic::transport::Endpoint::from_shared(t.grpc.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let status = HealthClient::new(channel.clone())
        .check(HealthCheckRequest {
            service: "foundobj.v1.RewardService".into(),
        })
        .await
        .unwrap()
        .into_inner()
        .status();
    assert_eq!(status, ServingStatus::Serving);

    let request = ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    };
    let mut stream = ServerReflectionClient::new(channel)
        .server_reflection_info(tokio_stream::iter(vec![request]))
        .await
        .unwrap()
        .into_inner();
    let reply = stream.message().await.unwrap().unwrap();
    let Some(MessageResponse::ListServicesResponse(list)) = reply.message_response else {
        panic!("unexpected reflection answer {reply:?}");
    };
    let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
    assert!(
        names.contains(&"foundobj.v1.RewardService".to_string()),
        "{names:?}"
    );
    assert!(
        names.contains(&"grpc.health.v1.Health".to_string()),
        "{names:?}"
    );
    // Only what this server serves: the package's other service is not listed.
    assert!(
        !names.contains(&"foundobj.v1.LearnerService".to_string()),
        "{names:?}"
    );
    // The same over v1alpha, which grpcio-reflection's descriptor database and older grpcurl
    // builds speak: the services are listed and RewardService resolves to its file.
    {
        use tonic_reflection::pb::v1alpha::ServerReflectionRequest;
        use tonic_reflection::pb::v1alpha::server_reflection_client::ServerReflectionClient;
        use tonic_reflection::pb::v1alpha::server_reflection_request::MessageRequest;
        use tonic_reflection::pb::v1alpha::server_reflection_response::MessageResponse;
        let requests = vec![
            ServerReflectionRequest {
                host: String::new(),
                message_request: Some(MessageRequest::ListServices(String::new())),
            },
            ServerReflectionRequest {
                host: String::new(),
                message_request: Some(MessageRequest::FileContainingSymbol(
                    "foundobj.v1.RewardService".into(),
                )),
            },
        ];
        let channel = tonic::transport::Endpoint::from_shared(t.grpc.clone())
            .unwrap()
            .connect()
            .await
            .unwrap();
        let mut stream = ServerReflectionClient::new(channel)
            .server_reflection_info(tokio_stream::iter(requests))
            .await
            .unwrap()
            .into_inner();
        let reply = stream.message().await.unwrap().unwrap();
        let Some(MessageResponse::ListServicesResponse(list)) = reply.message_response else {
            panic!("unexpected v1alpha reflection answer {reply:?}");
        };
        let names: Vec<String> = list.service.into_iter().map(|s| s.name).collect();
        assert!(
            names.contains(&"foundobj.v1.RewardService".to_string()),
            "{names:?}"
        );
        let reply = stream.message().await.unwrap().unwrap();
        let Some(MessageResponse::FileDescriptorResponse(files)) = reply.message_response else {
            panic!("RewardService does not resolve over v1alpha: {reply:?}");
        };
        use prost::Message;
        let described = files.file_descriptor_proto.iter().any(|bytes| {
            prost_types::FileDescriptorProto::decode(bytes.as_slice())
                .is_ok_and(|f| f.service.iter().any(|s| s.name() == "RewardService"))
        });
        assert!(described, "no file describes RewardService");
    }
    // Without a dataset, LoadScene by id is a precondition failure that says what to do.
    let mut c = common::server::connect(&t.grpc).await;
    let e = c.load_scene(load("a")).await.unwrap_err();
    assert_eq!(e.code(), tonic::Code::FailedPrecondition, "{e}");
    assert!(e.to_string().contains("upload the scene inline"), "{e}");
    t.server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shm_errors_name_the_reward_server() {
    use foundobj_reward_client::shm::{SERVICE, ShmClient};
    use foundobj_shm::{BoxReply, ShmConfig, ShmHandler, ShmServer};
    use prost::Message;
    use std::time::Duration;

    // Bytes that are no RewardRequest: answered with InvalidArgument, and serving goes on.
    let t = common::server::start("malformed", semantic(), None, Limits::default(), None).await;
    let name = t.shm.trim_start_matches("shm://").to_string();
    let (reply, listed) = tokio::task::spawn_blocking(move || {
        let raw = foundobj_shm::ShmClient::connect(&name, SERVICE).unwrap();
        let reply = raw
            .call(&[0xff, 0xff, 0xff], Duration::from_secs(10))
            .unwrap();
        let client = ShmClient::connect(&name, Duration::from_secs(10)).unwrap();
        let list = pb::RewardRequest {
            call: Some(pb::reward_request::Call::ListScenes(Default::default())),
        };
        (reply, client.call(&list))
    })
    .await
    .unwrap();
    let Some(pb::reward_reply::Result::Error(status)) =
        pb::RewardReply::decode(reply.as_slice()).unwrap().result
    else {
        panic!("a malformed request gets an error reply");
    };
    assert_eq!(status.code, tonic::Code::InvalidArgument as i32);
    assert!(
        status.message.contains("malformed request (3 bytes)"),
        "{status:?}"
    );
    assert!(listed.is_ok(), "{listed:?}");
    t.server.shutdown().await.unwrap();

    let missing = common::server::shm_name("missing");
    let e = ShmClient::connect(&missing, Duration::from_secs(1)).unwrap_err();
    assert_eq!(e.code(), tonic::Code::Unavailable, "{e}");
    assert!(
        e.to_string()
            .contains(&format!("no reward server at shm://{missing}")),
        "{e}"
    );

    // A server that never answers in time: the timeout is Unavailable, naming the wait.
    struct Silent;
    impl ShmHandler for Silent {
        fn handle(&self, _: Vec<u8>) -> BoxReply {
            Box::pin(async {
                tokio::time::sleep(Duration::from_secs(2)).await;
                Vec::new()
            })
        }
    }
    let name = common::server::shm_name("silent");
    let runtime = tokio::runtime::Handle::current();
    let e = tokio::task::spawn_blocking(move || {
        let server = ShmServer::start(
            &name,
            SERVICE,
            std::sync::Arc::new(Silent),
            runtime,
            ShmConfig::default(),
        )
        .unwrap();
        let client = ShmClient::connect(&name, Duration::from_millis(50)).unwrap();
        let e = client.call(&pb::RewardRequest::default()).unwrap_err();
        server.stop(Duration::ZERO).unwrap();
        e
    })
    .await
    .unwrap();
    assert_eq!(e.code(), tonic::Code::Unavailable, "{e}");
    assert_eq!(
        e.to_string(),
        "no answer from the reward server within 50ms"
    );
}
