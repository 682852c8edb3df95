//! Bank snapshots on disk: one JSON file holding every scene's bank, written atomically
//! (temporary file, fsync, rename) so that a crash never leaves half a file.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use foundobj_core::cutcost::BankSnapshot;

use crate::error::{Error, Result};

/// Every scene's bank, by scene id.
pub type Banks = BTreeMap<String, BankSnapshot>;

/// Writes `banks` to `path` atomically.
pub fn save(path: &Path, banks: &Banks) -> Result<()> {
    let io = |e: std::io::Error| Error::Internal(format!("bank snapshot {}: {e}", path.display()));
    let tmp = path.with_extension("json.tmp");
    {
        let mut file = std::fs::File::create(&tmp).map_err(io)?;
        serde_json::to_writer(&mut file, banks)
            .map_err(|e| Error::Internal(format!("bank snapshot {}: {e}", path.display())))?;
        file.flush().map_err(io)?;
        file.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)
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
