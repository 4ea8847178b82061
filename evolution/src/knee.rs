//! The knee step (`docs/model.md`, "The robot chosen from each trial"; `docs/knee.md`) as the authors ran it: the kneedle
//! algorithm (Satopaa et al. 2011) exactly as the Python package `kneed` computes it for
//! `S = 1.0`, `curve = "concave"`, `interp_method = "interp1d"`, offline (the same normalisation,
//! difference curve, local extrema as `scipy.signal.argrelextrema` with clipped ends, threshold
//! from numpy's pairwise mean, first-knee rule), in the two releases that differ on it, and the
//! authors' use of its answer (non-finite y read as -1, the knee robot found by its values, the
//! highest efficacy when there is no knee). Fixtures from both releases check it.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// Which way the curve runs as x grows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// y grows with x (AFPO: age along efficacy).
    Increasing,
    /// y falls as x grows (PRECOG: predictability along efficacy).
    Decreasing,
}

/// The `kneed` release whose arithmetic kneedle follows. They differ on decreasing curves (0.8.5
/// reverses y but leaves x as it is; 0.9 also mirrors x) and after a local minimum of the
/// difference curve (0.8.5 keeps looking with a threshold of 0; 0.9 pauses until the next local
/// maximum), and 0.8.5 reports no knee y for a knee at x = 0.0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum KneedVersion {
    /// `kneed` 0.8.5, the release the authors' analysis ran with (May 2025).
    #[default]
    #[serde(rename = "kneed-0.8.5")]
    Kneed085,
    /// `kneed` 0.9.
    #[serde(rename = "kneed-0.9")]
    Kneed09,
}

impl KneedVersion {
    /// Every version, in the order of their names.
    pub const ALL: [KneedVersion; 2] = [KneedVersion::Kneed085, KneedVersion::Kneed09];

    /// The name used in configs and `manifest.json`.
    pub fn name(self) -> &'static str {
        match self {
            KneedVersion::Kneed085 => "kneed-0.8.5",
            KneedVersion::Kneed09 => "kneed-0.9",
        }
    }
}

impl fmt::Display for KneedVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is not a [`KneedVersion`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown knee method {0:?}: expected kneed-0.8.5 or kneed-0.9")]
pub struct UnknownKneedVersion(pub String);

impl FromStr for KneedVersion {
    type Err = UnknownKneedVersion;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        KneedVersion::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| UnknownKneedVersion(s.to_string()))
    }
}

