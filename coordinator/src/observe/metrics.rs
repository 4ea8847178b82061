//! Operations view of the task queue: a log line every few seconds (connected workers, queue
//! depth, evaluations/s) and a Prometheus text endpoint (`--metrics ADDR`, `GET /metrics`).

use std::collections::VecDeque;
use std::fmt::Write as _;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::Router;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use axum::routing::get;
use tokio::net::TcpListener;
use tracing::{info, warn};

use crate::dispatch::connections::{ConnectionCounts, ConnectionStats};
use crate::dispatch::scheduler::Stats;

/// Where the figures come from: the queue's statistics.
pub type StatsFn = dyn Fn() -> Stats + Send + Sync;

/// The current figures: the queue's statistics and the recent evaluation rate.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Snapshot {
    /// The queue's counters and gauges.
    pub stats: Stats,
    /// Remote worker sessions (the local pool excluded).
    pub remote_workers: usize,
    /// Evaluations per second over the last ten seconds or so.
    pub per_second: f64,
    /// The worker service's connections (zeros without a service).
    pub connections: ConnectionCounts,
}

/// Samples the queue once a second and keeps the recent completion counts.
pub struct Monitor {
    stats: Box<StatsFn>,
    local_workers: usize,
    connections: Option<Arc<ConnectionStats>>,
    samples: Mutex<VecDeque<(Instant, u64)>>,
}

impl std::fmt::Debug for Monitor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Monitor")
            .field("local_workers", &self.local_workers)
            .finish_non_exhaustive()
    }
}

/// Seconds of history the rate is computed over.
const WINDOW: Duration = Duration::from_secs(10);

impl Monitor {
    /// A monitor of `stats`; `local_workers` sessions of the queue are local pools, not remote;
    /// `connections` are the worker service's listener counters, when it runs.
    pub fn new(
        stats: Box<StatsFn>,
        local_workers: usize,
        connections: Option<Arc<ConnectionStats>>,
    ) -> Arc<Self> {
        Arc::new(Monitor {
            stats,
            local_workers,
            connections,
            samples: Mutex::new(VecDeque::new()),
        })
    }

    /// The figures now.
    pub fn snapshot(&self) -> Snapshot {
        let stats = (self.stats)();
        let now = Instant::now();
        let mut samples = self.samples.lock().unwrap_or_else(|e| e.into_inner());
        samples.push_back((now, stats.completed));
        while samples.len() > 2 && now.duration_since(samples[1].0) >= WINDOW {
            samples.pop_front();
        }
        let per_second = match samples.front() {
            Some(&(at, done)) if now.duration_since(at) > Duration::from_millis(100) => {
                stats.completed.saturating_sub(done) as f64 / now.duration_since(at).as_secs_f64()
            }
            _ => 0.0,
        };
        Snapshot {
            remote_workers: stats.workers.saturating_sub(self.local_workers),
            stats,
            per_second,
            connections: self
                .connections
                .as_ref()
                .map(|c| c.counts())
                .unwrap_or_default(),
        }
    }

    /// Sample every second and log the figures every `log_every` while remote workers are
    /// connected, until the runtime ends.
    pub fn spawn_logger(self: &Arc<Self>, log_every: Duration) {
        let me = Arc::clone(self);
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(Duration::from_secs(1));
            let mut last_log = Instant::now();
            loop {
                tick.tick().await;
                let s = me.snapshot();
                // Without remote workers the progress lines say it all; /metrics has the rest.
                if last_log.elapsed() >= log_every && s.remote_workers > 0 {
                    last_log = Instant::now();
                    info!(
                        workers = s.remote_workers,
                        slots = s.stats.threads,
                        queued = s.stats.queued,
                        leased = s.stats.leased,
                        evaluations = s.stats.completed,
                        per_second = format!("{:.1}", s.per_second),
                        rejected = s.stats.rejected,
                        requeued = s.stats.requeued,
                        "queue"
                    );
                }
            }
        });
    }
}

