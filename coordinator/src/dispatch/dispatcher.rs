//! The dispatcher, the evaluator of every run: each task goes through one [`Scheduler`] queue,
//! from which remote workers (over the gRPC [`crate::dispatch::service`]), this process's own
//! evaluation threads and its verification thread pull. Results are pure functions of their tasks
//! and the first valid one wins, so the run is the same whoever evaluates it.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use precog_proto::convert;
use precog_proto::v1;
use results::session::ServiceCounters;
use sim_core::EvaluationConfig;
use tokio::net::TcpListener;
use tokio::sync::mpsc;
use tracing::{info, warn};

use crate::config::ServeConfig;
use crate::dispatch::connections::ConnectionStats;
use crate::dispatch::evaluator::{Evaluator, EvaluatorError, Outcome, Task};
use crate::dispatch::local::LocalEvaluator;
use crate::dispatch::scheduler::{Scheduler, SchedulerConfig, TaskError, WorkerKind};
use crate::dispatch::service::{Bound, RunEnd, ServiceConfig, ServiceError, Serving, WireTask};
use crate::experiment::run::{self, Prepared, RunError};
use crate::observe::metrics::{self, Monitor};

/// A task as the scheduler holds it: the task and its config already written as wire JSON.
#[derive(Debug)]
pub struct QueuedTask {
    /// The task.
    pub task: Task,
    /// `task.config` as JSON (shared by every task of the same config).
    pub config_json: Arc<str>,
}

fn wire_id(task: &Task) -> v1::TaskId {
    v1::TaskId {
        method: task.id.method.name().to_string(),
        trial: task.id.trial,
        robot: task.id.robot,
    }
}

impl WireTask for QueuedTask {
    type Output = Outcome;

    fn to_wire(&self, key: u64) -> v1::Task {
        convert::task_message(
            key,
            wire_id(&self.task),
            &self.task.genome,
            self.config_json.to_string(),
            self.task.seed,
            self.task.paths,
        )
    }

    fn wants_paths(&self) -> bool {
        self.task.paths
    }

    fn accept(&self, result: v1::TaskResult, worker: &str) -> Result<Outcome, String> {
        let want = wire_id(&self.task);
        match &result.id {
            Some(id) if *id == want => {}
            Some(id) => {
                return Err(format!(
                    "id: the result is for {}/{}/{}, the task is {}",
                    id.method, id.trial, id.robot, self.task.id
                ));
            }
            None => return Err("id: missing".to_string()),
        }
        let received = convert::evaluation(result, &self.task.config, self.task.paths)
            .map_err(|e| e.to_string())?;
        Ok(Outcome {
            evaluation: received.evaluation,
            digest: received.digest,
            worker: worker.to_string(),
        })
    }
}

/// The scheduler type the dispatcher runs on.
pub type TaskQueue = Scheduler<QueuedTask, Outcome>;

/// An [`Evaluator`] whose tasks are evaluated by whoever pulls them from its queue: remote
/// workers served by [`crate::dispatch::service`] and the local threads of
/// [`Dispatcher::attach_local`].
#[derive(Debug)]
pub struct Dispatcher {
    queue: TaskQueue,
    json: Mutex<Vec<(Arc<EvaluationConfig>, Arc<str>)>>,
}

/// Whether two outcomes of one task are the same result: efficacy, fit and the digests of the
/// paths, bit for bit (timings and the worker's name are wall-clock facts and may differ).
pub fn same_result(a: &Outcome, b: &Outcome) -> bool {
    let (ea, eb) = (&a.evaluation, &b.evaluation);
    let bits = |x: f64, y: f64| x.to_bits() == y.to_bits();
    let opt = |x: Option<f64>, y: Option<f64>| match (x, y) {
        (Some(x), Some(y)) => bits(x, y),
        (None, None) => true,
        _ => false,
    };
    let fits = match (&ea.fit, &eb.fit) {
        (None, None) => true,
        (Some(f), Some(g)) => {
            f.x == g.x
                && f.y == g.y
                && bits(f.r2_x, g.r2_x)
                && bits(f.r2_y, g.r2_y)
                && bits(f.predictability, g.predictability)
                && f.timed_out == g.timed_out
                && opt(f.holdout_r2_x, g.holdout_r2_x)
                && opt(f.holdout_r2_y, g.holdout_r2_y)
                && opt(f.holdout_predictability, g.holdout_predictability)
        }
        _ => false,
    };
    a.digest == b.digest && bits(ea.efficacy, eb.efficacy) && fits
}

