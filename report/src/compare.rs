//! `coordinator compare DIR_A DIR_B`: one page that sets two runs side by side: their settings
//! (the ones that differ highlighted), the per-generation figures overlaid, the knee robots and
//! the Mann-Whitney tests of each, and tests between the runs (each method's knees of run A
//! against its knees of run B).
//!
//! Either side may be a re-picked report (`coordinator report DIR --knee ... --afpo-knee ...`,
//! which holds `repicked.json`): it is read as its run with the re-picked knees, and the page
//! says which knee reading each side is, so the readings of one run can be set side by side.
//!
//! Both directories are read and checked before anything is written; no full report is built:
//! the overlays are computed from the runs' own files with the report's figure code
//! ([`OVERLAYS`]), so a comparison costs two directory reads and a handful of figures. A run
//! lacking a figure's data (older, partial) is drawn without it, and the page says so.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::ReportError;
use crate::effect::{self, Effect};
use crate::figure::{Out, Row, efficacy, hypervolume};
use crate::load::{self, METHODS, Run};
use crate::plot::{self, Panel, Series, Style};
use crate::repick;
use crate::stats::Alternative;
use crate::summary::{self, Summary, UTest, fmt_p};
use maud::{DOCTYPE, Markup, PreEscaped, html};
use results::{Method, float, settings};

/// The points of one method's curve: generation, mean over trials, band.
type Points = Vec<(u32, f64, Option<f64>, Option<f64>)>;

/// A per-generation figure of the report that the comparison overlays.
#[derive(Debug, Clone, Copy)]
pub struct Overlay {
    /// The stem of the overlay's files (`compare-<stem>.csv`, `.svg`).
    pub stem: &'static str,
    /// The heading.
    pub title: &'static str,
    /// What the band is.
    pub band: &'static str,
    /// The y axis of each method's curve; one panel per method when the methods' units differ
    /// (the hypervolume: PRECOG's is m x R^2, AFPO's m x generations), else both on one.
    pub y_label: fn(Method) -> &'static str,
    /// Whether each method gets a panel of its own.
    pub per_method: bool,
    /// The curve of a method in a run, from the report's figure code.
    pub curve: fn(&Side, Method) -> Points,
}

/// The overlaid figures, in the page's order.
pub const OVERLAYS: &[Overlay] = &[
    Overlay {
        stem: "population-efficacy",
        title: "Population mean efficacy over generations (paper Figure 3, as the paper draws it)",
        band: "the 95% BCa bootstrap interval over trials",
        y_label: |_| "task efficacy (m)",
        per_method: false,
        curve: |side, method| {
            side.efficacy
                .population
                .iter()
                .filter(|r| r.method == method)
                .map(|r| (r.generation, r.mean, r.ci95_low, r.ci95_high))
                .collect()
        },
    },
    Overlay {
        stem: "efficacy-over-generations",
        title: "Best parent's efficacy over generations",
        band: "the 95% t interval over trials",
        y_label: |_| "best efficacy (m)",
        per_method: false,
        curve: |side, method| {
            side.efficacy
                .rows
                .iter()
                .filter(|r| r.method == method)
                .map(|r| (r.generation, r.mean, r.ci95_low, r.ci95_high))
                .collect()
        },
    },
    Overlay {
        stem: "hypervolume-over-generations",
        title: "Hypervolume of the parents' front over generations",
        band: "the 95% t interval over trials",
        y_label: |m| match m {
            Method::Precog => "hypervolume (m x R^2)",
            Method::Afpo => "hypervolume (m x gen.)",
        },
        per_method: true,
        curve: |side, method| {
            side.hypervolume
                .rows
                .iter()
                .filter(|r| r.method == method)
                .map(|r| (r.generation, r.mean, r.ci95_low, r.ci95_high))
                .collect()
        },
    },
];

/// What [`build`] produced.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// The page.
    pub index: PathBuf,
    /// The settings whose values differ between the runs.
    pub differing: Vec<String>,
    /// The overlays drawn, relative to the output directory.
    pub figures: Vec<String>,
    /// What could not be compared.
    pub missing: Vec<String>,
}

