//! The reward service's error type (what its servers answer and its clients get back), and
//! its mapping onto gRPC status codes.

/// Result with the reward server's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything a caller of the reward server can get wrong, or the server cannot do. Every
/// variant names the problem; [`Error::code`] gives the gRPC code it travels as.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// The scene is not loaded (or not in the dataset, for `LoadScene`); the message names it.
    #[error("{0}")]
    NotFound(String),
    /// The request is malformed: an empty or invalid candidate, bad inline data, a request
    /// over a configured limit, a scene without the features the rule needs, …
    #[error("{0}")]
    InvalidArgument(String),
    /// The server cannot take the request now (queue full).
    #[error("{0}")]
    ResourceExhausted(String),
    /// The request needs something this server was not started with (e.g. a dataset).
    #[error("{0}")]
    FailedPrecondition(String),
    /// The server cannot be reached, went away, or did not answer in time.
    #[error("{0}")]
    Unavailable(String),
    /// The caller did not present the server's token, or a wrong one.
    #[error("{0}")]
    Unauthenticated(String),
    /// The server is shutting down.
    #[error("reward server is shutting down")]
    ShuttingDown,
    /// A failure inside the server (the centre field failed, a worker died, …).
    #[error("internal error: {0}")]
    Internal(String),
}

impl Error {
    /// An [`Error::InvalidArgument`].
    pub fn invalid(message: impl Into<String>) -> Self {
        Error::InvalidArgument(message.into())
    }

    /// The gRPC status code this error travels as (on both transports).
    pub fn code(&self) -> tonic::Code {
        match self {
            Error::NotFound(_) => tonic::Code::NotFound,
            Error::InvalidArgument(_) => tonic::Code::InvalidArgument,
            Error::ResourceExhausted(_) => tonic::Code::ResourceExhausted,
            Error::FailedPrecondition(_) => tonic::Code::FailedPrecondition,
            Error::Unavailable(_) | Error::ShuttingDown => tonic::Code::Unavailable,
            Error::Unauthenticated(_) => tonic::Code::Unauthenticated,
            Error::Internal(_) => tonic::Code::Internal,
        }
    }

    /// Rebuilds an error from a status code and message (the client side of either transport).
    pub fn from_code(code: tonic::Code, message: String) -> Self {
        match code {
            tonic::Code::NotFound => Error::NotFound(message),
            tonic::Code::InvalidArgument => Error::InvalidArgument(message),
            tonic::Code::ResourceExhausted => Error::ResourceExhausted(message),
            tonic::Code::FailedPrecondition => Error::FailedPrecondition(message),
            tonic::Code::Unavailable => Error::Unavailable(message),
            tonic::Code::Unauthenticated => Error::Unauthenticated(message),
            _ => Error::Internal(message),
        }
    }
}

impl From<foundobj_core::Error> for Error {
    /// Scene data errors as the scoring core classes them.
    fn from(e: foundobj_core::Error) -> Self {
        foundobj_scoring::Error::from(e).into()
    }
}

impl From<foundobj_scoring::Error> for Error {
    /// The scoring core's errors travel as the codes of the same names.
    fn from(e: foundobj_scoring::Error) -> Self {
        use foundobj_scoring::Error as S;
        match e {
            S::NotFound(m) => Error::NotFound(m),
            S::InvalidArgument(m) => Error::InvalidArgument(m),
            S::FailedPrecondition(m) => Error::FailedPrecondition(m),
            S::Internal(m) => Error::Internal(m),
        }
    }
}

impl From<foundobj_shm::ShmError> for Error {
    /// The shared-memory transport's errors, named for the reward server (the transport's
    /// own messages already name the `reward` service).
    fn from(e: foundobj_shm::ShmError) -> Self {
        use foundobj_shm::ShmError;
        match e {
            ShmError::Unavailable(m) => Error::Unavailable(m),
            ShmError::Timeout(t) => {
                Error::Unavailable(format!("no answer from the reward server within {t:?}"))
            }
            ShmError::TooLarge(m) | ShmError::InvalidName(m) => Error::InvalidArgument(m),
            ShmError::Internal(m) => Error::Internal(m),
        }
    }
}

impl From<foundobj_security::SecurityError> for Error {
    /// A security setup that cannot work: a malformed token or address is the caller's
    /// mistake, an unreadable file, a bad certificate or an unsafe bind a precondition.
    fn from(e: foundobj_security::SecurityError) -> Self {
        use foundobj_security::SecurityError as S;
        match e {
            S::Token { .. } | S::Address { .. } => Error::InvalidArgument(e.to_string()),
            S::Io { .. } | S::InsecureBind { .. } | S::Tls(_) => {
                Error::FailedPrecondition(e.to_string())
            }
        }
    }
}

impl From<Error> for tonic::Status {
    fn from(e: Error) -> Self {
        tonic::Status::new(e.code(), e.to_string())
    }
}
