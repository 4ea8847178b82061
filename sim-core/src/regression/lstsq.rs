//! Linear least squares for the linear coefficients of a skeleton: columns scaled to unit norm,
//! normal equations solved by SVD with a relative cut-off, so near-collinear bases stay stable.

use nalgebra::{DMatrix, DVector};

/// Coefficients `c` minimising `|sum_j c_j * columns[j] - y|^2`, with the residual sum of squares.
/// `None` when the inputs are non-finite or every column is zero.
pub fn solve(columns: &[Vec<f64>], y: &[f64]) -> Option<(Vec<f64>, f64)> {
    let k = columns.len();
    let n = y.len();
    if k == 0 || n == 0 {
        return None;
    }
    let norms: Vec<f64> = columns
        .iter()
        .map(|c| c.iter().map(|v| v * v).sum::<f64>().sqrt())
        .collect();
    if norms.iter().any(|v| !v.is_finite()) || norms.iter().all(|v| *v == 0.0) {
        return None;
    }
    let scale: Vec<f64> = norms
        .iter()
        .map(|v| if *v > 0.0 { 1.0 / v } else { 0.0 })
        .collect();
    let mut g = DMatrix::<f64>::zeros(k, k);
    let mut b = DVector::<f64>::zeros(k);
    for i in 0..k {
        let ci = &columns[i];
        b[i] = ci.iter().zip(y).map(|(a, v)| a * v).sum::<f64>() * scale[i];
        for j in i..k {
            let cj = &columns[j];
            let v = ci.iter().zip(cj).map(|(a, c)| a * c).sum::<f64>() * scale[i] * scale[j];
            g[(i, j)] = v;
            g[(j, i)] = v;
        }
    }
    if !b.iter().all(|v| v.is_finite()) {
        return None;
    }
    let svd = g.svd(true, true);
    let max_sv = svd.singular_values.iter().cloned().fold(0.0, f64::max);
    let z = svd.solve(&b, max_sv * 1e-13).ok()?;
    let coef: Vec<f64> = (0..k).map(|i| z[i] * scale[i]).collect();
    if coef.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mut sse = 0.0;
    for (r, yr) in y.iter().enumerate() {
        let mut p = 0.0;
        for (c, col) in coef.iter().zip(columns) {
            p += c * col[r];
        }
        sse += (yr - p) * (yr - p);
    }
    Some((coef, sse))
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
}