/// The index of `kneed`'s knee (its `knee` attribute) of the concave curve `(x, y)`, x
/// ascending, or `None` when `kneed` finds none. Fewer than two points have no knee (`kneed`
/// 0.8.5 raises on them, 0.9 divides by zero).
pub fn kneedle(x: &[f64], y: &[f64], direction: Direction, version: KneedVersion) -> Option<usize> {
    let n = x.len();
    if n < 2 || y.len() != n {
        return None;
    }
    let xn = normalize(x);
    let yn = normalize(y);
    let (xd, yd): (Vec<f64>, Vec<f64>) = match (direction, version) {
        (Direction::Increasing, _) => (xn, yn),
        (Direction::Decreasing, KneedVersion::Kneed085) => (xn, yn.into_iter().rev().collect()),
        (Direction::Decreasing, KneedVersion::Kneed09) => (
            xn.iter().rev().map(|v| 1.0 - v).collect(),
            yn.into_iter().rev().collect(),
        ),
    };
    let diff: Vec<f64> = yd.iter().zip(&xd).map(|(y, x)| y - x).collect();
    let maxima = extrema(&diff, |a, b| a >= b);
    let minima = extrema(&diff, |a, b| a <= b);
    let first = *maxima.first()?;
    let steps: Vec<f64> = xd.windows(2).map(|w| w[1] - w[0]).collect();
    let step = (pairwise_sum(&steps) / steps.len() as f64).abs();
    let mut next_max = 0;
    let mut threshold = f64::NAN;
    let mut threshold_index = first;
    let mut active = true;
    for i in first..n - 1 {
        if maxima.contains(&i) {
            threshold = diff[maxima[next_max]] - step;
            threshold_index = i;
            next_max += 1;
            active = true;
        }
        if minima.contains(&i) {
            threshold = 0.0;
            active = version == KneedVersion::Kneed085;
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

/// Which curve the knee step reads on an AFPO front (both increasing, concave).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum AfpoCurve {
    /// Efficacy as it grows with age: x = age, y = efficacy. The knee is where more age (more
    /// generations of the lineage) stops buying efficacy. The default: on the convex fronts that
    /// AFPO leaves (`docs/knee.md`) the other order always picks the youngest robot.
    #[default]
    #[serde(rename = "efficacy-over-age")]
    EfficacyOverAge,
    /// Age along efficacy: x = efficacy, y = age, the argument order of the authors' call.
    #[serde(rename = "age-over-efficacy")]
    AgeOverEfficacy,
}

impl AfpoCurve {
    /// Every curve, in the order of their names.
    pub const ALL: [AfpoCurve; 2] = [AfpoCurve::EfficacyOverAge, AfpoCurve::AgeOverEfficacy];

    /// The name used in configs and `manifest.json`.
    pub fn name(self) -> &'static str {
        match self {
            AfpoCurve::EfficacyOverAge => "efficacy-over-age",
            AfpoCurve::AgeOverEfficacy => "age-over-efficacy",
        }
    }
}

/// A name that is not an [`AfpoCurve`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown AFPO knee curve {0:?}: expected efficacy-over-age or age-over-efficacy")]
pub struct UnknownAfpoCurve(pub String);

impl FromStr for AfpoCurve {
    type Err = UnknownAfpoCurve;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        AfpoCurve::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| UnknownAfpoCurve(s.to_string()))
    }
}

/// The curve the knee step reads on a front.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Curve {
    /// PRECOG: x = efficacy, y = predictability, decreasing.
    Precog,
    /// AFPO: efficacy and age, increasing, in the given order.
    Afpo(AfpoCurve),
}

/// One member of a final Pareto front as the knee step sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontPoint {
    /// The robot id (higher = born later).
    pub id: u64,
    /// Task efficacy.
    pub efficacy: f64,
    /// The other objective: predictability (PRECOG) or age (AFPO).
    pub y: f64,
}

/// The robot the knee step picked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KneePick {
    /// Its id.
    pub id: u64,
    /// False when kneedle gave no knee and the highest-efficacy robot was taken.
    pub found: bool,
}

