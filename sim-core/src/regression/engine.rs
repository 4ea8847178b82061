//! The engine seam: anything that proposes candidate equations for one series. Scoring, the
//! Pareto front and the choice of the equation are common to every engine (see `choice`).

use std::time::Instant;

use super::expr::Expr;
use crate::Seed;

/// The shape limits every equation must respect.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Maximum number of nodes (PySR's `maxsize`).
    pub max_size: u32,
    /// Maximum tree depth, a leaf being depth 1 (PySR's `maxdepth`).
    pub max_depth: u32,
}

impl Limits {
    /// Whether `e` fits the limits and has only finite constants.
    pub fn admits(&self, e: &Expr) -> bool {
        e.size() <= self.max_size && e.depth() <= self.max_depth && !e.has_nonfinite_constant()
    }
}

/// What an engine found for one series.
#[derive(Debug, Clone, PartialEq)]
pub struct Search {
    /// Candidate equations (any order; the caller scores them on every point).
    pub candidates: Vec<Expr>,
    /// Whether the search was cut short by the deadline.
    pub timed_out: bool,
}

/// A symbolic-regression engine for y(t). Implementations must be deterministic given their
/// inputs and `seed`, and single-threaded in effect.
pub trait Engine {
    /// Candidate equations for `y` as a function of `t`, to be found before `deadline`.
    fn search(
        &self,
        t: &[f64],
        y: &[f64],
        limits: &Limits,
        seed: Seed,
        deadline: Instant,
    ) -> Search;
}
