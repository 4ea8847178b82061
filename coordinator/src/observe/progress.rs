//! Progress of a run: a bar on a terminal (evaluations out of the run's total, trials done, the
//! best efficacy and predictability of each method, evaluations/s, ETA), plain `tracing` lines
//! otherwise (one per trial generation).
//!
//! Log lines and the bar share standard error: while a bar is shown, every log line goes through
//! [`LogWriter`], which hides the bar, prints the line and draws the bar again below it, so no
//! stale copy of the bar is left in the scrollback.

use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

use crate::experiment::evaluator::Method;
use crate::experiment::observer::{GenerationDone, Observer};

/// The bar being shown, if any: where [`LogWriter`] prints around.
static ACTIVE: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// Whether standard error may get ANSI colours: a terminal, and `NO_COLOR` unset or empty
/// (<https://no-color.org>).
pub fn colour_allowed() -> bool {
    std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
}

/// The `tracing` writer of the coordinator: standard error, printed above the bar while one is
/// shown.
#[derive(Debug, Clone, Copy, Default)]
pub struct LogWriter;

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for LogWriter {
    type Writer = LogLine;

    fn make_writer(&'a self) -> Self::Writer {
        LogLine(Vec::new())
    }
}

/// One log event's text, written out whole when dropped.
#[derive(Debug)]
pub struct LogLine(Vec<u8>);

impl Write for LogLine {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for LogLine {
    fn drop(&mut self) {
        if self.0.is_empty() {
            return;
        }
        let bar = ACTIVE.lock().unwrap_or_else(|e| e.into_inner()).clone();
        let write = || {
            let mut err = std::io::stderr().lock();
            let _ = err.write_all(&self.0);
            let _ = err.flush();
        };
        match bar {
            Some(b) => b.suspend(write),
            None => write(),
        }
    }
}

/// The best scores among a method's parents so far, over all its trials.
#[derive(Debug, Clone, Copy)]
struct Best {
    efficacy: f64,
    predictability: Option<f64>,
}

/// Counts evaluations and reports trial generations.
#[derive(Debug)]
pub struct Progress {
    bar: Option<ProgressBar>,
    done: AtomicU64,
    final_done: AtomicU64,
    total: u64,
    trials_done: AtomicU64,
    trials: u64,
    best: Mutex<BTreeMap<Method, Best>>,
    start: Instant,
    skipped: AtomicU64,
}

impl Progress {
    /// Progress over `trials` trials and the `total` evaluations of their generations (the
    /// final re-evaluations of the fronts, whose number is known only at the end of each trial,
    /// are counted apart); a bar when `bar` is allowed and stderr is a terminal.
    pub fn new(trials: u64, total: u64, bar: bool) -> Self {
        let bar = (bar && std::io::stderr().is_terminal()).then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{spinner} {elapsed_precise} {bar:24} {pos}/{len} evaluations ({per_sec}, ETA {eta}) {wide_msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b.set_message(format!("trials done 0/{trials}"));
            b.enable_steady_tick(Duration::from_millis(500));
            *ACTIVE.lock().unwrap_or_else(|e| e.into_inner()) = Some(b.clone());
            b
        });
        Progress {
            bar,
            done: AtomicU64::new(0),
            final_done: AtomicU64::new(0),
            total,
            trials_done: AtomicU64::new(0),
            trials,
            best: Mutex::new(BTreeMap::new()),
            start: Instant::now(),
            skipped: AtomicU64::new(0),
        }
    }

    /// Evaluations counted so far, the final re-evaluations included.
    pub fn evaluations(&self) -> u64 {
        self.done.load(Ordering::Relaxed) + self.final_done.load(Ordering::Relaxed)
    }

    /// Evaluations of generations done before this session (resume), and trials already
    /// finished.
    pub fn skip(&self, evaluations: u64, trials_finished: u64) {
        self.done.fetch_add(evaluations, Ordering::Relaxed);
        self.skipped.fetch_add(evaluations, Ordering::Relaxed);
        self.trials_done
            .fetch_add(trials_finished, Ordering::Relaxed);
        if let Some(b) = &self.bar {
            b.inc(evaluations);
            b.reset_eta();
            b.set_message(self.message());
        }
    }

    /// One evaluation of a generation finished.
    pub fn evaluated(&self) {
        self.done.fetch_add(1, Ordering::Relaxed);
        if let Some(b) = &self.bar {
            b.inc(1);
        }
    }

