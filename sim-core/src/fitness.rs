//! Scores of a fitted path: R^2 of predictions against data, and predictability (the mean of the
//! R^2 of x and of y), by the rules of `docs/model.md`, "The two objectives".

/// Coefficient of determination `1 - SS_res / SS_tot` over every point.
///
/// Rules: any non-finite prediction (or an empty series) gives `-inf`. A series with zero variance
/// (SS_tot = 0) takes the formula's limit: an exact fit (SS_res = 0) is 1, anything else `-inf`.
pub fn r2(data: &[f64], predicted: &[f64]) -> f64 {
    if data.is_empty() || data.len() != predicted.len() {
        return f64::NEG_INFINITY;
    }
    if predicted.iter().any(|p| !p.is_finite()) {
        return f64::NEG_INFINITY;
    }
    let n = data.len() as f64;
    let mean = data.iter().sum::<f64>() / n;
    let ss_tot: f64 = data.iter().map(|d| (d - mean) * (d - mean)).sum();
    let ss_res: f64 = data
        .iter()
        .zip(predicted)
        .map(|(d, p)| (d - p) * (d - p))
        .sum();
    if !ss_res.is_finite() {
        return f64::NEG_INFINITY;
    }
    if ss_tot == 0.0 {
        return if ss_res == 0.0 {
            1.0
        } else {
            f64::NEG_INFINITY
        };
    }
    1.0 - ss_res / ss_tot
}

/// Predictability: the uniform mean of the R^2 of x and of y (`-inf` if either is `-inf`).
pub fn predictability(r2_x: f64, r2_y: f64) -> f64 {
    if r2_x.is_nan() || r2_y.is_nan() {
        return f64::NEG_INFINITY;
    }
    (r2_x + r2_y) / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_and_mean_predictions() {
        let d = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(r2(&d, &d), 1.0);
        let m = [3.75; 4];
        assert!(r2(&d, &m).abs() < 1e-15);
        assert!(r2(&d, &[8.0, 4.0, 2.0, 1.0]) < 0.0);
    }

    #[test]
    fn nonfinite_anywhere_is_minus_infinity() {
        let d = [1.0, 2.0, 3.0];
        assert_eq!(r2(&d, &[1.0, f64::NAN, 3.0]), f64::NEG_INFINITY);
        assert_eq!(r2(&d, &[1.0, 2.0, f64::INFINITY]), f64::NEG_INFINITY);
        assert_eq!(r2(&d, &[1e200, 2.0, 3.0]), f64::NEG_INFINITY);
        assert_eq!(predictability(1.0, f64::NEG_INFINITY), f64::NEG_INFINITY);
    }

    #[test]
    fn zero_variance_rule() {
        let d = [2.5; 5];
        assert_eq!(r2(&d, &d), 1.0);
        assert_eq!(r2(&d, &[2.5, 2.5, 2.5, 2.5, 2.500001]), f64::NEG_INFINITY);
    }
}
