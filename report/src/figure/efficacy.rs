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
    draw_population(&efficacy.population, out, &mut s)?;
    if !draw_best(&efficacy.rows, out, &mut s)? {
        return Ok(s);
    }
    s.html = sentences(&efficacy.population, &efficacy.rows)
        .into_iter()
        .map(|p| format!("<p>{}</p>", super::esc(&p)))
        .collect();
    Ok(s)
}

/// The first figure, as the paper draws Figure 3: the population mean of each method, over the
/// generations every trial has reached.
fn draw_population(
    population: &[PopulationRow],
    out: &Out,
    s: &mut Section,
) -> Result<(), ReportError> {
    let (series, _) = band_series(population, |r| {
        (
            r.method,
            r.generation,
            r.trials,
            (r.mean, r.ci95_low, r.ci95_high),
        )
    });
    let title = "Population mean efficacy, mean over trials";
    if !series.is_empty() {
        figure(s, out, stem::POPULATION_EFFICACY, title, population, series)?;
    }
    Ok(())
}

/// The second figure: the best parent's efficacy of each method; whether there was one to draw.
fn draw_best(rows: &[EfficacyRow], out: &Out, s: &mut Section) -> Result<bool, ReportError> {
    let (series, notes) = band_series(rows, |r| {
        (
            r.method,
            r.generation,
            r.trials,
            (r.mean, r.ci95_low, r.ci95_high),
        )
    });
    s.missing.extend(notes);
    if series.is_empty() {
        return Ok(false);
    }
    let title = "Best parent's efficacy, mean over trials";
    figure(s, out, stem::EFFICACY, title, rows, series)?;
    Ok(true)
}

/// Each method's band over the generations all its trials have reached, from rows read as
/// (method, generation, trials averaged, band); and the notes on generations left out.
fn band_series<R>(
    rows: &[R],
    read: impl Fn(&R) -> (Method, u32, usize, Band),
) -> (Vec<Series>, Vec<String>) {
    let mut series = Vec::new();
    let mut notes = Vec::new();
    for method in Method::ALL {
        let of_method: Vec<(u32, usize, Band)> = rows
            .iter()
            .map(&read)
            .filter(|r| r.0 == method)
            .map(|(_, g, trials, band)| (g, trials, band))
            .collect();
        if of_method.is_empty() {
            continue;
        }
        let counts: Vec<(u32, usize)> = of_method.iter().map(|r| (r.0, r.1)).collect();
        let (drawn, note) = reached_by_all(method, &counts);
        notes.extend(note);
        series.push(Series::band(
            method.label().to_string(),
            plot::method_color(method),
            of_method[..drawn]
                .iter()
                .map(|&(g, _, (mean, low, high))| (g, mean, low, high)),
        ));
    }
    (series, notes)
}

/// Writes `{stem}.csv` from `rows` and draws `{stem}.svg`, one panel of efficacy over
/// generations.
fn figure<R: Row>(
    s: &mut Section,
    out: &Out,
    stem: &str,
    title: &str,
    rows: &[R],
    series: Vec<Series>,
) -> Result<(), ReportError> {
    s.data.push(out.csv(&format!("{stem}.csv"), rows)?);
    let panel = Panel {
        title: title.into(),
        x_label: "generation".into(),
        y_label: "task efficacy (m)".into(),
        series,
        ..Panel::default()
    };
    s.figures
        .push(out.svg(&format!("{stem}.svg"), &[panel], 1, (plot::COLUMN_PX, 760))?);
    Ok(())
}

