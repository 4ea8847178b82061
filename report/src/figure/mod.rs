//! The report's figures, one module each. Every module has a typed row type (the CSV file behind
//! the figure, written through the results crate's CSV writer and float policy), a data function
//! (run -> rows and what the drawing needs besides) and a draw function (rows -> SVG and the
//! [`Section`] of the page that shows it). What a figure could not draw is a note in its section.

pub mod efficacy;
mod equations;
pub mod fronts;
pub mod hall_of_fame;
pub mod hypervolume;
pub mod knee_operators;
pub mod knee_paths;
pub mod knees;
pub mod lengths;
pub mod meta_front;
pub mod operators;
pub mod sample_robots;
pub mod timings;
mod trajectories;

use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::ReportError;
use super::load::{Run, Trial};
use super::plot::{self, Panel};
use results::Method;
use results::pareto::{Objectives, non_dominated};
use results::store::csv_text;

/// One section of the page.
#[derive(Debug, Clone, Default)]
pub struct Section {
    /// HTML anchor.
    pub id: String,
    /// Heading.
    pub title: String,
    /// What the figure shows and how its numbers were computed (plain text).
    pub caption: String,
    /// SVG files drawn, relative to the report directory.
    pub figures: Vec<String>,
    /// CSV files written, relative to the report directory.
    pub data: Vec<String>,
    /// Extra HTML (tables), already escaped.
    pub html: String,
    /// What is missing for this section.
    pub missing: Vec<String>,
}

/// A row of a figure's CSV file: its serde fields are the cells, [`Row::HEADER`] their names in
/// field order (written even when a file has no rows, which serde's own header cannot do).
pub trait Row: Serialize {
    /// The column names, in field order.
    const HEADER: &'static [&'static str];
}

impl<R: Row> Row for &R {
    const HEADER: &'static [&'static str] = R::HEADER;
}

/// Where the report is being written.
#[derive(Debug)]
pub struct Out {
    /// The directory being filled.
    pub dir: PathBuf,
}

impl Out {
    /// Writes the CSV file `name`: the header of `R`, then `rows`.
    pub fn csv<R: Row>(&self, name: &str, rows: &[R]) -> Result<String, ReportError> {
        let path = self.dir.join(name);
        let io = |source| ReportError::Io {
            path: path.clone(),
            source,
        };
        let mut text = csv_text([R::HEADER]).map_err(io)?;
        text.push_str(&csv_text(rows).map_err(io)?);
        fs::write(&path, text).map_err(io)?;
        Ok(name.to_string())
    }

    /// Draws `panels` into the SVG file `name`, with its PNG and PDF beside it
    /// ([`crate::export`]).
    pub fn svg(
        &self,
        name: &str,
        panels: &[Panel],
        columns: usize,
        size: (u32, u32),
    ) -> Result<String, ReportError> {
        let path = self.dir.join(name);
        plot::draw(&path, panels, columns, size)?;
        crate::export::beside(&path)?;
        Ok(name.to_string())
    }
}

/// The stem of each figure's files (`STEM.svg` with `STEM.png`, `STEM.pdf` and the data in
/// `STEM.csv` beside it): the figure modules name their files from these, and [`stems`] lists
/// them all.
pub mod stem {
    use results::Method;

    /// Every generation's front of `method` (paper Figure 2).
    pub fn fronts(method: Method) -> String {
        format!("fronts-{method}")
    }
    /// The best parent's efficacy over generations (paper Figure 3).
    pub const EFFICACY: &str = "efficacy-over-generations";
    /// The population's mean efficacy over generations.
    pub const POPULATION_EFFICACY: &str = "population-efficacy";
    /// The hypervolume of the front over generations.
    pub const HYPERVOLUME: &str = "hypervolume-over-generations";
    /// Every trial's knee robot.
    pub const KNEES: &str = "knees";
    /// The paths of the meta-front of `method`.
    pub fn meta_front(method: Method) -> String {
        format!("meta-front-{method}")
    }
    /// The paths of the front of `method`'s sample trial.
    pub fn sample_robots(method: Method) -> String {
        format!("sample-robots-{method}")
    }
    /// The knee robots' paths.
    pub const KNEE_PATHS: &str = "knee-paths";
    /// Simulation and fitting time per evaluation.
    pub const TIMINGS: &str = "timings";
    /// Operator use in the fitted equations.
    pub const OPERATORS: &str = "operators";
    /// Operator use in the knee robots' equations, by method.
    pub const KNEE_OPERATORS: &str = "knee-operators";
    /// The fitted equations' lengths.
    pub const EQUATION_LENGTHS: &str = "equation-lengths";
}

