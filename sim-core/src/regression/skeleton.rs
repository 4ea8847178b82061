//! The `skeleton` engine (the seeds of the `fast` beam search): enumerate equation skeletons
//! that fit the size and depth limits (polynomials up to cubic, and polynomial trends plus sine,
//! exponential, logarithm and reciprocal terms), solve their linear coefficients by least
//! squares and their one or two nonlinear parameters (frequency, rate, shift) by variable
//! projection: a periodogram or a grid to start, then Brent's bounded minimisation. Time is
//! mapped to s = (t - t0) / T in [0, 1] inside (t0 the first time, T the span; the engines are
//! given the step index, see `regression::clock`), and the equations are built in t with the map
//! folded into the constants.

use std::time::Instant;

use rand::Rng;

use super::engine::{Engine, Limits, Search};
use super::expr::{Binary, Expr, Unary};
use super::lstsq;
use super::periodogram;
use crate::Seed;

/// Settings of the skeleton engine.
#[derive(Debug, Clone, PartialEq)]
pub struct SkeletonEngine {
    /// Points used to find the nonlinear parameters (the first and last always included); the
    /// linear coefficients are then solved on every point.
    pub subsample: usize,
    /// How many periodogram peaks to try as starting frequencies.
    pub peaks: usize,
    /// Highest frequency searched, in cycles over the whole series.
    pub max_cycles: usize,
    /// How many parameter sets to keep per skeleton as candidates.
    pub keep: usize,
    /// Of the tuned skeletons of each equation size, how many (lowest residual on the
    /// subsample first) are solved and scored on every point; the Pareto front keeps one
    /// equation per size, the second is a spare against the subsample's ranking error.
    pub confirm: usize,
}

impl Default for SkeletonEngine {
    fn default() -> Self {
        SkeletonEngine {
            subsample: 400,
            peaks: 4,
            max_cycles: 300,
            keep: 2,
            confirm: 2,
        }
    }
}

/// A nonlinear term of a skeleton with its parameter (in scaled time s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Term {
    /// `alpha*sin(w*s) + beta*cos(w*s)`, printed as `a*sin(w*t + p)`.
    Sin(f64),
    /// `a*exp(k*s)`.
    Exp(f64),
    /// `a*log(s + h)`, h > 0 (so it is finite at t = 0).
    Log(f64),
    /// `a/(s + h)`, h > 0.
    Recip(f64),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Sin,
    Exp,
    Log,
    Recip,
}

impl Kind {
    fn with(self, p: f64) -> Term {
        match self {
            Kind::Sin => Term::Sin(p),
            Kind::Exp => Term::Exp(p),
            Kind::Log => Term::Log(p),
            Kind::Recip => Term::Recip(p),
        }
    }
}

/// A skeleton: nonlinear terms plus a polynomial trend of `degree` (0 = a constant).
#[derive(Debug, Clone, PartialEq)]
struct Skeleton {
    kinds: Vec<Kind>,
    degree: usize,
}

/// Every skeleton considered, simplest first.
fn skeletons() -> Vec<Skeleton> {
    let mut out = Vec::new();
    for degree in 0..=3 {
        out.push(Skeleton {
            kinds: vec![],
            degree,
        });
    }
    for kind in [Kind::Sin, Kind::Exp, Kind::Log, Kind::Recip] {
        for degree in 0..=3 {
            out.push(Skeleton {
                kinds: vec![kind],
                degree,
            });
        }
    }
    for pair in [
        [Kind::Sin, Kind::Sin],
        [Kind::Sin, Kind::Exp],
        [Kind::Sin, Kind::Log],
        [Kind::Sin, Kind::Recip],
        [Kind::Exp, Kind::Exp],
        [Kind::Exp, Kind::Log],
    ] {
        for degree in 0..=2 {
            out.push(Skeleton {
                kinds: pair.to_vec(),
                degree,
            });
        }
    }
    out
}

/// The affine map s = (t - t0) / span onto [0, 1] that the engines search in: their starting
/// points and ranges are then the same whatever the unit (steps, seconds) or origin of t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Frame {
    /// The first (smallest) time.
    pub t0: f64,
    /// The span of the times (1 when they do not span an interval).
    pub span: f64,
}

