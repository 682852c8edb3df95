//! Prometheus metrics of a process and its `GET /metrics` endpoint (DESIGN §7): the reward
//! server, the learner and every actor serve one when started with `--metrics-addr`, so that
//! a dashboard sees the whole run.
//!
//! [`Exporter`] holds what the learner and the actors export: seconds by phase (their share of
//! the time split of `metrics.csv`), event counters and current values, each one metric family
//! with a label. [`serve`] answers `GET /metrics` with any renderer (the reward server brings
//! its own registry).

use std::net::SocketAddr;
use std::sync::Arc;

use prometheus::{CounterVec, Encoder, GaugeVec, Opts, Registry, TextEncoder};

/// The time-split columns of a run's `metrics.csv` (seconds per iteration) that follow its
/// older columns: the learner's phases, the rollouts', the reward server's and the actors'.
/// With the older `update_s` they are the whole split ([`time_split`]).
pub const PHASE_COLUMNS: [&str; 17] = [
    "plan_s",
    "prepare_s",
    "features_s",
    "wait_s",
    "store_s",
    "diagnostics_s",
    "checkpoint_s",
    "eval_s",
    "rollout_policy_s",
    "rollout_reward_s",
    "score_queue_s",
    "score_eligibility_s",
    "score_center_field_s",
    "score_cut_cost_s",
    "actor_prepare_s",
    "actor_task_wait_s",
    "actor_submit_s",
];

/// Every time-split column of `metrics.csv`, in the order `foundobj bench rollout` prints
/// them; the learner exports them as its phases (without `_s`).
pub fn time_split() -> impl Iterator<Item = &'static str> {
    let (learner, rest) = PHASE_COLUMNS.split_at(4);
    learner
        .iter()
        .copied()
        .chain(["update_s"])
        .chain(rest.iter().copied())
}

/// Renders the metrics in Prometheus' text format.
pub type Render = Arc<dyn Fn() -> String + Send + Sync>;

/// A metric could not be made or registered (a name Prometheus refuses).
#[derive(Debug, thiserror::Error)]
#[error("metrics: {0}")]
pub struct MetricsError(#[from] prometheus::Error);

/// Seconds by phase, counters and gauges of one process, named `PREFIX_phase_seconds_total
/// {phase}`, `PREFIX_events_total{event}` and `PREFIX_value{name}`.
#[derive(Debug, Clone)]
pub struct Exporter {
    registry: Registry,
    phases: CounterVec,
    events: CounterVec,
    values: GaugeVec,
}

impl Exporter {
    /// An exporter whose metric names start with `prefix` (e.g. `foundobj_learner`).
    pub fn new(prefix: &str) -> Result<Self, MetricsError> {
        let registry = Registry::new();
        let phases = CounterVec::new(
            Opts::new(
                format!("{prefix}_phase_seconds_total"),
                "Seconds spent by phase (metrics.csv's time split)",
            ),
            &["phase"],
        )?;
        let events = CounterVec::new(
            Opts::new(format!("{prefix}_events_total"), "Events counted, by kind"),
            &["event"],
        )?;
        let values = GaugeVec::new(
            Opts::new(format!("{prefix}_value"), "Current values, by name"),
            &["name"],
        )?;
        registry.register(Box::new(phases.clone()))?;
        registry.register(Box::new(events.clone()))?;
        registry.register(Box::new(values.clone()))?;
        Ok(Exporter {
            registry,
            phases,
            events,
            values,
        })
    }

    /// Adds `seconds` to `phase` (a negative or non-finite value counts as 0).
    pub fn add_seconds(&self, phase: &str, seconds: f64) {
        let s = if seconds.is_finite() {
            seconds.max(0.0)
        } else {
            0.0
        };
        self.phases.with_label_values(&[phase]).inc_by(s);
    }

    /// Counts `n` more `event`s.
    pub fn count(&self, event: &str, n: f64) {
        self.events.with_label_values(&[event]).inc_by(n.max(0.0));
    }

    /// Sets the current `name`.
    pub fn set(&self, name: &str, value: f64) {
        self.values.with_label_values(&[name]).set(value);
    }

    /// The metrics in Prometheus' text format.
    pub fn render(&self) -> String {
        render_registry(&self.registry)
    }

    /// The renderer [`serve`] and [`spawn`] take.
    pub fn renderer(&self) -> Render {
        let me = self.clone();
        Arc::new(move || me.render())
    }
}

/// `registry` in Prometheus' text format.
pub fn render_registry(registry: &Registry) -> String {
    let mut out = Vec::new();
    // Encoding into a Vec cannot fail for the text format.
    let _ = TextEncoder::new().encode(&registry.gather(), &mut out);
    String::from_utf8_lossy(&out).into_owned()
}

/// Serves `GET /metrics` with `render` on `listener` until `shutdown` resolves.
pub async fn serve(
    listener: tokio::net::TcpListener,
    render: Render,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let app = axum::Router::new().route(
        "/metrics",
        axum::routing::get(move || {
            let render = render.clone();
            async move { render() }
        }),
    );
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await
}

/// Binds `addr` on `runtime` and serves `GET /metrics` there for as long as the runtime runs;
/// the bound address (for port 0).
pub fn spawn(
    runtime: &tokio::runtime::Handle,
    addr: SocketAddr,
    render: Render,
) -> std::io::Result<SocketAddr> {
    let listener = runtime.block_on(tokio::net::TcpListener::bind(addr))?;
    let local = listener.local_addr()?;
    runtime.spawn(async move {
        if let Err(e) = serve(listener, render, std::future::pending()).await {
            tracing::warn!(error = %e, "metrics endpoint");
        }
    });
    tracing::info!(%local, "metrics at http://{local}/metrics");
    Ok(local)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_exporter_renders_phases_events_and_values() {
        let e = Exporter::new("foundobj_test").unwrap();
        e.add_seconds("update", 1.5);
        e.add_seconds("update", f64::NAN);
        e.count("trajectories", 12.0);
        e.set("iteration", 3.0);
        let text = e.render();
        assert!(
            text.contains("foundobj_test_phase_seconds_total{phase=\"update\"} 1.5"),
            "{text}"
        );
        assert!(text.contains("foundobj_test_events_total{event=\"trajectories\"} 12"));
        assert!(text.contains("foundobj_test_value{name=\"iteration\"} 3"));
    }

    #[test]
    fn the_endpoint_answers_get_metrics() {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .unwrap();
        let e = Exporter::new("foundobj_test").unwrap();
        e.count("tasks", 2.0);
        let addr = spawn(
            runtime.handle(),
            "127.0.0.1:0".parse().unwrap(),
            e.renderer(),
        )
        .unwrap();
        let body = {
            use std::io::{Read, Write};
            let mut s = std::net::TcpStream::connect(addr).unwrap();
            s.write_all(b"GET /metrics HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
                .unwrap();
            let mut out = String::new();
            s.read_to_string(&mut out).unwrap();
            out
        };
        assert!(body.starts_with("HTTP/1.1 200"), "{body}");
        assert!(
            body.contains("foundobj_test_events_total{event=\"tasks\"} 2"),
            "{body}"
        );
    }
}
