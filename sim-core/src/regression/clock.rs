//! The time the engines search in: the step index. A series sampled at uniform times (within a
//! millionth of a step) is searched with tau = 0, 1, ..., n - 1 exactly, whatever the unit and
//! origin of the caller's t (steps, seconds, t + 1,000 all give the very same bits, so the same
//! search); unevenly sampled times are mapped by tau = (t - t0) / dt, dt the mean step. The
//! equations found in tau are then written in the caller's t by substituting
//! tau = a*t + b (a = 1/dt, b = -t0/dt) and folding a and b into the constants where that is
//! exact: `k*tau + p`, `log(tau + h)`, `c/(tau + h)`, `exp(k*tau)`, `(tau + h)**p`, polynomials
//! (re-expanded in powers of t), factors floated to the nearest constant coefficient and
//! additive constants to the nearest constant addend. Where no constant can take the map (a bare
//! `t` in a product with a shifted origin, `sin(t)`), `(a*t + b)` is written out and the printed
//! equation is larger than the one searched. When t is already the step index the equations are
//! returned as they are.

use super::expr::{Binary, Expr, Unary};

/// How far (in steps) a time may be from the uniform grid and still count as on it.
const GRID_TOLERANCE: f64 = 1e-6;

/// The caller's times, the search's times tau and the map between them.
#[derive(Debug, Clone, PartialEq)]
pub struct Clock {
    /// tau = a*t + b.
    a: f64,
    b: f64,
    tau: Vec<f64>,
    identity: bool,
}

impl Clock {
    /// The clock of increasing times `t`.
    pub fn of(t: &[f64]) -> Clock {
        let n = t.len();
        let keep = |t: &[f64]| Clock {
            a: 1.0,
            b: 0.0,
            tau: t.to_vec(),
            identity: true,
        };
        if n < 2 || t.iter().enumerate().all(|(i, v)| *v == i as f64) {
            return keep(t);
        }
        let t0 = t[0];
        let dt = (t[n - 1] - t0) / (n - 1) as f64;
        if !(dt.is_finite() && dt > 0.0 && t0.is_finite()) {
            return keep(t);
        }
        let on_grid = t
            .iter()
            .enumerate()
            .all(|(i, v)| (v - (t0 + i as f64 * dt)).abs() <= GRID_TOLERANCE * dt);
        let tau = if on_grid {
            (0..n).map(|i| i as f64).collect()
        } else {
            t.iter().map(|v| (v - t0) / dt).collect()
        };
        Clock {
            a: 1.0 / dt,
            b: -t0 / dt,
            tau,
            identity: false,
        }
    }

    /// The times the engines search in.
    pub fn tau(&self) -> &[f64] {
        &self.tau
    }

    /// Whether tau is the caller's t (equations need no rewriting).
    pub fn is_identity(&self) -> bool {
        self.identity
    }

    /// `e`, an equation in tau, written in the caller's t.
    pub fn to_caller(&self, e: &Expr) -> Expr {
        if self.identity {
            return e.clone();
        }
        let f = self.fold(e);
        let body = scaled(&f);
        if f.add == 0.0 {
            return body;
        }
        absorb(&body, f.add).unwrap_or_else(|| Expr::plus(body, Expr::c(f.add)))
    }

    fn fold(&self, e: &Expr) -> Folded {
        if !e.has_variable() {
            return Folded::plain(e.clone());
        }
        if let Some(f) = self.polynomial(e) {
            return f;
        }
        match e {
            Expr::T => Folded::new(Expr::T, self.a, self.b),
            Expr::Const(_) => Folded::plain(e.clone()),
            Expr::Unary(op, x) => unary(*op, self.fold(x)),
            Expr::Binary(op, x, y) => binary(*op, self.fold(x), self.fold(y)),
        }
    }

