//! The listener both HTTP servers (the dashboard and `/metrics`) serve on: at most
//! [`MAX_CONNECTIONS`] connections at once (a connection over the cap is closed as soon as it is
//! accepted), each closed when it has made no progress for [`IDLE_TIMEOUT`] (an idle keep-alive
//! socket, or a client that stops sending its headers) or has been open for [`MAX_LIFETIME`]
//! (a slowloris client that sends one header byte at a time). A flood of sockets therefore costs
//! at most [`MAX_CONNECTIONS`] descriptors per server, which the worker service's own cap leaves
//! free, and never the descriptors the run's files need.

use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio::time::Sleep;

/// Connections one HTTP server holds at once.
pub const MAX_CONNECTIONS: usize = 32;

/// A connection that neither sends nor receives a byte for this long is closed.
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(10);

/// A connection open this long is closed, whatever it is doing.
pub const MAX_LIFETIME: Duration = Duration::from_secs(60);

/// The cap and the timeouts; the defaults are the constants above.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HttpLimits {
    /// See [`MAX_CONNECTIONS`].
    pub max_connections: usize,
    /// See [`IDLE_TIMEOUT`].
    pub idle_timeout: Duration,
    /// See [`MAX_LIFETIME`].
    pub max_lifetime: Duration,
}

impl Default for HttpLimits {
    fn default() -> Self {
        HttpLimits {
            max_connections: MAX_CONNECTIONS,
            idle_timeout: IDLE_TIMEOUT,
            max_lifetime: MAX_LIFETIME,
        }
    }
}

/// A TCP listener with the cap and timeouts of the module docs, for `axum::serve`.
#[derive(Debug)]
pub struct GuardedListener {
    inner: TcpListener,
    limits: HttpLimits,
    slots: Arc<Semaphore>,
    name: &'static str,
    refused: u64,
    last_log: Option<Instant>,
}

impl GuardedListener {
    /// Guard `inner`; `name` ("dashboard", "metrics") goes into log lines.
    pub fn new(inner: TcpListener, name: &'static str) -> Self {
        Self::with_limits(inner, name, HttpLimits::default())
    }

    /// Guard `inner` with `limits`.
    pub fn with_limits(inner: TcpListener, name: &'static str, limits: HttpLimits) -> Self {
        GuardedListener {
            inner,
            limits,
            slots: Arc::new(Semaphore::new(limits.max_connections)),
            name,
            refused: 0,
            last_log: None,
        }
    }

    /// Log a refusal at most once a second, with the count of those not logged.
    fn refused(&mut self, why: &str) {
        self.refused += 1;
        if self
            .last_log
            .is_none_or(|t| t.elapsed() >= Duration::from_secs(1))
        {
            tracing::warn!(
                server = self.name,
                refused = self.refused,
                "http connection refused: {why}"
            );
            self.refused = 0;
            self.last_log = Some(Instant::now());
        }
    }
}

impl axum::serve::Listener for GuardedListener {
    type Io = GuardedStream;
    type Addr = SocketAddr;

    async fn accept(&mut self) -> (Self::Io, Self::Addr) {
        loop {
            match self.inner.accept().await {
                Ok((stream, addr)) => match Arc::clone(&self.slots).try_acquire_owned() {
                    Ok(permit) => return (GuardedStream::new(stream, permit, self.limits), addr),
                    Err(_) => {
                        drop(stream);
                        let max = self.limits.max_connections;
                        self.refused(&format!("{max} connections open"));
                    }
                },
                Err(e) => {
                    // Out of descriptors, most likely: wait instead of spinning.
                    self.refused(&format!("accept failed: {e}"));
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        }
    }

    fn local_addr(&self) -> io::Result<Self::Addr> {
        self.inner.local_addr()
    }
}

/// One accepted connection: its slot, and the idle and lifetime deadlines.
#[derive(Debug)]
pub struct GuardedStream {
    inner: TcpStream,
    idle_timeout: Duration,
    idle: Pin<Box<Sleep>>,
    lifetime: Pin<Box<Sleep>>,
    _slot: OwnedSemaphorePermit,
}

impl GuardedStream {
    fn new(inner: TcpStream, slot: OwnedSemaphorePermit, limits: HttpLimits) -> Self {
        GuardedStream {
            inner,
            idle_timeout: limits.idle_timeout,
            idle: Box::pin(tokio::time::sleep(limits.idle_timeout)),
            lifetime: Box::pin(tokio::time::sleep(limits.max_lifetime)),
            _slot: slot,
        }
    }

    /// After a poll of the socket: progress restarts the idle clock; no progress past either
    /// deadline is an error that ends the connection.
    fn check<T>(
        &mut self,
        cx: &mut Context<'_>,
        polled: Poll<io::Result<T>>,
    ) -> Poll<io::Result<T>> {
        if polled.is_ready() {
            let next = tokio::time::Instant::now() + self.idle_timeout;
            self.idle.as_mut().reset(next);
        }
        if self.lifetime.as_mut().poll(cx).is_ready() {
            return Poll::Ready(Err(io::Error::new(
                io::ErrorKind::TimedOut,
                "connection open too long",
            )));
        }
        match polled {
            Poll::Pending if self.idle.as_mut().poll(cx).is_ready() => Poll::Ready(Err(
                io::Error::new(io::ErrorKind::TimedOut, "connection idle too long"),
            )),
            polled => polled,
        }
    }
}

impl AsyncRead for GuardedStream {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let polled = Pin::new(&mut this.inner).poll_read(cx, buf);
        this.check(cx, polled)
    }
}

impl AsyncWrite for GuardedStream {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = self.get_mut();
        let polled = Pin::new(&mut this.inner).poll_write(cx, buf);
        this.check(cx, polled)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        let polled = Pin::new(&mut this.inner).poll_flush(cx);
        this.check(cx, polled)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::Router;
    use tokio::io::{AsyncReadExt, AsyncWriteExt};

    #[tokio::test]
    async fn idle_and_capped_connections_are_closed() {
        let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let app = Router::new().fallback(|| async { "ok" });
        let limits = HttpLimits {
            max_connections: 4,
            idle_timeout: Duration::from_millis(300),
            max_lifetime: Duration::from_secs(30),
        };
        tokio::spawn(async move {
            axum::serve(GuardedListener::with_limits(listener, "test", limits), app)
                .await
                .unwrap();
        });
        let mut held = Vec::new();
        for _ in 0..limits.max_connections {
            held.push(TcpStream::connect(addr).await.unwrap());
        }
        // One over the cap is closed at once: it reads end-of-file.
        let mut over = TcpStream::connect(addr).await.unwrap();
        let mut buf = [0u8; 16];
        assert_eq!(over.read(&mut buf).await.unwrap_or(0), 0);
        // Idle ones are closed after the idle timeout, and then there is room again.
        tokio::time::sleep(limits.idle_timeout * 2).await;
        for mut s in held {
            assert_eq!(s.read(&mut buf).await.unwrap_or(0), 0);
        }
        let mut ok = TcpStream::connect(addr).await.unwrap();
        ok.write_all(b"GET / HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n")
            .await
            .unwrap();
        let mut text = String::new();
        ok.read_to_string(&mut text).await.unwrap();
        assert!(text.starts_with("HTTP/1.1 200"), "{text}");
    }
}