/// One point of an overlaid curve (`compare-<figure>.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurveRow {
    /// `A` or `B`.
    pub run: &'static str,
    /// The method.
    pub method: Method,
    /// The generation.
    pub generation: u32,
    /// The mean over the run's trials.
    #[serde(with = "float::plain")]
    pub mean: f64,
    /// Lower end of the 95% band (empty where there is none).
    #[serde(with = "float::plain::option")]
    pub ci95_low: Option<f64>,
    /// Upper end of it.
    #[serde(with = "float::plain::option")]
    pub ci95_high: Option<f64>,
}

impl Row for CurveRow {
    const HEADER: &'static [&'static str] = &[
        "run",
        "method",
        "generation",
        "mean",
        "ci95_low",
        "ci95_high",
    ];
}

/// One method's knees of run A against its knees of run B on one objective
/// (`compare-tests.csv`): a two-sided Mann-Whitney U test and its effect size.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BetweenRow {
    /// The method.
    pub method: Method,
    /// `efficacy` or `predictability`.
    pub objective: &'static str,
    /// Knees of run A.
    pub n_a: usize,
    /// Knees of run B.
    pub n_b: usize,
    /// U of run A's knees.
    #[serde(with = "float::plain")]
    pub u: f64,
    /// Two-sided p-value.
    #[serde(with = "float::plain")]
    pub p: f64,
    /// The smallest two-sided p these sizes allow.
    #[serde(with = "float::plain")]
    pub smallest_p: f64,
    /// P(A > B) + P(A = B) / 2.
    #[serde(with = "float::plain")]
    pub common_language: f64,
    /// median(A) - median(B).
    #[serde(with = "float::plain")]
    pub median_difference: f64,
    /// 95% percentile-bootstrap interval of it.
    #[serde(with = "float::plain::option")]
    pub ci95_low: Option<f64>,
    /// Upper end of it.
    #[serde(with = "float::plain::option")]
    pub ci95_high: Option<f64>,
}

impl Row for BetweenRow {
    const HEADER: &'static [&'static str] = &[
        "method",
        "objective",
        "n_a",
        "n_b",
        "u",
        "p",
        "smallest_p",
        "common_language",
        "median_difference",
        "ci95_low",
        "ci95_high",
    ];
}

/// The bootstrap seed of the between-run median differences: fixed, so the page is the same on
/// every build.
pub const BETWEEN_SEED: u64 = 3;

/// One of the two runs as compared: what its files say, read once.
#[derive(Debug)]
pub struct Side {
    tag: &'static str,
    dir: PathBuf,
    /// Which knee reading the side is: the run's own, or knees picked again.
    reading: String,
    summary: Summary,
    verdict: String,
    efficacy: efficacy::Efficacy,
    hypervolume: hypervolume::Hypervolume,
    settings: BTreeMap<String, String>,
    missing: Vec<String>,
}

impl Side {
    /// Reads the run in `dir`; an error when it is no run.
    fn read(tag: &'static str, dir: &Path) -> Result<Side, ReportError> {
        let run: Run = match repick::load_report(dir)? {
            Some(run) => run,
            None => load::load(dir)?,
        };
        let reading = reading(&run)?;
        let (summary, notes) = summary::summarize(&run);
        Ok(Side {
            tag,
            dir: dir.to_path_buf(),
            reading,
            verdict: summary::verdict(&summary),
            summary,
            efficacy: efficacy::data(&run),
            hypervolume: hypervolume::data(&run),
            settings: run.manifest_json.as_ref().map(settings).unwrap_or_default(),
            missing: run.missing.iter().chain(&notes).cloned().collect(),
        })
    }

    /// The knees' values of `method` on objective `0` (efficacy) or `1` (predictability).
    fn knees(&self, method: Method, objective: usize) -> Vec<f64> {
        self.summary
            .methods
            .get(method.name())
            .map(|m| {
                m.knees
                    .iter()
                    .filter_map(|k| match objective {
                        0 => Some(k.efficacy),
                        _ => k.predictability,
                    })
                    .collect()
            })
            .unwrap_or_default()
    }
}

