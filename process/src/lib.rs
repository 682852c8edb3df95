//! foundobj-process: what the process binaries (`foundobj`, `reward-server`, `learner`,
//! `actor`) share — logging to stderr (`--log-format`), fail points, and a stop flag raised by
//! SIGINT or SIGTERM (a second signal exits at once, after an optional last word) —, the
//! `/metrics` endpoint of every process ([`metrics`]), [`netns`], separate network hosts on one
//! machine for the multi-host runs, and [`threads`], the threads of each process of a run on
//! one machine.

pub mod metrics;
pub mod netns;
pub mod threads;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// How a process logs (`--log-format`, DESIGN §7).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines (coloured only on a terminal).
    #[default]
    Text,
    /// One JSON object per event.
    Json,
}

impl LogFormat {
    /// The flag's value (`text`, `json`), to pass the format on to child processes.
    pub fn as_str(self) -> &'static str {
        match self {
            LogFormat::Text => "text",
            LogFormat::Json => "json",
        }
    }
}

/// The exit status of a process whose run failed for good (a task that failed the same way
/// on every try): `foundobj train` stops the run instead of restarting the process.
pub const EXIT_RUN_FAILED: i32 = 3;

/// How processes talk: the two transports of every service (DESIGN §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Transport {
    /// iceoryx2 shared memory (`shm://NAME`), between processes of one machine.
    Shm,
    /// gRPC (`HOST:PORT`), between machines or over loopback.
    Grpc,
}

impl Transport {
    /// The name the flags and reports use (`shm`, `grpc`).
    pub fn as_str(self) -> &'static str {
        match self {
            Transport::Shm => "shm",
            Transport::Grpc => "grpc",
        }
    }
}

/// The environment variable with which `foundobj train`'s supervisor arms fail points (the
/// `FAILPOINTS` syntax of the `fail` crate) for the first start of its child `name` alone:
/// `FOUNDOBJ_FAILPOINTS_LEARNER`, `FOUNDOBJ_FAILPOINTS_REWARD_SERVER`,
/// `FOUNDOBJ_FAILPOINTS_ACTOR_0`, …
pub fn child_failpoints_variable(name: &str) -> String {
    format!(
        "FOUNDOBJ_FAILPOINTS_{}",
        name.to_ascii_uppercase().replace('-', "_")
    )
}

/// The format [`init_tracing`] set up (text before it runs).
static FORMAT: std::sync::OnceLock<LogFormat> = std::sync::OnceLock::new();

/// The format this process logs in.
pub fn log_format() -> LogFormat {
    FORMAT.get().copied().unwrap_or_default()
}

/// Logs to stderr in `format`, filtered by `RUST_LOG` (default `info`). Text is coloured only
/// when stderr is a terminal, so that log files (a supervised run's `logs/`) hold plain text.
pub fn init_tracing(format: LogFormat) {
    use std::io::IsTerminal;
    let _ = FORMAT.set(format);
    let builder = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr);
    match format {
        LogFormat::Text => builder.with_ansi(std::io::stderr().is_terminal()).init(),
        LogFormat::Json => builder.json().init(),
    }
}

/// Arms the fail points named by the `FAILPOINTS` environment variable (none when it is
/// unset; the crash-safety tests set it, e.g. `checkpoint-weights-written=1*off->return`
/// aborts the process inside the second checkpoint write). Keep the guard for the process's
/// lifetime.
pub fn failpoints() -> fail::FailScenario<'static> {
    fail::FailScenario::setup()
}

/// A flag set by the first SIGINT or SIGTERM; the second one exits with status 130.
pub fn stop_on_signals() -> std::io::Result<Arc<AtomicBool>> {
    stop_on_signals_then(|| {})
}

/// [`stop_on_signals`] that calls `before_exit` when the second signal makes the process exit
/// at once (the supervisor kills its children's process groups there).
pub fn stop_on_signals_then(before_exit: fn()) -> std::io::Result<Arc<AtomicBool>> {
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
