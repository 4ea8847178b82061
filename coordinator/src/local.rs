//! The embedded evaluator: K OS threads running `sim_core::evaluate`, fed by one channel; each
//! result goes back through its own oneshot, so any number of trials can await at once.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use tokio::sync::oneshot;

use crate::evaluator::{Evaluator, EvaluatorError, Outcome, Task};
use precog_proto::convert;
use precog_proto::digest::PathDigest;
use sim_core::Evaluation;

/// The function a thread runs on each task.
pub type EvaluateFn = dyn Fn(&Task) -> Result<Evaluation, String> + Send + Sync;

type Job = (Task, oneshot::Sender<Result<Outcome, EvaluatorError>>);

/// A pool of evaluation threads in this process.
pub struct LocalEvaluator {
    sender: Mutex<Option<mpsc::Sender<Job>>>,
    threads: Vec<JoinHandle<()>>,
}

impl std::fmt::Debug for LocalEvaluator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalEvaluator")
            .field("threads", &self.threads.len())
            .finish()
    }
}

impl LocalEvaluator {
    /// `threads` threads running the real `sim_core::evaluate`.
    pub fn new(threads: usize) -> Self {
        Self::with_function(
            threads,
            Arc::new(|t: &Task| {
                sim_core::evaluate(&t.genome, &t.config, t.seed).map_err(|e| e.to_string())
            }),
        )
    }

    /// `threads` threads running `evaluate` (tests use a fake).
    pub fn with_function(threads: usize, evaluate: Arc<EvaluateFn>) -> Self {
        let (sender, receiver) = mpsc::channel::<Job>();
        let receiver = Arc::new(Mutex::new(receiver));
        let threads = (0..threads.max(1))
            .map(|i| {
                let receiver = Arc::clone(&receiver);
                let evaluate = Arc::clone(&evaluate);
                std::thread::Builder::new()
                    .name(format!("local-{i}"))
                    .spawn(move || work(&format!("local-{i}"), &receiver, &*evaluate))
                    .expect("spawning an evaluation thread")
            })
            .collect();
        LocalEvaluator {
            sender: Mutex::new(Some(sender)),
            threads,
        }
    }

    /// How many threads evaluate.
    pub fn threads(&self) -> usize {
        self.threads.len()
    }
}

fn work(name: &str, receiver: &Mutex<mpsc::Receiver<Job>>, evaluate: &EvaluateFn) {
    loop {
        let job = receiver.lock().map(|r| r.recv());
        let Ok(Ok((task, reply))) = job else {
            return;
        };
        if reply.is_closed() {
            continue;
        }
        let id = task.id;
        let result = match catch_unwind(AssertUnwindSafe(|| evaluate(&task))) {
            Ok(Ok(evaluation)) => Ok(outcome(&task, evaluation, name)),
            Ok(Err(message)) => Err(EvaluatorError::Failed { id, message }),
            Err(_) => Err(EvaluatorError::Failed {
                id,
                message: "the evaluation panicked".into(),
            }),
        };
        let _ = reply.send(result);
    }
}

/// The outcome of `task`: the digests of the paths, and the paths themselves only when the task
/// asked for them (as a remote worker would answer).
pub fn outcome(task: &Task, evaluation: Evaluation, worker: &str) -> Outcome {
    let digest = PathDigest::of(&evaluation);
    let evaluation = if task.paths {
        evaluation
    } else {
        convert::without_paths(&evaluation)
    };
    Outcome {
        evaluation,
        digest,
        worker: worker.to_string(),
    }
}

impl Evaluator for LocalEvaluator {
    async fn evaluate(&self, task: Task) -> Result<Outcome, EvaluatorError> {
        let id = task.id;
        let (reply, result) = oneshot::channel();
        let sent = self
            .sender
            .lock()
            .ok()
            .and_then(|s| s.as_ref().map(|s| s.send((task, reply)).is_ok()));
        if sent != Some(true) {
            return Err(EvaluatorError::Closed(id));
        }
        result.await.map_err(|_| EvaluatorError::Closed(id))?
    }
}

impl Drop for LocalEvaluator {
    fn drop(&mut self) {
        if let Ok(mut s) = self.sender.lock() {
            s.take();
        }
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Experiment;
    use crate::evaluator::{Method, TaskId};
    use crate::trial::tests::fake_evaluate;
    use sim_core::{Genome, Preset, Seed};

    fn task(robot: u64) -> Task {
        Task {
            id: TaskId {
                method: Method::Precog,
                trial: 0,
                robot,
            },
            genome: Genome::from_seed(Preset::Paper, Seed::root(robot)),
            config: Arc::new(Experiment::default().evaluation_config(true)),
            seed: Seed::root(robot),
            paths: true,
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn many_tasks_in_flight_on_three_threads() {
        let ev = Arc::new(LocalEvaluator::with_function(
            3,
            Arc::new(|t: &Task| Ok(fake_evaluate(t))),
        ));
        assert_eq!(ev.threads(), 3);
        let mut set = tokio::task::JoinSet::new();
        for robot in 0..40 {
            let ev = Arc::clone(&ev);
            set.spawn(async move { (robot, ev.evaluate(task(robot)).await) });
        }
        let mut workers = std::collections::BTreeSet::new();
        while let Some(r) = set.join_next().await {
            let (robot, outcome) = r.unwrap();
            let outcome = outcome.unwrap();
            assert_eq!(
                outcome.evaluation.efficacy,
                fake_evaluate(&task(robot)).efficacy
            );
            workers.insert(outcome.worker);
        }
        assert!(workers.iter().all(|w| w.starts_with("local-")));
    }

    #[tokio::test]
    async fn failures_and_panics_are_errors_not_hangs() {
        let ev = LocalEvaluator::with_function(
            1,
            Arc::new(|t: &Task| match t.id.robot {
                0 => Err("bad config".to_string()),
                1 => panic!("boom"),
                _ => Ok(fake_evaluate(t)),
            }),
        );
        let err = ev.evaluate(task(0)).await.unwrap_err().to_string();
        assert!(
            err.contains("bad config") && err.contains("robot-0"),
            "{err}"
        );
        let err = ev.evaluate(task(1)).await.unwrap_err().to_string();
        assert!(err.contains("panicked"), "{err}");
        assert!(
            ev.evaluate(task(2)).await.is_ok(),
            "the thread survives a panic"
        );
    }
}
