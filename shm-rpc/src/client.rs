//! The client side: a blocking client that waits on its own response event.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::error::{Result, ShmError};
use crate::ports::{Endpoints, RequestHeader, Svc, iox, node};

/// How often a waiting call looks for a dead server (see [`ShmClient::call`]).
pub const DEAD_SERVER_CHECK: Duration = Duration::from_secs(1);

/// The client's initial payload slice, bytes (grows by powers of two).
const INITIAL_SLICE_LEN: usize = 64 << 10;

/// A blocking client of one service of `shm://NAME` (one call at a time; make one per
/// thread).
pub struct ShmClient {
    client: Client<Svc, [u8], RequestHeader, [u8], ()>,
    wake_server: Notifier<Svc>,
    responses: Listener<Svc>,
    token: u64,
    service: String,
    // Ports above refer to the node; it is dropped last.
    node: Node<Svc>,
}

impl std::fmt::Debug for ShmClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShmClient")
            .field("service", &self.service)
            .field("token", &self.token)
            .finish_non_exhaustive()
    }
}

/// Clients made by this process so far (the low half of a token).
static NEXT_CLIENT: AtomicU64 = AtomicU64::new(0);

impl ShmClient {
    /// Connects to `service` of the running server `shm://name`;
    /// [`ShmError::Unavailable`] if there is none.
    pub fn connect(name: &str, service: &str) -> Result<Self> {
        let endpoints = Endpoints::new(name, service)?;
        let unavailable = |part: &str, e: &dyn std::fmt::Debug| {
            ShmError::Unavailable(format!(
                "no {service} server at shm://{name} (iceoryx2, opening {part}: {e:?})"
            ))
        };
        let node = node()?;
        let client = node
            .service_builder(&endpoints.call()?)
            .request_response::<[u8], [u8]>()
            .request_user_header::<RequestHeader>()
            .open()
            .map_err(|e| unavailable("call", &e))?
            .client_builder()
            .initial_max_slice_len(INITIAL_SLICE_LEN)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(iox("client port"))?;
        let wake_server = node
            .service_builder(&endpoints.requests()?)
            .event()
            .open()
            .map_err(|e| unavailable("requests", &e))?
            .notifier_builder()
            .create()
            .map_err(iox("request notifier"))?;
        let token = (u64::from(std::process::id()) << 32)
            | (NEXT_CLIENT.fetch_add(1, Ordering::Relaxed) & 0xffff_ffff);
        let responses = node
            .service_builder(&endpoints.response(token)?)
            .event()
            .max_listeners(1)
            .max_notifiers(4)
            .create()
            .map_err(iox("response event"))?
            .listener_builder()
            .create()
            .map_err(iox("response listener"))?;
        Ok(ShmClient {
            client,
            wake_server,
            responses,
            token,
            service: service.to_string(),
            node,
        })
    }

    /// Sends `request`, waits up to `timeout` for the answer, returns the reply bytes. While
    /// it waits, the resources of dead nodes are cleaned up every [`DEAD_SERVER_CHECK`], so a
    /// server that was killed is noticed within about that long rather than at the timeout.
    /// [`ShmError::Timeout`] if none came in time (a late answer is dropped, not returned
    /// by a later call), [`ShmError::Unavailable`] if the server went away.
    pub fn call(&self, request: &[u8], timeout: Duration) -> Result<Vec<u8>> {
        let mut loan = self.client.loan_slice_uninit(request.len()).map_err(|e| {
            ShmError::TooLarge(format!(
                "request of {} bytes cannot be sent: {e:?}",
                request.len()
            ))
        })?;
        loan.user_header_mut().client = self.token;
        let pending = loan
            .write_from_slice(request)
            .send()
            .map_err(iox("send request"))?;
        self.wake_server.notify().map_err(iox("wake server"))?;
        let deadline = Instant::now() + timeout;
        let mut next_check = Instant::now() + DEAD_SERVER_CHECK;
        loop {
            // Looked at before receiving: the server closes the request right after
            // answering, so a closed request's answer is already there to receive.
            let connected = pending.is_connected();
            if let Some(response) = pending.receive().map_err(iox("receive response"))? {
                return Ok(response.payload().to_vec());
            }
            if !connected {
                return Err(ShmError::Unavailable(format!(
                    "the {} server went away",
                    self.service
                )));
            }
            let now = Instant::now();
            let left = deadline.saturating_duration_since(now);
            if left.is_zero() {
                return Err(ShmError::Timeout(timeout));
            }
            // A server killed with SIGKILL never closes the request: its node is only known to
            // be dead once someone removes its stale resources, which disconnects the request.
            if now >= next_check {
                let _ = self.node.try_cleanup_dead_nodes();
                next_check = now + DEAD_SERVER_CHECK;
                continue;
            }
            match self
                .responses
                .timed_wait(|_| {}, left.min(next_check - now))
            {
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(iox("wait for response")(e)),
            }
        }
    }
}
