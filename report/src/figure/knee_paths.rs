//! Top-down x-y paths of every knee robot, one panel per method.

use serde::Serialize;

use super::{Out, Row, Section, stem, thin};
use crate::ReportError;
use crate::load::{self, Run};
use crate::plot::{self, Panel, Series, Style};
use results::{Method, float};

/// At most this many points of a path are written and drawn.
const MAX_POINTS: usize = 1000;

/// One step of a knee robot's path (`knee-paths.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PathRow {
    /// The method.
    pub method: Method,
    /// The trial.
    pub trial: u32,
    /// The knee robot.
    pub id: u64,
    /// The step.
    #[serde(with = "float::plain")]
    pub step: f64,
    /// The torso's x.
    #[serde(with = "float::plain")]
    pub x: f64,
    /// The torso's y.
    #[serde(with = "float::plain")]
    pub y: f64,
}

impl Row for PathRow {
    const HEADER: &'static [&'static str] = &["method", "trial", "id", "step", "x", "y"];
}

/// One knee robot's path as drawn.
#[derive(Debug, Clone)]
pub struct KneePath {
    /// Its trial.
    pub trial: u32,
    /// The trial's index among the method's trials (its colour, see [`trial_color`]).
    pub index: usize,
    /// The method's trials: the colour ramp's length.
    pub of: usize,
    /// The drawn steps.
    pub rows: Vec<PathRow>,
}

/// What the figure draws.
#[derive(Debug, Clone, Default)]
pub struct KneePaths {
    /// Per method with at least one path, its knee robots' paths in trial order.
    pub methods: Vec<(Method, Vec<KneePath>)>,
    /// What could not be drawn.
    pub missing: Vec<String>,
}

/// Reads the path of every knee robot.
pub fn data(run: &Run) -> Result<KneePaths, ReportError> {
    let mut out = KneePaths::default();
    for method in run.methods() {
        let mut paths = Vec::new();
        let of = run.trials_of(method).len();
        for (index, t) in run.trials_of(method).iter().enumerate() {
            let Some(k) = &t.knee else { continue };
            let Some(f) = t.trajectory_file(k.id) else {
                out.missing.push(format!(
                    "{method} trial {}: no trajectories/{}.csv for the knee robot",
                    t.number, k.id
                ));
                continue;
            };
            let p = load::read_path(&f)?;
            let rows = thin(p.x.len(), MAX_POINTS)
                .into_iter()
                .map(|j| PathRow {
                    method,
                    trial: t.number,
                    id: k.id,
                    step: p.step[j],
                    x: p.x[j],
                    y: p.y[j],
                })
                .collect();
            paths.push(KneePath {
                trial: t.number,
                index,
                of,
                rows,
            });
        }
        if !paths.is_empty() {
            out.methods.push((method, paths));
        }
    }
    if out.methods.is_empty() {
        out.missing.push("no knee robot trajectories".into());
    }
    Ok(out)
}

/// Writes `knee-paths.csv` and draws `knee-paths.svg`, one colour per trial.
pub fn draw(paths: KneePaths, out: &Out) -> Result<Section, ReportError> {
    let mut s = Section {
        id: "knee-paths".into(),
        title: "Top-down paths of the knee robots".into(),
        caption: "The torso's (x, y) over the episode for every knee robot seen from above, a \
                  colour of its own per trial, from dark blue (the first trial) through green \
                  to yellow (the last; the viridis ramp, so no two trials share a colour): each \
                  path starts at the white circle and ends at the square of its colour; both \
                  axes in metres at the same scale. knee-paths.csv names each path's trial."
            .into(),
        missing: paths.missing,
        ..Section::default()
    };
    if paths.methods.is_empty() {
        return Ok(s);
    }
    let panels: Vec<Panel> = paths
        .methods
        .iter()
        .map(|(method, knees)| Panel {
            title: format!("{} knee robots", method.label()),
            x_label: "x (m)".into(),
            y_label: "y (m)".into(),
            series: knees
                .iter()
                .flat_map(|k| {
                    let color = trial_color(k.index, k.of);
                    let at = |r: Option<&PathRow>| r.map(|r| (r.x, r.y)).into_iter().collect();
                    [
                        Series {
                            label: format!("trial {}", k.trial),
                            color,
                            points: k.rows.iter().map(|r| (r.x, r.y)).collect(),
                            style: Style::Line,
                        },
                        Series {
                            label: "start".into(),
                            color: plot::WHITE,
                            points: at(k.rows.first()),
                            style: Style::Start,
                        },
                        Series {
                            label: "end".into(),
                            color,
                            points: at(k.rows.last()),
                            style: Style::End,
                        },
                    ]
                })
                .collect(),
            equal_axes: true,
            ..Panel::default()
        })
        .collect();
    let rows: Vec<&PathRow> = paths
        .methods
        .iter()
        .flat_map(|(_, knees)| knees.iter().flat_map(|k| &k.rows))
        .collect();
    s.data
        .push(out.csv(&format!("{}.csv", stem::KNEE_PATHS), &rows)?);
    s.figures.push(out.svg(
        &format!("{}.svg", stem::KNEE_PATHS),
        &panels,
        1,
        (plot::COLUMN_PX, 900),
    )?);
    Ok(s)
}

/// The colour of trial `index` of `n`: evenly spaced along viridis (interpolated between 9 of
/// its colours), so a 30-trial run gets 30 colours instead of a 10-colour palette's repeats.
pub fn trial_color(index: usize, n: usize) -> plotters::style::RGBColor {
    const VIRIDIS: [(f64, f64, f64); 9] = [
        (68.0, 1.0, 84.0),
        (71.0, 44.0, 122.0),
        (59.0, 81.0, 139.0),
        (44.0, 113.0, 142.0),
        (33.0, 144.0, 141.0),
        (39.0, 173.0, 129.0),
        (92.0, 200.0, 99.0),
        (170.0, 220.0, 50.0),
        (253.0, 231.0, 37.0),
    ];
    // The ramp's last tenth is a pale yellow that vanishes on white: stop short of it.
    let t = if n > 1 {
        0.92 * index as f64 / (n - 1) as f64
    } else {
        0.0
    };
    let pos = t * (VIRIDIS.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos.fract());
    let (a, b) = (VIRIDIS[i], VIRIDIS[(i + 1).min(VIRIDIS.len() - 1)]);
    let mix = |x: f64, y: f64| (x + (y - x) * f).round() as u8;
    plotters::style::RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thirty_trials_get_thirty_colours() {
        let colours: std::collections::BTreeSet<(u8, u8, u8)> = (0..30)
            .map(|i| {
                let c = trial_color(i, 30);
                (c.0, c.1, c.2)
            })
            .collect();
        assert_eq!(colours.len(), 30);
        assert_eq!(trial_color(0, 30), plotters::style::RGBColor(68, 1, 84));
        assert_eq!(trial_color(0, 1), trial_color(0, 30));
    }
}
