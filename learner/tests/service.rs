//! `LearnerService` over a real gRPC server on 127.0.0.1:0: joining, long-polled tasks,
//! deadlines, the policy stream and its kept versions, and every refusal of a submission.

use std::sync::Arc;
use std::time::Duration;

use foundobj_agent::wire::RecordLimits;
use foundobj_proto::arrays::u32_bytes;
use foundobj_proto::v1 as pb;
use learner::server::serve_grpc;
use learner::server::service::{JoinInfo, LearnerState};
use pb::learner_service_client::LearnerServiceClient;
use pb::next_task_response::Result as R;
use prost::Message;

const LIMITS: RecordLimits = RecordLimits {
    num_superpoints: 20,
    seed_candidates: 4,
    merge_neighbours: 2,
    max_steps: 5,
};

async fn start(
    deadline: Duration,
) -> (
    Arc<LearnerState>,
    LearnerServiceClient<tonic::transport::Channel>,
    std::sync::mpsc::Receiver<learner::server::service::Completed>,
) {
    let (tx, rx) = std::sync::mpsc::channel();
    let state = Arc::new(LearnerState::new(
        JoinInfo {
            run_id: "r".into(),
            dataset: "d".into(),
            reward_address: "shm://x".into(),
            config_toml: "seed = 1\n".into(),
        },
        deadline,
        2,
        tx,
    ));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(serve_grpc(
        state.clone(),
        listener,
        learner::server::GrpcOptions::default(),
        std::future::pending(),
    ));
    let client = LearnerServiceClient::connect(format!("http://{addr}"))
        .await
        .unwrap();
    (state, client, rx)
}

fn task(anchors: &[u32]) -> pb::RolloutTask {
    pb::RolloutTask {
        scene_id: "scene".into(),
        iteration: 1,
        policy_version: 0,
        anchors: u32_bytes(anchors.iter().copied()).into(),
        ..Default::default()
    }
}

fn next(actor: &str, incarnation: u64, wait_ms: u32) -> pb::NextTaskRequest {
    pb::NextTaskRequest {
        actor_id: actor.into(),
        incarnation,
        wait_ms,
    }
}

