//! How large a difference between two samples is, beside whether a test calls it significant:
//! the common-language effect and Cliff's delta (from the Mann-Whitney U), the difference of
//! the medians with a seeded percentile-bootstrap interval, the smallest p-value a one-sided
//! Mann-Whitney test can give at the samples' sizes, and an equivalence reading of a claim of
//! equal means (TOST, two one-sided Welch t tests) that needs no margin chosen: the smallest
//! margin at which TOST holds, which is the 90% Welch interval of the difference.
//!
//! `tests/report_effect.rs` checks them against scipy and numpy (fixtures made by
//! `tests/data/effect/generate.py`).

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, StudentsT};

use crate::stats::{self, Alternative, SplitMix64};

/// Resamples of the median-difference bootstrap.
pub const MEDIAN_BOOTSTRAP_RESAMPLES: usize = 10_000;

/// The level of the equivalence reading: TOST at 5%, whose two one-sided tests together are the
/// 90% confidence interval of the difference (Schuirmann 1987), the convention of equivalence
/// testing. No margin is chosen: the report gives the smallest margin at which the means are
/// equivalent at this level ([`equivalence_bound`]), for a reader to set beside the margin of
/// their own field (20% of a mean in bioequivalence's 80-125% rule, or a standardized difference
/// such as Cohen's 0.5), since a margin picked after seeing a run's means is no test.
pub const EQUIVALENCE_ALPHA: f64 = 0.05;

/// The effect of a one-sided Mann-Whitney comparison of `x` (PRECOG) against `y` (AFPO).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Effect {
    /// P(X > Y) + P(X = Y) / 2, estimated as U(x) / (n1 n2): 0.5 is no effect.
    pub common_language: f64,
    /// Cliff's delta, P(X > Y) - P(X < Y) = 2 common_language - 1, in [-1, 1].
    pub cliffs_delta: f64,
    /// median(x) - median(y).
    pub median_difference: f64,
    /// 95% percentile-bootstrap interval of `median_difference` (`None` when a value is not
    /// finite or a sample has fewer than two values).
    pub median_difference_ci95: Option<(f64, f64)>,
    /// The smallest p-value the test can give at these sample sizes (completely separated
    /// samples): a p at this floor is as strong as the data can be.
    pub smallest_p: f64,
}

/// The effect of `x` against `y` for a test with `alternative`; the bootstrap draws from a
/// SplitMix64 stream seeded by `seed`. `None` when a sample is empty or holds a NaN.
pub fn effect(x: &[f64], y: &[f64], alternative: Alternative, seed: u64) -> Option<Effect> {
    let u = stats::mann_whitney_u(x, y, alternative)?.u;
    let pairs = (x.len() * y.len()) as f64;
    let common_language = u / pairs;
    Some(Effect {
        common_language,
        cliffs_delta: 2.0 * common_language - 1.0,
        median_difference: median(x)? - median(y)?,
        median_difference_ci95: median_difference_ci95(x, y, MEDIAN_BOOTSTRAP_RESAMPLES, seed),
        smallest_p: smallest_p(x.len(), y.len(), alternative)?,
    })
}

/// The smallest p-value of a one-sided Mann-Whitney test (computed as
/// [`stats::mann_whitney_u`] does) of samples of sizes `n1` and `n2`: that of two samples without
/// ties lying wholly on the alternative's side. `None` for an empty sample.
pub fn smallest_p(n1: usize, n2: usize, alternative: Alternative) -> Option<f64> {
    let sign = match alternative {
        Alternative::Greater => 1.0,
        Alternative::Less => -1.0,
    };
    let x: Vec<f64> = (0..n1).map(|i| sign * (n2 + i) as f64).collect();
    let y: Vec<f64> = (0..n2).map(|i| sign * i as f64).collect();
    stats::mann_whitney_u(&x, &y, alternative).map(|t| t.p)
}

/// The two-sided p-value of a Mann-Whitney U test of `x` against `y`, as
/// `scipy.stats.mannwhitneyu(x, y)` computes it (twice the smaller one-sided p, at most 1: the
/// same exact or normal approximation). `None` when a sample is empty or holds a NaN.
pub fn two_sided_p(x: &[f64], y: &[f64]) -> Option<f64> {
    let less = stats::mann_whitney_u(x, y, Alternative::Less)?.p;
    let greater = stats::mann_whitney_u(x, y, Alternative::Greater)?.p;
    Some((2.0 * less.min(greater)).min(1.0))
}

