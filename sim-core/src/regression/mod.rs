//! Symbolic regression of a path: fit x(t) and y(t) (t = step index) with the paper's operator set
//! and limits, choose each equation by PySR's "best" rule, and score it on every step.
//!
//! Every engine only proposes candidates; this module prints each candidate, reads it back with
//! the project's parser and scores the read-back tree on every step, so the R^2 reported is the
//! R^2 of the printed equation.

pub mod beam;
pub mod choice;
pub mod clock;
pub mod engine;
pub mod expr;
pub mod float_serde;
mod lstsq;
pub mod parse;
mod periodogram;
pub mod pysr;
pub mod skeleton;
pub mod tidy;

use std::fmt;
use std::str::FromStr;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::Seed;
use crate::fitness::{predictability, r2};
use choice::{Candidate, best_index, pareto_front};
use engine::{Engine, Limits};
pub use expr::Expr;
pub use parse::{ParseError, parse};

/// How much search to spend per equation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Budget {
    /// The project's beam search over expression trees, seeded with the skeleton engine's
    /// equations: fast, and fits these paths better than `paper`.
    #[default]
    Fast,
    /// The skeleton engine alone (the `fast` engine before the beam search), for comparison.
    Skeleton,
    /// PySR's search as the paper ran it (15 iterations, 31 populations of 27, 380 cycles per
    /// iteration, every point): the reference.
    Paper,
}

impl fmt::Display for Budget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Budget::Fast => "fast",
            Budget::Skeleton => "skeleton",
            Budget::Paper => "paper",
        })
    }
}

/// A budget name that is not `fast`, `skeleton` or `paper`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown regression budget `{0}` (expected `fast`, `skeleton` or `paper`)")]
pub struct UnknownBudget(pub String);

impl FromStr for Budget {
    type Err = UnknownBudget;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "fast" => Ok(Budget::Fast),
            "skeleton" => Ok(Budget::Skeleton),
            "paper" => Ok(Budget::Paper),
            other => Err(UnknownBudget(other.to_owned())),
        }
    }
}

/// Settings of the fit of one path.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegressionConfig {
    /// Which search to run.
    pub budget: Budget,
    /// Maximum equation size in nodes (paper: 20).
    pub max_size: u32,
    /// Maximum tree depth (paper: 7).
    pub max_depth: u32,
    /// Safety limit per equation in seconds (paper: 90); a fit cut short is marked `timed_out`.
    pub timeout_seconds: f64,
    /// `fast` and `skeleton` only: keep on the front only equations at least as good as the best least-squares
    /// polynomial the limits admit (the cubic at size 20), so the "best" rule can never pick an
    /// equation that fits worse than that polynomial. Off reproduces the bare rule.
    pub polynomial_floor: bool,
}

impl Default for RegressionConfig {
    fn default() -> Self {
        RegressionConfig {
            budget: Budget::Fast,
            max_size: 20,
            max_depth: 7,
            timeout_seconds: 90.0,
            polynomial_floor: true,
        }
    }
}

/// A chosen equation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Equation {
    /// Infix form in the variable `t`, readable by sympy's `sympify` and by [`parse()`].
    pub infix: String,
    /// PySR complexity: every node counts 1.
    pub complexity: u32,
    /// Characters of `infix`: the paper's "equation length" (its analysis takes the length of
    /// each printed equation string), apart from the node count.
    pub length: u32,
}

impl Equation {
    fn of(e: &Expr) -> Equation {
        Equation {
            infix: e.to_string(),
            complexity: e.size(),
            length: e.to_string().chars().count() as u32,
        }
    }
}

/// The fit of a path: both equations, their scores, and their predictions at every step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fit {
    /// Equation of x(t).
    pub x: Equation,
    /// Equation of y(t).
    pub y: Equation,
    /// R^2 of x on every (training) step.
    #[serde(with = "crate::regression::float_serde")]
    pub r2_x: f64,
    /// R^2 of y on every (training) step.
    #[serde(with = "crate::regression::float_serde")]
    pub r2_y: f64,
    /// Mean of `r2_x` and `r2_y`.
    #[serde(with = "crate::regression::float_serde")]
    pub predictability: f64,
    /// Whether either search hit the safety timeout.
    pub timed_out: bool,
    /// x predicted at every step given (training and holdout).
    #[serde(with = "crate::regression::float_serde::vec")]
    pub predicted_x: Vec<f64>,
    /// y predicted at every step given (training and holdout).
    #[serde(with = "crate::regression::float_serde::vec")]
    pub predicted_y: Vec<f64>,
    /// R^2 of x on the steps after the training steps (when there are any).
    #[serde(default, with = "crate::regression::float_serde::option")]
    pub holdout_r2_x: Option<f64>,
    /// R^2 of y on the steps after the training steps.
    #[serde(default, with = "crate::regression::float_serde::option")]
    pub holdout_r2_y: Option<f64>,
    /// Mean of the two holdout R^2.
    #[serde(default, with = "crate::regression::float_serde::option")]
    pub holdout_predictability: Option<f64>,
}

