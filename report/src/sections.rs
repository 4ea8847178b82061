//! The report's sections: each computes the numbers behind one of the paper's figures from a run,
//! writes them as CSV, draws the figure as SVG, and says what it could not draw.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::ReportError;
use super::figures::{self, Bar, Panel, Series, Style};
use super::load::{self, Run, Trial};
use super::stats;
use results::pareto::{Objectives, non_dominated};
use results::{EvaluationRow, KneeRecord, Method, SecondObjective, TimingRow, Track};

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

/// Where the report is being written.
#[derive(Debug)]
pub struct Out {
    /// The directory being filled.
    pub dir: PathBuf,
}

impl Out {
    /// Writes a CSV file `name` with `header` and `rows`.
    pub fn csv(
        &self,
        name: &str,
        header: &[&str],
        rows: &[Vec<String>],
    ) -> Result<String, ReportError> {
        let path = self.dir.join(name);
        let io = |e: csv::Error| ReportError::BadFile {
            path: path.clone(),
            reason: e.to_string(),
        };
        let mut w = csv::Writer::from_path(&path).map_err(io)?;
        w.write_record(header).map_err(io)?;
        for r in rows {
            w.write_record(r).map_err(io)?;
        }
        w.flush().map_err(|e| ReportError::Io {
            path: path.clone(),
            source: e,
        })?;
        Ok(name.to_string())
    }

    /// Draws `panels` into the SVG file `name`.
    pub fn svg(
        &self,
        name: &str,
        panels: &[Panel],
        columns: usize,
        size: (u32, u32),
    ) -> Result<String, ReportError> {
        figures::draw(&self.dir.join(name), panels, columns, size)?;
        Ok(name.to_string())
    }
}

/// A number as written in the CSV files: Rust's shortest round-trip form (`-inf` for -infinity).
pub fn num(v: f64) -> String {
    v.to_string()
}

fn opt(v: Option<f64>) -> String {
    v.map(num).unwrap_or_default()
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

/// Figure 2: the Pareto front of the surviving parents of one trial every 10 generations.
pub fn fronts(run: &Run, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "fronts".into(),
        title: "Pareto fronts every 10 generations (paper Figure 2)".into(),
        caption: "The non-dominated robots among the surviving parents (generations.csv) of the \
                  sample trial at generations 0, 10, 20, ... and the last. PRECOG maximises \
                  efficacy and predictability; AFPO maximises efficacy and minimises age."
            .into(),
        ..Section::default()
    };
    for method in run.methods() {
        let Some(trial) = sample_trial(run, method) else {
            s.missing
                .push(format!("no {method} trial with generations.csv"));
            continue;
        };
        // Fronts in (efficacy, predictability), or in (efficacy, -age).
        let precog = method.spec().second == SecondObjective::Predictability;
        let Some(last) = trial.last_generation() else {
            continue;
        };
        let mut series = Vec::new();
        let mut rows = Vec::new();
        for (i, g) in every_tenth(last).into_iter().enumerate() {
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
            for &j in &front {
                let m = members[j];
                rows.push(vec![
                    g.to_string(),
                    m.id.to_string(),
                    num(m.efficacy),
                    opt(m.predictability),
                    m.age.to_string(),
                ]);
            }
            let plotted = front
                .iter()
                .map(|&j| (pts[j].0, if precog { pts[j].1 } else { -pts[j].1 }))
                .collect();
            series.push(Series {
                label: format!("generation {g}"),
                color: figures::palette(i),
                points: plotted,
                style: Style::LinePoints,
            });
        }
        if rows.is_empty() {
            s.missing.push(format!(
                "{method} trial {}: generations.csv has no {} to draw a front from",
                trial.number,
                if precog { "predictability" } else { "ages" }
            ));
            continue;
        }
        let name = format!("fronts-{method}");
        s.data.push(out.csv(
            &format!("{name}.csv"),
            &["generation", "id", "efficacy", "predictability", "age"],
            &rows,
        )?);
        let panel = Panel {
            title: format!(
                "{} trial {}: Pareto fronts",
                method.label().to_string(),
                trial.number
            ),
            x_label: "task efficacy (m)".into(),
            y_label: if precog {
                "predictability (R^2)".into()
            } else {
                "age (generations)".into()
            },
            series,
            ..Panel::default()
        };
        s.figures
            .push(out.svg(&format!("{name}.svg"), &[panel], 1, (800, 520))?);
    }
    Ok(s)
}