/// Whether an outcome can be verified: not one whose fit was stopped by its wall-clock safety
/// limit (its equations depend on the machine's load, so it neither confirms nor contradicts).
pub fn verifiable(o: &Outcome) -> bool {
    o.evaluation.fit.as_ref().is_none_or(|f| !f.timed_out)
}

impl Dispatcher {
    /// An evaluator over a new, empty queue; remote results are verified with [`same_result`]
    /// when [`verifiable`].
    pub fn new(config: SchedulerConfig) -> Self {
        Dispatcher {
            queue: Scheduler::with_agreement(config, Arc::new(same_result))
                .verifying_only(Arc::new(verifiable)),
            json: Mutex::new(Vec::new()),
        }
    }

    /// The queue (to serve it to workers, or read its statistics).
    pub fn queue(&self) -> &TaskQueue {
        &self.queue
    }

    /// The wire JSON of `config`, written once per distinct config.
    fn config_json(&self, config: &Arc<EvaluationConfig>) -> Result<Arc<str>, String> {
        let mut cache = self.json.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, json)) = cache
            .iter()
            .find(|(c, _)| Arc::ptr_eq(c, config) || **c == **config)
        {
            return Ok(Arc::clone(json));
        }
        let json: Arc<str> = convert::config_json(config)
            .map_err(|e| e.to_string())?
            .into();
        cache.push((Arc::clone(config), Arc::clone(&json)));
        Ok(json)
    }

    /// Let `local`'s threads pull from the queue next to the remote workers, as one worker with
    /// one slot per thread. Local results are trusted (they need no validation) and a local
    /// evaluation failure fails its task at once. Must be called inside a tokio runtime.
    pub fn attach_local(&self, local: Arc<LocalEvaluator>) {
        self.attach_trusted(local, WorkerKind::Local);
    }

    /// Let `verifier`'s threads evaluate the tasks only a trusted worker may take: remote
    /// answers that disagree, tasks remote workers reported as failing, verifications no other
    /// remote worker can do. Must be called inside a tokio runtime.
    pub fn attach_verifier(&self, verifier: Arc<LocalEvaluator>) {
        self.attach_trusted(verifier, WorkerKind::Verifier);
    }

    fn attach_trusted(&self, local: Arc<LocalEvaluator>, kind: WorkerKind) {
        let queue = self.queue.clone();
        let threads = local.threads();
        let (lane, mut leases) = mpsc::unbounded_channel();
        let name = match kind {
            WorkerKind::Verifier => "verifier",
            _ => "local",
        };
        let worker = queue.connect_as(threads, lane, name, kind);
        queue.grant(worker, u32::try_from(threads).unwrap_or(u32::MAX));
        tokio::spawn(async move {
            while let Some(lease) = leases.recv().await {
                let queue = queue.clone();
                let local = Arc::clone(&local);
                tokio::spawn(async move {
                    match local.evaluate(lease.payload.task.clone()).await {
                        Ok(outcome) => {
                            // A refusal here only means a remote copy won first.
                            let _ = queue.complete(worker, lease.key, outcome);
                        }
                        Err(EvaluatorError::Failed { message, .. }) => {
                            queue.fail_now(worker, lease.key, &message);
                        }
                        Err(EvaluatorError::Closed(id)) => {
                            warn!(%id, "local evaluation threads closed");
                            queue.hand_back(worker, lease.key);
                            return;
                        }
                    }
                    queue.grant(worker, 1);
                });
            }
        });
    }
}