/// Compares the runs in `a` and `b` into `out` (created if needed; its `index.html` and
/// `compare-*` files are replaced). Both runs are read before anything is written: a directory
/// that is no run fails with nothing written. Fails otherwise only when a file cannot be
/// written.
pub fn build(a: &Path, b: &Path, out: &Path) -> Result<Comparison, ReportError> {
    let sides = [Side::read("A", a)?, Side::read("B", b)?];
    fs::create_dir_all(out).map_err(|source| ReportError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let target = Out {
        dir: out.to_path_buf(),
    };
    let differing = differing(&sides);
    let mut missing = Vec::new();
    let mut sections = Vec::new();
    let mut figures = Vec::new();
    for overlay in OVERLAYS {
        let (html, svg) = overlay_section(overlay, &sides, &target, &mut missing)?;
        sections.push(html);
        figures.extend(svg);
    }
    let knees_svg = target.svg(
        "compare-knees.svg",
        &[knee_panel(&sides)],
        1,
        (plot::COLUMN_PX, 760),
    )?;
    figures.push(knees_svg.clone());
    let between = between(&sides);
    let between_csv = target.csv("compare-tests.csv", &between)?;
    let html = page(
        &sides,
        &differing,
        &sections,
        &knees_svg,
        &between,
        &between_csv,
    );
    let index = out.join("index.html");
    fs::write(&index, html).map_err(|source| ReportError::Io {
        path: index.clone(),
        source,
    })?;
    for side in &sides {
        missing.extend(
            side.missing
                .iter()
                .map(|m| format!("run {}: {m}", side.tag)),
        );
    }
    Ok(Comparison {
        index,
        differing,
        figures,
        missing,
    })
}

/// Which knee reading `run` is, in words: the run's own settings, or a re-picked report's.
fn reading(run: &Run) -> Result<String, ReportError> {
    Ok(match &run.repicked {
        Some(r) => format!(
            "knees picked again under {} from the run {} (made with {}; {} knee(s) changed)",
            r.variant,
            r.from.display(),
            r.run,
            r.changed_knees
        ),
        None => format!("the run's own knees ({})", repick::Variant::of(run)?),
    })
}

/// The settings whose values differ between the runs.
fn differing(sides: &[Side]) -> Vec<String> {
    let keys: BTreeSet<&String> = sides.iter().flat_map(|s| s.settings.keys()).collect();
    keys.into_iter()
        .filter(|k| sides[0].settings.get(*k) != sides[1].settings.get(*k))
        .cloned()
        .collect()
}

/// One overlay's heading, figure and data, or the note that a run lacks it; the SVG drawn.
fn overlay_section(
    overlay: &Overlay,
    sides: &[Side],
    target: &Out,
    missing: &mut Vec<String>,
) -> Result<(Markup, Option<String>), ReportError> {
    let mut rows = Vec::new();
    let mut absent = Vec::new();
    for side in sides {
        let before = rows.len();
        for method in METHODS {
            rows.extend((overlay.curve)(side, method).into_iter().map(
                |(generation, mean, ci95_low, ci95_high)| CurveRow {
                    run: side.tag,
                    method,
                    generation,
                    mean,
                    ci95_low,
                    ci95_high,
                },
            ));
        }
        if rows.len() == before {
            absent.push(side.tag);
        }
    }
    let note = (!absent.is_empty())
        .then(|| format!("{}: no data in run {}", overlay.title, absent.join(" and ")));
    missing.extend(note.clone());
    let head = html! {
        h2 { (overlay.title) }
        @if let Some(note) = &note {
            p class="missing" { (note) }
        }
    };
    if rows.is_empty() {
        return Ok((head, None));
    }
    let data = target.csv(&format!("compare-{}.csv", overlay.stem), &rows)?;
    let panels = overlay_panels(overlay, &rows);
    let svg = target.svg(
        &format!("compare-{}.svg", overlay.stem),
        &panels,
        1,
        (plot::COLUMN_PX, 760 * panels.len() as u32),
    )?;
    let h = html! {
        (head)
        figure {
            img src=(svg) alt=(overlay.title);
            figcaption {
                "Run A in the paper's colours (PRECOG orange, AFPO blue), run B green (PRECOG)                  and red (AFPO); each line is the mean over the run's trials, the band "
                (overlay.band) ". Data: " a href=(data) { (data) } "."
            }
        }
    };
    Ok((h, Some(svg)))
}

/// Each method's knees of run A against run B, on both objectives.
fn between(sides: &[Side]) -> Vec<BetweenRow> {
    let mut rows = Vec::new();
    for method in METHODS {
        for (objective, name) in [(0, "efficacy"), (1, "predictability")] {
            let (x, y) = (
                sides[0].knees(method, objective),
                sides[1].knees(method, objective),
            );
            let (Some(p), Some(e)) = (
                effect::two_sided_p(&x, &y),
                effect::effect(&x, &y, Alternative::Greater, BETWEEN_SEED),
            ) else {
                continue;
            };
            let Effect {
                common_language,
                median_difference,
                median_difference_ci95: ci,
                ..
            } = e;
            rows.push(BetweenRow {
                method,
                objective: name,
                n_a: x.len(),
                n_b: y.len(),
                u: common_language * (x.len() * y.len()) as f64,
                p,
                smallest_p: effect::smallest_two_sided_p(x.len(), y.len()).unwrap_or(1.0),
                common_language,
                median_difference,
                ci95_low: ci.map(|c| c.0),
                ci95_high: ci.map(|c| c.1),
            });
        }
    }
    rows
}

/// The settings of a manifest shown side by side: every `experiment` key, the program, the
/// layout format and the build's provenance (flattened as `provenance.build.commit`).
fn settings(manifest: &serde_json::Value) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for key in ["program", "format"] {
        if let Some(v) = manifest.get(key) {
            out.insert(key.to_string(), settings::show(v));
        }
    }
    let mut flatten = |prefix: &str, v: Option<&serde_json::Value>| {
        if let Some(serde_json::Value::Object(m)) = v {
            for (k, v) in m {
                out.insert(format!("{prefix}{k}"), settings::show(v));
            }
        }
    };
    flatten("", manifest.get("experiment"));
    flatten(
        "build.",
        manifest.get("provenance").and_then(|p| p.get("build")),
    );
    out
}