/// Figure 3: mean over trials of the best efficacy among the parents, per generation, with a
/// 95% t confidence band.
pub fn efficacy_over_generations(run: &Run, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "efficacy".into(),
        title: "Task efficacy over generations (paper Figure 3)".into(),
        caption: "For each generation, the highest efficacy among each trial's surviving parents, \
                  averaged over the trials that reached that generation; the band is the 95% \
                  t confidence interval of that mean (mean -/+ t(0.975, n-1) s / sqrt(n)), \
                  absent where only one trial contributes."
            .into(),
        ..Section::default()
    };
    let mut rows = Vec::new();
    let mut series = Vec::new();
    let mut by_method: BTreeMap<Method, BTreeMap<u32, stats::Moments>> = BTreeMap::new();
    for method in run.methods() {
        let trials = run.trials_of(method);
        let mut per_gen: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
        for t in trials {
            let mut best: BTreeMap<u32, f64> = BTreeMap::new();
            for sv in &t.survivors {
                let e = best.entry(sv.generation).or_insert(f64::NEG_INFINITY);
                *e = e.max(sv.efficacy);
            }
            for (g, b) in best {
                per_gen.entry(g).or_default().push(b);
            }
        }
        if per_gen.is_empty() {
            s.missing.push(format!("no {method} generations.csv"));
            continue;
        }
        let mut mean_pts = Vec::new();
        let mut band = Vec::new();
        for (g, vals) in &per_gen {
            let m = stats::moments(vals).expect("non-empty");
            let (lo, hi) = m.ci95.unwrap_or((f64::NAN, f64::NAN));
            rows.push(vec![
                method.to_string(),
                g.to_string(),
                m.n.to_string(),
                num(m.mean),
                opt(m.std),
                opt(m.ci95.map(|c| c.0)),
                opt(m.ci95.map(|c| c.1)),
            ]);
            mean_pts.push((f64::from(*g), m.mean));
            band.push((f64::from(*g), lo, hi));
            by_method.entry(method).or_default().insert(*g, m);
        }
        series.push(Series {
            label: method.label().to_string(),
            color: figures::method_color(method),
            points: mean_pts,
            style: Style::Band(band),
        });
    }
    if series.is_empty() {
        return Ok(s);
    }
    s.data.push(out.csv(
        "efficacy-over-generations.csv",
        &[
            "method",
            "generation",
            "trials",
            "mean",
            "std",
            "ci95_low",
            "ci95_high",
        ],
        &rows,
    )?);
    let panel = Panel {
        title: "Best task efficacy of the parents, mean over trials".into(),
        x_label: "generation".into(),
        y_label: "task efficacy (m)".into(),
        series,
        ..Panel::default()
    };
    s.figures
        .push(out.svg("efficacy-over-generations.svg", &[panel], 1, (800, 500))?);
    if let (Some(p), Some(a)) = (by_method.get(&Method::Precog), by_method.get(&Method::Afpo)) {
        let banded: Vec<(f64, (f64, f64))> = p
            .iter()
            .filter_map(|(g, pm)| Some((pm.mean, a.get(g)?.ci95?)))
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
    }
    Ok(s)
}

