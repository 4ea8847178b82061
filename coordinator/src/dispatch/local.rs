//! The embedded evaluator: `sim_core::evaluate` on tokio's blocking threads, at most K at once;
//! any number of trials can await their tasks at once, and each waits for a free slot in order.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Arc, Mutex};

use tokio::sync::Semaphore;

use crate::experiment::evaluator::{Evaluator, EvaluatorError, Outcome, Task, outcome};
use sim_core::Evaluation;

/// The function a slot runs on each task.
pub type EvaluateFn = dyn Fn(&Task) -> Result<Evaluation, String> + Send + Sync;

/// K evaluation slots in this process, each named `local-<i>` in the outcomes it produces.
pub struct LocalEvaluator {
    evaluate: Arc<EvaluateFn>,
    /// One permit per free slot.
    permits: Arc<Semaphore>,
    /// The numbers of the free slots.
    free: Arc<Mutex<Vec<usize>>>,
    threads: usize,
}

impl std::fmt::Debug for LocalEvaluator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalEvaluator")
            .field("threads", &self.threads)
            .finish()
    }
}

impl LocalEvaluator {
    /// `threads` slots running the real `sim_core::evaluate`.
    pub fn new(threads: usize) -> Self {
        Self::with_function(
            threads,
            Arc::new(|t: &Task| {
                sim_core::evaluate(&t.genome, &t.config, t.seed).map_err(|e| e.to_string())
            }),
        )
    }

    /// `threads` slots running `evaluate` (tests use a fake).
    pub fn with_function(threads: usize, evaluate: Arc<EvaluateFn>) -> Self {
        let threads = threads.max(1);
        LocalEvaluator {
            evaluate,
            permits: Arc::new(Semaphore::new(threads)),
            free: Arc::new(Mutex::new((0..threads).rev().collect())),
            threads,
        }
    }

    /// How many evaluations run at once.
    pub fn threads(&self) -> usize {
        self.threads
    }
}

/// Run `evaluate` on `task` as the slot called `name`: a failure or a panic is an error.
fn run(task: &Task, evaluate: &EvaluateFn, name: &str) -> Result<Outcome, EvaluatorError> {
    let id = task.id;
    match catch_unwind(AssertUnwindSafe(|| evaluate(task))) {
        Ok(Ok(evaluation)) => Ok(outcome(task, evaluation, name)),
        Ok(Err(message)) => Err(EvaluatorError::Failed { id, message }),
        Err(_) => Err(EvaluatorError::Failed {
            id,
            message: "the evaluation panicked".into(),
        }),
    }
}

impl Evaluator for LocalEvaluator {
    async fn evaluate(&self, task: Task) -> Result<Outcome, EvaluatorError> {
        let id = task.id;
        let permit = Arc::clone(&self.permits)
            .acquire_owned()
            .await
            .map_err(|_| EvaluatorError::Closed(id))?;
        // A permit guarantees a free slot; taking it and starting the evaluation happen without
        // an await between, so a caller that stops waiting cannot lose the slot.
        let slot = self
            .free
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .pop()
            .ok_or(EvaluatorError::Closed(id))?;
        let (evaluate, free) = (Arc::clone(&self.evaluate), Arc::clone(&self.free));
        tokio::task::spawn_blocking(move || {
            let result = run(&task, &*evaluate, &format!("local-{slot}"));
            free.lock().unwrap_or_else(|e| e.into_inner()).push(slot);
            drop(permit);
            result
        })
        .await
        .map_err(|_| EvaluatorError::Closed(id))?
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::evaluator::{Method, TaskId};
    use crate::experiment::settings::Experiment;
    use crate::experiment::trial::tests::fake_evaluate;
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
        assert!(workers.len() <= 3, "{workers:?}");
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