    /// One final re-evaluation (of a front, for its paths) finished.
    pub fn reevaluated(&self) {
        self.final_done.fetch_add(1, Ordering::Relaxed);
    }

    fn rate_eta(&self) -> (f64, String) {
        let secs = self.start.elapsed().as_secs_f64().max(1e-9);
        let done = self.done.load(Ordering::Relaxed);
        let rate = done.saturating_sub(self.skipped.load(Ordering::Relaxed)) as f64 / secs;
        let left = self.total.saturating_sub(done);
        let eta = if rate > 0.0 {
            format!("{:.0}s", left as f64 / rate)
        } else {
            "?".into()
        };
        (rate, eta)
    }

    /// The bar's message: trials done, then each method's best scores.
    fn message(&self) -> String {
        let mut parts = vec![format!(
            "trials done {}/{}",
            self.trials_done.load(Ordering::Relaxed),
            self.trials
        )];
        let best = self.best.lock().unwrap_or_else(|e| e.into_inner());
        for (method, b) in best.iter() {
            let mut s = format!("{method} best efficacy {:.3}", b.efficacy);
            if let Some(p) = b.predictability {
                s.push_str(&format!(" predictability {p:.3}"));
            }
            parts.push(s);
        }
        parts.join(" | ")
    }

    /// A trial finished a generation; `efficacy` and `predictability` are the best among its
    /// parents (predictability `None` for a method that does not fit during evolution).
    pub fn generation(
        &self,
        method: Method,
        trial: u32,
        generation: u32,
        generations: u32,
        efficacy: f64,
        predictability: Option<f64>,
    ) {
        {
            let mut best = self.best.lock().unwrap_or_else(|e| e.into_inner());
            let b = best.entry(method).or_insert(Best {
                efficacy,
                predictability,
            });
            b.efficacy = b.efficacy.max(efficacy);
            b.predictability = match (b.predictability, predictability) {
                (Some(a), Some(p)) => Some(a.max(p)),
                (a, p) => a.or(p),
            };
        }
        match &self.bar {
            Some(b) => b.set_message(self.message()),
            None => {
                let (rate, eta) = self.rate_eta();
                let done = self.done.load(Ordering::Relaxed);
                let total = self.total;
                let pred = predictability
                    .map(|p| format!(", best predictability {p:.3}"))
                    .unwrap_or_default();
                tracing::info!(
                    "{method} trial {trial:02}: generation {generation}/{generations} done, best efficacy {efficacy:.3}{pred}; evaluations {done}/{total} ({rate:.2}/s, ETA {eta})"
                );
            }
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
        tracing::info!(
            "{method} trial {trial:02} done ({what}: robot {knee}); {n}/{} trials",
            self.trials
        );
        if let Some(b) = &self.bar {
            b.set_message(self.message());
        }
    }

    /// The run ended: the bar is cleared.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            *ACTIVE.lock().unwrap_or_else(|e| e.into_inner()) = None;
            b.finish_and_clear();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}

/// The progress bar watches the run's driver.
impl Observer for Progress {
    fn skip(&self, evaluations: u64, trials_finished: u64) {
        Progress::skip(self, evaluations, trials_finished);
    }
    fn evaluated(&self) {
        Progress::evaluated(self);
    }
    fn reevaluated(&self) {
        Progress::reevaluated(self);
    }
    fn generation(&self, d: GenerationDone) {
        Progress::generation(
            self,
            d.method,
            d.trial,
            d.generation,
            d.generations,
            d.efficacy,
            d.predictability,
        );
    }
    fn trial_done(&self, method: Method, trial: u32, knee: u64, found_knee: bool) {
        Progress::trial_done(self, method, trial, knee, found_knee);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_trials_and_keeps_the_best_of_each_method() {
        let p = Progress::new(4, 100, false);
        p.skip(10, 1);
        p.generation(Method::Precog, 0, 1, 5, 1.5, Some(0.25));
        p.generation(Method::Precog, 1, 1, 5, 0.5, Some(0.75));
        p.generation(Method::Afpo, 0, 1, 5, 2.0, None);
        p.evaluated();
        p.reevaluated();
        p.trial_done(Method::Afpo, 0, 3, true);
        assert_eq!(p.evaluations(), 12);
        assert_eq!(
            p.message(),
            "trials done 2/4 | precog best efficacy 1.500 predictability 0.750 | afpo best efficacy 2.000"
        );
    }
}
