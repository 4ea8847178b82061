//! The `fast` engine: a beam search over expression trees of the paper's operators, seeded with
//! the skeleton engine's tuned equations.
//!
//! A model is a sum of terms plus a polynomial trend. Each term is a tree over `t` and constants
//! (`c*g(t)`, or a wave `a*f(t)*sin(g(t) + p)`); its coefficient (`c`, or the wave's amplitude and
//! phase through the sine and cosine columns) and the trend's coefficients are linear and solved
//! by least squares; every other constant is nonlinear and found by variable projection
//! (Levenberg-Marquardt on the least-squares residual). Mutations add, remove and edit terms
//! (grow a leaf into an operator, swap or drop an operator, wrap a subtree), so every operator of
//! the set can appear. Each generation keeps the lowest-loss models, at most two per complexity,
//! and every complexity's best model becomes a candidate.

use std::cell::OnceCell;
use std::collections::{BTreeMap, HashSet};
use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::engine::{Engine, Limits, Search};
use super::expr::{Binary, Expr, Unary};
use super::lstsq;
use super::skeleton::{self, Frame, SkeletonEngine};
use crate::Seed;

/// Settings of the beam search.
#[derive(Debug, Clone, PartialEq)]
pub struct BeamEngine {
    /// The seeding engine (its candidates are kept too).
    pub skeleton: SkeletonEngine,
    /// Models kept per generation.
    pub width: usize,
    /// Generations of mutation.
    pub generations: usize,
    /// Children per kept model and generation.
    pub children: usize,
    /// Levenberg-Marquardt iterations per child.
    pub iterations: usize,
    /// Most terms besides the polynomial trend.
    pub max_terms: usize,
    /// Points the nonlinear constants are fitted on (the linear ones use every point).
    pub subsample: usize,
}

impl Default for BeamEngine {
    fn default() -> Self {
        BeamEngine {
            skeleton: SkeletonEngine::default(),
            width: 6,
            generations: 6,
            children: 4,
            iterations: 8,
            max_terms: 3,
            subsample: 400,
        }
    }
}

/// One term of a model, before its linear coefficients are known.
#[derive(Debug, Clone, PartialEq)]
enum Term {
    /// `c*g(t)` (written `c/x` when `g = 1/x`).
    Plain(Expr),
    /// `a*f(t)*sin(g(t) + p)` (no `f` when `factor` is `None`): `a` and `p` come from the
    /// least-squares coefficients of `f*sin(g)` and `f*cos(g)`.
    Wave { factor: Option<Expr>, arg: Expr },
}

impl Term {
    /// The nonlinear constants (the numerator of `1/x` is linear: it is left out).
    fn params(&self) -> Vec<f64> {
        match self {
            Term::Plain(Expr::Binary(Binary::Div, n, d)) if matches!(**n, Expr::Const(_)) => {
                d.constants()
            }
            Term::Plain(g) => g.constants(),
            Term::Wave { factor, arg } => {
                let mut p = factor.as_ref().map_or_else(Vec::new, Expr::constants);
                p.extend(arg.constants());
                p
            }
        }
    }

    fn with_params(&self, p: &[f64]) -> Term {
        match self {
            Term::Plain(Expr::Binary(Binary::Div, n, d)) if matches!(**n, Expr::Const(_)) => {
                Term::Plain(Expr::bin(Binary::Div, (**n).clone(), d.with_constants(p)))
            }
            Term::Plain(g) => Term::Plain(g.with_constants(p)),
            Term::Wave { factor, arg } => {
                let k = factor.as_ref().map_or(0, |f| f.constants().len());
                Term::Wave {
                    factor: factor.as_ref().map(|f| f.with_constants(&p[..k])),
                    arg: arg.with_constants(&p[k..]),
                }
            }
        }
    }

    fn n_columns(&self) -> usize {
        match self {
            Term::Plain(_) => 1,
            Term::Wave { .. } => 2,
        }
    }

    fn columns(&self, t: &[f64], out: &mut Vec<Vec<f64>>) {
        match self {
            Term::Plain(g) => out.push(g.eval_all(t)),
            Term::Wave { factor, arg } => {
                let a = arg.eval_all(t);
                let f = factor.as_ref().map(|f| f.eval_all(t));
                let mut s: Vec<f64> = a.iter().map(|v| v.sin()).collect();
                let mut c: Vec<f64> = a.iter().map(|v| v.cos()).collect();
                if let Some(f) = f {
                    s.iter_mut().zip(&f).for_each(|(x, m)| *x *= m);
                    c.iter_mut().zip(&f).for_each(|(x, m)| *x *= m);
                }
                out.push(s);
                out.push(c);
            }
        }
    }

