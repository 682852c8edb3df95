//! Security of the gRPC transport on real servers (127.0.0.1:0): the shared token, health
//! without it, the refusal of an unauthenticated non-loopback bind, TLS with a certificate
//! made here, the request rate limit, and LoadScene ids that try to name other files.

mod common;

use std::sync::Arc;
use std::time::Duration;

use foundobj_core::dataset::Dataset;
use foundobj_proto::v1 as pb;
use foundobj_reward_client::Error;
use foundobj_reward_client::client::RewardClient;
use foundobj_scoring::{RewardRule, ScoringConfig, ScoringCore};
use foundobj_security::testing::TestCertificates;
use foundobj_security::{ClientSecurity, ServerSecurity, Token};
use reward_server::batching::BatchConfig;
use reward_server::handler::{Limits, RewardHandler};
use reward_server::metrics::Metrics;
use reward_server::server::{Listen, RunningServer, ServerOptions};

const TOKEN: &str = "test-token-0123456789abcdef";

fn token(text: &str) -> Token {
    Token::parse(text, "test").unwrap()
}

async fn start(
    listen: &str,
    security: ServerSecurity,
    dataset: Option<Dataset>,
) -> Result<RunningServer, Error> {
    let core = ScoringCore::new(ScoringConfig {
        rule: RewardRule::SemanticOnly,
        ..Default::default()
    })
    .unwrap();
    let handler = Arc::new(
        RewardHandler::new(
            Arc::new(core),
            dataset,
            BatchConfig::default(),
            Limits::default(),
            Arc::new(Metrics::new().unwrap()),
        )
        .unwrap(),
    );
    RunningServer::start(
        handler,
        ServerOptions {
            listen: vec![Listen::Grpc(listen.parse().unwrap())],
            security,
            ..ServerOptions::default()
        },
    )
    .await
}

async fn connect(address: &str, security: &ClientSecurity) -> RewardClient {
    RewardClient::connect(address, Duration::from_secs(10), 64 << 20, security)
        .await
        .unwrap()
}

fn with_token(text: &str) -> ClientSecurity {
    ClientSecurity::new(Some(token(text)), None)
}

/// The health of RewardService, as the Kubernetes probes ask for it (no token).
async fn health(address: &str) -> i32 {
    use tonic_health::pb::HealthCheckRequest;
    use tonic_health::pb::health_client::HealthClient;
    let channel = tonic::transport::Endpoint::from_shared(address.to_string())
        .unwrap()
        .connect()
        .await
        .unwrap();
    HealthClient::new(channel)
        .check(HealthCheckRequest {
            service: "foundobj.v1.RewardService".into(),
        })
        .await
        .unwrap()
        .into_inner()
        .status
}

