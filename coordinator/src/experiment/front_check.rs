//! The final front's re-evaluation checked against the rows it replaces. A front robot's row (the
//! efficacy and fit that `front.csv` and `knee.json` publish) may come from an unverified remote
//! summary; its re-evaluation for the paths is always verified. Evaluation is deterministic, so
//! the two must agree bit for bit: a row that does not is a lie the verification sample missed,
//! and the worker that gave it is treated as caught (quarantined, its steps redone).

use std::fmt;

use results::{EvaluationRow, FitSummary};

use crate::experiment::evaluator::Outcome;

/// A front robot whose row disagrees with its verified re-evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct Mismatch {
    /// The robot.
    pub robot: u64,
    /// The first field that differs, with both values.
    pub field: &'static str,
    /// The row's value.
    pub row: String,
    /// The re-evaluation's value.
    pub verified: String,
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "robot {}: {} is {} in its row but {} on a verified re-evaluation",
            self.robot, self.field, self.row, self.verified
        )
    }
}

fn bits(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits()
}

fn opt_bits(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (Some(a), Some(b)) => bits(a, b),
        (None, None) => true,
        _ => false,
    }
}

/// The first field of `row` that `outcome` contradicts: the efficacy and divergence always, and
/// the fit when `fitted` (the row was selected with a fit made at birth).
fn first_difference(
    row: &EvaluationRow,
    outcome: &Outcome,
    fitted: bool,
) -> Option<(&'static str, String, String)> {
    let e = &outcome.evaluation;
    if !bits(row.efficacy, e.efficacy) {
        return Some(("efficacy", row.efficacy.to_string(), e.efficacy.to_string()));
    }
    if row.diverged != e.diverged {
        return Some(("diverged", row.diverged.to_string(), e.diverged.to_string()));
    }
    if !fitted {
        return None;
    }
    let verified = e.fit.as_ref().map(FitSummary::from);
    let show = |f: &Option<FitSummary>| match f {
        Some(f) => format!(
            "{} (R^2 {} / {}, x = {}, y = {})",
            f.predictability, f.r2_x, f.r2_y, f.eq_x, f.eq_y
        ),
        None => "none".to_string(),
    };
    let same = match (&row.fit, &verified) {
        (Some(a), Some(b)) => {
            bits(a.predictability, b.predictability)
                && bits(a.r2_x, b.r2_x)
                && bits(a.r2_y, b.r2_y)
                && a.eq_x == b.eq_x
                && a.eq_y == b.eq_y
                && (a.complexity_x, a.length_x, a.complexity_y, a.length_y)
                    == (b.complexity_x, b.length_x, b.complexity_y, b.length_y)
                && opt_bits(a.holdout_predictability, b.holdout_predictability)
        }
        (None, None) => true,
        _ => false,
    };
    (!same).then(|| ("fit", show(&row.fit), show(&verified)))
}

/// Every front row (in the order of the outcomes) that its re-evaluation contradicts. `fitted`:
/// the rows' fits were made at birth and are published as they are (PRECOG), so they are
/// compared too; otherwise only the efficacy and divergence.
pub fn mismatches<'a>(
    rows: impl IntoIterator<Item = &'a EvaluationRow>,
    outcomes: &[Outcome],
    fitted: bool,
) -> Vec<Mismatch> {
    rows.into_iter()
        .zip(outcomes)
        .filter_map(|(row, o)| {
            first_difference(row, o, fitted).map(|(field, row_value, verified)| Mismatch {
                robot: row.id,
                field,
                row: row_value,
                verified,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use precog_proto::digest::PathDigest;
    use sim_core::{Evaluation, Trajectory};

    fn outcome(efficacy: f64) -> Outcome {
        Outcome {
            evaluation: Evaluation {
                efficacy,
                fit: None,
                trajectory: Trajectory {
                    x: Vec::new(),
                    y: Vec::new(),
                    z: Vec::new(),
                    touch: Vec::new(),
                    steps: 0,
                },
                diverged: false,
                sim_seconds: 0.0,
                regression_seconds: 0.0,
            },
            digest: PathDigest {
                trajectory: [0; 32],
                predicted: None,
            },
            worker: "honest".into(),
        }
    }

    fn row(id: u64, efficacy: f64) -> EvaluationRow {
        EvaluationRow {
            id,
            parent_id: None,
            generation: 0,
            age: 0,
            efficacy,
            fit: None,
            diverged: false,
        }
    }

    #[test]
    fn a_row_that_differs_in_one_bit_is_a_mismatch() {
        let rows = [row(1, 0.5), row(2, 50.0)];
        let outcomes = [outcome(0.5), outcome(-0.81)];
        let found = mismatches(&rows, &outcomes, false);
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!((found[0].robot, found[0].field), (2, "efficacy"));
        assert!(found[0].to_string().contains("50"), "{}", found[0]);
        let next = f64::from_bits(0.5f64.to_bits() + 1);
        assert_eq!(mismatches(&rows[..1], &[outcome(next)], false).len(), 1);
        assert!(mismatches(&rows[..1], &outcomes[..1], true).is_empty());
    }

    #[test]
    fn a_fit_the_row_has_but_the_re_evaluation_lacks_is_a_mismatch() {
        let mut r = row(3, 1.0);
        r.fit = Some(FitSummary {
            predictability: 0.9,
            r2_x: 0.9,
            r2_y: 0.9,
            eq_x: "t".into(),
            eq_y: "0".into(),
            complexity_x: 1,
            length_x: 1,
            complexity_y: 1,
            length_y: 1,
            holdout_predictability: None,
        });
        let found = mismatches([&r], &[outcome(1.0)], true);
        assert_eq!(found[0].field, "fit");
        // AFPO's rows carry no fit from birth: only the efficacy is compared.
        assert!(mismatches([&r], &[outcome(1.0)], false).is_empty());
    }
}