    /// The term with its coefficients as an addend: the tree with a non-negative leading
    /// constant, and whether it is subtracted.
    fn addend(&self, coef: &[f64]) -> (Expr, bool) {
        match self {
            Term::Plain(Expr::Binary(Binary::Div, n, d)) if matches!(**n, Expr::Const(_)) => {
                let k = match **n {
                    Expr::Const(k) => k,
                    _ => 1.0,
                };
                let c = coef[0] * k;
                (
                    Expr::bin(Binary::Div, Expr::c(c.abs()), (**d).clone()),
                    c < 0.0,
                )
            }
            Term::Plain(g) => (
                Expr::times(Expr::c(coef[0].abs()), g.clone()),
                coef[0] < 0.0,
            ),
            Term::Wave { factor, arg } => {
                let (alpha, beta) = (coef[0], coef[1]);
                let a = alpha.hypot(beta);
                let phase = beta.atan2(alpha);
                let wave = Expr::un(Unary::Sin, Expr::plus(arg.clone(), Expr::c(phase)));
                let lead = match factor {
                    None => Expr::c(a),
                    Some(f) => Expr::times(Expr::c(a), f.clone()),
                };
                (Expr::times(lead, wave), false)
            }
        }
    }

    fn key(&self) -> String {
        match self {
            Term::Plain(g) => g.shape_key(),
            Term::Wave { factor, arg } => format!(
                "wave[{}]({})",
                factor.as_ref().map_or_else(String::new, Expr::shape_key),
                arg.shape_key()
            ),
        }
    }
}

/// A sum of terms and a polynomial trend of `degree` (0 = a constant).
#[derive(Debug, Clone, PartialEq)]
struct Model {
    terms: Vec<Term>,
    degree: usize,
}

impl Model {
    fn n_columns(&self) -> usize {
        self.terms.iter().map(Term::n_columns).sum::<usize>() + self.degree + 1
    }

    /// Each term's columns on the times `t` (the trend's come from [`Points`]).
    fn term_columns(&self, t: &[f64]) -> Vec<Vec<Vec<f64>>> {
        self.terms
            .iter()
            .map(|term| {
                let mut out = Vec::with_capacity(term.n_columns());
                term.columns(t, &mut out);
                out
            })
            .collect()
    }

    /// Every column on `pts`, in the order of the coefficients: the terms', then the trend's.
    #[cfg(test)]
    fn columns(&self, pts: &Points<'_>) -> Vec<Vec<f64>> {
        let terms = self.term_columns(pts.t);
        assemble(&terms, pts, self.degree)
            .into_iter()
            .map(<[f64]>::to_vec)
            .collect()
    }

    fn params(&self) -> Vec<f64> {
        self.terms.iter().flat_map(Term::params).collect()
    }

    fn with_params(&self, p: &[f64]) -> Model {
        let mut at = 0;
        let terms = self
            .terms
            .iter()
            .map(|term| {
                let k = term.params().len();
                let out = term.with_params(&p[at..at + k]);
                at += k;
                out
            })
            .collect();
        Model {
            terms,
            degree: self.degree,
        }
    }

    /// The equation in t for the linear coefficients `coef` (in the order of the columns; the
    /// trend's in powers of `frame`'s s, folded into powers of t).
    fn build(&self, coef: &[f64], frame: Frame) -> Expr {
        let mut items: Vec<(Expr, bool)> = Vec::new();
        let mut at = 0;
        for term in &self.terms {
            let k = term.n_columns();
            items.push(term.addend(&coef[at..at + k]));
            at += k;
        }
        let poly = frame.raw_polynomial(&coef[at..]);
        if self.degree >= 1 {
            // Horner: t*(t*(b3*t + b2) + b1)
            let mut inner = Expr::times(Expr::c(poly[self.degree]), Expr::T);
            for d in (1..self.degree).rev() {
                inner = Expr::times(Expr::T, Expr::plus(inner, Expr::c(poly[d])));
            }
            items.push((inner, false));
        }
        items.push((Expr::c(poly[0].abs()), poly[0] < 0.0));
        if items.iter().all(|(_, neg)| *neg) {
            // Nothing to subtract from: the first addend keeps its negative constant.
            let (e, _) = items[0].clone();
            items[0] = (negate_lead(&e), false);
        }
        combine(items)
    }

