//! Security of the learner's gRPC side on a real server (127.0.0.1:0): the shared token,
//! health without it, the per-connection concurrency limit, the message size limit, and the
//! refusal of an unauthenticated non-loopback bind before anything loads.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use foundobj_proto::v1 as pb;
use foundobj_security::{ClientSecurity, ServerSecurity, Token};
use learner::error::LearnerError;
use learner::server::service::{JoinInfo, LearnerState};
use learner::server::{GrpcOptions, ServeOptions, serve, serve_grpc};
use pb::learner_service_client::LearnerServiceClient;
use tonic::Code;

const TOKEN: &str = "learner-token-0123456789";

fn token(text: &str) -> Option<Token> {
    Some(Token::parse(text, "test").unwrap())
}

struct Served {
    address: String,
    stop: tokio::sync::watch::Sender<bool>,
    task: tokio::task::JoinHandle<Result<(), foundobj_security::ServeError>>,
    _completions: std::sync::mpsc::Receiver<learner::server::service::Completed>,
}

async fn start(options: GrpcOptions) -> Served {
    let (tx, rx) = std::sync::mpsc::channel();
    let state = Arc::new(LearnerState::new(
        JoinInfo {
            run_id: "security".into(),
            dataset: "/nowhere".into(),
            reward_address: String::new(),
            config_toml: String::new(),
        },
        Duration::from_secs(60),
        2,
        tx,
    ));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let address = format!("http://{}", listener.local_addr().unwrap());
    let (stop, mut rx_stop) = tokio::sync::watch::channel(false);
    let task = tokio::spawn(serve_grpc(state, listener, options, async move {
        let _ = rx_stop.wait_for(|&s| s).await;
    }));
    Served {
        address,
        stop,
        task,
        _completions: rx,
    }
}

async fn client(
    address: &str,
    security: &ClientSecurity,
) -> LearnerServiceClient<foundobj_security::AuthChannel> {
    let channel = security.endpoint(address).unwrap().connect().await.unwrap();
    LearnerServiceClient::new(security.wrap(channel))
}

