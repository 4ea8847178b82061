//! The run-level tidy table: every evaluated robot of every trial in one file,
//! `DIR/report/evaluations.csv`, one row per robot with `method` and `trial` columns, and its
//! schema `DIR/report/evaluations.json` (the table's [`FORMAT`], each column's meaning and the
//! pandas dtype that loads it). The report writes it from the trial files, so every run has one,
//! older runs included.
//!
//! Ids load as integers: `parent_id` is `-1` for a robot with no parent (the random initial
//! population, AFPO's newcomers) instead of a blank cell, which pandas would read as a float
//! column. The equation sizes are blank where nothing was fitted (AFPO, diverged robots); the
//! schema gives them pandas' nullable `Int64`. Parquet is not written: the Rust Parquet writer
//! (`parquet` with `arrow`) would add the largest dependency tree of the workspace for a table
//! that pandas, polars and R read from CSV in well under a second.

use serde::Serialize;

use crate::ReportError;
use crate::figure::{Out, Row, Section};
use crate::load::Run;
use results::{Method, float};

/// Version of the table's columns: bumped whenever a column is added, removed or changes its
/// meaning. It is written into `evaluations.json` beside the table.
///
/// 1: the first table.
/// 2: `length_x`, `length_y` and `fitted_after_evolution` added; AFPO's knee robots carry the
/// scores and equations of their fit after evolution (from `knee.json`).
pub const FORMAT: u32 = 2;

/// One evaluated robot.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TidyRow {
    /// The method.
    pub method: Method,
    /// The trial.
    pub trial: u32,
    /// Robot id, unique within the trial.
    pub id: u64,
    /// Parent id; -1 for none.
    pub parent_id: i64,
    /// Generation it was born in.
    pub generation: u32,
    /// Age at birth.
    pub age: u32,
    /// Task efficacy, metres (`-inf` when diverged).
    #[serde(with = "float::plain")]
    pub efficacy: f64,
    /// Predictability, where fitted.
    #[serde(with = "float::plain::option")]
    pub predictability: Option<f64>,
    /// R^2 of x(t), where fitted.
    #[serde(with = "float::plain::option")]
    pub r2_x: Option<f64>,
    /// R^2 of y(t), where fitted.
    #[serde(with = "float::plain::option")]
    pub r2_y: Option<f64>,
    /// Holdout predictability, where scored.
    #[serde(with = "float::plain::option")]
    pub holdout_predictability: Option<f64>,
    /// Equation for x(t).
    pub eq_x: Option<String>,
    /// Equation for y(t).
    pub eq_y: Option<String>,
    /// Complexity of the x equation.
    pub complexity_x: Option<u32>,
    /// Complexity of the y equation.
    pub complexity_y: Option<u32>,
    /// Length (characters of the printed string) of the x equation.
    pub length_x: Option<u32>,
    /// Length (characters of the printed string) of the y equation.
    pub length_y: Option<u32>,
    /// The scores were fitted after evolution (AFPO's knee robots), not during it.
    pub fitted_after_evolution: bool,
    /// The physics diverged.
    pub diverged: bool,
    /// On the trial's final front.
    pub front: bool,
    /// The trial's knee robot.
    pub knee: bool,
}

/// Each column: name, pandas dtype, meaning. The order is [`TidyRow`]'s.
pub const COLUMNS: &[(&str, &str, &str)] = &[
    ("method", "string", "precog or afpo"),
    ("trial", "int64", "trial number within the method"),
    ("id", "int64", "robot id, unique within (method, trial)"),
    (
        "parent_id",
        "int64",
        "the parent's id; -1 for none (initial population, AFPO newcomers)",
    ),
    ("generation", "int64", "generation born in (0 = initial)"),
    ("age", "int64", "age at birth, generations"),
    (
        "efficacy",
        "float64",
        "torso x at the last training step, m; -inf when diverged",
    ),
    (
        "predictability",
        "float64",
        "mean R^2 of x(t) and y(t) on the training steps; blank where not fitted",
    ),
    ("r2_x", "float64", "R^2 of x(t); blank where not fitted"),
    ("r2_y", "float64", "R^2 of y(t); blank where not fitted"),
    (
        "holdout_predictability",
        "float64",
        "predictability on the steps after training; blank without a horizon",
    ),
    ("eq_x", "string", "fitted x(t), infix"),
    ("eq_y", "string", "fitted y(t), infix"),
    (
        "complexity_x",
        "Int64",
        "complexity of eq_x; blank where not fitted",
    ),
    (
        "complexity_y",
        "Int64",
        "complexity of eq_y; blank where not fitted",
    ),
    (
        "length_x",
        "Int64",
        "characters of eq_x (the paper's equation length); blank where not fitted",
    ),
    (
        "length_y",
        "Int64",
        "characters of eq_y; blank where not fitted",
    ),
    (
        "fitted_after_evolution",
        "bool",
        "the scores and equations come from the knee step's fit after evolution (AFPO's \
         knee robots: predictability, r2_x, r2_y, eq_x, eq_y; no sizes)",
    ),
    ("diverged", "bool", "the episode's physics diverged"),
    ("front", "bool", "on the trial's final Pareto front"),
    ("knee", "bool", "the trial's knee robot"),
];

