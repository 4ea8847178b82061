//! Figure 8: operator counts of the equations of the sample PRECOG trial's Pareto front every
//! 10 generations.

use serde::Serialize;

use super::equations::Equations;
use super::{Out, Row, Section, stem};
use crate::ReportError;
use crate::plot::{self, Panel};

/// The paper's operators, in the order Figure 8 lists them.
pub(super) const OPERATORS: [&str; 10] =
    ["+", "-", "*", "/", "pow", "sin", "cos", "tan", "exp", "log"];

/// One operator's count at one generation (`operators.csv`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct OperatorRow {
    /// The generation.
    pub generation: u32,
    /// Robots on its front.
    pub front_size: usize,
    /// Equations read from that front.
    pub equations: usize,
    /// The operator.
    pub operator: String,
    /// Its occurrences.
    pub count: usize,
}

impl Row for OperatorRow {
    const HEADER: &'static [&'static str] =
        &["generation", "front_size", "equations", "operator", "count"];
}

/// What the figure draws.
#[derive(Debug, Clone, Default)]
pub struct Operators {
    /// The sample trial.
    pub trial: u32,
    /// Per generation, the paper's operators then any other, each with its count.
    pub rows: Vec<OperatorRow>,
    /// What could not be drawn or read.
    pub missing: Vec<String>,
}

/// The operator counts of every generation of `eq`.
pub fn data(eq: &Equations) -> Operators {
    let mut out = Operators {
        trial: eq.trial.unwrap_or(0),
        ..Operators::default()
    };
    if eq.trial.is_none() {
        out.missing.extend(eq.nothing_to_draw());
        return out;
    }
    if eq.absent > 0 {
        out.missing.push(format!(
            "precog trial {}: {} front equations not found in evaluations.csv",
            out.trial, eq.absent
        ));
    }
    if let Some(first) = eq.bad.first() {
        out.missing.push(format!(
            "precog trial {}: {} equations could not be read, e.g. {first}",
            out.trial,
            eq.bad.len()
        ));
    }
    out.missing.extend(eq.nothing_to_draw());
    for g in &eq.generations {
        let equations = g.x_lengths.len() + g.y_lengths.len();
        let others = g
            .counts
            .keys()
            .filter(|k| !OPERATORS.contains(&k.as_str()))
            .cloned();
        for op in OPERATORS.iter().map(|s| s.to_string()).chain(others) {
            out.rows.push(OperatorRow {
                generation: g.generation,
                front_size: g.front_size,
                equations,
                count: g.counts.get(&op).copied().unwrap_or(0),
                operator: op,
            });
        }
    }
    out
}

/// Writes `operators.csv` and draws `operators.svg`: per operator, one bar per generation.
pub fn draw(ops: Operators, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "operators".into(),
        title: "Operators of the Pareto-front equations (paper Figure 8)".into(),
        caption: "How often each operator occurs in the x(t) and y(t) equations of the Pareto \
                  front (of the surviving parents, in efficacy and predictability) of the sample \
                  PRECOG trial, every 10 generations, read with sim-core's equation parser."
            .into(),
        missing: ops.missing,
        ..Section::default()
    };
    if ops.rows.is_empty() {
        return Ok(s);
    }
    let mut op_names: Vec<String> = Vec::new();
    let mut generations: Vec<u32> = Vec::new();
    for r in &ops.rows {
        if !op_names.contains(&r.operator) {
            op_names.push(r.operator.clone());
        }
        if generations.last() != Some(&r.generation) {
            generations.push(r.generation);
        }
    }
    let groups: Vec<(String, plot::RGBColor)> = generations
        .iter()
        .enumerate()
        .map(|(gi, g)| (format!("generation {g}"), plot::palette(gi)))
        .collect();
    let bars = plot::grouped_bars(op_names.len(), &groups, |gi, oi| {
        ops.rows
            .iter()
            .find(|r| r.generation == generations[gi] && r.operator == op_names[oi])
            .map_or(0.0, |r| r.count as f64)
    });
    s.data
        .push(out.csv(&format!("{}.csv", stem::OPERATORS), &ops.rows)?);
    s.figures.push(out.svg(
        &format!("{}.svg", stem::OPERATORS),
        &[Panel {
            title: format!("PRECOG trial {}: operators on the Pareto front", ops.trial),
            x_label: "operator".into(),
            y_label: "occurrences".into(),
            bars,
            categories: Some(op_names),
            ..Panel::default()
        }],
        1,
        (plot::COLUMN_PX, 640),
    )?);
    Ok(s)
}
