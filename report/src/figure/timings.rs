//! Figure 7: wall time per robot of simulation and of equation fitting (medians, quartiles).

use serde::Serialize;

use super::{Out, Row, Section, stem};
use crate::ReportError;
use crate::load::Run;
use crate::plot::{self, Bar, Interval, Panel};
use crate::stats;
use results::{Method, TimingRow, float};

/// One method's wall times (`timings.csv`): medians and quartiles (wall times are skewed by
/// the occasional slow robot), and the mean the paper reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingsRow {
    /// The method.
    pub method: Method,
    /// Robots simulated.
    pub robots: usize,
    /// Median simulation seconds per robot.
    #[serde(with = "float::plain")]
    pub sim_seconds_median: f64,
    /// Their first quartile.
    #[serde(with = "float::plain")]
    pub sim_seconds_q1: f64,
    /// Their third quartile.
    #[serde(with = "float::plain")]
    pub sim_seconds_q3: f64,
    /// Their mean.
    #[serde(with = "float::plain")]
    pub sim_seconds_mean: f64,
    /// Robots whose equations were fitted.
    pub fitted_robots: usize,
    /// Median fitting seconds per fitted robot.
    #[serde(with = "float::plain::option")]
    pub regression_seconds_median: Option<f64>,
    /// Their first quartile.
    #[serde(with = "float::plain::option")]
    pub regression_seconds_q1: Option<f64>,
    /// Their third quartile.
    #[serde(with = "float::plain::option")]
    pub regression_seconds_q3: Option<f64>,
    /// Their mean.
    #[serde(with = "float::plain::option")]
    pub regression_seconds_mean: Option<f64>,
}

impl Row for TimingsRow {
    const HEADER: &'static [&'static str] = &[
        "method",
        "robots",
        "sim_seconds_median",
        "sim_seconds_q1",
        "sim_seconds_q3",
        "sim_seconds_mean",
        "fitted_robots",
        "regression_seconds_median",
        "regression_seconds_q1",
        "regression_seconds_q3",
        "regression_seconds_mean",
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
        let q = |v: &[f64], p| stats::quantile(v, p);
        let mean = |v: &[f64]| stats::moments(v).map(|m| m.mean);
        rows.push(TimingsRow {
            method,
            robots: sim.len(),
            sim_seconds_median: q(&sim, 0.5).expect("non-empty"),
            sim_seconds_q1: q(&sim, 0.25).expect("non-empty"),
            sim_seconds_q3: q(&sim, 0.75).expect("non-empty"),
            sim_seconds_mean: mean(&sim).expect("non-empty"),
            fitted_robots: fit.len(),
            regression_seconds_median: q(&fit, 0.5),
            regression_seconds_q1: q(&fit, 0.25),
            regression_seconds_q3: q(&fit, 0.75),
            regression_seconds_mean: mean(&fit),
        });
    }
    rows
}

/// Writes `timings.csv` and draws `timings.svg`: simulation and fitting bars per method.
pub fn draw(rows: Vec<TimingsRow>, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "timings".into(),
        title: "Wall time per robot: simulation vs equation fitting (paper Figure 7)".into(),
        caption: "Median seconds per robot from timings.csv (bars), with the first and third \
                  quartiles (whiskers): simulation over every evaluated robot, fitting over the \
                  robots whose equations were fitted (regression_seconds > 0; for AFPO only the \
                  knee robots, fitted after evolution). timings.csv also gives the means, which \
                  the paper reports. Wall-clock facts of this machine and its workers, not of the \
                  method."
            .into(),
        ..Section::default()
    };
    if rows.is_empty() {
        s.missing.push("no timings.csv in any trial".into());
        return Ok(s);
    }
    let mut bars = Vec::new();
    let mut intervals = Vec::new();
    let mut names = Vec::new();
    for r in &rows {
        let x = names.len() as f64;
        names.push(r.method.label().to_string());
        bars.push(Bar {
            x: x - 0.18,
            width: 0.34,
            value: r.sim_seconds_median,
            error: None,
            color: plot::X_COLOR,
            label: "simulation".into(),
        });
        intervals.push(Interval {
            x: x - 0.18,
            low: r.sim_seconds_q1,
            high: r.sim_seconds_q3,
            cap: 0.06,
        });
        if let (Some(median), Some(low), Some(high)) = (
            r.regression_seconds_median,
            r.regression_seconds_q1,
            r.regression_seconds_q3,
        ) {
            bars.push(Bar {
                x: x + 0.18,
                width: 0.34,
                value: median,
                error: None,
                color: plot::palette(4),
                label: "equation fitting".into(),
            });
            intervals.push(Interval {
                x: x + 0.18,
                low,
                high,
                cap: 0.06,
            });
        }
    }
    s.data
        .push(out.csv(&format!("{}.csv", stem::TIMINGS), &rows)?);
    let panel = Panel {
        title: "Wall time per robot".into(),
        x_label: "method".into(),
        y_label: "seconds (median, quartiles)".into(),
        bars,
        intervals,
        categories: Some(names),
        ..Panel::default()
    };
    s.figures.push(out.svg(
        &format!("{}.svg", stem::TIMINGS),
        &[panel],
        1,
        (plot::COLUMN_PX, 720),
    )?);
    s.html = "<p>The paper: simulation 1280.29 s, PySR fitting 109.30 s per robot (PyBullet, \
              10,000 steps). AFPO's knee robots are fitted after evolution, in the trial's final \
              re-evaluation, whose time timings.csv does not record, so AFPO shows simulation \
              only.</p>"
        .to_string();
    Ok(s)
}
