//! Progress of a run: a bar on a terminal (trials, generations, evaluations/s, ETA), plain
//! `tracing` lines otherwise (one per trial generation).

use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

use crate::evaluator::Method;

/// Counts evaluations and reports trial generations.
#[derive(Debug)]
pub struct Progress {
    bar: Option<ProgressBar>,
    done: AtomicU64,
    total: AtomicU64,
    trials_done: AtomicU64,
    trials: u64,
    start: Instant,
}

impl Progress {
    /// Progress over `trials` trials and `total` evaluations (more may be added); a bar when
    /// stderr is a terminal and `bar` is allowed.
    pub fn new(trials: u64, total: u64, bar: bool) -> Self {
        let bar = (bar && std::io::stderr().is_terminal()).then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} evaluations ({per_sec}, ETA {eta}) {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b.enable_steady_tick(Duration::from_millis(500));
            b
        });
        Progress {
            bar,
            done: AtomicU64::new(0),
            total: AtomicU64::new(total),
            trials_done: AtomicU64::new(0),
            trials,
            start: Instant::now(),
        }
    }

    /// Evaluations counted so far.
    pub fn evaluations(&self) -> u64 {
        self.done.load(Ordering::Relaxed)
    }

    /// More evaluations are now known to be needed (the final fronts).
    pub fn add_total(&self, n: u64) {
        let total = self.total.fetch_add(n, Ordering::Relaxed) + n;
        if let Some(b) = &self.bar {
            b.set_length(total);
        }
    }

    /// Evaluations already done before this session (resume).
    pub fn skip(&self, n: u64) {
        self.done.fetch_add(n, Ordering::Relaxed);
        if let Some(b) = &self.bar {
            b.inc(n);
        }
    }

    /// One evaluation finished.
    pub fn evaluated(&self) {
        self.done.fetch_add(1, Ordering::Relaxed);
        if let Some(b) = &self.bar {
            b.inc(1);
        }
    }

    fn rate_eta(&self) -> (f64, String) {
        let secs = self.start.elapsed().as_secs_f64().max(1e-9);
        let done = self.done.load(Ordering::Relaxed);
        let rate = done as f64 / secs;
        let left = self.total.load(Ordering::Relaxed).saturating_sub(done);
        let eta = if rate > 0.0 {
            format!("{:.0}s", left as f64 / rate)
        } else {
            "?".into()
        };
        (rate, eta)
    }

    /// A trial finished a generation.
    pub fn generation(
        &self,
        method: Method,
        trial: u32,
        generation: u32,
        generations: u32,
        best: f64,
    ) {
        let (rate, eta) = self.rate_eta();
        let done = self.done.load(Ordering::Relaxed);
        let total = self.total.load(Ordering::Relaxed);
        match &self.bar {
            Some(b) => b.set_message(format!(
                "trials done {}/{} | {method} trial {trial:02} gen {generation}/{generations}",
                self.trials_done.load(Ordering::Relaxed),
                self.trials
            )),
            None => tracing::info!(
                "{method} trial {trial:02}: generation {generation}/{generations} done, best efficacy {best:.3}; evaluations {done}/{total} ({rate:.2}/s, ETA {eta})"
            ),
        }
    }

    /// A trial wrote its final files.
    pub fn trial_done(&self, method: Method, trial: u32, knee: u64, found_knee: bool) {
        let n = self.trials_done.fetch_add(1, Ordering::Relaxed) + 1;
        let what = if found_knee {
            "knee"
        } else {
            "no knee; highest efficacy"
        };
        match &self.bar {
            Some(b) => b.println(format!(
                "{method} trial {trial:02} done ({what}: robot {knee}); {n}/{} trials",
                self.trials
            )),
            None => tracing::info!(
                "{method} trial {trial:02} done ({what}: robot {knee}); {n}/{} trials",
                self.trials
            ),
        }
    }

    /// The run ended.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
