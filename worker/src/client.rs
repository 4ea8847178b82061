//! `worker --connect`: connect out to a coordinator, keep as many tasks in flight as there are
//! evaluation threads, report results, heartbeat, reconnect with backoff when the coordinator goes
//! away, and on SIGTERM finish (or hand back) what is running before leaving.

use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use precog_proto::v1::coordinator_client::CoordinatorClient;
use precog_proto::v1::{CoordinatorMessage, Hello, Task, TaskFailure, TaskResult, WorkerMessage};
use precog_proto::{AUTHORIZATION_HEADER, WIRE_VERSION, WIRE_VERSION_HEADER};
use prost::Message;
use tokio::sync::{Semaphore, mpsc, watch};
use tokio::time::{Instant, sleep, timeout_at};
use tokio_stream::wrappers::ReceiverStream;
use tonic::metadata::MetadataValue;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::{Code, Request, Status, Streaming};
use tracing::{debug, info, warn};

/// The evaluation a worker runs for each task: a result, or the reason it failed.
pub type EvaluateFn = Arc<dyn Fn(&Task) -> Result<TaskResult, String> + Send + Sync>;

/// How to reach the coordinator and how much work to take.
#[derive(Debug, Clone)]
pub struct ClientConfig {
    /// `host:port` or a full `http://` / `https://` URL.
    pub connect: String,
    /// Evaluation threads, i.e. tasks in flight.
    pub threads: usize,
    /// Shared token sent on every call.
    pub token: Option<String>,
    /// CA certificate (PEM) to verify a TLS coordinator with; enables TLS.
    pub tls_ca: Option<PathBuf>,
    /// Name recorded as who ran each task.
    pub name: String,
    /// Longest pause between reconnection attempts.
    pub backoff_max: Duration,
    /// On SIGTERM, how long running tasks may take before they are handed back.
    pub drain_timeout: Duration,
    /// Run the evaluation on the session's own task instead of threads (for the no-op test
    /// mode, where a thread hop would cost more than the work).
    pub inline: bool,
}

impl ClientConfig {
    /// Defaults for everything but the address: all cores, no token, no TLS.
    pub fn new(connect: impl Into<String>) -> Self {
        ClientConfig {
            connect: connect.into(),
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            token: None,
            tls_ca: None,
            name: default_name(),
            backoff_max: Duration::from_secs(10),
            drain_timeout: Duration::from_secs(600),
            inline: false,
        }
    }
}

/// `host-pid`, or `worker-pid` when the host name is unknown.
pub fn default_name() -> String {
    let host = std::env::var("HOSTNAME")
        .ok()
        .or_else(|| std::fs::read_to_string("/etc/hostname").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "worker".to_string());
    format!("{host}-{}", std::process::id())
}

/// Why the worker stopped for good.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The coordinator address does not parse.
    #[error("--connect {addr:?}: {reason}")]
    Address {
        /// The address given.
        addr: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The CA file could not be read.
    #[error("--tls-ca {path}: {source}")]
    TlsCa {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The token cannot be sent as call metadata.
    #[error("--token: not a valid header value (use printable ASCII)")]
    Token,
    /// The coordinator refused this worker (token or wire version); retrying cannot help.
    #[error("coordinator refused this worker: {0}")]
    Refused(String),
    /// The TLS handshake failed on every one of the last attempts (a certificate that has
    /// expired, is not valid yet, was not signed by `--tls-ca` or is for another name, or a
    /// coordinator that does not speak TLS): not a network hiccup, so the worker stops.
    #[error(
        "TLS handshake with the coordinator failed {attempts} times in a row: {reason} (check --tls-ca, the coordinator's certificate and its dates, and that the coordinator serves TLS)"
    )]
    Tls {
        /// Consecutive failed handshakes.
        attempts: u32,
        /// The last one's error.
        reason: String,
    },
    /// The coordinator stopped before its run finished (a signal, or the run failed), for this
    /// reason; the run can be resumed, and this worker started again.
    #[error(
        "the coordinator stopped before its run finished ({0}); start the worker again when the run is resumed"
    )]
    Stopped(String),
}

/// Shutdown requests: 0 = run, 1 = drain (finish running tasks, take no more), 2+ = leave now
/// (hand running tasks back).
pub type ShutdownSignal = watch::Receiver<u32>;

