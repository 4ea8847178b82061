//! The tonic service remote workers talk to: one bidirectional `Work` stream per worker session.
//! Every call must carry the shared token (when one is set) and the worker's wire version; each
//! result is checked against the task it answers before it reaches the [`Scheduler`], and a
//! refused result is logged, reported back to the worker with the reason, and run elsewhere.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use precog_proto::v1::coordinator_server::{Coordinator, CoordinatorServer};
use precog_proto::v1::{CoordinatorMessage, Rejection, Task, TaskResult, Welcome, WorkerMessage};
use precog_proto::{AUTHORIZATION_HEADER, WIRE_VERSION, WIRE_VERSION_HEADER};
use prost::Message;
use subtle::ConstantTimeEq;
use tokio::sync::{mpsc, watch};
use tokio::time::{Instant, timeout_at};
use tokio_stream::Stream;
use tokio_stream::wrappers::ReceiverStream;
use tonic::service::interceptor::InterceptedService;
use tonic::transport::server::TlsConnectInfo;
use tonic::transport::{Identity, Server, ServerTlsConfig};
use tonic::{Request, Response, Status, Streaming};
use tracing::{debug, info, warn};

use crate::dispatch::auth::{Admission, AuthThrottle};
use crate::dispatch::connections::{self, Connection, ConnectionLimits, ConnectionStats};
use crate::dispatch::message_budget::{Budgeted, MessageBudget};
use crate::dispatch::scheduler::{Lease, Refusal, Scheduler, TaskKey, WorkerId, WorkerKind};

/// A scheduler payload that can travel to a remote worker and check what comes back.
pub trait WireTask: Send + Sync + 'static {
    /// What a valid result becomes for the submitter.
    type Output: Send + 'static;

    /// The task as sent to a worker under `key`.
    fn to_wire(&self, key: TaskKey) -> Task;

    /// Whether the task asks for the full paths (for the bytes-per-result figures: a result
    /// with paths is large by design, a summary must stay small).
    fn wants_paths(&self) -> bool {
        false
    }

    /// Check a worker's result for this task (ids, lengths, finiteness) and convert it; the error
    /// is the reason told to the worker and logged.
    fn accept(&self, result: TaskResult, worker: &str) -> Result<Self::Output, String>;
}

/// Files of the coordinator's TLS identity (PEM).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    /// Certificate chain.
    pub cert: PathBuf,
    /// Private key.
    pub key: PathBuf,
}

/// How the service listens and whom it lets in.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    /// Address to listen on (default loopback 127.0.0.1:50051; port 0 picks a free port).
    pub listen: SocketAddr,
    /// Shared secret every call must carry when set.
    pub token: Option<String>,
    /// Serve TLS with this identity instead of plain HTTP/2.
    pub tls: Option<TlsFiles>,
    /// Largest worker message decoded; a bigger one ends the session and re-queues its tasks.
    pub max_message_bytes: usize,
    /// Memory for all the worker messages being received at once (see
    /// [`crate::dispatch::message_budget`]); at least `max_message_bytes`.
    pub message_memory_bytes: usize,
    /// Caps on connections and the deadline to pass the gate.
    pub limits: ConnectionLimits,
    /// Counters of the listener (shared with `/metrics`).
    pub connection_stats: Arc<ConnectionStats>,
    /// File descriptors left free when capping connections: the run's own files, and whatever
    /// else the process serves (the session adds the HTTP servers' connections).
    pub fd_reserve: u64,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 50051)),
            token: None,
            tls: None,
            max_message_bytes: DEFAULT_MAX_MESSAGE_BYTES,
            message_memory_bytes: DEFAULT_MESSAGE_MEMORY_BYTES,
            limits: ConnectionLimits::default(),
            connection_stats: Arc::new(ConnectionStats::default()),
            fd_reserve: FILES_FD_RESERVE,
        }
    }
}

/// The largest worker message decoded by default.
pub const DEFAULT_MAX_MESSAGE_BYTES: usize = 16 * 1024 * 1024;

/// Memory for the worker messages being received at once, by default: 64 messages of the
/// largest size (honest workers send summaries of a few hundred bytes, and batch results with
/// paths to half the limit).
pub const DEFAULT_MESSAGE_MEMORY_BYTES: usize = 1024 * 1024 * 1024;