impl Frame {
    /// The frame of the times `t`.
    pub(super) fn of(t: &[f64]) -> Frame {
        let lo = t.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = t.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() || !hi.is_finite() {
            return Frame { t0: 0.0, span: 1.0 };
        }
        let span = if hi > lo { hi - lo } else { 1.0 };
        Frame { t0: lo, span }
    }

    /// s of a time t.
    pub(super) fn s(&self, t: f64) -> f64 {
        (t - self.t0) / self.span
    }

    /// The coefficients in t of the polynomial whose coefficients in s are `coef` (constant
    /// first).
    pub(super) fn raw_polynomial(&self, coef: &[f64]) -> Vec<f64> {
        // sum_d c_d*((t - t0)/T)^d = sum_j t^j * sum_{d >= j} (c_d/T^d)*C(d, j)*(-t0)^(d - j)
        let scaled: Vec<f64> = (0..coef.len())
            .map(|d| coef[d] / self.span.powi(d as i32))
            .collect();
        (0..coef.len())
            .map(|j| {
                let mut v = scaled[j];
                let mut binomial = 1.0;
                for (d, &c) in scaled.iter().enumerate().skip(j + 1) {
                    binomial = binomial * d as f64 / (d - j) as f64;
                    v += c * binomial * (-self.t0).powi((d - j) as i32);
                }
                v
            })
            .collect()
    }
}

/// Scaled points: s in [0, 1], the values, and the trend's columns (powers 0 to 3 of s).
struct Points {
    s: Vec<f64>,
    y: Vec<f64>,
    powers: Vec<Vec<f64>>,
}

impl Points {
    fn new(s: Vec<f64>, y: Vec<f64>) -> Points {
        let powers = (0..=3)
            .map(|d| s.iter().map(|v| v.powi(d)).collect())
            .collect();
        Points { s, y, powers }
    }
}

/// Appends the columns of one term on `s`.
fn term_columns(s: &[f64], term: Term, cols: &mut Vec<Vec<f64>>) {
    match term {
        Term::Sin(w) => {
            cols.push(s.iter().map(|v| (w * v).sin()).collect());
            cols.push(s.iter().map(|v| (w * v).cos()).collect());
        }
        Term::Exp(k) => cols.push(s.iter().map(|v| (k * v).exp()).collect()),
        Term::Log(h) => cols.push(s.iter().map(|v| (v + h).ln()).collect()),
        Term::Recip(h) => cols.push(s.iter().map(|v| 1.0 / (v + h)).collect()),
    }
}

fn columns(s: &[f64], terms: &[Term], degree: usize) -> Vec<Vec<f64>> {
    let mut cols = Vec::with_capacity(2 * terms.len() + degree + 1);
    for term in terms {
        term_columns(s, *term, &mut cols);
    }
    for d in 0..=degree {
        cols.push(s.iter().map(|v| v.powi(d as i32)).collect());
    }
    cols
}

/// The columns of the terms and the trend on `p`, in coefficient order.
fn point_columns(p: &Points, terms: &[Term], degree: usize) -> Vec<Vec<f64>> {
    let mut cols = Vec::with_capacity(2 * terms.len() + degree + 1);
    for term in terms {
        term_columns(&p.s, *term, &mut cols);
    }
    cols.extend(p.powers[..=degree].iter().cloned());
    cols
}

fn fit(p: &Points, terms: &[Term], degree: usize) -> Option<(Vec<f64>, f64)> {
    lstsq::solve(&point_columns(p, terms, degree), &p.y)
}

fn sse(p: &Points, terms: &[Term], degree: usize) -> f64 {
    fit(p, terms, degree).map_or(f64::INFINITY, |(_, e)| e)
}

/// The columns of fixed terms, one more term being tuned, and a trend on a set of points, with
/// their Gram matrix: trying a parameter of the tuned term recomputes only its own columns and
/// their dot products (the same numbers as a fresh fit).
struct Basis<'p> {
    p: &'p Points,
    /// Fixed terms' columns, the tuned term's, the trend's.
    cols: Vec<Vec<f64>>,
    /// Where the tuned term's columns are.
    slot: std::ops::Range<usize>,
    gram: lstsq::Gram,
}

