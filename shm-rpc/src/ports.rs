//! What server and client share: the iceoryx2 flavour, the request header, the names of
//! the services behind `shm://NAME` and the node setup.

use iceoryx2::node::Node;
use iceoryx2::prelude::*;

use crate::error::{Result, ShmError};

/// The iceoryx2 service flavour: thread-safe ports, so requests can be answered from tokio.
pub(crate) type Svc = ipc_threadsafe::Service;

/// The user header of every request: who is asking (selects the response event).
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("foundobj.shm.RequestHeader")]
pub struct RequestHeader {
    /// The client's token.
    pub client: u64,
}

/// Wraps an iceoryx2 error as [`ShmError::Internal`], saying what was being done.
pub(crate) fn iox<E: std::fmt::Debug>(what: &'static str) -> impl Fn(E) -> ShmError {
    move |e| ShmError::Internal(format!("iceoryx2: {what}: {e:?}"))
}

/// The names of the iceoryx2 services of one `(NAME, SERVICE)` pair.
#[derive(Debug, Clone)]
pub(crate) struct Endpoints {
    /// `NAME`.
    pub name: String,
    /// `SERVICE`.
    pub service: String,
}

impl Endpoints {
    /// Checks that `name` and `service` can name the services.
    pub fn new(name: &str, service: &str) -> Result<Self> {
        if name.is_empty() {
            return Err(ShmError::InvalidName("empty shm name".into()));
        }
        if service.is_empty() || service.contains('/') {
            return Err(ShmError::InvalidName(format!(
                "shm service {service:?}: must be non-empty and without '/'"
            )));
        }
        let endpoints = Endpoints {
            name: name.into(),
            service: service.into(),
        };
        // Fail here, not halfway through setting up ports.
        endpoints.call()?;
        endpoints.response(u64::MAX)?;
        Ok(endpoints)
    }

    fn make(&self, suffix: &str) -> Result<ServiceName> {
        let full = format!("{}/{}/{suffix}", self.name, self.service);
        ServiceName::new(&full)
            .map_err(|e| ShmError::InvalidName(format!("shm service name {full:?}: {e:?}")))
    }

    /// `NAME/SERVICE/call`: the request-response service.
    pub fn call(&self) -> Result<ServiceName> {
        self.make("call")
    }

    /// `NAME/SERVICE/requests`: the event that wakes the server.
    pub fn requests(&self) -> Result<ServiceName> {
        self.make("requests")
    }

    /// `NAME/SERVICE/responses/<token>`: the event that wakes client `token`.
    pub fn response(&self, token: u64) -> Result<ServiceName> {
        self.make(&format!("responses/{token:016x}"))
    }
}

/// A new node with the transport's settings.
pub(crate) fn node() -> Result<Node<Svc>> {
    // iceoryx2 warns on every start that it found no config file (the defaults are meant);
    // keep its log to errors unless IOX2_LOG_LEVEL asks for more.
    set_log_level_from_env_or(LogLevel::Error);
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(iox("create node"))
}
