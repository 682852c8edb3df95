//! The shared-memory transport: the same prost-encoded RewardService calls over iceoryx2
//! request-response, bridged to tokio.
//!
//! `shm://NAME` names three kinds of iceoryx2 services:
//! * `NAME/reward/score`: request-response of `[u8]` (a [`pb::RewardRequest`] in, a
//!   [`pb::RewardReply`] out), the request carrying the client's token in a user header;
//! * `NAME/reward/requests`: an event a client fires after sending, which wakes the server;
//! * `NAME/reward/responses/<token>`: one event per client, which the server fires after
//!   answering, so that every client waits on its own event and nobody busy-polls.
//!
//! The server runs a dedicated thread that waits on the request event, takes every pending
//! request and spawns its handling on the tokio runtime; the task answers through the request
//! (ports are thread-safe) and fires the client's event. Stopping the server drops its ports
//! and node, which releases the shared memory.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use foundobj_proto::v1 as pb;
use iceoryx2::node::Node;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use pb::reward_reply::Result as Reply;
use prost::Message;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::handler::RewardHandler;

/// The iceoryx2 service flavour: thread-safe ports, so requests can be answered from tokio.
type Svc = ipc_threadsafe::Service;

/// The user header of every request: who is asking (selects the response event).
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("foundobj.v1.RewardShmHeader")]
pub struct RequestHeader {
    /// The client's token.
    pub client: u64,
}

/// Limits of the shared-memory transport.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ShmConfig {
    /// Most clients connected at once (64).
    pub max_clients: usize,
    /// Initial payload slice, bytes (64 KiB; grows by powers of two).
    pub initial_slice_len: usize,
    /// How often the server thread looks at its stop flag while idle, ms (50).
    pub poll_ms: u64,
}

impl Default for ShmConfig {
    fn default() -> Self {
        ShmConfig {
            max_clients: 64,
            initial_slice_len: 64 << 10,
            poll_ms: 50,
        }
    }
}

fn iox<E: std::fmt::Debug>(what: &'static str) -> impl Fn(E) -> Error {
    move |e| Error::Internal(format!("iceoryx2: {what}: {e:?}"))
}

fn service_name(name: &str) -> Result<ServiceName> {
    ServiceName::new(name).map_err(|e| Error::invalid(format!("shm name {name:?}: {e:?}")))
}

fn node() -> Result<Node<Svc>> {
    // iceoryx2 warns on every start that it found no config file (the defaults are meant);
    // keep its log to errors unless IOX2_LOG_LEVEL asks for more.
    set_log_level_from_env_or(LogLevel::Error);
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(iox("create node"))
}

/// Parses `shm://NAME`; `None` if `address` is not a shared-memory address.
pub fn parse_address(address: &str) -> Option<&str> {
    address.strip_prefix("shm://").filter(|n| !n.is_empty())
}

/// A running shared-memory server.
#[derive(Debug)]
pub struct ShmServer {
    name: String,
    stop: Arc<AtomicBool>,
    in_flight: Arc<AtomicUsize>,
    thread: Option<std::thread::JoinHandle<Result<()>>>,
}

impl ShmServer {
    /// Creates the services of `shm://name` and starts serving `handler` on `runtime`.
    /// Returns once the services exist (errors if they cannot be created).
    pub fn start(
        name: &str,
        handler: Arc<RewardHandler>,
        runtime: tokio::runtime::Handle,
        config: ShmConfig,
    ) -> Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let in_flight = Arc::new(AtomicUsize::new(0));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = {
            let (name, stop, in_flight) = (name.to_string(), stop.clone(), in_flight.clone());
            std::thread::Builder::new()
                .name("reward-shm".into())
                .spawn(move || serve(&name, handler, runtime, config, &stop, &in_flight, ready_tx))
                .map_err(|e| Error::Internal(format!("cannot start the shm thread: {e}")))?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(ShmServer {
                name: name.to_string(),
                stop,
                in_flight,
                thread: Some(thread),
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            Err(_) => Err(thread
                .join()
                .map_err(|_| Error::Internal("shm thread panicked".into()))?
                .err()
                .unwrap_or_else(|| Error::Internal("shm thread exited early".into()))),
        }
    }

    /// The `NAME` of `shm://NAME`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Stops taking requests, waits (up to `grace`) for the answers in flight, and releases
    /// the shared memory.
    pub fn stop(mut self, grace: Duration) -> Result<()> {
        self.stop.store(true, Ordering::Release);
        let result = match self.thread.take() {
            Some(t) => t
                .join()
                .map_err(|_| Error::Internal("shm thread panicked".into()))?,
            None => Ok(()),
        };
        let deadline = Instant::now() + grace;
        while self.in_flight.load(Ordering::Acquire) > 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(1));
        }
        result
    }
}