/// Why the service could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServiceError {
    /// The listen address could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// The cause.
        source: std::io::Error,
    },
    /// The metrics address could not be bound.
    #[error("cannot serve metrics on {addr}: {source}")]
    MetricsBind {
        /// The address.
        addr: SocketAddr,
        /// The cause.
        source: std::io::Error,
    },
    /// A TLS file could not be read.
    #[error("cannot read TLS file {path}: {source}")]
    TlsFile {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The TLS identity or the server failed.
    #[error("gRPC server: {0}")]
    Transport(#[from] tonic::transport::Error),
}

/// A bound listener, ready to serve; lets callers learn the port before serving.
#[derive(Debug)]
pub struct Bound {
    listener: tokio::net::TcpListener,
    config: ServiceConfig,
}

impl Bound {
    /// Bind `config.listen` (no connection is accepted until [`Bound::serve`]).
    pub async fn bind(config: ServiceConfig) -> Result<Self, ServiceError> {
        let listener = tokio::net::TcpListener::bind(config.listen)
            .await
            .map_err(|source| ServiceError::Bind {
                addr: config.listen,
                source,
            })?;
        Ok(Bound { listener, config })
    }

    /// The address actually bound.
    pub fn local_addr(&self) -> SocketAddr {
        self.listener.local_addr().unwrap_or(self.config.listen)
    }

    /// Serve workers from `scheduler` until `closing` says how the run ended: then every
    /// session is told so and ends, and the server stops.
    pub async fn serve<P: WireTask>(
        self,
        scheduler: Scheduler<P, P::Output>,
        closing: watch::Receiver<Option<RunEnd>>,
    ) -> Result<(), ServiceError> {
        let addr = self.local_addr();
        let config = self.config;
        let mut server = Server::builder()
            .tcp_nodelay(true)
            .http2_keepalive_interval(Some(Duration::from_secs(10)))
            .http2_keepalive_timeout(Some(Duration::from_secs(20)))
            // One session per connection: a worker has no use for more streams.
            .max_concurrent_streams(Some(4))
            .http2_max_pending_accept_reset_streams(Some(16))
            .http2_max_header_list_size(Some(16 * 1024));
        if let Some(tls) = &config.tls {
            let read = |path: &PathBuf| {
                std::fs::read(path).map_err(|source| ServiceError::TlsFile {
                    path: path.clone(),
                    source,
                })
            };
            let identity = Identity::from_pem(read(&tls.cert)?, read(&tls.key)?);
            server = server.tls_config(ServerTlsConfig::new().identity(identity))?;
        }
        let service = CoordinatorServer::new(WorkService {
            scheduler: scheduler.clone(),
            max_message_bytes: config.max_message_bytes,
            closing: closing.clone(),
        })
        .max_decoding_message_size(config.max_message_bytes);
        let service = InterceptedService::new(service, Gate::new(config.token.clone()));
        // A message waiting for room gives up well before its session would count as silent.
        let budget = MessageBudget::new(
            config.message_memory_bytes,
            config.max_message_bytes,
            scheduler.config().lease_timeout / 2,
        );
        config.connection_stats.watch_budget(Arc::clone(&budget));
        let service = Budgeted::new(service, Arc::clone(&budget));
        let ticker = tokio::spawn(async move {
            let mut every = tokio::time::interval(Duration::from_millis(500));
            loop {
                every.tick().await;
                scheduler.tick();
            }
        });
        info!(
            %addr,
            tls = config.tls.is_some(),
            token = config.token.is_some(),
            "serving workers"
        );
        let limits = config
            .limits
            .within_fd_limit(connections::fd_limit(), config.fd_reserve);
        info!(
            max_connections = limits.max_connections,
            max_unauthenticated = limits.max_unauthenticated,
            handshake_timeout_s = limits.handshake_timeout.as_secs_f64(),
            max_message_bytes = config.max_message_bytes,
            message_memory_bytes = budget.total(),
            "connection limits"
        );
        let incoming =
            connections::incoming(self.listener, limits, Arc::clone(&config.connection_stats));
        let mut closing = closing;
        let shutdown = async move {
            let _ = closing.wait_for(Option::is_some).await;
        };
        let result = server
            .add_service(service)
            .serve_with_incoming_shutdown(incoming, shutdown)
            .await;
        ticker.abort();
        Ok(result?)
    }
}

/// File descriptors left free for the run's own files when capping connections.
pub const FILES_FD_RESERVE: u64 = 64;

/// The connection a call came on (plain or TLS).
fn connection_of<T>(request: &Request<T>) -> Option<&Connection> {
    let ext = request.extensions();
    ext.get::<Connection>()
        .or_else(|| ext.get::<TlsConnectInfo<Connection>>().map(|t| t.get_ref()))
}

/// How the run a service serves ended, as its workers are told.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RunEnd {
    /// The run is complete: workers exit successfully.
    Finished,
    /// The coordinator stopped before the run finished (a signal, or the run failed), for this
    /// reason; the run can be resumed, and workers exit saying so.
    Stopped(String),
}

