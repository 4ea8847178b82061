//! The logbook's hypervolume over generations: per method, the mean over trials of the
//! hypervolume of the parents' front (`results::logbook`), with a 95% t confidence band; and a
//! table of each method's robots whose physics diverged.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use serde::Serialize;

use super::{Out, Row, Section, esc, reached_by_all, stem};
use crate::ReportError;
use crate::load::Run;
use crate::plot::{self, Panel, Series};
use crate::stats;
use results::logbook::{AFPO_REFERENCE_AGE, reference};
use results::{Method, float};

/// One method's hypervolume at one generation (`hypervolume-over-generations.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HypervolumeRow {
    /// The method.
    pub method: Method,
    /// The generation.
    pub generation: u32,
    /// How many trials reached it.
    pub trials: usize,
    /// Mean over those trials of the hypervolume of the parents' front.
    #[serde(with = "float::plain")]
    pub mean: f64,
    /// Its sample standard deviation (empty for one trial).
    #[serde(with = "float::plain::option")]
    pub std: Option<f64>,
    /// Lower end of the 95% t confidence interval of the mean.
    #[serde(with = "float::plain::option")]
    pub ci95_low: Option<f64>,
    /// Upper end of it.
    #[serde(with = "float::plain::option")]
    pub ci95_high: Option<f64>,
    /// Mean front size over those trials.
    #[serde(with = "float::plain")]
    pub front_size_mean: f64,
}

impl Row for HypervolumeRow {
    const HEADER: &'static [&'static str] = &[
        "method",
        "generation",
        "trials",
        "mean",
        "std",
        "ci95_low",
        "ci95_high",
        "front_size_mean",
    ];
}

/// One method's count of evaluated and diverged robots.
#[derive(Debug, Clone, PartialEq)]
pub struct DivergedCount {
    /// The method.
    pub method: Method,
    /// Robots evaluated during evolution, all trials.
    pub evaluated: usize,
    /// Of them, robots whose physics diverged.
    pub diverged: usize,
    /// Trials with at least one diverged robot.
    pub trials_with_diverged: usize,
}

/// What the section shows.
#[derive(Debug, Clone, Default)]
pub struct Hypervolume {
    /// The rows, method then generation.
    pub rows: Vec<HypervolumeRow>,
    /// Diverged robots per method.
    pub diverged: Vec<DivergedCount>,
    /// Trials whose logbook was recomputed from `generations.csv` (runs before `logbook.csv`).
    pub recomputed: usize,
    /// What could not be drawn.
    pub missing: Vec<String>,
}

/// The logbooks of every trial, summarised over trials per generation.
pub fn data(run: &Run) -> Hypervolume {
    let mut out = Hypervolume::default();
    for method in run.methods() {
        let trials = run.trials_of(method);
        let mut per_gen: BTreeMap<u32, (Vec<f64>, Vec<f64>)> = BTreeMap::new();
        for t in trials {
            out.recomputed += usize::from(t.logbook_recomputed && !t.logbook.is_empty());
            for r in &t.logbook {
                let e = per_gen.entry(r.generation).or_default();
                e.0.push(r.hypervolume);
                e.1.push(f64::from(r.front_size));
            }
        }
        out.diverged.push(DivergedCount {
            method,
            evaluated: trials.iter().map(|t| t.evaluations.len()).sum(),
            diverged: trials
                .iter()
                .map(|t| t.evaluations.values().filter(|e| e.diverged).count())
                .sum(),
            trials_with_diverged: trials
                .iter()
                .filter(|t| t.evaluations.values().any(|e| e.diverged))
                .count(),
        });
        if per_gen.is_empty() {
            out.missing.push(format!("no {method} generations"));
            continue;
        }
        for (g, (hv, fronts)) in &per_gen {
            let m = stats::moments(hv).expect("non-empty");
            out.rows.push(HypervolumeRow {
                method,
                generation: *g,
                trials: m.n,
                mean: m.mean,
                std: m.std,
                ci95_low: m.ci95.map(|c| c.0),
                ci95_high: m.ci95.map(|c| c.1),
                front_size_mean: fronts.iter().sum::<f64>() / fronts.len() as f64,
            });
        }
    }
    out
}