/// The colour of a method in run `A` (the paper's) or `B`.
fn color(run: &str, method: Method) -> plotters::style::RGBColor {
    match (run, method) {
        ("A", m) => plot::method_color(m),
        (_, Method::Precog) => plot::palette(2),
        (_, Method::Afpo) => plot::palette(3),
    }
}

/// The overlay's panels: one for both methods, or one per method when their units differ.
fn overlay_panels(overlay: &Overlay, rows: &[CurveRow]) -> Vec<Panel> {
    let series = |method: Method| -> Vec<Series> {
        ["A", "B"]
            .into_iter()
            .filter_map(|run| {
                let of: Vec<&CurveRow> = rows
                    .iter()
                    .filter(|r| r.run == run && r.method == method)
                    .collect();
                (!of.is_empty()).then(|| {
                    Series::band(
                        format!("{run}: {}", method.label()),
                        color(run, method),
                        of.iter()
                            .map(|r| (r.generation, r.mean, r.ci95_low, r.ci95_high)),
                    )
                })
            })
            .collect()
    };
    let panel = |title: String, y_label: &str, series: Vec<Series>| Panel {
        title,
        x_label: "generation".into(),
        y_label: y_label.into(),
        series,
        ..Panel::default()
    };
    if overlay.per_method {
        METHODS
            .into_iter()
            .map(|m| (m, series(m)))
            .filter(|(_, s)| !s.is_empty())
            .map(|(m, s)| panel(m.label().to_string(), (overlay.y_label)(m), s))
            .collect()
    } else {
        let all = METHODS.into_iter().flat_map(series).collect();
        vec![panel(String::new(), (overlay.y_label)(Method::Precog), all)]
    }
}