/// Figure 4: mean and standard deviation of the knee robots' efficacy and predictability.
pub fn knees(run: &Run, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "knees".into(),
        title: "The best-performing populations: knee robots (paper Figure 4)".into(),
        caption: "Mean of each method's knee robots (one per finished trial, picked by kneedle \
                  from the final front); error bars are one sample standard deviation."
            .into(),
        ..Section::default()
    };
    let mut rows = Vec::new();
    let mut eff_bars = Vec::new();
    let mut pred_bars = Vec::new();
    let mut names = Vec::new();
    for method in run.methods() {
        let trials = run.trials_of(method);
        let knees: Vec<(&Trial, &KneeRecord)> = trials
            .iter()
            .filter_map(|t| t.knee.as_ref().map(|k| (t, k)))
            .collect();
        if knees.is_empty() {
            if !trials.is_empty() {
                s.missing
                    .push(format!("no finished {method} trial (knee.json)"));
            }
            continue;
        }
        for (t, k) in &knees {
            rows.push(vec![
                method.to_string(),
                t.number.to_string(),
                k.id.to_string(),
                num(k.efficacy),
                opt(k.predictability),
                opt(k.r2_x),
                opt(k.r2_y),
                k.found_knee.to_string(),
                k.eq_x.clone().unwrap_or_default(),
                k.eq_y.clone().unwrap_or_default(),
            ]);
        }
        let x = names.len() as f64;
        names.push(method.label().to_string());
        let color = figures::method_color(method);
        let eff: Vec<f64> = knees.iter().map(|(_, k)| k.efficacy).collect();
        let pred: Vec<f64> = knees.iter().filter_map(|(_, k)| k.predictability).collect();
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
    if rows.is_empty() {
        return Ok(s);
    }
    s.data.push(out.csv(
        "knees.csv",
        &[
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
        ],
        &rows,
    )?);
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

/// A robot whose simulated and predicted paths are drawn.
struct Shown<'a> {
    role: String,
    trial: &'a Trial,
    id: u64,
    efficacy: f64,
    predictability: Option<f64>,
    eq_x: Option<String>,
    eq_y: Option<String>,
}

/// Draws simulated vs predicted x(t), y(t) of `robots`, one panel each, with their equations.
fn trajectory_figure(
    run: &Run,
    out: &Out,
    name: &str,
    robots: &[Shown],
    s: &mut Section,
) -> Result<(), ReportError> {
    let mut panels = Vec::new();
    let mut rows = Vec::new();
    let mut table = String::from(
        "<table><tr><th>robot</th><th>efficacy</th><th>predictability</th><th>x(t)</th>\
         <th>y(t)</th><th>files</th></tr>",
    );
    for r in robots {
        let label = format!("{} trial {} robot {}", r.trial.method, r.trial.number, r.id);
        let Some(tf) = r.trial.trajectory_file(r.id) else {
            s.missing
                .push(format!("{label}: no trajectories/{}.csv", r.id));
            continue;
        };
        let sim = load::read_path(&tf)?;
        let pf = r.trial.predicted_file(r.id);
        let pred: Option<Track> = match &pf {
            Some(p) => Some(load::read_path(p)?),
            None => {
                // A robot that was never fitted (AFPO's front) has no prediction to miss.
                if r.predictability.is_some() {
                    s.missing
                        .push(format!("{label}: no predicted/{}.csv", r.id));
                }
                None
            }
        };
        let pick = thin(sim.step.len(), 1000);
        let mut series = vec![
            Series {
                label: "x simulated".into(),
                color: figures::X_COLOR,
                points: pick.iter().map(|&i| (sim.step[i], sim.x[i])).collect(),
                style: Style::Line,
            },
            Series {
                label: "y simulated".into(),
                color: figures::Y_COLOR,
                points: pick.iter().map(|&i| (sim.step[i], sim.y[i])).collect(),
                style: Style::Line,
            },
        ];
        if let Some(p) = &pred {
            let pp = thin(p.step.len(), 1000);
            series.push(Series {
                label: "x predicted".into(),
                color: figures::X_COLOR,
                points: pp.iter().map(|&i| (p.step[i], p.x[i])).collect(),
                style: Style::Dashed,
            });
            series.push(Series {
                label: "y predicted".into(),
                color: figures::Y_COLOR,
                points: pp.iter().map(|&i| (p.step[i], p.y[i])).collect(),
                style: Style::Dashed,
            });
        }
        for &i in &pick {
            let (px, py) = pred
                .as_ref()
                .filter(|p| i < p.x.len())
                .map_or((String::new(), String::new()), |p| {
                    (num(p.x[i]), num(p.y[i]))
                });
            rows.push(vec![
                r.role.clone(),
                r.trial.number.to_string(),
                r.id.to_string(),
                num(sim.step[i]),
                num(sim.x[i]),
                num(sim.y[i]),
                px,
                py,
            ]);
        }
        let eqx = r.eq_x.clone().unwrap_or_else(|| "(not fitted)".into());
        let eqy = r.eq_y.clone().unwrap_or_else(|| "(not fitted)".into());
        let pred_txt = r.predictability.map_or("-".into(), |p| format!("{p:.4}"));
        panels.push(Panel {
            title: format!(
                "{}: {label}, efficacy {:.2}, predictability {pred_txt}",
                r.role, r.efficacy
            ),
            x_label: "step".into(),
            y_label: "position (m)".into(),
            series,
            notes: vec![format!("x(t) = {eqx}"), format!("y(t) = {eqy}")],
            ..Panel::default()
        });
        let mut files = format!("<a href=\"{}\">simulated</a>", esc(&run_link(run, &tf)));
        if let Some(p) = &pf {
            let _ = write!(
                files,
                " <a href=\"{}\">predicted</a>",
                esc(&run_link(run, p))
            );
        }
        let _ = write!(
            table,
            "<tr><td>{}: {}</td><td>{:.3}</td><td>{}</td><td><code>{}</code></td>\
             <td><code>{}</code></td><td>{files}</td></tr>",
            esc(&r.role),
            esc(&label),
            r.efficacy,
            esc(&pred_txt),
            esc(&eqx),
            esc(&eqy)
        );
    }
    table.push_str("</table>");
    if panels.is_empty() {
        return Ok(());
    }
    s.data.push(out.csv(
        &format!("{name}.csv"),
        &[
            "robot",
            "trial",
            "id",
            "step",
            "x",
            "y",
            "predicted_x",
            "predicted_y",
        ],
        &rows,
    )?);
    s.figures
        .push(out.svg(&format!("{name}.svg"), &panels, 1, (900, 420))?);
    s.html.push_str(&table);
    Ok(())
}

