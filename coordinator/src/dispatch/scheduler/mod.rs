//! The task queue over all trials: every evaluation the coordinator needs waits here until a worker
//! (a remote gRPC session or a local thread) has a free slot, is leased to it, and is answered by
//! the first valid result. Workers that vanish lose their leases, which go back to the front of the
//! queue; slow tasks are copied to idle workers once nothing else is queued; later duplicates are
//! dropped.
//!
//! Remote workers are not trusted: a sample of their results (and every task submitted with
//! [`Scheduler::submit_verified`]) is held back until a second evaluation on another worker, or on
//! a trusted one (the coordinator's own threads), agrees; a worker whose answer disagrees with a
//! trusted one is quarantined (dropped and refused from then on). A remote failure report never
//! fails a task: only a trusted worker's can. Hand-backs and failure reports are rate limited per
//! worker, and a worker never holds more leases than the threads it declared.
//!
//! The scheduler is generic over the task payload `P` and the result `R`, so the same queue serves
//! the trial loop (real tasks) and the dispatch benchmark (no-op tasks). Flow control is by credit:
//! a worker grants slots, and never holds more leases than it granted.
//!
//! One state behind one lock, its policies in modules of their own: `queue` (who may take
//! what, leases, releases), `reissue` (copies of stragglers), `trust` (verification,
//! disagreement, quarantine, strikes) and `stats` (counters and gauges); this module holds
//! the types, submission and the workers' credit.

use std::collections::{HashMap, HashSet, VecDeque};
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, oneshot};

mod queue;
mod reissue;
mod stats;
mod trust;

pub use stats::Stats;
use trust::sampled;
pub use trust::timed_out;

/// The scheduler's handle for one submitted task (unique for the scheduler's lifetime).
pub type TaskKey = u64;

/// The scheduler's handle for one connected worker session.
pub type WorkerId = u64;

/// Tuning of the queue; every field has a sensible default.
#[derive(Debug, Clone)]
pub struct SchedulerConfig {
    /// A session that sends nothing for this long is dropped and its tasks are re-queued.
    pub lease_timeout: Duration,
    /// A task leased for longer than `max(straggler_min, straggler_factor * mean task time)` may
    /// be copied to an idle worker when nothing else is queued (near the end of a generation).
    /// An idle local thread (trusted, with nothing else to do) copies a remote lease sooner: once
    /// it is older than the mean task time (see `Scheduler::trusted_threshold`).
    pub straggler_min: Duration,
    /// See `straggler_min`.
    pub straggler_factor: f64,
    /// Most copies of one task in flight at once (1 disables re-issue).
    pub max_copies: usize,
    /// This many evaluation failures reported for one task fail it for good.
    pub max_failures: usize,
    /// Most credit (free slots) one worker may hold; caps what a hostile worker can hoard. A
    /// worker's leases plus credit never exceed the threads it declared either.
    pub max_credit: u32,
    /// Fraction of remote results verified by a second evaluation before they are delivered.
    pub verify_fraction: f64,
    /// Hand-backs plus failure reports a worker may make within `strike_window` before it gets
    /// no tasks for one `strike_window`.
    pub max_strikes: usize,
    /// See `max_strikes`.
    pub strike_window: Duration,
}

impl Default for SchedulerConfig {
    fn default() -> Self {
        SchedulerConfig {
            lease_timeout: Duration::from_secs(10),
            straggler_min: Duration::from_secs(5),
            straggler_factor: 3.0,
            max_copies: 2,
            max_failures: 2,
            max_credit: 4096,
            verify_fraction: 0.02,
            max_strikes: 8,
            strike_window: Duration::from_secs(10),
        }
    }
}

/// Why a submitted task gave no result.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// A trusted worker found that the evaluation itself fails (after remote reports, if any).
    #[error("evaluation failed ({workers} reports): {message}")]
    Failed {
        /// How many failure reports there were.
        workers: usize,
        /// The last worker's message.
        message: String,
    },
    /// The scheduler was dropped before the task was answered.
    #[error("the scheduler shut down before the task was answered")]
    Closed,
}

