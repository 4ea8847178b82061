//! Linear least squares for the linear coefficients of a skeleton: columns scaled to unit norm,
//! normal equations solved by SVD with a relative cut-off, so near-collinear bases stay stable.
//!
//! The Gram matrix (the columns' dot products with each other and with y) can be kept in a
//! [`Gram`] and updated when only some columns change, which is what a search that varies one
//! term at a time needs; the solution is the same, bit for bit, as a fresh [`solve`].

use std::ops::Range;

use nalgebra::{DMatrix, DVector};

/// Dot product in a fixed order: eight partial sums over the indices modulo 8 (independent
/// chains the processor overlaps), added pairwise, then the tail in order. The same bits on any
/// machine (no fused multiply-add), and a reused Gram entry is the same number as a recomputed
/// one.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ta, tb) = (ca.remainder(), cb.remainder());
    for (x, v) in ca.zip(cb) {
        for ((a, xv), vv) in acc.iter_mut().zip(x).zip(v) {
            *a += xv * vv;
        }
    }
    let mut tail = 0.0;
    for (x, v) in ta.iter().zip(tb) {
        tail += x * v;
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + tail
}

/// `y - sum_j coef_j * columns[j]`, one column at a time.
pub fn residual<C: AsRef<[f64]>>(columns: &[C], y: &[f64], coef: &[f64]) -> Vec<f64> {
    let mut r = y.to_vec();
    for (c, col) in coef.iter().zip(columns) {
        for (rv, cv) in r.iter_mut().zip(col.as_ref()) {
            *rv -= c * cv;
        }
    }
    r
}

/// The unscaled dot products of columns with each other and with y.
#[derive(Debug, Clone)]
pub struct Gram {
    k: usize,
    /// `k x k`, row-major, symmetric.
    cross: Vec<f64>,
    /// Each column's dot product with y.
    with_y: Vec<f64>,
}

impl Gram {
    /// Every dot product of `columns` (and with `y`).
    pub fn new<C: AsRef<[f64]>>(columns: &[C], y: &[f64]) -> Gram {
        let k = columns.len();
        let mut g = Gram {
            k,
            cross: vec![0.0; k * k],
            with_y: vec![0.0; k],
        };
        g.update(columns, y, 0..k);
        g
    }

    /// Recomputes the entries of the columns in `changed` (the others are kept).
    pub fn update<C: AsRef<[f64]>>(&mut self, columns: &[C], y: &[f64], changed: Range<usize>) {
        let k = self.k;
        for i in changed {
            let ci = columns[i].as_ref();
            self.with_y[i] = dot(ci, y);
            for (j, cj) in columns.iter().enumerate() {
                let v = dot(ci, cj.as_ref());
                self.cross[i * k + j] = v;
                self.cross[j * k + i] = v;
            }
        }
    }
}

/// Coefficients `c` minimising `|sum_j c_j * columns[j] - y|^2`, with the residual sum of squares.
/// `None` when the inputs are non-finite or every column is zero.
pub fn solve<C: AsRef<[f64]>>(columns: &[C], y: &[f64]) -> Option<(Vec<f64>, f64)> {
    if columns.is_empty() || y.is_empty() {
        return None;
    }
    solve_gram(columns, y, &Gram::new(columns, y))
}

/// As [`solve`], with the Gram matrix of `columns` and `y` given.
pub fn solve_gram<C: AsRef<[f64]>>(
    columns: &[C],
    y: &[f64],
    gram: &Gram,
) -> Option<(Vec<f64>, f64)> {
    let coef = coefficients(gram)?;
    let r = residual(columns, y, &coef);
    Some((coef, dot(&r, &r)))
}

/// The least-squares coefficients from the Gram matrix alone, or `None` when it is non-finite or
/// every column is zero.
pub fn coefficients(gram: &Gram) -> Option<Vec<f64>> {
    let k = gram.k;
    if k == 0 {
        return None;
    }
    let norms: Vec<f64> = (0..k).map(|i| gram.cross[i * k + i].sqrt()).collect();
    if norms.iter().any(|v| !v.is_finite()) || norms.iter().all(|v| *v == 0.0) {
        return None;
    }
    let scale: Vec<f64> = norms
        .iter()
        .map(|v| if *v > 0.0 { 1.0 / v } else { 0.0 })
        .collect();
    let g = DMatrix::<f64>::from_fn(k, k, |i, j| {
        let (a, b) = (i.min(j), i.max(j));
        gram.cross[a * k + b] * scale[a] * scale[b]
    });
    let b = DVector::<f64>::from_fn(k, |i, _| gram.with_y[i] * scale[i]);
    if !b.iter().all(|v| v.is_finite()) {
        return None;
    }
    let svd = g.svd(true, true);
    let max_sv = svd.singular_values.iter().cloned().fold(0.0, f64::max);
    let z = svd.solve(&b, max_sv * 1e-13).ok()?;
    let coef: Vec<f64> = (0..k).map(|i| z[i] * scale[i]).collect();
    coef.iter().all(|v| v.is_finite()).then_some(coef)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_exact_coefficients() {
        let s: Vec<f64> = (0..100).map(|i| i as f64 / 99.0).collect();
        let cols = vec![
            vec![1.0; 100],
            s.clone(),
            s.iter().map(|v| v * v * v).collect::<Vec<_>>(),
        ];
        let y: Vec<f64> = s.iter().map(|v| 2.0 - 3.0 * v + 0.5 * v * v * v).collect();
        let (c, sse) = solve(&cols, &y).unwrap();
        assert!(
            (c[0] - 2.0).abs() < 1e-9 && (c[1] + 3.0).abs() < 1e-9 && (c[2] - 0.5).abs() < 1e-9
        );
        assert!(sse < 1e-18);
    }

    #[test]
    fn collinear_columns_do_not_blow_up() {
        let cols = vec![vec![1.0; 10], vec![2.0; 10]];
        let (c, sse) = solve(&cols, &[4.0; 10]).unwrap();
        assert!(c.iter().all(|v| v.is_finite()));
        assert!(sse < 1e-18);
        assert!(solve(&[vec![0.0; 3]], &[1.0; 3]).is_none());
    }

    #[test]
    fn updated_gram_solves_as_a_fresh_one() {
        let s: Vec<f64> = (0..50).map(|i| f64::from(i) / 49.0).collect();
        let y: Vec<f64> = s.iter().map(|v| (3.0 * v).sin() + v).collect();
        let mut cols = vec![
            s.iter().map(|v| (2.9 * v).sin()).collect::<Vec<_>>(),
            vec![1.0; 50],
            s.clone(),
        ];
        let mut gram = Gram::new(&cols, &y);
        cols[0] = s.iter().map(|v| (3.0 * v).sin()).collect();
        gram.update(&cols, &y, 0..1);
        let (a, ea) = solve_gram(&cols, &y, &gram).unwrap();
        let (b, eb) = solve(&cols, &y).unwrap();
        assert_eq!(ea.to_bits(), eb.to_bits());
        assert!(a.iter().zip(&b).all(|(u, v)| u.to_bits() == v.to_bits()));
        assert!(ea < 1e-20, "{ea}");
    }
}