impl Drop for ShmServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

type Notifiers = Arc<Mutex<HashMap<u64, Arc<Notifier<Svc>>>>>;

fn serve(
    name: &str,
    handler: Arc<RewardHandler>,
    runtime: tokio::runtime::Handle,
    config: ShmConfig,
    stop: &AtomicBool,
    in_flight: &Arc<AtomicUsize>,
    ready: std::sync::mpsc::Sender<Result<()>>,
) -> Result<()> {
    let setup = || -> Result<_> {
        let node = node()?;
        // A server killed earlier leaves its node behind; free its resources first.
        let _ = node.try_cleanup_dead_nodes();
        let service = node
            .service_builder(&service_name(&format!("{name}/reward/score"))?)
            .request_response::<[u8], [u8]>()
            .request_user_header::<RequestHeader>()
            .max_clients(config.max_clients)
            .max_nodes(config.max_clients + 4)
            .open_or_create()
            .map_err(iox("request-response service"))?;
        let server = service
            .server_builder()
            .initial_max_slice_len(config.initial_slice_len)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(iox("server port"))?;
        let requests = node
            .service_builder(&service_name(&format!("{name}/reward/requests"))?)
            .event()
            .max_notifiers(config.max_clients + 2)
            .max_nodes(config.max_clients + 4)
            .open_or_create()
            .map_err(iox("request event"))?;
        let listener = requests
            .listener_builder()
            .create()
            .map_err(iox("request listener"))?;
        Ok((node, server, listener))
    };
    let (node, server, listener) = match setup() {
        Ok(parts) => {
            let _ = ready.send(Ok(()));
            parts
        }
        Err(e) => {
            let _ = ready.send(Err(e.clone()));
            return Err(e);
        }
    };
    tracing::info!(name, "shared-memory transport listening");
    let notifiers: Notifiers = Arc::default();
    let poll = Duration::from_millis(config.poll_ms.max(1));
    while !stop.load(Ordering::Acquire) {
        listener
            .timed_wait(|_| {}, poll)
            .map_err(iox("wait for requests"))?;
        while let Some(active) = server.receive().map_err(iox("receive"))? {
            let token = active.user_header().client;
            let notifier = match response_notifier(&node, name, token, &notifiers) {
                Ok(n) => n,
                Err(e) => {
                    tracing::warn!(token, error = %e, "client without a response event; request dropped");
                    continue;
                }
            };
            let bytes = active.payload().to_vec();
            let handler = handler.clone();
            let in_flight = in_flight.clone();
            let notifiers = notifiers.clone();
            in_flight.fetch_add(1, Ordering::AcqRel);
            runtime.spawn(async move {
                let reply = answer(&handler, &bytes).await;
                let sent = active
                    .loan_slice_uninit(reply.len())
                    .map_err(iox("loan response"))
                    .and_then(|r| {
                        r.write_from_slice(&reply)
                            .send()
                            .map_err(iox("send response"))
                    });
                drop(active);
                match sent {
                    Ok(()) => {
                        if !matches!(notifier.notify(), Ok(n) if n > 0) {
                            // The client is gone: forget its event.
                            lock(&notifiers).remove(&token);
                        }
                    }
                    Err(e) => tracing::warn!(token, error = %e, "answer not delivered"),
                }
                in_flight.fetch_sub(1, Ordering::AcqRel);
            });
        }
    }
    tracing::info!(name, "shared-memory transport stopped");
    Ok(())
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn response_event(token: u64, name: &str) -> String {
    format!("{name}/reward/responses/{token:016x}")
}

fn response_notifier(
    node: &Node<Svc>,
    name: &str,
    token: u64,
    notifiers: &Notifiers,
) -> Result<Arc<Notifier<Svc>>> {
    if let Some(n) = lock(notifiers).get(&token) {
        return Ok(n.clone());
    }
    let event = node
        .service_builder(&service_name(&response_event(token, name))?)
        .event()
        .open()
        .map_err(iox("open client event"))?;
    let notifier = Arc::new(
        event
            .notifier_builder()
            .create()
            .map_err(iox("client notifier"))?,
    );
    lock(notifiers).insert(token, notifier.clone());
    Ok(notifier)
}

/// Decodes, handles and encodes one call.
async fn answer(handler: &RewardHandler, bytes: &[u8]) -> Vec<u8> {
    let reply = match pb::RewardRequest::decode(bytes) {
        Ok(request) => handler.call(request, "shm", bytes.len()).await,
        Err(e) => Reply::Error(pb::RpcStatus {
            code: tonic::Code::InvalidArgument as i32,
            message: format!("malformed request ({} bytes): {e}", bytes.len()),
        }),
    };
    pb::RewardReply {
        result: Some(reply),
    }
    .encode_to_vec()
}

/// A blocking client of `shm://NAME` (one call at a time; make one per thread).
pub struct ShmClient {
    client: Client<Svc, [u8], RequestHeader, [u8], ()>,
    wake_server: Notifier<Svc>,
    responses: Listener<Svc>,
    token: u64,
    timeout: Duration,
    // Ports above refer to the node; it is dropped last.
    _node: Node<Svc>,
}

impl std::fmt::Debug for ShmClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShmClient")
            .field("token", &self.token)
            .finish_non_exhaustive()
    }
}