/// Run the worker until shutdown (or a refusal that retrying cannot fix).
pub async fn run(
    config: ClientConfig,
    evaluate: EvaluateFn,
    mut shutdown: ShutdownSignal,
) -> Result<(), ClientError> {
    let endpoint = endpoint(&config)?;
    let auth = match &config.token {
        Some(t) => {
            Some(MetadataValue::try_from(format!("Bearer {t}")).map_err(|_| ClientError::Token)?)
        }
        None => None,
    };
    let threads = config.threads.max(1);
    let (done_tx, mut done_rx) = mpsc::unbounded_channel();
    let pool = if config.inline {
        None
    } else {
        Some(Pool::new(threads, Arc::clone(&evaluate), done_tx.clone()))
    };
    let mut worker = Worker {
        config: &config,
        evaluate,
        pool,
        done_tx,
        busy: 0,
        session: 0,
        threads,
    };
    let mut backoff = Duration::from_millis(200);
    let mut attempt: u32 = 0;
    let mut tls_failures: u32 = 0;
    loop {
        if *shutdown.borrow() > 0 {
            return Ok(());
        }
        match worker
            .session(&endpoint, auth.as_ref(), &mut done_rx, &mut shutdown)
            .await
        {
            SessionEnd::Finished => return Ok(()),
            SessionEnd::Refused(message) => return Err(ClientError::Refused(message)),
            SessionEnd::Stopped(reason) => return Err(ClientError::Stopped(reason)),
            SessionEnd::Lost {
                worked,
                tls,
                reason,
            } => {
                tls_failures = if tls { tls_failures + 1 } else { 0 };
                if tls_failures >= MAX_TLS_FAILURES {
                    return Err(ClientError::Tls {
                        attempts: tls_failures,
                        reason,
                    });
                }
                if worked {
                    backoff = Duration::from_millis(200);
                    attempt = 0;
                }
                attempt += 1;
                let pause = jitter(backoff, attempt);
                warn!(%reason, retry_in_ms = pause.as_millis() as u64, "coordinator unreachable; reconnecting");
                tokio::select! {
                    _ = sleep(pause) => {}
                    _ = shutdown.changed() => {}
                }
                backoff = (backoff * 2).min(config.backoff_max);
            }
        }
    }
}

/// Consecutive failed TLS handshakes after which the worker stops (with its backoff, a few
/// seconds): one may be a coordinator restarting with a new certificate, three are not.
pub const MAX_TLS_FAILURES: u32 = 3;