/// The column names, from [`COLUMNS`].
const NAMES: [&str; COLUMNS.len()] = {
    let mut names = [""; COLUMNS.len()];
    let mut i = 0;
    while i < COLUMNS.len() {
        names[i] = COLUMNS[i].0;
        i += 1;
    }
    names
};

impl Row for TidyRow {
    const HEADER: &'static [&'static str] = &NAMES;
}

/// The rows of every trial, method then trial then id.
pub fn rows(run: &Run) -> Vec<TidyRow> {
    let mut out = Vec::new();
    for method in run.methods() {
        for t in run.trials_of(method) {
            let knee = t.knee.as_ref().map(|k| k.id);
            for e in t.evaluations.values() {
                let fit = e.fit.as_ref();
                let fitted = fit.filter(|_| !e.diverged);
                // AFPO's knee robot is fitted after evolution: its scores are in knee.json only.
                let late = t
                    .knee
                    .as_ref()
                    .filter(|k| k.id == e.id && fit.is_none() && k.predictability.is_some());
                out.push(TidyRow {
                    method,
                    trial: t.number,
                    id: e.id,
                    parent_id: e.parent_id.map_or(-1, |p| p as i64),
                    generation: e.generation,
                    age: e.age,
                    efficacy: e.efficacy,
                    predictability: fit
                        .map(|f| f.predictability)
                        .or(late.and_then(|k| k.predictability)),
                    r2_x: fit.map(|f| f.r2_x).or(late.and_then(|k| k.r2_x)),
                    r2_y: fit.map(|f| f.r2_y).or(late.and_then(|k| k.r2_y)),
                    holdout_predictability: fit.and_then(|f| f.holdout_predictability),
                    eq_x: fitted
                        .map(|f| f.eq_x.clone())
                        .or(late.and_then(|k| k.eq_x.clone())),
                    eq_y: fitted
                        .map(|f| f.eq_y.clone())
                        .or(late.and_then(|k| k.eq_y.clone())),
                    complexity_x: fitted.map(|f| f.complexity_x),
                    complexity_y: fitted.map(|f| f.complexity_y),
                    length_x: fitted.map(|f| f.length_x),
                    length_y: fitted.map(|f| f.length_y),
                    fitted_after_evolution: late.is_some(),
                    diverged: e.diverged,
                    front: t.front.iter().any(|f| f.id == e.id),
                    knee: knee == Some(e.id),
                });
            }
        }
    }
    out
}

/// The schema of the table, `evaluations.json`.
pub fn schema() -> serde_json::Value {
    let columns: Vec<serde_json::Value> = COLUMNS
        .iter()
        .map(|(name, dtype, meaning)| {
            serde_json::json!({"name": name, "pandas_dtype": dtype, "meaning": meaning})
        })
        .collect();
    serde_json::json!({
        "table": "evaluations.csv",
        "format": FORMAT,
        "columns": columns,
    })
}

/// Writes `evaluations.csv` and `evaluations.json` and the section that links them.
pub fn draw(run: &Run, out: &Out) -> Result<Section, ReportError> {
    let rows = rows(run);
    let mut s = Section {
        id: "data".into(),
        title: "Data: every evaluation of the run in one table".into(),
        caption: format!(
            "evaluations.csv has one row per evaluated robot of every trial, with method and \
             trial columns, and ids that load as integers (parent_id -1 for none); \
             evaluations.json gives the table's format version ({FORMAT}), each column's \
             meaning and its pandas dtype. docs/examples/analyze.py loads it."
        ),
        ..Section::default()
    };
    s.data.push(out.csv("evaluations.csv", &rows)?);
    let path = out.dir.join("evaluations.json");
    let text = serde_json::to_string_pretty(&schema()).map_err(|e| ReportError::BadFile {
        path: path.clone(),
        reason: e.to_string(),
    })? + "\n";
    std::fs::write(&path, text).map_err(|source| ReportError::Io { path, source })?;
    s.data.push("evaluations.json".into());
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schema_names_every_field_in_order() {
        let row = TidyRow {
            method: Method::Afpo,
            trial: 1,
            id: 2,
            parent_id: -1,
            generation: 0,
            age: 0,
            efficacy: 0.5,
            predictability: None,
            r2_x: None,
            r2_y: None,
            holdout_predictability: None,
            eq_x: None,
            eq_y: None,
            complexity_x: None,
            complexity_y: None,
            length_x: None,
            length_y: None,
            fitted_after_evolution: false,
            diverged: false,
            front: true,
            knee: false,
        };
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(&row).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let fields: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        assert_eq!(fields, TidyRow::HEADER);
        assert_eq!(schema()["columns"][20]["name"], "knee");
    }
}
