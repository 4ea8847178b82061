//! Figure 3: per generation, averaged over trials, the population's mean efficacy with the
//! authors' bootstrap interval (as the paper draws it), and beside it the best efficacy among
//! the parents with a 95% t confidence band.

use std::collections::BTreeMap;

use serde::Serialize;

use super::{Out, Row, Section, reached_by_all, stem};
use crate::ReportError;
use crate::load::Run;
use crate::plot::{self, Panel, Series};
use crate::stats;
use results::{Method, float};

/// One method's best efficacy at one generation (`efficacy-over-generations.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EfficacyRow {
    /// The method.
    pub method: Method,
    /// The generation.
    pub generation: u32,
    /// How many trials reached it.
    pub trials: usize,
    /// Mean over those trials of the best efficacy among the parents.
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
}

impl Row for EfficacyRow {
    const HEADER: &'static [&'static str] = &[
        "method",
        "generation",
        "trials",
        "mean",
        "std",
        "ci95_low",
        "ci95_high",
    ];
}

/// One method's population mean efficacy at one generation (`population-efficacy.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PopulationRow {
    /// The method.
    pub method: Method,
    /// The generation.
    pub generation: u32,
    /// How many trials reached it.
    pub trials: usize,
    /// Mean over those trials of the mean efficacy of the trial's population (its parents).
    #[serde(with = "float::plain")]
    pub mean: f64,
    /// Lower end of the 95% BCa bootstrap interval of that mean over trials.
    #[serde(with = "float::plain::option")]
    pub ci95_low: Option<f64>,
    /// Upper end of it.
    #[serde(with = "float::plain::option")]
    pub ci95_high: Option<f64>,
}

impl Row for PopulationRow {
    const HEADER: &'static [&'static str] = &[
        "method",
        "generation",
        "trials",
        "mean",
        "ci95_low",
        "ci95_high",
    ];
}

/// The bootstrap's seed for one method and generation: fixed, so the band is the same on every
/// build of the report.
fn bootstrap_seed(method: Method, generation: u32) -> u64 {
    let m = Method::ALL.iter().position(|&x| x == method).unwrap_or(0) as u64;
    (m << 32) | u64::from(generation)
}

/// What the figure draws: per method, per generation, in method then generation order.
#[derive(Debug, Clone, Default)]
pub struct Efficacy {
    /// The rows.
    pub rows: Vec<EfficacyRow>,
    /// The population means (the paper's curve).
    pub population: Vec<PopulationRow>,
    /// What could not be drawn.
    pub missing: Vec<String>,
}

/// The best efficacy among the parents of every trial and generation, summarised over trials.
pub fn data(run: &Run) -> Efficacy {
    let mut out = Efficacy::default();
    for method in run.methods() {
        let mut per_gen: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
        let mut pop_gen: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
        for t in run.trials_of(method) {
            let mut best: BTreeMap<u32, f64> = BTreeMap::new();
            let mut all: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
            for sv in &t.survivors {
                let e = best.entry(sv.generation).or_insert(f64::NEG_INFINITY);
                *e = e.max(sv.efficacy);
                all.entry(sv.generation).or_default().push(sv.efficacy);
            }
            for (g, b) in best {
                per_gen.entry(g).or_default().push(b);
            }
            for (g, v) in all {
                pop_gen
                    .entry(g)
                    .or_default()
                    .push(v.iter().sum::<f64>() / v.len() as f64);
            }
        }
        for (g, vals) in &pop_gen {
            let ci = stats::bootstrap_mean_ci(
                vals,
                stats::BOOTSTRAP_RESAMPLES,
                bootstrap_seed(method, *g),
            );
            out.population.push(PopulationRow {
                method,
                generation: *g,
                trials: vals.len(),
                mean: vals.iter().sum::<f64>() / vals.len() as f64,
                ci95_low: ci.map(|c| c.0),
                ci95_high: ci.map(|c| c.1),
            });
        }
        if per_gen.is_empty() {
            out.missing.push(format!("no {method} generations.csv"));
            continue;
        }
        for (g, vals) in &per_gen {
            let m = stats::moments(vals).expect("non-empty");
            out.rows.push(EfficacyRow {
                method,
                generation: *g,
                trials: m.n,
                mean: m.mean,
                std: m.std,
                ci95_low: m.ci95.map(|c| c.0),
                ci95_high: m.ci95.map(|c| c.1),
            });
        }
    }
    out
}

