//! The `paper` engine: the `symbolic_regression` crate (the Rust port of SymbolicRegression.jl,
//! PySR's engine) at the paper's settings, stepped one cycle at a time (so one core), with
//! progress output off and the paper's protected operators.
//!
//! The search ends on a deterministic budget, a number of the crate's cycles (one population's
//! iteration each), so a fit depends only on its data and seed and not on the machine's load. The
//! wall-clock deadline is only a safety stop: a search it cuts short is marked `timed_out`.

use std::time::Instant;

use dynamic_expressions::{OpId, OperatorSet, PNode};
use ndarray::{Array1, Array2};
use symbolic_regression::{Dataset, Options, SearchEngine};

use super::engine::{Engine, Limits, Search};
use super::expr::{Binary, Expr, Unary};
use crate::Seed;

symbolic_regression::op!(PAdd for f64 {
    name: "add",
    infix: "+",
    commutative: true,
    associative: true,
    eval: |[a, b]| { a + b },
    partial: |[_a, _b], _i| { 1.0 },
});
symbolic_regression::op!(PSub for f64 {
    name: "sub",
    infix: "-",
    eval: |[a, b]| { a - b },
    partial: |[_a, _b], i| { if i == 0 { 1.0 } else { -1.0 } },
});
symbolic_regression::op!(PMul for f64 {
    name: "mul",
    infix: "*",
    commutative: true,
    associative: true,
    eval: |[a, b]| { a * b },
    partial: |[a, b], i| { if i == 0 { b } else { a } },
});
symbolic_regression::op!(PDiv for f64 {
    name: "div",
    infix: "/",
    eval: |[a, b]| { Binary::Div.apply(a, b) },
    partial: |[a, b], i| { if i == 0 { 1.0 / b } else { -a / (b * b) } },
});
symbolic_regression::op!(PPow for f64 {
    name: "pow",
    eval: |[a, b]| { Binary::Pow.apply(a, b) },
    partial: |[a, b], i| {
        if i == 0 { b * Binary::Pow.apply(a, b - 1.0) } else { Binary::Pow.apply(a, b) * a.ln() }
    },
});
symbolic_regression::op!(PSin for f64 {
    name: "sin",
    eval: |[a]| { a.sin() },
    partial: |[a], _i| { a.cos() },
});
symbolic_regression::op!(PCos for f64 {
    name: "cos",
    eval: |[a]| { a.cos() },
    partial: |[a], _i| { -a.sin() },
});
symbolic_regression::op!(PTan for f64 {
    name: "tan",
    eval: |[a]| { a.tan() },
    partial: |[a], _i| { 1.0 / (a.cos() * a.cos()) },
});
symbolic_regression::op!(PExp for f64 {
    name: "exp",
    eval: |[a]| { a.exp() },
    partial: |[a], _i| { a.exp() },
});
symbolic_regression::op!(PLog for f64 {
    name: "log",
    eval: |[a]| { Unary::Log.apply(a) },
    partial: |[a], _i| { 1.0 / a },
});

symbolic_regression::opset! {
    /// The paper's operator set, protected as in PySR.
    pub PaperOps for f64 { PAdd, PSub, PMul, PDiv, PPow, PSin, PCos, PTan, PExp, PLog }
}

/// PySR's search at the paper's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct PysrEngine {
    /// Iterations per equation (paper: 15).
    pub niterations: usize,
    /// Populations (31).
    pub populations: usize,
    /// Members per population (27).
    pub population_size: usize,
    /// Cycles per iteration (380).
    pub ncycles_per_iteration: usize,
    /// The budget: how many of the crate's cycles (one population's iteration each, of
    /// `ncycles_per_iteration` evolution cycles) to run before the search stops; at most
    /// `niterations * populations`.
    pub cycles: usize,
}

impl Default for PysrEngine {
    fn default() -> Self {
        PysrEngine {
            niterations: 15,
            populations: 31,
            population_size: 27,
            ncycles_per_iteration: 380,
            cycles: 15 * 31,
        }
    }
}

/// Postfix nodes of the crate into an [`Expr`]; `None` for an operator outside the paper's set.
fn to_expr(nodes: &[PNode], consts: &[f64]) -> Option<Expr> {
    let mut stack: Vec<Expr> = Vec::new();
    for node in nodes {
        match *node {
            PNode::Var { .. } => stack.push(Expr::T),
            PNode::Const { idx } => stack.push(Expr::c(*consts.get(usize::from(idx))?)),
            PNode::Op { arity, op } => {
                let name = PaperOps::name(OpId { arity, id: op });
                let e = if arity == 1 {
                    let a = stack.pop()?;
                    let u = Unary::ALL.into_iter().find(|u| u.name() == name)?;
                    Expr::un(u, a)
                } else {
                    let b = stack.pop()?;
                    let a = stack.pop()?;
                    let op = match name {
                        "add" => Binary::Add,
                        "sub" => Binary::Sub,
                        "mul" => Binary::Mul,
                        "div" => Binary::Div,
                        "pow" => Binary::Pow,
                        _ => return None,
                    };
                    Expr::bin(op, a, b)
                };
                stack.push(e);
            }
        }
    }
    if stack.len() == 1 { stack.pop() } else { None }
}