impl RunEnd {
    /// The message that tells a worker.
    fn message(&self) -> CoordinatorMessage {
        match self {
            RunEnd::Finished => CoordinatorMessage {
                run_finished: true,
                ..Default::default()
            },
            RunEnd::Stopped(why) => CoordinatorMessage {
                run_stopped: why.clone(),
                ..Default::default()
            },
        }
    }
}

/// A service running in the background; [`Serving::stop`] ends it.
#[derive(Debug)]
pub struct Serving {
    addr: SocketAddr,
    closing: watch::Sender<Option<RunEnd>>,
    task: tokio::task::JoinHandle<Result<(), ServiceError>>,
}

impl Serving {
    /// Serve `bound` from `scheduler` on a background task.
    pub fn start<P: WireTask>(bound: Bound, scheduler: Scheduler<P, P::Output>) -> Self {
        let addr = bound.local_addr();
        let (closing, rx) = watch::channel(None);
        let task = tokio::spawn(bound.serve(scheduler, rx));
        Serving {
            addr,
            closing,
            task,
        }
    }

    /// The address workers connect to.
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Tell every worker how the run ended, then stop; connections still open after `grace`
    /// are dropped.
    pub async fn stop(self, end: RunEnd, grace: Duration) -> Result<(), ServiceError> {
        let _ = self.closing.send(Some(end));
        let mut task = self.task;
        match tokio::time::timeout(grace, &mut task).await {
            Ok(Ok(result)) => result,
            Ok(Err(_)) => Ok(()),
            Err(_) => {
                task.abort();
                Ok(())
            }
        }
    }
}

/// The call gate: token and wire version, checked on every call before the handler runs.
#[derive(Debug, Clone)]
struct Gate {
    expected: Option<Arc<str>>,
    throttle: AuthThrottle,
}

impl Gate {
    fn new(token: Option<String>) -> Self {
        Gate {
            expected: token.map(|t| Arc::from(format!("Bearer {t}"))),
            throttle: AuthThrottle::new(),
        }
    }
}

impl tonic::service::Interceptor for Gate {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        let meta = request.metadata();
        if let Some(expected) = &self.expected {
            let peer = connection_of(&request)
                .and_then(|c| c.remote)
                .map(|a| a.ip());
            if let Some(peer) = peer
                && let Admission::Wait(wait) = self.throttle.admit(peer)
            {
                return Err(Status::resource_exhausted(format!(
                    "too many failed authentications from {peer}: retry in {} ms",
                    wait.as_millis()
                )));
            }
            let refusal = match meta.get(AUTHORIZATION_HEADER).map(|v| v.as_bytes()) {
                None => Some((
                    "no token",
                    "this coordinator requires a token: pass --token or set PRECOG_TOKEN",
                )),
                Some(got) if !bool::from(got.ct_eq(expected.as_bytes())) => Some((
                    "wrong token",
                    "wrong token: the worker's --token / PRECOG_TOKEN does not match the coordinator's",
                )),
                Some(_) => None,
            };
            match (refusal, peer) {
                (Some((why, message)), peer) => {
                    if let Some(peer) = peer {
                        self.throttle.failed(peer, why);
                    }
                    return Err(Status::unauthenticated(message));
                }
                (None, Some(peer)) => self.throttle.succeeded(peer),
                (None, None) => {}
            }
        }
        let version = meta
            .get(WIRE_VERSION_HEADER)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse::<u32>().ok());
        match version {
            Some(WIRE_VERSION) => {
                if let Some(connection) = connection_of(&request) {
                    connection.authenticate();
                }
                Ok(request)
            }
            Some(v) => Err(Status::failed_precondition(format!(
                "worker speaks wire version {v}, this coordinator speaks {WIRE_VERSION}: run matching precog versions"
            ))),
            None => Err(Status::failed_precondition(format!(
                "missing {WIRE_VERSION_HEADER} metadata: not a precog worker of wire version {WIRE_VERSION}"
            ))),
        }
    }
}