/// Figure 5: simulated vs predicted paths of the meta-Pareto front of the knee robots over all
/// trials (per method).
pub fn meta_front(run: &Run, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "meta-front".into(),
        title: "Meta-Pareto front of the knee robots over all trials (paper Figure 5)".into(),
        caption: "The knee robots not dominated in (efficacy, predictability) by another knee \
                  robot of the same method, at most six of them spread along the front: simulated \
                  (solid) and predicted (dashed) x(t) in green and y(t) in blue, and the \
                  equations."
            .into(),
        ..Section::default()
    };
    for method in run.methods() {
        let knees: Vec<(&Trial, &KneeRecord)> = run
            .trials_of(method)
            .iter()
            .filter_map(|t| t.knee.as_ref().map(|k| (t, k)))
            .filter(|(_, k)| k.predictability.is_some_and(f64::is_finite))
            .collect();
        if knees.is_empty() {
            s.missing.push(format!("no fitted {method} knee robots"));
            continue;
        }
        let pts: Vec<(f64, f64)> = knees
            .iter()
            .map(|(_, k)| (k.efficacy, k.predictability.unwrap_or(f64::NAN)))
            .collect();
        let ided: Vec<(u64, f64, f64)> = knees
            .iter()
            .zip(&pts)
            .map(|((_, k), p)| (k.id, p.0, p.1))
            .collect();
        let mut front = pareto_front(&ided);
        front.sort_by(|&a, &b| pts[b].0.total_cmp(&pts[a].0));
        let chosen: Vec<usize> = spread(front.len(), 6)
            .into_iter()
            .map(|i| front[i])
            .collect();
        let robots: Vec<Shown> = chosen
            .iter()
            .enumerate()
            .map(|(rank, &i)| {
                let (t, k) = knees[i];
                Shown {
                    role: format!("meta-front #{}", rank + 1),
                    trial: t,
                    id: k.id,
                    efficacy: k.efficacy,
                    predictability: k.predictability,
                    eq_x: k.eq_x.clone(),
                    eq_y: k.eq_y.clone(),
                }
            })
            .collect();
        trajectory_figure(run, out, &format!("meta-front-{method}"), &robots, &mut s)?;
    }
    Ok(s)
}

