//! The `actor` binary on its own: a learner that is not there is waited for up to
//! `--give-up-after-s`, then named in the error; a malformed address is refused at once.

use std::process::Command;
use std::time::{Duration, Instant};

fn actor(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_actor"))
        .args(args)
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap()
}

#[test]
fn an_unreachable_learner_is_waited_for_then_named() {
    // A port nothing listens on: bind one, note it, let it go.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let address = format!("http://127.0.0.1:{port}");
    let start = Instant::now();
    let out = actor(&["--learner", &address, "--give-up-after-s", "1"]);
    let took = start.elapsed();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&format!("127.0.0.1:{port}")), "{stderr}");
    assert!(took >= Duration::from_millis(900), "gave up after {took:?}");
    assert!(took < Duration::from_secs(30), "gave up after {took:?}");
}

#[test]
fn a_shared_memory_learner_that_is_not_there_is_named() {
    let out = actor(&[
        "--learner",
        "shm://foundobj-actor-cli-test-nobody",
        "--give-up-after-s",
        "0.5",
    ]);
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("foundobj-actor-cli-test-nobody"),
        "{stderr}"
    );
}
