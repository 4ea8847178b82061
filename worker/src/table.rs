//! The CSV tables the worker writes (`trajectory.csv`, `predicted.csv`), every float in the one
//! policy of [`sim_core::float`], as in the run's own files.

use sim_core::float::text;

/// A CSV table: `header`, then one line per row of `step` and the columns' values at that row.
pub fn csv<S: AsRef<str>>(
    header: &str,
    steps: impl IntoIterator<Item = S>,
    columns: &[&[f64]],
) -> String {
    let mut out = format!("{header}\n");
    for (i, step) in steps.into_iter().enumerate() {
        out.push_str(step.as_ref());
        for c in columns {
            out.push(',');
            out.push_str(&text(c[i]));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_follow_the_policy() {
        let t = csv(
            "step,x,y",
            ["0", "1"],
            &[&[1.0, f64::NAN], &[0.1, f64::NEG_INFINITY]],
        );
        assert_eq!(t, "step,x,y\n0,1.0,0.1\n1,NaN,-inf\n");
    }
}