/// The Prometheus text exposition of `s`.
pub fn render(s: &Snapshot) -> String {
    let mut out = String::new();
    let mut metric = |name: &str, kind: &str, help: &str, value: String| {
        let _ = writeln!(out, "# HELP {name} {help}");
        let _ = writeln!(out, "# TYPE {name} {kind}");
        let _ = writeln!(out, "{name} {value}");
    };
    let st = &s.stats;
    metric(
        "precog_connected_workers",
        "gauge",
        "Remote worker sessions connected.",
        s.remote_workers.to_string(),
    );
    metric(
        "precog_worker_slots",
        "gauge",
        "Evaluation slots of all connected workers, local threads included.",
        st.threads.to_string(),
    );
    metric(
        "precog_queue_depth",
        "gauge",
        "Tasks waiting for a worker.",
        st.queued.to_string(),
    );
    metric(
        "precog_tasks_leased",
        "gauge",
        "Tasks being evaluated.",
        st.leased.to_string(),
    );
    metric(
        "precog_evaluations_total",
        "counter",
        "Evaluations completed with a valid result in this session.",
        st.completed.to_string(),
    );
    metric(
        "precog_evaluations_per_second",
        "gauge",
        "Evaluations completed per second over the last ten seconds.",
        format!("{:.3}", s.per_second),
    );
    metric(
        "precog_results_rejected_total",
        "counter",
        "Worker results refused by validation.",
        st.rejected.to_string(),
    );
    metric(
        "precog_results_duplicate_total",
        "counter",
        "Valid results that arrived after the first one for their task.",
        st.duplicates.to_string(),
    );
    metric(
        "precog_tasks_requeued_total",
        "counter",
        "Leases returned to the queue (disconnect, silence, hand-back, rejection, failure).",
        st.requeued.to_string(),
    );
    metric(
        "precog_tasks_reissued_total",
        "counter",
        "Copies of slow tasks given to idle workers.",
        st.reissued.to_string(),
    );
    metric(
        "precog_evaluation_failures_total",
        "counter",
        "Evaluation failures reported by workers.",
        st.failures.to_string(),
    );
    metric(
        "precog_summary_results_total",
        "counter",
        "Remote results without paths (summaries) received.",
        st.summary_results.to_string(),
    );
    metric(
        "precog_summary_result_bytes_total",
        "counter",
        "Encoded bytes of the summary results received.",
        st.summary_bytes.to_string(),
    );
    metric(
        "precog_summary_result_bytes_max",
        "gauge",
        "Largest summary result received, in encoded bytes.",
        st.summary_bytes_max.to_string(),
    );
    metric(
        "precog_summary_result_bytes_mean",
        "gauge",
        "Mean encoded bytes per summary result.",
        format!("{:.1}", mean(st.summary_bytes, st.summary_results)),
    );
    metric(
        "precog_results_verified_total",
        "counter",
        "Remote results checked against a second evaluation.",
        st.verified.to_string(),
    );
    metric(
        "precog_result_disagreements_total",
        "counter",
        "Results that disagreed with another evaluation of the same task.",
        st.disagreements.to_string(),
    );
    metric(
        "precog_workers_quarantined_total",
        "counter",
        "Workers quarantined because a trusted evaluation contradicted their result.",
        st.quarantined.to_string(),
    );
    metric(
        "precog_workers_benched_total",
        "counter",
        "Times a worker got no tasks for a while after too many hand-backs and failures.",
        st.benched.to_string(),
    );
    let c = &s.connections;
    metric(
        "precog_connections_open",
        "gauge",
        "Connections to the worker service open now.",
        c.open.to_string(),
    );
    metric(
        "precog_connections_unauthenticated",
        "gauge",
        "Open connections that have not passed the token and version gate.",
        c.unauthenticated.to_string(),
    );
    metric(
        "precog_connections_refused_total",
        "counter",
        "Connections closed by a cap (refused at accept, or evicted while unauthenticated).",
        c.refused.to_string(),
    );
    metric(
        "precog_connections_timed_out_total",
        "counter",
        "Connections closed for not passing the gate within the handshake deadline.",
        c.timed_out.to_string(),
    );
    metric(
        "precog_message_bytes_in_use",
        "gauge",
        "Bytes of worker messages being received or handled now (the message budget's fill).",
        c.message_bytes_in_use.to_string(),
    );
    metric(
        "precog_message_bytes_budget",
        "gauge",
        "The most bytes of worker messages held at once (--message-memory-mib).",
        c.message_bytes_budget.to_string(),
    );
    metric(
        "precog_messages_refused_total",
        "counter",
        "Worker messages refused because the message budget had no room for them in time.",
        c.messages_refused.to_string(),
    );
    metric(
        "precog_path_results_total",
        "counter",
        "Remote results with full paths received (final front, knees, verifications).",
        st.path_results.to_string(),
    );
    metric(
        "precog_path_result_bytes_total",
        "counter",
        "Encoded bytes of the results with full paths received.",
        st.path_bytes.to_string(),
    );
    out
}