    fn key(&self) -> String {
        let mut keys: Vec<String> = self.terms.iter().map(Term::key).collect();
        keys.sort();
        format!("{}|{}", keys.join(";"), self.degree)
    }

    /// The equation's shape with placeholder coefficients (for the size and depth limits).
    fn shape(&self) -> Expr {
        let unit = Frame { t0: 0.0, span: 1.0 };
        self.build(&vec![1.0; self.n_columns()], unit)
    }
}

/// The tree with its leading constant negated (the constant itself, or the leftmost factor of a
/// product or quotient).
fn negate_lead(e: &Expr) -> Expr {
    match e {
        Expr::Const(c) => Expr::c(-c),
        Expr::Binary(op @ (Binary::Mul | Binary::Div), a, b) => {
            Expr::bin(*op, negate_lead(a), (**b).clone())
        }
        other => other.clone(),
    }
}

/// Joins signed addends into one sum of least depth: repeatedly the two shallowest (earliest on
/// ties), `a + b`, `a - b` or `b - a` by their signs. At least one addend must be positive for
/// the result to be positive, which [`Model::build`] ensures.
fn combine(mut items: Vec<(Expr, bool)>) -> Expr {
    while items.len() > 1 {
        let mut order: Vec<usize> = (0..items.len()).collect();
        order.sort_by_key(|&i| (items[i].0.depth(), i));
        let (i, j) = (order[0].min(order[1]), order[0].max(order[1]));
        let (b, nb) = items.remove(j);
        let (a, na) = items[i].clone();
        items[i] = match (na, nb) {
            (false, false) => (Expr::plus(a, b), false),
            (true, true) => (Expr::plus(a, b), true),
            (false, true) => (Expr::bin(Binary::Sub, a, b), false),
            (true, false) => (Expr::bin(Binary::Sub, b, a), false),
        };
    }
    items.pop().map_or(Expr::c(0.0), |(e, _)| e)
}

/// The largest degree of a model's polynomial trend.
const MAX_DEGREE: usize = 3;

/// Points a model is fitted on: times, values, and the trend's columns, computed once: the
/// powers 0 to [`MAX_DEGREE`] of s = (t - t0) / T, so the trend's least squares are as well
/// conditioned whatever the unit and origin of t (powers of a shifted t are nearly collinear).
struct Points<'a> {
    t: &'a [f64],
    y: &'a [f64],
    powers: Vec<Vec<f64>>,
}

impl<'a> Points<'a> {
    fn new(t: &'a [f64], y: &'a [f64], frame: Frame) -> Self {
        let s: Vec<f64> = t.iter().map(|v| frame.s(*v)).collect();
        let powers = (0..=MAX_DEGREE)
            .map(|d| s.iter().map(|v| v.powi(d as i32)).collect())
            .collect();
        Points { t, y, powers }
    }
}

/// The columns of a model in coefficient order: each term's, then the trend's powers.
fn assemble<'b>(terms: &'b [Vec<Vec<f64>>], pts: &'b Points<'_>, degree: usize) -> Vec<&'b [f64]> {
    terms
        .iter()
        .flatten()
        .chain(&pts.powers[..=degree])
        .map(Vec::as_slice)
        .collect()
}

/// A model's least-squares fit on a point set, with what a projection of the same model with one
/// term changed can reuse: the terms' columns and the Gram matrix.
struct Projection {
    terms: Vec<Vec<Vec<f64>>>,
    gram: lstsq::Gram,
    coef: Vec<f64>,
    sse: f64,
    residual: Vec<f64>,
}

impl Projection {
    /// Least-squares coefficients and residuals of `model` on `pts`, or `None` if not finite.
    fn new(model: &Model, pts: &Points<'_>) -> Option<Projection> {
        let terms = model.term_columns(pts.t);
        let cols = assemble(&terms, pts, model.degree);
        let gram = lstsq::Gram::new(&cols, pts.y);
        let (coef, sse, residual) = fitted(&cols, pts.y, &gram)?;
        Some(Projection {
            terms,
            gram,
            coef,
            sse,
            residual,
        })
    }

    /// The residual with term `k` replaced by `term` (the other columns and their dot products
    /// reused), or `None` if not finite.
    fn residual_with(
        &self,
        k: usize,
        term: &Term,
        pts: &Points<'_>,
        degree: usize,
    ) -> Option<Vec<f64>> {
        let mut terms = self.terms.clone();
        terms[k].clear();
        term.columns(pts.t, &mut terms[k]);
        let cols = assemble(&terms, pts, degree);
        let first: usize = self.terms[..k].iter().map(Vec::len).sum();
        let mut gram = self.gram.clone();
        gram.update(&cols, pts.y, first..first + terms[k].len());
        fitted(&cols, pts.y, &gram).map(|(_, _, r)| r)
    }
}

