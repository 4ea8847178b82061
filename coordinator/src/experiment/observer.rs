//! What the driver tells whoever watches a run as it advances: evaluations done, generations and
//! trials finished. The progress bar (`observe::progress`) is one watcher; a test may use none.

use crate::experiment::evaluator::Method;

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
    /// A trial finished `generation` of `generations`; `efficacy` and `predictability` are the
    /// best among its parents (predictability `None` for a method that does not fit during
    /// evolution).
    fn generation(
        &self,
        method: Method,
        trial: u32,
        generation: u32,
        generations: u32,
        efficacy: f64,
        predictability: Option<f64>,
    );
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
    fn generation(&self, _: Method, _: u32, _: u32, _: u32, _: f64, _: Option<f64>) {}
    fn trial_done(&self, _: Method, _: u32, _: u64, _: bool) {}
}
