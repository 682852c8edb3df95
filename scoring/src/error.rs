//! The scoring core's error type.

/// Result with the scoring core's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What a caller of the scoring core can get wrong, or the core cannot do. Every variant
/// names the problem; the reward server sends each as the gRPC code of the same name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The scene is not loaded; the message names it.
    #[error("{0}")]
    NotFound(String),
    /// The request is malformed: an empty or invalid candidate, bad scene data, a scene
    /// without the features the rule needs, an invalid configuration, …
    #[error("{0}")]
    InvalidArgument(String),
    /// The request needs something the core was not built with (a centre field, say).
    #[error("{0}")]
    FailedPrecondition(String),
    /// A failure inside the core (the centre field failed, a file could not be written, …).
    #[error("internal error: {0}")]
    Internal(String),
}

impl Error {
    /// An [`Error::NotFound`] for a scene that is not loaded.
    pub fn scene_not_loaded(scene: &str) -> Self {
        Error::NotFound(format!(
            "scene {scene:?} is not loaded on this reward server (load it with LoadScene)"
        ))
    }

    /// An [`Error::InvalidArgument`].
    pub fn invalid(message: impl Into<String>) -> Self {
        Error::InvalidArgument(message.into())
    }
}

impl From<foundobj_core::Error> for Error {
    fn from(e: foundobj_core::Error) -> Self {
        match e {
            foundobj_core::Error::InvalidArgument(m) => Error::InvalidArgument(m),
            foundobj_core::Error::InvalidArray { .. } | foundobj_core::Error::Format { .. } => {
                Error::InvalidArgument(e.to_string())
            }
            foundobj_core::Error::Io { .. } => Error::Internal(e.to_string()),
        }
    }
}
