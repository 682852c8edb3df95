//! The error type of the centre-field module.

use std::path::PathBuf;

/// Everything that can go wrong building, loading or running the centre field.
#[derive(Debug, thiserror::Error)]
pub enum CenterFieldError {
    /// The configuration's sizes do not fit together, or a preset name is unknown.
    #[error("centre-field config: {0}")]
    Config(String),
    /// A checkpoint cannot be read, written, or does not match the network.
    #[error("centre-field checkpoint {}: {message}", path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A candidate cannot be verified (no points, non-finite coordinates).
    #[error("candidate {index}: {problem}")]
    Candidate {
        /// Position of the candidate in the batch.
        index: usize,
        /// What is wrong with it.
        problem: String,
    },
    /// Training samples cannot be found or read (the error names the folder or file).
    #[error("training samples: {0}")]
    Samples(String),
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// DBSCAN rejected its input.
    #[error("dbscan: {0}")]
    Dbscan(#[from] foundobj_core::Error),
}

/// Result with [`CenterFieldError`].
pub type Result<T, E = CenterFieldError> = std::result::Result<T, E>;