fn join() -> pb::JoinRequest {
    pb::JoinRequest {
        actor_id: "a1".into(),
        hostname: "test".into(),
        threads: 1,
        incarnation: 7,
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn token_health_concurrency_and_size_limits() {
    let served = start(GrpcOptions {
        security: ServerSecurity::new(token(TOKEN), None, 0.0, 1),
        max_message_bytes: 64 << 10,
    })
    .await;
    let address = served.address.clone();

    let mut anonymous = client(&address, &ClientSecurity::default()).await;
    let e = anonymous.join(join()).await.unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated, "{e:?}");
    let mut wrong = client(
        &address,
        &ClientSecurity::new(token("learner-token-XXXXXXXXXX"), None),
    )
    .await;
    let e = wrong.join(join()).await.unwrap_err();
    assert_eq!(e.code(), Code::Unauthenticated, "{e:?}");
    assert_eq!(e.message(), "invalid token");
    let right = ClientSecurity::new(token(TOKEN), None);
    let mut c = client(&address, &right).await;
    let joined = c.join(join()).await.unwrap().into_inner();
    assert_eq!(joined.run_id, "security");

    // Health answers without a token.
    let channel = tonic::transport::Endpoint::from_shared(address.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let status = tonic_health::pb::health_client::HealthClient::new(channel)
        .check(tonic_health::pb::HealthCheckRequest {
            service: String::new(),
        })
        .await
        .unwrap()
        .into_inner()
        .status;
    assert_eq!(
        status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );

    // One request in progress per connection: a NextTask held open (no tasks) makes the
    // next call on the same connection be refused at once.
    let mut held = c.clone();
    let waiting = tokio::spawn(async move {
        held.next_task(pb::NextTaskRequest {
            actor_id: "a1".into(),
            incarnation: 7,
            wait_ms: 1500,
        })
        .await
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    let e = c.join(join()).await.unwrap_err();
    assert_eq!(e.code(), Code::ResourceExhausted, "{e:?}");
    let answer = waiting.await.unwrap().unwrap().into_inner();
    assert!(matches!(
        answer.result,
        Some(pb::next_task_response::Result::Wait(_))
    ));
    // Free again once it answered.
    c.join(join()).await.unwrap();

    // A submission over the 64 KiB limit is refused with OUT_OF_RANGE, and the server goes on.
    let big = pb::TrajectoryBatch {
        task_id: 1,
        actor_id: "a1".into(),
        trajectories: vec![pb::Trajectory {
            rewards: vec![0u8; 100 << 10].into(),
            ..Default::default()
        }],
        ..Default::default()
    };
    let e = c.submit_trajectories(big).await.unwrap_err();
    assert_eq!(e.code(), Code::OutOfRange, "{e:?}");
    assert!(e.message().contains("65536"), "{}", e.message());
    let small = pb::TrajectoryBatch {
        task_id: 1,
        actor_id: "a1".into(),
        ..Default::default()
    };
    let ack = c.submit_trajectories(small).await.unwrap().into_inner();
    assert!(!ack.accepted, "an unknown task is refused, but answered");

    served.stop.send(true).unwrap();
    served.task.await.unwrap().unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_round_trip_through_the_actor_link() {
    use actor::worker::link::LearnerLink;
    use foundobj_security::testing::TestCertificates;
    let certs = TestCertificates::new();
    let served = start(GrpcOptions {
        security: ServerSecurity::new(token(TOKEN), Some(certs.identity()), 0.0, 0),
        ..GrpcOptions::default()
    })
    .await;
    let address = served.address.replace("http://", "https://");
    let security = ClientSecurity::new(token(TOKEN), Some(certs.client(None)));
    let mut link = LearnerLink::connect(&address, Duration::from_secs(5), &security)
        .await
        .unwrap();
    assert_eq!(link.join(join()).await.unwrap().run_id, "security");
    // The actor's error for a wrong token names the problem.
    let wrong = ClientSecurity::new(token("learner-token-XXXXXXXXXX"), Some(certs.client(None)));
    let mut link = LearnerLink::connect(&address, Duration::from_secs(5), &wrong)
        .await
        .unwrap();
    let e = link.join(join()).await.unwrap_err().to_string();
    assert!(e.contains("invalid token"), "{e}");
    // Plain HTTP/2 does not get an answer from a TLS learner.
    let plain = ClientSecurity::new(token(TOKEN), None);
    if let Ok(mut link) =
        LearnerLink::connect(&served.address, Duration::from_secs(5), &plain).await
    {
        assert!(link.join(join()).await.is_err());
    }
    served.stop.send(true).unwrap();
    served.task.await.unwrap().unwrap();
}

#[test]
fn a_non_loopback_bind_without_a_token_is_refused_before_anything_loads() {
    let options = ServeOptions {
        // Nothing here exists: the refusal must come first.
        dataset: "/nonexistent/dataset".into(),
        run: "/nonexistent/run".into(),
        config: Default::default(),
        listen: vec![
            "shm://unused".parse().unwrap(),
            "0.0.0.0:0".parse().unwrap(),
        ],
        reward: String::new(),
        resume: false,
        task_deadline: Duration::from_secs(1),
        actors_expected: 0,
        io_threads: 2,
        metrics_addr: None,
        finish_grace: Duration::ZERO,
        grpc: GrpcOptions::default(),
    };
    let e = serve(options, Arc::new(AtomicBool::new(false))).unwrap_err();
    match e {
        LearnerError::Address(m) => {
            assert!(m.contains("refusing to listen on 0.0.0.0:0"), "{m}");
            assert!(m.contains("FOUNDOBJ_TOKEN"), "{m}");
        }
        other => panic!("expected Invalid, got {other:?}"),
    }
}