/// The rows of `method`.
fn of(rows: &[EfficacyRow], method: Method) -> impl Iterator<Item = &EfficacyRow> {
    rows.iter().filter(move |r| r.method == method)
}

/// Writes `efficacy-over-generations.csv` and draws its SVG: each method's mean and band.
pub fn draw(efficacy: Efficacy, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "efficacy".into(),
        title: "Task efficacy over generations (paper Figure 3)".into(),
        caption: format!(
            "First, as the paper draws Figure 3: for each generation, the mean efficacy of each \
             trial's population (its surviving parents), averaged over the trials that reached \
             that generation; the band is the 95% bootstrap interval of that average over \
             trials, as the authors' analysis computes it (BCa, {} resamples of the trials, \
             seeded by method and generation so it is the same on every build; absent where \
             fewer than two trials contribute). Second: the highest efficacy among each trial's \
             parents, averaged likewise, with the 95% t interval of that mean (mean -/+ \
             t(0.975, n-1) s / sqrt(n)). In a run still going, the generations not every trial \
             has reached yet are left out of both figures (the CSV keeps them, with how many \
             trials they average).",
            stats::BOOTSTRAP_RESAMPLES
        ),
        missing: efficacy.missing,
        ..Section::default()
    };
    let rows = efficacy.rows;
    let population = efficacy.population;
    let pop_series: Vec<Series> = Method::ALL
        .into_iter()
        .filter(|&m| population.iter().any(|r| r.method == m))
        .map(|method| {
            let of_method: Vec<&PopulationRow> =
                population.iter().filter(|r| r.method == method).collect();
            let counts: Vec<(u32, usize)> =
                of_method.iter().map(|r| (r.generation, r.trials)).collect();
            let (drawn, _) = reached_by_all(method, &counts);
            Series::band(
                method.label().to_string(),
                plot::method_color(method),
                of_method[..drawn]
                    .iter()
                    .map(|r| (r.generation, r.mean, r.ci95_low, r.ci95_high)),
            )
        })
        .collect();
    if !pop_series.is_empty() {
        s.data
            .push(out.csv(&format!("{}.csv", stem::POPULATION_EFFICACY), &population)?);
        let panel = Panel {
            title: "Population mean efficacy, mean over trials".into(),
            x_label: "generation".into(),
            y_label: "task efficacy (m)".into(),
            series: pop_series,
            ..Panel::default()
        };
        s.figures.push(out.svg(
            &format!("{}.svg", stem::POPULATION_EFFICACY),
            &[panel],
            1,
            (plot::COLUMN_PX, 760),
        )?);
    }
    let mut series = Vec::new();
    for method in Method::ALL {
        let of_method: Vec<&EfficacyRow> = of(&rows, method).collect();
        if of_method.is_empty() {
            continue;
        }
        let counts: Vec<(u32, usize)> =
            of_method.iter().map(|r| (r.generation, r.trials)).collect();
        let (drawn, note) = reached_by_all(method, &counts);
        s.missing.extend(note);
        series.push(Series::band(
            method.label().to_string(),
            plot::method_color(method),
            of_method[..drawn]
                .iter()
                .map(|r| (r.generation, r.mean, r.ci95_low, r.ci95_high)),
        ));
    }
    if series.is_empty() {
        return Ok(s);
    }
    s.data
        .push(out.csv(&format!("{}.csv", stem::EFFICACY), &rows)?);
    let panel = Panel {
        title: "Best parent's efficacy, mean over trials".into(),
        x_label: "generation".into(),
        y_label: "task efficacy (m)".into(),
        series,
        ..Panel::default()
    };
    s.figures.push(out.svg(
        &format!("{}.svg", stem::EFFICACY),
        &[panel],
        1,
        (plot::COLUMN_PX, 760),
    )?);
    let afpo: BTreeMap<u32, (f64, f64)> = of(&rows, Method::Afpo)
        .filter_map(|r| Some((r.generation, (r.ci95_low?, r.ci95_high?))))
        .collect();
    let banded: Vec<(f64, (f64, f64))> = of(&rows, Method::Precog)
        .filter_map(|r| Some((r.mean, *afpo.get(&r.generation)?)))
        .collect();
    if !banded.is_empty() {
        let inside = banded
            .iter()
            .filter(|(mean, (lo, hi))| lo <= mean && mean <= hi)
            .count();
        s.html = format!(
            "<p>PRECOG's mean lies inside AFPO's 95% band in {inside} of {} generations (the \
             paper: PRECOG's mean stays within AFPO's band).</p>",
            banded.len()
        );
    }
    Ok(s)
}