/// Whether `e` or one of its causes is a TLS error (rustls's, as tokio-rustls wraps it in an
/// `io::Error`), rather than a refused or broken TCP connection.
fn is_tls_failure(e: &(dyn std::error::Error + 'static)) -> bool {
    let mut cause = Some(e);
    while let Some(c) = cause {
        let inner_is_tls = c
            .downcast_ref::<std::io::Error>()
            .and_then(std::io::Error::get_ref)
            .is_some_and(|inner| inner.is::<rustls::Error>());
        if c.is::<rustls::Error>() || inner_is_tls {
            return true;
        }
        cause = c.source();
    }
    false
}

fn endpoint(config: &ClientConfig) -> Result<Endpoint, ClientError> {
    let bad = |reason: String| ClientError::Address {
        addr: config.connect.clone(),
        reason,
    };
    let url = if config.connect.contains("://") {
        config.connect.clone()
    } else if config.tls_ca.is_some() {
        format!("https://{}", config.connect)
    } else {
        format!("http://{}", config.connect)
    };
    if url.starts_with("https://") && config.tls_ca.is_none() {
        return Err(bad(
            "https needs --tls-ca FILE (the CA certificate that signed the coordinator's)".into(),
        ));
    }
    let mut endpoint = Endpoint::from_shared(url)
        .map_err(|e| bad(e.to_string()))?
        .connect_timeout(Duration::from_secs(5))
        .tcp_nodelay(true)
        .http2_keep_alive_interval(Duration::from_secs(10))
        .keep_alive_timeout(Duration::from_secs(20));
    if let Some(path) = &config.tls_ca {
        let pem = std::fs::read(path).map_err(|source| ClientError::TlsCa {
            path: path.clone(),
            source,
        })?;
        let host = endpoint
            .uri()
            .host()
            .ok_or_else(|| bad("no host name".to_string()))?
            .to_string();
        let tls = ClientTlsConfig::new()
            .ca_certificate(Certificate::from_pem(pem))
            .domain_name(host);
        endpoint = endpoint.tls_config(tls).map_err(|e| bad(e.to_string()))?;
    }
    Ok(endpoint)
}

/// Spread reconnections of many workers: +-25 % derived from the pid and the attempt.
fn jitter(base: Duration, attempt: u32) -> Duration {
    let h = (u64::from(std::process::id()) ^ u64::from(attempt).wrapping_mul(0x9e37_79b9))
        .wrapping_mul(0x2545_f491_4f6c_dd1d);
    let frac = (h >> 40) as f64 / f64::from(1u32 << 24); // [0, 1)
    base.mul_f64(0.75 + 0.5 * frac)
}

/// A finished evaluation: (session it was leased in, key, outcome).
type Done = (u64, u64, Result<TaskResult, String>);

/// Evaluations on tokio's blocking threads, at most `threads` at once, each reported on `done`.
struct Pool {
    permits: Arc<Semaphore>,
    evaluate: EvaluateFn,
    done: mpsc::UnboundedSender<Done>,
}

impl Pool {
    fn new(threads: usize, evaluate: EvaluateFn, done: mpsc::UnboundedSender<Done>) -> Self {
        Pool {
            permits: Arc::new(Semaphore::new(threads)),
            evaluate,
            done,
        }
    }

    /// Evaluate `task` of `session` when a slot is free. Must be called inside the runtime.
    fn start(&self, session: u64, task: Task) {
        let permits = Arc::clone(&self.permits);
        let evaluate = Arc::clone(&self.evaluate);
        let done = self.done.clone();
        tokio::spawn(async move {
            let key = task.key;
            let out = match permits.acquire_owned().await {
                Ok(permit) => tokio::task::spawn_blocking(move || {
                    let out = evaluate(&task);
                    drop(permit);
                    out
                })
                .await
                .unwrap_or_else(|_| Err("the evaluation panicked".into())),
                Err(_) => Err("evaluation threads are gone".into()),
            };
            let _ = done.send((session, key, out));
        });
    }
}

enum SessionEnd {
    Finished,
    Refused(String),
    Stopped(String),
    Lost {
        worked: bool,
        tls: bool,
        reason: String,
    },
}

/// How a live session ended well.
enum Left {
    /// The run finished, or this worker drained or left on a signal.
    Done,
    /// The coordinator stopped before its run finished, for this reason.
    Stopped(String),
}

struct Worker<'a> {
    config: &'a ClientConfig,
    evaluate: EvaluateFn,
    pool: Option<Pool>,
    done_tx: mpsc::UnboundedSender<Done>,
    busy: usize,
    session: u64,
    threads: usize,
}