    /// A polynomial subtree of degree 2 or 3 re-expanded in powers of t (Horner form), when that is
    /// no larger.
    fn polynomial(&self, e: &Expr) -> Option<Folded> {
        if matches!(e, Expr::T) {
            return None;
        }
        let c = coefficients(e)?;
        let d = c.len() - 1;
        // Degree 1 folds as products and sums do (`k*t + p`, `t + h`).
        if d < 2 || 4 * d as u32 - 1 > e.size() {
            return None;
        }
        // q_j = sum_{k >= j} c_k * C(k, j) * a^j * b^(k - j)
        let q: Vec<f64> = (0..=d)
            .map(|j| {
                let mut v = 0.0;
                let mut binomial = 1.0;
                for (k, ck) in c.iter().enumerate().skip(j) {
                    if k > j {
                        binomial = binomial * k as f64 / (k - j) as f64;
                    }
                    v += ck * binomial * self.a.powi(j as i32) * self.b.powi((k - j) as i32);
                }
                v
            })
            .collect();
        // A polynomial with a constant term keeps it in place (it had the node); one without
        // lets the map's constant float to a constant above.
        let spare = c[0] != 0.0;
        let mut inner = Expr::times(Expr::c(q[d]), Expr::T);
        for qj in q[1..d].iter().rev() {
            inner = Expr::times(Expr::T, Expr::plus(inner, Expr::c(*qj)));
        }
        Some(if spare {
            Folded::plain(Expr::plus(inner, Expr::c(q[0])))
        } else {
            Folded::new(inner, 1.0, q[0])
        })
    }
}

/// The coefficients (constant first, degree at most 3) of a tree of `+`, `-`, `*`, `t` and
/// constants, or `None` for any other tree.
fn coefficients(e: &Expr) -> Option<Vec<f64>> {
    match e {
        Expr::T => Some(vec![0.0, 1.0]),
        Expr::Const(v) => Some(vec![*v]),
        Expr::Unary(..) => None,
        Expr::Binary(op, x, y) => {
            let (p, q) = (coefficients(x)?, coefficients(y)?);
            match op {
                Binary::Add | Binary::Sub => {
                    let sign = if *op == Binary::Sub { -1.0 } else { 1.0 };
                    let mut out = vec![0.0; p.len().max(q.len())];
                    for (i, v) in p.iter().enumerate() {
                        out[i] += v;
                    }
                    for (i, v) in q.iter().enumerate() {
                        out[i] += sign * v;
                    }
                    Some(out)
                }
                Binary::Mul => {
                    let d = p.len() + q.len() - 2;
                    if d > 3 {
                        return None;
                    }
                    let mut out = vec![0.0; d + 1];
                    for (i, u) in p.iter().enumerate() {
                        for (j, v) in q.iter().enumerate() {
                            out[i + j] += u * v;
                        }
                    }
                    Some(out)
                }
                Binary::Div | Binary::Pow => None,
            }
        }
    }
}

/// A subtree's value as `mul*e + add`: the factor and the addend the map put on it, to be
/// taken by a constant above it.
#[derive(Debug, Clone)]
struct Folded {
    e: Expr,
    mul: f64,
    add: f64,
    /// Whether `mul` took a constant node of the tree (so writing it back costs none).
    spare: bool,
}

impl Folded {
    fn plain(e: Expr) -> Folded {
        Folded {
            e,
            mul: 1.0,
            add: 0.0,
            spare: false,
        }
    }

    /// `mul*e + add` with no node to spare.
    fn new(e: Expr, mul: f64, add: f64) -> Folded {
        Folded {
            e,
            mul,
            add,
            spare: false,
        }
    }

    /// The value of a subtree without the variable (written as one constant where it is
    /// folded into another).
    fn constant(&self) -> Option<f64> {
        if self.mul != 1.0 || self.add != 0.0 || self.e.has_variable() {
            return None;
        }
        let v = self.e.eval(0.0);
        v.is_finite().then_some(v)
    }

    /// Whether the tree is `t` (the folded value `mul*t + add` is linear).
    fn linear(&self) -> bool {
        matches!(self.e, Expr::T)
    }

    /// The tree as an addend of a sum: a linear term written in place (`mul*t + add`, the nodes
    /// it had), anything else scaled, its addend left to float.
    fn addend(&self) -> (Expr, f64) {
        if self.linear() {
            (whole(self), 0.0)
        } else {
            (scaled(self), self.add)
        }
    }

    /// Whether a factor costs no node (it merges into a leading constant).
    fn absorbs(&self) -> bool {
        let led = match &self.e {
            Expr::Const(_) => true,
            Expr::Binary(Binary::Mul | Binary::Div, c, _) => matches!(**c, Expr::Const(_)),
            _ => false,
        };
        self.mul == 1.0 || self.spare || led
    }
}

