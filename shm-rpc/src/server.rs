//! The server side: a thread that waits for requests and hands them to tokio.

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::ShmHandler;
use crate::config::ShmConfig;
use crate::error::{Result, ShmError};
use crate::ports::{Endpoints, RequestHeader, Svc, iox, node};

/// A running shared-memory server of one service.
#[derive(Debug)]
pub struct ShmServer {
    name: String,
    stop: Arc<AtomicBool>,
    in_flight: Arc<AtomicUsize>,
    thread: Option<std::thread::JoinHandle<Result<()>>>,
}

impl ShmServer {
    /// Creates `{name}/{service}/call`, `{name}/{service}/requests` (event) and answers on
    /// `{name}/{service}/responses/{token:016x}`, every request handled by `handler` as a
    /// task on `runtime`. Returns once the services exist (errors if they cannot be
    /// created); first frees what servers killed earlier left behind.
    pub fn start(
        name: &str,
        service: &str,
        handler: Arc<dyn ShmHandler>,
        runtime: tokio::runtime::Handle,
        config: ShmConfig,
    ) -> Result<Self> {
        let endpoints = Endpoints::new(name, service)?;
        let stop = Arc::new(AtomicBool::new(false));
        let in_flight = Arc::new(AtomicUsize::new(0));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = {
            let (stop, in_flight) = (stop.clone(), in_flight.clone());
            std::thread::Builder::new()
                .name(format!("shm-{service}"))
                .spawn(move || {
                    let served = serve(
                        &endpoints, handler, runtime, config, &stop, &in_flight, ready_tx,
                    );
                    if let Err(e) = &served {
                        tracing::error!(name = %endpoints.name, service = %endpoints.service, error = %e, "shared-memory transport failed");
                    }
                    served
                })
                .map_err(|e| ShmError::Internal(format!("cannot start the shm thread: {e}")))?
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
                .map_err(|_| ShmError::Internal("shm thread panicked".into()))?
                .err()
                .unwrap_or_else(|| ShmError::Internal("shm thread exited early".into()))),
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
                .map_err(|_| ShmError::Internal("shm thread panicked".into()))?,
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

/// The response notifiers of the clients seen so far, by token.
type Notifiers = Arc<Mutex<HashMap<u64, Arc<Notifier<Svc>>>>>;

/// The server thread: sets up the ports, reports `ready`, then serves until `stop`.
fn serve(
    endpoints: &Endpoints,
    handler: Arc<dyn ShmHandler>,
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
            .service_builder(&endpoints.call()?)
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
            .service_builder(&endpoints.requests()?)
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
    let (name, service) = (endpoints.name.as_str(), endpoints.service.as_str());
    tracing::info!(name, service, "shared-memory transport listening");
    let notifiers: Notifiers = Arc::default();
    let poll = Duration::from_millis(config.poll_ms.max(1));
    while !stop.load(Ordering::Acquire) {
        // A signal (SIGSTOP/SIGCONT, a profiler's) interrupts the wait; that is no reason to
        // stop serving (the thread's end takes the services with it, and every client finds
        // nothing at the name while the process lives on).
        match listener.timed_wait(|_| {}, poll) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
            Err(e) => return Err(iox("wait for requests")(e)),
        }
        while let Some(active) = server.receive().map_err(iox("receive"))? {
            let token = active.user_header().client;
            let notifier = match response_notifier(&node, endpoints, token, &notifiers) {
                Ok(n) => n,
                Err(e) => {
                    tracing::warn!(service, token, error = %e, "client without a response event; request dropped");
                    continue;
                }
            };
            let request = active.payload().to_vec();
            let handler = handler.clone();
            let in_flight = in_flight.clone();
            let notifiers = notifiers.clone();
            in_flight.fetch_add(1, Ordering::AcqRel);
            let service = endpoints.service.clone();
            runtime.spawn(async move {
                // Called on the runtime, so that even the synchronous part of `handle`
                // stays off this thread.
                let reply = handler.handle(request).await;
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
                    Err(e) => tracing::warn!(service, token, error = %e, "answer not delivered"),
                }
                in_flight.fetch_sub(1, Ordering::AcqRel);
            });
        }
    }
    tracing::info!(name, service, "shared-memory transport stopped");
    Ok(())
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The notifier of client `token`'s response event (opened on its first request).
fn response_notifier(
    node: &Node<Svc>,
    endpoints: &Endpoints,
    token: u64,
    notifiers: &Notifiers,
) -> Result<Arc<Notifier<Svc>>> {
    if let Some(n) = lock(notifiers).get(&token) {
        return Ok(n.clone());
    }
    let event = node
        .service_builder(&endpoints.response(token)?)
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
