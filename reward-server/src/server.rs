//! A whole reward server: transports, metrics endpoint, periodic bank snapshots, and the
//! graceful shutdown that drains requests, snapshots banks and releases shared memory.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use foundobj_security::ServerSecurity;
use tokio::sync::watch;

use crate::handler::RewardHandler;
use crate::shm::{ShmConfig, ShmServer, start_server};
use crate::{grpc, metrics};
use foundobj_reward_client::error::{Error, Result};
use foundobj_scoring::snapshot;

pub use foundobj_shm::Listen;

/// How to run the server's transports and operations.
#[derive(Clone, Debug)]
pub struct ServerOptions {
    /// Where to listen (at least one).
    pub listen: Vec<Listen>,
    /// Prometheus `/metrics` address.
    pub metrics_addr: Option<SocketAddr>,
    /// Bank snapshot file: restored on start, written every `snapshot_every` and on shutdown.
    pub snapshot_path: Option<PathBuf>,
    /// Period of the snapshots.
    pub snapshot_every: Duration,
    /// Shared-memory limits.
    pub shm: ShmConfig,
    /// Concurrent gRPC streams per connection.
    pub max_concurrent_streams: u32,
    /// How long shutdown waits for answers in flight.
    pub drain_timeout: Duration,
    /// Token, TLS and rate limits of the gRPC listeners (a non-loopback one needs a token).
    pub security: ServerSecurity,
}

impl Default for ServerOptions {
    fn default() -> Self {
        ServerOptions {
            listen: Vec::new(),
            metrics_addr: None,
            snapshot_path: None,
            snapshot_every: Duration::from_secs(60),
            shm: ShmConfig::default(),
            max_concurrent_streams: 256,
            drain_timeout: Duration::from_secs(10),
            security: ServerSecurity::default(),
        }
    }
}

/// A started server.
#[derive(Debug)]
pub struct RunningServer {
    handler: Arc<RewardHandler>,
    grpc_addrs: Vec<SocketAddr>,
    metrics_addr: Option<SocketAddr>,
    stop: watch::Sender<bool>,
    tasks: Vec<tokio::task::JoinHandle<Result<()>>>,
    shm: Vec<ShmServer>,
    shm_runtime: ShmRuntime,
    options: ServerOptions,
}

/// The runtime the shared-memory requests are handled on, apart from the one that serves the
/// gRPC connections: on the shared one a same-machine actor's request waited for a worker
/// busy with remote callers' connections (under `bench load`'s 64 gRPC clients on 2 cores,
/// shared-memory p50 2.0 → 0.6 ms and p99 9.5 → 6.5 ms with it apart). Shut down in the
/// background when dropped, which is allowed in async code.
#[derive(Debug)]
struct ShmRuntime(Option<tokio::runtime::Runtime>);

impl ShmRuntime {
    /// The runtime's handle, starting it on first use.
    fn handle(&mut self) -> Result<tokio::runtime::Handle> {
        if self.0.is_none() {
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .thread_name("reward-shm")
                .build()
                .map_err(|e| Error::Internal(format!("the shared-memory runtime: {e}")))?;
            self.0 = Some(runtime);
        }
        Ok(self.0.as_ref().expect("started above").handle().clone())
    }
}

impl Drop for ShmRuntime {
    fn drop(&mut self) {
        if let Some(runtime) = self.0.take() {
            runtime.shutdown_background();
        }
    }
}

async fn stopped(mut rx: watch::Receiver<bool>) {
    let _ = rx.wait_for(|&s| s).await;
}

