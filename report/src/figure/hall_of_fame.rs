//! The halls of fame: per trial, the best robot ever evaluated on each objective
//! (`hall-of-fame.json`), whether it survived to the end, and the knee's efficacy beside it. For a
//! run written before the file existed, the same robots are found in `evaluations.csv` and their
//! last generation as a parent in `generations.csv` (whether they were non-dominated when lost is
//! then unknown).

use std::fmt::Write as _;

use serde::Serialize;

use super::{Out, Row, Section, esc};
use crate::ReportError;
use crate::load::{Run, Trial};
use results::{EvaluationRow, HallEntry, Method, float};

/// One hall-of-fame robot (`hall-of-fame.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HallRow {
    /// The method.
    pub method: Method,
    /// The trial.
    pub trial: u32,
    /// Which objective it is best on: `efficacy` or `predictability`.
    pub objective: &'static str,
    /// Robot id.
    pub id: u64,
    /// The generation it was born in.
    pub born: u32,
    /// Its efficacy.
    #[serde(with = "float::plain")]
    pub efficacy: f64,
    /// Its predictability, where fitted.
    #[serde(with = "float::plain::option")]
    pub predictability: Option<f64>,
    /// The generation whose selection dropped it; empty if it is in the final population.
    pub lost_in_generation: Option<u32>,
    /// It was non-dominated when dropped (lost to the random choice among equals); empty when
    /// unknown (recomputed for an older run).
    pub lost_while_non_dominated: Option<bool>,
    /// Where the row comes from: `hall-of-fame.json`, or `recomputed` from the trial's CSV files.
    pub source: &'static str,
    /// The trial's knee robot's efficacy, if the trial finished.
    #[serde(with = "float::plain::option")]
    pub knee_efficacy: Option<f64>,
}

fn worst_nan(v: f64) -> f64 {
    if v.is_nan() { f64::NEG_INFINITY } else { v }
}

/// The earliest robot of `t` with the highest `score` (NaN as `-inf`), as the hall of fame keeps it.
fn best_of(t: &Trial, score: impl Fn(&EvaluationRow) -> Option<f64>) -> Option<&EvaluationRow> {
    let mut best: Option<(&EvaluationRow, f64)> = None;
    for e in t.evaluations.values() {
        let Some(s) = score(e).map(worst_nan) else {
            continue;
        };
        if best.is_none_or(|(_, b)| s > b) {
            best = Some((e, s));
        }
    }
    best.map(|(e, _)| e)
}

/// The generation whose selection dropped robot `id` of `t`: the one after its last as a parent
/// (its birth generation if it never survived); `None` if it is a parent of the last generation.
fn lost_in(t: &Trial, row: &EvaluationRow) -> Option<u32> {
    let last = t.last_generation()?;
    let survived = t
        .survivors
        .iter()
        .filter(|s| s.id == row.id)
        .map(|s| s.generation)
        .max();
    match survived {
        Some(g) if g == last => None,
        Some(g) => Some(g + 1),
        None => Some(row.generation),
    }
}

impl Row for HallRow {
    const HEADER: &'static [&'static str] = &[
        "method",
        "trial",
        "objective",
        "id",
        "born",
        "efficacy",
        "predictability",
        "lost_in_generation",
        "lost_while_non_dominated",
        "source",
        "knee_efficacy",
    ];
}

/// What the section shows.
#[derive(Debug, Clone, Default)]
pub struct Halls {
    /// One row per trial and objective.
    pub rows: Vec<HallRow>,
    /// What could not be shown.
    pub missing: Vec<String>,
}