impl Evaluator for Dispatcher {
    async fn evaluate(&self, task: Task) -> Result<Outcome, EvaluatorError> {
        let id = task.id;
        let config_json = self
            .config_json(&task.config)
            .map_err(|message| EvaluatorError::Failed { id, message })?;
        // Paths are asked for the robots whose files are written (the final front and knees):
        // their remote results are always confirmed by a second evaluation.
        let payload = QueuedTask { task, config_json };
        let ticket = if payload.task.paths {
            self.queue.submit_verified(payload)
        } else {
            self.queue.submit(payload)
        };
        ticket.await.map_err(|e| match e {
            TaskError::Failed { message, .. } => EvaluatorError::Failed { id, message },
            TaskError::Closed => EvaluatorError::Closed(id),
        })
    }

    fn distrusted(&self, worker: &str) -> bool {
        self.queue.is_refused(worker)
    }

    fn counters(&self) -> Option<ServiceCounters> {
        let s = self.queue.stats();
        Some(ServiceCounters {
            verified: s.verified,
            disagreements: s.disagreements,
            quarantined: s.quarantined,
            steps_redone: 0,
            reissued: s.reissued,
            requeued: s.requeued,
            rejected: s.rejected,
        })
    }
}

/// Why a distributed session stopped or could not start.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The worker service or the metrics endpoint could not start; nothing was run.
    #[error(transparent)]
    Service(#[from] ServiceError),
    /// The run failed.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The run ended with `run` (an error: it wins), and stopping the worker service failed too.
    #[error("{run}; stopping the worker service failed too: {stop}")]
    Unstopped {
        /// What ended the run.
        run: RunError,
        /// Why the service did not stop cleanly.
        stop: ServiceError,
    },
}

impl SessionError {
    /// A refusal of the request (exit code 2): a bad address, a port in use, a bad TLS file, or a
    /// refused run directory.
    pub fn is_refusal(&self) -> bool {
        match self {
            SessionError::Service(_) => true,
            SessionError::Run(e) | SessionError::Unstopped { run: e, .. } => e.is_refusal(),
        }
    }
}

/// The listeners of a session, bound before the run directory is touched so that a port in use
/// refuses the run without leaving anything behind.
#[derive(Debug)]
pub struct Endpoints {
    service: Option<Bound>,
    metrics: Option<TcpListener>,
    config: ServeConfig,
    connections: Arc<ConnectionStats>,
    /// Why the default address is not served (logged when the run starts, so that a refused
    /// run prints its one error line only).
    unserved: Option<String>,
}

impl Endpoints {
    /// Bind the worker service and the metrics endpoint of `config`. The default address in
    /// use is only a warning when local threads can do the work (`local_workers > 0`).
    pub async fn bind(config: &ServeConfig, local_workers: usize) -> Result<Self, ServiceError> {
        let mut unserved = None;
        let connections = Arc::new(ConnectionStats::default());
        let service = match config.listen {
            None => None,
            Some(listen) => {
                let sc = ServiceConfig {
                    listen,
                    token: config.token.clone(),
                    tls: config.tls.clone(),
                    message_memory_bytes: config.message_memory_bytes,
                    connection_stats: Arc::clone(&connections),
                    ..ServiceConfig::default()
                };
                match Bound::bind(sc).await {
                    Ok(b) => Some(b),
                    Err(e) if !config.listen_given && local_workers > 0 => {
                        unserved = Some(e.to_string());
                        None
                    }
                    Err(e) => return Err(e),
                }
            }
        };
        let metrics = match config.metrics {
            None => None,
            Some(addr) => Some(
                TcpListener::bind(addr)
                    .await
                    .map_err(|source| ServiceError::MetricsBind { addr, source })?,
            ),
        };
        Ok(Endpoints {
            service,
            metrics,
            config: config.clone(),
            connections,
            unserved,
        })
    }