#[tokio::test]
async fn tasks_deadlines_and_submissions() {
    let (state, mut client, rx) = start(Duration::from_millis(300)).await;
    let err = client.join(pb::JoinRequest::default()).await.unwrap_err();
    assert_eq!(err.code(), tonic::Code::InvalidArgument);
    let joined = client
        .join(pb::JoinRequest {
            actor_id: "a".into(),
            incarnation: 1,
            ..Default::default()
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(joined.reward_address, "shm://x");
    assert_eq!(joined.config_toml, "seed = 1\n");

    // Nothing queued: the call waits, then says so.
    let r = client
        .next_task(next("a", 1, 50))
        .await
        .unwrap()
        .into_inner();
    assert!(matches!(r.result, Some(R::Wait(_))));
    // A task queued while a call waits is handed to it.
    let waiting = {
        let mut c = client.clone();
        tokio::spawn(async move { c.next_task(next("a", 1, 5000)).await.unwrap().into_inner() })
    };
    tokio::time::sleep(Duration::from_millis(100)).await;
    let id = state.book.lock().unwrap().add(task(&[3, 4]), 0, LIMITS);
    state.task_ready.notify_waiters();
    let Some(R::Task(t)) = waiting.await.unwrap().result else {
        panic!("no task")
    };
    assert_eq!(t.task_id, id);
    assert_eq!(t.deadline_ms, 300);

    // Actor a misses the deadline; b gets the task again.
    tokio::time::sleep(Duration::from_millis(350)).await;
    let Some(R::Task(again)) = client
        .next_task(next("b", 1, 50))
        .await
        .unwrap()
        .into_inner()
        .result
    else {
        panic!("not re-issued")
    };
    assert_eq!(again.task_id, id);
    assert_eq!(state.book.lock().unwrap().counters(1).reissued, 1);

    let submit = |batch: pb::TrajectoryBatch| {
        let mut c = client.clone();
        async move { c.submit_trajectories(batch).await.unwrap().into_inner() }
    };
    let batch = |task_id, version, skipped, trajectories| pb::TrajectoryBatch {
        task_id,
        actor_id: "b".into(),
        policy_version: version,
        trajectories,
        incarnation: 1,
        skipped,
        candidates_scored: 0,
        seconds: 0.1,
        failure: None,
        timing: None,
    };
    // Wrong policy version, wrong trajectory count, a malformed record, an unknown task.
    let ack = submit(batch(id, 7, 2, vec![])).await;
    assert!(
        !ack.accepted && ack.reason.contains("policy version"),
        "{ack:?}"
    );
    let ack = submit(batch(id, 0, 0, vec![])).await;
    assert!(!ack.accepted && ack.reason.contains("anchors"), "{ack:?}");
    let bad = pb::Trajectory {
        anchor: 99,
        ..Default::default()
    };
    let ack = submit(batch(id, 0, 1, vec![bad])).await;
    assert!(
        !ack.accepted && ack.reason.contains("out of range"),
        "{ack:?}"
    );
    let ack = submit(batch(12345, 0, 0, vec![])).await;
    assert!(
        !ack.accepted && ack.reason.contains("not a task"),
        "{ack:?}"
    );
    assert_eq!(state.book.lock().unwrap().counters(1).rejected, 3);
    // Both anchors skipped (environments too small): a valid, empty result.
    let ack = submit(batch(id, 0, 2, vec![])).await;
    assert!(ack.accepted, "{ack:?}");
    let done = rx.recv_timeout(Duration::from_secs(1)).unwrap();
    assert_eq!(
        (done.iteration, done.index, done.sampled.skipped),
        (1, 0, 2)
    );
    // The late copy from a is a duplicate.
    let ack = submit(batch(id, 0, 2, vec![])).await;
    assert!(
        !ack.accepted && ack.reason.contains("already submitted"),
        "{ack:?}"
    );
    assert_eq!(state.book.lock().unwrap().counters(1).duplicates, 1);
    assert!(
        rx.try_recv().is_err(),
        "a duplicate reached the training loop"
    );

    // The run ends: a submission is refused as such, and each actor seen counts as not told
    // until NextTask has answered it `finished` (the learner waits for that before exiting).
    state.finish();
    let seen = state.actors_not_told(Duration::from_secs(60));
    assert!(seen >= 1);
    let ack = submit(batch(id, 0, 2, vec![])).await;
    assert!(
        !ack.accepted && ack.reason.contains("run is over"),
        "{ack:?}"
    );
    let r = client
        .next_task(next("a", 1, 5000))
        .await
        .unwrap()
        .into_inner();
    assert!(matches!(r.result, Some(R::Finished(_))));
    assert_eq!(state.actors_not_told(Duration::from_secs(60)), seen - 1);

    // The shared-memory envelope refuses garbage with INVALID_ARGUMENT.
    let reply =
        pb::LearnerReply::decode(state.handle_envelope(&[0xff, 0xff, 0xff]).await.as_slice())
            .unwrap();
    let Some(pb::learner_reply::Result::Error(s)) = reply.result else {
        panic!("no error")
    };
    assert_eq!(s.code, tonic::Code::InvalidArgument as i32);
}

#[tokio::test]
async fn policy_stream_and_kept_versions() {
    let (state, mut client, _rx) = start(Duration::from_secs(10)).await;
    let publish = |v: u64| {
        state
            .policies
            .lock()
            .unwrap()
            .publish(v, prost::bytes::Bytes::from(vec![v as u8; 3]));
    };
    publish(0);
    let mut stream = client
        .watch_policy(pb::WatchPolicyRequest {
            actor_id: "a".into(),
            after_version: None,
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(stream.message().await.unwrap().unwrap().version, 0);
    publish(1);
    let u = stream.message().await.unwrap().unwrap();
    assert_eq!((u.version, u.weights.to_vec()), (1, vec![1, 1, 1]));

    // A version not published yet: waited for, then published.
    let waiting = {
        let mut c = client.clone();
        tokio::spawn(async move {
            c.get_policy(pb::GetPolicyRequest {
                version: 2,
                wait_ms: 5000,
            })
            .await
        })
    };
    tokio::time::sleep(Duration::from_millis(50)).await;
    publish(2);
    assert_eq!(waiting.await.unwrap().unwrap().into_inner().version, 2);
    assert_eq!(stream.message().await.unwrap().unwrap().version, 2);
    // Only the newest two are kept.
    let err = client
        .get_policy(pb::GetPolicyRequest {
            version: 0,
            wait_ms: 0,
        })
        .await
        .unwrap_err();
    assert_eq!(err.code(), tonic::Code::NotFound);
    let err = client
        .get_policy(pb::GetPolicyRequest {
            version: 9,
            wait_ms: 30,
        })
        .await
        .unwrap_err();
    assert_eq!(err.code(), tonic::Code::Unavailable);
}
