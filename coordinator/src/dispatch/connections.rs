//! Connection hygiene of the worker service: the listener's accept loop caps the connections open
//! at once (a new one over the cap is closed at once) and those not yet authenticated (a new one
//! over that cap evicts the oldest unauthenticated one, so that a flood of idle sockets cannot lock
//! real workers out), closes a connection that has not passed the call gate (token and wire
//! version) within a deadline, logs refusals at most once a second, and backs off when accepting
//! fails (out of file descriptors) instead of spinning.
//!
//! A connection counts as authenticated once the service's gate let one of its calls through
//! ([`Connection::authenticate`]); until then its reads fail after the deadline, which makes the
//! HTTP/2 server drop it, whether it sent nothing, half a handshake, or calls without a token.

use std::future::Future as _;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicU8, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::mpsc;
use tokio::time::Sleep;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::server::Connected;
use tracing::warn;

use crate::dispatch::message_budget::MessageBudget;

/// Caps and deadlines of the listener.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnectionLimits {
    /// Connections open at once; more are closed as soon as they are accepted.
    pub max_connections: usize,
    /// Connections open at once that have not passed the gate yet.
    pub max_unauthenticated: usize,
    /// A connection that has not passed the gate this long after it was accepted is closed.
    pub handshake_timeout: Duration,
}

impl Default for ConnectionLimits {
    fn default() -> Self {
        ConnectionLimits {
            max_connections: 1024,
            max_unauthenticated: 64,
            handshake_timeout: Duration::from_secs(5),
        }
    }
}

impl ConnectionLimits {
    /// These limits with `max_connections` (and `max_unauthenticated`) lowered so that open
    /// connections leave `reserve` of the process's file descriptor limit `fd_limit` free for the
    /// run's own files.
    pub fn within_fd_limit(self, fd_limit: Option<u64>, reserve: u64) -> Self {
        let Some(limit) = fd_limit else {
            return self;
        };
        let room = usize::try_from(limit.saturating_sub(reserve)).unwrap_or(usize::MAX);
        let max_connections = self.max_connections.min(room.max(1));
        ConnectionLimits {
            max_connections,
            max_unauthenticated: self.max_unauthenticated.min(max_connections),
            ..self
        }
    }
}

/// The soft limit on open file descriptors of this process (`/proc/self/limits`), if known.
pub fn fd_limit() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/self/limits").ok()?;
    let line = text.lines().find(|l| l.starts_with("Max open files"))?;
    line.split_whitespace().nth(3)?.parse().ok()
}

/// Counters of the listener and of its message budget, shared with the service and `/metrics`.
#[derive(Debug, Default)]
pub struct ConnectionStats {
    open: AtomicUsize,
    unauthenticated: AtomicUsize,
    refused: AtomicU64,
    timed_out: AtomicU64,
    accept_errors: AtomicU64,
    budget: OnceLock<Arc<MessageBudget>>,
}

/// A snapshot of [`ConnectionStats`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ConnectionCounts {
    /// Connections open now.
    pub open: usize,
    /// Of which not yet authenticated.
    pub unauthenticated: usize,
    /// Connections closed at accept because a cap was reached.
    pub refused: u64,
    /// Connections closed because they did not pass the gate in time.
    pub timed_out: u64,
    /// Failed accepts (e.g. out of file descriptors).
    pub accept_errors: u64,
    /// Bytes of worker messages being received or handled now (see
    /// [`crate::dispatch::message_budget`]).
    pub message_bytes_in_use: usize,
    /// The most bytes of worker messages held at once.
    pub message_bytes_budget: usize,
    /// Messages refused because the budget had no room for them in time.
    pub messages_refused: u64,
}

impl ConnectionStats {
    /// The counts now.
    pub fn counts(&self) -> ConnectionCounts {
        ConnectionCounts {
            open: self.open.load(Ordering::Relaxed),
            unauthenticated: self.unauthenticated.load(Ordering::Relaxed),
            refused: self.refused.load(Ordering::Relaxed),
            timed_out: self.timed_out.load(Ordering::Relaxed),
            accept_errors: self.accept_errors.load(Ordering::Relaxed),
            message_bytes_in_use: self.budget.get().map_or(0, |b| b.in_use()),
            message_bytes_budget: self.budget.get().map_or(0, |b| b.total()),
            messages_refused: self.budget.get().map_or(0, |b| b.refused()),
        }
    }

    /// Report `budget`'s figures with the listener's (the first budget given stays).
    pub fn watch_budget(&self, budget: Arc<MessageBudget>) {
        let _ = self.budget.set(budget);
    }
}

const UNAUTHENTICATED: u8 = 0;
const AUTHENTICATED: u8 = 1;
const CLOSED: u8 = 2;
const EVICTED: u8 = 3;

/// How often an unauthenticated connection checks whether it was evicted.
const CHECK_EVERY: Duration = Duration::from_millis(250);