impl Engine for PysrEngine {
    fn search(
        &self,
        t: &[f64],
        y: &[f64],
        limits: &Limits,
        seed: Seed,
        deadline: Instant,
    ) -> Search {
        let n = t.len();
        let x = Array2::from_shape_vec((1, n), t.to_vec()).expect("1 x n matches its data");
        let dataset = Dataset::new(x, Array1::from_vec(y.to_vec()));
        let operators = PaperOps::from_names::<2, _>([
            "add", "sub", "mul", "div", "pow", "sin", "cos", "tan", "exp", "log",
        ])
        .expect("every name is in PaperOps");
        let remaining = deadline
            .saturating_duration_since(Instant::now())
            .as_secs_f64();
        let options = Options::<f64, 2> {
            seed: seed.0,
            niterations: self.niterations,
            populations: self.populations,
            population_size: self.population_size,
            ncycles_per_iteration: self.ncycles_per_iteration,
            maxsize: limits.max_size as usize,
            maxdepth: limits.max_depth as usize,
            timeout_in_seconds: remaining.max(1e-3),
            progress: false,
            deterministic: true,
            operators,
            ..Default::default()
        };
        let mut engine = SearchEngine::<f64, PaperOps, 2>::new(dataset, options);
        let budget = self.cycles.min(engine.total_cycles());
        // One cycle at a time: a single task in flight, so the search uses one core and every
        // cycle sees the same state whatever the load.
        while engine.cycles_completed() < budget && engine.step(1) > 0 {}
        // A cycle the deadline interrupts ends early, so passing it marks the fit too.
        let timed_out = engine.cycles_completed() < budget || Instant::now() >= deadline;
        let candidates = engine
            .hall_of_fame()
            .pareto_front()
            .iter()
            .filter_map(|m| to_expr(&m.expr.nodes, &m.expr.consts))
            .collect();
        Search {
            candidates,
            timed_out,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_search_finds_a_line() {
        let t: Vec<f64> = (0..200).map(f64::from).collect();
        let y: Vec<f64> = t.iter().map(|v| 0.5 * v + 3.0).collect();
        let engine = PysrEngine {
            niterations: 3,
            populations: 2,
            population_size: 20,
            ncycles_per_iteration: 50,
            cycles: 6,
        };
        let limits = Limits {
            max_size: 20,
            max_depth: 7,
        };
        let deadline = Instant::now() + std::time::Duration::from_secs(60);
        let found = engine.search(&t, &y, &limits, Seed::root(3), deadline);
        assert!(!found.timed_out);
        assert!(!found.candidates.is_empty());
        let best = found
            .candidates
            .iter()
            .map(|e| {
                t.iter()
                    .zip(&y)
                    .map(|(tv, yv)| (e.eval(*tv) - yv).powi(2))
                    .sum::<f64>()
            })
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1e-6 * 200.0, "best sse {best}");
    }

    /// Runs `f` while two threads keep the cores busy (as a worker beside other jobs would).
    fn beside_cpu_hogs<T>(f: impl FnOnce() -> T) -> T {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let hogs: Vec<_> = (0..2)
            .map(|_| {
                let stop = std::sync::Arc::clone(&stop);
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                        x = std::hint::black_box(x.wrapping_mul(6_364_136_223_846_793_005) + 1);
                    }
                })
            })
            .collect();
        let out = f();
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        for h in hogs {
            h.join().expect("the hog thread ends");
        }
        out
    }

    #[test]
    fn the_budget_not_the_clock_ends_the_search() {
        let t: Vec<f64> = (0..500).map(f64::from).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|v| 0.3 * (0.02 * v).sin() + 1e-3 * v)
            .collect();
        let engine = PysrEngine {
            niterations: 2,
            populations: 3,
            population_size: 20,
            ncycles_per_iteration: 40,
            cycles: 5,
        };
        let limits = Limits {
            max_size: 20,
            max_depth: 7,
        };
        let far = || Instant::now() + std::time::Duration::from_secs(600);
        let alone = engine.search(&t, &y, &limits, Seed::root(8), far());
        assert!(!alone.timed_out);
        assert!(!alone.candidates.is_empty());
        let busy = beside_cpu_hogs(|| engine.search(&t, &y, &limits, Seed::root(8), far()));
        assert_eq!(alone, busy, "the load changed the search");
        // The clock is only a safety stop: a deadline already passed cuts the search short and
        // marks it.
        let cut = engine.search(&t, &y, &limits, Seed::root(8), Instant::now());
        assert!(cut.timed_out);
    }
}
