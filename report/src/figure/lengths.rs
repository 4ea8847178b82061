//! Figure 9: pre-order lengths of the equations of the sample PRECOG trial's Pareto front every
//! 10 generations.

use serde::Serialize;

use super::equations::Equations;
use super::{Out, Row, Section, stem};
use crate::ReportError;
use crate::plot::{self, Bar, Panel};
use crate::stats;
use results::float;

/// The equation lengths of one generation (`equation-lengths.csv`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LengthRow {
    /// The generation.
    pub generation: u32,
    /// Equations read from its front.
    pub equations: usize,
    /// Mean pre-order length of them all.
    #[serde(with = "float::plain")]
    pub mean: f64,
    /// Its standard deviation.
    #[serde(with = "float::plain::option")]
    pub std: Option<f64>,
    /// Mean length of the x(t) equations.
    #[serde(with = "float::plain::option")]
    pub mean_x: Option<f64>,
    /// Mean length of the y(t) equations.
    #[serde(with = "float::plain::option")]
    pub mean_y: Option<f64>,
}

impl Row for LengthRow {
    const HEADER: &'static [&'static str] =
        &["generation", "equations", "mean", "std", "mean_x", "mean_y"];
}

/// What the figure draws.
#[derive(Debug, Clone, Default)]
pub struct Lengths {
    /// The sample trial.
    pub trial: u32,
    /// One row per generation with equations.
    pub rows: Vec<LengthRow>,
    /// What could not be drawn.
    pub missing: Vec<String>,
}

/// The equation lengths of every generation of `eq`.
pub fn data(eq: &Equations) -> Lengths {
    let rows = eq
        .generations
        .iter()
        .filter_map(|g| {
            let all = g.lengths();
            let m = stats::moments(&all)?;
            Some(LengthRow {
                generation: g.generation,
                equations: all.len(),
                mean: m.mean,
                std: m.std,
                mean_x: stats::moments(&g.x_lengths).map(|m| m.mean),
                mean_y: stats::moments(&g.y_lengths).map(|m| m.mean),
            })
        })
        .collect();
    Lengths {
        trial: eq.trial.unwrap_or(0),
        rows,
        missing: eq.nothing_to_draw().into_iter().collect(),
    }
}

/// Writes `equation-lengths.csv` and draws `equation-lengths.svg`: one bar per generation.
pub fn draw(lengths: Lengths, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "lengths".into(),
        title: "Length of the Pareto-front equations (paper Figure 9)".into(),
        caption: "Mean length of the pre-order traversal (number of nodes, as the paper defines \
                  equation length for Figure 9) of the x(t) and y(t) equations of the same \
                  fronts; error bars are one standard deviation. The length_x and length_y \
                  columns of evaluations.csv are another measure: characters of the printed \
                  equation."
            .into(),
        missing: lengths.missing,
        ..Section::default()
    };
    if lengths.rows.is_empty() {
        return Ok(s);
    }
    let bars = lengths
        .rows
        .iter()
        .enumerate()
        .map(|(i, r)| Bar {
            x: i as f64,
            width: 0.6,
            value: r.mean,
            error: r.std,
            color: plot::PRECOG_COLOR,
            label: String::new(),
        })
        .collect();
    let names = lengths
        .rows
        .iter()
        .map(|r| format!("gen {}", r.generation))
        .collect();
    s.data
        .push(out.csv(&format!("{}.csv", stem::EQUATION_LENGTHS), &lengths.rows)?);
    s.figures.push(out.svg(
        &format!("{}.svg", stem::EQUATION_LENGTHS),
        &[Panel {
            title: format!(
                "PRECOG trial {}: pre-order length of front equations",
                lengths.trial
            ),
            x_label: "generation".into(),
            y_label: "pre-order nodes".into(),
            bars,
            categories: Some(names),
            ..Panel::default()
        }],
        1,
        (plot::COLUMN_PX, 640),
    )?);
    Ok(s)
}
