//! Shared helpers for the integration tests of foundobj-core.
#![allow(dead_code)]

use std::path::PathBuf;

/// The reference fixtures: `$FOUNDOBJ_FIXTURES`, else the repository's `fixtures/` (a copy of the reference fixtures).
pub fn fixtures() -> PathBuf {
    let dir = std::env::var_os("FOUNDOBJ_FIXTURES")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures"));
    assert!(
        dir.join("README.md").is_file(),
        "reference fixtures not found at {} (set FOUNDOBJ_FIXTURES)",
        dir.display()
    );
    dir
}