/// The smallest two-sided p-value of a Mann-Whitney test of samples of sizes `n1` and `n2`.
pub fn smallest_two_sided_p(n1: usize, n2: usize) -> Option<f64> {
    smallest_p(n1, n2, Alternative::Greater).map(|p| (2.0 * p).min(1.0))
}

/// The median (numpy's: the mean of the two middle values of an even sample), ordering by
/// `total_cmp` so infinite values take their place; `None` when empty.
pub fn median(values: &[f64]) -> Option<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some((v[n / 2 - 1] + v[n / 2]) / 2.0),
    }
}

/// The 95% percentile-bootstrap interval of median(x) - median(y): `resamples` times, x and then
/// y are resampled with replacement from one SplitMix64 stream seeded by `seed`; the interval is
/// the 2.5% and 97.5% quantiles (numpy's linear interpolation) of the differences. `None` for a
/// sample of fewer than 2 values, or a value that is not finite.
pub fn median_difference_ci95(
    x: &[f64],
    y: &[f64],
    resamples: usize,
    seed: u64,
) -> Option<(f64, f64)> {
    if x.len() < 2 || y.len() < 2 || resamples == 0 || x.iter().chain(y).any(|v| !v.is_finite()) {
        return None;
    }
    let mut rng = SplitMix64::new(seed);
    let mut draw = |values: &[f64]| -> f64 {
        let sample: Vec<f64> = (0..values.len())
            .map(|_| values[rng.index(values.len())])
            .collect();
        median(&sample).expect("non-empty")
    };
    let differences: Vec<f64> = (0..resamples).map(|_| draw(x) - draw(y)).collect();
    Some((
        stats::quantile(&differences, 0.025)?,
        stats::quantile(&differences, 0.975)?,
    ))
}

/// An equivalence test of two means at a given margin: the two one-sided Welch t tests (TOST)
/// of H0: mean(x) - mean(y) <= -margin and H0: mean(x) - mean(y) >= margin.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tost {
    /// The margin, in the samples' unit.
    pub margin: f64,
    /// mean(x) - mean(y).
    pub difference: f64,
    /// Welch-Satterthwaite degrees of freedom.
    pub df: f64,
    /// p of the test against a difference at or below -margin.
    pub p_lower: f64,
    /// p of the test against a difference at or above +margin.
    pub p_upper: f64,
    /// The TOST p-value, the larger of the two: below alpha, the means are equivalent within
    /// the margin.
    pub p: f64,
}

/// The equivalence reading of two means without a chosen margin: the Welch interval of the
/// difference at 1 - 2 alpha ([`EQUIVALENCE_ALPHA`]), and the smallest margin at which TOST at
/// alpha calls the means equivalent (any margin above it does; none at or below it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Equivalence {
    /// mean(x) - mean(y).
    pub difference: f64,
    /// Welch-Satterthwaite degrees of freedom.
    pub df: f64,
    /// The 90% Welch confidence interval of the difference (for alpha = 0.05), as
    /// `scipy.stats.ttest_ind(x, y, equal_var=False).confidence_interval(0.90)` gives it.
    pub ci90: (f64, f64),
    /// The smallest equivalence margin: max(-ci90.0, ci90.1), in the samples' unit.
    pub smallest_margin: f64,
    /// `smallest_margin` as a share of |mean(y)| (AFPO's mean efficacy); `None` when it is 0.
    pub smallest_margin_share: Option<f64>,
    /// `smallest_margin` in units of the pooled standard deviation sqrt((s_x^2 + s_y^2) / 2),
    /// a standardized mean difference (Cohen's d).
    pub smallest_margin_d: f64,
}

/// The mean difference, Welch's standard error and degrees of freedom of `x` against `y`;
/// `None` for a sample of fewer than 2 values, a value that is not finite, or no spread.
fn welch(x: &[f64], y: &[f64]) -> Option<(f64, f64, f64, f64, f64)> {
    let mx = stats::moments(x)?;
    let my = stats::moments(y)?;
    if !x.iter().chain(y).all(|v| v.is_finite()) {
        return None;
    }
    let (sx, sy) = (mx.std?, my.std?);
    let (vx, vy) = (sx.powi(2) / mx.n as f64, sy.powi(2) / my.n as f64);
    let se = (vx + vy).sqrt();
    if se == 0.0 {
        return None;
    }
    let df = (vx + vy).powi(2) / (vx.powi(2) / (mx.n - 1) as f64 + vy.powi(2) / (my.n - 1) as f64);
    let pooled = ((sx.powi(2) + sy.powi(2)) / 2.0).sqrt();
    Some((mx.mean - my.mean, se, df, pooled, my.mean))
}