struct WorkService<P: WireTask> {
    scheduler: Scheduler<P, P::Output>,
    max_message_bytes: usize,
    closing: watch::Receiver<Option<RunEnd>>,
}

type OutStream = Pin<Box<dyn Stream<Item = Result<CoordinatorMessage, Status>> + Send>>;

#[tonic::async_trait]
impl<P: WireTask> Coordinator for WorkService<P> {
    type WorkStream = OutStream;

    async fn work(
        &self,
        request: Request<Streaming<WorkerMessage>>,
    ) -> Result<Response<Self::WorkStream>, Status> {
        let peer = connection_of(&request)
            .and_then(|c| c.remote)
            .or_else(|| request.remote_addr())
            .map_or_else(|| "unknown".to_string(), |a| a.to_string());
        let mut inbound = request.into_inner();
        let lease_timeout = self.scheduler.config().lease_timeout;
        let first = match tokio::time::timeout(lease_timeout, inbound.message()).await {
            Ok(Ok(Some(m))) => m,
            Ok(Ok(None)) => return Err(Status::cancelled("stream closed before hello")),
            Ok(Err(status)) => return Err(status),
            Err(_) => {
                return Err(Status::deadline_exceeded(
                    "no hello within the lease timeout",
                ));
            }
        };
        let Some(hello) = first.hello.clone() else {
            return Err(Status::invalid_argument(
                "the first message of a session must be a hello",
            ));
        };
        if hello.wire_version != WIRE_VERSION {
            return Err(Status::failed_precondition(format!(
                "worker speaks wire version {}, this coordinator speaks {WIRE_VERSION}",
                hello.wire_version
            )));
        }
        let name = sanitize_name(&hello.worker_name, &peer);
        if self.scheduler.is_refused(&name) {
            warn!(worker = %name, %peer, "quarantined worker refused");
            return Err(Status::permission_denied(
                "this worker was quarantined: one of its results was contradicted",
            ));
        }
        let (lane_tx, lane_rx) = mpsc::unbounded_channel();
        let threads = hello.threads.clamp(1, MAX_THREADS) as usize;
        let worker = self
            .scheduler
            .connect_as(threads, lane_tx, &name, WorkerKind::Remote);
        let (out_tx, out_rx) = mpsc::channel(256);
        let heartbeat = lease_timeout / 4;
        let welcome = CoordinatorMessage {
            welcome: Some(Welcome {
                worker_id: format!("w{worker}"),
                heartbeat_ms: u32::try_from(heartbeat.as_millis()).unwrap_or(u32::MAX),
                max_message_bytes: self.max_message_bytes as u64,
            }),
            ..Default::default()
        };
        if out_tx.try_send(Ok(welcome)).is_err() {
            self.scheduler.disconnect(worker);
            return Err(Status::internal("session closed at once"));
        }
        info!(worker = %name, id = worker, %peer, threads = hello.threads, "worker connected");
        let session = WorkerSession {
            scheduler: self.scheduler.clone(),
            worker,
            name,
            out: out_tx,
            lease_timeout,
            heartbeat,
            closing: self.closing.clone(),
        };
        tokio::spawn(session.run(first, inbound, lane_rx));
        Ok(Response::new(Box::pin(ReceiverStream::new(out_rx))))
    }
}

/// Keep worker names printable and short: they end up in logs and in timings.csv.
fn sanitize_name(name: &str, peer: &str) -> String {
    let clean: String = name
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || "-_.:@".contains(*c))
        .take(64)
        .collect();
    if clean.is_empty() {
        peer.to_string()
    } else if clean.starts_with(TRUSTED_PREFIX) {
        // The coordinator's own threads are called `local-N`: a remote worker never is.
        format!("remote-{clean}")
    } else {
        clean
    }
}

/// How the coordinator's own evaluation threads are named (see [`crate::dispatch::local`]).
const TRUSTED_PREFIX: &str = "local-";

/// One worker's session: tasks out, results in, until the stream ends or goes silent.
struct WorkerSession<P: WireTask> {
    scheduler: Scheduler<P, P::Output>,
    worker: WorkerId,
    name: String,
    out: mpsc::Sender<Result<CoordinatorMessage, Status>>,
    lease_timeout: Duration,
    heartbeat: Duration,
    closing: watch::Receiver<Option<RunEnd>>,
}