/// Least-squares coefficients, residual sum of squares and residuals.
fn fitted(cols: &[&[f64]], y: &[f64], gram: &lstsq::Gram) -> Option<(Vec<f64>, f64, Vec<f64>)> {
    let coef = lstsq::coefficients(gram)?;
    let r = lstsq::residual(cols, y, &coef);
    let sse = lstsq::dot(&r, &r);
    sse.is_finite().then_some((coef, sse, r))
}

/// Least-squares coefficients and residuals of `model` on `pts`.
fn project(model: &Model, pts: &Points<'_>) -> Option<(Vec<f64>, f64, Vec<f64>)> {
    Projection::new(model, pts).map(|p| (p.coef, p.sse, p.residual))
}

/// Variable projection: Levenberg-Marquardt (Marquardt's scaling, forward-difference Jacobian)
/// on the nonlinear constants of `model`, the linear ones solved at every step. Returns the
/// refined model and its residual sum of squares, or `None` if it is nowhere finite.
fn refine(model: &Model, pts: &Points<'_>, iterations: usize) -> Option<(Model, f64)> {
    let mut base = Projection::new(model, pts)?;
    let mut theta = model.params();
    let n = theta.len();
    if n == 0 {
        return Some((model.clone(), base.sse));
    }
    // The term each parameter belongs to: a derivative recomputes only that term's columns.
    let owner: Vec<usize> = model
        .terms
        .iter()
        .enumerate()
        .flat_map(|(k, term)| std::iter::repeat_n(k, term.params().len()))
        .collect();
    let mut lambda = 1e-3;
    for _ in 0..iterations {
        // The Jacobian's columns; J'J and J'r as dot products, in a fixed order.
        let mut jac = vec![vec![0.0; pts.y.len()]; n];
        for j in 0..n {
            // A step relative to the constant, so the same whatever the unit of t (a constant
            // that is exactly 0, such as a shift at t0 = 0, gets an absolute one).
            let h = if theta[j] == 0.0 {
                1e-7
            } else {
                1e-7 * theta[j].abs()
            };
            let mut p = theta.clone();
            p[j] += h;
            let k = owner[j];
            let moved = model.with_params(&p);
            if let Some(rj) = base.residual_with(k, &moved.terms[k], pts, model.degree) {
                for (d, (a, b)) in jac[j].iter_mut().zip(rj.iter().zip(&base.residual)) {
                    *d = (a - b) / h;
                }
            }
        }
        let a = DMatrix::<f64>::from_fn(n, n, |i, j| lstsq::dot(&jac[i.min(j)], &jac[i.max(j)]));
        let g = DVector::<f64>::from_fn(n, |i, _| lstsq::dot(&jac[i], &base.residual));
        let floor = 1e-12 * (0..n).map(|i| a[(i, i)]).fold(0.0, f64::max).max(1e-300);
        let mut improved = false;
        for _ in 0..5 {
            let mut m = a.clone();
            for i in 0..n {
                m[(i, i)] += lambda * a[(i, i)].max(floor);
            }
            let Some(step) = m.lu().solve(&(-&g)) else {
                lambda *= 10.0;
                continue;
            };
            let p: Vec<f64> = theta.iter().zip(step.iter()).map(|(a, d)| a + d).collect();
            match Projection::new(&model.with_params(&p), pts) {
                Some(next) if next.sse < base.sse => {
                    let gain = base.sse - next.sse;
                    theta = p;
                    base = next;
                    lambda = (lambda / 3.0).max(1e-12);
                    improved = gain > 1e-10 * base.sse;
                    break;
                }
                _ => lambda *= 4.0,
            }
        }
        if !improved {
            break;
        }
    }
    Some((model.with_params(&theta), base.sse))
}

/// Records `s` as its size's best model if it beats the one recorded.
fn keep(s: &Scored, archive: &mut BTreeMap<u32, Scored>) {
    if archive.get(&s.size).is_none_or(|a| s.sse < a.sse) {
        archive.insert(s.size, s.clone());
    }
}

/// A model with its loss on the subsample and its equation's size.
#[derive(Debug, Clone)]
struct Scored {
    model: Model,
    sse: f64,
    size: u32,
}