fn unauthenticated(e: Error, needle: &str) {
    match e {
        Error::Unauthenticated(m) => assert!(m.contains(needle), "{m:?} lacks {needle:?}"),
        other => panic!("expected UNAUTHENTICATED, got {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_token_is_required_and_checked_and_health_needs_none() {
    let security = ServerSecurity::new(Some(token(TOKEN)), None, 0.0, 0);
    let server = start("127.0.0.1:0", security, None).await.unwrap();
    let address = format!("http://{}", server.grpc_addrs()[0]);

    let mut none = connect(&address, &ClientSecurity::default()).await;
    unauthenticated(
        none.list_scenes().await.unwrap_err(),
        "authorization: Bearer <token>",
    );
    let mut wrong = connect(&address, &with_token("test-token-0123456789abcdeX")).await;
    unauthenticated(wrong.list_scenes().await.unwrap_err(), "invalid token");
    unauthenticated(wrong.score(&[]).await.unwrap_err(), "invalid token");
    let mut right = connect(&address, &with_token(TOKEN)).await;
    let listed = right.list_scenes().await.unwrap();
    assert!(listed.loaded.is_empty());
    let info = right
        .load_scene(pb::LoadSceneRequest {
            scene_id: "up".into(),
            inline: Some(foundobj_reward_client::convert::scene_data(&common::scene(
                "up", true,
            ))),
            replace: false,
        })
        .await
        .unwrap();
    assert_eq!(info.source, "inline");

    // Probes carry no token.
    use tonic_health::pb::health_check_response::ServingStatus;
    assert_eq!(health(&address).await, ServingStatus::Serving as i32);

    // Reflection needs the token too.
    let reflect = |security: ClientSecurity| {
        let address = address.clone();
        async move {
            use tonic_reflection::pb::v1::ServerReflectionRequest;
            use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
            use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
            let channel = security
                .endpoint(&address)
                .unwrap()
                .connect()
                .await
                .unwrap();
            let request = ServerReflectionRequest {
                host: String::new(),
                message_request: Some(MessageRequest::ListServices(String::new())),
            };
            let mut stream = ServerReflectionClient::new(security.wrap(channel))
                .server_reflection_info(tokio_stream::iter(vec![request]))
                .await?
                .into_inner();
            stream.message().await.map(|m| m.is_some())
        }
    };
    let e = reflect(ClientSecurity::default()).await.unwrap_err();
    assert_eq!(e.code(), tonic::Code::Unauthenticated, "{e:?}");
    assert!(reflect(with_token(TOKEN)).await.unwrap());
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_non_loopback_bind_without_a_token_is_refused_at_start() {
    for addr in ["0.0.0.0:0", "[::]:0"] {
        let e = start(addr, ServerSecurity::default(), None)
            .await
            .unwrap_err();
        match e {
            Error::FailedPrecondition(m) => {
                assert!(m.contains("refusing to listen on"), "{m}");
                assert!(m.contains("FOUNDOBJ_TOKEN"), "{m}");
            }
            other => panic!("{addr}: expected FAILED_PRECONDITION, got {other:?}"),
        }
    }
    // With a token the same address starts.
    let guarded = ServerSecurity::new(Some(token(TOKEN)), None, 0.0, 0);
    let server = start("0.0.0.0:0", guarded, None).await.unwrap();
    let port = server.grpc_addrs()[0].port();
    let mut c = connect(&format!("http://127.0.0.1:{port}"), &with_token(TOKEN)).await;
    c.list_scenes().await.unwrap();
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_round_trip_with_a_certificate_made_here() {
    let certs = TestCertificates::new();
    let security = ServerSecurity::new(Some(token(TOKEN)), Some(certs.identity()), 0.0, 0);
    let server = start("127.0.0.1:0", security, None).await.unwrap();
    let port = server.grpc_addrs()[0].port();

    // By IP (the certificate names 127.0.0.1) and by name.
    for (address, domain) in [
        (format!("https://127.0.0.1:{port}"), None),
        (format!("127.0.0.1:{port}"), Some("localhost")),
    ] {
        let client = ClientSecurity::new(Some(token(TOKEN)), Some(certs.client(domain)));
        let mut c = connect(&address, &client).await;
        let info = c
            .load_scene(pb::LoadSceneRequest {
                scene_id: "a".into(),
                inline: Some(foundobj_reward_client::convert::scene_data(&common::scene(
                    "a", true,
                ))),
                replace: true,
            })
            .await
            .unwrap();
        assert_eq!(info.num_superpoints, common::FLOOR + 1);
        let scored = c
            .score(&[foundobj_scoring::Candidate {
                scene: "a".into(),
                superpoints: common::object(2),
            }])
            .await
            .unwrap();
        assert_eq!(scored.len(), 1);
        // The token still counts under TLS.
        let tls_only = ClientSecurity::new(None, Some(certs.client(None)));
        let mut anonymous = connect(&format!("https://127.0.0.1:{port}"), &tls_only).await;
        unauthenticated(anonymous.list_scenes().await.unwrap_err(), "authorization");
    }

    // A client that trusts another CA does not get through the handshake.
    let stranger = ClientSecurity::new(
        Some(token(TOKEN)),
        Some(TestCertificates::new().client(None)),
    );
    let e = RewardClient::connect(
        &format!("https://127.0.0.1:{port}"),
        Duration::from_secs(5),
        1 << 20,
        &stranger,
    )
    .await
    .map(|_| ())
    .unwrap_err();
    assert!(matches!(e, Error::Unavailable(_)), "{e:?}");
    // Neither does plain HTTP/2.
    let mut plain = RewardClient::connect(
        &format!("http://127.0.0.1:{port}"),
        Duration::from_secs(5),
        1 << 20,
        &with_token(TOKEN),
    )
    .await;
    if let Ok(c) = plain.as_mut() {
        assert!(
            c.list_scenes().await.is_err(),
            "plain text reached a TLS server"
        );
    }
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_over_the_rate_limit_are_refused_and_health_still_answers() {
    let security = ServerSecurity::new(None, None, 3.0, 0);
    let server = start("127.0.0.1:0", security, None).await.unwrap();
    let address = format!("http://{}", server.grpc_addrs()[0]);
    let mut c = connect(&address, &ClientSecurity::default()).await;
    let mut ok = 0;
    let mut refused = Vec::new();
    for _ in 0..10 {
        match c.list_scenes().await {
            Ok(_) => ok += 1,
            Err(e) => refused.push(e),
        }
    }
    // A burst of 3, plus what refilled at 3/s while the 10 calls ran.
    assert!((3..=5).contains(&ok), "{ok} allowed");
    for e in &refused {
        match e {
            Error::ResourceExhausted(m) => assert!(m.contains("--max-requests-per-s"), "{m}"),
            other => panic!("expected RESOURCE_EXHAUSTED, got {other:?}"),
        }
    }
    use tonic_health::pb::health_check_response::ServingStatus;
    for _ in 0..5 {
        assert_eq!(health(&address).await, ServingStatus::Serving as i32);
    }
    // The bucket refills.
    tokio::time::sleep(Duration::from_millis(700)).await;
    c.list_scenes().await.unwrap();
    server.shutdown().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn load_scene_ids_that_are_paths_never_reach_the_file_system() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("dataset");
    let ds = common::dataset(&root);
    // A valid scene file outside the dataset, one traversal away.
    foundobj_core::scene_file::write_scene(
        &dir.path().join("outside.safetensors"),
        &common::scene("outside", true),
    )
    .unwrap();
    let server = start("127.0.0.1:0", ServerSecurity::default(), Some(ds))
        .await
        .unwrap();
    let mut c = connect(
        &format!("http://{}", server.grpc_addrs()[0]),
        &ClientSecurity::default(),
    )
    .await;
    let outside = dir.path().join("outside").display().to_string();
    for id in [
        "../outside",
        "../../outside",
        "scenes/../../outside",
        "a/../../outside",
        outside.as_str(),
        "/etc/passwd",
        "..",
        ".",
        "a\0",
        "a\\..\\..\\outside",
        "..%2foutside",
        "",
    ] {
        let e = c
            .load_scene(pb::LoadSceneRequest {
                scene_id: id.into(),
                inline: None,
                replace: true,
            })
            .await
            .unwrap_err();
        match e {
            Error::InvalidArgument(m) => assert!(m.contains("LoadScene: scene_id"), "{id:?}: {m}"),
            other => panic!("{id:?}: expected INVALID_ARGUMENT, got {other:?}"),
        }
    }
    // A plain id that is not in the dataset is NOT_FOUND; a listed one loads.
    let e = c
        .load_scene(pb::LoadSceneRequest {
            scene_id: "outside".into(),
            inline: None,
            replace: true,
        })
        .await
        .unwrap_err();
    assert!(matches!(e, Error::NotFound(_)), "{e:?}");
    let info = c
        .load_scene(pb::LoadSceneRequest {
            scene_id: "a".into(),
            inline: None,
            replace: true,
        })
        .await
        .unwrap();
    assert_eq!(info.source, "dataset");
    assert_eq!(c.list_scenes().await.unwrap().loaded.len(), 1);
    server.shutdown().await.unwrap();
}