impl<'p> Basis<'p> {
    fn new(p: &'p Points, fixed: &[Term], kind: Kind, degree: usize) -> Basis<'p> {
        let mut terms = fixed.to_vec();
        terms.push(kind.with(1.0));
        let cols = point_columns(p, &terms, degree);
        let start: usize = fixed
            .iter()
            .map(|t| if matches!(t, Term::Sin(_)) { 2 } else { 1 })
            .sum();
        let width = if kind == Kind::Sin { 2 } else { 1 };
        let gram = lstsq::Gram::new(&cols, &p.y);
        Basis {
            p,
            cols,
            slot: start..start + width,
            gram,
        }
    }

    /// Residual sum of squares with the tuned term at parameter `x` (infinite if not finite).
    fn sse(&mut self, x: f64, kind: Kind) -> f64 {
        let mut fresh = Vec::with_capacity(2);
        term_columns(&self.p.s, kind.with(x), &mut fresh);
        for (i, col) in self.slot.clone().zip(fresh) {
            self.cols[i] = col;
        }
        self.gram.update(&self.cols, &self.p.y, self.slot.clone());
        lstsq::solve_gram(&self.cols, &self.p.y, &self.gram).map_or(f64::INFINITY, |(_, e)| e)
    }
}

/// The equation in raw t for the given skeleton and linear coefficients (in the order of
/// [`columns`]), with s = `frame.s(t)` folded into the constants.
fn build(terms: &[Term], degree: usize, coef: &[f64], frame: Frame) -> Expr {
    let Frame { t0, span: tscale } = frame;
    let mut i = 0;
    let mut poly_shift = 0.0;
    let mut sum: Option<Expr> = None;
    for term in terms {
        let e = match *term {
            Term::Sin(w) => {
                let (alpha, beta) = (coef[i], coef[i + 1]);
                i += 2;
                let a = alpha.hypot(beta);
                // sin(w*s + p) = sin((w/T)*t + p - w*t0/T)
                let phase = beta.atan2(alpha) - w * t0 / tscale;
                let arg = Expr::plus(Expr::times(Expr::c(w / tscale), Expr::T), Expr::c(phase));
                Expr::times(Expr::c(a), Expr::un(Unary::Sin, arg))
            }
            Term::Exp(k) => {
                // a*exp(k*s) = (a*exp(-k*t0/T))*exp((k/T)*t)
                let a = coef[i] * (-k * t0 / tscale).exp();
                i += 1;
                Expr::times(
                    Expr::c(a),
                    Expr::un(Unary::Exp, Expr::times(Expr::c(k / tscale), Expr::T)),
                )
            }
            Term::Log(h) => {
                // a*log(s + h) = a*log(t + h*T - t0) - a*log(T)
                let a = coef[i];
                i += 1;
                poly_shift -= a * tscale.ln();
                Expr::times(
                    Expr::c(a),
                    Expr::un(Unary::Log, Expr::plus(Expr::T, Expr::c(h * tscale - t0))),
                )
            }
            Term::Recip(h) => {
                // a/(s + h) = (a*T)/(t + h*T - t0)
                let a = coef[i];
                i += 1;
                Expr::bin(
                    Binary::Div,
                    Expr::c(a * tscale),
                    Expr::plus(Expr::T, Expr::c(h * tscale - t0)),
                )
            }
        };
        sum = Some(match sum {
            None => e,
            Some(prev) => Expr::plus(prev, e),
        });
    }
    let raw = frame.raw_polynomial(&coef[i..=i + degree]);
    // Horner: t*(t*(b3*t + b2) + b1) + b0
    let mut poly: Option<Expr> = None;
    for d in (1..=degree).rev() {
        poly = Some(match poly {
            None => Expr::times(Expr::c(raw[d]), Expr::T),
            Some(inner) => Expr::times(Expr::T, Expr::plus(inner, Expr::c(raw[d]))),
        });
    }
    let b0 = raw[0] + poly_shift;
    let poly = match poly {
        None => Expr::c(b0),
        Some(p) => Expr::plus(p, Expr::c(b0)),
    };
    match sum {
        None => poly,
        Some(s) => Expr::plus(s, poly),
    }
}

/// Minimises `f` on `[lo, hi]` by Brent's bounded method (golden-section steps and parabolic
/// interpolation, as scipy's `fminbound`), to the precision `iters` golden-section steps would
/// reach (a bracket of 0.618^iters of the interval) and with no more evaluations than they
/// would make (`iters + 2`). Returns the best point and its value.
fn brent(f: &mut dyn FnMut(f64) -> f64, lo: f64, hi: f64, iters: usize) -> (f64, f64) {
    let golden_mean = 0.5 * (3.0 - 5f64.sqrt());
    let sqrt_eps = f64::EPSILON.sqrt();
    let xtol = (hi - lo).abs() * (1.0 - golden_mean).powi(iters as i32);
    let (mut a, mut b) = (lo, hi);
    let mut xf = a + golden_mean * (b - a);
    let (mut nfc, mut fulc) = (xf, xf);
    let (mut rat, mut e) = (0.0f64, 0.0f64);
    let mut fx = f(xf);
    let (mut ffulc, mut fnfc) = (fx, fx);
    let mut evals = 1;
    let mut xm = 0.5 * (a + b);
    let mut tol1 = sqrt_eps * xf.abs() + xtol / 3.0;
    let mut tol2 = 2.0 * tol1;
    while (xf - xm).abs() > tol2 - 0.5 * (b - a) && evals < iters + 2 {
        let mut golden = true;
        if e.abs() > tol1 {
            // A parabola through the three best points.
            let r = (xf - nfc) * (fx - ffulc);
            let q = (xf - fulc) * (fx - fnfc);
            let mut p = (xf - fulc) * q - (xf - nfc) * r;
            let mut q = 2.0 * (q - r);
            if q > 0.0 {
                p = -p;
            }
            q = q.abs();
            let r = e;
            e = rat;
            if p.abs() < (0.5 * q * r).abs() && p > q * (a - xf) && p < q * (b - xf) {
                golden = false;
                rat = p / q;
                let x = xf + rat;
                if x - a < tol2 || b - x < tol2 {
                    rat = if xm >= xf { tol1 } else { -tol1 };
                }
            }
        }
        if golden {
            e = if xf >= xm { a - xf } else { b - xf };
            rat = golden_mean * e;
        }
        let x = xf + if rat >= 0.0 { 1.0 } else { -1.0 } * rat.abs().max(tol1);
        let fu = f(x);
        evals += 1;
        if fu <= fx {
            if x >= xf {
                a = xf;
            } else {
                b = xf;
            }
            (fulc, ffulc) = (nfc, fnfc);
            (nfc, fnfc) = (xf, fx);
            (xf, fx) = (x, fu);
        } else {
            if x < xf {
                a = x;
            } else {
                b = x;
            }
            if fu <= fnfc || nfc == xf {
                (fulc, ffulc) = (nfc, fnfc);
                (nfc, fnfc) = (x, fu);
            } else if fu <= ffulc || fulc == xf || fulc == nfc {
                (fulc, ffulc) = (x, fu);
            }
        }
        xm = 0.5 * (a + b);
        tol1 = sqrt_eps * xf.abs() + xtol / 3.0;
        tol2 = 2.0 * tol1;
    }
    (xf, fx)
}

/// Rates of exponential terms (per span of the series).
const EXP_GRID: [f64; 24] = [
    -320.0, -80.0, -40.0, -20.0, -12.0, -8.0, -5.0, -3.0, -2.0, -1.0, -0.5, -0.25, 0.25, 0.5, 1.0,
    2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 40.0, 80.0, 320.0,
];

/// Shifts for log and reciprocal terms, log-spaced from 1e-4 to 10 (in units of the span).
fn shift_grid() -> Vec<f64> {
    (0..=15)
        .map(|i| 10f64.powf(-4.0 + i as f64 / 3.0))
        .collect()
}

impl SkeletonEngine {
    /// Starting frequencies: the highest peaks of the periodogram of `r` on the points `s`.
    pub(super) fn peaks(&self, s: &[f64], r: &[f64], n_full: usize) -> Vec<f64> {
        periodogram::peaks(s, r, self.max_cycles, n_full, self.peaks)
    }