/// The periodogram peaks of a parent's residual, computed when a mutation first needs them (only
/// a new wave does, a few children in a hundred).
struct Peaks<'a> {
    model: &'a Model,
    found: OnceCell<Vec<f64>>,
}

impl<'a> Peaks<'a> {
    fn of(model: &'a Model) -> Self {
        Peaks {
            model,
            found: OnceCell::new(),
        }
    }

    fn get(&self, engine: &BeamEngine, ctx: &Context<'_>) -> &[f64] {
        self.found
            .get_or_init(|| engine.residual_peaks(self.model, ctx))
    }
}

/// What mutations need to know about the series.
struct Context<'a> {
    /// The map of t onto [0, 1]: new constants start at scales relative to its span and
    /// shifts relative to its origin, so the search is the same for any unit or origin of t.
    frame: Frame,
    /// The subsample.
    pts: &'a Points<'a>,
    /// Number of points of the whole series (for the periodogram's frequency range).
    n_full: usize,
}

fn uniform(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.random::<f64>()
}

fn shifted(h: f64) -> Expr {
    Expr::plus(Expr::T, Expr::c(h))
}

fn scaled(k: f64) -> Expr {
    Expr::times(Expr::c(k), Expr::T)
}

impl BeamEngine {
    /// Frequencies (raw t) of the highest periodogram peaks of `model`'s residual.
    fn residual_peaks(&self, model: &Model, ctx: &Context<'_>) -> Vec<f64> {
        let Some((_, _, r)) = project(model, ctx.pts) else {
            return vec![];
        };
        let s: Vec<f64> = ctx.pts.t.iter().map(|v| ctx.frame.s(*v)).collect();
        self.skeleton
            .peaks(&s, &r, ctx.n_full)
            .into_iter()
            .map(|w| w / ctx.frame.span)
            .collect()
    }

    /// A new term with starting constants.
    fn new_term(&self, rng: &mut ChaCha8Rng, ctx: &Context<'_>, peaks: &Peaks<'_>) -> Term {
        let Frame { t0, span: tt } = ctx.frame;
        let freq = |rng: &mut ChaCha8Rng| {
            let peaks = peaks.get(self, ctx);
            if peaks.is_empty() {
                uniform(rng, 1.0, 60.0) / tt
            } else {
                peaks[rng.random_range(0..peaks.len())]
            }
        };
        // A shift h of `t + h` that puts the singularity just before the first time.
        let small_shift = |rng: &mut ChaCha8Rng| tt * 10f64.powf(uniform(rng, -3.0, 0.0)) - t0;
        match rng.random_range(0..10) {
            0 => Term::Wave {
                factor: None,
                arg: scaled(freq(rng)),
            },
            1 => Term::Wave {
                factor: Some(Expr::T),
                arg: scaled(freq(rng)),
            },
            2 => {
                let k = uniform(rng, -3.0, 3.0) / tt;
                Term::Wave {
                    factor: Some(Expr::un(Unary::Exp, scaled(k))),
                    arg: scaled(freq(rng)),
                }
            }
            3 => {
                let k = 10f64.powf(uniform(rng, -0.5, 1.5)) / tt;
                let k = if rng.random::<bool>() { k } else { -k };
                Term::Plain(Expr::un(Unary::Exp, scaled(k)))
            }
            4 => Term::Plain(Expr::un(Unary::Log, shifted(small_shift(rng)))),
            5 => Term::Plain(Expr::bin(
                Binary::Div,
                Expr::c(1.0),
                shifted(small_shift(rng)),
            )),
            6 => Term::Plain(Expr::bin(
                Binary::Pow,
                shifted(small_shift(rng)),
                Expr::c(uniform(rng, 0.3, 2.5)),
            )),
            7 => {
                let k = uniform(rng, 0.2, 1.3) / tt;
                Term::Plain(Expr::un(
                    Unary::Tan,
                    Expr::plus(scaled(k), Expr::c(0.0 - k * t0)),
                ))
            }
            8 => Term::Wave {
                factor: None,
                arg: Expr::times(
                    Expr::c(uniform(rng, 1.0, 20.0)),
                    Expr::un(Unary::Log, shifted(small_shift(rng))),
                ),
            },
            _ => {
                // A step: 1/(exp(k*(t - t0)) + 1), rising or falling around t0.
                let k =
                    uniform(rng, 5.0, 50.0) / tt * if rng.random::<bool>() { 1.0 } else { -1.0 };
                let at = t0 + uniform(rng, 0.05, 0.9) * tt;
                let exponent = Expr::plus(scaled(k), Expr::c(-k * at));
                Term::Plain(Expr::bin(
                    Binary::Div,
                    Expr::c(1.0),
                    Expr::plus(Expr::un(Unary::Exp, exponent), Expr::c(1.0)),
                ))
            }
        }
    }