/// Most tasks sent in one message.
const TASK_BATCH: usize = 256;

/// Most evaluation threads a worker may declare (its leases are bounded by them).
const MAX_THREADS: u32 = 1024;

enum End {
    Ended(RunEnd),
    Closed,
    Goodbye,
    Silent,
    Broken(Status),
    Gone,
}

impl<P: WireTask> WorkerSession<P> {
    async fn run(
        self,
        first: WorkerMessage,
        mut inbound: Streaming<WorkerMessage>,
        mut lanes: mpsc::UnboundedReceiver<Lease<P>>,
    ) {
        let end = match self.handle(first) {
            true => End::Goodbye,
            false => self.serve(&mut inbound, &mut lanes).await,
        };
        self.scheduler.disconnect(self.worker);
        let stats = self.scheduler.stats();
        match end {
            End::Ended(end) => debug!(worker = %self.name, ?end, "worker told how the run ended"),
            End::Closed | End::Goodbye => {
                info!(worker = %self.name, queued = stats.queued, "worker left")
            }
            End::Gone => info!(worker = %self.name, "worker stopped reading; session closed"),
            End::Silent => warn!(
                worker = %self.name,
                timeout_s = self.lease_timeout.as_secs_f64(),
                "worker silent past the lease timeout: its tasks are re-queued"
            ),
            End::Broken(status) => {
                warn!(worker = %self.name, error = %status.message(), "worker session broken: its tasks are re-queued");
                // Tell the worker why, if it still listens (e.g. a message over the size limit).
                let _ = self.out.try_send(Err(status));
            }
        }
    }

    async fn serve(
        &self,
        inbound: &mut Streaming<WorkerMessage>,
        lanes: &mut mpsc::UnboundedReceiver<Lease<P>>,
    ) -> End {
        let mut deadline = Instant::now() + self.lease_timeout;
        let mut beat = tokio::time::interval_at(Instant::now() + self.heartbeat, self.heartbeat);
        let mut sent_recently = false;
        let mut closing = self.closing.clone();
        loop {
            tokio::select! {
                end = async {
                    match closing.wait_for(Option::is_some).await {
                        Ok(end) => end.clone().unwrap_or(RunEnd::Finished),
                        // Dropped without being stopped: the run did not finish here.
                        Err(_) => RunEnd::Stopped("the coordinator's service closed".into()),
                    }
                } => {
                    let _ = self.send(end.message()).await;
                    return End::Ended(end);
                }
                msg = timeout_at(deadline, inbound.message()) => match msg {
                    Ok(Ok(Some(m))) => {
                        deadline = Instant::now() + self.lease_timeout;
                        if self.handle(m) {
                            return End::Goodbye;
                        }
                    }
                    Ok(Ok(None)) => return End::Closed,
                    Ok(Err(status)) => return End::Broken(status),
                    Err(_) => return End::Silent,
                },
                lease = lanes.recv() => {
                    let Some(lease) = lease else { return End::Closed };
                    let mut tasks = Vec::with_capacity(8);
                    tasks.push(lease.payload.to_wire(lease.key));
                    while tasks.len() < TASK_BATCH {
                        match lanes.try_recv() {
                            Ok(l) => tasks.push(l.payload.to_wire(l.key)),
                            Err(_) => break,
                        }
                    }
                    let msg = CoordinatorMessage { tasks, ..Default::default() };
                    if !self.send(msg).await {
                        return End::Gone;
                    }
                    sent_recently = true;
                }
                _ = beat.tick() => {
                    if !sent_recently {
                        let msg = CoordinatorMessage { heartbeat: true, ..Default::default() };
                        if !self.send(msg).await {
                            return End::Gone;
                        }
                    }
                    sent_recently = false;
                }
            }
        }
    }

    async fn send(&self, msg: CoordinatorMessage) -> bool {
        let deadline = Instant::now() + self.lease_timeout;
        matches!(
            timeout_at(deadline, self.out.send(Ok(msg))).await,
            Ok(Ok(()))
        )
    }