/// `total / count`, 0 when nothing was counted.
fn mean(total: u64, count: u64) -> f64 {
    if count == 0 {
        0.0
    } else {
        total as f64 / count as f64
    }
}

/// The media type of the Prometheus text exposition format.
const CONTENT_TYPE: &str = "text/plain; version=0.0.4";

/// Answer `GET /metrics` (and `GET /`) on `listener` with [`render`] until the runtime ends;
/// any other path is a 404.
pub fn serve(listener: TcpListener, monitor: Arc<Monitor>) {
    let app = Router::new()
        .route("/", get(exposition))
        .route("/metrics", get(exposition))
        .fallback(not_found)
        .with_state(monitor);
    tokio::spawn(async move {
        if let Err(error) = axum::serve(listener, app).await {
            warn!(%error, "the metrics server stopped");
        }
    });
}

async fn exposition(State(monitor): State<Arc<Monitor>>) -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, CONTENT_TYPE)],
        render(&monitor.snapshot()),
    )
}

async fn not_found() -> impl IntoResponse {
    (
        StatusCode::NOT_FOUND,
        [(header::CONTENT_TYPE, CONTENT_TYPE)],
        "not found: GET /metrics\n",
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dispatch::message_budget::MessageBudget;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    use tokio::net::TcpStream;

    #[tokio::test]
    async fn metrics_endpoint_serves_the_queue_figures() {
        let connections = Arc::new(ConnectionStats::default());
        connections.watch_budget(MessageBudget::new(1000, 100, Duration::from_millis(10)));
        let monitor = Monitor::new(
            Box::new(|| Stats {
                workers: 3,
                queued: 7,
                completed: 42,
                summary_results: 4,
                summary_bytes: 4000,
                summary_bytes_max: 1200,
                ..Stats::default()
            }),
            1,
            Some(connections),
        );
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        serve(listener, monitor);
        let get = |path: &'static str| async move {
            let mut s = TcpStream::connect(addr).await.unwrap();
            s.write_all(
                format!("GET {path} HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").as_bytes(),
            )
            .await
            .unwrap();
            let mut text = String::new();
            s.read_to_string(&mut text).await.unwrap();
            text
        };
        let text = get("/metrics").await;
        assert!(text.starts_with("HTTP/1.1 200 OK"), "{text}");
        assert!(
            text.to_ascii_lowercase()
                .contains("content-type: text/plain; version=0.0.4"),
            "{text}"
        );
        for line in [
            "precog_connected_workers 2",
            "precog_queue_depth 7",
            "precog_evaluations_total 42",
            "# TYPE precog_evaluations_per_second gauge",
            "precog_summary_result_bytes_mean 1000.0",
            "precog_summary_result_bytes_max 1200",
            "precog_message_bytes_budget 1000",
            "precog_message_bytes_in_use 0",
            "# TYPE precog_messages_refused_total counter",
        ] {
            assert!(text.contains(line), "{line} missing in {text}");
        }
        assert!(get("/other").await.starts_with("HTTP/1.1 404"));
    }
}