/// The hall-of-fame rows of every trial that wrote one.
pub fn data(run: &Run) -> Halls {
    let mut out = Halls::default();
    for method in run.methods() {
        for t in run.trials_of(method) {
            let knee_efficacy = t.knee.as_ref().map(|k| k.efficacy);
            let Some(hall) = &t.hall_of_fame else {
                let second = (method.spec().second == results::SecondObjective::Predictability)
                    .then_some("predictability");
                for objective in std::iter::once("efficacy").chain(second) {
                    let best = if objective == "efficacy" {
                        best_of(t, |e| Some(e.efficacy))
                    } else {
                        best_of(t, EvaluationRow::predictability)
                    };
                    let Some(e) = best else { continue };
                    out.rows.push(HallRow {
                        method,
                        trial: t.number,
                        objective,
                        id: e.id,
                        born: e.generation,
                        efficacy: e.efficacy,
                        predictability: e.predictability(),
                        lost_in_generation: lost_in(t, e),
                        lost_while_non_dominated: None,
                        source: "recomputed",
                        knee_efficacy,
                    });
                }
                continue;
            };
            let entries: [(&'static str, Option<&HallEntry>); 2] = [
                ("efficacy", hall.efficacy.as_ref()),
                ("predictability", hall.predictability.as_ref()),
            ];
            for (objective, entry) in entries {
                let Some(e) = entry else { continue };
                out.rows.push(HallRow {
                    method,
                    trial: t.number,
                    objective,
                    id: e.row.id,
                    born: e.row.generation,
                    efficacy: e.row.efficacy,
                    predictability: e.row.predictability(),
                    lost_in_generation: e.lost_in_generation,
                    lost_while_non_dominated: Some(e.lost_while_non_dominated),
                    source: "hall-of-fame.json",
                    knee_efficacy,
                });
            }
        }
    }
    out
}

fn cell(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".into(), |x| format!("{x:.digits$}"))
}

/// Writes `hall-of-fame.csv` and the table.
pub fn draw(halls: Halls, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "hall-of-fame".into(),
        title: "Hall of fame: the best robot ever evaluated per trial".into(),
        caption: "Per trial, the robot with the highest efficacy ever evaluated and (PRECOG) the \
                  one with the best predictability, kept with its genome in hall-of-fame.json \
                  whether or not it survived. When the non-dominated set is larger than the \
                  population, a random subset of it survives (the authors' selection), so a \
                  trial's best robot can be lost: 'lost' gives the generation that dropped it, \
                  and whether it was non-dominated then. For trials without hall-of-fame.json \
                  (runs before format 3) the same robots are found in evaluations.csv and \
                  generations.csv, where whether they were non-dominated when lost is unknown."
            .into(),
        missing: halls.missing,
        ..Section::default()
    };
    if halls.rows.is_empty() {
        return Ok(s);
    }
    s.data.push(out.csv("hall-of-fame.csv", &halls.rows)?);
    let lost_best = halls
        .rows
        .iter()
        .filter(|r| r.objective == "efficacy" && r.lost_in_generation.is_some())
        .count();
    let trials = halls
        .rows
        .iter()
        .filter(|r| r.objective == "efficacy")
        .count();
    let _ = write!(
        s.html,
        "<p>{lost_best} of {trials} trials lost their highest-efficacy robot before the end.\
         </p><table><tr><th>method</th><th>trial</th><th>best on</th>\
         <th>robot</th><th>born</th><th>efficacy</th><th>predictability</th><th>lost</th>\
         <th>knee efficacy</th></tr>"
    );
    for r in &halls.rows {
        let lost = match (r.lost_in_generation, r.lost_while_non_dominated) {
            (None, _) => "survived".to_string(),
            (Some(g), Some(true)) => format!("generation {g} (non-dominated)"),
            (Some(g), Some(false)) => format!("generation {g} (dominated)"),
            (Some(g), None) => format!("generation {g}"),
        };
        let _ = write!(
            s.html,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td>{}</td><td>{}</td></tr>",
            esc(r.method.label()),
            r.trial,
            r.objective,
            r.id,
            r.born,
            cell(Some(r.efficacy), 3),
            cell(r.predictability, 4),
            esc(&lost),
            cell(r.knee_efficacy, 3),
        );
    }
    s.html.push_str("</table>\n");
    Ok(s)
}
