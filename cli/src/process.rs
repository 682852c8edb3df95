//! What the process binaries (`foundobj`, `learner`, `actor`) share: logging to stderr and a stop flag
//! raised by SIGINT or SIGTERM (a second signal exits at once, after an optional last word).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Logs to stderr, filtered by `RUST_LOG` (default `info`).
pub fn init_tracing() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
}

/// Arms the fail points named by the `FAILPOINTS` environment variable (none when it is
/// unset; the crash-safety tests set it, e.g. `checkpoint-weights-written=1*off->return`
/// aborts the process inside the second checkpoint write). Keep the guard for the process's
/// lifetime.
pub fn failpoints() -> fail::FailScenario<'static> {
    fail::FailScenario::setup()
}

/// A flag set by the first SIGINT or SIGTERM; the second one exits with status 130.
pub fn stop_on_signals() -> anyhow::Result<Arc<AtomicBool>> {
    stop_on_signals_then(|| {})
}

/// [`stop_on_signals`] that calls `before_exit` when the second signal makes the process exit
/// at once (the supervisor kills its children's process groups there).
pub fn stop_on_signals_then(before_exit: fn()) -> anyhow::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_io()
        .build()?;
    let flag = stop.clone();
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            runtime.block_on(async move {
                use tokio::signal::unix::{SignalKind, signal};
                let (Ok(mut int), Ok(mut term)) = (
                    signal(SignalKind::interrupt()),
                    signal(SignalKind::terminate()),
                ) else {
                    return;
                };
                for n in 0.. {
                    tokio::select! {
                        _ = int.recv() => {}
                        _ = term.recv() => {}
                    }
                    if n > 0 {
                        before_exit();
                        std::process::exit(130);
                    }
                    tracing::info!("stopping (signal again to exit at once)");
                    flag.store(true, Ordering::Release);
                }
            });
        })?;
    Ok(stop)
}