/// The fit of one series.
#[derive(Debug, Clone, PartialEq)]
pub struct SeriesFit {
    /// The chosen equation, as read back from its printed form.
    pub expr: Expr,
    /// Its R^2 on the fitted points.
    pub r2: f64,
    /// The Pareto front it was chosen from (increasing complexity).
    pub front: Vec<Candidate>,
    /// Whether the search hit the safety timeout.
    pub timed_out: bool,
}

/// How far rounding the chosen equation's constants may move its R^2.
pub const ROUNDING_TOLERANCE: f64 = 1e-9;

fn mse(e: &Expr, t: &[f64], y: &[f64]) -> f64 {
    let mut s = 0.0;
    for (p, yv) in e.eval_all(t).into_iter().zip(y) {
        if !p.is_finite() {
            return f64::INFINITY;
        }
        s += (p - yv) * (p - yv);
    }
    let m = s / y.len() as f64;
    if m.is_finite() { m } else { f64::INFINITY }
}

/// The tree every consumer will evaluate: `e` (an equation in the step index) written in t,
/// printed and read back, with the size of the equation searched. The limits and the front's
/// complexities are those of the equation searched, the same whatever the unit and origin of t;
/// written in t it is no larger when t is the step index or starts at 0, and can be a few nodes
/// larger with another origin, where a `t` inside a product or a function takes the shift
/// (`cos(k*t)` becomes `cos(k*t - k*t0)`).
fn as_printed(e: &Expr, clock: &clock::Clock) -> Option<(u32, Expr)> {
    let read = parse(&tidy::human(e).to_string()).ok()?;
    let size = read.size();
    if clock.is_identity() {
        return Some((size, read));
    }
    let written = parse(&tidy::human(&clock.to_caller(&read)).to_string()).ok()?;
    (!written.has_nonfinite_constant()).then_some((size, written))
}

/// `m` evenly spaced points of `(t, y)` (both of length n > m >= 2), the first and last
/// included: the subsample quick scores are taken on before a confirmation on every point.
fn evenly_spaced(t: &[f64], y: &[f64], m: usize) -> (Vec<f64>, Vec<f64>) {
    let n = t.len();
    (0..m)
        .map(|k| k * (n - 1) / (m - 1))
        .map(|i| (t[i], y[i]))
        .unzip()
}

/// Points candidates are first scored on, before the best of each size are scored on every
/// point.
const SCORING_SUBSAMPLE: usize = 400;

/// Candidates of each size scored on every point: the Pareto front keeps one per size, the
/// second is a spare against the subsample's ranking error.
const SCORED_PER_SIZE: usize = 2;

/// The candidates with their loss on every point. On a long series each is first scored on
/// [`SCORING_SUBSAMPLE`] evenly spaced points, and only the polynomials and, of each size, the
/// [`SCORED_PER_SIZE`] lowest losses there are scored on every point (the others cannot be on
/// the front unless the subsample ranks them wrongly). `paper`'s candidates are all scored on
/// every point (`quick` off), as PySR scores them.
fn scored(exprs: Vec<(u32, Expr)>, t: &[f64], y: &[f64], quick: bool) -> Vec<Candidate> {
    let n = t.len().min(y.len());
    let mut keep = vec![true; exprs.len()];
    if quick && n > 2 * SCORING_SUBSAMPLE {
        let (st, sy) = evenly_spaced(&t[..n], &y[..n], SCORING_SUBSAMPLE);
        let first: Vec<f64> = exprs.iter().map(|(_, e)| mse(e, &st, &sy)).collect();
        let mut order: Vec<usize> = (0..exprs.len()).collect();
        order.sort_by(|&a, &b| {
            exprs[a]
                .0
                .cmp(&exprs[b].0)
                .then(first[a].total_cmp(&first[b]))
                .then(a.cmp(&b))
        });
        let mut run = (u32::MAX, 0);
        for i in order {
            let size = exprs[i].0;
            run = if run.0 == size {
                (size, run.1 + 1)
            } else {
                (size, 1)
            };
            let polynomial = exprs[i]
                .1
                .operators()
                .iter()
                .all(|op| matches!(*op, "+" | "-" | "*"));
            keep[i] = run.1 <= SCORED_PER_SIZE || polynomial;
        }
    }
    exprs
        .into_iter()
        .zip(keep)
        .filter(|(_, k)| *k)
        .map(|((complexity, expr), _)| Candidate {
            complexity,
            loss: mse(&expr, t, y),
            expr,
        })
        .collect()
}

