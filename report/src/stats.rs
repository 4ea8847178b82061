//! The statistics of the paper: one-sided Mann-Whitney U tests (as `scipy.stats.mannwhitneyu`
//! computes them with its defaults) and 95% t-based confidence intervals of a mean.
//!
//! The quantile functions come from `statrs`, erfc and log-gamma from `libm` (statrs 0.19's erfc
//! is good to about 1e-10 relative, libm's to an ulp or two); `tests/report_stats.rs` checks the
//! tests and intervals built on them against scipy.

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, Normal, StudentsT};

/// The one-sided alternative hypothesis of a Mann-Whitney U test, about sample `x` versus `y`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Alternative {
    /// `x` is stochastically less than `y` (PRECOG's efficacy less than AFPO's).
    Less,
    /// `x` is stochastically greater than `y` (PRECOG's predictability greater than AFPO's).
    Greater,
}

/// How the p-value of a Mann-Whitney test was computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UMethod {
    /// The exact null distribution of U (no ties, and at least one sample of 8 or fewer).
    Exact,
    /// The normal approximation with tie correction and continuity correction.
    Asymptotic,
}

/// The result of a Mann-Whitney U test: `u` is the statistic of `x` (scipy's `statistic`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MannWhitney {
    /// U of the first sample: its rank sum minus n1 (n1 + 1) / 2.
    pub u: f64,
    /// The one-sided p-value.
    pub p: f64,
    /// Exact or normal approximation, chosen as scipy's `method="auto"` does.
    pub method: UMethod,
}

/// The exact distribution is counted in `i128`; above this many arrangements (C(n1 + n2, n1))
/// the counts could overflow, and the normal approximation is used instead. scipy would still go
/// exact there, but that takes a sample of at most 8 against one of about 100,000 values.
const EXACT_ARRANGEMENTS_LIMIT: f64 = 1e36;

/// One-sided Mann-Whitney U test of `x` against `y`, matching `scipy.stats.mannwhitneyu(x, y,
/// alternative=...)` with its defaults (`method="auto"`, `use_continuity=True`): exact when there
/// are no ties and not both samples are larger than 8, else the normal approximation with tie and
/// continuity correction. `None` when a sample is empty or holds a NaN. Infinite values (a failed
/// fit's predictability, -infinity) rank like any other value.
pub fn mann_whitney_u(x: &[f64], y: &[f64], alternative: Alternative) -> Option<MannWhitney> {
    let (n1, n2) = (x.len(), y.len());
    if n1 == 0 || n2 == 0 || x.iter().chain(y).any(|v| v.is_nan()) {
        return None;
    }
    let all: Vec<f64> = x.iter().chain(y).copied().collect();
    let (ranks, ties) = average_ranks(&all);
    let r1: f64 = ranks[..n1].iter().sum();
    let (n1f, n2f) = (n1 as f64, n2 as f64);
    let u1 = r1 - n1f * (n1f + 1.0) / 2.0;
    let u2 = n1f * n2f - u1;
    let u = match alternative {
        Alternative::Greater => u1,
        Alternative::Less => u2,
    };
    let has_ties = ties.iter().any(|&t| t > 1);
    let ln_gamma = libm::lgamma;
    let arrangements =
        (ln_gamma(n1f + n2f + 1.0) - ln_gamma(n1f + 1.0) - ln_gamma(n2f + 1.0)).exp();
    let exact = !(has_ties || n1 > 8 && n2 > 8) && arrangements < EXACT_ARRANGEMENTS_LIMIT;
    let p = if exact {
        exact_sf(u.round() as usize, n1, n2)
    } else {
        let n = n1f + n2f;
        let tie_term: f64 = ties
            .iter()
            .map(|&t| {
                let t = t as f64;
                t * t * t - t
            })
            .sum();
        let s = (n1f * n2f / 12.0 * ((n + 1.0) - tie_term / (n * (n - 1.0)))).sqrt();
        let z = (u - n1f * n2f / 2.0 - 0.5) / s;
        normal_sf(z)
    };
    Some(MannWhitney {
        u: u1,
        p: p.clamp(0.0, 1.0),
        method: if exact {
            UMethod::Exact
        } else {
            UMethod::Asymptotic
        },
    })
}

/// Ranks 1..n of `values` with ties given their average rank, and the size of every group of equal
/// values (1 for a value without ties).
fn average_ranks(values: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut ranks = vec![0.0; values.len()];
    let mut ties = Vec::new();
    let mut start = 0;
    while start < order.len() {
        let mut end = start + 1;
        while end < order.len() && values[order[end]] == values[order[start]] {
            end += 1;
        }
        // Positions start..end (0-based) hold ranks start+1..=end; their average:
        let rank = (start + 1 + end) as f64 / 2.0;
        for &i in &order[start..end] {
            ranks[i] = rank;
        }
        ties.push(end - start);
        start = end;
    }
    (ranks, ties)
}

