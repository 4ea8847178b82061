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

use std::collections::{HashMap, HashSet, VecDeque};
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use tokio::sync::{mpsc, oneshot};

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

/// Counters and gauges of the queue, for logs and `/metrics`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    /// Connected worker sessions (local pools count as one each).
    pub workers: usize,
    /// Evaluation slots the connected workers announced.
    pub threads: usize,
    /// Tasks waiting for a worker.
    pub queued: usize,
    /// Tasks leased to at least one worker.
    pub leased: usize,
    /// Tasks ever submitted.
    pub submitted: u64,
    /// Tasks answered with a valid result.
    pub completed: u64,
    /// Results refused by validation (bad content, unknown or foreign key).
    pub rejected: u64,
    /// Valid results that came after the first one.
    pub duplicates: u64,
    /// Leases returned to the queue (disconnect, silence, hand-back, rejection, failure).
    pub requeued: u64,
    /// Copies of slow tasks given to idle workers.
    pub reissued: u64,
    /// Failures reported by workers.
    pub failures: u64,
    /// Tasks given up (a trusted worker's evaluation failed).
    pub failed: u64,
    /// Remote results held back and checked against a second evaluation.
    pub verified: u64,
    /// Results that disagreed with another evaluation of the same task.
    pub disagreements: u64,
    /// Workers quarantined for a result a trusted evaluation contradicted.
    pub quarantined: u64,
    /// Times a worker was benched for too many hand-backs and failure reports.
    pub benched: u64,
    /// Remote summary results received (tasks that asked for no paths), valid or not.
    pub summary_results: u64,
    /// Their encoded bytes in total.
    pub summary_bytes: u64,
    /// The largest of them, in bytes.
    pub summary_bytes_max: u64,
    /// Remote results with full paths received.
    pub path_results: u64,
    /// Their encoded bytes in total.
    pub path_bytes: u64,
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

    /// Whether a worker of this name was quarantined in this run.
    pub fn is_refused(&self, name: &str) -> bool {
        self.lock().refused_names.contains(name)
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
            st.idle.push_back(worker);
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

    /// A valid result from `worker`: the first one answers the task, later ones are refused as
    /// [`Refusal::AlreadyDone`] (and counted as duplicates).
    pub fn complete(
        &self,
        worker: WorkerId,
        key: TaskKey,
        result: R,
    ) -> Result<Completion, Refusal> {
        let mut guard = self.lock();
        let st = &mut *guard;
        let leased_at = match st.tasks.get(&key) {
            Some(e) => match e.holders.iter().find(|&&(w, _)| w == worker) {
                Some(&(_, at)) => at,
                None => return Err(Refusal::NotLeased),
            },
            None if key > 0 && key < st.next_key => {
                st.stats.duplicates += 1;
                return Err(Refusal::AlreadyDone);
            }
            None => return Err(Refusal::Unknown),
        };
        let kind = st
            .workers
            .get(&worker)
            .map_or(WorkerKind::Remote, |w| w.kind);
        let trusted = kind != WorkerKind::Remote;
        let Some(entry) = st.tasks.get_mut(&key) else {
            return Err(Refusal::Unknown);
        };
        // A result that cannot be compared is delivered as it is: never held, never counted as
        // verified or as a disagreement, and it quarantines nobody.
        let verifiable = &self.verifiable;
        let comparable = verifiable(&result) && entry.answers.iter().all(|(_, r)| verifiable(r));
        if comparable && (!entry.answers.is_empty() || (!trusted && entry.verify)) {
            let agree = &self.agree;
            let disagreeing: Vec<WorkerId> = entry
                .answers
                .iter()
                .filter(|(_, r)| !agree(r, &result))
                .map(|&(w, _)| w)
                .collect();
            if !entry.answers.is_empty() {
                st.stats.verified += 1;
            }
            if trusted {
                // A trusted evaluation settles it: whoever said otherwise lied.
                for w in disagreeing {
                    st.stats.disagreements += 1;
                    self.quarantine(st, w);
                }
            } else if entry.answers.is_empty() || !disagreeing.is_empty() {
                if !disagreeing.is_empty() {
                    st.stats.disagreements += 1;
                    entry.trusted_only = true;
                }
                entry.answers.push((worker, result));
                if !entry.avoid.contains(&worker) {
                    entry.avoid.push(worker);
                }
                Self::release(st, worker, key);
                self.dispatch(st);
                return Ok(Completion::Held);
            }
        }
        let Some(mut entry) = st.tasks.remove(&key) else {
            return Err(Refusal::Unknown);
        };
        if let Some(w) = st.workers.get_mut(&worker) {
            w.delivered += 1;
        }
        for &(w, _) in &entry.holders {
            if let Some(worker) = st.workers.get_mut(&w) {
                worker.held.remove(&key);
            }
        }
        let secs = leased_at.elapsed().as_secs_f64();
        st.mean_task_secs = Some(match st.mean_task_secs {
            Some(m) => 0.9 * m + 0.1 * secs,
            None => secs,
        });
        st.stats.completed += 1;
        if let Some(reply) = entry.reply.take() {
            // The submitter may have stopped waiting; that is not an error of the worker.
            let _ = reply.send(Ok(result));
        }
        Ok(Completion::Won)
    }

    /// `worker` sent an invalid result for `key`: drop its lease and run the task elsewhere.
    pub fn reject(&self, worker: WorkerId, key: TaskKey) {
        let mut st = self.lock();
        st.stats.rejected += 1;
        if let Some(e) = st.tasks.get_mut(&key)
            && !e.avoid.contains(&worker)
        {
            e.avoid.push(worker);
        }
        Self::release(&mut st, worker, key);
        self.dispatch(&mut st);
    }

    /// Count an answer refused before it reached [`Scheduler::complete`]: a late duplicate for
    /// [`Refusal::AlreadyDone`], a rejection otherwise.
    pub fn count_refused(&self, why: Refusal) {
        let mut st = self.lock();
        match why {
            Refusal::AlreadyDone => st.stats.duplicates += 1,
            Refusal::Unknown | Refusal::NotLeased => st.stats.rejected += 1,
        }
    }

    /// Count one remote result of `bytes` encoded bytes, a full one when `paths`.
    pub fn count_result_bytes(&self, bytes: usize, paths: bool) {
        let bytes = bytes as u64;
        let mut st = self.lock();
        let s = &mut st.stats;
        if paths {
            s.path_results += 1;
            s.path_bytes += bytes;
        } else {
            s.summary_results += 1;
            s.summary_bytes += bytes;
            s.summary_bytes_max = s.summary_bytes_max.max(bytes);
        }
    }

    /// Remote `worker` reports that evaluating `key` failed: the task runs elsewhere. A remote
    /// report never fails the task: after `max_failures` reports from different sessions, only a
    /// trusted worker may evaluate it, and its failure ([`Scheduler::fail_now`]) is final.
    pub fn fail(&self, worker: WorkerId, key: TaskKey, _message: &str) {
        let mut st = self.lock();
        st.stats.failures += 1;
        let Some(e) = st.tasks.get_mut(&key) else {
            return;
        };
        if !e.holders.iter().any(|&(w, _)| w == worker) {
            return;
        }
        if !e.failed_on.contains(&worker) {
            e.failed_on.push(worker);
        }
        if !e.avoid.contains(&worker) {
            e.avoid.push(worker);
        }
        if e.failed_on.len() >= self.config.max_failures {
            e.trusted_only = true;
        }
        Self::release(&mut st, worker, key);
        self.strike(&mut st, worker);
        self.dispatch(&mut st);
    }

    /// Count a hand-back or failure report against `worker`; too many within the window bench
    /// it (no new leases) for one window.
    fn strike(&self, st: &mut State<P, R>, worker: WorkerId) {
        let now = Instant::now();
        let window = self.config.strike_window;
        let Some(w) = st.workers.get_mut(&worker) else {
            return;
        };
        if w.kind != WorkerKind::Remote {
            return;
        }
        w.strikes.push_back(now);
        while w
            .strikes
            .front()
            .is_some_and(|&t| now.duration_since(t) > window)
        {
            w.strikes.pop_front();
        }
        if w.strikes.len() > self.config.max_strikes {
            w.strikes.clear();
            w.benched_until = Some(now + window);
            st.stats.benched += 1;
            tracing::warn!(
                worker = %w.name,
                window_s = window.as_secs_f64(),
                "too many hand-backs and failure reports: no tasks for this worker for a while"
            );
        }
    }

    /// Drop `worker` for a result a trusted evaluation contradicted: its leases go back to the
    /// queue, its held-back answers are discarded, and its name is refused from now on.
    fn quarantine(&self, st: &mut State<P, R>, worker: WorkerId) {
        st.stats.quarantined += 1;
        if let Some(w) = st.workers.get(&worker) {
            tracing::error!(
                worker = %w.name,
                results_delivered = w.delivered,
                "worker quarantined: a trusted evaluation contradicted its result"
            );
            if !w.name.is_empty() {
                let name = w.name.clone();
                st.refused_names.insert(name);
            }
        }
        for e in st.tasks.values_mut() {
            e.answers.retain(|&(w, _)| w != worker);
        }
        Self::drop_worker(st, worker);
    }

    /// A trusted worker (the local pool, whose evaluation is deterministic) reports that
    /// evaluating `key` failed: fail the task at once, retrying cannot help.
    pub fn fail_now(&self, worker: WorkerId, key: TaskKey, message: &str) {
        let mut st = self.lock();
        st.stats.failures += 1;
        if st
            .tasks
            .get(&key)
            .is_some_and(|e| e.holders.iter().any(|&(w, _)| w == worker))
        {
            Self::give_up(&mut st, key, message);
        }
        self.dispatch(&mut st);
    }

    fn give_up(st: &mut State<P, R>, key: TaskKey, message: &str) {
        let Some(mut entry) = st.tasks.remove(&key) else {
            return;
        };
        for &(w, _) in &entry.holders {
            if let Some(worker) = st.workers.get_mut(&w) {
                worker.held.remove(&key);
            }
        }
        st.queue.retain(|&k| k != key);
        st.stats.failed += 1;
        if let Some(reply) = entry.reply.take() {
            let _ = reply.send(Err(TaskError::Failed {
                workers: entry.failed_on.len().max(1),
                message: message.to_string(),
            }));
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

    /// A snapshot of the counters and gauges.
    pub fn stats(&self) -> Stats {
        let st = self.lock();
        let mut s = st.stats.clone();
        s.workers = st.workers.len();
        s.threads = st.workers.values().map(|w| w.threads).sum();
        s.queued = st.queue.len();
        s.leased = st.tasks.len() - st.queue.len();
        s
    }

    /// Remove `worker`'s lease on `key`; re-queue the task (at the front) if nobody holds it.
    fn release(st: &mut State<P, R>, worker: WorkerId, key: TaskKey) {
        if let Some(w) = st.workers.get_mut(&worker) {
            w.held.remove(&key);
        }
        let Some(e) = st.tasks.get_mut(&key) else {
            return;
        };
        let before = e.holders.len();
        e.holders.retain(|&(w, _)| w != worker);
        if e.holders.len() < before && e.holders.is_empty() && !e.queued {
            e.queued = true;
            e.since = Instant::now();
            st.queue.push_front(key);
            st.stats.requeued += 1;
        } else if e.holders.len() < before {
            // The others' leases may have left the re-issue log while the task had its most
            // copies: make them eligible for a copy again.
            for &(w, at) in e.holders.iter().rev() {
                st.lease_log.push_front((at, key, w));
            }
        }
    }

    fn drop_worker(st: &mut State<P, R>, worker: WorkerId) {
        let Some(w) = st.workers.remove(&worker) else {
            return;
        };
        let mut held: Vec<TaskKey> = w.held.into_iter().collect();
        // Re-queue in key order (oldest first at the front) whatever the set's order.
        held.sort_unstable_by(|a, b| b.cmp(a));
        for key in held {
            Self::release(st, worker, key);
        }
        st.idle.retain(|&w| w != worker);
    }

    /// Whether `wid` may take `entry` now (credit aside).
    fn may_take(entry: &Entry<P, R>, wid: WorkerId, w: &Worker<P>, now: Instant) -> bool {
        if w.benched_until.is_some_and(|t| t > now) {
            return false;
        }
        match w.kind {
            WorkerKind::Verifier => entry.trusted_only,
            WorkerKind::Local => true,
            WorkerKind::Remote => {
                !entry.trusted_only
                    && !entry.avoid.contains(&wid)
                    && !entry.holders.iter().any(|&(h, _)| h == wid)
            }
        }
    }

    /// Hand queued tasks to workers with credit; then copy stragglers to idle workers.
    fn dispatch(&self, st: &mut State<P, R>) {
        let now = Instant::now();
        let threshold = self.straggler_threshold(st);
        let mut dead = Vec::new();
        let mut skipped: Vec<TaskKey> = Vec::new();
        while !st.queue.is_empty() && !st.idle.is_empty() {
            let Some(key) = st.queue.pop_front() else {
                break;
            };
            let Some(entry) = st.tasks.get(&key) else {
                continue;
            };
            let pick = st.idle.iter().position(|wid| {
                st.workers
                    .get(wid)
                    .is_some_and(|w| Self::may_take(entry, *wid, w, now))
            });
            let Some(i) = pick else {
                // A worker that may take it but never has a free slot (it hoards them) must not
                // keep it waiting: after a straggler's time, a trusted worker takes it, or with
                // none connected, the workers that refused it already may take it again.
                let stuck = now.duration_since(entry.since) >= threshold;
                if (stuck || !Self::someone_may_take(st, entry)) && Self::widen(st, key) {
                    st.queue.push_front(key);
                    continue;
                }
                skipped.push(key);
                continue;
            };
            let wid = st.idle[i];
            if !self.lease_to(st, key, wid, now, &mut dead) {
                st.queue.push_front(key);
            }
        }
        for key in skipped.into_iter().rev() {
            st.queue.push_front(key);
        }
        // Idle workers left now can take none of the queued tasks: give them copies of slow ones.
        if !st.idle.is_empty() && self.config.max_copies > 1 {
            self.reissue(st, now, &mut dead);
        }
        for w in dead {
            Self::drop_worker(st, w);
        }
    }

    /// Lease `key` to `wid` (which is on the idle list); false if the worker is gone.
    fn lease_to(
        &self,
        st: &mut State<P, R>,
        key: TaskKey,
        wid: WorkerId,
        now: Instant,
        dead: &mut Vec<WorkerId>,
    ) -> bool {
        let Some(entry) = st.tasks.get_mut(&key) else {
            return true;
        };
        let Some(w) = st.workers.get_mut(&wid) else {
            st.idle.retain(|&x| x != wid);
            return false;
        };
        let lease = Lease {
            key,
            payload: Arc::clone(&entry.payload),
        };
        if w.lane.send(lease).is_err() {
            st.idle.retain(|&x| x != wid);
            if let Some(w) = st.workers.get_mut(&wid) {
                w.listed = false;
            }
            dead.push(wid);
            return false;
        }
        entry.queued = false;
        entry.holders.push((wid, now));
        w.held.insert(key);
        w.credit -= 1;
        if w.credit == 0 {
            w.listed = false;
            st.idle.retain(|&x| x != wid);
        }
        st.lease_log.push_back((now, key, wid));
        true
    }

    /// Whether some connected worker other than its holders may ever take `entry` (credit and
    /// benches aside).
    fn someone_may_take(st: &State<P, R>, entry: &Entry<P, R>) -> bool {
        st.workers.iter().any(|(wid, w)| match w.kind {
            WorkerKind::Local => true,
            WorkerKind::Verifier => entry.trusted_only,
            WorkerKind::Remote => {
                !entry.trusted_only
                    && !entry.avoid.contains(wid)
                    && !entry.holders.iter().any(|&(h, _)| h == *wid)
            }
        })
    }

    /// Widen who may take `key` once the workers it was left to refused it (they failed, handed
    /// it back or answered it already): a trusted worker if one is connected, else everyone
    /// again. False if nothing could be widened.
    fn widen(st: &mut State<P, R>, key: TaskKey) -> bool {
        let trusted = st.workers.values().any(|w| w.kind != WorkerKind::Remote);
        let Some(e) = st.tasks.get_mut(&key) else {
            return false;
        };
        if e.trusted_only || (e.avoid.is_empty() && e.answers.is_empty()) {
            return false;
        }
        if trusted {
            e.trusted_only = true;
            true
        } else if !e.avoid.is_empty() {
            // No trusted worker to ask: start over with everyone.
            e.avoid.clear();
            true
        } else {
            false
        }
    }

    fn straggler_threshold(&self, st: &State<P, R>) -> Duration {
        let by_mean = st
            .mean_task_secs
            .map(|m| Duration::from_secs_f64((m * self.config.straggler_factor).min(1e6)))
            .unwrap_or_default();
        by_mean.max(self.config.straggler_min)
    }

    fn reissue(&self, st: &mut State<P, R>, now: Instant, dead: &mut Vec<WorkerId>) {
        let threshold = self.straggler_threshold(st);
        let mut skipped = Vec::new();
        while let Some(&(at, key, holder)) = st.lease_log.front() {
            if st.idle.is_empty() {
                break;
            }
            let live = st.tasks.get(&key).is_some_and(|e| {
                !e.queued && e.holders.iter().any(|&(w, t)| w == holder && t == at)
            });
            if !live {
                st.lease_log.pop_front();
                continue;
            }
            if now.duration_since(at) < threshold {
                break;
            }
            st.lease_log.pop_front();
            let Some(e) = st.tasks.get(&key) else {
                continue;
            };
            if e.holders.len() >= self.config.max_copies {
                continue;
            }
            let pick = st.idle.iter().position(|wid| {
                st.workers
                    .get(wid)
                    .is_some_and(|w| Self::may_take(e, *wid, w, now))
            });
            let Some(i) = pick else {
                // The idle workers all refused it already, and nobody else connected may take
                // it, or nobody did for twice a straggler's time (a verified task whose other
                // holder hoards it, next to workers that hoard too): widen, then try again.
                let stuck = now.duration_since(at) >= threshold * 2;
                if (stuck || !Self::someone_may_take(st, e)) && Self::widen(st, key) {
                    st.lease_log.push_front((at, key, holder));
                    continue;
                }
                // No suitable idle worker now; keep the task eligible for a later tick, and
                // look at the leases behind it (a bounded number, so that a tick stays cheap).
                skipped.push((at, key, holder));
                if skipped.len() >= MAX_SKIPPED_LEASES {
                    break;
                }
                continue;
            };
            let wid = st.idle[i];
            if self.lease_to(st, key, wid, now, dead) {
                st.stats.reissued += 1;
                // Keep the original lease eligible too in case the copy's worker vanishes.
                st.lease_log.push_back((at, key, holder));
            }
        }
        for lease in skipped.into_iter().rev() {
            st.lease_log.push_front(lease);
        }
    }
}

/// Most slow leases one pass of re-issue passes over because no idle worker may copy them.
const MAX_SKIPPED_LEASES: usize = 64;

/// Whether task `key` is in the verified sample: a hash of the key and the run's salt below
/// `fraction` (the choice is unpredictable to workers and changes no result).
fn sampled(key: TaskKey, salt: u64, fraction: f64) -> bool {
    if fraction <= 0.0 {
        return false;
    }
    let mut h = (key ^ salt).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    h ^= h >> 31;
    h = h.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64 <= fraction
}

#[cfg(test)]
mod tests {
    use super::*;

    type Sched = Scheduler<u32, u32>;

    fn worker(s: &Sched, credit: u32) -> (WorkerId, mpsc::UnboundedReceiver<Lease<u32>>) {
        let (tx, rx) = mpsc::unbounded_channel();
        let id = s.connect(credit as usize, tx);
        s.grant(id, credit);
        (id, rx)
    }

    fn drain(rx: &mut mpsc::UnboundedReceiver<Lease<u32>>) -> Vec<(TaskKey, u32)> {
        let mut out = Vec::new();
        while let Ok(l) = rx.try_recv() {
            out.push((l.key, *l.payload));
        }
        out
    }

    fn quiet() -> SchedulerConfig {
        SchedulerConfig {
            straggler_min: Duration::from_secs(3600),
            ..SchedulerConfig::default()
        }
    }

    #[tokio::test]
    async fn leases_respect_credit_and_first_result_wins() {
        let s = Sched::new(quiet());
        let tickets: Vec<_> = (0..5).map(|i| s.submit(i)).collect();
        let (a, mut ra) = worker(&s, 2);
        let got = drain(&mut ra);
        assert_eq!(got.iter().map(|g| g.1).collect::<Vec<_>>(), vec![0, 1]);
        assert_eq!(s.stats().queued, 3);
        assert_eq!(s.complete(a, got[0].0, 100), Ok(Completion::Won));
        assert_eq!(s.complete(a, got[0].0, 101), Err(Refusal::AlreadyDone));
        assert_eq!(s.complete(a, 999, 1), Err(Refusal::Unknown));
        assert_eq!(s.complete(a, tickets[4].key(), 1), Err(Refusal::NotLeased));
        s.grant(a, 1);
        assert_eq!(drain(&mut ra).len(), 1);
        let mut it = tickets.into_iter();
        assert_eq!(it.next().unwrap().await, Ok(100));
        let st = s.stats();
        assert_eq!((st.completed, st.duplicates, st.queued), (1, 1, 2));
    }

    #[tokio::test]
    async fn disconnect_requeues_at_the_front_for_another_worker() {
        let s = Sched::new(quiet());
        let t: Vec<_> = (0..3).map(|i| s.submit(i)).collect();
        let (a, mut ra) = worker(&s, 2);
        assert_eq!(drain(&mut ra).len(), 2);
        s.disconnect(a);
        assert_eq!(s.stats().requeued, 2);
        let (b, mut rb) = worker(&s, 1);
        let got = drain(&mut rb);
        assert_eq!(got[0].1, 0, "the oldest lost task comes first");
        assert_eq!(s.complete(a, t[1].key(), 5), Err(Refusal::NotLeased));
        s.complete(b, got[0].0, 7).unwrap();
        assert_eq!(t.into_iter().next().unwrap().await, Ok(7));
    }

    #[tokio::test]
    async fn rejected_task_goes_to_another_worker() {
        let s = Sched::new(quiet());
        let t = s.submit(9);
        let (bad, mut rbad) = worker(&s, 1);
        let (good, mut rgood) = worker(&s, 1);
        let k = drain(&mut rbad)[0].0;
        s.reject(bad, k);
        s.grant(bad, 1);
        assert!(
            drain(&mut rbad).is_empty(),
            "not back to the worker that failed it"
        );
        assert_eq!(drain(&mut rgood)[0].0, k);
        s.complete(good, k, 1).unwrap();
        assert_eq!(t.await, Ok(1));
        assert_eq!(s.stats().rejected, 1);
    }

    fn trusted(
        s: &Sched,
        kind: WorkerKind,
        credit: u32,
    ) -> (WorkerId, mpsc::UnboundedReceiver<Lease<u32>>) {
        let (tx, rx) = mpsc::unbounded_channel();
        let id = s.connect_as(credit as usize, tx, "trusted", kind);
        s.grant(id, credit);
        (id, rx)
    }

    #[tokio::test]
    async fn remote_failures_never_fail_a_task_only_a_trusted_one_does() {
        let s = Sched::new(SchedulerConfig {
            max_failures: 2,
            ..quiet()
        });
        let t = s.submit(1);
        let (a, mut ra) = worker(&s, 1);
        let (b, mut rb) = worker(&s, 1);
        let k = drain(&mut ra)[0].0;
        s.fail(a, k, "boom");
        s.grant(a, 1);
        assert!(
            drain(&mut ra).is_empty(),
            "not back to the worker that failed it"
        );
        // Another session (the same machine could be behind it): still not failed.
        assert_eq!(drain(&mut rb)[0].0, k);
        s.fail(b, k, "boom");
        let (c, mut rc) = worker(&s, 1);
        assert!(
            drain(&mut rc).is_empty(),
            "two reports: trusted workers only"
        );
        let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
        assert_eq!(drain(&mut rv)[0].0, k);
        s.fail_now(v, k, "diverged");
        let err = t.await.unwrap_err();
        assert!(err.to_string().contains("diverged"), "{err}");
        // A verifier takes nothing else.
        let _t = s.submit(2);
        assert!(drain(&mut rv).is_empty());
        assert_eq!(drain(&mut ra).len() + drain(&mut rc).len(), 1);
        let st = s.stats();
        assert_eq!((st.failures, st.failed), (3, 1));
        let _ = c;
    }

    #[tokio::test]
    async fn a_task_no_remote_worker_may_take_goes_to_a_trusted_one() {
        let s = Sched::new(quiet());
        let t = s.submit(5);
        let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
        assert!(
            drain(&mut rv).is_empty(),
            "untouched tasks wait for remote workers"
        );
        let (a, mut ra) = worker(&s, 1);
        let k = drain(&mut ra)[0].0;
        s.hand_back(a, k);
        s.grant(a, 1);
        assert!(drain(&mut ra).is_empty());
        assert_eq!(drain(&mut rv)[0].0, k);
        s.complete(v, k, 50).unwrap();
        assert_eq!(t.await, Ok(50));
    }

    #[tokio::test]
    async fn leases_never_exceed_the_declared_threads() {
        let s = Sched::new(quiet());
        let _t: Vec<_> = (0..10).map(|i| s.submit(i)).collect();
        let (tx, mut rx) = mpsc::unbounded_channel();
        let a = s.connect(2, tx);
        s.grant(a, 1000);
        assert_eq!(drain(&mut rx).len(), 2);
        s.grant(a, 1000);
        assert!(
            drain(&mut rx).is_empty(),
            "credit beyond the threads is ignored"
        );
    }

    #[tokio::test]
    async fn hand_back_loops_are_benched() {
        let s = Sched::new(SchedulerConfig {
            max_strikes: 3,
            strike_window: Duration::from_secs(60),
            ..quiet()
        });
        let _t: Vec<_> = (0..20).map(|i| s.submit(i)).collect();
        let (a, mut ra) = worker(&s, 1);
        let mut handed = 0;
        for _ in 0..10 {
            let Some((k, _)) = drain(&mut ra).pop() else {
                break;
            };
            s.hand_back(a, k);
            handed += 1;
            s.grant(a, 1);
        }
        assert_eq!(handed, 4, "benched after more than 3 strikes");
        assert_eq!(s.stats().benched, 1);
        let (b, mut rb) = worker(&s, 1);
        let got = drain(&mut rb);
        assert_eq!(got.len(), 1, "others still get work");
        let _ = b;
    }

    fn verifying() -> Sched {
        Sched::with_agreement(
            SchedulerConfig {
                verify_fraction: 1.0,
                ..quiet()
            },
            Arc::new(|a: &u32, b: &u32| a == b),
        )
    }

    /// Every result verified, and a lease is slow after 20 ms.
    fn verifying_with_stragglers() -> Sched {
        Sched::with_agreement(
            SchedulerConfig {
                verify_fraction: 1.0,
                straggler_min: Duration::from_millis(20),
                ..SchedulerConfig::default()
            },
            Arc::new(|a: &u32, b: &u32| a == b),
        )
    }

    #[tokio::test]
    async fn verified_results_are_delivered_when_two_evaluations_agree() {
        let s = verifying();
        let mut t = s.submit(3);
        let (a, mut ra) = worker(&s, 1);
        let (b, mut rb) = worker(&s, 1);
        let k = drain(&mut ra)[0].0;
        assert!(drain(&mut rb).is_empty());
        assert_eq!(s.complete(a, k, 30), Ok(Completion::Held));
        assert!(futures_poll(&mut t).is_none(), "held until confirmed");
        assert_eq!(drain(&mut rb)[0].0, k, "confirmed on another worker");
        assert_eq!(s.complete(b, k, 30), Ok(Completion::Won));
        assert_eq!(t.await, Ok(30));
        assert_eq!(s.stats().verified, 1);
    }

    #[tokio::test]
    async fn results_that_cannot_be_compared_are_delivered_unverified() {
        // Odd results stand for fits stopped by their safety limit.
        let s = verifying().verifying_only(Arc::new(|r: &u32| r % 2 == 0));
        let t = s.submit(3);
        let (a, mut ra) = worker(&s, 1);
        let (_b, mut rb) = worker(&s, 1);
        let k = drain(&mut ra)[0].0;
        assert_eq!(s.complete(a, k, 31), Ok(Completion::Won), "not held");
        assert!(drain(&mut rb).is_empty(), "nothing to confirm");
        assert_eq!(t.await, Ok(31));
        // A confirmation that cannot be compared delivers itself and blames nobody.
        let s = verifying().verifying_only(Arc::new(|r: &u32| r % 2 == 0));
        let t = s.submit(4);
        let (a, mut ra) = worker(&s, 1);
        let (b, mut rb) = worker(&s, 1);
        let k = drain(&mut ra)[0].0;
        assert_eq!(s.complete(a, k, 40), Ok(Completion::Held));
        assert_eq!(drain(&mut rb)[0].0, k, "confirmed on another worker");
        assert_eq!(s.complete(b, k, 41), Ok(Completion::Won));
        assert_eq!(t.await, Ok(41));
        let st = s.stats();
        assert_eq!((st.verified, st.disagreements, st.quarantined), (0, 0, 0));
    }

    /// A task a hoarder took and, after a straggler's time, a copy of it on an honest worker.
    struct Hoarded {
        ticket: Ticket<u32>,
        key: TaskKey,
        honest: WorkerId,
        honest_lane: mpsc::UnboundedReceiver<Lease<u32>>,
        /// Kept open: a dropped lane counts as a disconnect.
        hoarder_lane: mpsc::UnboundedReceiver<Lease<u32>>,
    }

    async fn hoarded_then_copied(s: &Sched) -> Hoarded {
        let ticket = s.submit(3);
        let (_hoarder, mut hoarder_lane) = worker(s, 1);
        let key = drain(&mut hoarder_lane)[0].0;
        let (honest, mut honest_lane) = worker(s, 1);
        tokio::time::sleep(Duration::from_millis(30)).await;
        s.tick();
        assert_eq!(
            drain(&mut honest_lane)[0].0,
            key,
            "copied to the idle worker"
        );
        Hoarded {
            ticket,
            key,
            honest,
            honest_lane,
            hoarder_lane,
        }
    }

    #[tokio::test]
    async fn a_verified_task_a_hoarder_holds_is_confirmed_without_it() {
        let s = verifying_with_stragglers();
        let Hoarded {
            ticket: t,
            key: k,
            honest,
            honest_lane: mut ro,
            hoarder_lane: _rh,
        } = hoarded_then_copied(&s).await;
        assert_eq!(s.complete(honest, k, 30), Ok(Completion::Held));
        s.grant(honest, 1);
        tokio::time::sleep(Duration::from_millis(30)).await;
        s.tick();
        assert_eq!(
            drain(&mut ro).first().map(|l| l.0),
            Some(k),
            "nobody but the hoarder could confirm it: the honest worker evaluates it again"
        );
        assert_eq!(s.complete(honest, k, 30), Ok(Completion::Won));
        assert_eq!(t.await, Ok(30));
    }

    #[tokio::test]
    async fn a_verified_task_a_hoarder_holds_is_settled_by_the_verifier() {
        let s = verifying_with_stragglers();
        let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
        let Hoarded {
            ticket: t,
            key: k,
            honest,
            honest_lane: _ro,
            hoarder_lane: _rh,
        } = hoarded_then_copied(&s).await;
        assert_eq!(s.complete(honest, k, 30), Ok(Completion::Held));
        s.tick();
        assert_eq!(
            drain(&mut rv).first().map(|l| l.0),
            Some(k),
            "only the hoarder could confirm it: the verifier settles it"
        );
        assert_eq!(s.complete(v, k, 30), Ok(Completion::Won));
        assert_eq!(t.await, Ok(30));
    }

    #[tokio::test]
    async fn a_hoarded_verification_is_not_left_to_another_hoarder() {
        let s = verifying_with_stragglers();
        let t = s.submit(3);
        let (_hoarder, mut rh) = worker(&s, 1);
        let k = drain(&mut rh)[0].0;
        // A second hoarder, full: it could take the task, but never will.
        let _other = s.submit(4);
        let (_second, mut r2) = worker(&s, 1);
        assert_eq!(drain(&mut r2).len(), 1);
        let (honest, mut ro) = worker(&s, 1);
        tokio::time::sleep(Duration::from_millis(30)).await;
        s.tick();
        assert!(
            drain(&mut ro).iter().any(|l| l.0 == k),
            "copied to the idle worker"
        );
        assert_eq!(s.complete(honest, k, 30), Ok(Completion::Held));
        s.grant(honest, 1);
        // The honest worker answers what else it is sent (a copy of the second hoarder's task)
        // until, after twice a straggler's time, it may confirm its own answer.
        let mut again = false;
        for _ in 0..20 {
            tokio::time::sleep(Duration::from_millis(10)).await;
            s.tick();
            for (key, payload) in drain(&mut ro) {
                if key == k {
                    again = true;
                } else {
                    let _ = s.complete(honest, key, payload * 10);
                    s.grant(honest, 1);
                }
            }
            if again {
                break;
            }
        }
        assert!(again, "the honest worker was never given the task again");
        assert_eq!(s.complete(honest, k, 30), Ok(Completion::Won));
        assert_eq!(t.await, Ok(30));
    }

    #[tokio::test]
    async fn a_slow_copy_answered_for_verification_still_leaves_the_hoarded_lease_copyable() {
        let s = verifying_with_stragglers();
        let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
        let Hoarded {
            ticket: t,
            key: k,
            honest,
            honest_lane: _ro,
            hoarder_lane: _rh,
        } = hoarded_then_copied(&s).await;
        // The copy takes longer than a straggler's time: both leases are old, the task has its
        // two copies, and a pass of re-issue passes over them.
        tokio::time::sleep(Duration::from_millis(30)).await;
        s.tick();
        assert!(drain(&mut rv).is_empty());
        assert_eq!(s.complete(honest, k, 30), Ok(Completion::Held));
        s.tick();
        assert_eq!(
            drain(&mut rv).first().map(|l| l.0),
            Some(k),
            "the hoarder's lease is copied to the verifier"
        );
        assert_eq!(s.complete(v, k, 30), Ok(Completion::Won));
        assert_eq!(t.await, Ok(30));
    }

    #[tokio::test]
    async fn a_verified_task_only_a_hoarder_could_confirm_goes_back_to_the_first_worker() {
        let s = verifying_with_stragglers();
        // The hoarder takes one task and never grants credit again.
        let _first = s.submit(1);
        let (_hoarder, mut rh) = worker(&s, 1);
        assert_eq!(drain(&mut rh).len(), 1);
        let t = s.submit(2);
        let (honest, mut ro) = worker(&s, 1);
        let k = drain(&mut ro)[0].0;
        assert_eq!(s.complete(honest, k, 20), Ok(Completion::Held));
        s.grant(honest, 1);
        assert!(
            drain(&mut ro).iter().all(|l| l.0 != k),
            "too early: the hoarder might still take it"
        );
        tokio::time::sleep(Duration::from_millis(30)).await;
        s.tick();
        assert!(
            drain(&mut ro).iter().any(|l| l.0 == k),
            "queued past a straggler's time"
        );
        assert_eq!(s.complete(honest, k, 20), Ok(Completion::Won));
        assert_eq!(t.await, Ok(20));
    }

    /// What a simulated worker does with the tasks it is sent.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    enum Conduct {
        /// Answers each after `delay` steps.
        Honest { delay: u32 },
        /// Never answers and never frees a slot.
        Hoarder,
        /// Hands each back at once and frees the slot again.
        HandBack,
        /// Reports each as failed and frees the slot again (only next to a verifier: remote
        /// reports alone never fail a task, so without a trusted worker it would wait).
        Fails,
        /// Hoards, then disconnects at step `at`.
        Leaves { at: u32 },
    }

    /// Random mixes of honest, slow, hoarding and hand-back workers, with and without a trusted
    /// verifier and with 0 to 100% of results verified: as long as one honest worker stays,
    /// every task is answered with its true result within a bounded number of ticks.
    #[tokio::test]
    async fn every_task_is_answered_whatever_the_mix_of_workers() {
        use rand::{Rng, SeedableRng};
        for seed in 0..100u64 {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let s = Sched::with_agreement(
                SchedulerConfig {
                    verify_fraction: [0.0, 0.5, 1.0][rng.random_range(0..3)],
                    straggler_min: Duration::from_millis(4),
                    max_strikes: 1000,
                    ..SchedulerConfig::default()
                },
                Arc::new(|a: &u32, b: &u32| a == b),
            );
            let verifier = rng
                .random_bool(0.5)
                .then(|| trusted(&s, WorkerKind::Verifier, 1));
            let mut conducts = vec![Conduct::Honest {
                delay: rng.random_range(0..4),
            }];
            for _ in 0..rng.random_range(1..4) {
                conducts.push(match rng.random_range(0..5) {
                    0 => Conduct::Honest {
                        delay: rng.random_range(0..12),
                    },
                    1 => Conduct::Hoarder,
                    2 => Conduct::HandBack,
                    3 if verifier.is_some() => Conduct::Fails,
                    _ => Conduct::Leaves {
                        at: rng.random_range(1..40),
                    },
                });
            }
            let tickets: Vec<_> = (0..20u32).map(|i| s.submit(i)).collect();
            let mut workers: Vec<_> = conducts
                .iter()
                .map(|&c| {
                    let (id, rx) = worker(&s, rng.random_range(1..3));
                    (id, rx, c, Vec::<(TaskKey, u32, u32)>::new())
                })
                .collect();
            let mut verifier = verifier.map(|(id, rx)| (id, rx, Vec::<(TaskKey, u32)>::new()));
            let mut pending: Vec<_> = tickets.into_iter().enumerate().collect();
            let mut step = 0;
            while !pending.is_empty() {
                step += 1;
                if step >= 2000 {
                    let st = s.lock();
                    let stuck: Vec<String> = st
                        .tasks
                        .iter()
                        .map(|(k, e)| {
                            let holders: Vec<WorkerId> = e.holders.iter().map(|h| h.0).collect();
                            format!(
                                "task {k}: queued {} holders {holders:?} avoid {:?} answers {} \
                                 trusted only {}",
                                e.queued,
                                e.avoid,
                                e.answers.len(),
                                e.trusted_only
                            )
                        })
                        .collect();
                    panic!(
                        "seed {seed}: {} tasks never answered ({conducts:?}, verifier: {}):\n{}",
                        pending.len(),
                        verifier.is_some(),
                        stuck.join("\n")
                    );
                }
                tokio::time::sleep(Duration::from_millis(1)).await;
                s.tick();
                for (id, rx, conduct, held) in &mut workers {
                    for (key, payload) in drain(rx) {
                        match *conduct {
                            Conduct::Honest { delay } => held.push((key, payload, step + delay)),
                            Conduct::Hoarder | Conduct::Leaves { .. } => {}
                            Conduct::HandBack => {
                                s.hand_back(*id, key);
                                s.grant(*id, 1);
                            }
                            Conduct::Fails => {
                                s.fail(*id, key, "made up");
                                s.grant(*id, 1);
                            }
                        }
                    }
                    if *conduct == (Conduct::Leaves { at: step }) {
                        s.disconnect(*id);
                    }
                    let (due, later): (Vec<_>, Vec<_>) =
                        held.drain(..).partition(|&(_, _, at)| at <= step);
                    *held = later;
                    for (key, payload, _) in due {
                        let _ = s.complete(*id, key, payload * 10);
                        s.grant(*id, 1);
                    }
                }
                if let Some((id, rx, held)) = &mut verifier {
                    held.extend(drain(rx));
                    for (key, payload) in held.drain(..) {
                        let _ = s.complete(*id, key, payload * 10);
                        s.grant(*id, 1);
                    }
                }
                let mut left = Vec::new();
                for (i, mut t) in pending {
                    match futures_poll(&mut t) {
                        Some(answer) => assert_eq!(answer, Ok(i as u32 * 10), "seed {seed}"),
                        None => left.push((i, t)),
                    }
                }
                pending = left;
            }
        }
    }

    #[tokio::test]
    async fn a_lease_no_idle_worker_may_copy_does_not_block_those_behind_it() {
        let s = Sched::new(SchedulerConfig {
            straggler_min: Duration::from_millis(20),
            ..SchedulerConfig::default()
        });
        let t0 = s.submit(0);
        // The fast worker hands the first task back: it may not take that one again.
        let (fast, mut rf) = worker(&s, 1);
        let k0 = drain(&mut rf)[0].0;
        s.hand_back(fast, k0);
        let (slow, mut rs) = worker(&s, 2);
        assert_eq!(drain(&mut rs)[0].0, k0);
        let t1 = s.submit(1);
        let k1 = drain(&mut rs)[0].0;
        // A busy worker with no free slot may still take the first task later.
        let (tx, _rb) = mpsc::unbounded_channel();
        let _busy = s.connect(1, tx);
        tokio::time::sleep(Duration::from_millis(30)).await;
        s.grant(fast, 1);
        assert_eq!(
            drain(&mut rf).first().map(|l| l.0),
            Some(k1),
            "the slow lease behind the one it may not copy is copied"
        );
        let _ = (slow, t0, t1);
    }

    #[tokio::test]
    async fn a_liar_is_quarantined_by_a_trusted_evaluation_and_refused() {
        let s = verifying();
        let t = s.submit(3);
        let (tx, mut rl) = mpsc::unbounded_channel();
        let liar = s.connect_as(1, tx, "liar", WorkerKind::Remote);
        s.grant(liar, 1);
        let (honest, mut rh) = worker(&s, 1);
        let k = drain(&mut rl)[0].0;
        assert_eq!(s.complete(liar, k, 999), Ok(Completion::Held));
        let k2 = drain(&mut rh)[0].0;
        assert_eq!(k2, k);
        assert_eq!(
            s.complete(honest, k, 30),
            Ok(Completion::Held),
            "disagreement"
        );
        let (v, mut rv) = trusted(&s, WorkerKind::Verifier, 1);
        assert_eq!(drain(&mut rv)[0].0, k, "settled by a trusted evaluation");
        assert_eq!(s.complete(v, k, 30), Ok(Completion::Won));
        assert_eq!(t.await, Ok(30));
        let st = s.stats();
        assert_eq!((st.quarantined, st.disagreements), (1, 2));
        assert!(s.is_refused("liar"));
        assert!(!s.is_refused("trusted"));
        assert!(rl.recv().await.is_none(), "the liar's lane is closed");
        // A trusted worker's result is never held.
        let t = s.submit(4);
        let k = drain(&mut rv).first().map(|g| g.0);
        assert!(k.is_none(), "a verifier takes only tasks that need it");
        let (l, mut rlocal) = trusted(&s, WorkerKind::Local, 1);
        let k = drain(&mut rlocal)[0].0;
        assert_eq!(s.complete(l, k, 40), Ok(Completion::Won));
        assert_eq!(t.await, Ok(40));
        let _ = honest;
    }

    fn futures_poll<F: Future + Unpin>(f: &mut F) -> Option<F::Output> {
        let waker = std::task::Waker::noop();
        let mut cx = Context::from_waker(waker);
        match Pin::new(f).poll(&mut cx) {
            Poll::Ready(v) => Some(v),
            Poll::Pending => None,
        }
    }

    #[tokio::test]
    async fn stragglers_are_copied_to_idle_workers_when_the_queue_is_empty() {
        let s = Sched::new(SchedulerConfig {
            straggler_min: Duration::from_millis(20),
            ..SchedulerConfig::default()
        });
        let t = s.submit(3);
        let (slow, mut rs) = worker(&s, 1);
        let k = drain(&mut rs)[0].0;
        let (fast, mut rf) = worker(&s, 1);
        assert!(drain(&mut rf).is_empty(), "too early to copy");
        tokio::time::sleep(Duration::from_millis(30)).await;
        s.tick();
        assert_eq!(drain(&mut rf)[0].0, k);
        assert_eq!(s.stats().reissued, 1);
        s.complete(fast, k, 11).unwrap();
        assert_eq!(s.complete(slow, k, 12), Err(Refusal::AlreadyDone));
        assert_eq!(t.await, Ok(11));
        assert_eq!(s.stats().duplicates, 1);
    }

    #[tokio::test]
    async fn hand_back_requeues_and_credit_is_capped() {
        let s = Sched::new(SchedulerConfig {
            max_credit: 2,
            ..quiet()
        });
        let _t: Vec<_> = (0..4).map(|i| s.submit(i)).collect();
        let (a, mut ra) = worker(&s, 100);
        let got = drain(&mut ra);
        assert_eq!(got.len(), 2);
        s.hand_back(a, got[1].0);
        assert_eq!(s.stats().queued, 3);
        assert_eq!(s.leased_payload(a, got[1].0), Err(Refusal::NotLeased));
        assert_eq!(*s.leased_payload(a, got[0].0).unwrap(), 0);
    }

    #[tokio::test]
    async fn dropped_lane_counts_as_disconnect() {
        let s = Sched::new(quiet());
        let (tx, rx) = mpsc::unbounded_channel();
        let a = s.connect(1, tx);
        drop(rx);
        let _t = s.submit(1);
        s.grant(a, 1);
        let st = s.stats();
        assert_eq!((st.workers, st.queued), (0, 1));
    }
}
