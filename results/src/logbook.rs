//! A trial's logbook: one row per generation describing its parents (the survivors of that
//! generation's selection), computed by one pure function, [`logbook_row`], from the rows of
//! `generations.csv`. The coordinator appends a row to `logbook.csv` after every generation; the
//! report recomputes the same rows for runs written before the file existed.
//!
//! Per objective (efficacy, predictability, age) the row has the minimum, median, mean, maximum
//! and population standard deviation (divisor n) over the parents whose value is finite;
//! `nonfinite` counts the parents whose efficacy or predictability is not (a diverged robot, a
//! failed fit). Predictability is PRECOG's training predictability and blank for AFPO. The front
//! is the parents' non-dominated set in the method's two objectives ([`crate::pareto`]: PRECOG
//! efficacy and predictability, AFPO efficacy and age, NaN read as the worst value), and its
//! hypervolume is measured from the method's fixed [`reference()`] point.

use serde::{Deserialize, Serialize};

use crate::float;
use crate::method::{Method, SecondObjective};
use crate::pareto::{Objectives, non_dominated};
use crate::rows::SurvivorRow;

/// Header of `logbook.csv`.
pub const LOGBOOK_HEADER: &str = "generation,evaluations,parents,front_size,hypervolume,nonfinite,efficacy_min,efficacy_median,efficacy_mean,efficacy_max,efficacy_std,predictability_min,predictability_median,predictability_mean,predictability_max,predictability_std,age_min,age_median,age_mean,age_max,age_std";

/// The age (generations) of AFPO's hypervolume reference point: the front's area is measured in
/// metres times generations below this age.
pub const AFPO_REFERENCE_AGE: f64 = 100.0;

/// The hypervolume reference point of `method`, as `(efficacy, second objective)` in the
/// maximised form selection sees (AFPO's second objective is minus the age):
///
/// - PRECOG: efficacy 0 m, predictability 0 (a robot that walks backwards, or whose path the
///   equations predict no better than its mean, adds nothing);
/// - AFPO: efficacy 0 m, age [`AFPO_REFERENCE_AGE`] generations.
pub const fn reference(method: Method) -> (f64, f64) {
    match method.spec().second {
        SecondObjective::Predictability => (0.0, 0.0),
        SecondObjective::Age => (0.0, -AFPO_REFERENCE_AGE),
    }
}

/// The area of objective space (both objectives maximised) that `points` dominate and that
/// dominates `reference`. Points not strictly better than the reference in both objectives
/// (`-inf` and NaN included) add nothing; no such point gives 0.
pub fn hypervolume(points: &[(f64, f64)], reference: (f64, f64)) -> f64 {
    let (ra, rb) = reference;
    let mut inside: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|&(a, b)| a > ra && b > rb && a.is_finite() && b.is_finite())
        .collect();
    // By efficacy, best first; each point adds the strip above the best second objective so far.
    inside.sort_by(|p, q| q.0.total_cmp(&p.0).then(q.1.total_cmp(&p.1)));
    let mut area = 0.0;
    let mut covered = rb;
    for (a, b) in inside {
        if b > covered {
            area += (a - ra) * (b - covered);
            covered = b;
        }
    }
    area
}

/// Minimum, median, mean, maximum and population standard deviation of the finite `values`;
/// `None` when none is finite.
fn stats(values: impl IntoIterator<Item = f64>) -> [Option<f64>; 5] {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return [None; 5];
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n.is_multiple_of(2) {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    } else {
        v[n / 2]
    };
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
    [
        Some(v[0]),
        Some(median),
        Some(mean),
        Some(v[n - 1]),
        Some(var.sqrt()),
    ]
}

