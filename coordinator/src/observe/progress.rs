//! Progress of a run: a status line on a terminal (share of the run's evaluations done, ETA,
//! trials done, the best efficacy and predictability of each method, and the evaluation count
//! and rate where the width allows: [`status_line`] keeps it within [`LINE_WIDTH`] columns),
//! and a `tracing` line per trial generation, on a terminal (above the status line) or not.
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

/// The widest the status line gets, in columns: it fits an 80-column terminal with the spinner
/// before it.
pub const LINE_WIDTH: usize = 77;

/// Evaluations of this session before an ETA is shown: fewer give a rate that means little.
pub const ETA_AFTER: u64 = 10;

/// What the status line shows.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// Evaluations of generations done (earlier sessions' included).
    pub done: u64,
    /// The run's total.
    pub total: u64,
    /// Evaluations per second this session.
    pub rate: f64,
    /// Time left, formatted.
    pub eta: String,
    /// Trials finished.
    pub trials_done: u64,
    /// Trials of the run.
    pub trials: u64,
    /// Each method's best efficacy and predictability so far.
    pub best: Vec<(Method, f64, Option<f64>)>,
}

/// The status line, at most [`LINE_WIDTH`] columns: the share done, the ETA, trials done and
/// every method's best scores always (`41% ETA 5h02m | trials 12/60 | PRECOG 7.41 m R² 0.998 |
/// AFPO 9.87 m`), then the evaluation count and the rate, each if it fits.
pub fn status_line(s: &Status) -> String {
    let pct = s
        .done
        .saturating_mul(100)
        .checked_div(s.total)
        .unwrap_or(100);
    let mut line = format!(
        "{pct}% ETA {} | trials {}/{}",
        s.eta, s.trials_done, s.trials
    );
    for (method, efficacy, predictability) in &s.best {
        line.push_str(&format!(" | {} {efficacy:.2} m", method.label()));
        if let Some(p) = predictability {
            line.push_str(&format!(" R² {p:.3}"));
        }
    }
    for tail in [
        format!(" | {}/{}", s.done, s.total),
        format!(" {:.1}/s", s.rate),
    ] {
        if line.chars().count() + tail.chars().count() > LINE_WIDTH {
            break;
        }
        line.push_str(&tail);
    }
    line
}

/// Seconds as the status line shows them: `45s`, `12m`, `8h29m`.
fn duration(secs: f64) -> String {
    let s = secs.round() as u64;
    match s {
        0..60 => format!("{s}s"),
        60..3600 => format!("{}m", (s + 30) / 60),
        _ => format!("{}h{:02}m", s / 3600, (s % 3600) / 60),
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
                ProgressStyle::with_template("{spinner} {msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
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
        .shown()
    }

    /// Draws the status line once (a new bar shows it from the start).
    fn shown(self) -> Self {
        if let Some(b) = &self.bar {
            b.set_message(self.line());
        }
        self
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
            b.set_message(self.line());
        }
    }

    /// One evaluation of a generation finished.
    pub fn evaluated(&self) {
        self.done.fetch_add(1, Ordering::Relaxed);
        if let Some(b) = &self.bar {
            b.inc(1);
            b.set_message(self.line());
        }
    }

    /// One final re-evaluation (of a front, for its paths) finished.
    pub fn reevaluated(&self) {
        self.final_done.fetch_add(1, Ordering::Relaxed);
    }

    /// Evaluations per second over this session, and the time left at that rate: the
    /// session's average, not a recent window, so the estimate settles instead of swinging with
    /// each generation's burst of results; `?` until [`ETA_AFTER`] evaluations were counted.
    fn rate_eta(&self) -> (f64, String) {
        let secs = self.start.elapsed().as_secs_f64().max(1e-9);
        let done = self.done.load(Ordering::Relaxed);
        let counted = done.saturating_sub(self.skipped.load(Ordering::Relaxed));
        let rate = counted as f64 / secs;
        let left = self.total.saturating_sub(done);
        let eta = if counted >= ETA_AFTER && rate > 0.0 {
            duration(left as f64 / rate)
        } else {
            "?".into()
        };
        (rate, eta)
    }

    /// The status line: see [`status_line`].
    fn line(&self) -> String {
        let (rate, eta) = self.rate_eta();
        let best = self.best.lock().unwrap_or_else(|e| e.into_inner());
        status_line(&Status {
            done: self.done.load(Ordering::Relaxed),
            total: self.total,
            rate,
            eta,
            trials_done: self.trials_done.load(Ordering::Relaxed),
            trials: self.trials,
            best: best
                .iter()
                .map(|(m, b)| (*m, b.efficacy, b.predictability))
                .collect(),
        })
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
        let (rate, eta) = self.rate_eta();
        let done = self.done.load(Ordering::Relaxed);
        let total = self.total;
        let pred = predictability
            .map(|p| format!(", best predictability {p:.3}"))
            .unwrap_or_default();
        tracing::info!(
            "{method} trial {trial:02}: generation {generation}/{generations} done, best efficacy {efficacy:.3}{pred}; evaluations {done}/{total} ({rate:.2}/s, ETA {eta})"
        );
        if let Some(b) = &self.bar {
            b.set_message(self.line());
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
            b.set_message(self.line());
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
        let line = p.line();
        assert!(
            line.starts_with("11% ETA ? | trials 2/4 | PRECOG 1.50 m R² 0.750 | AFPO 2.00 m"),
            "{line}"
        );
    }

    #[test]
    fn the_line_fits_80_columns_with_the_best_values() {
        let worst = Status {
            done: 77_999,
            total: 78_000,
            rate: 1234.5,
            eta: "9999h59m".into(),
            trials_done: 59,
            trials: 60,
            best: vec![
                (Method::Precog, -10.25, Some(-12.5)),
                (Method::Afpo, -10.25, None),
            ],
        };
        let line = status_line(&worst);
        assert!(
            line.chars().count() <= LINE_WIDTH,
            "{} columns: {line}",
            line.len()
        );
        assert!(
            line.contains("PRECOG -10.25 m R² -12.500 | AFPO -10.25 m"),
            "{line}"
        );
        let usual = Status {
            done: 310,
            total: 610,
            rate: 2.5,
            eta: duration(125.0),
            trials_done: 1,
            trials: 4,
            best: vec![(Method::Precog, 1.5, Some(0.75)), (Method::Afpo, 2.0, None)],
        };
        assert_eq!(
            status_line(&usual),
            "50% ETA 2m | trials 1/4 | PRECOG 1.50 m R² 0.750 | AFPO 2.00 m | 310/610"
        );
        let one = Status {
            best: vec![(Method::Afpo, 2.0, None)],
            ..usual.clone()
        };
        assert_eq!(
            status_line(&one),
            "50% ETA 2m | trials 1/4 | AFPO 2.00 m | 310/610 2.5/s"
        );
        assert!(status_line(&usual).chars().count() + 2 <= 80);
    }

    #[test]
    fn durations_round_to_the_unit_shown() {
        assert_eq!(duration(44.6), "45s");
        assert_eq!(duration(89.0), "1m");
        assert_eq!(duration(91.0), "2m");
        assert_eq!(duration(30_540.0), "8h29m");
    }
}
