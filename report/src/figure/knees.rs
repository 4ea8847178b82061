//! Figure 4: mean and standard deviation of the knee robots' efficacy and predictability.

use serde::Serialize;

use super::{Out, Row, Section};
use crate::ReportError;
use crate::load::Run;
use crate::plot::{self, Bar, Panel};
use crate::stats;
use results::{Method, float};

/// One trial's knee robot (`knees.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KneeRow {
    /// The method.
    pub method: Method,
    /// The trial.
    pub trial: u32,
    /// The robot.
    pub id: u64,
    /// Its task efficacy.
    #[serde(with = "float::plain")]
    pub efficacy: f64,
    /// Its predictability.
    #[serde(with = "float::plain::option")]
    pub predictability: Option<f64>,
    /// R^2 of its x(t) equation.
    #[serde(with = "float::plain::option")]
    pub r2_x: Option<f64>,
    /// R^2 of its y(t) equation.
    #[serde(with = "float::plain::option")]
    pub r2_y: Option<f64>,
    /// Whether kneedle found a knee (else the front's fallback robot).
    pub found_knee: bool,
    /// Its x(t) equation (empty if not fitted).
    pub eq_x: String,
    /// Its y(t) equation (empty if not fitted).
    pub eq_y: String,
}

impl Row for KneeRow {
    const HEADER: &'static [&'static str] = &[
        "method",
        "trial",
        "id",
        "efficacy",
        "predictability",
        "r2_x",
        "r2_y",
        "found_knee",
        "eq_x",
        "eq_y",
    ];
}

/// What the figure draws: every knee robot, in method then trial order.
#[derive(Debug, Clone, Default)]
pub struct Knees {
    /// The rows.
    pub rows: Vec<KneeRow>,
    /// What could not be drawn.
    pub missing: Vec<String>,
}

/// The knee robot of every finished trial.
pub fn data(run: &Run) -> Knees {
    let mut out = Knees::default();
    for method in run.methods() {
        let trials = run.trials_of(method);
        let before = out.rows.len();
        out.rows.extend(trials.iter().filter_map(|t| {
            let k = t.knee.as_ref()?;
            Some(KneeRow {
                method,
                trial: t.number,
                id: k.id,
                efficacy: k.efficacy,
                predictability: k.predictability,
                r2_x: k.r2_x,
                r2_y: k.r2_y,
                found_knee: k.found_knee,
                eq_x: k.eq_x.clone().unwrap_or_default(),
                eq_y: k.eq_y.clone().unwrap_or_default(),
            })
        }));
        if out.rows.len() == before && !trials.is_empty() {
            out.missing
                .push(format!("no finished {method} trial (knee.json)"));
        }
    }
    out
}

/// Writes `knees.csv` and draws `knees.svg`: per method, the mean efficacy and predictability
/// with one standard deviation.
pub fn draw(knees: Knees, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "knees".into(),
        title: "The best-performing populations: knee robots (paper Figure 4)".into(),
        caption: "Mean of each method's knee robots (one per finished trial, picked by kneedle \
                  from the final front); error bars are one sample standard deviation."
            .into(),
        missing: knees.missing,
        ..Section::default()
    };
    let rows = knees.rows;
    if rows.is_empty() {
        return Ok(s);
    }
    let mut eff_bars = Vec::new();
    let mut pred_bars = Vec::new();
    let mut names = Vec::new();
    for method in Method::ALL {
        let of: Vec<&KneeRow> = rows.iter().filter(|r| r.method == method).collect();
        if of.is_empty() {
            continue;
        }
        let x = names.len() as f64;
        names.push(method.label().to_string());
        let color = plot::method_color(method);
        let eff: Vec<f64> = of.iter().map(|r| r.efficacy).collect();
        let pred: Vec<f64> = of.iter().filter_map(|r| r.predictability).collect();
        for (vals, bars) in [(eff, &mut eff_bars), (pred, &mut pred_bars)] {
            if let Some(m) = stats::moments(&vals) {
                bars.push(Bar {
                    x,
                    width: 0.6,
                    value: m.mean,
                    error: m.std,
                    color,
                    label: String::new(),
                });
            }
        }
    }
    s.data.push(out.csv("knees.csv", &rows)?);
    let panels = [
        Panel {
            title: "Task efficacy of the knee robots".into(),
            x_label: "method".into(),
            y_label: "task efficacy (m)".into(),
            bars: eff_bars,
            categories: Some(names.clone()),
            ..Panel::default()
        },
        Panel {
            title: "Predictability of the knee robots".into(),
            x_label: "method".into(),
            y_label: "predictability (R^2)".into(),
            bars: pred_bars,
            categories: Some(names),
            ..Panel::default()
        },
    ];
    s.figures
        .push(out.svg("knees.svg", &panels, 2, (480, 420))?);
    Ok(s)
}
