//! Atomic file replacement, the one way every crate writes a file that must never be seen
//! half-written (scene files, the dataset manifest, PLYs, the pseudo-label store, checkpoints,
//! `status.json`, bank snapshots): the new contents go to a temporary file in the same
//! folder (`.tmp-PID-N-NAME`, so the name keeps its extension), which is synced to disk and
//! renamed over the target, and the folder is synced so that the rename survives a crash. On
//! failure the temporary file is removed and the target is left as it was.
//!
//! The fail point `atomic-write-before-rename` (inert unless a binary enables fail's
//! `failpoints` feature) sits between the sync and the rename: the crash-safety tests kill
//! the process there.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::{Error, Result};

/// Replaces `path` with what `write` puts into a file at the temporary path it is given (for
/// writers that need a path of their own, such as libtorch's `VarStore::save`).
pub fn replace_atomic<E: From<Error>>(
    path: &Path,
    write: impl FnOnce(&Path) -> std::result::Result<(), E>,
) -> std::result::Result<(), E> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let Some(file_name) = path.file_name() else {
        return Err(Error::invalid(format!("{}: not a file path", path.display())).into());
    };
    let tmp = dir.join(format!(
        ".tmp-{}-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed),
        file_name.to_string_lossy()
    ));
    if let Err(e) = write(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    let commit = || -> std::io::Result<()> {
        std::fs::File::open(&tmp)?.sync_all()?;
        fail::fail_point!("atomic-write-before-rename", |_| std::process::abort());
        std::fs::rename(&tmp, path)?;
        // Make the rename itself durable (best effort: not every platform syncs folders).
        if let Ok(d) = std::fs::File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    };
    commit().map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::io(path, e).into()
    })
}

/// Replaces `path` with what `write` writes (buffered).
pub fn write_atomic(
    path: &Path,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<()> {
    replace_atomic(path, |tmp| {
        let file = std::fs::File::create(tmp).map_err(|e| Error::io(tmp, e))?;
        let mut w = BufWriter::with_capacity(1 << 16, file);
        write(&mut w)
            .and_then(|()| w.flush())
            .map_err(|e| Error::io(tmp, e))
    })
}

/// Replaces `path` with `bytes`.
pub fn write_atomic_bytes(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_replaced_file_has_the_new_bytes_and_no_temporary_file_is_left() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state.json");
        write_atomic_bytes(&path, b"old").unwrap();
        write_atomic_bytes(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        // A writer that fails leaves the old contents and no temporary file.
        let e = write_atomic(&path, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk on fire"))
        })
        .unwrap_err();
        assert!(e.to_string().contains("disk on fire"), "{e}");
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        // A path writer sees a temporary name that keeps the extension.
        replace_atomic::<Error>(&dir.path().join("w.safetensors"), |tmp| {
            assert!(tmp.to_string_lossy().ends_with("w.safetensors"), "{tmp:?}");
            std::fs::write(tmp, b"weights").map_err(|e| Error::io(tmp, e))
        })
        .unwrap();
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
        assert!(names.iter().all(|n| !n.starts_with(".tmp-")), "{names:?}");
    }
}
