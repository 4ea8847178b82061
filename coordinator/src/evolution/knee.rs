//! The kneedle algorithm (Satopaa et al. 2011) exactly as the Python package `kneed` 0.9 computes
//! it for `S = 1.0`, `curve = "concave"`, `interp_method = "interp1d"`, offline: the same
//! normalisation, difference curve, local extrema (`scipy.signal.argrelextrema`, clipped ends),
//! threshold (numpy's pairwise mean) and first-knee rule. Fixtures from `kneed` check it.

/// Which way the curve runs as x grows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// y grows with x (AFPO: age along efficacy).
    Increasing,
    /// y falls as x grows (PRECOG: predictability along efficacy).
    Decreasing,
}

/// The index of the knee of the concave curve `(x, y)` (x ascending), or `None` when kneedle
/// finds none (as `kneed` returns `knee = None`). The knee is the first point `kneed` reports.
pub fn kneedle(x: &[f64], y: &[f64], direction: Direction) -> Option<usize> {
    let n = x.len();
    if n == 0 || y.len() != n {
        return None;
    }
    let xn = normalize(x);
    let yn = normalize(y);
    let (xn, yn): (Vec<f64>, Vec<f64>) = match direction {
        Direction::Increasing => (xn, yn),
        Direction::Decreasing => (
            xn.iter().rev().map(|v| 1.0 - v).collect(),
            yn.into_iter().rev().collect(),
        ),
    };
    let diff: Vec<f64> = yn.iter().zip(&xn).map(|(y, x)| y - x).collect();
    let maxima = extrema(&diff, |a, b| a >= b);
    let minima = extrema(&diff, |a, b| a <= b);
    let first = *maxima.first()?;
    let steps: Vec<f64> = xn.windows(2).map(|w| w[1] - w[0]).collect();
    let step = (pairwise_sum(&steps) / steps.len() as f64).abs();
    let mut next_max = 0;
    let mut threshold = f64::NAN;
    let mut threshold_index = first;
    let mut active = true;
    for i in first..n.saturating_sub(1) {
        if maxima.contains(&i) {
            threshold = diff[maxima[next_max]] - step;
            threshold_index = i;
            next_max += 1;
            active = true;
        }
        if minima.contains(&i) {
            threshold = 0.0;
            active = false;
        }
        if active && diff[i + 1] < threshold {
            return Some(match direction {
                Direction::Increasing => threshold_index,
                Direction::Decreasing => n - 1 - threshold_index,
            });
        }
    }
    None
}

/// `(a - min) / (max - min)`, NaN everywhere when all values are equal (as numpy gives).
fn normalize(a: &[f64]) -> Vec<f64> {
    let min = a.iter().copied().fold(f64::INFINITY, f64::min);
    let max = a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    a.iter().map(|v| (v - min) / (max - min)).collect()
}

/// Indices where `cmp(d[i], neighbour)` holds for both neighbours, the ends compared with
/// themselves (`argrelextrema(..., order=1, mode="clip")`).
fn extrema(d: &[f64], cmp: impl Fn(f64, f64) -> bool) -> Vec<usize> {
    let last = d.len().saturating_sub(1);
    (0..d.len())
        .filter(|&i| {
            let before = d[i.saturating_sub(1)];
            let after = d[(i + 1).min(last)];
            cmp(d[i], after) && cmp(d[i], before)
        })
        .collect()
}

/// numpy's pairwise summation of float64 (`pairwise_sum` in `loops_utils.h`), so that the mean
/// (and so the threshold) matches `kneed` to the last bit.
fn pairwise_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        let mut res = 0.0;
        for v in a {
            res += v;
        }
        res
    } else if n <= 128 {
        let mut r = [0.0; 8];
        r.copy_from_slice(&a[..8]);
        let mut i = 8;
        while i < n - n % 8 {
            for k in 0..8 {
                r[k] += a[i + k];
            }
            i += 8;
        }
        let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for v in &a[i..] {
            res += v;
        }
        res
    } else {
        let mut n2 = n / 2;
        n2 -= n2 % 8;
        pairwise_sum(&a[..n2]) + pairwise_sum(&a[n2..])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textbook_concave_increasing() {
        // kneed's README example: y = -1/x + 5 style curve with a clear bend.
        let x: Vec<f64> = (1..=10).map(f64::from).collect();
        let y: Vec<f64> = x.iter().map(|v| 5.0 - 1.0 / v).collect();
        let k = kneedle(&x, &y, Direction::Increasing).unwrap();
        assert!(k <= 3, "knee at index {k}");
    }

    #[test]
    fn straight_line_and_degenerate_inputs_have_no_knee() {
        let x: Vec<f64> = (0..10).map(f64::from).collect();
        assert_eq!(kneedle(&x, &x, Direction::Increasing), None);
        assert_eq!(kneedle(&[1.0], &[2.0], Direction::Decreasing), None);
        assert_eq!(kneedle(&[], &[], Direction::Decreasing), None);
        assert_eq!(kneedle(&x, &[3.0; 10], Direction::Increasing), None);
    }

    #[test]
    fn pairwise_sum_matches_numpy_rounding() {
        // numpy: np.array([1e16] + [1.0] * 9 + [-1e16]).sum() == 8.0
        let mut a = vec![1e16];
        a.extend([1.0; 9]);
        a.push(-1e16);
        assert_eq!(pairwise_sum(&a), 8.0);
        assert_eq!(pairwise_sum(&[1.0, 1e16, -1e16]), 0.0);
    }
}
