//! Figure 4: every knee robot's efficacy and predictability, with each method's mean and
//! standard deviation.

use serde::Serialize;

use super::{Out, Row, Section, stem};
use crate::ReportError;
use crate::load::Run;
use crate::plot::{self, Interval, Panel, RGBColor, Series, Style};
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

/// Where a knee robot is drawn across its method's category: spread evenly over
/// `x -/+ 0.3` in trial order, so equal values stay apart.
fn spread_x(x: f64, i: usize, n: usize) -> f64 {
    if n <= 1 {
        x
    } else {
        x - 0.3 + 0.6 * i as f64 / (n - 1) as f64
    }
}

/// One method's knee robots on the panel of `objective` (0: efficacy, 1: predictability), at
/// category `x`: each robot a point (a fallback open), the mean a black line, one standard
/// deviation a whisker.
fn add_method(panel: &mut Panel, of: &[&KneeRow], objective: usize, x: f64, color: RGBColor) {
    let value = |r: &KneeRow| {
        if objective == 0 {
            Some(r.efficacy)
        } else {
            r.predictability.filter(|p| p.is_finite())
        }
    };
    let points: Vec<(f64, f64, bool)> = of
        .iter()
        .enumerate()
        .filter_map(|(i, r)| Some((spread_x(x, i, of.len()), value(r)?, r.found_knee)))
        .collect();
    for (found, style, label) in [
        (true, Style::Points, "knee"),
        (false, Style::Hollow, "fallback (no knee)"),
    ] {
        let pts: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.2 == found)
            .map(|p| (p.0, p.1))
            .collect();
        if !pts.is_empty() {
            panel.series.push(Series {
                label: if found { String::new() } else { label.into() },
                color,
                points: pts,
                style,
            });
        }
    }
    let vals: Vec<f64> = points.iter().map(|p| p.1).collect();
    if let Some(m) = stats::moments(&vals) {
        panel.series.push(Series {
            label: String::new(),
            color: plot::BLACK,
            points: vec![(x - 0.38, m.mean), (x + 0.38, m.mean)],
            style: Style::Line,
        });
        if let Some(sd) = m.std {
            panel.intervals.push(Interval {
                x: x + 0.42,
                low: m.mean - sd,
                high: m.mean + sd,
                cap: 0.04,
            });
        }
    }
}

/// Writes `knees.csv` and draws `knees.svg`: per method, every knee robot's efficacy and
/// predictability as a point (fallbacks open), with the mean as a bar outline.
pub fn draw(knees: Knees, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "knees".into(),
        title: "The best-performing populations: knee robots (paper Figure 4)".into(),
        caption: "Every knee robot (one per finished trial, picked by kneedle from the final \
                  front) as a point, spread across its method in trial order; open circles are \
                  fallbacks (kneedle found no knee, so the front's highest-efficacy robot stands \
                  in). The black line is the method's mean, the whiskers one sample standard \
                  deviation (the paper's bars). The y axes span the data, not zero, so the \
                  difference between the methods shows."
            .into(),
        missing: knees.missing,
        ..Section::default()
    };
    let rows = knees.rows;
    if rows.is_empty() {
        return Ok(s);
    }
    let mut panels = [
        Panel {
            title: "Task efficacy".into(),
            x_label: "method".into(),
            y_label: "task efficacy (m)".into(),
            ..Panel::default()
        },
        Panel {
            title: "Predictability".into(),
            x_label: "method".into(),
            y_label: "predictability (R²)".into(),
            y_bounds: plot::UNIT,
            ..Panel::default()
        },
    ];
    let mut names = Vec::new();
    for method in Method::ALL {
        let of: Vec<&KneeRow> = rows.iter().filter(|r| r.method == method).collect();
        if of.is_empty() {
            continue;
        }
        let x = names.len() as f64;
        names.push(method.label().to_string());
        let color = plot::method_color(method);
        for (objective, panel) in panels.iter_mut().enumerate() {
            add_method(panel, &of, objective, x, color);
        }
    }
    for p in &mut panels {
        p.categories = Some(names.clone());
    }
    s.data
        .push(out.csv(&format!("{}.csv", stem::KNEES), &rows)?);
    s.figures.push(out.svg(
        &format!("{}.svg", stem::KNEES),
        &panels,
        1,
        (plot::COLUMN_PX, 640),
    )?);
    Ok(s)
}