/// Figure 6: the highest-efficacy, knee and most predictable robots of the sample trial's final
/// front.
pub fn sample_robots(run: &Run, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "sample-robots".into(),
        title: "Highest-efficacy, knee and most predictable robots of one trial (paper Figure 6)"
            .into(),
        caption: "From the final Pareto front (front.csv) of the sample trial: the robot with the \
                  highest efficacy, the knee robot (knee.json) and the robot with the highest \
                  predictability; simulated (solid) and predicted (dashed) paths and their \
                  equations. AFPO fits only its knee robot, so its other robots have no prediction."
            .into(),
        ..Section::default()
    };
    for method in run.methods() {
        let Some(trial) = sample_trial(run, method) else {
            continue;
        };
        let Some(knee) = &trial.knee else {
            s.missing.push(format!(
                "{method} trial {}: not finished (no knee.json)",
                trial.number
            ));
            continue;
        };
        let mut robots = Vec::new();
        let best = trial
            .front
            .iter()
            .max_by(|a, b| a.efficacy.total_cmp(&b.efficacy));
        let predictable = trial
            .front
            .iter()
            .filter(|e| e.predictability().is_some_and(|p| !p.is_nan()))
            .max_by(|a, b| {
                a.predictability()
                    .unwrap_or(f64::NEG_INFINITY)
                    .total_cmp(&b.predictability().unwrap_or(f64::NEG_INFINITY))
            });
        if trial.front.is_empty() {
            s.missing
                .push(format!("{method} trial {}: no front.csv", trial.number));
        }
        let from_eval = |role: &str, e: &EvaluationRow| Shown {
            role: role.into(),
            trial,
            id: e.id,
            efficacy: e.efficacy,
            predictability: e.predictability(),
            eq_x: e.eq_x().map(str::to_string),
            eq_y: e.eq_y().map(str::to_string),
        };
        if let Some(b) = best {
            robots.push(from_eval("highest efficacy", b));
        }
        robots.push(Shown {
            role: "knee".into(),
            trial,
            id: knee.id,
            efficacy: knee.efficacy,
            predictability: knee.predictability,
            eq_x: knee.eq_x.clone(),
            eq_y: knee.eq_y.clone(),
        });
        if let Some(p) = predictable {
            robots.push(from_eval("most predictable", p));
        }
        trajectory_figure(
            run,
            out,
            &format!("sample-robots-{method}"),
            &robots,
            &mut s,
        )?;
    }
    Ok(s)
}

/// Top-down x-y paths of every knee robot, one panel per method.
pub fn knee_paths(run: &Run, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "knee-paths".into(),
        title: "Top-down paths of the knee robots".into(),
        caption: "The torso's (x, y) over the episode for every knee robot, one colour per trial."
            .into(),
        ..Section::default()
    };
    let mut panels = Vec::new();
    let mut rows = Vec::new();
    for method in run.methods() {
        let mut series = Vec::new();
        for (i, t) in run.trials_of(method).iter().enumerate() {
            let Some(k) = &t.knee else { continue };
            let Some(f) = t.trajectory_file(k.id) else {
                s.missing.push(format!(
                    "{method} trial {}: no trajectories/{}.csv for the knee robot",
                    t.number, k.id
                ));
                continue;
            };
            let p = load::read_path(&f)?;
            let pick = thin(p.x.len(), 1000);
            for &j in &pick {
                rows.push(vec![
                    method.to_string(),
                    t.number.to_string(),
                    k.id.to_string(),
                    num(p.step[j]),
                    num(p.x[j]),
                    num(p.y[j]),
                ]);
            }
            series.push(Series {
                label: format!("trial {}", t.number),
                color: figures::palette(i),
                points: pick.iter().map(|&j| (p.x[j], p.y[j])).collect(),
                style: Style::Line,
            });
        }
        if !series.is_empty() {
            panels.push(Panel {
                title: format!("{} knee robots", method.label().to_string()),
                x_label: "x (m)".into(),
                y_label: "y (m)".into(),
                series,
                ..Panel::default()
            });
        }
    }
    if panels.is_empty() {
        s.missing.push("no knee robot trajectories".into());
        return Ok(s);
    }
    s.data.push(out.csv(
        "knee-paths.csv",
        &["method", "trial", "id", "step", "x", "y"],
        &rows,
    )?);
    let columns = panels.len();
    s.figures
        .push(out.svg("knee-paths.svg", &panels, columns, (560, 520))?);
    Ok(s)
}