/// What the service learns about the connection a call came on (a request extension).
#[derive(Debug, Clone)]
pub struct Connection {
    /// The peer's address.
    pub remote: Option<SocketAddr>,
    state: Arc<AtomicU8>,
    stats: Arc<ConnectionStats>,
}

impl Connection {
    /// The gate let a call of this connection through: lift its deadline.
    pub fn authenticate(&self) {
        if self
            .state
            .compare_exchange(
                UNAUTHENTICATED,
                AUTHENTICATED,
                Ordering::AcqRel,
                Ordering::Acquire,
            )
            .is_ok()
        {
            self.stats.unauthenticated.fetch_sub(1, Ordering::AcqRel);
        }
    }

    /// Close this connection at its next check if it is still unauthenticated; true if so.
    fn evict(&self) -> bool {
        let evicted = self
            .state
            .compare_exchange(
                UNAUTHENTICATED,
                EVICTED,
                Ordering::AcqRel,
                Ordering::Acquire,
            )
            .is_ok();
        if evicted {
            self.stats.unauthenticated.fetch_sub(1, Ordering::AcqRel);
        }
        evicted
    }
}

/// A TCP stream that fails its reads once its deadline passes unauthenticated, or once it is
/// evicted.
#[derive(Debug)]
pub struct Guarded {
    stream: TcpStream,
    connection: Connection,
    deadline: tokio::time::Instant,
    check: Option<Pin<Box<Sleep>>>,
    expired: bool,
}

impl Guarded {
    fn expired(&mut self, cx: &mut Context<'_>) -> bool {
        loop {
            if self.expired {
                return true;
            }
            match self.connection.state.load(Ordering::Acquire) {
                AUTHENTICATED => {
                    self.check = None;
                    return false;
                }
                EVICTED => {
                    self.expired = true;
                    continue;
                }
                _ => {}
            }
            let now = tokio::time::Instant::now();
            if now >= self.deadline {
                self.expired = true;
                self.connection
                    .stats
                    .timed_out
                    .fetch_add(1, Ordering::Relaxed);
                continue;
            }
            let next = (now + CHECK_EVERY).min(self.deadline);
            let check = self
                .check
                .get_or_insert_with(|| Box::pin(tokio::time::sleep_until(next)));
            if check.as_mut().poll(cx).is_pending() {
                return false;
            }
            self.check = None;
        }
    }
}

impl AsyncRead for Guarded {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        if self.expired(cx) {
            return Poll::Ready(Err(io::Error::new(
                io::ErrorKind::TimedOut,
                "no authenticated call within the handshake deadline",
            )));
        }
        Pin::new(&mut self.stream).poll_read(cx, buf)
    }
}

impl AsyncWrite for Guarded {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.stream).poll_write(cx, buf)
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.stream).poll_shutdown(cx)
    }
}

impl Connected for Guarded {
    type ConnectInfo = Connection;

    fn connect_info(&self) -> Connection {
        self.connection.clone()
    }
}

impl Drop for Guarded {
    fn drop(&mut self) {
        let stats = &self.connection.stats;
        if self.connection.state.swap(CLOSED, Ordering::AcqRel) == UNAUTHENTICATED {
            stats.unauthenticated.fetch_sub(1, Ordering::AcqRel);
        }
        stats.open.fetch_sub(1, Ordering::AcqRel);
    }
}

/// Logs a refusal at most once per second, with the count of those it left out.
#[derive(Debug)]
struct RateLimitedLog {
    last: Option<Instant>,
    skipped: u64,
}

impl RateLimitedLog {
    fn log(&mut self, what: &str, detail: &str) {
        let now = Instant::now();
        if self
            .last
            .is_some_and(|t| now.duration_since(t) < Duration::from_secs(1))
        {
            self.skipped += 1;
            return;
        }
        warn!(
            reason = what,
            detail,
            not_logged_since_last = self.skipped,
            "connection refused"
        );
        self.last = Some(now);
        self.skipped = 0;
    }
}

