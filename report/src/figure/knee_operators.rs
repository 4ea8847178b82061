//! Figure 8 across methods: operator use in the equations of every trial's knee robot, PRECOG
//! beside AFPO. The paper's Figure 8 shows one PRECOG trial over generations; AFPO fits no
//! equations during evolution, so its knees (fitted at the end) are where the methods compare.

use std::collections::BTreeMap;

use serde::Serialize;

use super::operators::OPERATORS;
use super::{Out, Row, Section, stem};
use crate::ReportError;
use crate::load::Run;
use crate::plot::{self, Panel};
use results::{Method, float};

/// One operator's use by one method's knee equations (`knee-operators.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KneeOperatorRow {
    /// The method.
    pub method: Method,
    /// Knee robots with both equations.
    pub knees: usize,
    /// Equations read (x(t) and y(t) of each knee).
    pub equations: usize,
    /// The operator.
    pub operator: String,
    /// Its occurrences over all those equations.
    pub count: usize,
    /// Occurrences per equation.
    #[serde(with = "float::plain")]
    pub per_equation: f64,
}

impl Row for KneeOperatorRow {
    const HEADER: &'static [&'static str] = &[
        "method",
        "knees",
        "equations",
        "operator",
        "count",
        "per_equation",
    ];
}

/// What the figure draws.
#[derive(Debug, Clone, Default)]
pub struct KneeOperators {
    /// Per method (in `Method::ALL` order) the paper's operators, then any other.
    pub rows: Vec<KneeOperatorRow>,
    /// What could not be read.
    pub missing: Vec<String>,
}

/// Counts the operators of every knee robot's equations, per method.
pub fn data(run: &Run) -> KneeOperators {
    let mut out = KneeOperators::default();
    for method in Method::ALL {
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let (mut knees, mut equations) = (0, 0);
        for trial in run.trials_of(method) {
            let Some(knee) = &trial.knee else { continue };
            let (Some(x), Some(y)) = (&knee.eq_x, &knee.eq_y) else {
                out.missing.push(format!(
                    "{method} trial {}: knee robot {} has no equations",
                    trial.number, knee.id
                ));
                continue;
            };
            let mut parsed = Vec::new();
            for text in [x, y] {
                match sim_core::regression::parse(text) {
                    Ok(expr) => parsed.push(expr),
                    Err(err) => out.missing.push(format!(
                        "{method} trial {}: knee robot {}: {err}",
                        trial.number, knee.id
                    )),
                }
            }
            if parsed.len() < 2 {
                continue;
            }
            knees += 1;
            for expr in parsed {
                equations += 1;
                for op in expr.operators() {
                    *counts.entry(op.to_string()).or_insert(0) += 1;
                }
            }
        }
        if equations == 0 {
            continue;
        }
        let others = counts
            .keys()
            .filter(|k| !OPERATORS.contains(&k.as_str()))
            .cloned()
            .collect::<Vec<_>>();
        for op in OPERATORS.iter().map(|s| s.to_string()).chain(others) {
            let count = counts.get(&op).copied().unwrap_or(0);
            out.rows.push(KneeOperatorRow {
                method,
                knees,
                equations,
                operator: op,
                count,
                per_equation: count as f64 / equations as f64,
            });
        }
    }
    out
}

/// Writes `knee-operators.csv` and draws `knee-operators.svg`: per operator, one bar per method.
pub fn draw(ops: KneeOperators, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "knee-operators".into(),
        title: "Operators of the knee robots' equations, by method".into(),
        caption: "How often each operator occurs per equation in the x(t) and y(t) equations of \
                  every trial's knee robot, PRECOG beside AFPO (Figure 8 compares generations of \
                  one PRECOG trial; AFPO's robots are fitted only at the end, so the knees are \
                  where the methods can be compared)."
            .into(),
        missing: ops.missing,
        ..Section::default()
    };
    if ops.rows.is_empty() {
        return Ok(s);
    }
    let mut op_names: Vec<String> = Vec::new();
    let mut methods: Vec<Method> = Vec::new();
    for r in &ops.rows {
        if !op_names.contains(&r.operator) {
            op_names.push(r.operator.clone());
        }
        if !methods.contains(&r.method) {
            methods.push(r.method);
        }
    }
    let row = |m: Method, op: &str| ops.rows.iter().find(|r| r.method == m && r.operator == op);
    let groups: Vec<(String, plot::RGBColor)> = methods
        .iter()
        .map(|&m| {
            let knees = row(m, &op_names[0]).map_or(0, |r| r.knees);
            (
                format!("{} ({knees} knees)", m.label()),
                plot::method_color(m),
            )
        })
        .collect();
    let bars = plot::grouped_bars(op_names.len(), &groups, |mi, oi| {
        row(methods[mi], &op_names[oi]).map_or(0.0, |r| r.per_equation)
    });
    s.data
        .push(out.csv(&format!("{}.csv", stem::KNEE_OPERATORS), &ops.rows)?);
    s.figures.push(out.svg(
        &format!("{}.svg", stem::KNEE_OPERATORS),
        &[Panel {
            title: "Knee robots: operators per equation".into(),
            x_label: "operator".into(),
            y_label: "occurrences per equation".into(),
            bars,
            categories: Some(op_names),
            ..Panel::default()
        }],
        1,
        (plot::COLUMN_PX, 640),
    )?);
    Ok(s)
}