/// One generation of a trial's logbook: a row of `logbook.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogbookRow {
    /// The generation (0 = the initial population).
    pub generation: u32,
    /// Robots evaluated in generations 0 to this one.
    pub evaluations: u64,
    /// Parents after this generation's selection.
    pub parents: u32,
    /// Size of the parents' non-dominated set.
    pub front_size: u32,
    /// Hypervolume of that front from the method's [`reference()`] point.
    #[serde(serialize_with = "float::cell::serialize")]
    pub hypervolume: f64,
    /// Parents whose efficacy or predictability is not finite.
    pub nonfinite: u32,
    /// Smallest finite efficacy, metres.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub efficacy_min: Option<f64>,
    /// Median finite efficacy.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub efficacy_median: Option<f64>,
    /// Mean finite efficacy.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub efficacy_mean: Option<f64>,
    /// Largest finite efficacy.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub efficacy_max: Option<f64>,
    /// Population standard deviation of the finite efficacies.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub efficacy_std: Option<f64>,
    /// Smallest finite predictability (PRECOG only).
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub predictability_min: Option<f64>,
    /// Median finite predictability.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub predictability_median: Option<f64>,
    /// Mean finite predictability.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub predictability_mean: Option<f64>,
    /// Largest finite predictability.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub predictability_max: Option<f64>,
    /// Population standard deviation of the finite predictabilities.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub predictability_std: Option<f64>,
    /// Youngest parent's age, generations.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub age_min: Option<f64>,
    /// Median age.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub age_median: Option<f64>,
    /// Mean age.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub age_mean: Option<f64>,
    /// Oldest parent's age.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub age_max: Option<f64>,
    /// Population standard deviation of the ages.
    #[serde(default, serialize_with = "float::cell::option::serialize")]
    pub age_std: Option<f64>,
}

/// The logbook row of `generation` of a `method` trial from its `parents` (that generation's
/// rows of `generations.csv`), after `evaluations` robots were evaluated in all.
pub fn logbook_row(
    method: Method,
    generation: u32,
    evaluations: u64,
    parents: &[SurvivorRow],
) -> LogbookRow {
    let second = method.spec().second;
    let points: Vec<Objectives> = parents
        .iter()
        .map(|p| {
            let b = match second {
                SecondObjective::Predictability => p.predictability.unwrap_or(f64::NEG_INFINITY),
                SecondObjective::Age => -f64::from(p.age),
            };
            Objectives::new(p.id, p.efficacy, b)
        })
        .collect();
    let front: Vec<(f64, f64)> = non_dominated(&points)
        .into_iter()
        .map(|i| (points[i].a, points[i].b))
        .collect();
    let nonfinite = parents
        .iter()
        .filter(|p| !p.efficacy.is_finite() || p.predictability.is_some_and(|v| !v.is_finite()))
        .count() as u32;
    let [e_min, e_med, e_mean, e_max, e_std] = stats(parents.iter().map(|p| p.efficacy));
    let [p_min, p_med, p_mean, p_max, p_std] =
        stats(parents.iter().filter_map(|p| p.predictability));
    let [a_min, a_med, a_mean, a_max, a_std] = stats(parents.iter().map(|p| f64::from(p.age)));
    LogbookRow {
        generation,
        evaluations,
        parents: parents.len() as u32,
        front_size: front.len() as u32,
        hypervolume: hypervolume(&front, reference(method)),
        nonfinite,
        efficacy_min: e_min,
        efficacy_median: e_med,
        efficacy_mean: e_mean,
        efficacy_max: e_max,
        efficacy_std: e_std,
        predictability_min: p_min,
        predictability_median: p_med,
        predictability_mean: p_mean,
        predictability_max: p_max,
        predictability_std: p_std,
        age_min: a_min,
        age_median: a_med,
        age_mean: a_mean,
        age_max: a_max,
        age_std: a_std,
    }
}