/// Accept connections from `listener` under `limits`; the stream tonic serves from.
pub fn incoming(
    listener: TcpListener,
    limits: ConnectionLimits,
    stats: Arc<ConnectionStats>,
) -> ReceiverStream<io::Result<Guarded>> {
    let (tx, rx) = mpsc::channel(16);
    tokio::spawn(async move {
        let mut log = RateLimitedLog {
            last: None,
            skipped: 0,
        };
        // Unauthenticated connections in the order they came (oldest first); entries of
        // connections that authenticated or closed since are skipped when evicting.
        let mut waiting: std::collections::VecDeque<Connection> = Default::default();
        loop {
            let (stream, peer) = tokio::select! {
                accepted = listener.accept() => match accepted {
                    Ok(a) => a,
                    Err(e) => {
                        stats.accept_errors.fetch_add(1, Ordering::Relaxed);
                        log.log("accept failed", &e.to_string());
                        // Out of descriptors: accepting again at once would spin.
                        tokio::time::sleep(Duration::from_millis(100)).await;
                        continue;
                    }
                },
                _ = tx.closed() => return,
            };
            waiting.retain(|c| c.state.load(Ordering::Acquire) == UNAUTHENTICATED);
            if stats.open.load(Ordering::Acquire) >= limits.max_connections {
                stats.refused.fetch_add(1, Ordering::Relaxed);
                log.log("too many connections", &peer.to_string());
                drop(stream);
                continue;
            }
            while stats.unauthenticated.load(Ordering::Acquire) >= limits.max_unauthenticated {
                let Some(oldest) = waiting.pop_front() else {
                    break;
                };
                if oldest.evict() {
                    stats.refused.fetch_add(1, Ordering::Relaxed);
                    let peer = oldest.remote.map(|a| a.to_string()).unwrap_or_default();
                    log.log("too many unauthenticated connections: oldest closed", &peer);
                }
            }
            let _ = stream.set_nodelay(true);
            stats.open.fetch_add(1, Ordering::AcqRel);
            stats.unauthenticated.fetch_add(1, Ordering::AcqRel);
            let connection = Connection {
                remote: Some(peer),
                state: Arc::new(AtomicU8::new(UNAUTHENTICATED)),
                stats: Arc::clone(&stats),
            };
            waiting.push_back(connection.clone());
            let guarded = Guarded {
                stream,
                connection,
                deadline: tokio::time::Instant::now() + limits.handshake_timeout,
                check: None,
                expired: false,
            };
            if tx.send(Ok(guarded)).await.is_err() {
                return;
            }
        }
    });
    ReceiverStream::new(rx)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tokio::io::AsyncReadExt;
    use tokio_stream::StreamExt;

    #[test]
    fn limits_leave_room_for_the_run_files() {
        let l = ConnectionLimits::default().within_fd_limit(Some(256), 128);
        assert_eq!((l.max_connections, l.max_unauthenticated), (128, 64));
        let l = ConnectionLimits::default().within_fd_limit(Some(100), 128);
        assert_eq!((l.max_connections, l.max_unauthenticated), (1, 1));
        assert_eq!(
            ConnectionLimits::default().within_fd_limit(None, 128),
            ConnectionLimits::default()
        );
        assert!(fd_limit().is_some_and(|n| n > 0));
    }

    async fn accept(
        clients: &mut Vec<TcpStream>,
        conns: &mut ReceiverStream<io::Result<Guarded>>,
        addr: SocketAddr,
    ) -> Guarded {
        clients.push(TcpStream::connect(addr).await.unwrap());
        conns.next().await.unwrap().unwrap()
    }

    #[tokio::test]
    async fn caps_eviction_and_the_deadline_close_idle_connections() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let stats = Arc::new(ConnectionStats::default());
        let limits = ConnectionLimits {
            max_connections: 4,
            max_unauthenticated: 2,
            handshake_timeout: Duration::from_millis(1500),
        };
        let mut conns = incoming(listener, limits, Arc::clone(&stats));
        let mut clients = Vec::new();
        let mut a = accept(&mut clients, &mut conns, addr).await;
        let mut b = accept(&mut clients, &mut conns, addr).await;
        b.connection.authenticate();
        b.connection.authenticate();
        let mut c = accept(&mut clients, &mut conns, addr).await;
        assert_eq!(stats.counts().unauthenticated, 2);
        // Over the unauthenticated cap: the oldest idle one (a) is evicted, not the newcomer.
        let started = Instant::now();
        let mut x = accept(&mut clients, &mut conns, addr).await;
        let mut byte = [0u8; 1];
        let err = a.read(&mut byte).await.unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::TimedOut);
        assert!(
            started.elapsed() < Duration::from_millis(1000),
            "evicted early"
        );
        drop(a);
        // Over the total cap (b, c, x and one more): closed at once.
        let _y = accept(&mut clients, &mut conns, addr).await;
        let mut refused = TcpStream::connect(addr).await.unwrap();
        let n = tokio::time::timeout(Duration::from_secs(5), refused.read(&mut byte))
            .await
            .unwrap();
        assert!(matches!(n, Ok(0) | Err(_)), "refused connection closed");
        assert_eq!(
            stats.counts().refused,
            3,
            "two evictions (a, c), one refusal"
        );
        // The remaining unauthenticated one fails its read at the deadline.
        assert!(x.read(&mut byte).await.is_err());
        assert!(c.read(&mut byte).await.is_err());
        assert!(stats.counts().timed_out >= 1);
        drop((c, x));
        let pending = tokio::time::timeout(Duration::from_millis(500), b.read(&mut byte)).await;
        assert!(
            pending.is_err(),
            "an authenticated connection has no deadline"
        );
    }
}
