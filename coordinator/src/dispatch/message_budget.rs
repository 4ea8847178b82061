//! One memory budget for every worker message being received at once, whatever the number of
//! connections: without it each connection may hold a message up to the size limit, so the
//! bound would be the connection cap times the limit (16 GiB at 1,024 connections of 16 MiB).
//!
//! The budget is a semaphore of bytes. A request body of the worker service is read through
//! [`BudgetedBody`], which follows the gRPC framing (a 5-byte prefix: a compression flag and the
//! message length, then the message) and, as soon as a prefix announces a message, takes that
//! many bytes from the budget before passing the rest of the message on to tonic's decoder. The
//! bytes go back when the decoder asks for more data after the message: tonic decodes every
//! complete message it holds before reading on, and the session handles each message before
//! asking for the next, so the budget covers a message from its prefix until it was handled.
//! A message that finds no room waits (its sender is held back by HTTP/2 flow control); one that
//! still finds none after the wait ends its session with `RESOURCE_EXHAUSTED` and the reason, so
//! its tasks are re-queued and the worker reconnects later.

use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::task::{Context, Poll, ready};
use std::time::Duration;

use http_body::{Frame, SizeHint};
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tonic::Status;
use tonic::body::Body;
use tonic::codegen::{Bytes, Service, http};
use tonic::server::NamedService;

/// The shared budget: bytes of worker messages that may be held at once.
#[derive(Debug)]
pub struct MessageBudget {
    bytes: Arc<Semaphore>,
    total: usize,
    max_message: usize,
    wait: Duration,
    refused: AtomicU64,
}

impl MessageBudget {
    /// A budget of `total` bytes for messages of at most `max_message` bytes (larger ones are
    /// refused by tonic's own limit and take nothing); a message waits at most `wait` for room.
    /// `total` is raised to `max_message` if below it, so that the largest allowed message fits.
    pub fn new(total: usize, max_message: usize, wait: Duration) -> Arc<Self> {
        let total = total.max(max_message).min(Semaphore::MAX_PERMITS);
        Arc::new(MessageBudget {
            bytes: Arc::new(Semaphore::new(total)),
            total,
            max_message,
            wait,
            refused: AtomicU64::new(0),
        })
    }

    /// The budget in bytes.
    pub fn total(&self) -> usize {
        self.total
    }

    /// Bytes held now by messages being received or handled.
    pub fn in_use(&self) -> usize {
        self.total.saturating_sub(self.bytes.available_permits())
    }

    /// Messages refused so far because the budget had no room for them in time.
    pub fn refused(&self) -> u64 {
        self.refused.load(Ordering::Relaxed)
    }

    /// Take `len` bytes: at once, or after waiting up to the budget's wait; the refusal says why.
    fn acquire(self: &Arc<Self>, len: u32) -> Acquiring {
        let budget = Arc::clone(self);
        if let Ok(permit) = Arc::clone(&self.bytes).try_acquire_many_owned(len) {
            return Acquiring::Ready(permit);
        }
        Acquiring::Waiting(Box::pin(async move {
            let wait = budget.wait;
            let acquired =
                tokio::time::timeout(wait, Arc::clone(&budget.bytes).acquire_many_owned(len)).await;
            match acquired {
                Ok(Ok(permit)) => Ok(permit),
                _ => {
                    budget.refused.fetch_add(1, Ordering::Relaxed);
                    Err(Status::resource_exhausted(format!(
                        "the coordinator's memory budget for messages being received is full: a message of {len} bytes found no room within {:.1} s ({} of {} bytes held by other messages); the session ends, its tasks are re-queued, reconnect later",
                        wait.as_secs_f64(),
                        budget.in_use(),
                        budget.total
                    )))
                }
            }
        }))
    }
}

type PermitFuture = Pin<Box<dyn Future<Output = Result<OwnedSemaphorePermit, Status>> + Send>>;

enum Acquiring {
    Ready(OwnedSemaphorePermit),
    Waiting(PermitFuture),
}

/// Where the reader is in the gRPC framing of a request body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Framing {
    /// Reading a message's 5-byte prefix; `got` bytes of it so far.
    Prefix { prefix: [u8; 5], got: usize },
    /// Inside a message, `left` bytes to go.
    Message { left: u64 },
}

/// What scanning a chunk found.
#[derive(Debug, PartialEq, Eq)]
enum Scanned {
    /// The whole chunk was scanned.
    End,
    /// A prefix announcing a message of `len` bytes ends at offset `at`.
    Message { at: usize, len: u32 },
}

impl Framing {
    const START: Framing = Framing::Prefix {
        prefix: [0; 5],
        got: 0,
    };

