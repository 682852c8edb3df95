//! The error type of the core library.

use std::path::{Path, PathBuf};

/// Result with the core library's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong in the core library. Every variant names what it is about:
/// the file, the array or field, and the problem.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Reading or writing a file failed at the operating-system level.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// A file does not follow its format (bad header, truncated body, unparsable value, …).
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong, with the line or byte offset where known.
        message: String,
    },
    /// An array of a scene (or another structured file) violates its contract.
    #[error("{}: array `{array}`: {problem}", path.display())]
    InvalidArray {
        /// The file the array came from (or the scene name when it came from memory).
        path: PathBuf,
        /// The array's name, as in the file.
        array: String,
        /// What is wrong with it.
        problem: String,
    },
    /// An argument passed to a function is out of its domain (empty set, id out of range, …).
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

impl Error {
    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl AsRef<Path>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.as_ref().to_path_buf(),
            source,
        }
    }

    /// An [`Error::Format`] for `path`.
    pub fn format(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Error::Format {
            path: path.as_ref().to_path_buf(),
            message: message.into(),
        }
    }

    /// An [`Error::InvalidArray`] for `array` of `path`.
    pub fn array(path: impl AsRef<Path>, array: &str, problem: impl Into<String>) -> Self {
        Error::InvalidArray {
            path: path.as_ref().to_path_buf(),
            array: array.to_string(),
            problem: problem.into(),
        }
    }

    /// An [`Error::InvalidArgument`].
    pub fn invalid(message: impl Into<String>) -> Self {
        Error::InvalidArgument(message.into())
    }
}
