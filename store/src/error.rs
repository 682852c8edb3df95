//! The store crate's error type.

use std::path::{Path, PathBuf};

/// What can go wrong while reading or writing a run's outputs.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file's contents are not what they should be (a pseudo-label file, a run's
    /// config.toml), or do not fit the run.
    #[error("{0}")]
    Corrupt(String),
    /// Something could not be encoded for writing (JSON).
    #[error("{0}")]
    Encode(String),
    /// Scene data could not be loaded.
    #[error(transparent)]
    Core(#[from] foundobj_core::Error),
}

impl StoreError {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        StoreError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Result with [`StoreError`].
pub type Result<T> = std::result::Result<T, StoreError>;