    /// Scan `data` from `from`; `completed` counts the messages whose last byte was scanned.
    fn scan(&mut self, data: &[u8], from: usize, completed: &mut usize) -> Scanned {
        let mut at = from;
        while at < data.len() {
            match self {
                Framing::Prefix { prefix, got } => {
                    let take = (5 - *got).min(data.len() - at);
                    prefix[*got..*got + take].copy_from_slice(&data[at..at + take]);
                    *got += take;
                    at += take;
                    if *got == 5 {
                        let len = u32::from_be_bytes([prefix[1], prefix[2], prefix[3], prefix[4]]);
                        if len == 0 {
                            *self = Framing::START;
                        } else {
                            *self = Framing::Message {
                                left: u64::from(len),
                            };
                            return Scanned::Message { at, len };
                        }
                    }
                }
                Framing::Message { left } => {
                    let take = (*left).min((data.len() - at) as u64);
                    *left -= take;
                    at += take as usize;
                    if *left == 0 {
                        *completed += 1;
                        *self = Framing::START;
                    }
                }
            }
        }
        Scanned::End
    }
}

/// A request body whose messages are held only with room in the [`MessageBudget`].
pub struct BudgetedBody {
    inner: Body,
    budget: Arc<MessageBudget>,
    framing: Framing,
    /// The chunk being scanned and the offset reached; passed on once scanned.
    pending: Option<(Bytes, usize)>,
    waiting: Option<PermitFuture>,
    /// The permit of the message being received (none for one over the size limit).
    current: Option<OwnedSemaphorePermit>,
    /// Permits of messages received in full, returned when the decoder asks for more data.
    done: Vec<OwnedSemaphorePermit>,
}

impl std::fmt::Debug for BudgetedBody {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BudgetedBody")
            .field("framing", &self.framing)
            .field("held", &(self.current.is_some(), self.done.len()))
            .finish_non_exhaustive()
    }
}

impl BudgetedBody {
    /// Read `inner` within `budget`.
    pub fn new(inner: Body, budget: Arc<MessageBudget>) -> Self {
        BudgetedBody {
            inner,
            budget,
            framing: Framing::START,
            pending: None,
            waiting: None,
            current: None,
            done: Vec::new(),
        }
    }

    /// Scan the pending chunk on; true when it is fully scanned, false when a permit is needed
    /// (then `waiting` or `current` is set).
    fn scan_pending(&mut self) -> bool {
        let Some((chunk, from)) = &mut self.pending else {
            return true;
        };
        let mut completed = 0;
        let scanned = self.framing.scan(chunk, *from, &mut completed);
        // At most one message is open at a time: the one completed is the current one.
        if completed > 0
            && let Some(permit) = self.current.take()
        {
            self.done.push(permit);
        }
        match scanned {
            Scanned::End => true,
            Scanned::Message { at, len } => {
                *from = at;
                if len as usize > self.budget.max_message {
                    // tonic refuses it on its prefix; nothing of it is buffered.
                    return false;
                }
                match self.budget.acquire(len) {
                    Acquiring::Ready(permit) => self.current = Some(permit),
                    Acquiring::Waiting(f) => self.waiting = Some(f),
                }
                false
            }
        }
    }
}

impl http_body::Body for BudgetedBody {
    type Data = Bytes;
    type Error = Status;