fn of(rows: &[HypervolumeRow], method: Method) -> impl Iterator<Item = &HypervolumeRow> {
    rows.iter().filter(move |r| r.method == method)
}

/// The rows of `method` every trial reached (see [`reached_by_all`]).
fn drawn(rows: &[HypervolumeRow], method: Method) -> impl Iterator<Item = &HypervolumeRow> {
    let counts: Vec<(u32, usize)> = of(rows, method).map(|r| (r.generation, r.trials)).collect();
    of(rows, method).take(reached_by_all(method, &counts).0)
}

fn reference_text(method: Method) -> String {
    let (e, b) = reference(method);
    match method {
        Method::Precog => format!("efficacy {e} m, predictability {b}"),
        Method::Afpo => format!("efficacy {e} m, age {AFPO_REFERENCE_AGE} generations"),
    }
}

/// Writes `hypervolume-over-generations.csv`, draws one panel per method, and tabulates the
/// diverged robots.
pub fn draw(h: Hypervolume, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "hypervolume".into(),
        title: "Hypervolume of the parents' front over generations (logbook)".into(),
        caption: format!(
            "For each generation, the hypervolume of the non-dominated set of each trial's \
             surviving parents in the method's two objectives, measured from a fixed reference \
             point (PRECOG: {}; AFPO: {}; points not better than it in both add nothing), \
             averaged over the trials that reached that generation; the band is the 95% t \
             confidence interval of that mean. The two methods' objectives differ, so each has \
             its own panel and unit. Per trial, the rows are logbook.csv (or, for runs written \
             before it existed, recomputed from generations.csv by the same function). In a \
             run still going, the generations not every trial has reached yet are left out of \
             the figure (the CSV keeps them).",
            reference_text(Method::Precog),
            reference_text(Method::Afpo)
        ),
        missing: h.missing,
        ..Section::default()
    };
    let rows = h.rows;
    let panels: Vec<Panel> = Method::ALL
        .into_iter()
        .filter(|&m| of(&rows, m).next().is_some())
        .map(|method| Panel {
            title: format!("{}: hypervolume", method.label()),
            x_label: "generation".into(),
            y_label: match method {
                Method::Precog => "hypervolume (m)".into(),
                Method::Afpo => "hypervolume (m x gen.)".into(),
            },
            series: vec![Series::band(
                method.label().to_string(),
                plot::method_color(method),
                drawn(&rows, method).map(|r| (r.generation, r.mean, r.ci95_low, r.ci95_high)),
            )],
            ..Panel::default()
        })
        .collect();
    for method in Method::ALL {
        let counts: Vec<(u32, usize)> = of(&rows, method)
            .map(|r| (r.generation, r.trials))
            .collect();
        s.missing.extend(reached_by_all(method, &counts).1);
    }
    if !panels.is_empty() {
        s.data
            .push(out.csv(&format!("{}.csv", stem::HYPERVOLUME), &rows)?);
        // One column wide, the panels stacked, so the print copy stays readable at 3.3 in.
        s.figures.push(out.svg(
            &format!("{}.svg", stem::HYPERVOLUME),
            &panels,
            1,
            (plot::COLUMN_PX, 760),
        )?);
    }
    if h.recomputed > 0 {
        let _ = write!(
            s.html,
            "<p>{} trial(s) had no logbook.csv; their rows were recomputed from \
             generations.csv.</p>",
            h.recomputed
        );
    }
    if !h.diverged.is_empty() {
        s.html.push_str(
            "<table><tr><th>method</th><th>robots evaluated</th><th>diverged</th>\
             <th>trials with a diverged robot</th></tr>",
        );
        for d in &h.diverged {
            let _ = write!(
                s.html,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(d.method.label()),
                d.evaluated,
                d.diverged,
                d.trials_with_diverged
            );
        }
        s.html.push_str(
            "</table><p>A diverged robot is one whose physics left the documented bounds \
             (docs/model.md); it is recorded with efficacy -inf and ranked last by selection.</p>",
        );
    }
    Ok(s)
}