static NEXT_CLIENT: AtomicU64 = AtomicU64::new(0);

impl ShmClient {
    /// Connects to a running server at `shm://name`; calls give up after `timeout`.
    pub fn connect(name: &str, timeout: Duration) -> Result<Self> {
        let node = node()?;
        let service = node
            .service_builder(&service_name(&format!("{name}/reward/score"))?)
            .request_response::<[u8], [u8]>()
            .request_user_header::<RequestHeader>()
            .open()
            .map_err(|e| {
                Error::Unavailable(format!(
                    "no reward server at shm://{name} (iceoryx2: {e:?})"
                ))
            })?;
        let client = service
            .client_builder()
            .initial_max_slice_len(64 << 10)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(iox("client port"))?;
        let wake_server = node
            .service_builder(&service_name(&format!("{name}/reward/requests"))?)
            .event()
            .open()
            .map_err(iox("open request event"))?
            .notifier_builder()
            .create()
            .map_err(iox("request notifier"))?;
        let token = (u64::from(std::process::id()) << 32)
            | (NEXT_CLIENT.fetch_add(1, Ordering::Relaxed) & 0xffff_ffff);
        let responses = node
            .service_builder(&service_name(&response_event(token, name))?)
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
            timeout,
            _node: node,
        })
    }

    /// Sends one call and waits for its answer; a server-side error comes back as the
    /// [`Error`] of its status code.
    pub fn call(&self, request: &pb::RewardRequest) -> Result<Reply> {
        let bytes = request.encode_to_vec();
        let mut loan = self.client.loan_slice_uninit(bytes.len()).map_err(|e| {
            Error::invalid(format!(
                "request of {} bytes cannot be sent: {e:?}",
                bytes.len()
            ))
        })?;
        loan.user_header_mut().client = self.token;
        let pending = loan
            .write_from_slice(&bytes)
            .send()
            .map_err(iox("send request"))?;
        self.wake_server.notify().map_err(iox("wake server"))?;
        let deadline = Instant::now() + self.timeout;
        loop {
            if let Some(response) = pending.receive().map_err(iox("receive response"))? {
                let reply = pb::RewardReply::decode(response.payload())
                    .map_err(|e| Error::Internal(format!("malformed reply: {e}")))?;
                return match reply.result {
                    Some(Reply::Error(s)) => {
                        Err(Error::from_code(tonic::Code::from(s.code), s.message))
                    }
                    Some(r) => Ok(r),
                    None => Err(Error::Internal("empty reply".into())),
                };
            }
            if !pending.is_connected() {
                return Err(Error::Unavailable("the reward server went away".into()));
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(Error::Unavailable(format!(
                    "no answer from the reward server within {:?}",
                    self.timeout
                )));
            }
            self.responses
                .timed_wait(|_| {}, left)
                .map_err(iox("wait for response"))?;
        }
    }
}
