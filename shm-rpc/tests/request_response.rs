//! Real iceoryx2 services (unique names per test): round trips, large payloads, timeouts,
//! missing and stopped servers, and that one slow answer does not hold up the others.

use std::sync::Arc;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use foundobj_shm::{BoxReply, ShmClient, ShmConfig, ShmError, ShmHandler, ShmServer};

/// A handler made of a closure.
struct FnHandler<F>(F);

impl<F: Fn(Vec<u8>) -> BoxReply + Send + Sync + 'static> ShmHandler for FnHandler<F> {
    fn handle(&self, request: Vec<u8>) -> BoxReply {
        (self.0)(request)
    }
}

fn handler(f: impl Fn(Vec<u8>) -> BoxReply + Send + Sync + 'static) -> Arc<dyn ShmHandler> {
    Arc::new(FnHandler(f))
}

/// Answers `echo:` followed by the request.
fn echo() -> Arc<dyn ShmHandler> {
    handler(|r| Box::pin(async move { [b"echo:".as_slice(), &r].concat() }))
}

/// A name no other test (or test process) uses.
fn unique_name() -> String {
    static NEXT: AtomicU32 = AtomicU32::new(0);
    format!(
        "foundobj-shm-test-{}-{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    )
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

fn start(name: &str, handler: Arc<dyn ShmHandler>, rt: &tokio::runtime::Runtime) -> ShmServer {
    ShmServer::start(
        name,
        "test",
        handler,
        rt.handle().clone(),
        ShmConfig::default(),
    )
    .unwrap()
}

const LONG: Duration = Duration::from_secs(10);

#[test]
fn echo_round_trip() {
    let rt = runtime();
    let name = unique_name();
    let server = start(&name, echo(), &rt);
    assert_eq!(server.name(), name);
    let client = ShmClient::connect(&name, "test").unwrap();
    assert_eq!(client.call(b"hello", LONG).unwrap(), b"echo:hello");
    assert_eq!(client.call(b"", LONG).unwrap(), b"echo:");
    assert_eq!(client.call(b"again", LONG).unwrap(), b"echo:again");
    server.stop(LONG).unwrap();
}

#[test]
fn concurrent_clients_from_threads_get_their_own_answers() {
    let rt = runtime();
    let name = unique_name();
    let server = start(&name, echo(), &rt);
    let threads: Vec<_> = (0..8)
        .map(|t| {
            let name = name.clone();
            std::thread::spawn(move || {
                let client = ShmClient::connect(&name, "test").unwrap();
                for i in 0..25 {
                    let request = format!("thread {t} call {i}");
                    let reply = client.call(request.as_bytes(), LONG).unwrap();
                    assert_eq!(reply, format!("echo:{request}").as_bytes());
                }
            })
        })
        .collect();
    for t in threads {
        t.join().unwrap();
    }
    server.stop(LONG).unwrap();
}

#[test]
fn quick_answers_in_a_row_are_never_mistaken_for_a_lost_server() {
    // An instant handler answers (and closes the request) while the client is between
    // looking for the answer and asking whether the request is still open.
    let rt = runtime();
    let name = unique_name();
    let server = start(&name, echo(), &rt);
    std::thread::scope(|s| {
        for t in 0..4 {
            let name = &name;
            s.spawn(move || {
                let client = ShmClient::connect(name, "test").unwrap();
                for i in 0..2000 {
                    let reply = client.call(&[t], LONG);
                    assert_eq!(
                        reply.unwrap(),
                        [b'e', b'c', b'h', b'o', b':', t],
                        "call {i}"
                    );
                }
            });
        }
    });
    server.stop(LONG).unwrap();
}

#[test]
fn eight_mib_both_ways() {
    let rt = runtime();
    let name = unique_name();
    let plus_one =
        handler(|r| Box::pin(async move { r.iter().map(|b| b.wrapping_add(1)).collect() }));
    let server = start(&name, plus_one, &rt);
    let client = ShmClient::connect(&name, "test").unwrap();
    let request: Vec<u8> = (0..8usize << 20).map(|i| (i * 31 % 251) as u8).collect();
    for _ in 0..2 {
        let reply = client.call(&request, LONG).unwrap();
        assert_eq!(reply.len(), request.len());
        assert!(
            reply
                .iter()
                .zip(&request)
                .all(|(r, q)| *r == q.wrapping_add(1))
        );
    }
    // Small calls still work after the slices grew.
    assert_eq!(client.call(b"\x00\x01", LONG).unwrap(), b"\x01\x02");
    server.stop(LONG).unwrap();
}

#[test]
fn a_slow_answer_times_out_and_is_not_returned_later() {
    let rt = runtime();
    let name = unique_name();
    let slow_on_request = handler(|r| {
        Box::pin(async move {
            if r == b"slow" {
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
            r
        })
    });
    let server = start(&name, slow_on_request, &rt);
    let client = ShmClient::connect(&name, "test").unwrap();
    let timeout = Duration::from_millis(50);
    match client.call(b"slow", timeout) {
        Err(ShmError::Timeout(t)) => assert_eq!(t, timeout),
        other => panic!("expected a timeout, got {other:?}"),
    }
    assert_eq!(client.call(b"fast", LONG).unwrap(), b"fast");
    // By now the late answer to "slow" was given; it goes nowhere.
    std::thread::sleep(Duration::from_millis(400));
    assert_eq!(client.call(b"after", LONG).unwrap(), b"after");
    server.stop(LONG).unwrap();
}

#[test]
fn a_missing_server_is_unavailable() {
    let name = unique_name();
    match ShmClient::connect(&name, "test") {
        Err(ShmError::Unavailable(m)) => {
            assert!(
                m.contains(&format!("no test server at shm://{name}")),
                "{m}"
            )
        }
        other => panic!("expected Unavailable, got {other:?}"),
    }
}

#[test]
fn bad_names_are_rejected() {
    assert!(matches!(
        ShmClient::connect("", "test"),
        Err(ShmError::InvalidName(_))
    ));
    assert!(matches!(
        ShmClient::connect("x", "a/b"),
        Err(ShmError::InvalidName(_))
    ));
    let rt = runtime();
    assert!(matches!(
        ShmServer::start("x", "", echo(), rt.handle().clone(), ShmConfig::default()),
        Err(ShmError::InvalidName(_))
    ));
}

#[test]
fn calls_after_stop_are_unavailable() {
    let rt = runtime();
    let name = unique_name();
    let server = start(&name, echo(), &rt);
    let client = ShmClient::connect(&name, "test").unwrap();
    assert_eq!(client.call(b"up", LONG).unwrap(), b"echo:up");
    server.stop(LONG).unwrap();
    match client.call(b"down", LONG) {
        Err(ShmError::Unavailable(m)) => assert!(m.contains("went away"), "{m}"),
        other => panic!("expected Unavailable, got {other:?}"),
    }
    drop(client);
    assert!(matches!(
        ShmClient::connect(&name, "test"),
        Err(ShmError::Unavailable(_))
    ));
}

#[test]
fn a_slow_answer_does_not_hold_up_the_others() {
    let rt = runtime();
    let name = unique_name();
    // The slow request waits for a gate that opens only after the fast one was answered.
    let gate = Arc::new(tokio::sync::Semaphore::new(0));
    let (arrived_tx, arrived_rx) = mpsc::channel();
    let arrived_tx = std::sync::Mutex::new(arrived_tx);
    let gated = {
        let gate = gate.clone();
        handler(move |r| {
            let gate = gate.clone();
            if r == b"slow" {
                arrived_tx.lock().unwrap().send(()).unwrap();
            }
            Box::pin(async move {
                if r == b"slow" {
                    let _ = gate.acquire().await.unwrap();
                }
                r
            })
        })
    };
    let server = start(&name, gated, &rt);
    let slow = {
        let name = name.clone();
        std::thread::spawn(move || {
            ShmClient::connect(&name, "test")
                .unwrap()
                .call(b"slow", LONG)
        })
    };
    arrived_rx.recv_timeout(LONG).unwrap();
    let fast = ShmClient::connect(&name, "test").unwrap();
    assert_eq!(fast.call(b"fast", Duration::from_secs(5)).unwrap(), b"fast");
    assert!(!slow.is_finished(), "the slow call waits for the gate");
    gate.add_permits(1);
    assert_eq!(slow.join().unwrap().unwrap(), b"slow");
    server.stop(LONG).unwrap();
}