/// The stem of every figure the report of a finished run of `methods` draws, in the page's
/// order ([`stem`]).
pub fn stems(methods: &[Method]) -> Vec<String> {
    let per_method = |name: fn(Method) -> String| methods.iter().map(move |&m| name(m));
    per_method(stem::fronts)
        .chain(
            [
                stem::POPULATION_EFFICACY,
                stem::EFFICACY,
                stem::HYPERVOLUME,
                stem::KNEES,
            ]
            .map(String::from),
        )
        .chain(per_method(stem::meta_front))
        .chain(per_method(stem::sample_robots))
        .chain(
            [
                stem::KNEE_PATHS,
                stem::TIMINGS,
                stem::OPERATORS,
                stem::KNEE_OPERATORS,
                stem::EQUATION_LENGTHS,
            ]
            .map(String::from),
        )
        .collect()
}

/// Every section of the page, in the page's order, each drawn into `out`.
pub fn all(run: &Run, out: &Out) -> Result<Vec<Section>, ReportError> {
    let equations = equations::data(run);
    Ok(vec![
        fronts::draw(fronts::data(run), out)?,
        efficacy::draw(efficacy::data(run), out)?,
        hypervolume::draw(hypervolume::data(run), out)?,
        hall_of_fame::draw(hall_of_fame::data(run), out)?,
        knees::draw(knees::data(run), out)?,
        meta_front::draw(meta_front::data(run)?, out)?,
        sample_robots::draw(sample_robots::data(run)?, out)?,
        knee_paths::draw(knee_paths::data(run)?, out)?,
        timings::draw(timings::data(run), out)?,
        operators::draw(operators::data(&equations), out)?,
        knee_operators::draw(knee_operators::data(run), out)?,
        lengths::draw(lengths::data(&equations), out)?,
        crate::tidy::draw(run, out)?,
    ])
}

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The generations drawn in per-generation figures: 0, 10, 20, ... and the last one.
pub fn every_tenth(last: u32) -> Vec<u32> {
    let mut g: Vec<u32> = (0..=last).step_by(10).collect();
    if g.last() != Some(&last) {
        g.push(last);
    }
    g
}

/// How much of a per-generation mean over trials to draw: the generations up to the first that
/// fewer trials reached than the most that reached any (a partial run's frontier, where a mean
/// over the few trials already there would mislead). `trials` are the trial counts in generation
/// order; returns how many generations to draw and, if any are left out, a note saying so.
pub fn reached_by_all(method: Method, trials: &[(u32, usize)]) -> (usize, Option<String>) {
    let most = trials.iter().map(|&(_, n)| n).max().unwrap_or(0);
    let drawn = trials.iter().take_while(|&&(_, n)| n == most).count();
    let note = trials.get(drawn).map(|&(first, n)| {
        let last = trials.last().map_or(first, |&(g, _)| g);
        let span = if last == first {
            format!("generation {first} is")
        } else {
            format!("generations {first}-{last} are")
        };
        format!(
            "{}: {span} not drawn yet; {n} of {most} trials have reached generation {first} so \
             far, and a mean over the trials ahead would mislead (the CSV has every generation \
             with its trial count)",
            method.label()
        )
    });
    (drawn, note)
}

/// The trial shown where the paper shows "a sample trial": the lowest-numbered finished trial
/// (with a knee), else the lowest-numbered one with any generations.
pub fn sample_trial(run: &Run, method: Method) -> Option<&Trial> {
    let trials = run.trials_of(method);
    trials
        .iter()
        .find(|t| t.knee.is_some() && !t.survivors.is_empty())
        .or_else(|| trials.iter().find(|t| !t.survivors.is_empty()))
}

/// Indices of the points `(id, a, b)` not dominated by another (both coordinates maximised),
/// by the evolution's own dominance and its tie rule.
pub fn pareto_front(points: &[(u64, f64, f64)]) -> Vec<usize> {
    let objectives: Vec<Objectives> = points
        .iter()
        .map(|&(id, a, b)| Objectives::new(id, a, b))
        .collect();
    non_dominated(&objectives)
}

/// At most `n` of `len` indices, evenly spread and always including the first and last.
fn spread(len: usize, n: usize) -> Vec<usize> {
    if len <= n {
        return (0..len).collect();
    }
    let mut v: Vec<usize> = (0..n)
        .map(|i| (i as f64 * (len - 1) as f64 / (n - 1) as f64).round() as usize)
        .collect();
    v.dedup();
    v
}