    /// Apply one worker message; true when the worker said goodbye.
    fn handle(&self, msg: WorkerMessage) -> bool {
        let mut rejections = Vec::new();
        for result in msg.results {
            let key = result.key;
            if let Some(reason) = self.take_result(result) {
                rejections.push(Rejection { key, reason });
            }
        }
        for failure in msg.failures {
            match self.scheduler.leased_payload(self.worker, failure.key) {
                Ok(_) => {
                    let message: String = failure.message.chars().take(1000).collect();
                    warn!(worker = %self.name, key = failure.key, %message, "worker reports a failed evaluation");
                    self.scheduler.fail(self.worker, failure.key, &message);
                }
                Err(why) => {
                    self.scheduler.count_refused(why);
                    rejections.push(Rejection {
                        key: failure.key,
                        reason: format!("failure report refused: {why}"),
                    });
                }
            }
        }
        for key in msg.hand_back {
            debug!(worker = %self.name, key, "task handed back");
            self.scheduler.hand_back(self.worker, key);
        }
        if msg.credit > 0 {
            self.scheduler.grant(self.worker, msg.credit);
        }
        if !rejections.is_empty() {
            let reply = CoordinatorMessage {
                rejections,
                ..Default::default()
            };
            // Best effort: a worker that does not read its rejections only loses the reasons.
            let _ = self.out.try_send(Ok(reply));
        }
        msg.goodbye
    }

    /// Validate and deliver one result; the reason if it was refused.
    fn take_result(&self, result: TaskResult) -> Option<String> {
        let key = result.key;
        let payload = match self.scheduler.leased_payload(self.worker, key) {
            Ok(p) => p,
            Err(why) => {
                self.scheduler.count_refused(why);
                match why {
                    Refusal::AlreadyDone => {
                        debug!(worker = %self.name, key, "duplicate result dropped")
                    }
                    _ => warn!(worker = %self.name, key, reason = %why, "result refused"),
                }
                return Some(why.to_string());
            }
        };
        self.scheduler
            .count_result_bytes(result.encoded_len(), payload.wants_paths());
        match payload.accept(result, &self.name) {
            // A remote result nothing can check (a fit its wall-clock safety limit stopped) is
            // never used: were it, any worker could dodge verification by marking its fits so.
            // It counts as a failure report: the task runs elsewhere, in the end on a trusted
            // worker.
            Ok(output) if !self.scheduler.comparable(&output) => {
                let reason = "the fit was stopped by its wall-clock safety limit, so it cannot be verified; the task runs elsewhere";
                warn!(worker = %self.name, key, "{reason}");
                self.scheduler.fail(self.worker, key, reason);
                Some(reason.to_string())
            }
            Ok(output) => match self.scheduler.complete(self.worker, key, output) {
                Ok(_) => None,
                Err(why) => Some(why.to_string()),
            },
            Err(reason) => {
                warn!(worker = %self.name, key, %reason, "invalid result refused; the task runs elsewhere");
                self.scheduler.reject(self.worker, key);
                Some(reason)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dispatch::scheduler::SchedulerConfig;
    use precog_proto::v1::coordinator_client::CoordinatorClient;
    use precog_proto::v1::{Hello, Trajectory};

    /// A payload whose valid result is any result with an efficacy of 1.
    struct Probe;

    impl WireTask for Probe {
        type Output = f64;

        fn to_wire(&self, key: TaskKey) -> Task {
            Task {
                key,
                ..Default::default()
            }
        }

        fn accept(&self, result: TaskResult, _worker: &str) -> Result<f64, String> {
            if result.efficacy == 1.0 {
                Ok(result.efficacy)
            } else {
                Err(format!("efficacy {} is not 1", result.efficacy))
            }
        }
    }

    async fn session(
        addr: SocketAddr,
        version: u32,
    ) -> Result<(mpsc::Sender<WorkerMessage>, Streaming<CoordinatorMessage>), Status> {
        let mut client = CoordinatorClient::connect(format!("http://{addr}"))
            .await
            .unwrap();
        let (tx, rx) = mpsc::channel(8);
        tx.send(WorkerMessage {
            hello: Some(Hello {
                wire_version: version,
                worker_name: "probe\n\u{1b}[31m".into(),
                threads: 1,
            }),
            credit: 1,
            ..Default::default()
        })
        .await
        .unwrap();
        let mut request = Request::new(ReceiverStream::new(rx));
        request
            .metadata_mut()
            .insert(WIRE_VERSION_HEADER, version.into());
        let inbound = client.work(request).await?.into_inner();
        Ok((tx, inbound))
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn workers_of_a_stopped_run_are_told_it_stopped_and_why() {
        let scheduler: Scheduler<Probe, f64> = Scheduler::new(SchedulerConfig::default());
        let bound = Bound::bind(ServiceConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 0)),
            ..ServiceConfig::default()
        })
        .await
        .unwrap();
        let serving = Serving::start(bound, scheduler.clone());
        let (_tx, mut inbound) = session(serving.local_addr(), WIRE_VERSION).await.unwrap();
        assert!(inbound.message().await.unwrap().unwrap().welcome.is_some());
        serving
            .stop(
                RunEnd::Stopped("stopped by SIGTERM".into()),
                Duration::from_secs(2),
            )
            .await
            .unwrap();
        let told = loop {
            let m = inbound.message().await.unwrap().unwrap();
            if !m.heartbeat {
                break m;
            }
        };
        assert_eq!(
            (told.run_finished, told.run_stopped.as_str()),
            (false, "stopped by SIGTERM")
        );
    }

    #[test]
    fn remote_names_are_cleaned_and_never_those_of_the_coordinator_threads() {
        assert_eq!(sanitize_name("w-1\n\u{1b}[31m", "1.2.3.4:5"), "w-131m");
        assert_eq!(sanitize_name("", "1.2.3.4:5"), "1.2.3.4:5");
        assert_eq!(sanitize_name("local-0", "p"), "remote-local-0");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn sessions_validate_results_and_end_on_oversize_messages() {
        let scheduler: Scheduler<Probe, f64> = Scheduler::new(SchedulerConfig::default());
        let bound = Bound::bind(ServiceConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 0)),
            max_message_bytes: 4096,
            ..ServiceConfig::default()
        })
        .await
        .unwrap();
        let serving = Serving::start(bound, scheduler.clone());
        let addr = serving.local_addr();