/// Why a worker's answer for a key was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// No task with this key was ever submitted.
    #[error("unknown task key")]
    Unknown,
    /// The task was already answered (by this or another worker).
    #[error("task already done")]
    AlreadyDone,
    /// The task exists but is not leased to this worker.
    #[error("task not leased to this worker")]
    NotLeased,
}

/// What happened to an accepted result.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Completion {
    /// The first valid result: delivered to the submitter.
    Won,
    /// Kept until another evaluation confirms it (verification, or a disagreement to settle).
    Held,
}

/// Who a worker is, which decides what it is trusted with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorkerKind {
    /// A remote session: its results may be verified, its failure reports are only hints.
    Remote,
    /// The coordinator's own evaluation threads: trusted, take any task.
    Local,
    /// The coordinator's verification thread: trusted, takes only tasks that need a trusted
    /// evaluation (disagreements, remote failures, verifications no other worker can do).
    Verifier,
}

/// Whether two results of one task agree (results are deterministic, so honest ones always do).
pub type AgreeFn<R> = dyn Fn(&R, &R) -> bool + Send + Sync;

/// Whether a result can be compared at all: one that depends on the clock (a fit stopped by its
/// safety limit) can neither confirm nor contradict another evaluation.
pub type VerifiableFn<R> = dyn Fn(&R) -> bool + Send + Sync;

/// A task handed to a worker.
#[derive(Debug)]
pub struct Lease<P> {
    /// The key to answer with.
    pub key: TaskKey,
    /// What to evaluate.
    pub payload: Arc<P>,
}

struct Entry<P, R> {
    payload: Arc<P>,
    reply: Option<oneshot::Sender<Result<R, TaskError>>>,
    holders: Vec<(WorkerId, Instant)>,
    queued: bool,
    avoid: Vec<WorkerId>,
    failed_on: Vec<WorkerId>,
    /// Hold the first remote answer until a second evaluation agrees.
    verify: bool,
    /// Submitted with [`Scheduler::submit_verified`]: every answer is checked (the final
    /// front's paths). A remote worker that reports it failing, when another evaluation then
    /// succeeds, dodged the check and is quarantined.
    audited: bool,
    /// Names of the remote workers that reported an audited task as failing.
    dodgers: Vec<String>,
    /// Only a trusted worker may evaluate it now.
    trusted_only: bool,
    /// Remote answers held back, waiting for confirmation.
    answers: Vec<(WorkerId, R)>,
    /// When it was last queued (a task no connected worker takes for long goes to a trusted one).
    since: Instant,
}

struct Worker<P> {
    lane: mpsc::UnboundedSender<Lease<P>>,
    threads: usize,
    credit: u32,
    held: HashSet<TaskKey>,
    listed: bool,
    kind: WorkerKind,
    name: String,
    strikes: VecDeque<Instant>,
    benched_until: Option<Instant>,
    delivered: u64,
}

struct State<P, R> {
    next_key: TaskKey,
    next_worker: WorkerId,
    tasks: HashMap<TaskKey, Entry<P, R>>,
    queue: VecDeque<TaskKey>,
    workers: HashMap<WorkerId, Worker<P>>,
    idle: VecDeque<WorkerId>,
    lease_log: VecDeque<(Instant, TaskKey, WorkerId)>,
    mean_task_secs: Option<f64>,
    stats: Stats,
    refused_names: HashSet<String>,
    salt: u64,
}

/// The shared queue; cheap to clone (all clones are the same queue).
pub struct Scheduler<P, R> {
    state: Arc<Mutex<State<P, R>>>,
    config: Arc<SchedulerConfig>,
    agree: Arc<AgreeFn<R>>,
    verifiable: Arc<VerifiableFn<R>>,
}

