//! Prometheus metrics of the reward server and the `/metrics` HTTP endpoint.

use std::sync::Arc;

use prometheus::{
    CounterVec, HistogramOpts, HistogramVec, IntCounterVec, IntGauge, IntGaugeVec, Opts, Registry,
};

use foundobj_reward_client::error::{Error, Result};

/// Every metric the server exports (one registry per server).
#[derive(Debug, Clone)]
pub struct Metrics {
    registry: Registry,
    requests: IntCounterVec,
    candidates: IntCounterVec,
    latency: HistogramVec,
    batch: HistogramVec,
    phases: CounterVec,
    bank_entries: IntGaugeVec,
    scenes: IntGauge,
}

fn metric<T: prometheus::core::Collector + Clone + 'static>(
    registry: &Registry,
    m: prometheus::Result<T>,
) -> Result<T> {
    let m = m.map_err(|e| Error::Internal(format!("metrics: {e}")))?;
    registry
        .register(Box::new(m.clone()))
        .map_err(|e| Error::Internal(format!("metrics: {e}")))?;
    Ok(m)
}

impl Metrics {
    /// A fresh registry with every metric registered.
    pub fn new() -> Result<Self> {
        let registry = Registry::new();
        let latency_buckets = prometheus::exponential_buckets(10e-6, 2.0, 18)
            .map_err(|e| Error::Internal(format!("metrics: {e}")))?;
        let batch_buckets = prometheus::exponential_buckets(1.0, 2.0, 12)
            .map_err(|e| Error::Internal(format!("metrics: {e}")))?;
        Ok(Metrics {
            requests: metric(
                &registry,
                IntCounterVec::new(
                    Opts::new(
                        "reward_requests_total",
                        "Requests by transport, method and status code",
                    ),
                    &["transport", "method", "code"],
                ),
            )?,
            phases: metric(
                &registry,
                CounterVec::new(
                    Opts::new(
                        "reward_phase_seconds_total",
                        "Scoring time by phase: queue (waiting for the scoring thread and for \
                         the batch to fill, summed over requests), eligibility, center_field \
                         (DBSCAN included), cut_cost (with the bank and the verdict)",
                    ),
                    &["phase"],
                ),
            )?,
            candidates: metric(
                &registry,
                IntCounterVec::new(
                    Opts::new("reward_candidates_total", "Candidates scored, by transport"),
                    &["transport"],
                ),
            )?,
            latency: metric(
                &registry,
                HistogramVec::new(
                    HistogramOpts::new(
                        "reward_request_seconds",
                        "Time to answer a request inside the server, by transport and method",
                    )
                    .buckets(latency_buckets),
                    &["transport", "method"],
                ),
            )?,
            batch: metric(
                &registry,
                HistogramVec::new(
                    HistogramOpts::new("reward_batch_candidates", "Candidates per scoring batch")
                        .buckets(batch_buckets),
                    &[],
                ),
            )?,
            bank_entries: metric(
                &registry,
                IntGaugeVec::new(
                    Opts::new("reward_bank_entries", "Masks in each scene's cost bank"),
                    &["scene"],
                ),
            )?,
            scenes: metric(
                &registry,
                IntGauge::new("reward_scenes_loaded", "Scenes loaded"),
            )?,
            registry,
        })
    }

    /// Counts one answered request and its latency.
    pub fn observe_request(&self, transport: &str, method: &str, code: tonic::Code, seconds: f64) {
        self.requests
            .with_label_values(&[transport, method, &format!("{code:?}")])
            .inc();
        self.latency
            .with_label_values(&[transport, method])
            .observe(seconds);
    }

    /// Counts scored candidates.
    pub fn observe_candidates(&self, transport: &str, n: usize) {
        self.candidates
            .with_label_values(&[transport])
            .inc_by(n as u64);
    }

    /// Records one batch's size.
    pub fn observe_batch(&self, candidates: usize) {
        self.batch
            .with_label_values(&[] as &[&str])
            .observe(candidates as f64);
    }

    /// Adds one batch's seconds by phase (its requests' queueing summed).
    pub fn observe_phases(&self, p: &foundobj_scoring::ScorePhases) {
        for (phase, seconds) in [
            ("queue", p.queue_s),
            ("eligibility", p.eligibility_s),
            ("center_field", p.center_field_s),
            ("cut_cost", p.cut_cost_s),
        ] {
            self.phases
                .with_label_values(&[phase])
                .inc_by(seconds.max(0.0));
        }
    }

    /// Sets a scene's bank size.
    pub fn set_bank_len(&self, scene: &str, len: usize) {
        self.bank_entries
            .with_label_values(&[scene])
            .set(len as i64);
    }

    /// Sets the number of loaded scenes.
    pub fn set_scenes(&self, n: usize) {
        self.scenes.set(n as i64);
    }

    /// The metrics in Prometheus' text format.
    pub fn render(&self) -> String {
        foundobj_process::metrics::render_registry(&self.registry)
    }
}

/// Serves `GET /metrics` on `listener` until `shutdown` resolves.
pub async fn serve(
    metrics: Arc<Metrics>,
    listener: tokio::net::TcpListener,
    shutdown: impl std::future::Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    foundobj_process::metrics::serve(listener, Arc::new(move || metrics.render()), shutdown).await
}