/// The authors' knee step on a Pareto front (any order): the points by the curve's x ascending
/// (equal x by id), a non-finite predictability read as -1, kneedle on the curve; the knee robot
/// is the first point holding `kneed`'s knee values (the knee's y and, decreasing, also its x);
/// without a knee (or, with 0.8.5, a knee at x exactly 0.0, which has no knee y) the
/// highest-efficacy robot, the first of equals in that order. `None` for an empty front.
pub fn pick(front: &[FrontPoint], curve: Curve, version: KneedVersion) -> Option<KneePick> {
    let coordinates = |p: &FrontPoint| match curve {
        Curve::Precog => (p.efficacy, if p.y.is_finite() { p.y } else { -1.0 }),
        Curve::Afpo(AfpoCurve::AgeOverEfficacy) => (p.efficacy, p.y),
        Curve::Afpo(AfpoCurve::EfficacyOverAge) => (p.y, p.efficacy),
    };
    let direction = match curve {
        Curve::Precog => Direction::Decreasing,
        Curve::Afpo(_) => Direction::Increasing,
    };
    let mut points = front.to_vec();
    points.sort_by(|a, b| {
        coordinates(a)
            .0
            .total_cmp(&coordinates(b).0)
            .then(a.id.cmp(&b.id))
    });
    let (x, y): (Vec<f64>, Vec<f64>) = points.iter().map(coordinates).unzip();
    let knee = kneedle(&x, &y, direction, version)
        .filter(|&k| version == KneedVersion::Kneed09 || x[k] != 0.0)
        .and_then(|k| {
            let knee_y = y[x.iter().position(|&v| v == x[k])?];
            (0..points.len())
                .find(|&i| y[i] == knee_y && (direction == Direction::Increasing || x[i] == x[k]))
        });
    match knee {
        Some(i) => Some(KneePick {
            id: points[i].id,
            found: true,
        }),
        None => {
            let best = points.iter().map(|p| p.efficacy).reduce(f64::max)?;
            let p = points
                .iter()
                .find(|p| p.efficacy == best)
                .or(points.last())?;
            Some(KneePick {
                id: p.id,
                found: false,
            })
        }
    }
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

    const BOTH: [KneedVersion; 2] = KneedVersion::ALL;
    const AGE_Y: Curve = Curve::Afpo(AfpoCurve::AgeOverEfficacy);

    fn points(xy: &[(f64, f64)]) -> Vec<FrontPoint> {
        xy.iter()
            .enumerate()
            .map(|(i, &(efficacy, y))| FrontPoint {
                id: 10 + i as u64,
                efficacy,
                y,
            })
            .collect()
    }

    #[test]
    fn textbook_concave_increasing() {
        // kneed's README example: y = -1/x + 5 style curve with a clear bend.
        let x: Vec<f64> = (1..=10).map(f64::from).collect();
        let y: Vec<f64> = x.iter().map(|v| 5.0 - 1.0 / v).collect();
        for v in BOTH {
            let k = kneedle(&x, &y, Direction::Increasing, v).unwrap();
            assert!(k <= 3, "{v}: knee at index {k}");
        }
    }

    #[test]
    fn straight_line_and_degenerate_inputs_have_no_knee() {
        let x: Vec<f64> = (0..10).map(f64::from).collect();
        for v in BOTH {
            assert_eq!(kneedle(&x, &x, Direction::Increasing, v), None);
            assert_eq!(kneedle(&[1.0], &[2.0], Direction::Decreasing, v), None);
            assert_eq!(kneedle(&[], &[], Direction::Decreasing, v), None);
            assert_eq!(kneedle(&x, &[3.0; 10], Direction::Increasing, v), None);
            assert_eq!(kneedle(&x, &x[..3], Direction::Increasing, v), None);
        }
    }

    #[test]
    fn versions_differ_after_a_minimum() {
        // A gently convex AFPO-like front (age along efficacy): the difference curve dips to a
        // minimum without crossing the first threshold, then rises. 0.8.5 keeps looking with
        // threshold 0 and reports the first point; 0.9 pauses after the minimum and finds none.
        let x: Vec<f64> = (0..8).map(f64::from).collect();
        let y = [0.0, 0.1, 0.2, 0.3, 0.45, 0.65, 0.82, 1.0];
        assert_eq!(
            kneedle(&x, &y, Direction::Increasing, KneedVersion::Kneed085),
            Some(0)
        );
        assert_eq!(
            kneedle(&x, &y, Direction::Increasing, KneedVersion::Kneed09),
            None
        );
    }

    #[test]
    fn pick_maps_non_finite_to_minus_one_and_falls_back_to_the_best() {
        // Two points never have a knee: the highest efficacy is taken.
        for v in BOTH {
            let two = points(&[(1.0, 0.9), (5.0, 0.2)]);
            assert_eq!(
                pick(&two, Curve::Precog, v),
                Some(KneePick {
                    id: 11,
                    found: false
                })
            );
            // One point: itself, not found.
            assert_eq!(
                pick(&two[..1], Curve::Precog, v),
                Some(KneePick {
                    id: 10,
                    found: false
                })
            );
            assert_eq!(pick(&[], AGE_Y, v), None);
        }
        // -inf predictability reads as -1, so the order of the y values is what kneed saw.
        let with_inf = points(&[
            (0.0, 1.0),
            (1.0, 0.99),
            (2.0, 0.98),
            (6.0, f64::NEG_INFINITY),
        ]);
        let as_minus_one = points(&[(0.0, 1.0), (1.0, 0.99), (2.0, 0.98), (6.0, -1.0)]);
        for v in BOTH {
            assert_eq!(
                pick(&with_inf, Curve::Precog, v),
                pick(&as_minus_one, Curve::Precog, v)
            );
        }
    }

    #[test]
    fn pick_is_independent_of_input_order() {
        let mut front = points(&[(0.5, 0.0), (3.0, 1.0), (3.8, 4.0), (3.9, 12.0), (4.7, 43.0)]);
        let forward = pick(&front, AGE_Y, KneedVersion::Kneed085);
        front.reverse();
        assert_eq!(pick(&front, AGE_Y, KneedVersion::Kneed085), forward);
        // This convex front's knee is its youngest point.
        assert_eq!(
            forward,
            Some(KneePick {
                id: 10,
                found: true
            })
        );
    }

    #[test]
    fn kneed_085_has_no_knee_y_at_efficacy_zero() {
        // The same front shifted so that the knee sits at x = 0.0: 0.8.5's `if self.knee:` is
        // false there, so the authors' script takes the highest efficacy; 0.9 keeps the knee.
        let front = points(&[(0.0, 0.0), (3.0, 1.0), (3.8, 4.0), (3.9, 12.0), (4.7, 43.0)]);
        assert_eq!(
            pick(&front, AGE_Y, KneedVersion::Kneed085),
            Some(KneePick {
                id: 14,
                found: false
            })
        );
        assert_eq!(
            pick(&front, AGE_Y, KneedVersion::Kneed09),
            Some(KneePick {
                id: 10,
                found: true
            })
        );
    }

    #[test]
    fn afpo_curves_on_a_final_afpo_front() {
        // The final front of AFPO trial 0 of a 50-generation, 25-parent run (2,000-step
        // episodes): convex in (efficacy, age). Read as age along efficacy, both releases pick
        // the youngest robot (the final generation's newcomer); read as efficacy along age, the
        // robot after which more age buys little efficacy.
        let front: Vec<FrontPoint> = [
            (1324, -0.050_241_500_139_236_45, 0.0),
            (1323, 3.361_336_469_650_268_6, 1.0),
            (1106, 4.850_590_229_034_424, 10.0),
            (1162, 5.430_787_086_486_816, 12.0),
            (773, 5.439_239_501_953_125, 26.0),
            (118, 5.567_678_928_375_244, 50.0),
        ]
        .into_iter()
        .map(|(id, efficacy, y)| FrontPoint { id, efficacy, y })
        .collect();
        for v in BOTH {
            assert_eq!(
                pick(&front, AGE_Y, v),
                Some(KneePick {
                    id: 1324,
                    found: true
                })
            );
            assert_eq!(
                pick(&front, Curve::Afpo(AfpoCurve::EfficacyOverAge), v),
                Some(KneePick {
                    id: 1162,
                    found: true
                })
            );
        }
        for c in AfpoCurve::ALL {
            assert_eq!(c.name().parse::<AfpoCurve>(), Ok(c));
        }
        assert_eq!(AfpoCurve::default(), AfpoCurve::EfficacyOverAge);
    }

    #[test]
    fn version_names_round_trip_and_bad_names_are_named() {
        for v in BOTH {
            assert_eq!(v.name().parse::<KneedVersion>(), Ok(v));
            let json = serde_json::to_string(&v).unwrap();
            assert_eq!(json, format!("\"{}\"", v.name()));
        }
        assert_eq!(KneedVersion::default(), KneedVersion::Kneed085);
        let e = "kneed-1.0".parse::<KneedVersion>().unwrap_err();
        assert!(e.to_string().contains("kneed-1.0"));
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