/// P(U >= k) under the null hypothesis for samples of sizes `m` and `n` without ties.
///
/// The number of arrangements giving each U is the coefficient list of the Gaussian binomial
/// coefficient [m + n choose m]_q = prod_{i=1..m} (1 - q^(n+i)) / (1 - q^i), computed exactly in
/// integers.
fn exact_sf(k: usize, m: usize, n: usize) -> f64 {
    let (m, n) = (m.min(n), m.max(n));
    let max_u = m * n;
    if k > max_u {
        return 0.0;
    }
    let mut counts = vec![0i128; max_u + 1];
    counts[0] = 1;
    let mut degree = 0;
    for i in 1..=m {
        // Multiply by (1 - q^(n+i)), going down so every read is of the old polynomial.
        let shift = n + i;
        degree += n;
        for d in (shift..=degree + i).rev() {
            if d <= max_u {
                counts[d] -= counts[d - shift];
            }
        }
        // Divide by (1 - q^i): c[d] += c[d - i], going up; the division is exact, so this also
        // clears the terms above the new degree that the multiplication left.
        for d in i..=(degree + i).min(max_u) {
            counts[d] += counts[d - i];
        }
    }
    let total: i128 = counts.iter().sum();
    let tail: i128 = counts[k..].iter().sum();
    tail as f64 / total as f64
}

/// The standard normal survival function P(Z > z).
pub fn normal_sf(z: f64) -> f64 {
    if z.is_nan() {
        return f64::NAN;
    }
    0.5 * libm::erfc(z / std::f64::consts::SQRT_2)
}

/// The `q` quantile of Student's t distribution with `df` degrees of freedom; NaN when `df` is
/// not positive.
pub fn student_t_quantile(q: f64, df: f64) -> f64 {
    StudentsT::new(0.0, 1.0, df).map_or(f64::NAN, |d| d.inverse_cdf(q))
}

/// Mean, sample standard deviation and 95% confidence interval of a sample's mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moments {
    /// Number of values.
    pub n: usize,
    /// Arithmetic mean.
    pub mean: f64,
    /// Sample standard deviation (n - 1 in the denominator); `None` for fewer than 2 values.
    pub std: Option<f64>,
    /// 95% t interval of the mean, mean -/+ t(0.975, n - 1) std / sqrt(n), as
    /// `scipy.stats.t.interval(0.95, n - 1, loc=mean, scale=sem)`; `None` for fewer than 2 values.
    pub ci95: Option<(f64, f64)>,
}

/// The moments of `values`; `None` for an empty sample.
pub fn moments(values: &[f64]) -> Option<Moments> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return Some(Moments {
            n,
            mean,
            std: None,
            ci95: None,
        });
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let std = var.sqrt();
    let half = if std == 0.0 {
        0.0
    } else {
        student_t_quantile(0.975, (n - 1) as f64) * std / (n as f64).sqrt()
    };
    Some(Moments {
        n,
        mean,
        std: Some(std),
        ci95: Some((mean - half, mean + half)),
    })
}

/// The `p` quantile of the finite values, interpolated linearly between order statistics (numpy's
/// default); `None` when there are none.
pub fn quantile(values: &[f64], p: f64) -> Option<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let h = (v.len() - 1) as f64 * p.clamp(0.0, 1.0);
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    Some(v[lo] + (h - lo as f64) * (v[hi] - v[lo]))
}

/// The standard normal's quantile function: -infinity at 0, +infinity at 1.
pub fn normal_quantile(q: f64) -> f64 {
    if q <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if q >= 1.0 {
        return f64::INFINITY;
    }
    Normal::standard().inverse_cdf(q)
}

/// The bootstraps' random stream: SplitMix64, the same on every machine (and easy to rewrite in
/// a reference script).
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// The stream of `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    /// The next 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// An index below `n`: the top 53 bits as a fraction of 2^53, times `n`, rounded down.
    pub fn index(&mut self, n: usize) -> usize {
        ((u128::from(self.next_u64() >> 11) * n as u128) >> 53) as usize
    }
}

/// Resamples a bootstrap draws.
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;