    /// One random mutation of `m` (`None` when the drawn mutation does not apply).
    fn mutate(
        &self,
        m: &Model,
        rng: &mut ChaCha8Rng,
        ctx: &Context<'_>,
        peaks: &Peaks<'_>,
    ) -> Option<Model> {
        let mut out = m.clone();
        match rng.random_range(0..10) {
            0..=2 => {
                if out.terms.len() >= self.max_terms {
                    return None;
                }
                out.terms.push(self.new_term(rng, ctx, peaks));
            }
            3 => {
                if out.terms.is_empty() {
                    return None;
                }
                out.terms.remove(rng.random_range(0..out.terms.len()));
            }
            4 => {
                out.degree = if out.degree == 0 || (out.degree < MAX_DEGREE && rng.random::<bool>())
                {
                    out.degree + 1
                } else {
                    out.degree - 1
                };
            }
            _ => {
                if out.terms.is_empty() {
                    return None;
                }
                let i = rng.random_range(0..out.terms.len());
                out.terms[i] = edit_term(&out.terms[i], rng, ctx.frame)?;
            }
        }
        Some(out)
    }

    /// Scores a model: refines its nonlinear constants on the subsample.
    fn score(&self, m: &Model, limits: &Limits, ctx: &Context<'_>) -> Option<Scored> {
        let shape = m.shape();
        if !limits.admits(&shape) || ctx.pts.t.len() < 3 * m.n_columns() {
            return None;
        }
        let (model, sse) = refine(m, ctx.pts, self.iterations)?;
        let size = model.shape().size();
        Some(Scored { model, sse, size })
    }
}

/// Edits one tree of a term at a random node; `None` if the result loses the variable.
fn edit_term(term: &Term, rng: &mut ChaCha8Rng, frame: Frame) -> Option<Term> {
    let out = match term {
        Term::Plain(g) => Term::Plain(edit_tree(g, rng, frame)),
        Term::Wave { factor, arg } => {
            if factor.is_some() && rng.random::<bool>() {
                Term::Wave {
                    factor: factor.as_ref().map(|f| edit_tree(f, rng, frame)),
                    arg: arg.clone(),
                }
            } else {
                Term::Wave {
                    factor: factor.clone(),
                    arg: edit_tree(arg, rng, frame),
                }
            }
        }
    };
    let ok = match &out {
        Term::Plain(g) => g.has_variable(),
        Term::Wave { factor, arg } => {
            arg.has_variable() && factor.as_ref().is_none_or(Expr::has_variable)
        }
    };
    ok.then_some(out)
}

/// `e` with the node at pre-order position `target` replaced by `f(node)`.
fn replace_at(e: &Expr, target: usize, at: &mut usize, f: &mut dyn FnMut(&Expr) -> Expr) -> Expr {
    let here = *at;
    *at += 1;
    if here == target {
        return f(e);
    }
    match e {
        Expr::T | Expr::Const(_) => e.clone(),
        Expr::Unary(op, a) => Expr::un(*op, replace_at(a, target, at, f)),
        Expr::Binary(op, a, b) => {
            let a = replace_at(a, target, at, f);
            let b = replace_at(b, target, at, f);
            Expr::bin(*op, a, b)
        }
    }
}