/// Every knee robot of both runs: efficacy against predictability.
fn knee_panel(sides: &[Side]) -> Panel {
    let mut series = Vec::new();
    for side in sides {
        for method in METHODS {
            let Some(m) = side.summary.methods.get(method.name()) else {
                continue;
            };
            series.push(Series {
                label: format!("{}: {}", side.tag, method.label()),
                color: color(side.tag, method),
                points: m
                    .knees
                    .iter()
                    .filter_map(|k| Some((k.efficacy, k.predictability?)))
                    .collect(),
                style: Style::Points,
            });
        }
    }
    Panel {
        title: "Knee robots of both runs".into(),
        x_label: "task efficacy (m)".into(),
        y_label: "predictability (R^2)".into(),
        series,
        ..Panel::default()
    }
}

const STYLE: &str = "body{font-family:sans-serif;max-width:1000px;margin:2em auto;padding:0 1em;\
color:#222;line-height:1.45}table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid \
#ccc;padding:3px 8px;text-align:left;vertical-align:top;font-size:90%}th{background:#f2f2f2}\
img{max-width:100%;border:1px solid #eee}figcaption{font-size:90%;color:#444}\
tr.differs td{background:#fff0b3;font-weight:bold}.missing{background:#fff4e5;\
border-left:4px solid #f0a020;padding:.5em 1em}code{font-size:90%}";

/// The page: the runs, their settings, the overlays, the knees, the tests of each run and the
/// tests between them.
fn page(
    sides: &[Side],
    differing: &[String],
    sections: &[Markup],
    knees_svg: &str,
    between: &[BetweenRow],
    between_csv: &str,
) -> String {
    let page = html! {
        (DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                title { "precog: comparison of two runs" }
                style { (PreEscaped(STYLE)) }
            }
            body {
                h1 { "Two runs compared" }
                ul {
                    @for s in sides {
                        li {
                            "Run " (s.tag) ": " code { (s.dir.display().to_string()) }
                            ", " (s.reading) " (its own report: " code { "coordinator report" } " on it): "
                            (s.verdict)
                        }
                    }
                }
                (settings_table(sides, differing))
                @for section in sections {
                    (section)
                }
                (knees_section(sides, knees_svg))
                (within_tests(sides))
                (between_tests(between, between_csv))
            }
        }
    };
    page.into_string() + "\n"
}

/// The settings of both runs, the differing ones highlighted.
fn settings_table(sides: &[Side], differing: &[String]) -> Markup {
    let keys: BTreeSet<&String> = sides.iter().flat_map(|s| s.settings.keys()).collect();
    let value =
        |s: &Side, key: &String| s.settings.get(key).map_or("-", String::as_str).to_string();
    html! {
        h2 { "Settings" }
        @if differing.is_empty() {
            p { "The runs have the same settings." }
        } @else {
            p {
                "Highlighted: the " (differing.len()) " setting(s) that differ ("
                (differing.join(", ")) ")."
            }
        }
        table {
            tr { th { "setting" } th { "run A" } th { "run B" } }
            @for key in keys {
                tr class=[differing.contains(key).then_some("differs")] {
                    td { (key) }
                    td { (value(&sides[0], key)) }
                    td { (value(&sides[1], key)) }
                }
            }
        }
    }
}

/// The knee robots' figure and their means per run and method.
fn knees_section(sides: &[Side], knees_svg: &str) -> Markup {
    let cell = |mean: Option<f64>, std: Option<f64>, digits: usize| match (mean, std) {
        (Some(m), Some(s)) => format!("{m:.digits$} ({s:.digits$})"),
        (Some(m), None) => format!("{m:.digits$}"),
        _ => "-".to_string(),
    };
    let rows = sides.iter().flat_map(|s| {
        METHODS
            .into_iter()
            .filter_map(move |method| Some((s, method, s.summary.methods.get(method.name())?)))
    });
    html! {
        h2 { "Knee robots (paper Figure 4)" }
        figure {
            img src=(knees_svg) alt="knee robots";
            figcaption { "One point per finished trial's knee robot (colours as above)." }
        }
        table {
            tr {
                th { "run" } th { "method" } th { "knees" } th { "efficacy mean (std)" }
                th { "predictability mean (std)" }
            }
            @for (s, method, m) in rows {
                tr {
                    td { (s.tag) }
                    td { (method.label()) }
                    td { (m.knees.len()) }
                    td { (cell(m.mean.efficacy, m.std.efficacy, 3)) }
                    td { (cell(m.mean.predictability, m.std.predictability, 4)) }
                }
            }
        }
    }
}