    fn poll_frame(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, Status>>> {
        let this = self.get_mut();
        loop {
            if let Some(waiting) = &mut this.waiting {
                let acquired = ready!(waiting.as_mut().poll(cx));
                this.waiting = None;
                match acquired {
                    Ok(permit) => this.current = Some(permit),
                    Err(status) => {
                        this.pending = None;
                        return Poll::Ready(Some(Err(status)));
                    }
                }
            }
            if this.pending.is_some() {
                if this.scan_pending()
                    && let Some((chunk, _)) = this.pending.take()
                {
                    return Poll::Ready(Some(Ok(Frame::data(chunk))));
                }
                continue;
            }
            // The decoder wants more data: every message received in full was decoded and
            // handled, so its bytes go back to the budget.
            this.done.clear();
            match ready!(Pin::new(&mut this.inner).poll_frame(cx)) {
                Some(Ok(frame)) => match frame.into_data() {
                    Ok(data) => this.pending = Some((data, 0)),
                    Err(frame) => return Poll::Ready(Some(Ok(frame))),
                },
                other => return Poll::Ready(other),
            }
        }
    }

    fn is_end_stream(&self) -> bool {
        self.pending.is_none() && self.waiting.is_none() && self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

/// A service whose request bodies are read within a [`MessageBudget`].
#[derive(Debug, Clone)]
pub struct Budgeted<S> {
    inner: S,
    budget: Arc<MessageBudget>,
}

impl<S> Budgeted<S> {
    /// `inner`, its requests read within `budget`.
    pub fn new(inner: S, budget: Arc<MessageBudget>) -> Self {
        Budgeted { inner, budget }
    }
}

impl<S> Service<http::Request<Body>> for Budgeted<S>
where
    S: Service<http::Request<Body>>,
{
    type Response = S::Response;
    type Error = S::Error;
    type Future = S::Future;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, request: http::Request<Body>) -> S::Future {
        let budget = Arc::clone(&self.budget);
        self.inner
            .call(request.map(|body| Body::new(BudgetedBody::new(body, budget))))
    }
}

impl<S: NamedService> NamedService for Budgeted<S> {
    const NAME: &'static str = S::NAME;
}

#[cfg(test)]
mod tests {
    use super::*;
    use http_body_util::BodyExt;

    /// gRPC frames of messages of these lengths, concatenated.
    fn framed(lens: &[u32]) -> Vec<u8> {
        let mut out = Vec::new();
        for &len in lens {
            out.push(0);
            out.extend_from_slice(&len.to_be_bytes());
            out.extend(std::iter::repeat_n(7u8, len as usize));
        }
        out
    }

    #[test]
    fn the_framing_is_followed_across_chunk_boundaries() {
        let data = framed(&[3, 0, 10]);
        for split in 0..data.len() {
            let mut framing = Framing::START;
            let mut completed = 0;
            let mut announced = Vec::new();
            for part in [&data[..split], &data[split..]] {
                let mut from = 0;
                while let Scanned::Message { at, len } = framing.scan(part, from, &mut completed) {
                    announced.push(len);
                    from = at;
                }
            }
            assert_eq!(announced, [3, 10], "split at {split}");
            assert_eq!(completed, 2, "split at {split}");
            assert_eq!(framing, Framing::START);
        }
    }

    /// A body of `chunks` sent as they come on a channel.
    fn channel_body() -> (
        tokio::sync::mpsc::Sender<Result<Frame<Bytes>, Status>>,
        Body,
    ) {
        let (tx, rx) = tokio::sync::mpsc::channel(8);
        let stream = tokio_stream::wrappers::ReceiverStream::new(rx);
        (tx, Body::new(http_body_util::StreamBody::new(stream)))
    }

    #[tokio::test]
    async fn messages_hold_their_bytes_until_the_next_read_and_wait_or_are_refused_when_full() {
        let budget = MessageBudget::new(100, 60, Duration::from_millis(300));
        assert_eq!(budget.total(), 100);
        let (tx_a, body_a) = channel_body();
        let (tx_b, body_b) = channel_body();
        let mut a = BudgetedBody::new(body_a, Arc::clone(&budget));
        let mut b = BudgetedBody::new(body_b, Arc::clone(&budget));
        // a: a 60-byte message, its first 20 bytes; it holds 60 from its prefix on.
        let msg = framed(&[60]);
        tx_a.send(Ok(Frame::data(Bytes::copy_from_slice(&msg[..25]))))
            .await
            .unwrap();
        let got = a.frame().await.unwrap().unwrap().into_data().unwrap();
        assert_eq!(got.len(), 25);
        assert_eq!(budget.in_use(), 60);
        // b: a 50-byte message cannot fit (60 + 50 > 100): it waits, then is refused.
        tx_b.send(Ok(Frame::data(Bytes::from(framed(&[50])))))
            .await
            .unwrap();
        let status = b.frame().await.unwrap().unwrap_err();
        assert_eq!(status.code(), tonic::Code::ResourceExhausted);
        assert!(
            status.message().contains("50 bytes") && status.message().contains("60 of 100"),
            "{}",
            status.message()
        );
        assert_eq!(budget.refused(), 1);
        // a's message completes; its bytes stay held until a is read again.
        tx_a.send(Ok(Frame::data(Bytes::copy_from_slice(&msg[25..]))))
            .await
            .unwrap();
        a.frame().await.unwrap().unwrap();
        assert_eq!(budget.in_use(), 60);
        // b (a new session) waits for room, which a's next read frees.
        let (tx_c, body_c) = channel_body();
        let mut c = BudgetedBody::new(body_c, Arc::clone(&budget));
        tx_c.send(Ok(Frame::data(Bytes::from(framed(&[50])))))
            .await
            .unwrap();
        let waiting = tokio::spawn(async move {
            let frame = c.frame().await;
            (frame.is_some_and(|f| f.is_ok()), c)
        });
        tokio::time::sleep(Duration::from_millis(50)).await;
        assert!(!waiting.is_finished(), "no room yet: the message waits");
        drop(tx_a);
        assert!(a.frame().await.is_none());
        // a's bytes went back when it was read on: c got them.
        let (received, c) = waiting.await.unwrap();
        assert!(received);
        assert_eq!(budget.in_use(), 50);
        drop(c);
        assert_eq!(budget.in_use(), 0, "a dropped body gives its bytes back");
        // Over the size limit: tonic refuses it, the budget takes nothing for it.
        let (tx_d, body_d) = channel_body();
        let mut d = BudgetedBody::new(body_d, Arc::clone(&budget));
        tx_d.send(Ok(Frame::data(Bytes::from(framed(&[90])))))
            .await
            .unwrap();
        d.frame().await.unwrap().unwrap();
        assert_eq!(budget.in_use(), 0);
    }
}