    /// Best parameter for one nonlinear term of `kind`, the other terms fixed: a list of
    /// `(parameter, sse)` after refinement, best first.
    fn tune(
        &self,
        p: &Points,
        fixed: &[Term],
        kind: Kind,
        degree: usize,
        n_full: usize,
    ) -> Vec<(f64, f64)> {
        let mut basis = Basis::new(p, fixed, kind, degree);
        let mut eval = |x: f64| basis.sse(x, kind);
        let mut out: Vec<(f64, f64)> = Vec::new();
        match kind {
            Kind::Sin => {
                let resid = match fit(p, fixed, degree) {
                    Some((coef, _)) => {
                        let cols = point_columns(p, fixed, degree);
                        let mut r = p.y.clone();
                        for (c, col) in coef.iter().zip(&cols) {
                            for (rv, cv) in r.iter_mut().zip(col) {
                                *rv -= c * cv;
                            }
                        }
                        r
                    }
                    None => p.y.clone(),
                };
                let dw = 2.0 * std::f64::consts::PI / 4.0;
                for w in self.peaks(&p.s, &resid, n_full) {
                    out.push(brent(&mut eval, (w - dw).max(0.05), w + dw, 22));
                }
            }
            Kind::Exp | Kind::Log | Kind::Recip => {
                let (grid, logspace) = match kind {
                    Kind::Exp => (EXP_GRID.to_vec(), false),
                    _ => (shift_grid(), true),
                };
                let vals: Vec<f64> = grid.iter().map(|&x| eval(x)).collect();
                let mut order: Vec<usize> = (0..grid.len()).collect();
                order.sort_by(|&a, &b| vals[a].total_cmp(&vals[b]).then(a.cmp(&b)));
                for &i in order.iter().take(self.keep) {
                    let lo = grid[i.saturating_sub(1)];
                    let hi = grid[(i + 1).min(grid.len() - 1)];
                    let found = if logspace {
                        let mut f = |u: f64| eval(u.exp());
                        let (u, e) = brent(&mut f, lo.ln(), hi.ln(), 18);
                        (u.exp(), e)
                    } else {
                        brent(&mut eval, lo, hi, 18)
                    };
                    out.push(if found.1 <= vals[i] {
                        found
                    } else {
                        (grid[i], vals[i])
                    });
                }
            }
        }
        out.sort_by(|a, b| a.1.total_cmp(&b.1));
        out
    }