/// The sentences under the figures: where the methods' bands part, on each panel.
fn sentences(population: &[PopulationRow], rows: &[EfficacyRow]) -> Vec<String> {
    let curve = |points: &[(Method, u32, Band)], method| -> Curve {
        points
            .iter()
            .filter(|p| p.0 == method)
            .map(|&(_, g, band)| (g, band))
            .collect()
    };
    let pop_points: Vec<_> = population
        .iter()
        .map(|r| (r.method, r.generation, (r.mean, r.ci95_low, r.ci95_high)))
        .collect();
    let best_points: Vec<_> = rows
        .iter()
        .map(|r| (r.method, r.generation, (r.mean, r.ci95_low, r.ci95_high)))
        .collect();
    [
        band_sentence(
            "On the first panel, the population mean as the paper draws Figure 3",
            &curve(&pop_points, Method::Precog),
            &curve(&pop_points, Method::Afpo),
        ),
        band_sentence(
            "On the second panel, the best parent",
            &curve(&best_points, Method::Precog),
            &curve(&best_points, Method::Afpo),
        ),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// A generation's mean and its 95% band (absent where fewer than two trials contribute).
type Band = (f64, Option<f64>, Option<f64>);

/// One method's curve on a panel: per generation, the mean and its band.
type Curve = BTreeMap<u32, Band>;

/// A generation where both methods have a band: the generation, PRECOG's mean and band, AFPO's
/// mean and band.
type Paired = (u32, f64, (f64, f64), f64, (f64, f64));

/// How PRECOG's mean sits against AFPO's band on one panel, in a sentence beside the paper's
/// claim (PRECOG's mean stays within AFPO's band): in how many of the generations where both
/// have a band PRECOG's mean is inside AFPO's, and from which generation on the two bands no
/// longer overlap, if they part for good. `None` when no generation has both bands.
pub fn band_sentence(panel: &str, precog: &Curve, afpo: &Curve) -> Option<String> {
    let both: Vec<Paired> = precog
        .iter()
        .filter_map(|(g, (pm, plo, phi))| {
            let (am, alo, ahi) = afpo.get(g)?;
            Some((*g, *pm, ((*plo)?, (*phi)?), *am, ((*alo)?, (*ahi)?)))
        })
        .collect();
    let (last_g, last_p, _, last_a, _) = *both.last()?;
    let inside = both
        .iter()
        .filter(|(_, pm, _, _, (lo, hi))| lo <= pm && pm <= hi)
        .count();
    let apart = |(_, _, (plo, phi), _, (alo, ahi)): &Paired| phi < alo || ahi < plo;
    // The generation from which on every band pair is apart: after the last that overlaps.
    let parted = if apart(both.last().expect("non-empty")) {
        Some(
            both.iter()
                .rposition(|b| !apart(b))
                .map_or(both[0].0, |i| both[i + 1].0),
        )
    } else {
        None
    };
    let mut s = format!(
        "{panel}: PRECOG's mean lies inside AFPO's 95% band in {inside} of {} generations",
        both.len()
    );
    if let Some(from) = parted {
        s.push_str(&format!(
            ", and from generation {from} on the two bands do not overlap"
        ));
    }
    s.push_str(&format!(
        " (generation {last_g}: PRECOG {last_p:.2} m, AFPO {last_a:.2} m). The paper: \
         PRECOG's mean stays within AFPO's band; "
    ));
    s.push_str(if inside == both.len() {
        "so it does here."
    } else if parted.is_some() {
        "here it does not, a finding of this run."
    } else {
        "here it does only in part."
    });
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(points: &[(u32, f64, f64, f64)]) -> Curve {
        points
            .iter()
            .map(|&(g, m, lo, hi)| (g, (m, Some(lo), Some(hi))))
            .collect()
    }

    #[test]
    fn the_sentence_counts_the_panel_it_is_given() {
        let afpo = curve(&[(0, 1.0, 0.5, 1.5), (1, 2.0, 1.5, 2.5), (2, 2.0, 1.8, 2.2)]);
        let inside = curve(&[(0, 1.2, 0.9, 1.6), (1, 2.1, 1.6, 2.6), (2, 2.1, 1.9, 2.3)]);
        let s = band_sentence("P", &inside, &afpo).unwrap();
        assert!(
            s.starts_with("P: PRECOG's mean lies inside AFPO's 95% band in 3 of 3"),
            "{s}"
        );
        assert!(s.ends_with("so it does here."), "{s}");
        let parting = curve(&[(0, 1.2, 0.9, 1.6), (1, 3.0, 2.6, 3.4), (2, 3.5, 3.0, 4.0)]);
        let s = band_sentence("P", &parting, &afpo).unwrap();
        assert!(
            s.contains("in 1 of 3 generations, and from generation 1 on"),
            "{s}"
        );
        assert!(
            s.contains("(generation 2: PRECOG 3.50 m, AFPO 2.00 m)"),
            "{s}"
        );
        assert!(s.ends_with("a finding of this run."), "{s}");
        let rejoined = curve(&[(0, 3.0, 2.6, 3.4), (1, 3.0, 2.6, 3.4), (2, 2.1, 1.9, 2.3)]);
        let s = band_sentence("P", &rejoined, &afpo).unwrap();
        assert!(s.contains("in 1 of 3 generations (generation 2"), "{s}");
        assert!(s.ends_with("only in part."), "{s}");
        let apart = curve(&[(0, 3.0, 2.6, 3.4), (1, 3.0, 2.6, 3.4), (2, 3.5, 3.0, 4.0)]);
        let s = band_sentence("P", &apart, &afpo).unwrap();
        assert!(
            s.contains("in 0 of 3 generations, and from generation 0 on"),
            "{s}"
        );
        assert_eq!(band_sentence("P", &Curve::new(), &afpo), None);
    }
}