/// Fit `y` as a function of `t` (any increasing values) with the configured engine.
///
/// Candidates are printed and read back, scored on every point (a non-finite value anywhere is
/// an infinite loss), reduced to their Pareto front, and the "best" rule picks one. The constant
/// mean is always a candidate, so a front is never empty for finite data.
pub fn fit_series(t: &[f64], y: &[f64], config: &RegressionConfig, seed: Seed) -> SeriesFit {
    let limits = Limits {
        max_size: config.max_size,
        max_depth: config.max_depth,
    };
    let deadline = Instant::now() + Duration::from_secs_f64(config.timeout_seconds.max(0.0));
    // The engines search in the step index (the same bits for any unit or origin of t); their
    // equations are written in t before they are scored.
    let clock = clock::Clock::of(t);
    let tau = clock.tau();
    let search = if y.is_empty() {
        engine::Search {
            candidates: vec![],
            timed_out: false,
        }
    } else {
        match config.budget {
            Budget::Fast => beam::BeamEngine::default().search(tau, y, &limits, seed, deadline),
            Budget::Skeleton => {
                skeleton::SkeletonEngine::default().search(tau, y, &limits, seed, deadline)
            }
            Budget::Paper => pysr::PysrEngine::default().search(tau, y, &limits, seed, deadline),
        }
    };
    let mut exprs = search.candidates;
    if let Some(first) = y.first() {
        // The exact constant (for a constant series) and the mean: the simplest candidates.
        if y.iter().all(|v| v == first) {
            exprs.push(Expr::c(*first));
        }
        exprs.push(Expr::c(y.iter().sum::<f64>() / y.len() as f64));
    }
    let printed: Vec<(u32, Expr)> = exprs
        .iter()
        .filter(|e| limits.admits(e))
        .filter_map(|e| as_printed(e, &clock))
        .collect();
    let mut candidates = scored(printed, t, y, config.budget != Budget::Paper);
    if config.budget != Budget::Paper && config.polynomial_floor {
        let floor = candidates
            .iter()
            .filter(|c| {
                c.expr
                    .operators()
                    .iter()
                    .all(|op| matches!(*op, "+" | "-" | "*"))
            })
            .map(|c| c.loss)
            .fold(f64::INFINITY, f64::min);
        if floor.is_finite() {
            candidates.retain(|c| c.loss <= floor);
        }
    }
    let front = pareto_front(&candidates);
    let (expr, r2v) = match best_index(&front) {
        Some(i) => {
            // Shortest constants that keep the R^2, then scored again as printed.
            let rounded = tidy::round_constants(&front[i].expr, t, y, ROUNDING_TOLERANCE);
            let e = match parse(&tidy::human(&rounded).to_string()) {
                Ok(read) => read,
                Err(_) => front[i].expr.clone(),
            };
            let r = r2(y, &e.eval_all(t));
            (e, r)
        }
        None => (Expr::c(0.0), f64::NEG_INFINITY),
    };
    SeriesFit {
        expr,
        r2: r2v,
        front,
        timed_out: search.timed_out,
    }
}

/// Fit a path's x(t) and y(t), t = step index, on every step.
pub fn fit_path(x: &[f64], y: &[f64], config: &RegressionConfig, seed: Seed) -> Fit {
    fit_path_holdout(x, y, x.len().min(y.len()), config, seed)
}

/// Fit x(t) and y(t) on the first `train` steps only; predict every step, score R^2 on the
/// training steps and, when there are later steps, on those as the holdout.
pub fn fit_path_holdout(
    x: &[f64],
    y: &[f64],
    train: usize,
    config: &RegressionConfig,
    seed: Seed,
) -> Fit {
    let n = x.len().min(y.len());
    let t: Vec<f64> = (0..n).map(|i| i as f64).collect();
    fit_samples(&t, x, y, train, config, seed)
}

/// As [`fit_path_holdout`] with the times `t` given (increasing; e.g. a recorded step or time
/// column). This is the one code path every fit goes through.
pub fn fit_samples(
    t: &[f64],
    x: &[f64],
    y: &[f64],
    train: usize,
    config: &RegressionConfig,
    seed: Seed,
) -> Fit {
    let n = t.len().min(x.len()).min(y.len());
    let t = &t[..n];
    let train = train.min(n);
    let fx = fit_series(&t[..train], &x[..train], config, seed.label("x"));
    let fy = fit_series(&t[..train], &y[..train], config, seed.label("y"));
    let predicted_x = fx.expr.eval_all(t);
    let predicted_y = fy.expr.eval_all(t);
    let (holdout_r2_x, holdout_r2_y, holdout_predictability) = if train < n {
        let hx = r2(&x[train..n], &predicted_x[train..]);
        let hy = r2(&y[train..n], &predicted_y[train..]);
        (Some(hx), Some(hy), Some(predictability(hx, hy)))
    } else {
        (None, None, None)
    };
    Fit {
        x: Equation::of(&fx.expr),
        y: Equation::of(&fy.expr),
        r2_x: fx.r2,
        r2_y: fy.r2,
        predictability: predictability(fx.r2, fy.r2),
        timed_out: fx.timed_out || fy.timed_out,
        predicted_x,
        predicted_y,
        holdout_r2_x,
        holdout_r2_y,
        holdout_predictability,
    }
}
