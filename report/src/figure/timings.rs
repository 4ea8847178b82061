//! Figure 7: mean wall time per robot of simulation and of equation fitting.

use serde::Serialize;

use super::{Out, Row, Section};
use crate::ReportError;
use crate::load::Run;
use crate::plot::{self, Bar, Panel};
use crate::stats;
use results::{Method, TimingRow, float};

/// One method's wall times (`timings.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingsRow {
    /// The method.
    pub method: Method,
    /// Robots simulated.
    pub robots: usize,
    /// Mean simulation seconds per robot.
    #[serde(with = "float::plain")]
    pub sim_seconds_mean: f64,
    /// Their standard deviation.
    #[serde(with = "float::plain::option")]
    pub sim_seconds_std: Option<f64>,
    /// Robots whose equations were fitted.
    pub fitted_robots: usize,
    /// Mean fitting seconds per fitted robot.
    #[serde(with = "float::plain::option")]
    pub regression_seconds_mean: Option<f64>,
    /// Their standard deviation.
    #[serde(with = "float::plain::option")]
    pub regression_seconds_std: Option<f64>,
}

impl Row for TimingsRow {
    const HEADER: &'static [&'static str] = &[
        "method",
        "robots",
        "sim_seconds_mean",
        "sim_seconds_std",
        "fitted_robots",
        "regression_seconds_mean",
        "regression_seconds_std",
    ];
}

/// One row per method with timings.
pub fn data(run: &Run) -> Vec<TimingsRow> {
    let mut rows = Vec::new();
    for method in run.methods() {
        let all: Vec<&TimingRow> = run
            .trials_of(method)
            .iter()
            .flat_map(|t| &t.timings)
            .collect();
        if all.is_empty() {
            continue;
        }
        let sim: Vec<f64> = all.iter().map(|t| t.sim_seconds).collect();
        let fit: Vec<f64> = all
            .iter()
            .map(|t| t.regression_seconds)
            .filter(|&r| r > 0.0)
            .collect();
        let ms = stats::moments(&sim).expect("non-empty");
        let mf = stats::moments(&fit);
        rows.push(TimingsRow {
            method,
            robots: ms.n,
            sim_seconds_mean: ms.mean,
            sim_seconds_std: ms.std,
            fitted_robots: fit.len(),
            regression_seconds_mean: mf.map(|m| m.mean),
            regression_seconds_std: mf.and_then(|m| m.std),
        });
    }
    rows
}

/// Writes `timings.csv` and draws `timings.svg`: simulation and fitting bars per method.
pub fn draw(rows: Vec<TimingsRow>, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "timings".into(),
        title: "Wall time per robot: simulation vs equation fitting (paper Figure 7)".into(),
        caption: "Mean seconds per robot from timings.csv: simulation over every evaluated robot, \
                  fitting over the robots whose equations were fitted (regression_seconds > 0; \
                  for AFPO only the knee robots, fitted after evolution). Error bars: one standard \
                  deviation. Wall-clock facts of this machine and its workers, not of the method."
            .into(),
        ..Section::default()
    };
    if rows.is_empty() {
        s.missing.push("no timings.csv in any trial".into());
        return Ok(s);
    }
    let mut bars = Vec::new();
    let mut names = Vec::new();
    for r in &rows {
        let x = names.len() as f64;
        names.push(r.method.label().to_string());
        bars.push(Bar {
            x: x - 0.18,
            width: 0.34,
            value: r.sim_seconds_mean,
            error: r.sim_seconds_std,
            color: plot::X_COLOR,
            label: "simulation".into(),
        });
        if let Some(mean) = r.regression_seconds_mean {
            bars.push(Bar {
                x: x + 0.18,
                width: 0.34,
                value: mean,
                error: r.regression_seconds_std,
                color: plot::palette(4),
                label: "equation fitting".into(),
            });
        }
    }
    s.data.push(out.csv("timings.csv", &rows)?);
    let panel = Panel {
        title: "Mean wall time per robot".into(),
        x_label: "method".into(),
        y_label: "seconds".into(),
        bars,
        categories: Some(names),
        ..Panel::default()
    };
    s.figures
        .push(out.svg("timings.svg", &[panel], 1, (640, 440))?);
    s.html = "<p>The paper: simulation 1280.29 s, PySR fitting 109.30 s per robot (PyBullet, \
              10,000 steps). AFPO's knee robots are fitted after evolution, in the trial's final \
              re-evaluation, whose time timings.csv does not record, so AFPO shows simulation \
              only.</p>"
        .to_string();
    Ok(s)
}