impl<P, R> Clone for Scheduler<P, R> {
    fn clone(&self) -> Self {
        Scheduler {
            state: Arc::clone(&self.state),
            config: Arc::clone(&self.config),
            agree: Arc::clone(&self.agree),
            verifiable: Arc::clone(&self.verifiable),
        }
    }
}

impl<P, R> std::fmt::Debug for Scheduler<P, R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scheduler")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

/// The pending answer of one submitted task.
#[derive(Debug)]
pub struct Ticket<R> {
    key: TaskKey,
    rx: oneshot::Receiver<Result<R, TaskError>>,
}

impl<R> Ticket<R> {
    /// The key the task was queued under.
    pub fn key(&self) -> TaskKey {
        self.key
    }
}

impl<R> Future for Ticket<R> {
    type Output = Result<R, TaskError>;

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        Pin::new(&mut self.rx)
            .poll(cx)
            .map(|r| r.unwrap_or(Err(TaskError::Closed)))
    }
}

impl<P: Send + Sync + 'static, R: Send + 'static> Scheduler<P, R> {
    /// An empty queue with no workers, whose results never disagree (nothing to verify them by:
    /// no result is held back).
    pub fn new(config: SchedulerConfig) -> Self {
        let config = SchedulerConfig {
            verify_fraction: 0.0,
            ..config
        };
        Self::with_agreement(config, Arc::new(|_: &R, _: &R| true))
    }

    /// An empty queue whose results are compared with `agree` when verified.
    pub fn with_agreement(config: SchedulerConfig, agree: Arc<AgreeFn<R>>) -> Self {
        Scheduler {
            agree,
            verifiable: Arc::new(|_: &R| true),
            state: Arc::new(Mutex::new(State {
                next_key: 1,
                next_worker: 1,
                tasks: HashMap::new(),
                queue: VecDeque::new(),
                workers: HashMap::new(),
                idle: VecDeque::new(),
                lease_log: VecDeque::new(),
                mean_task_secs: None,
                stats: Stats::default(),
                refused_names: HashSet::new(),
                salt: rand::random(),
            })),
            config: Arc::new(config),
        }
    }

    /// The same queue, with only the results `verifiable` accepts compared (the others are
    /// delivered unverified).
    pub fn verifying_only(mut self, verifiable: Arc<VerifiableFn<R>>) -> Self {
        self.verifiable = verifiable;
        self
    }

    /// Whether `result` can be compared with another evaluation (see
    /// [`Scheduler::verifying_only`]).
    pub fn comparable(&self, result: &R) -> bool {
        (self.verifiable)(result)
    }

    /// The configuration the queue runs with.
    pub fn config(&self) -> &SchedulerConfig {
        &self.config
    }

    fn lock(&self) -> MutexGuard<'_, State<P, R>> {
        // No code path panics while holding the lock; recover the data if one ever did.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queue a task; the ticket resolves with the first valid result (for a sample of remote
    /// results, the first one another evaluation confirmed).
    pub fn submit(&self, payload: P) -> Ticket<R> {
        self.submit_with(payload, false)
    }

    /// Queue a task whose remote result is always confirmed by a second evaluation.
    pub fn submit_verified(&self, payload: P) -> Ticket<R> {
        self.submit_with(payload, true)
    }

    fn submit_with(&self, payload: P, always_verify: bool) -> Ticket<R> {
        let (tx, rx) = oneshot::channel();
        let mut st = self.lock();
        let key = st.next_key;
        st.next_key += 1;
        let verify = always_verify || sampled(key, st.salt, self.config.verify_fraction);
        st.tasks.insert(
            key,
            Entry {
                payload: Arc::new(payload),
                reply: Some(tx),
                holders: Vec::new(),
                queued: true,
                avoid: Vec::new(),
                failed_on: Vec::new(),
                verify,
                audited: always_verify,
                dodgers: Vec::new(),
                trusted_only: false,
                answers: Vec::new(),
                since: Instant::now(),
            },
        );
        st.queue.push_back(key);
        st.stats.submitted += 1;
        self.dispatch(&mut st);
        Ticket { key, rx }
    }

