//! `foundobj bench load`, the reward server's load test: 64 gRPC and 8 shared-memory clients
//! with valid and invalid requests against a real server. The CI variant runs 3 s; the full
//! 60 s one is `cargo test -p foundobj --test load_cli -- --ignored`.

mod common;

use std::process::Command;

use serde_json::Value;

fn foundobj() -> Command {
    Command::new(common::bin("foundobj"))
}

fn load_test(seconds: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    common::synth_tiny(&ds, &["--scenes", "1", "--seed", "3"]);
    let out = foundobj()
        .args(["bench", "load", "--dataset", ds.to_str().unwrap()])
        .args(["--duration-s", seconds, "--unloaded-s", "1", "--json"])
        .env("RUST_LOG", "warn")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let r: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("no JSON report ({e}):\n{stderr}"));
    assert!(out.status.success(), "{r:#}\n{stderr}");
    check(&r);
}

fn check(r: &Value) {
    assert_eq!(r["ok"], true, "{r:#}");
    assert_eq!(r["grpc_clients"], 64);
    assert_eq!(r["shm_clients"], 8);
    assert_eq!(r["valid_failed"], 0, "{r:#}");
    assert_eq!(r["unexpected_status"], 0, "{r:#}");
    for t in ["grpc", "shm"] {
        let v = &r["transports"][t];
        assert!(v["valid"].as_u64().unwrap() > 0, "{t}: {v}");
        assert!(v["invalid"].as_u64().unwrap() > 0, "{t}: {v}");
        assert!(
            v["valid_latency"]["p99_us"].as_u64().unwrap() > 0,
            "{t}: {v}"
        );
    }
    // The unloaded phases measured the shared-memory clients alone.
    for phase in ["one_client", "all_clients"] {
        assert!(
            r["shm_unloaded"][phase]["p99_us"].as_u64().unwrap() > 0,
            "{phase}: {r:#}"
        );
    }
    // Every kind was sent and got its status.
    let kinds = r["kinds"].as_object().unwrap();
    for k in [
        "score",
        "get_bank",
        "list_scenes",
        "unknown_scene",
        "superpoint_out_of_range",
        "duplicate_superpoint",
        "empty_candidate",
        "path_as_scene_id",
        "oversized",
        "wrong_token",
    ] {
        let v = &kinds[k];
        assert!(v["count"].as_u64().unwrap() > 0, "{k} never sent: {r:#}");
        assert_eq!(v["count"], v["as_expected"], "{k}: {v}");
    }
    assert!(r["errors_by_code"]["Unauthenticated"].as_u64().unwrap() > 0);
    assert!(r["rss_mib"]["peak"].as_f64().unwrap() > 0.0);
}

#[test]
fn three_seconds_of_load_no_valid_request_fails() {
    load_test("3");
}

#[test]
#[ignore = "60 s of load; run with --ignored"]
fn sixty_seconds_of_load_no_valid_request_fails_memory_stays_bounded() {
    load_test("60");
}
