//! The evaluation interface between a trial and whoever runs its robots: local threads
//! ([`crate::dispatch::local::LocalEvaluator`]) or remote workers behind the scheduler.

use std::fmt;
use std::future::Future;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use sim_core::{Genome, Seed};

use precog_proto::convert;
use precog_proto::digest::PathDigest;
use sim_core::{Evaluation, EvaluationConfig};

pub use results::Method;

/// Which robot a task evaluates: robot ids are unique within one trial of one method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TaskId {
    /// The method of the trial.
    pub method: Method,
    /// The trial number within its method.
    pub trial: u32,
    /// The robot within the trial.
    pub robot: u64,
}

impl fmt::Display for TaskId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}/trial-{:02}/robot-{}",
            self.method, self.trial, self.robot
        )
    }
}

/// One evaluation to run: everything a worker needs, and nothing that depends on who runs it.
#[derive(Debug, Clone)]
pub struct Task {
    /// The robot this evaluates.
    pub id: TaskId,
    /// Its controller.
    pub genome: Genome,
    /// Episode and regression settings (shared by many tasks).
    pub config: Arc<EvaluationConfig>,
    /// The evaluation's own random stream (the regression draws from it).
    pub seed: Seed,
    /// The caller needs the full paths (it writes them): a remote worker sends them only then,
    /// and otherwise a summary with their digests.
    pub paths: bool,
}

/// A finished evaluation and who ran it.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The result, a pure function of the task. Without its paths (empty trajectory and
    /// predicted series, see `precog_proto::convert::without_paths`) unless the task asked for
    /// them: `digest` stands for them.
    pub evaluation: Evaluation,
    /// The digests of the full paths.
    pub digest: PathDigest,
    /// Who ran it (a wall-clock fact: it goes to `timings.csv` only).
    pub worker: String,
}

/// Why an evaluator could not produce an outcome.
#[derive(Debug, Clone, thiserror::Error)]
pub enum EvaluatorError {
    /// The evaluation itself failed (bad config, physics error).
    #[error("evaluating {id}: {message}")]
    Failed {
        /// The task that failed.
        id: TaskId,
        /// What went wrong.
        message: String,
    },
    /// The evaluator shut down before the task finished.
    #[error("evaluator closed before {0} finished")]
    Closed(TaskId),
}

/// Runs tasks. Many `evaluate` futures are awaited at once (all trials of all methods are in
/// flight), so an implementation must not serialise them.
pub trait Evaluator: Send + Sync + 'static {
    /// Evaluate one task.
    fn evaluate(&self, task: Task) -> impl Future<Output = Result<Outcome, EvaluatorError>> + Send;

    /// Whether results from the worker called `worker` ([`Outcome::worker`]) must not stand: it
    /// was quarantined for a result a trusted evaluation contradicted. The driver then redoes
    /// every step that used one (see [`crate::experiment::rollback`]).
    fn distrusted(&self, worker: &str) -> bool {
        let _ = worker;
        false
    }

    /// Distrust the worker called `worker` for a result a verified evaluation contradicted
    /// (`why`): quarantine it as if a trusted evaluation had caught it. False when it cannot be
    /// (a trusted worker: the coordinator's own threads), so the disagreement is the
    /// evaluation's own nondeterminism.
    fn distrust(&self, worker: &str, why: &str) -> bool {
        let _ = (worker, why);
        false
    }

    /// The service's verification and dispatch counters for `run.json` (none when evaluating
    /// only on the coordinator's own threads).
    fn counters(&self) -> Option<results::session::ServiceCounters> {
        None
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
