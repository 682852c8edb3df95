//! The security flags of the real binaries: `reward-server` refuses a non-loopback address
//! without a token before loading anything, and with a token (file) `foundobj score` is
//! refused without one and answered with it (FOUNDOBJ_TOKEN).

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

const TOKEN: &str = "cli-token-0123456789abcdef";

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn reward_server() -> Command {
    let mut c = Command::new(common::bin("reward-server"));
    c.env_remove("FOUNDOBJ_TOKEN");
    c
}

#[test]
fn reward_server_refuses_an_unauthenticated_non_loopback_bind() {
    let start = Instant::now();
    let out = reward_server()
        .args(["--listen", "0.0.0.0:0", "--rule", "semantic-only"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("refusing to listen on 0.0.0.0:0 without authentication"),
        "{stderr}"
    );
    assert!(start.elapsed() < Duration::from_secs(20));
    // A short token is refused with its problem named.
    let out = reward_server()
        .args(["--listen", "127.0.0.1:0", "--rule", "semantic-only"])
        .env("FOUNDOBJ_TOKEN", "short")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("FOUNDOBJ_TOKEN: 5 bytes"), "{stderr}");
}

#[test]
fn score_needs_the_token_of_the_server() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    let synth = Command::new(common::bin("foundobj"))
        .args([
            "synth",
            "scenes",
            "--out",
            s(&ds),
            "--scenes",
            "1",
            "--seed",
            "5",
        ])
        .args([
            "--fidelity",
            "parts",
            "--min-points",
            "10000",
            "--max-points",
            "12500",
        ])
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(synth.success());
    let scene = std::fs::read_dir(ds.join("scenes"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "safetensors"))
        .unwrap();
    let scene = scene.file_stem().unwrap().to_str().unwrap().to_string();
    let token_file = tmp.path().join("token");
    std::fs::write(&token_file, format!("{TOKEN}\n")).unwrap();
    let mut server = reward_server()
        .args(["--dataset", s(&ds), "--listen", "127.0.0.1:0"])
        .args(["--rule", "semantic-only", "--token-file", s(&token_file)])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(server.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let address = line
        .trim()
        .strip_prefix("listening grpc://")
        .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
        .to_string();
    let score = |token: Option<&str>| {
        let mut c = Command::new(common::bin("foundobj"));
        c.args(["score", "--server", &address, "--scene", &scene])
            .args(["--superpoints", "0,1", "--json"])
            .env_remove("FOUNDOBJ_TOKEN");
        if let Some(t) = token {
            c.env("FOUNDOBJ_TOKEN", t);
        }
        c.output().unwrap()
    };
    let refused = score(None);
    assert!(!refused.status.success());
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("authorization: Bearer <token>"), "{stderr}");
    let wrong = score(Some("cli-token-XXXXXXXXXXXXXXXX"));
    assert!(!wrong.status.success());
    assert!(String::from_utf8_lossy(&wrong.stderr).contains("invalid token"));
    let answered = score(Some(TOKEN));
    let stdout = String::from_utf8_lossy(&answered.stdout);
    assert!(
        answered.status.success(),
        "{}",
        String::from_utf8_lossy(&answered.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["scene"], scene.as_str());
    assert!(v["result"].is_object(), "{v}");
    kill(Pid::from_raw(server.id() as i32), Signal::SIGTERM).unwrap();
    assert!(server.wait().unwrap().success());
}
