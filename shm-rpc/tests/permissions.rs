//! A service's shared memory is its user's alone: every file a server and its client create
//! under /dev/shm and iceoryx2's folder in the temporary directory is readable and writable
//! by the owner only, so another user of the machine can neither read the candidates and
//! features that travel there nor inject requests.

use std::collections::BTreeSet;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use foundobj_shm::{BoxReply, ShmClient, ShmConfig, ShmHandler, ShmServer};

struct Echo;

impl ShmHandler for Echo {
    fn handle(&self, request: Vec<u8>) -> BoxReply {
        Box::pin(async move { request })
    }
}

/// Every file below `dir` (recursively), with its mode.
fn files(dir: &Path, out: &mut BTreeSet<(PathBuf, u32)>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let Ok(meta) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if meta.is_dir() {
            files(&path, out);
        } else {
            out.insert((path, meta.permissions().mode() & 0o777));
        }
    }
}

fn shared_files() -> BTreeSet<(PathBuf, u32)> {
    let mut out = BTreeSet::new();
    files(Path::new("/dev/shm"), &mut out);
    files(&std::env::temp_dir().join("iceoryx2"), &mut out);
    out
}

#[test]
fn a_services_files_are_owner_only() {
    let before: BTreeSet<PathBuf> = shared_files().into_iter().map(|(p, _)| p).collect();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let name = format!("foundobj-perm-test-{}", std::process::id());
    let server = ShmServer::start(
        &name,
        "test",
        Arc::new(Echo),
        runtime.handle().clone(),
        ShmConfig::default(),
    )
    .unwrap();
    let client = ShmClient::connect(&name, "test").unwrap();
    assert_eq!(client.call(b"x", Duration::from_secs(10)).unwrap(), b"x");
    let created: Vec<(PathBuf, u32)> = shared_files()
        .into_iter()
        .filter(|(p, _)| !before.contains(p))
        // iceoryx2's machine-wide registry (16 bytes naming no service, created once per
        // machine by the first process) is open to every user by iceoryx2's design.
        .filter(|(p, _)| !p.to_string_lossy().ends_with("global_mgmt"))
        .collect();
    assert!(!created.is_empty(), "the service created no file");
    for (path, mode) in &created {
        assert_eq!(
            mode & 0o077,
            0,
            "{} is open to others (mode {mode:o})",
            path.display()
        );
    }
    server.stop(Duration::from_secs(5)).unwrap();
}
