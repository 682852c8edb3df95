//! Bank snapshots on disk: one JSON file holding every scene's bank, written atomically
//! (temporary file, fsync, rename, folder fsync) so that a crash never leaves half a file.

use std::collections::BTreeMap;
use std::path::Path;

use foundobj_core::cutcost::BankSnapshot;

use crate::error::{Error, Result};

/// Every scene's bank, by scene id.
pub type Banks = BTreeMap<String, BankSnapshot>;

/// Writes `banks` to `path` atomically ([`foundobj_core::atomic`]).
pub fn save(path: &Path, banks: &Banks) -> Result<()> {
    let text = serde_json::to_vec(banks)
        .map_err(|e| Error::Internal(format!("bank snapshot {}: {e}", path.display())))?;
    foundobj_core::atomic::write_atomic_bytes(path, &text)
        .map_err(|e| Error::Internal(format!("bank snapshot: {e}")))
}

/// Reads the snapshot at `path`; `None` when there is none yet.
pub fn load(path: &Path) -> Result<Option<Banks>> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(Error::Internal(format!(
                "bank snapshot {}: {e}",
                path.display()
            )));
        }
    };
    serde_json::from_slice(&bytes).map(Some).map_err(|e| {
        Error::invalid(format!(
            "bank snapshot {}: not a valid snapshot: {e}",
            path.display()
        ))
    })
}
