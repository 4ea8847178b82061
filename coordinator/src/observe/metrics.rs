//! Operations view of the task queue: a log line every few seconds (connected workers, queue
//! depth, evaluations/s) and an OpenMetrics text endpoint for Prometheus (`--metrics ADDR`,
//! `GET /metrics`), written by `prometheus-client`.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::Router;
use axum::extract::State;
use axum::http::{StatusCode, header};
use axum::response::IntoResponse;
use axum::routing::get;
use prometheus_client::collector::Collector;
use prometheus_client::encoding::{DescriptorEncoder, EncodeMetric};
use prometheus_client::metrics::counter::ConstCounter;
use prometheus_client::metrics::gauge::ConstGauge;
use prometheus_client::registry::Registry;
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

/// Whether a figure only grows (a counter, whose sample the encoding names `<name>_total`) or
/// goes up and down (a gauge).
#[derive(Debug, Clone, Copy)]
enum Kind {
    Gauge,
    Counter,
}

/// A figure's value: a count, or a rate or mean.
enum Value {
    Int(u64),
    Float(f64),
}

/// One figure of `/metrics`.
struct Figure {
    /// Its name (a counter's without the `_total` the encoding adds).
    name: &'static str,
    kind: Kind,
    help: &'static str,
    value: fn(&Snapshot) -> Value,
}

/// Every figure of `/metrics`, in the order they are served.
const FIGURES: &[Figure] = &[
    Figure {
        name: "precog_connected_workers",
        kind: Kind::Gauge,
        help: "Remote worker sessions connected.",
        value: |s| Value::Int(s.remote_workers as u64),
    },
    Figure {
        name: "precog_worker_slots",
        kind: Kind::Gauge,
        help: "Evaluation slots of all connected workers, local threads included.",
        value: |s| Value::Int(s.stats.threads as u64),
    },
    Figure {
        name: "precog_queue_depth",
        kind: Kind::Gauge,
        help: "Tasks waiting for a worker.",
        value: |s| Value::Int(s.stats.queued as u64),
    },
    Figure {
        name: "precog_tasks_leased",
        kind: Kind::Gauge,
        help: "Tasks being evaluated.",
        value: |s| Value::Int(s.stats.leased as u64),
    },
    Figure {
        name: "precog_evaluations",
        kind: Kind::Counter,
        help: "Evaluations completed with a valid result in this session.",
        value: |s| Value::Int(s.stats.completed),
    },
    Figure {
        name: "precog_evaluations_per_second",
        kind: Kind::Gauge,
        help: "Evaluations completed per second over the last ten seconds.",
        value: |s| Value::Float(s.per_second),
    },
    Figure {
        name: "precog_results_rejected",
        kind: Kind::Counter,
        help: "Worker results refused by validation.",
        value: |s| Value::Int(s.stats.rejected),
    },
    Figure {
        name: "precog_results_duplicate",
        kind: Kind::Counter,
        help: "Valid results that arrived after the first one for their task.",
        value: |s| Value::Int(s.stats.duplicates),
    },
    Figure {
        name: "precog_tasks_requeued",
        kind: Kind::Counter,
        help: "Leases returned to the queue (disconnect, silence, hand-back, rejection, failure).",
        value: |s| Value::Int(s.stats.requeued),
    },
    Figure {
        name: "precog_tasks_reissued",
        kind: Kind::Counter,
        help: "Copies of slow tasks given to idle workers.",
        value: |s| Value::Int(s.stats.reissued),
    },
    Figure {
        name: "precog_evaluation_failures",
        kind: Kind::Counter,
        help: "Evaluation failures reported by workers.",
        value: |s| Value::Int(s.stats.failures),
    },
    Figure {
        name: "precog_summary_results",
        kind: Kind::Counter,
        help: "Remote results without paths (summaries) received.",
        value: |s| Value::Int(s.stats.summary_results),
    },
    Figure {
        name: "precog_summary_result_bytes",
        kind: Kind::Counter,
        help: "Encoded bytes of the summary results received.",
        value: |s| Value::Int(s.stats.summary_bytes),
    },
    Figure {
        name: "precog_summary_result_bytes_max",
        kind: Kind::Gauge,
        help: "Largest summary result received, in encoded bytes.",
        value: |s| Value::Int(s.stats.summary_bytes_max),
    },
    Figure {
        name: "precog_summary_result_bytes_mean",
        kind: Kind::Gauge,
        help: "Mean encoded bytes per summary result.",
        value: |s| Value::Float(mean(s.stats.summary_bytes, s.stats.summary_results)),
    },
    Figure {
        name: "precog_results_verified",
        kind: Kind::Counter,
        help: "Remote results checked against a second evaluation.",
        value: |s| Value::Int(s.stats.verified),
    },
    Figure {
        name: "precog_result_disagreements",
        kind: Kind::Counter,
        help: "Results that disagreed with another evaluation of the same task.",
        value: |s| Value::Int(s.stats.disagreements),
    },
    Figure {
        name: "precog_workers_quarantined",
        kind: Kind::Counter,
        help: "Workers quarantined because a trusted evaluation contradicted their result.",
        value: |s| Value::Int(s.stats.quarantined),
    },
    Figure {
        name: "precog_workers_benched",
        kind: Kind::Counter,
        help: "Times a worker got no tasks for a while after too many hand-backs and failures.",
        value: |s| Value::Int(s.stats.benched),
    },
    Figure {
        name: "precog_connections_open",
        kind: Kind::Gauge,
        help: "Connections to the worker service open now.",
        value: |s| Value::Int(s.connections.open as u64),
    },
    Figure {
        name: "precog_connections_unauthenticated",
        kind: Kind::Gauge,
        help: "Open connections that have not passed the token and version gate.",
        value: |s| Value::Int(s.connections.unauthenticated as u64),
    },
    Figure {
        name: "precog_connections_refused",
        kind: Kind::Counter,
        help: "Connections closed by a cap (refused at accept, or evicted while unauthenticated).",
        value: |s| Value::Int(s.connections.refused),
    },
    Figure {
        name: "precog_connections_timed_out",
        kind: Kind::Counter,
        help: "Connections closed for not passing the gate within the handshake deadline.",
        value: |s| Value::Int(s.connections.timed_out),
    },
    Figure {
        name: "precog_message_bytes_in_use",
        kind: Kind::Gauge,
        help: "Bytes of worker messages being received or handled now (the message budget's fill).",
        value: |s| Value::Int(s.connections.message_bytes_in_use as u64),
    },
    Figure {
        name: "precog_message_bytes_budget",
        kind: Kind::Gauge,
        help: "The most bytes of worker messages held at once (--message-memory-mib).",
        value: |s| Value::Int(s.connections.message_bytes_budget as u64),
    },
    Figure {
        name: "precog_messages_refused",
        kind: Kind::Counter,
        help: "Worker messages refused because the message budget had no room for them in time.",
        value: |s| Value::Int(s.connections.messages_refused),
    },
    Figure {
        name: "precog_path_results",
        kind: Kind::Counter,
        help: "Remote results with full paths received (final front, knees, verifications).",
        value: |s| Value::Int(s.stats.path_results),
    },
    Figure {
        name: "precog_path_result_bytes",
        kind: Kind::Counter,
        help: "Encoded bytes of the results with full paths received.",
        value: |s| Value::Int(s.stats.path_bytes),
    },
];