impl Worker<'_> {
    fn start(&mut self, task: Task) {
        self.busy += 1;
        match &self.pool {
            Some(pool) => pool.start(self.session, task),
            None => {
                let out = (self.evaluate)(&task);
                let _ = self.done_tx.send((self.session, task.key, out));
            }
        }
    }

    async fn session(
        &mut self,
        endpoint: &Endpoint,
        auth: Option<&MetadataValue<tonic::metadata::Ascii>>,
        done_rx: &mut mpsc::UnboundedReceiver<Done>,
        shutdown: &mut ShutdownSignal,
    ) -> SessionEnd {
        let lost = |reason: String| SessionEnd::Lost {
            worked: false,
            tls: false,
            reason,
        };
        let channel: Channel = match endpoint.connect().await {
            Ok(c) => c,
            Err(e) => {
                let tls = is_tls_failure(&e);
                if tls {
                    warn!(error = %error_chain(&e), "TLS handshake with the coordinator failed");
                }
                return SessionEnd::Lost {
                    worked: false,
                    tls,
                    reason: error_chain(&e),
                };
            }
        };
        let mut client = CoordinatorClient::new(channel).max_decoding_message_size(64 << 20);
        let (out, out_rx) = mpsc::channel::<WorkerMessage>(64);
        let free = self.threads.saturating_sub(self.busy);
        let hello = WorkerMessage {
            hello: Some(Hello {
                wire_version: WIRE_VERSION,
                worker_name: self.config.name.clone(),
                threads: u32::try_from(self.threads).unwrap_or(u32::MAX),
            }),
            credit: u32::try_from(free).unwrap_or(u32::MAX),
            ..Default::default()
        };
        if out.try_send(hello).is_err() {
            return lost("cannot queue hello".into());
        }
        let mut request = Request::new(ReceiverStream::new(out_rx));
        if let Some(auth) = auth {
            request
                .metadata_mut()
                .insert(AUTHORIZATION_HEADER, auth.clone());
        }
        request
            .metadata_mut()
            .insert(WIRE_VERSION_HEADER, MetadataValue::from(WIRE_VERSION));
        let mut inbound = match client.work(request).await {
            Ok(r) => r.into_inner(),
            Err(status) => return refused_or_lost(status),
        };
        let welcome = match inbound.message().await {
            Ok(Some(CoordinatorMessage {
                welcome: Some(w), ..
            })) => w,
            Ok(_) => return lost("coordinator sent no welcome".into()),
            Err(status) => return refused_or_lost(status),
        };
        self.session += 1;
        let heartbeat = Duration::from_millis(u64::from(welcome.heartbeat_ms.clamp(50, 60_000)));
        let max_bytes = usize::try_from(welcome.max_message_bytes).unwrap_or(usize::MAX);
        info!(id = %welcome.worker_id, threads = self.threads, "connected to coordinator");
        let mut s = Live {
            out,
            held: HashSet::new(),
            draining: *shutdown.borrow() > 0,
            max_bytes,
        };
        let end = self
            .live(&mut s, &mut inbound, done_rx, shutdown, heartbeat)
            .await;
        match end {
            Ok(Left::Done) => SessionEnd::Finished,
            Ok(Left::Stopped(reason)) => SessionEnd::Stopped(reason),
            Err(reason) => SessionEnd::Lost {
                worked: true,
                tls: false,
                reason,
            },
        }
    }

    async fn live(
        &mut self,
        s: &mut Live,
        inbound: &mut Streaming<CoordinatorMessage>,
        done_rx: &mut mpsc::UnboundedReceiver<Done>,
        shutdown: &mut ShutdownSignal,
        heartbeat: Duration,
    ) -> Result<Left, String> {
        let silence = heartbeat * 4 + Duration::from_secs(1);
        let mut deadline = Instant::now() + silence;
        let mut beat = tokio::time::interval_at(Instant::now() + heartbeat, heartbeat);
        let mut drain_deadline = None;
        if s.draining {
            drain_deadline = Some(Instant::now() + self.config.drain_timeout);
        }
        loop {
            if s.draining && s.held.is_empty() {
                s.send(WorkerMessage {
                    goodbye: true,
                    ..Default::default()
                })
                .await?;
                info!("drained: all tasks reported; leaving");
                return Ok(Left::Done);
            }
            let drain_at =
                drain_deadline.unwrap_or_else(|| Instant::now() + Duration::from_secs(86_400));
            tokio::select! {
                msg = timeout_at(deadline, inbound.message()) => {
                    let msg = match msg {
                        Ok(Ok(Some(m))) => m,
                        Ok(Ok(None)) => return Err("coordinator closed the session".into()),
                        Ok(Err(status)) => return Err(format!("{}: {}", status.code(), status.message())),
                        Err(_) => return Err("coordinator silent past the heartbeat timeout".into()),
                    };
                    deadline = Instant::now() + silence;
                    if msg.run_finished {
                        info!("the coordinator's run is finished; leaving");
                        return Ok(Left::Done);
                    }
                    if !msg.run_stopped.is_empty() {
                        let reason: String = msg.run_stopped.chars().take(1000).collect();
                        warn!(%reason, "the coordinator stopped before its run finished; leaving");
                        return Ok(Left::Stopped(reason));
                    }
                    for r in msg.rejections {
                        warn!(key = r.key, reason = %r.reason, "coordinator refused our answer");
                    }
                    let mut back = Vec::new();
                    for task in msg.tasks {
                        if s.draining {
                            back.push(task.key);
                        } else {
                            s.held.insert(task.key);
                            self.start(task);
                        }
                    }
                    if !back.is_empty() {
                        s.send(WorkerMessage { hand_back: back, ..Default::default() }).await?;
                    }
                }
                done = done_rx.recv() => {
                    let Some(first) = done else { return Err("evaluation threads are gone".into()) };
                    let mut batch = vec![first];
                    while let Ok(d) = done_rx.try_recv() {
                        batch.push(d);
                    }
                    self.report(s, batch).await?;
                    beat.reset();
                }
                _ = beat.tick() => {
                    s.send(WorkerMessage::default()).await?;
                }
                changed = shutdown.changed() => {
                    let level = if changed.is_ok() { *shutdown.borrow() } else { 2 };
                    if level >= 2 {
                        let back: Vec<u64> = s.held.drain().collect();
                        info!(tasks = back.len(), "leaving now: handing running tasks back");
                        s.send(WorkerMessage { hand_back: back, goodbye: true, ..Default::default() }).await?;
                        return Ok(Left::Done);
                    }
                    if !s.draining {
                        s.draining = true;
                        drain_deadline = Some(Instant::now() + self.config.drain_timeout);
                        info!(running = s.held.len(), "draining: finishing running tasks, taking no more");
                    }
                }
                _ = tokio::time::sleep_until(drain_at), if drain_deadline.is_some() => {
                    let back: Vec<u64> = s.held.drain().collect();
                    info!(tasks = back.len(), "drain timeout: handing running tasks back");
                    s.send(WorkerMessage { hand_back: back, goodbye: true, ..Default::default() }).await?;
                    return Ok(Left::Done);
                }
            }
        }
    }

    /// Send finished evaluations (in messages under the coordinator's size limit) and re-grant
    /// their slots unless draining.
    async fn report(&mut self, s: &mut Live, batch: Vec<Done>) -> Result<(), String> {
        let budget = (s.max_bytes / 2).max(1024);
        let mut msg = WorkerMessage::default();
        let mut size = 0usize;
        for (session, key, out) in batch {
            self.busy = self.busy.saturating_sub(1);
            if !s.draining {
                msg.credit += 1;
            }
            if session != self.session || !s.held.remove(&key) {
                debug!(key, "result of an earlier session dropped");
                continue;
            }
            let item_size;
            match out {
                Ok(result) => {
                    let len = result.encoded_len();
                    if len + 64 > s.max_bytes {
                        let message = format!(
                            "result of {len} bytes exceeds the coordinator's message limit of {} bytes",
                            s.max_bytes
                        );
                        warn!(key, %message, "result too large");
                        item_size = message.len();
                        msg.failures.push(TaskFailure { key, message });
                    } else {
                        item_size = len;
                        msg.results.push(result);
                    }
                }
                Err(message) => {
                    warn!(key, %message, "evaluation failed");
                    item_size = message.len();
                    msg.failures.push(TaskFailure { key, message });
                }
            }
            size += item_size + 16;
            if size >= budget {
                s.send(std::mem::take(&mut msg)).await?;
                size = 0;
            }
        }
        if msg != WorkerMessage::default() {
            s.send(msg).await?;
        }
        Ok(())
    }
}