/// The logbook of a whole trial from its `generations.csv` rows (in file order) and the
/// generation every evaluated robot was born in: one row per generation present, as the
/// coordinator writes them.
pub fn logbook(method: Method, survivors: &[SurvivorRow], born: &[u32]) -> Vec<LogbookRow> {
    let mut rows = Vec::new();
    let mut start = 0;
    while start < survivors.len() {
        let g = survivors[start].generation;
        let end = start
            + survivors[start..]
                .iter()
                .take_while(|s| s.generation == g)
                .count();
        let evaluations = born.iter().filter(|&&b| b <= g).count() as u64;
        rows.push(logbook_row(method, g, evaluations, &survivors[start..end]));
        start = end;
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parent(id: u64, efficacy: f64, predictability: Option<f64>, age: u32) -> SurvivorRow {
        SurvivorRow {
            generation: 3,
            id,
            efficacy,
            predictability,
            age,
        }
    }

    #[test]
    fn hypervolume_of_a_staircase() {
        // Two points: (3, 1) and (1, 2) over (0, 0): 3*1 + 1*(2-1) = 4.
        assert_eq!(hypervolume(&[(3.0, 1.0), (1.0, 2.0)], (0.0, 0.0)), 4.0);
        // A dominated point and points outside the reference add nothing.
        let with_extra = [
            (3.0, 1.0),
            (1.0, 2.0),
            (0.5, 0.5),
            (-1.0, 5.0),
            (f64::NEG_INFINITY, 9.0),
            (9.0, f64::NEG_INFINITY),
            (f64::NAN, 1.0),
        ];
        assert_eq!(hypervolume(&with_extra, (0.0, 0.0)), 4.0);
        assert_eq!(hypervolume(&[], (0.0, 0.0)), 0.0);
        // AFPO's form: minus the age against minus the reference age.
        assert_eq!(hypervolume(&[(2.0, -10.0)], (0.0, -100.0)), 180.0);
    }

    #[test]
    fn precog_row_statistics_and_front() {
        let parents = [
            parent(1, 1.0, Some(0.5), 0),
            parent(2, 3.0, Some(0.25), 2),
            parent(3, 2.0, Some(0.1), 4),
            parent(4, f64::NEG_INFINITY, Some(f64::NEG_INFINITY), 1),
        ];
        let r = logbook_row(Method::Precog, 3, 40, &parents);
        assert_eq!(r.parents, 4);
        assert_eq!(r.evaluations, 40);
        assert_eq!(r.nonfinite, 1);
        // Front: robots 1 and 2 (3 is dominated by 2; 4 by everyone).
        assert_eq!(r.front_size, 2);
        assert_eq!(r.hypervolume, 3.0 * 0.25 + 1.0 * 0.25);
        assert_eq!(r.efficacy_min, Some(1.0));
        assert_eq!(r.efficacy_median, Some(2.0));
        assert_eq!(r.efficacy_mean, Some(2.0));
        assert_eq!(r.efficacy_max, Some(3.0));
        assert_eq!(r.efficacy_std, Some((2.0f64 / 3.0).sqrt()));
        assert_eq!(r.predictability_median, Some(0.25));
        assert_eq!(r.age_median, Some(1.5));
        assert_eq!(r.age_max, Some(4.0));
    }

    #[test]
    fn afpo_row_has_no_predictability_and_fronts_on_age() {
        let parents = [
            parent(1, 1.0, None, 0),
            parent(2, 3.0, None, 5),
            parent(3, 2.0, None, 7),
        ];
        let r = logbook_row(Method::Afpo, 3, 10, &parents);
        assert_eq!(r.predictability_mean, None);
        assert_eq!(r.front_size, 2);
        assert_eq!(r.hypervolume, 3.0 * 95.0 + 1.0 * 5.0);
        assert_eq!(r.nonfinite, 0);
    }

    #[test]
    fn all_nonfinite_leaves_the_statistics_blank() {
        let parents = [parent(1, f64::NEG_INFINITY, Some(f64::NAN), 0)];
        let r = logbook_row(Method::Precog, 0, 1, &parents);
        assert_eq!(r.efficacy_mean, None);
        assert_eq!(r.predictability_max, None);
        assert_eq!(r.hypervolume, 0.0);
        assert_eq!(r.front_size, 1);
        assert_eq!(r.nonfinite, 1);
    }

    #[test]
    fn a_trial_logbook_has_one_row_per_generation() {
        let mut survivors = Vec::new();
        for g in 0..3 {
            for id in 0..2 {
                survivors.push(SurvivorRow {
                    generation: g,
                    ..parent(id + 10 * u64::from(g), 1.0 + f64::from(g), Some(0.5), g)
                });
            }
        }
        let born = [0, 0, 1, 1, 2, 2];
        let rows = logbook(Method::Precog, &survivors, &born);
        assert_eq!(rows.len(), 3);
        assert_eq!(
            rows.iter().map(|r| r.evaluations).collect::<Vec<_>>(),
            vec![2, 4, 6]
        );
        assert_eq!(rows[2].efficacy_max, Some(3.0));
        let header = crate::store::csv_text([&rows[0]]).unwrap();
        assert_eq!(header.split(',').count(), LOGBOOK_HEADER.split(',').count());
    }
}
