//! Simulated vs predicted x(t), y(t) of a few robots, one panel each with their equations: the
//! drawing shared by Figures 5 and 6.

use std::fmt::Write as _;

use serde::Serialize;

use super::{Out, Row, Section, esc, run_link, thin};
use crate::ReportError;
use crate::load::{self, Run, Trial};
use crate::plot::{self, Panel, Series, Style};
use results::{Method, Track, float};

/// The equation text of an AFPO robot without equations: AFPO evolves without fitting and fits
/// only its knee robot after evolution, so its other robots have none (nothing failed).
const AFPO_NOT_FITTED: &str = "(not fitted: AFPO fits only its knee robot after evolution)";

/// At most this many points of a path are written and drawn.
const MAX_POINTS: usize = 1000;

/// One step of a shown robot's path (`meta-front-<method>.csv`, `sample-robots-<method>.csv`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TrajectoryRow {
    /// The robot's role in the figure ("knee", "meta-front #1", ...).
    pub robot: String,
    /// Its trial.
    pub trial: u32,
    /// Its id.
    pub id: u64,
    /// The step.
    #[serde(with = "float::plain")]
    pub step: f64,
    /// Simulated x.
    #[serde(with = "float::plain")]
    pub x: f64,
    /// Simulated y.
    #[serde(with = "float::plain")]
    pub y: f64,
    /// Predicted x at the same step (empty without a prediction).
    #[serde(with = "float::plain::option")]
    pub predicted_x: Option<f64>,
    /// Predicted y at the same step.
    #[serde(with = "float::plain::option")]
    pub predicted_y: Option<f64>,
}

impl Row for TrajectoryRow {
    const HEADER: &'static [&'static str] = &[
        "robot",
        "trial",
        "id",
        "step",
        "x",
        "y",
        "predicted_x",
        "predicted_y",
    ];
}

/// A robot chosen to be shown.
#[derive(Debug, Clone)]
pub struct Shown<'a> {
    /// Its role in the figure.
    pub role: String,
    /// Its trial.
    pub trial: &'a Trial,
    /// Its id.
    pub id: u64,
    /// Its task efficacy.
    pub efficacy: f64,
    /// Its predictability, if fitted.
    pub predictability: Option<f64>,
    /// Its x(t) equation, if fitted.
    pub eq_x: Option<String>,
    /// Its y(t) equation, if fitted.
    pub eq_y: Option<String>,
}

/// A shown robot with its paths read.
#[derive(Debug, Clone)]
pub struct Robot {
    /// Its role in the figure.
    pub role: String,
    /// "<method> trial <n> robot <id>".
    pub label: String,
    /// Its task efficacy.
    pub efficacy: f64,
    /// Its predictability, if fitted.
    pub predictability: Option<f64>,
    /// Its x(t) equation, if fitted.
    pub eq_x: Option<String>,
    /// Its y(t) equation, if fitted.
    pub eq_y: Option<String>,
    /// Link from the report to its simulated path.
    pub simulated_file: String,
    /// Link from the report to its predicted path, if there is one.
    pub predicted_file: Option<String>,
    /// The simulated path at the drawn steps, with the prediction at the same steps.
    pub rows: Vec<TrajectoryRow>,
    /// The predicted path (step, x, y) as drawn, thinned on its own steps.
    pub predicted: Option<Vec<(f64, f64, f64)>>,
}

/// The robots of one figure file.
#[derive(Debug, Clone)]
pub struct Trajectories {
    /// The method.
    pub method: Method,
    /// The robots whose paths could be read.
    pub robots: Vec<Robot>,
}

/// Reads the paths of `shown`, noting in `missing` the robots without one.
pub fn read(
    run: &Run,
    shown: &[Shown],
    missing: &mut Vec<String>,
) -> Result<Vec<Robot>, ReportError> {
    let mut robots = Vec::new();
    for r in shown {
        let label = format!("{} trial {} robot {}", r.trial.method, r.trial.number, r.id);
        let Some(tf) = r.trial.trajectory_file(r.id) else {
            missing.push(format!("{label}: no trajectories/{}.csv", r.id));
            continue;
        };
        let sim = load::read_path(&tf)?;
        let pf = r.trial.predicted_file(r.id);
        let refit = r.trial.refits.get(&r.id).and_then(|f| f.predicted.clone());
        let pred: Option<Track> = match &pf {
            Some(p) => Some(load::read_path(p)?),
            // Fitted by the report, not by the run (`crate::refit`): the path is in memory.
            None if refit.is_some() => refit,
            None => {
                // A robot that was never fitted (AFPO's front) has no prediction to miss.
                if r.predictability.is_some() {
                    missing.push(format!("{label}: no predicted/{}.csv", r.id));
                }
                None
            }
        };
        let rows = thin(sim.step.len(), MAX_POINTS)
            .into_iter()
            .map(|i| {
                let at = pred.as_ref().filter(|p| i < p.x.len());
                TrajectoryRow {
                    robot: r.role.clone(),
                    trial: r.trial.number,
                    id: r.id,
                    step: sim.step[i],
                    x: sim.x[i],
                    y: sim.y[i],
                    predicted_x: at.map(|p| p.x[i]),
                    predicted_y: at.map(|p| p.y[i]),
                }
            })
            .collect();
        let predicted = pred.as_ref().map(|p| {
            thin(p.step.len(), MAX_POINTS)
                .into_iter()
                .map(|i| (p.step[i], p.x[i], p.y[i]))
                .collect()
        });
        robots.push(Robot {
            role: r.role.clone(),
            label,
            efficacy: r.efficacy,
            predictability: r.predictability,
            eq_x: r.eq_x.clone(),
            eq_y: r.eq_y.clone(),
            simulated_file: run_link(run, &tf),
            predicted_file: pf.as_deref().map(|p| run_link(run, p)),
            rows,
            predicted,
        });
    }
    Ok(robots)
}