    /// Parameter sets (best first) for a skeleton, found on the subsample. `singles` caches the
    /// tuning of one term alone per (kind, degree), shared by the skeletons that start from it.
    fn parameters(
        &self,
        p: &Points,
        sk: &Skeleton,
        n_full: usize,
        singles: &mut Vec<Tuned>,
    ) -> Vec<Vec<Term>> {
        let mut single = |k: Kind| -> Vec<(f64, f64)> {
            if let Some((_, v)) = singles.iter().find(|(key, _)| *key == (k, sk.degree)) {
                return v.clone();
            }
            let v = self.tune(p, &[], k, sk.degree, n_full);
            singles.push(((k, sk.degree), v.clone()));
            v
        };
        match sk.kinds.as_slice() {
            [] => vec![vec![]],
            [k] => single(*k)
                .into_iter()
                .take(self.keep)
                .map(|(x, _)| vec![k.with(x)])
                .collect(),
            [k1, k2] => {
                let mut out = Vec::new();
                for (x1, _) in single(*k1).into_iter().take(1) {
                    let first = k1.with(x1);
                    let Some(&(x2, _)) = self.tune(p, &[first], *k2, sk.degree, n_full).first()
                    else {
                        continue;
                    };
                    let second = k2.with(x2);
                    // One pass of refining the first term with the second fixed.
                    let refined = self
                        .tune(p, &[second], *k1, sk.degree, n_full)
                        .first()
                        .map(|&(x, _)| k1.with(x));
                    let joint = [first, second];
                    let mut best = joint.to_vec();
                    if let Some(r) = refined {
                        let alt = [second, r];
                        if sse(p, &alt, sk.degree) < sse(p, &joint, sk.degree) {
                            best = vec![r, second];
                        }
                    }
                    out.push(best);
                }
                out
            }
            _ => vec![],
        }
    }
}

/// R^2 on every point of the least-squares polynomial of `degree` in t (the baseline the engine
/// must at least match: a cubic fits within the paper's size limit).
pub fn polynomial_r2(t: &[f64], y: &[f64], degree: usize) -> f64 {
    let frame = Frame::of(t);
    let s: Vec<f64> = t.iter().map(|v| frame.s(*v)).collect();
    let cols = columns(&s, &[], degree);
    match lstsq::solve(&cols, y) {
        Some((coef, _)) => {
            let pred: Vec<f64> = (0..y.len())
                .map(|r| coef.iter().zip(&cols).map(|(c, col)| c * col[r]).sum())
                .collect();
            crate::fitness::r2(y, &pred)
        }
        None => f64::NEG_INFINITY,
    }
}

/// A cached tuning: (kind, trend degree) and the `(parameter, sse)` found, best first.
type Tuned = ((Kind, usize), Vec<(f64, f64)>);

/// Random jittered subsample of `0..n`: one index per stratum, always with the first and last.
pub(super) fn subsample(n: usize, m: usize, seed: Seed) -> Vec<usize> {
    if m >= n || n < 3 {
        return (0..n).collect();
    }
    let mut rng = seed.rng();
    let inner = m.saturating_sub(2).max(1);
    let mut idx = vec![0];
    let span = (n - 2) as f64;
    for k in 0..inner {
        let lo = 1 + (k as f64 * span / inner as f64) as usize;
        let hi = (1 + ((k + 1) as f64 * span / inner as f64) as usize).clamp(lo + 1, n - 1);
        idx.push(rng.random_range(lo..hi));
    }
    idx.push(n - 1);
    idx.dedup();
    idx
}

/// A tuned skeleton tried on the subsample: its terms, trend degree, equation size and residual
/// sum of squares there.
type Tried = (Vec<Term>, usize, u32, f64);

/// Which tried skeletons are solved and scored on every point: the polynomials, and of each
/// equation size the `per_size` lowest residuals on the subsample (earlier first on ties).
fn confirmed(tried: &[Tried], per_size: usize) -> Vec<bool> {
    let mut order: Vec<usize> = (0..tried.len()).collect();
    order.sort_by(|&a, &b| {
        (tried[a].2, tried[a].3)
            .partial_cmp(&(tried[b].2, tried[b].3))
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.cmp(&b))
    });
    let mut keep = vec![false; tried.len()];
    let mut run = (u32::MAX, 0);
    for i in order {
        let size = tried[i].2;
        run = if run.0 == size {
            (size, run.1 + 1)
        } else {
            (size, 1)
        };
        keep[i] = run.1 <= per_size || tried[i].0.is_empty();
    }
    keep
}