/// The equivalence reading of `x` against `y` ([`Equivalence`]); `None` as for [`tost_welch`].
pub fn equivalence_bound(x: &[f64], y: &[f64]) -> Option<Equivalence> {
    let (difference, se, df, pooled, mean_y) = welch(x, y)?;
    let t = StudentsT::new(0.0, 1.0, df).ok()?;
    let half = t.inverse_cdf(1.0 - EQUIVALENCE_ALPHA) * se;
    let ci90 = (difference - half, difference + half);
    let smallest_margin = (-ci90.0).max(ci90.1);
    Some(Equivalence {
        difference,
        df,
        ci90,
        smallest_margin,
        smallest_margin_share: (mean_y != 0.0).then(|| smallest_margin / mean_y.abs()),
        smallest_margin_d: smallest_margin / pooled,
    })
}

/// TOST of `x` against `y` at `margin` (> 0), with Welch's t tests as
/// `scipy.stats.ttest_ind(x + margin, y, equal_var=False, alternative="greater")` and
/// `ttest_ind(x - margin, y, equal_var=False, alternative="less")` compute them. `None` for a
/// sample of fewer than 2 values, a value that is not finite, no spread, or a margin that is
/// not positive.
pub fn tost_welch(x: &[f64], y: &[f64], margin: f64) -> Option<Tost> {
    let (difference, se, df, _, _) = welch(x, y)?;
    if margin.is_nan() || margin <= 0.0 {
        return None;
    }
    let t = StudentsT::new(0.0, 1.0, df).ok()?;
    let p_lower = t.sf((difference + margin) / se);
    let p_upper = t.cdf((difference - margin) / se);
    Some(Tost {
        margin,
        difference,
        df,
        p_lower,
        p_upper,
        p: p_lower.max(p_upper),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_against_two_cannot_go_below_one_sixth() {
        let p = smallest_p(2, 2, Alternative::Less).unwrap();
        assert!((p - 1.0 / 6.0).abs() < 1e-15, "{p}");
        let e = effect(&[1.0, 2.0], &[3.0, 4.0], Alternative::Less, 0).unwrap();
        assert_eq!((e.common_language, e.cliffs_delta), (0.0, -1.0));
        assert_eq!(e.median_difference, -2.0);
        assert_eq!(e.smallest_p, p);
        assert_eq!(smallest_p(0, 3, Alternative::Greater), None);
    }

    #[test]
    fn medians_as_numpy() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), Some(2.5));
        assert_eq!(median(&[]), None);
    }

    #[test]
    fn the_bootstrap_is_seeded() {
        let x = [1.0, 2.5, 3.0, 4.5, 2.0];
        let y = [0.5, 1.0, 1.5, 0.0];
        let a = median_difference_ci95(&x, &y, 2_000, 3).unwrap();
        assert_eq!(median_difference_ci95(&x, &y, 2_000, 3), Some(a));
        assert_ne!(median_difference_ci95(&x, &y, 2_000, 4), Some(a));
        assert!(a.0 <= 1.5 && 1.5 <= a.1, "{a:?}");
        assert_eq!(median_difference_ci95(&[1.0], &y, 100, 0), None);
        assert_eq!(
            median_difference_ci95(&x, &[f64::INFINITY, 1.0], 100, 0),
            None
        );
    }

    #[test]
    fn tost_needs_spread_and_a_margin() {
        assert!(tost_welch(&[1.0, 2.0], &[1.0, 2.0], 0.0).is_none());
        assert!(tost_welch(&[1.0, 1.0], &[1.0, 1.0], 1.0).is_none());
        let e = tost_welch(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0], 10.0).unwrap();
        assert!(e.p < 0.01 && e.difference == 0.0, "{e:?}");
        assert!(equivalence_bound(&[1.0, 1.0], &[1.0, 1.0]).is_none());
    }

    #[test]
    fn the_smallest_margin_is_where_tost_turns() {
        let x = [4.0, 5.5, 3.25, 6.0, 5.0, 4.75];
        let y = [5.0, 6.5, 4.0, 7.25, 5.5];
        let b = equivalence_bound(&x, &y).unwrap();
        assert!(b.ci90.0 < b.difference && b.difference < b.ci90.1, "{b:?}");
        let at = tost_welch(&x, &y, b.smallest_margin).unwrap();
        assert!((at.p - EQUIVALENCE_ALPHA).abs() < 1e-9, "{at:?}");
        assert!(tost_welch(&x, &y, b.smallest_margin * 1.01).unwrap().p < EQUIVALENCE_ALPHA);
        assert!(tost_welch(&x, &y, b.smallest_margin * 0.99).unwrap().p > EQUIVALENCE_ALPHA);
    }
}