/// A random edit at a random node of `e`: grow the variable into an operator, change a
/// constant's sign, swap an operator for another of its arity, drop an operator, or wrap the
/// node in a unary operator or a product with `t`.
fn edit_tree(e: &Expr, rng: &mut ChaCha8Rng, frame: Frame) -> Expr {
    let target = rng.random_range(0..e.size() as usize);
    let choice = rng.random_range(0..8u32);
    let wrap = rng.random_range(0..Unary::ALL.len());
    let swap_u = rng.random_range(0..Unary::ALL.len());
    let swap_b = rng.random_range(0..Binary::ALL.len());
    let pick = rng.random::<bool>();
    let h = frame.span * 10f64.powf(uniform(rng, -3.0, 0.0)) - frame.t0;
    let k = uniform(rng, -3.0, 3.0) / frame.span;
    let p = uniform(rng, 0.3, 2.5);
    let mut f = |node: &Expr| -> Expr {
        if choice >= 6 {
            return match choice {
                6 => Expr::un(Unary::ALL[wrap], node.clone()),
                _ => Expr::times(node.clone(), Expr::T),
            };
        }
        match node {
            Expr::T => match choice % 4 {
                0 => shifted(h),
                1 => Expr::bin(Binary::Pow, Expr::T, Expr::c(p)),
                2 => Expr::un(Unary::Log, shifted(h)),
                _ => Expr::un(Unary::Exp, scaled(k)),
            },
            Expr::Const(v) => Expr::c(if choice % 2 == 0 { -v } else { v * p }),
            Expr::Unary(op, a) => {
                if choice % 2 == 0 {
                    let new = Unary::ALL[swap_u];
                    Expr::un(
                        if new == *op {
                            Unary::ALL[(swap_u + 1) % 5]
                        } else {
                            new
                        },
                        (**a).clone(),
                    )
                } else {
                    (**a).clone()
                }
            }
            Expr::Binary(op, a, b) => match choice % 3 {
                0 => {
                    let new = Binary::ALL[swap_b];
                    let new = if new == *op {
                        Binary::ALL[(swap_b + 1) % 5]
                    } else {
                        new
                    };
                    Expr::bin(new, (**a).clone(), (**b).clone())
                }
                _ => {
                    if pick {
                        (**a).clone()
                    } else {
                        (**b).clone()
                    }
                }
            },
        }
    };
    replace_at(e, target, &mut 0, &mut f)
}

/// The skeleton engine's tuned skeleton as a model (its parameters move from s = (t - t0) / T
/// to t; the phases and amplitudes are linear, solved again).
fn seed_model(tuning: &skeleton::Tuning, frame: Frame) -> Model {
    let Frame { t0, span: tscale } = frame;
    let (terms, degree) = tuning;
    let terms = terms
        .iter()
        .map(|term| match *term {
            skeleton::Term::Sin(w) => Term::Wave {
                factor: None,
                arg: scaled(w / tscale),
            },
            skeleton::Term::Exp(k) => Term::Plain(Expr::un(Unary::Exp, scaled(k / tscale))),
            skeleton::Term::Log(h) => Term::Plain(Expr::un(Unary::Log, shifted(h * tscale - t0))),
            skeleton::Term::Recip(h) => Term::Plain(Expr::bin(
                Binary::Div,
                Expr::c(1.0),
                shifted(h * tscale - t0),
            )),
        })
        .collect();
    Model {
        terms,
        degree: *degree,
    }
}

/// The next beam: the lowest losses, at most two models per equation size.
fn select(pool: &[Scored], width: usize) -> Vec<Scored> {
    let mut order: Vec<usize> = (0..pool.len()).collect();
    order.sort_by(|&a, &b| pool[a].sse.total_cmp(&pool[b].sse).then(a.cmp(&b)));
    let mut per_size: BTreeMap<u32, usize> = BTreeMap::new();
    let mut out = Vec::new();
    for i in order {
        let n = per_size.entry(pool[i].size).or_insert(0);
        if *n < 2 {
            *n += 1;
            out.push(pool[i].clone());
            if out.len() == width {
                break;
            }
        }
    }
    out
}