/// A tuned skeleton: its nonlinear terms (parameters in scaled time s = t / T) and trend degree.
pub(super) type Tuning = (Vec<Term>, usize);

impl SkeletonEngine {
    /// The skeleton search, also returning every tuned skeleton (the seeds of the beam search).
    pub(super) fn run(
        &self,
        t: &[f64],
        y: &[f64],
        limits: &Limits,
        seed: Seed,
        deadline: Instant,
    ) -> (Search, Vec<Tuning>) {
        let n = t.len();
        let frame = Frame::of(t);
        let full = Points::new(t.iter().map(|v| frame.s(*v)).collect(), y.to_vec());
        let idx = subsample(n, self.subsample, seed.label("subsample"));
        let sub = Points::new(
            idx.iter().map(|&i| full.s[i]).collect(),
            idx.iter().map(|&i| full.y[i]).collect(),
        );
        let mut candidates = Vec::new();
        let mut timed_out = false;
        let mut singles = Vec::new();
        let mut tunings = Vec::new();
        let mut tuned: Vec<Tried> = Vec::new();
        for sk in skeletons() {
            if Instant::now() >= deadline {
                timed_out = true;
                break;
            }
            // Skip skeletons whose shape breaks the limits (checked on a placeholder build).
            let placeholder: Vec<Term> = sk.kinds.iter().map(|k| k.with(1.0)).collect();
            let ncoef = columns(&[0.5], &placeholder, sk.degree).len();
            let shape = build(&placeholder, sk.degree, &vec![1.0; ncoef], frame);
            if !limits.admits(&shape) {
                continue;
            }
            // A nonlinear term needs room: at least a few points per linear coefficient.
            if sub.s.len() < 3 * ncoef {
                continue;
            }
            for terms in self.parameters(&sub, &sk, n, &mut singles) {
                let e = sse(&sub, &terms, sk.degree);
                if e.is_finite() {
                    tuned.push((terms, sk.degree, shape.size(), e));
                }
            }
        }
        let confirm = confirmed(&tuned, self.confirm);
        for ((terms, degree, _, _), keep) in tuned.into_iter().zip(confirm) {
            if keep && let Some((coef, _)) = fit(&full, &terms, degree) {
                candidates.push(build(&terms, degree, &coef, frame));
            }
            tunings.push((terms, degree));
        }
        (
            Search {
                candidates,
                timed_out,
            },
            tunings,
        )
    }
}