/// The paper's two tests within each run.
fn within_tests(sides: &[Side]) -> Markup {
    let cells = |t: Option<UTest>| match t {
        Some(t) => html! {
            td { (format!("{:.1}", t.u)) }
            td { (fmt_p(t.p)) }
            td { (t.effect.map_or("-".into(), |e| format!("{:.3}", e.common_language))) }
        },
        None => html! { td { "-" } td { "-" } td { "-" } },
    };
    html! {
        h2 { "Mann-Whitney U tests within each run" }
        p {
            "One-sided, on the knee robots of each run (as in the paper): PRECOG's efficacy less \
             than AFPO's, PRECOG's predictability greater than AFPO's; CL is the common-language \
             effect P(PRECOG > AFPO)."
        }
        table {
            tr {
                th { "run" } th { "efficacy: U" } th { "p" } th { "CL" }
                th { "predictability: U" } th { "p" } th { "CL" }
            }
            @for s in sides {
                @let Summary { tests, .. } = &s.summary;
                tr { td { (s.tag) } (cells(tests.efficacy)) (cells(tests.predictability)) }
            }
        }
    }
}

/// Each method's knees of run A against run B.
fn between_tests(rows: &[BetweenRow], csv: &str) -> Markup {
    let ci = |r: &BetweenRow| match (r.ci95_low, r.ci95_high) {
        (Some(lo), Some(hi)) => format!("[{lo:.4}, {hi:.4}]"),
        _ => "-".into(),
    };
    html! {
        h2 { "Between the runs" }
        @if rows.is_empty() {
            p class="missing" {
                "No method has finished trials in both runs: nothing to test between them."
            }
        } @else {
            p {
                "Per method, two-sided Mann-Whitney U tests of run A's knee robots against run \
                 B's (as " code { "scipy.stats.mannwhitneyu(a, b)" } "): does the changed \
                 setting move the knees? CL is P(A > B) + P(A = B) / 2; the interval is the 95% \
                 percentile bootstrap of the median difference (seed " (BETWEEN_SEED) "). Data: "
                a href=(csv) { (csv) } "."
            }
            table {
                tr {
                    th { "method" } th { "objective" } th { "knees (A, B)" } th { "U (A)" }
                    th { "p" } th { "smallest attainable p" } th { "CL" } th { "median A - B" }
                    th { "95% interval" }
                }
                @for r in rows {
                    tr {
                        td { (r.method.label()) }
                        td { (r.objective) }
                        td { (r.n_a) ", " (r.n_b) }
                        td { (format!("{:.1}", r.u)) }
                        td { (fmt_p(r.p)) }
                        td { (fmt_p(r.smallest_p)) }
                        td { (format!("{:.3}", r.common_language)) }
                        td { (format!("{:.4}", r.median_difference)) }
                        td { (ci(r)) }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_flatten_the_experiment_and_the_build() {
        let m: serde_json::Value = serde_json::from_str(
            r#"{"program":"p 1","format":3,"experiment":{"trials":2,"preset":"paper"},
                "provenance":{"build":{"commit":"abc"},"host":{"hostname":"h"}},
                "seeds":[1,2]}"#,
        )
        .unwrap();
        let s = settings(&m);
        let want: BTreeMap<String, String> = [
            ("program", "p 1"),
            ("format", "3"),
            ("trials", "2"),
            ("preset", "paper"),
            ("build.commit", "abc"),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
        assert_eq!(s, want);
    }
}
