//! `reward-server` refuses settings it cannot honour with an error that names them, before it
//! listens, instead of a panic inside libtorch.

use std::process::Command;

#[test]
fn a_cuda_device_that_is_not_there_is_a_named_error() {
    // No machine has a 100th GPU; libtorch used to panic in its var-store here.
    let out = Command::new(env!("CARGO_BIN_EXE_reward-server"))
        .args(["--cuda", "99", "--rule", "or", "--listen", "127.0.0.1:0"])
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("--cuda"), "{stderr}");
    assert!(stderr.contains("cuda:99 requested"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(out.stdout.is_empty(), "it must not have started listening");
}