/// A snapshot as a `prometheus-client` collector: every figure of [`FIGURES`] at that moment.
#[derive(Debug)]
struct Figures(Snapshot);

impl Collector for Figures {
    fn encode(&self, mut encoder: DescriptorEncoder<'_>) -> std::fmt::Result {
        for f in FIGURES {
            match (f.kind, (f.value)(&self.0)) {
                (Kind::Counter, Value::Int(v)) => figure(&mut encoder, f, ConstCounter::new(v))?,
                (Kind::Counter, Value::Float(v)) => figure(&mut encoder, f, ConstCounter::new(v))?,
                (Kind::Gauge, Value::Int(v)) => {
                    let v = i64::try_from(v).unwrap_or(i64::MAX);
                    figure(&mut encoder, f, ConstGauge::new(v))?;
                }
                (Kind::Gauge, Value::Float(v)) => figure(&mut encoder, f, ConstGauge::new(v))?,
            }
        }
        Ok(())
    }
}

/// Encode `metric` as the figure `f`: its `# HELP` and `# TYPE` lines, then its sample.
fn figure(
    encoder: &mut DescriptorEncoder<'_>,
    f: &Figure,
    metric: impl EncodeMetric,
) -> std::fmt::Result {
    metric.encode(encoder.encode_descriptor(f.name, f.help, None, metric.metric_type())?)
}

/// The OpenMetrics text exposition of `s` (which Prometheus reads), through `prometheus-client`.
pub fn render(s: &Snapshot) -> String {
    let mut registry = Registry::default();
    registry.register_collector(Box::new(Figures(s.clone())));
    let mut out = String::new();
    // Writing into a String cannot fail.
    let _ = prometheus_client::encoding::text::encode(&mut out, &registry);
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

/// The media type of the OpenMetrics text exposition format.
const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

/// Answer `GET /metrics` (and `GET /`) on `listener` with [`render`] until the runtime ends;
/// any other path is a 404.
pub fn serve(listener: TcpListener, monitor: Arc<Monitor>) {
    let app = Router::new()
        .route("/", get(exposition))
        .route("/metrics", get(exposition))
        .fallback(not_found)
        .with_state(monitor);
    tokio::spawn(async move {
        if let Err(error) = axum::serve(
            crate::observe::http::GuardedListener::new(listener, "metrics"),
            app,
        )
        .await
        {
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
                .contains("content-type: application/openmetrics-text; version=1.0.0"),
            "{text}"
        );
        for line in [
            "precog_connected_workers 2",
            "precog_queue_depth 7",
            "precog_evaluations_total 42",
            "# TYPE precog_evaluations_per_second gauge",
            "precog_summary_result_bytes_mean 1000.0",
            "precog_summary_result_bytes_max 1200",
            "# HELP precog_evaluations Evaluations completed with a valid result in this session.",
            "precog_message_bytes_budget 1000",
            "precog_message_bytes_in_use 0",
            "# TYPE precog_messages_refused counter",
            "precog_messages_refused_total 0",
        ] {
            assert!(text.contains(line), "{line} missing in {text}");
        }
        assert!(text.ends_with("# EOF\n"), "{text}");
        assert!(get("/other").await.starts_with("HTTP/1.1 404"));
    }
}