/// Every `k`-th point of a path so that at most about `max` remain, always keeping the last.
fn thin(n: usize, max: usize) -> Vec<usize> {
    if n == 0 {
        return Vec::new();
    }
    let k = n.div_ceil(max).max(1);
    let mut v: Vec<usize> = (0..n).step_by(k).collect();
    if v.last() != Some(&(n - 1)) {
        v.push(n - 1);
    }
    v
}

/// Path of a run file relative to the report directory (`../precog/trial-00/...`).
fn run_link(run: &Run, file: &Path) -> String {
    let rel = file.strip_prefix(&run.dir).unwrap_or(file);
    let parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    format!("../{}", parts.join("/"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_partial_runs_frontier_is_left_out_and_said() {
        let m = Method::Afpo;
        assert_eq!(reached_by_all(m, &[]), (0, None));
        assert_eq!(reached_by_all(m, &[(0, 30), (1, 30)]), (2, None));
        let (drawn, note) = reached_by_all(m, &[(0, 30), (1, 30), (2, 2)]);
        assert_eq!(drawn, 2);
        let note = note.unwrap();
        assert!(
            note.contains("AFPO: generation 2 is not drawn yet; 2 of 30"),
            "{note}"
        );
        let (drawn, note) = reached_by_all(m, &[(0, 5), (1, 3), (2, 1)]);
        assert_eq!(drawn, 1);
        assert!(
            note.unwrap()
                .contains("generations 1-2 are not drawn yet; 3 of 5")
        );
    }

    /// Serde's own header of one row, to compare with [`Row::HEADER`].
    fn serde_header<R: Row>(row: R) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(row).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        text.lines().next().unwrap().to_string()
    }

    #[test]
    fn every_header_names_the_fields_in_order() {
        let m = Method::Precog;
        let checks = [
            (
                serde_header(fronts::FrontRow::default()),
                fronts::FrontRow::HEADER,
            ),
            (
                serde_header(efficacy::EfficacyRow {
                    method: m,
                    generation: 0,
                    trials: 1,
                    mean: 0.0,
                    std: None,
                    ci95_low: None,
                    ci95_high: None,
                }),
                efficacy::EfficacyRow::HEADER,
            ),
            (
                serde_header(efficacy::PopulationRow {
                    method: m,
                    generation: 0,
                    trials: 1,
                    mean: 0.0,
                    ci95_low: None,
                    ci95_high: None,
                }),
                efficacy::PopulationRow::HEADER,
            ),
            (
                serde_header(knees::KneeRow {
                    method: m,
                    trial: 0,
                    id: 0,
                    efficacy: 0.0,
                    predictability: None,
                    r2_x: None,
                    r2_y: None,
                    found_knee: true,
                    eq_x: String::new(),
                    eq_y: String::new(),
                }),
                knees::KneeRow::HEADER,
            ),
            (
                serde_header(trajectories::TrajectoryRow::default()),
                trajectories::TrajectoryRow::HEADER,
            ),
            (
                serde_header(knee_paths::PathRow {
                    method: m,
                    trial: 0,
                    id: 0,
                    step: 0.0,
                    x: 0.0,
                    y: 0.0,
                }),
                knee_paths::PathRow::HEADER,
            ),
            (
                serde_header(timings::TimingsRow {
                    method: m,
                    robots: 1,
                    sim_seconds_median: 0.0,
                    sim_seconds_q1: 0.0,
                    sim_seconds_q3: 0.0,
                    sim_seconds_mean: 0.0,
                    fitted_robots: 0,
                    regression_seconds_median: None,
                    regression_seconds_q1: None,
                    regression_seconds_q3: None,
                    regression_seconds_mean: None,
                }),
                timings::TimingsRow::HEADER,
            ),
            (
                serde_header(operators::OperatorRow::default()),
                operators::OperatorRow::HEADER,
            ),
            (
                serde_header(knee_operators::KneeOperatorRow {
                    method: m,
                    knees: 1,
                    equations: 2,
                    operator: "+".into(),
                    count: 1,
                    per_equation: 0.5,
                }),
                knee_operators::KneeOperatorRow::HEADER,
            ),
            (
                serde_header(lengths::LengthRow::default()),
                lengths::LengthRow::HEADER,
            ),
        ];
        for (serde, header) in checks {
            assert_eq!(serde, header.join(","));
        }
    }

    #[test]
    fn spread_and_thin_keep_the_ends() {
        assert_eq!(spread(3, 6), vec![0, 1, 2]);
        assert_eq!(spread(11, 3), vec![0, 5, 10]);
        assert_eq!(thin(5, 2), vec![0, 3, 4]);
        assert!(thin(0, 10).is_empty());
        assert_eq!(every_tenth(25), vec![0, 10, 20, 25]);
        assert_eq!(every_tenth(20), vec![0, 10, 20]);
    }
}