/// Figure 7: mean wall time per robot of simulation and of equation fitting.
pub fn timings(run: &Run, out: &Out) -> Result<Section, ReportError> {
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
    let mut rows = Vec::new();
    let mut bars = Vec::new();
    let mut names = Vec::new();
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
        let x = names.len() as f64;
        names.push(method.label().to_string());
        bars.push(Bar {
            x: x - 0.18,
            width: 0.34,
            value: ms.mean,
            error: ms.std,
            color: figures::X_COLOR,
            label: "simulation".into(),
        });
        if let Some(f) = mf {
            bars.push(Bar {
                x: x + 0.18,
                width: 0.34,
                value: f.mean,
                error: f.std,
                color: figures::palette(4),
                label: "equation fitting".into(),
            });
        }
        rows.push(vec![
            method.to_string(),
            ms.n.to_string(),
            num(ms.mean),
            opt(ms.std),
            fit.len().to_string(),
            opt(mf.map(|m| m.mean)),
            opt(mf.and_then(|m| m.std)),
        ]);
    }
    if rows.is_empty() {
        s.missing.push("no timings.csv in any trial".into());
        return Ok(s);
    }
    s.data.push(out.csv(
        "timings.csv",
        &[
            "method",
            "robots",
            "sim_seconds_mean",
            "sim_seconds_std",
            "fitted_robots",
            "regression_seconds_mean",
            "regression_seconds_std",
        ],
        &rows,
    )?);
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

/// The paper's operators, in the order Figure 8 lists them.
const OPERATORS: [&str; 10] = ["+", "-", "*", "/", "pow", "sin", "cos", "tan", "exp", "log"];

