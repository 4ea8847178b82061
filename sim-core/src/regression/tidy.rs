//! Equations as a person writes them: subtraction instead of adding a negative term, and
//! constants rounded to the fewest significant digits that keep the fit's R^2.

use super::expr::{Binary, Expr};
use crate::fitness::r2;

/// `|x|` when `x` is led by a negative constant (`-c`, `-c*y`, `-c/y`, `-c*y - z`), so that
/// `a + x` can be written `a - |x|` with the very same value.
fn negated(x: &Expr) -> Option<Expr> {
    match x {
        Expr::Const(c) if *c < 0.0 => Some(Expr::c(-c)),
        Expr::Binary(op @ (Binary::Mul | Binary::Div), a, b) => {
            negated(a).map(|na| Expr::bin(*op, na, (**b).clone()))
        }
        // (-x) - y = -(x + y) and (-x) + (-y) = -(x + y), exactly (rounding is symmetric).
        Expr::Binary(Binary::Sub, a, b) => negated(a).map(|na| Expr::plus(na, (**b).clone())),
        Expr::Binary(Binary::Add, a, b) => {
            negated(a).and_then(|na| negated(b).map(|nb| Expr::plus(na, nb)))
        }
        _ => None,
    }
}

/// The same equation with `a + (-c)*y` written `a - c*y` (and `a - (-c)` as `a + c`),
/// bottom-up. Values are bit-identical: IEEE subtraction is the addition of the negation, and
/// negation commutes exactly with multiplication and division.
pub fn human(e: &Expr) -> Expr {
    match e {
        Expr::T | Expr::Const(_) => e.clone(),
        Expr::Unary(op, a) => Expr::un(*op, human(a)),
        Expr::Binary(op, a, b) => {
            let a = human(a);
            let b = human(b);
            match op {
                Binary::Add => {
                    if let Some(nb) = negated(&b) {
                        Expr::bin(Binary::Sub, a, nb)
                    } else if let Some(na) = negated(&a) {
                        Expr::bin(Binary::Sub, b, na)
                    } else {
                        Expr::plus(a, b)
                    }
                }
                Binary::Sub => match negated(&b) {
                    Some(nb) => Expr::plus(a, nb),
                    None => Expr::bin(Binary::Sub, a, b),
                },
                _ => Expr::bin(*op, a, b),
            }
        }
    }
}

/// `v` rounded to `digits` significant decimal digits.
fn round_significant(v: f64, digits: usize) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    format!("{:.*e}", digits.saturating_sub(1), v)
        .parse()
        .unwrap_or(v)
}

/// Points the trial roundings are scored on before the result is confirmed on every point.
const ROUNDING_SUBSAMPLE: usize = 400;

/// Each constant of `e` (in pre-order) set to 0, or else rounded to the fewest significant
/// digits, as long as the R^2 of the whole equation on `(t, y)` stays within `tolerance` of its
/// unrounded R^2 (checked against the unrounded R^2 after every step, so the total change is
/// bounded too).
/// Equations whose R^2 is not finite are returned as they are.
///
/// On a long series the trials are scored on 400 evenly spaced points (`ROUNDING_SUBSAMPLE`) and
/// the rounded equation is then checked on every point; if it moves the R^2 there by more than
/// `tolerance`, the rounding is done again with every trial scored on every point.
pub fn round_constants(e: &Expr, t: &[f64], y: &[f64], tolerance: f64) -> Expr {
    let n = t.len().min(y.len());
    if n > 2 * ROUNDING_SUBSAMPLE {
        let (st, sy) = super::evenly_spaced(&t[..n], &y[..n], ROUNDING_SUBSAMPLE);
        let quick = round_on(e, &st, &sy, tolerance);
        let base = r2(&y[..n], &e.eval_all(&t[..n]));
        let after = r2(&y[..n], &quick.eval_all(&t[..n]));
        if base.is_finite() && (after - base).abs() <= tolerance {
            return quick;
        }
    }
    round_on(e, t, y, tolerance)
}

/// [`round_constants`] with every trial scored on every point of `(t, y)`.
fn round_on(e: &Expr, t: &[f64], y: &[f64], tolerance: f64) -> Expr {
    let base = r2(y, &e.eval_all(t));
    if !base.is_finite() {
        return e.clone();
    }
    let mut values = e.constants();
    for i in 0..values.len() {
        let original = values[i];
        let within = |digits: usize| {
            let mut trial = values.clone();
            trial[i] = if digits == 0 {
                0.0
            } else {
                round_significant(original, digits)
            };
            let r = r2(y, &e.with_constants(&trial).eval_all(t));
            (r - base).abs() <= tolerance
        };
        // A constant that does not matter becomes 0; otherwise 17 significant digits always
        // reproduce the f64: bisect for the fewest that suffice.
        if original != 0.0 && within(0) {
            values[i] = 0.0;
            continue;
        }
        let (mut lo, mut hi) = (1usize, 17usize);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if within(mid) {
                hi = mid;
            } else {
                lo = mid + 1;
            }
        }
        values[i] = if lo >= 17 {
            original
        } else {
            round_significant(original, lo)
        };
    }
    e.with_constants(&values)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::regression::expr::Unary;
    use crate::regression::parse;

    #[test]
    fn negative_terms_print_as_subtraction_with_the_same_values() {
        // (-0.3)*sin(0.002*t + (-0.8)) + (2.0 + (-0.001)*t)
        let e = Expr::plus(
            Expr::times(
                Expr::c(-0.3),
                Expr::un(
                    Unary::Sin,
                    Expr::plus(Expr::times(Expr::c(0.002), Expr::T), Expr::c(-0.8)),
                ),
            ),
            Expr::plus(Expr::c(2.0), Expr::times(Expr::c(-0.001), Expr::T)),
        );
        let h = human(&e);
        assert_eq!(h.to_string(), "2.0 - 0.001*t - 0.3*sin(0.002*t - 0.8)");
        assert_eq!(h.size(), e.size());
        for t in [0.0, 1.0, 17.5, 9999.0] {
            assert_eq!(h.eval(t).to_bits(), e.eval(t).to_bits());
        }
        let read = parse(&h.to_string()).unwrap();
        assert_eq!(read.eval(3.0).to_bits(), e.eval(3.0).to_bits());
        // A division led by a negative constant, and subtracting a negative.
        let d = Expr::bin(
            Binary::Sub,
            Expr::T,
            Expr::bin(
                Binary::Div,
                Expr::c(-4.0),
                Expr::plus(Expr::T, Expr::c(1.0)),
            ),
        );
        assert_eq!(human(&d).to_string(), "t + 4.0/(t + 1.0)");
    }

    #[test]
    fn rounding_keeps_r2_within_tolerance_and_shortens_constants() {
        let t: Vec<f64> = (0..1000).map(f64::from).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|v| 0.123_456_789_123 * v + 1.0 + (v * 0.37).sin() * 0.01)
            .collect();
        let e = Expr::plus(
            Expr::times(Expr::c(0.123_456_789_123), Expr::T),
            Expr::c(1.0),
        );
        let base = r2(&y, &e.eval_all(&t));
        let rounded = round_constants(&e, &t, &y, 1e-9);
        let after = r2(&y, &rounded.eval_all(&t));
        assert!((after - base).abs() <= 1e-9, "{base} {after}");
        assert!(rounded.to_string().len() < e.to_string().len(), "{rounded}");
        // A much looser tolerance rounds further.
        let loose = round_constants(&e, &t, &y, 1e-2);
        assert!(loose.to_string().len() <= rounded.to_string().len());
    }
}