/// `mul*e` as a tree (the factor merged into a leading constant where there is one).
fn scaled(f: &Folded) -> Expr {
    if f.mul == 1.0 {
        return f.e.clone();
    }
    match &f.e {
        Expr::Const(c) => Expr::c(c * f.mul),
        Expr::Binary(op @ (Binary::Mul | Binary::Div), c, x) if matches!(**c, Expr::Const(_)) => {
            let Expr::Const(v) = **c else {
                unreachable!("matched a constant")
            };
            Expr::bin(*op, Expr::c(v * f.mul), (**x).clone())
        }
        e => Expr::times(Expr::c(f.mul), e.clone()),
    }
}

/// `mul*e + add` as a tree.
fn whole(f: &Folded) -> Expr {
    let s = scaled(f);
    if f.add == 0.0 {
        return s;
    }
    match s {
        Expr::Const(c) => Expr::c(c + f.add),
        s => Expr::plus(s, Expr::c(f.add)),
    }
}

/// `e + add/mul` (so that `mul*(e + add/mul)` is the folded value).
fn shifted(f: &Folded) -> Expr {
    if f.add == 0.0 {
        f.e.clone()
    } else {
        Expr::plus(f.e.clone(), Expr::c(f.add / f.mul))
    }
}

/// `e` with `amount` added to a constant of its additive chain, if it has one.
fn absorb(e: &Expr, amount: f64) -> Option<Expr> {
    match e {
        Expr::Const(c) => Some(Expr::c(c + amount)),
        Expr::Binary(Binary::Add, x, y) => absorb(y, amount)
            .map(|ny| Expr::plus((**x).clone(), ny))
            .or_else(|| absorb(x, amount).map(|nx| Expr::plus(nx, (**y).clone()))),
        Expr::Binary(Binary::Sub, x, y) => absorb(y, -amount)
            .map(|ny| Expr::bin(Binary::Sub, (**x).clone(), ny))
            .or_else(|| absorb(x, amount).map(|nx| Expr::bin(Binary::Sub, nx, (**y).clone()))),
        _ => None,
    }
}

fn unary(op: Unary, f: Folded) -> Folded {
    match op {
        Unary::Exp if f.add.exp().is_finite() => Folded::new(
            Expr::un(
                Unary::Exp,
                scaled(&Folded {
                    add: 0.0,
                    ..f.clone()
                }),
            ),
            f.add.exp(),
            0.0,
        ),
        Unary::Log if f.mul > 0.0 => {
            Folded::new(Expr::un(Unary::Log, shifted(&f)), 1.0, f.mul.ln())
        }
        _ => Folded::plain(Expr::un(op, whole(&f))),
    }
}

fn binary(op: Binary, x: Folded, y: Folded) -> Folded {
    let (cx, cy) = (x.constant(), y.constant());
    match op {
        Binary::Add | Binary::Sub => sum(op, x, y, cx, cy),
        Binary::Mul => match (cx, cy) {
            (_, Some(v)) => Folded {
                spare: true,
                ..Folded::new(x.e, x.mul * v, x.add * v)
            },
            (Some(v), _) => Folded {
                spare: true,
                ..Folded::new(y.e, y.mul * v, y.add * v)
            },
            _ => {
                let (ex, mx) = factor(&x);
                let (ey, my) = factor(&y);
                Folded::new(Expr::times(ex, ey), mx * my, 0.0)
            }
        },
        Binary::Div => match (cx, cy) {
            (_, Some(v)) => Folded {
                spare: true,
                ..Folded::new(x.e, x.mul / v, x.add / v)
            },
            (Some(v), _) if y.mul != 0.0 => Folded {
                spare: true,
                ..Folded::new(
                    Expr::bin(Binary::Div, Expr::c(1.0), shifted(&y)),
                    v / y.mul,
                    0.0,
                )
            },
            _ => {
                let (ex, mx) = factor(&x);
                let (ey, my) = factor(&y);
                Folded::new(Expr::bin(Binary::Div, ex, ey), mx / my, 0.0)
            }
        },
        Binary::Pow => match cy {
            Some(p) if cx.is_none() && x.mul > 0.0 && x.mul.powf(p).is_finite() => Folded::new(
                Expr::bin(Binary::Pow, shifted(&x), Expr::c(p)),
                x.mul.powf(p),
                0.0,
            ),
            _ => Folded::plain(Expr::bin(Binary::Pow, whole(&x), whole(&y))),
        },
    }
}