/// The 95% bias-corrected and accelerated (BCa) bootstrap interval of the mean of `values`, as
/// `scikits.bootstrap.ci(data, statfunction=np.mean)` computes it by default (10,000 resamples,
/// alpha 0.05, BCa): `resamples` means of `values` drawn with replacement from a SplitMix64
/// stream seeded by `seed` (so the interval is the same on every machine), the bias correction
/// from the share of them below the mean, the acceleration from the jackknife. `None` for fewer
/// than 2 values or when every value is equal (no interval).
pub fn bootstrap_mean_ci(values: &[f64], resamples: usize, seed: u64) -> Option<(f64, f64)> {
    let n = values.len();
    if n < 2 || resamples == 0 || values.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if values.iter().all(|v| *v == values[0]) {
        return None;
    }
    let mut rng = SplitMix64::new(seed);
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| {
            let sum: f64 = (0..n).map(|_| values[rng.index(n)]).sum();
            sum / n as f64
        })
        .collect();
    means.sort_by(f64::total_cmp);
    let below = means.iter().filter(|m| **m < mean).count() as f64 / resamples as f64;
    let z0 = normal_quantile(below);
    let total: f64 = values.iter().sum();
    let jack: Vec<f64> = values
        .iter()
        .map(|v| (total - v) / (n - 1) as f64)
        .collect();
    let jmean = jack.iter().sum::<f64>() / n as f64;
    let num: f64 = jack.iter().map(|j| (jmean - j).powi(3)).sum();
    let den: f64 = jack
        .iter()
        .map(|j| (jmean - j).powi(2))
        .sum::<f64>()
        .powf(1.5);
    let a = if den > 0.0 { num / (6.0 * den) } else { 0.0 };
    let at = |alpha: f64| {
        let z = normal_quantile(alpha);
        let p = 1.0 - normal_sf(z0 + (z0 + z) / (1.0 - a * (z0 + z)));
        let i = (p * (resamples - 1) as f64).round() as usize;
        means[i.min(resamples - 1)]
    };
    if !z0.is_finite() {
        return None;
    }
    Some((at(0.025), at(0.975)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_average_ties() {
        let (r, t) = average_ranks(&[3.0, 1.0, 3.0, 2.0]);
        assert_eq!(r, vec![3.5, 1.0, 3.5, 2.0]);
        assert_eq!(t, vec![1, 1, 2]);
    }

    #[test]
    fn exact_distribution_sums_and_is_symmetric() {
        // m = 2, n = 2: U in 0..=4 with counts 1,1,2,1,1 (6 arrangements).
        assert!((exact_sf(0, 2, 2) - 1.0).abs() < 1e-15);
        assert!((exact_sf(3, 2, 2) - 2.0 / 6.0).abs() < 1e-15);
        assert!((exact_sf(2, 2, 2) - 4.0 / 6.0).abs() < 1e-15);
        assert_eq!(exact_sf(5, 2, 2), 0.0);
    }

    #[test]
    fn special_functions_known_values() {
        assert!((normal_sf(0.0) - 0.5).abs() < 1e-16);
        assert!((normal_sf(1.959_963_984_540_054) - 0.025).abs() < 1e-15);
        assert!((normal_sf(-1.0) - 0.841_344_746_068_542_9).abs() < 1e-15);
        assert!((student_t_quantile(0.975, 1.0) - 12.706_204_736_174_7).abs() < 1e-9);
    }

    #[test]
    fn quantiles_interpolate_as_numpy_does() {
        let v = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(quantile(&v, 0.5), Some(2.5));
        assert_eq!(quantile(&v, 0.25), Some(1.75));
        assert_eq!(quantile(&v, 0.75), Some(3.25));
        assert_eq!(quantile(&[7.0], 0.25), Some(7.0));
        assert_eq!(quantile(&[], 0.5), None);
    }

    #[test]
    fn normal_quantile_inverts_the_cdf() {
        for q in [1e-6, 0.01, 0.025, 0.3, 0.5, 0.8, 0.975, 0.999] {
            let x = normal_quantile(q);
            assert!(
                ((1.0 - normal_sf(x)) - q).abs() < 1e-12 * q.max(1e-3),
                "q {q}: {x}"
            );
        }
        assert!((normal_quantile(0.975) - 1.959963984540054).abs() < 1e-9);
    }

    #[test]
    fn bootstrap_interval_is_seeded_and_covers_the_mean() {
        let v: Vec<f64> = (0..30).map(|i| f64::from(i).sin() * 3.0 + 10.0).collect();
        let mean = v.iter().sum::<f64>() / 30.0;
        let (lo, hi) = bootstrap_mean_ci(&v, BOOTSTRAP_RESAMPLES, 7).unwrap();
        assert!(lo < mean && mean < hi, "{lo} {mean} {hi}");
        // About the normal interval of the mean: 1.96 s / sqrt(n).
        let s = moments(&v).unwrap().std.unwrap();
        let half = 1.96 * s / 30f64.sqrt();
        assert!(
            ((hi - lo) / 2.0 - half).abs() < 0.15 * half,
            "{lo} {hi} vs +-{half}"
        );
        assert_eq!(
            bootstrap_mean_ci(&v, BOOTSTRAP_RESAMPLES, 7),
            Some((lo, hi))
        );
        assert_ne!(bootstrap_mean_ci(&v, 500, 8), Some((lo, hi)));
        assert_eq!(bootstrap_mean_ci(&[1.0], 100, 0), None);
        assert_eq!(bootstrap_mean_ci(&[2.0, 2.0], 100, 0), None);
    }

    #[test]
    fn moments_of_small_samples() {
        assert!(moments(&[]).is_none());
        let one = moments(&[2.0]).unwrap();
        assert_eq!((one.mean, one.std, one.ci95), (2.0, None, None));
        let flat = moments(&[3.0, 3.0]).unwrap();
        assert_eq!(flat.ci95, Some((3.0, 3.0)));
    }

    #[test]
    fn empty_or_nan_samples_give_no_test() {
        assert!(mann_whitney_u(&[], &[1.0], Alternative::Less).is_none());
        assert!(mann_whitney_u(&[f64::NAN], &[1.0], Alternative::Less).is_none());
    }
}