        let err = session(addr, WIRE_VERSION + 1).await.unwrap_err();
        assert_eq!(err.code(), tonic::Code::FailedPrecondition);
        assert!(err.message().contains("wire version"), "{}", err.message());

        let ticket = scheduler.submit(Probe);
        let (tx, mut inbound) = session(addr, WIRE_VERSION).await.unwrap();
        let welcome = inbound.message().await.unwrap().unwrap();
        assert_eq!(welcome.welcome.unwrap().max_message_bytes, 4096);
        let task = inbound.message().await.unwrap().unwrap().tasks.remove(0);
        let answer = |efficacy: f64, steps: usize| WorkerMessage {
            results: vec![TaskResult {
                key: task.key,
                efficacy,
                trajectory: Some(Trajectory {
                    x: vec![0.0; steps],
                    ..Default::default()
                }),
                ..Default::default()
            }],
            ..Default::default()
        };
        tx.send(answer(f64::NAN, 1)).await.unwrap();
        let rejected = inbound.message().await.unwrap().unwrap();
        assert!(rejected.rejections[0].reason.contains("is not 1"));
        assert_eq!(scheduler.stats().rejected, 1);

        // Re-queued and leased again to the only worker once it grants credit.
        tx.send(WorkerMessage {
            credit: 1,
            ..Default::default()
        })
        .await
        .unwrap();
        let again = inbound.message().await.unwrap().unwrap();
        assert_eq!(again.tasks[0].key, task.key);
        tx.send(answer(1.0, 10_000)).await.unwrap();
        let status = loop {
            match inbound.message().await {
                Ok(Some(_)) => continue,
                Ok(None) => panic!("session closed without saying why"),
                Err(status) => break status,
            }
        };
        assert!(
            status.message().contains("message length too large")
                || status.message().contains("4096"),
            "{status:?}"
        );
        let stats = scheduler.stats();
        assert_eq!((stats.workers, stats.queued, stats.completed), (0, 1, 0));

        let (tx, mut inbound) = session(addr, WIRE_VERSION).await.unwrap();
        let _welcome = inbound.message().await.unwrap().unwrap();
        let task = inbound.message().await.unwrap().unwrap().tasks.remove(0);
        tx.send(WorkerMessage {
            results: vec![TaskResult {
                key: task.key,
                efficacy: 1.0,
                ..Default::default()
            }],
            ..Default::default()
        })
        .await
        .unwrap();
        assert_eq!(ticket.await, Ok(1.0));
        serving
            .stop(RunEnd::Finished, Duration::from_secs(2))
            .await
            .unwrap();
        assert_eq!(
            inbound.message().await.unwrap().map(|m| m.run_finished),
            Some(true)
        );
    }
}