/// Figures 8 and 9: operator counts and pre-order lengths of the equations of the sample PRECOG
/// trial's Pareto front every 10 generations.
pub fn equations(run: &Run, out: &Out) -> Result<Vec<Section>, ReportError> {
    let mut ops = Section {
        id: "operators".into(),
        title: "Operators of the Pareto-front equations (paper Figure 8)".into(),
        caption: "How often each operator occurs in the x(t) and y(t) equations of the Pareto \
                  front (of the surviving parents, in efficacy and predictability) of the sample \
                  PRECOG trial, every 10 generations, read with sim-core's equation parser."
            .into(),
        ..Section::default()
    };
    let mut lens = Section {
        id: "lengths".into(),
        title: "Length of the Pareto-front equations (paper Figure 9)".into(),
        caption: "Mean length of the pre-order traversal (number of nodes) of the x(t) and y(t) \
                  equations of the same fronts; error bars are one standard deviation."
            .into(),
        ..Section::default()
    };
    let Some(trial) = sample_trial(run, Method::Precog) else {
        let note = "no PRECOG trial: AFPO fits no equations during evolution".to_string();
        ops.missing.push(note.clone());
        lens.missing.push(note);
        return Ok(vec![ops, lens]);
    };
    let last = trial.last_generation().unwrap_or(0);
    let mut op_rows = Vec::new();
    let mut len_rows = Vec::new();
    let mut counts_by_gen: Vec<(u32, BTreeMap<String, usize>)> = Vec::new();
    let mut len_bars = Vec::new();
    let mut gen_names = Vec::new();
    let mut bad = Vec::new();
    let mut absent = 0usize;
    for g in every_tenth(last) {
        let members = trial.survivors_of(g);
        let pts: Vec<(f64, f64)> = members
            .iter()
            .map(|m| (m.efficacy, m.predictability.unwrap_or(f64::NAN)))
            .collect();
        let valid: Vec<usize> = (0..pts.len()).filter(|&i| !pts[i].1.is_nan()).collect();
        let vp: Vec<(u64, f64, f64)> = valid
            .iter()
            .map(|&i| (members[i].id, pts[i].0, pts[i].1))
            .collect();
        let front: Vec<u64> = pareto_front(&vp)
            .into_iter()
            .map(|i| members[valid[i]].id)
            .collect();
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        let (mut lx, mut ly) = (Vec::new(), Vec::new());
        for id in &front {
            let Some(e) = trial.evaluations.get(id) else {
                absent += 1;
                continue;
            };
            for (eq, sink) in [(e.eq_x(), &mut lx), (e.eq_y(), &mut ly)] {
                let Some(text) = eq else {
                    absent += 1;
                    continue;
                };
                match sim_core::regression::parse(text) {
                    Ok(expr) => {
                        for op in expr.operators() {
                            *counts.entry(op.to_string()).or_insert(0) += 1;
                        }
                        sink.push(expr.preorder().len() as f64);
                    }
                    Err(err) => bad.push(err.to_string()),
                }
            }
        }
        let both: Vec<f64> = lx.iter().chain(&ly).copied().collect();
        let Some(m) = stats::moments(&both) else {
            continue;
        };
        for op in OPERATORS.iter().map(|s| s.to_string()).chain(
            counts
                .keys()
                .filter(|k| !OPERATORS.contains(&k.as_str()))
                .cloned(),
        ) {
            op_rows.push(vec![
                g.to_string(),
                front.len().to_string(),
                both.len().to_string(),
                op.clone(),
                counts.get(&op).copied().unwrap_or(0).to_string(),
            ]);
        }
        len_rows.push(vec![
            g.to_string(),
            both.len().to_string(),
            num(m.mean),
            opt(m.std),
            opt(stats::moments(&lx).map(|m| m.mean)),
            opt(stats::moments(&ly).map(|m| m.mean)),
        ]);
        len_bars.push(Bar {
            x: gen_names.len() as f64,
            width: 0.6,
            value: m.mean,
            error: m.std,
            color: figures::PRECOG_COLOR,
            label: String::new(),
        });
        gen_names.push(format!("gen {g}"));
        counts_by_gen.push((g, counts));
    }
    if absent > 0 {
        ops.missing.push(format!(
            "precog trial {}: {absent} front equations not found in evaluations.csv",
            trial.number
        ));
    }
    if let Some(first) = bad.first() {
        ops.missing.push(format!(
            "precog trial {}: {} equations could not be read, e.g. {first}",
            trial.number,
            bad.len()
        ));
    }
    if counts_by_gen.is_empty() {
        let note = format!("precog trial {}: no equations on its fronts", trial.number);
        ops.missing.push(note.clone());
        lens.missing.push(note);
        return Ok(vec![ops, lens]);
    }
    let mut op_names: Vec<String> = OPERATORS.iter().map(|s| s.to_string()).collect();
    for (_, c) in &counts_by_gen {
        for k in c.keys() {
            if !op_names.contains(k) {
                op_names.push(k.clone());
            }
        }
    }
    let k = counts_by_gen.len() as f64;
    let width = 0.8 / k;
    let op_bars: Vec<Bar> = counts_by_gen
        .iter()
        .enumerate()
        .flat_map(|(gi, (g, c))| {
            let op_names = &op_names;
            op_names.iter().enumerate().map(move |(oi, op)| Bar {
                x: oi as f64 - 0.4 + width * (gi as f64 + 0.5),
                width,
                value: c.get(op).copied().unwrap_or(0) as f64,
                error: None,
                color: figures::palette(gi),
                label: format!("generation {g}"),
            })
        })
        .collect();
    ops.data.push(out.csv(
        "operators.csv",
        &["generation", "front_size", "equations", "operator", "count"],
        &op_rows,
    )?);
    ops.figures.push(out.svg(
        "operators.svg",
        &[Panel {
            title: format!(
                "PRECOG trial {}: operators on the Pareto front",
                trial.number
            ),
            x_label: "operator".into(),
            y_label: "occurrences".into(),
            bars: op_bars,
            categories: Some(op_names),
            ..Panel::default()
        }],
        1,
        (900, 460),
    )?);
    lens.data.push(out.csv(
        "equation-lengths.csv",
        &["generation", "equations", "mean", "std", "mean_x", "mean_y"],
        &len_rows,
    )?);
    lens.figures.push(out.svg(
        "equation-lengths.svg",
        &[Panel {
            title: format!(
                "PRECOG trial {}: pre-order length of front equations",
                trial.number
            ),
            x_label: "generation".into(),
            y_label: "nodes".into(),
            bars: len_bars,
            categories: Some(gen_names),
            ..Panel::default()
        }],
        1,
        (720, 440),
    )?);
    Ok(vec![ops, lens])
}
