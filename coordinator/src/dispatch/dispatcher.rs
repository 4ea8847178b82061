//! The dispatcher, the evaluator of every run: each task goes through one [`Scheduler`] queue,
//! from which remote workers (over the gRPC [`crate::dispatch::service`]), this process's own
//! evaluation threads and its verification thread pull. Results are pure functions of their tasks
//! and the first valid one wins, so the run is the same whoever evaluates it.

use std::sync::{Arc, Mutex};

use precog_proto::convert;
use precog_proto::v1;
use results::session::ServiceCounters;
use sim_core::EvaluationConfig;
use tokio::sync::mpsc;
use tracing::warn;

use crate::dispatch::local::LocalEvaluator;
use crate::dispatch::scheduler::{Scheduler, SchedulerConfig, TaskError, WorkerKind, timed_out};
use crate::dispatch::service::WireTask;
use crate::experiment::evaluator::{Evaluator, EvaluatorError, Outcome, Task};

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
                && opt(f.holdout_r2_x, g.holdout_r2_x)
                && opt(f.holdout_r2_y, g.holdout_r2_y)
                && opt(f.holdout_predictability, g.holdout_predictability)
        }
        _ => false,
    };
    a.digest == b.digest && bits(ea.efficacy, eb.efficacy) && fits && timed_out(ea) == timed_out(eb)
}

/// Whether an outcome can be verified: not one whose fit was stopped by its wall-clock safety
/// limit ([`timed_out`]: its equations depend on the machine's load).
pub fn verifiable(o: &Outcome) -> bool {
    !timed_out(&o.evaluation)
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

    fn distrust(&self, worker: &str, why: &str) -> bool {
        self.queue.quarantine_name(worker, why)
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::evaluator::{Method, TaskId};
    use crate::experiment::settings::Experiment;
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