impl Engine for BeamEngine {
    fn search(
        &self,
        t: &[f64],
        y: &[f64],
        limits: &Limits,
        seed: Seed,
        deadline: Instant,
    ) -> Search {
        let (mut found, tunings) = self.skeleton.run(t, y, limits, seed, deadline);
        let n = t.len();
        let frame = Frame::of(t);
        let idx = skeleton::subsample(n, self.subsample, seed.label("beam-subsample"));
        let st: Vec<f64> = idx.iter().map(|&i| t[i]).collect();
        let sy: Vec<f64> = idx.iter().map(|&i| y[i]).collect();
        let sub = Points::new(&st, &sy, frame);
        let ctx = Context {
            frame,
            pts: &sub,
            n_full: n,
        };
        let mut rng = seed.label("beam").rng();
        let mut seen: HashSet<String> = HashSet::new();
        let mut archive: BTreeMap<u32, Scored> = BTreeMap::new();
        let mut pool = Vec::new();
        for tuning in &tunings {
            let m = seed_model(tuning, frame);
            if !seen.insert(m.key()) || !limits.admits(&m.shape()) {
                continue;
            }
            if let Some((_, sse, _)) = project(&m, &sub) {
                let s = Scored {
                    size: m.shape().size(),
                    model: m,
                    sse,
                };
                keep(&s, &mut archive);
                pool.push(s);
            }
        }
        let mut beam = select(&pool, self.width);
        'generations: for _ in 0..self.generations {
            let mut pool = beam.clone();
            for parent in &beam {
                let peaks = Peaks::of(&parent.model);
                for _ in 0..self.children {
                    if Instant::now() >= deadline {
                        found.timed_out = true;
                        break 'generations;
                    }
                    let Some(child) = self.mutate(&parent.model, &mut rng, &ctx, &peaks) else {
                        continue;
                    };
                    if !seen.insert(child.key()) {
                        continue;
                    }
                    if let Some(s) = self.score(&child, limits, &ctx) {
                        keep(&s, &mut archive);
                        pool.push(s);
                    }
                }
            }
            beam = select(&pool, self.width);
        }
        let all = Points::new(t, y, frame);
        for s in archive.values() {
            if let Some((coef, _, _)) = project(&s.model, &all) {
                found.candidates.push(s.model.build(&coef, frame));
            }
        }
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_model_matches_its_columns() {
        let m = Model {
            terms: vec![
                Term::Wave {
                    factor: Some(Expr::T),
                    arg: scaled(0.003),
                },
                Term::Plain(Expr::bin(Binary::Div, Expr::c(1.0), shifted(50.0))),
                Term::Plain(Expr::un(Unary::Log, shifted(3.0))),
            ],
            degree: 2,
        };
        let coef = [0.2, -0.1, -40.0, 0.7, -1.5, 2e-3, -3e-7];
        let t: Vec<f64> = (0..100).map(|i| f64::from(i) * 37.0).collect();
        let frame = Frame::of(&t);
        let e = m.build(&coef, frame);
        let cols = m.columns(&Points::new(&t, &t, frame));
        for (r, tv) in t.iter().enumerate() {
            let want: f64 = coef.iter().zip(&cols).map(|(c, col)| c * col[r]).sum();
            assert!(
                (e.eval(*tv) - want).abs() < 1e-9 * want.abs().max(1.0),
                "{e}"
            );
        }
        // Negative addends are subtracted (here grouped: `- (40.0/(t + 50.0) + 1.5)`).
        let printed = super::super::tidy::human(&e).to_string();
        assert!(printed.contains("- (40.0/(t + 50.0) + 1.5)"), "{printed}");
        assert!(!printed.contains("(-"), "{printed}");
        assert!(e.depth() <= 7, "{e}");
    }

    #[test]
    fn variable_projection_finds_a_frequency_and_a_rate() {
        let t: Vec<f64> = (0..400).map(|i| f64::from(i) * 25.0).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|v| 0.5 * (0.0031 * v + 0.3).sin() + 2.0 * (-4e-4 * v).exp() + 0.1)
            .collect();
        let m = Model {
            terms: vec![
                Term::Wave {
                    factor: None,
                    arg: scaled(0.0030),
                },
                Term::Plain(Expr::un(Unary::Exp, scaled(-3e-4))),
            ],
            degree: 0,
        };
        let (fitted, sse) = refine(&m, &Points::new(&t, &y, Frame::of(&t)), 30).unwrap();
        assert!(sse < 1e-12, "{sse}");
        let p = fitted.params();
        assert!(
            (p[0] - 0.0031).abs() < 1e-9 && (p[1] + 4e-4).abs() < 1e-9,
            "{p:?}"
        );
    }

    #[test]
    fn search_is_seeded_deterministic_and_beats_its_seeds() {
        let t: Vec<f64> = (0..2000).map(f64::from).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|v| 1e-3 * v * (0.01 * v).sin() + (v + 30.0).ln())
            .collect();
        let limits = Limits {
            max_size: 20,
            max_depth: 7,
        };
        let far = Instant::now() + std::time::Duration::from_secs(600);
        let beam = BeamEngine::default();
        let a = beam.search(&t, &y, &limits, Seed::root(3), far);
        let b = beam.search(&t, &y, &limits, Seed::root(3), far);
        assert_eq!(a, b);
        assert!(a.candidates.iter().all(|e| limits.admits(e)));
        let best = |cands: &[Expr]| {
            cands
                .iter()
                .map(|e| crate::fitness::r2(&y, &e.eval_all(&t)))
                .fold(f64::NEG_INFINITY, f64::max)
        };
        let seeds = beam.skeleton.search(&t, &y, &limits, Seed::root(3), far);
        assert!(best(&a.candidates) >= best(&seeds.candidates));
    }
}