/// A factor of a product: the tree and the factor it floats up (none when it has an addend).
fn factor(f: &Folded) -> (Expr, f64) {
    if f.add == 0.0 {
        (f.e.clone(), f.mul)
    } else {
        (whole(f), 1.0)
    }
}

/// `x + y` or `x - y`: an addend floats up unless a constant beside it can take it.
fn sum(op: Binary, x: Folded, y: Folded, cx: Option<f64>, cy: Option<f64>) -> Folded {
    let sign = if op == Binary::Sub { -1.0 } else { 1.0 };
    match (cx, cy) {
        (_, Some(v)) => {
            if x.absorbs() {
                // mul*e + add +- v
                Folded::plain(Expr::bin(op, scaled(&x), Expr::c(v + sign * x.add)))
            } else {
                Folded {
                    add: x.add + sign * v,
                    ..x
                }
            }
        }
        (Some(v), _) => {
            if y.absorbs() {
                Folded::plain(Expr::bin(op, Expr::c(v + sign * y.add), scaled(&y)))
            } else {
                Folded {
                    spare: y.spare,
                    ..Folded::new(y.e, sign * y.mul, v + sign * y.add)
                }
            }
        }
        _ => {
            let ((ex, ax), (ey, ay)) = (x.addend(), y.addend());
            Folded::new(Expr::bin(op, ex, ey), 1.0, ax + sign * ay)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::regression::parse;

    fn check(src: &str, clock: &Clock, t: &[f64]) -> Expr {
        let e = parse(src).unwrap();
        let out = clock.to_caller(&e);
        for (tv, tau) in t.iter().zip(clock.tau()) {
            let (want, got) = (e.eval(*tau), out.eval(*tv));
            assert!(
                (want - got).abs() <= 1e-9 * want.abs().max(1.0),
                "{src} -> {out} at t = {tv}: {want} vs {got}"
            );
        }
        out
    }

    #[test]
    fn steps_are_searched_as_they_are() {
        let t: Vec<f64> = (0..100).map(f64::from).collect();
        let clock = Clock::of(&t);
        assert!(clock.is_identity());
        assert_eq!(clock.tau(), &t[..]);
    }

    #[test]
    fn seconds_and_shifted_steps_give_the_same_search_times() {
        let steps: Vec<f64> = (0..10_000).map(f64::from).collect();
        let seconds: Vec<f64> = steps.iter().map(|v| v / 240.0).collect();
        let shifted: Vec<f64> = steps.iter().map(|v| v + 1000.0).collect();
        for t in [&seconds, &shifted] {
            let clock = Clock::of(t);
            assert!(!clock.is_identity());
            assert!(
                clock
                    .tau()
                    .iter()
                    .zip(&steps)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
        }
        // Uneven times are mapped, not put on a grid.
        let uneven = [0.0, 0.5, 2.0, 3.0];
        let clock = Clock::of(&uneven);
        assert_eq!(clock.tau(), &[0.0, 0.5, 2.0, 3.0]);
    }

    #[test]
    fn the_engines_shapes_fold_into_constants() {
        let steps: Vec<f64> = (0..1000).map(f64::from).collect();
        for t in [
            steps.iter().map(|v| v / 240.0).collect::<Vec<_>>(),
            steps.iter().map(|v| v + 1000.0).collect(),
            steps.iter().map(|v| v / 240.0 + 3.0).collect(),
        ] {
            let clock = Clock::of(&t);
            for src in [
                "0.3*sin(0.002*t + 0.8) + 1.5*log(t + 20.0) - 0.7",
                "2.0/(t + 30.0) + 0.5*exp(-0.001*t) + t*(t*(1e-9*t - 2e-6) + 0.001) + 0.25",
                "0.1*(t + 50.0)**1.3 - 0.02*sin(0.01*t - 0.3) + 4.0",
                "1.0/(exp(0.02*t - 9.0) + 1.0) + 0.5",
            ] {
                let e = parse(src).unwrap();
                let out = check(src, &clock, &t);
                assert!(out.size() <= e.size(), "{src} -> {out}");
            }
            // A bare t in a product, and a sine with no phase, take the shift as two nodes each
            // where the origin moves.
            let out = check("0.001*t*sin(0.003*t) + 2.0", &clock, &t);
            assert!(out.size() <= 14, "{out}");
            check(
                "cos(t)*t + sin(sin(t)) - log(t + 1.0)/(t + 2.0)",
                &clock,
                &t,
            );
        }
    }
}