    /// The address remote workers connect to, when serving.
    pub fn service_addr(&self) -> Option<std::net::SocketAddr> {
        self.service.as_ref().map(Bound::local_addr)
    }

    /// Run `prepared` on `local_workers` local threads and every remote worker that connects,
    /// with `run.json` bookkeeping; at the end, connected workers are told how it ended: finished,
    /// or stopped (by a signal, or an error) and why. The run's own error wins over one from
    /// stopping the service; when both happen, both are reported ([`SessionError::Unstopped`]).
    pub async fn run(
        self,
        prepared: Prepared,
        local_workers: usize,
        progress_bar: bool,
    ) -> Result<(), SessionError> {
        if let Some(error) = &self.unserved {
            warn!(%error, "not serving remote workers (pass --listen ADDR to choose another address)");
        }
        let evaluator = Arc::new(Dispatcher::new(SchedulerConfig {
            lease_timeout: self.config.lease_timeout,
            verify_fraction: self.config.verify_fraction,
            ..SchedulerConfig::default()
        }));
        if local_workers > 0 {
            evaluator.attach_local(Arc::new(LocalEvaluator::new(local_workers)));
        }
        if self.service.is_some() {
            evaluator.attach_verifier(Arc::new(LocalEvaluator::new(1)));
        }
        let queue = evaluator.queue().clone();
        let local_sessions = usize::from(local_workers > 0) + usize::from(self.service.is_some());
        let monitor = Monitor::new(
            Box::new(move || queue.stats()),
            local_sessions,
            self.service.as_ref().map(|_| Arc::clone(&self.connections)),
        );
        monitor.spawn_logger(Duration::from_secs(10));
        if let Some(listener) = self.metrics {
            if let Ok(addr) = listener.local_addr() {
                info!(%addr, "serving metrics at /metrics");
            }
            metrics::serve(listener, Arc::clone(&monitor));
        }
        let serving = self
            .service
            .map(|bound| Serving::start(bound, evaluator.queue().clone()));
        let result = run::run_with_session(prepared, evaluator, local_workers, progress_bar).await;
        let Some(serving) = serving else {
            return Ok(result?);
        };
        let end = match &result {
            Ok(()) => RunEnd::Finished,
            Err(e) => RunEnd::Stopped(e.to_string()),
        };
        ended(result, serving.stop(end, Duration::from_secs(3)).await)
    }
}