    /// Register a remote worker session with `threads` evaluation slots; leases arrive on `lane`.
    /// It gets no task until it grants credit.
    pub fn connect(&self, threads: usize, lane: mpsc::UnboundedSender<Lease<P>>) -> WorkerId {
        self.connect_as(threads, lane, "", WorkerKind::Remote)
    }

    /// Register a worker of `kind` called `name` (a quarantined name is refused by
    /// [`Scheduler::is_refused`], which the service checks first).
    pub fn connect_as(
        &self,
        threads: usize,
        lane: mpsc::UnboundedSender<Lease<P>>,
        name: &str,
        kind: WorkerKind,
    ) -> WorkerId {
        let mut st = self.lock();
        let id = st.next_worker;
        st.next_worker += 1;
        st.workers.insert(
            id,
            Worker {
                lane,
                threads: threads.max(1),
                credit: 0,
                held: HashSet::new(),
                listed: false,
                kind,
                name: name.to_string(),
                strikes: VecDeque::new(),
                benched_until: None,
                delivered: 0,
            },
        );
        id
    }

    /// The worker has `n` more free slots.
    pub fn grant(&self, worker: WorkerId, n: u32) {
        if n == 0 {
            return;
        }
        let mut st = self.lock();
        let max = self.config.max_credit;
        let Some(w) = st.workers.get_mut(&worker) else {
            return;
        };
        let room = w.threads.saturating_sub(w.held.len());
        let room = u32::try_from(room).unwrap_or(u32::MAX).min(max);
        w.credit = w.credit.saturating_add(n).min(room);
        if w.credit == 0 {
            return;
        }
        if !w.listed {
            w.listed = true;
            // The coordinator's own threads first: a free trusted slot takes the next queued
            // task before any remote worker (one that hoards would otherwise take them all).
            if w.kind == WorkerKind::Remote {
                st.idle.push_back(worker);
            } else {
                st.idle.push_front(worker);
            }
        }
        self.dispatch(&mut st);
    }

    /// The payload of `key` if it is leased to `worker` (to validate its result against).
    pub fn leased_payload(&self, worker: WorkerId, key: TaskKey) -> Result<Arc<P>, Refusal> {
        let st = self.lock();
        match st.tasks.get(&key) {
            Some(e) if e.holders.iter().any(|&(w, _)| w == worker) => Ok(Arc::clone(&e.payload)),
            Some(_) => Err(Refusal::NotLeased),
            None if key > 0 && key < st.next_key => Err(Refusal::AlreadyDone),
            None => Err(Refusal::Unknown),
        }
    }

    /// `worker` gives `key` back unfinished (graceful shutdown): re-queue it at once, for
    /// another worker when there is one.
    pub fn hand_back(&self, worker: WorkerId, key: TaskKey) {
        let mut st = self.lock();
        let held = st
            .tasks
            .get(&key)
            .is_some_and(|e| e.holders.iter().any(|&(w, _)| w == worker));
        if !held {
            return;
        }
        if let Some(e) = st.tasks.get_mut(&key)
            && !e.avoid.contains(&worker)
        {
            e.avoid.push(worker);
        }
        Self::release(&mut st, worker, key);
        self.strike(&mut st, worker);
        self.dispatch(&mut st);
    }

    /// The session ended (closed, broken or silent): every task it held goes back to the queue.
    pub fn disconnect(&self, worker: WorkerId) {
        let mut st = self.lock();
        Self::drop_worker(&mut st, worker);
        self.dispatch(&mut st);
    }

    /// Copy slow tasks to idle workers if nothing else is queued; call about once a second.
    pub fn tick(&self) {
        let mut st = self.lock();
        self.dispatch(&mut st);
    }
}

#[cfg(test)]
mod tests;
