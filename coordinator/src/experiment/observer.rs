//! What the driver tells whoever watches a run as it advances: evaluations done, generations and
//! trials finished. The progress bar (`observe::progress`) is one watcher; a test may use none.

use crate::experiment::evaluator::Method;

/// A trial's finished generation, as the driver reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GenerationDone {
    /// The trial's method.
    pub method: Method,
    /// The trial's number.
    pub trial: u32,
    /// The generation finished.
    pub generation: u32,
    /// The generations of a trial.
    pub generations: u32,
    /// The best efficacy among the trial's parents.
    pub efficacy: f64,
    /// The best predictability among them (`None` for a method that does not fit during
    /// evolution).
    pub predictability: Option<f64>,
}

/// A watcher of a run's progress. Every call is a fact already written to the run's files, so a
/// watcher never changes the results.
pub trait Observer: Send + Sync {
    /// Evaluations of generations done before this session (resume), and trials already
    /// finished.
    fn skip(&self, evaluations: u64, trials_finished: u64);
    /// One evaluation of a generation finished.
    fn evaluated(&self);
    /// One final re-evaluation (of a front, for its paths) finished.
    fn reevaluated(&self);
    /// A trial finished a generation.
    fn generation(&self, done: GenerationDone);
    /// A trial wrote its final files; `knee` is its knee robot (`found_knee` false: the most
    /// efficacious robot stood in).
    fn trial_done(&self, method: Method, trial: u32, knee: u64, found_knee: bool);
}

/// A watcher that ignores everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct Unobserved;

impl Observer for Unobserved {
    fn skip(&self, _: u64, _: u64) {}
    fn evaluated(&self) {}
    fn reevaluated(&self) {}
    fn generation(&self, _: GenerationDone) {}
    fn trial_done(&self, _: Method, _: u32, _: u64, _: bool) {}
}