impl Engine for SkeletonEngine {
    fn search(
        &self,
        t: &[f64],
        y: &[f64],
        limits: &Limits,
        seed: Seed,
        deadline: Instant,
    ) -> Search {
        self.run(t, y, limits, seed, deadline).0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subsample_keeps_ends_and_is_seeded() {
        let a = subsample(10_000, 1000, Seed::root(1));
        assert_eq!(a[0], 0);
        assert_eq!(*a.last().unwrap(), 9_999);
        assert!(a.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(a, subsample(10_000, 1000, Seed::root(1)));
        assert_ne!(a, subsample(10_000, 1000, Seed::root(2)));
        // Not a regular stride.
        let gaps: Vec<usize> = a.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(gaps.iter().any(|g| *g != gaps[0]));
    }

    #[test]
    fn built_equation_matches_scaled_model() {
        let frame = Frame {
            t0: 0.0,
            span: 9999.0,
        };
        let terms = [Term::Sin(7.0), Term::Log(0.01)];
        let coef = [0.3, -0.2, 1.5, 2.0, -1.0, 0.25];
        let e = build(&terms, 2, &coef, frame);
        for t in [0.0, 1.0, 500.0, 9999.0] {
            let s: f64 = frame.s(t);
            let want = 0.3 * (7.0 * s).sin() - 0.2 * (7.0 * s).cos() + 1.5 * (s + 0.01).ln() + 2.0
                - s
                + 0.25 * s * s;
            assert!(
                (e.eval(t) - want).abs() < 1e-9,
                "{t}: {} vs {want}",
                e.eval(t)
            );
        }
    }

    #[test]
    fn built_equation_folds_a_shifted_frame() {
        let frame = Frame {
            t0: 1000.0,
            span: 9999.0,
        };
        let terms = [Term::Sin(7.0), Term::Exp(-2.0), Term::Recip(0.3)];
        let coef = [0.3, -0.2, 1.5, 0.7, 2.0, -1.0, 0.25, 0.125];
        let e = build(&terms, 3, &coef, frame);
        for t in [1000.0, 1001.0, 5000.0, 10_999.0] {
            let s: f64 = frame.s(t);
            let want = 0.3 * (7.0 * s).sin() - 0.2 * (7.0 * s).cos()
                + 1.5 * (-2.0 * s).exp()
                + 0.7 / (s + 0.3)
                + 2.0
                - s
                + 0.25 * s * s
                + 0.125 * s * s * s;
            assert!(
                (e.eval(t) - want).abs() < 1e-9,
                "{t}: {} vs {want}",
                e.eval(t)
            );
        }
    }
}
