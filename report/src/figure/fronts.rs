//! Figure 2: the Pareto front of the surviving parents of one trial every 10 generations.

use serde::Serialize;

use super::{Out, Row, Section, every_tenth, pareto_front, sample_trial, stem};
use crate::ReportError;
use crate::load::Run;
use crate::plot::{self, Panel, Series, Style};
use results::{Method, SecondObjective, float};

/// One robot on one generation's front (`fronts-<method>.csv`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct FrontRow {
    /// The generation.
    pub generation: u32,
    /// The robot.
    pub id: u64,
    /// Its task efficacy.
    #[serde(with = "float::plain")]
    pub efficacy: f64,
    /// Its predictability (empty where the method did not fit it).
    #[serde(with = "float::plain::option")]
    pub predictability: Option<f64>,
    /// Its age.
    pub age: u32,
}

impl Row for FrontRow {
    const HEADER: &'static [&'static str] =
        &["generation", "id", "efficacy", "predictability", "age"];
}

/// The fronts of one method's sample trial.
#[derive(Debug, Clone)]
pub struct MethodFronts {
    /// The method.
    pub method: Method,
    /// The sample trial's number.
    pub trial: u32,
    /// The generations drawn, in order (a generation with an empty front keeps its colour).
    pub generations: Vec<u32>,
    /// The front of every generation drawn, each in increasing efficacy.
    pub rows: Vec<FrontRow>,
}

/// What the figure draws.
#[derive(Debug, Clone, Default)]
pub struct Fronts {
    /// One entry per method with a front to draw.
    pub methods: Vec<MethodFronts>,
    /// What could not be drawn.
    pub missing: Vec<String>,
}

/// Whether `method` is drawn in (efficacy, predictability); else in (efficacy, age).
fn by_predictability(method: Method) -> bool {
    method.spec().second == SecondObjective::Predictability
}

/// The fronts of every method's sample trial, in (efficacy, predictability) for PRECOG and in
/// (efficacy, -age) for AFPO, by the evolution's dominance.
pub fn data(run: &Run) -> Fronts {
    let mut out = Fronts::default();
    for method in run.methods() {
        let Some(trial) = sample_trial(run, method) else {
            out.missing
                .push(format!("no {method} trial with generations.csv"));
            continue;
        };
        let precog = by_predictability(method);
        let Some(last) = trial.last_generation() else {
            continue;
        };
        let generations = every_tenth(last);
        let mut rows = Vec::new();
        for &g in &generations {
            let members = trial.survivors_of(g);
            let pts: Vec<(f64, f64)> = members
                .iter()
                .map(|m| {
                    let second = if precog {
                        m.predictability.unwrap_or(f64::NAN)
                    } else {
                        -f64::from(m.age)
                    };
                    (m.efficacy, second)
                })
                .collect();
            let valid: Vec<usize> = (0..pts.len()).filter(|&i| !pts[i].1.is_nan()).collect();
            let valid_pts: Vec<(u64, f64, f64)> = valid
                .iter()
                .map(|&i| (members[i].id, pts[i].0, pts[i].1))
                .collect();
            let mut front: Vec<usize> = pareto_front(&valid_pts)
                .into_iter()
                .map(|i| valid[i])
                .collect();
            front.sort_by(|&a, &b| pts[a].0.total_cmp(&pts[b].0));
            rows.extend(front.iter().map(|&j| {
                let m = members[j];
                FrontRow {
                    generation: g,
                    id: m.id,
                    efficacy: m.efficacy,
                    predictability: m.predictability,
                    age: m.age,
                }
            }));
        }
        if rows.is_empty() {
            out.missing.push(format!(
                "{method} trial {}: generations.csv has no {} to draw a front from",
                trial.number,
                if precog { "predictability" } else { "ages" }
            ));
            continue;
        }
        out.methods.push(MethodFronts {
            method,
            trial: trial.number,
            generations,
            rows,
        });
    }
    out
}

/// Writes `fronts-<method>.csv` and draws `fronts-<method>.svg`, one line per generation.
pub fn draw(fronts: Fronts, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "fronts".into(),
        title: "Pareto fronts every 10 generations (paper Figure 2)".into(),
        caption: "The non-dominated robots among the surviving parents (generations.csv) of the \
                  sample trial at generations 0, 10, 20, ... and the last. PRECOG maximises \
                  efficacy and predictability; AFPO maximises efficacy and minimises age."
            .into(),
        missing: fronts.missing,
        ..Section::default()
    };
    for f in fronts.methods {
        let precog = by_predictability(f.method);
        let series = f
            .generations
            .iter()
            .enumerate()
            .map(|(i, &g)| Series {
                label: format!("generation {g}"),
                color: plot::palette(i),
                points: f
                    .rows
                    .iter()
                    .filter(|r| r.generation == g)
                    .map(|r| {
                        let second = if precog {
                            r.predictability.unwrap_or(f64::NAN)
                        } else {
                            f64::from(r.age)
                        };
                        (r.efficacy, second)
                    })
                    .collect(),
                style: Style::LinePoints,
            })
            .collect();
        let name = stem::fronts(f.method);
        s.data.push(out.csv(&format!("{name}.csv"), &f.rows)?);
        let panel = Panel {
            title: format!("{} trial {}: Pareto fronts", f.method.label(), f.trial),
            x_label: "task efficacy (m)".into(),
            y_label: if precog {
                "predictability (R²)".into()
            } else {
                "age (generations)".into()
            },
            y_bounds: if precog { plot::UNIT } else { None },
            series,
            ..Panel::default()
        };
        s.figures
            .push(out.svg(&format!("{name}.svg"), &[panel], 1, (plot::COLUMN_PX, 800))?);
    }
    Ok(s)
}