impl RunningServer {
    /// Restores the bank snapshot (if any) and starts every listener. A non-loopback gRPC
    /// address without a token is refused before anything starts.
    pub async fn start(handler: Arc<RewardHandler>, options: ServerOptions) -> Result<Self> {
        if options.listen.is_empty() {
            return Err(Error::invalid("no --listen address given"));
        }
        for listen in &options.listen {
            if let Listen::Grpc(addr) = listen {
                options.security.check_listen(*addr)?;
            }
        }
        if let Some(path) = &options.snapshot_path
            && let Some(banks) = snapshot::load(path)?
        {
            tracing::info!(path = %path.display(), scenes = banks.len(), "restoring bank snapshot");
            handler.core().restore_banks(banks)?;
        }
        let (stop, stop_rx) = watch::channel(false);
        let mut tasks = Vec::new();
        let mut grpc_addrs = Vec::new();
        let mut shm = Vec::new();
        let mut shm_runtime = ShmRuntime(None);
        for listen in &options.listen {
            match listen {
                Listen::Grpc(addr) => {
                    let (listener, local) = grpc::bind(*addr).await?;
                    tracing::info!(%local, "gRPC transport listening");
                    grpc_addrs.push(local);
                    tasks.push(tokio::spawn(grpc::serve(
                        handler.clone(),
                        listener,
                        options.max_concurrent_streams,
                        options.security.clone(),
                        stopped(stop_rx.clone()),
                    )));
                }
                Listen::Shm(name) => {
                    let (h, cfg, name) = (handler.clone(), options.shm.clone(), name.clone());
                    let runtime = shm_runtime.handle()?;
                    let server =
                        tokio::task::spawn_blocking(move || start_server(&name, h, runtime, cfg))
                            .await
                            .map_err(|e| Error::Internal(format!("shm start: {e}")))??;
                    shm.push(server);
                }
            }
        }
        let metrics_addr = match options.metrics_addr {
            Some(addr) => {
                let (listener, local) = grpc::bind(addr).await?;
                tracing::info!(%local, "metrics at http://{local}/metrics");
                let m = handler.metrics().clone();
                let done = stopped(stop_rx.clone());
                tasks.push(tokio::spawn(async move {
                    metrics::serve(m, listener, done)
                        .await
                        .map_err(|e| Error::Internal(format!("metrics endpoint: {e}")))
                }));
                Some(local)
            }
            None => None,
        };
        if let Some(path) = options.snapshot_path.clone() {
            let h = handler.clone();
            let every = options.snapshot_every.max(Duration::from_millis(10));
            let mut rx = stop_rx.clone();
            tasks.push(tokio::spawn(async move {
                let mut tick = tokio::time::interval(every);
                tick.tick().await;
                loop {
                    tokio::select! {
                        _ = tick.tick() => {}
                        _ = rx.wait_for(|&s| s) => return Ok(()),
                    }
                    let (h, path) = (h.clone(), path.clone());
                    let saved = tokio::task::spawn_blocking(move || {
                        snapshot::save(&path, &h.core().snapshot_banks())
                    })
                    .await;
                    match saved {
                        Ok(Ok(())) => tracing::debug!("bank snapshot written"),
                        Ok(Err(e)) => tracing::warn!(error = %e, "bank snapshot failed"),
                        Err(e) => tracing::warn!(error = %e, "bank snapshot task failed"),
                    }
                }
            }));
        }
        Ok(RunningServer {
            handler,
            grpc_addrs,
            metrics_addr,
            stop,
            tasks,
            shm,
            shm_runtime,
            options,
        })
    }

    /// The bound gRPC addresses, in `--listen` order.
    pub fn grpc_addrs(&self) -> &[SocketAddr] {
        &self.grpc_addrs
    }

    /// The bound metrics address.
    pub fn metrics_addr(&self) -> Option<SocketAddr> {
        self.metrics_addr
    }

    /// The handler.
    pub fn handler(&self) -> &Arc<RewardHandler> {
        &self.handler
    }

    /// Graceful shutdown: stop accepting, finish the requests in flight, score what is queued,
    /// write the final bank snapshot, release the shared memory.
    pub async fn shutdown(self) -> Result<()> {
        let _ = self.stop.send(true);
        let mut first_error = None;
        for t in self.tasks {
            match t.await {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    first_error.get_or_insert(e);
                }
                Err(e) => {
                    first_error.get_or_insert(Error::Internal(format!("server task: {e}")));
                }
            }
        }
        let grace = self.options.drain_timeout;
        let shm = self.shm;
        let mut shm_runtime = self.shm_runtime;
        let handler = self.handler.clone();
        tokio::task::spawn_blocking(move || -> Result<()> {
            for s in shm {
                s.stop(grace)?;
            }
            if let Some(runtime) = shm_runtime.0.take() {
                runtime.shutdown_timeout(grace);
            }
            handler.drain();
            Ok(())
        })
        .await
        .map_err(|e| Error::Internal(format!("shutdown: {e}")))??;
        if let Some(path) = &self.options.snapshot_path {
            snapshot::save(path, &self.handler.core().snapshot_banks())?;
            tracing::info!(path = %path.display(), "final bank snapshot written");
        }
        first_error.map_or(Ok(()), Err)
    }
}