/// A session's outcome from the run's and the service stop's: the run's error wins, and is
/// reported with the stop's when both failed.
fn ended(run: Result<(), RunError>, stop: Result<(), ServiceError>) -> Result<(), SessionError> {
    match (run, stop) {
        (run, Ok(())) => Ok(run?),
        (Ok(()), Err(stop)) => Err(stop.into()),
        (Err(run), Err(stop)) => Err(SessionError::Unstopped { run, stop }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Experiment;
    use crate::dispatch::evaluator::{Method, TaskId};
    use crate::experiment::trial::tests::fake_evaluate;
    use precog_proto::digest::PathDigest;
    use sim_core::{Genome, Preset, Seed};

    fn task(robot: u64, config: &Arc<EvaluationConfig>) -> Task {
        Task {
            id: TaskId {
                method: Method::Afpo,
                trial: 1,
                robot,
            },
            genome: Genome::from_seed(Preset::Paper, Seed::root(robot)),
            config: Arc::clone(config),
            seed: Seed::root(robot + 100),
            paths: true,
        }
    }

    fn short() -> Arc<EvaluationConfig> {
        let e = Experiment {
            steps: 30,
            ..Experiment::default()
        };
        Arc::new(e.evaluation_config(true))
    }

    #[test]
    fn wire_results_are_checked_against_their_task() {
        let config = short();
        let t = QueuedTask {
            task: task(4, &config),
            config_json: convert::config_json(&config).unwrap().into(),
        };
        let wire = t.to_wire(17);
        assert_eq!(wire.key, 17);
        let (genome, back, seed) = convert::task_inputs(&wire).unwrap();
        assert_eq!(
            (&genome, &back, seed),
            (&t.task.genome, &*config, t.task.seed)
        );
        let evaluation = sim_core::evaluate(&t.task.genome, &config, t.task.seed).unwrap();
        let good = convert::result_message(17, wire.id.clone(), &evaluation);
        let outcome = t.accept(good.clone(), "w1").unwrap();
        assert_eq!(outcome.evaluation, evaluation);
        assert_eq!(outcome.digest, PathDigest::of(&evaluation));
        let summary = QueuedTask {
            task: Task {
                paths: false,
                ..t.task.clone()
            },
            config_json: Arc::clone(&t.config_json),
        };
        let wire = summary.to_wire(18);
        assert!(!wire.paths);
        let small = convert::answer(&wire, &evaluation);
        let outcome = summary.accept(small, "w1").unwrap();
        assert_eq!(outcome.evaluation, convert::without_paths(&evaluation));
        assert_eq!(outcome.digest, PathDigest::of(&evaluation));
        let err = summary.accept(good.clone(), "w1").unwrap_err();
        assert!(err.starts_with("trajectory:"), "{err}");
        assert_eq!(outcome.worker, "w1");
        let mut other = good.clone();
        other.id.as_mut().unwrap().robot = 5;
        let err = t.accept(other, "w1").unwrap_err();
        assert!(err.starts_with("id:"), "{err}");
        let mut nan = good;
        nan.efficacy = f64::NAN;
        assert!(t.accept(nan, "w1").unwrap_err().contains("efficacy"));
    }

    #[test]
    fn the_run_error_wins_over_the_service_stop_and_both_are_reported() {
        let io = |what: &str| ServiceError::TlsFile {
            path: what.into(),
            source: std::io::Error::other("disk gone"),
        };
        assert!(ended(Ok(()), Ok(())).is_ok());
        let err = ended(Err(RunError::Stopped("SIGTERM")), Ok(())).unwrap_err();
        assert!(matches!(
            err,
            SessionError::Run(RunError::Stopped("SIGTERM"))
        ));
        let err = ended(Ok(()), Err(io("a"))).unwrap_err();
        assert!(matches!(err, SessionError::Service(_)));
        let err = ended(Err(RunError::Stopped("SIGTERM")), Err(io("b"))).unwrap_err();
        assert_eq!(
            err.to_string(),
            "stopped by SIGTERM; stopping the worker service failed too: cannot read TLS file b: disk gone"
        );
        assert!(matches!(
            err,
            SessionError::Unstopped {
                run: RunError::Stopped("SIGTERM"),
                ..
            }
        ));
    }

    #[tokio::test]
    async fn local_threads_pull_from_the_queue_and_failures_surface() {
        let ev = Dispatcher::new(SchedulerConfig::default());
        ev.attach_local(Arc::new(LocalEvaluator::with_function(
            2,
            Arc::new(|t: &Task| {
                if t.id.robot == 3 {
                    Err("diverged".to_string())
                } else {
                    Ok(fake_evaluate(t))
                }
            }),
        )));
        let ev = Arc::new(ev);
        let config = short();
        let mut set = tokio::task::JoinSet::new();
        for robot in 0..10 {
            let (ev, t) = (Arc::clone(&ev), task(robot, &config));
            set.spawn(async move { (robot, ev.evaluate(t).await) });
        }
        while let Some(r) = set.join_next().await {
            let (robot, outcome) = r.unwrap();
            match outcome {
                Ok(o) => assert_eq!(o.evaluation, fake_evaluate(&task(robot, &config))),
                Err(e) => {
                    assert_eq!(robot, 3);
                    assert!(e.to_string().contains("diverged"), "{e}");
                }
            }
        }
        let stats = ev.queue().stats();
        assert_eq!((stats.completed, stats.failed, stats.queued), (9, 1, 0));
        assert_eq!(ev.json.lock().unwrap().len(), 1, "one JSON per config");
    }
}