/// Writes `<name>.csv`, draws `<name>.svg` (one panel per robot) and adds the robots' table
/// to `s`; nothing when no robot's path could be read.
pub fn draw(
    method: Method,
    name: &str,
    robots: &[Robot],
    out: &Out,
    s: &mut Section,
) -> Result<(), ReportError> {
    if robots.is_empty() {
        return Ok(());
    }
    let not_fitted = match method {
        Method::Afpo => AFPO_NOT_FITTED,
        Method::Precog => "(not fitted)",
    };
    let mut panels = Vec::new();
    let mut table = String::from(
        "<table><tr><th>robot</th><th>efficacy</th><th>predictability (R²)</th><th>x(t)</th>\
         <th>y(t)</th><th>files</th></tr><tr><td colspan=\"6\">Constants rounded to 4 \
         significant digits; the files hold them in full.</td></tr>",
    );
    for r in robots {
        let mut series = vec![
            Series {
                label: "x simulated".into(),
                color: plot::X_COLOR,
                points: r.rows.iter().map(|p| (p.step, p.x)).collect(),
                style: Style::Line,
            },
            Series {
                label: "y simulated".into(),
                color: plot::Y_COLOR,
                points: r.rows.iter().map(|p| (p.step, p.y)).collect(),
                style: Style::Line,
            },
        ];
        if let Some(p) = &r.predicted {
            series.push(Series {
                label: "x predicted".into(),
                color: plot::X_COLOR,
                points: p.iter().map(|&(t, x, _)| (t, x)).collect(),
                style: Style::Dashed,
            });
            series.push(Series {
                label: "y predicted".into(),
                color: plot::Y_COLOR,
                points: p.iter().map(|&(t, _, y)| (t, y)).collect(),
                style: Style::Dashed,
            });
        }
        let eqx = r
            .eq_x
            .as_deref()
            .map_or_else(|| not_fitted.into(), super::equations::rounded);
        let eqy = r
            .eq_y
            .as_deref()
            .map_or_else(|| not_fitted.into(), super::equations::rounded);
        let pred_txt = r.predictability.map_or("-".into(), |p| format!("{p:.4}"));
        panels.push(Panel {
            title: format!("{}: {}", r.role, r.label),
            x_label: "step".into(),
            y_label: "position (m)".into(),
            series,
            notes: vec![
                format!("efficacy {:.2} m, R² {pred_txt}", r.efficacy),
                format!("x(t) = {eqx}"),
                format!("y(t) = {eqy}"),
            ],
            ..Panel::default()
        });
        let mut files = format!("<a href=\"{}\">simulated</a>", esc(&r.simulated_file));
        if let Some(p) = &r.predicted_file {
            let _ = write!(files, " <a href=\"{}\">predicted</a>", esc(p));
        }
        let _ = write!(
            table,
            "<tr><td>{}: {}</td><td>{:.3}</td><td>{}</td><td><code>{}</code></td>\
             <td><code>{}</code></td><td>{files}</td></tr>",
            esc(&r.role),
            esc(&r.label),
            r.efficacy,
            esc(&pred_txt),
            esc(&eqx),
            esc(&eqy)
        );
    }
    table.push_str("</table>");
    let rows: Vec<&TrajectoryRow> = robots.iter().flat_map(|r| &r.rows).collect();
    s.data.push(out.csv(&format!("{name}.csv"), &rows)?);
    // Two panels a row: a 6.6 in figure across both columns of a page (fonts at the same print
    // size as the 3.3 in figures), instead of a 3.3 x 9.4 in strip.
    let columns = panels.len().clamp(1, 2);
    s.figures.push(out.svg(
        &format!("{name}.svg"),
        &panels,
        columns,
        (plot::COLUMN_PX, 640),
    )?);
    s.html.push_str(&table);
    Ok(())
}