/// State of one live session.
struct Live {
    out: mpsc::Sender<WorkerMessage>,
    held: HashSet<u64>,
    draining: bool,
    max_bytes: usize,
}

impl Live {
    async fn send(&self, msg: WorkerMessage) -> Result<(), String> {
        self.out
            .send(msg)
            .await
            .map_err(|_| "session closed while sending".to_string())
    }
}

fn refused_or_lost(status: Status) -> SessionEnd {
    match status.code() {
        Code::Unauthenticated | Code::PermissionDenied | Code::FailedPrecondition => {
            SessionEnd::Refused(status.message().to_string())
        }
        _ => SessionEnd::Lost {
            worked: false,
            tls: false,
            reason: format!("{}: {}", status.code(), status.message()),
        },
    }
}

fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(cause) = src {
        s.push_str(": ");
        s.push_str(&cause.to_string());
        src = cause.source();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_and_tls_files_are_checked_before_connecting() {
        assert_eq!(
            endpoint(&ClientConfig::new("127.0.0.1:50051"))
                .unwrap()
                .uri()
                .scheme_str(),
            Some("http")
        );
        let err = endpoint(&ClientConfig::new("https://coordinator:50051"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("--tls-ca"), "{err}");
        let mut c = ClientConfig::new("coordinator:50051");
        c.tls_ca = Some("/nonexistent/ca.pem".into());
        let err = endpoint(&c).unwrap_err().to_string();
        assert!(err.starts_with("--tls-ca /nonexistent/ca.pem"), "{err}");
        let err = endpoint(&ClientConfig::new("bad host:1"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("--connect \"bad host:1\""), "{err}");
    }

    #[test]
    fn backoff_jitter_stays_within_a_quarter() {
        let base = Duration::from_secs(4);
        for attempt in 0..50 {
            let j = jitter(base, attempt);
            assert!(j >= base.mul_f64(0.75) && j < base.mul_f64(1.25), "{j:?}");
        }
    }
}
