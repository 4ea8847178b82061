//! `coordinator compare DIR_A DIR_B`: one page that sets two runs side by side: their settings
//! (the ones that differ highlighted), the per-generation figures overlaid, the knee robots and
//! the Mann-Whitney tests of each.
//!
//! Each run's full report is built into the comparison's own directory (`run-a/`, `run-b/`),
//! never into the runs, and the overlays are drawn from those reports' CSV files. A figure is
//! overlaid by listing its CSV in [`OVERLAYS`]: any per-generation figure whose rows carry
//! `method`, `generation`, `mean` and optionally `ci95_low`, `ci95_high` (the columns of Figure
//! 3's `efficacy-over-generations.csv`). A run lacking a figure (older, partial, or from before
//! the figure existed) is drawn without it, and the page says so.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::figure::{Out, Row, esc};
use crate::load::{self, METHODS};
use crate::plot::{self, Panel, Series, Style};
use crate::summary::{Summary, UTest, fmt_p};
use crate::{ReportError, ReportSummary, build_to};
use results::{Method, float};

/// A per-generation figure of the report that the comparison overlays.
#[derive(Debug, Clone, Copy)]
pub struct Overlay {
    /// The figure's CSV in a run's report (and the stem of the overlay's files).
    pub csv: &'static str,
    /// The heading.
    pub title: &'static str,
    /// The y axis.
    pub y_label: &'static str,
}

/// The overlaid figures, in the page's order.
pub const OVERLAYS: &[Overlay] = &[
    Overlay {
        csv: "efficacy-over-generations.csv",
        title: "Task efficacy over generations (paper Figure 3)",
        y_label: "best task efficacy of the parents (m)",
    },
    Overlay {
        csv: "hypervolume-over-generations.csv",
        title: "Hypervolume of the front over generations",
        y_label: "hypervolume",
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
    /// Lower end of the 95% band (empty where the run's figure has none).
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

/// One of the two runs as compared.
struct Side {
    tag: &'static str,
    dir: PathBuf,
    report_dir: PathBuf,
    report: ReportSummary,
    settings: BTreeMap<String, String>,
}

/// Compares the runs in `a` and `b` into `out` (created if needed; its `index.html`, `run-a/`
/// and `run-b/` are replaced). Fails only when a directory is no run or a file cannot be
/// written.
pub fn build(a: &Path, b: &Path, out: &Path) -> Result<Comparison, ReportError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ReportError::Io { path, source }
    };
    fs::create_dir_all(out).map_err(io(out))?;
    let mut sides = Vec::new();
    for (tag, dir) in [("A", a), ("B", b)] {
        let run = load::load(dir)?;
        let name = format!("run-{}", tag.to_lowercase());
        let report_dir = out.join(&name);
        let report = build_to(dir, &report_dir, &out.join(format!("{name}.partial")))?;
        sides.push(Side {
            tag,
            dir: dir.to_path_buf(),
            report_dir,
            report,
            settings: run.manifest_json.as_ref().map(settings).unwrap_or_default(),
        });
    }
    let mut missing = Vec::new();
    let keys: BTreeSet<&String> = sides.iter().flat_map(|s| s.settings.keys()).collect();
    let differing: Vec<String> = keys
        .iter()
        .filter(|k| sides[0].settings.get(**k) != sides[1].settings.get(**k))
        .map(|k| k.to_string())
        .collect();

    let target = Out {
        dir: out.to_path_buf(),
    };
    let mut sections = String::new();
    let mut figures = Vec::new();
    for overlay in OVERLAYS {
        let mut rows = Vec::new();
        let mut absent = Vec::new();
        for side in &sides {
            let path = side.report_dir.join(overlay.csv);
            if !path.is_file() {
                absent.push(side.tag);
                continue;
            }
            rows.extend(curve_rows(&path, side.tag)?);
        }
        let stem = overlay.csv.trim_end_matches(".csv");
        let _ = write!(sections, "<h2>{}</h2>", esc(overlay.title));
        if !absent.is_empty() {
            let note = format!(
                "{}: not in the report of run {}",
                overlay.title,
                absent.join(" and ")
            );
            let _ = write!(sections, "<p class=\"missing\">{}</p>", esc(&note));
            missing.push(note);
        }
        if rows.is_empty() {
            continue;
        }
        let data = target.csv(&format!("compare-{stem}.csv"), &rows)?;
        let svg = target.svg(
            &format!("compare-{stem}.svg"),
            &[overlay_panel(overlay, &rows)],
            1,
            (900, 520),
        )?;
        let _ = write!(
            sections,
            "<figure><img src=\"{svg}\" alt=\"{}\"><figcaption>Run A solid colours of the \
             paper (PRECOG orange, AFPO blue), run B green (PRECOG) and red (AFPO); each line is \
             the mean over the run's trials, the band its 95% t interval. Data: \
             <a href=\"{data}\">{data}</a>.</figcaption></figure>",
            esc(overlay.title)
        );
        figures.push(svg);
    }
    let knees_svg = target.svg("compare-knees.svg", &[knee_panel(&sides)], 1, (900, 520))?;
    figures.push(knees_svg.clone());

    let html = page(&sides, &differing, &sections, &knees_svg);
    let index = out.join("index.html");
    fs::write(&index, html).map_err(io(&index))?;
    for side in &sides {
        missing.extend(
            side.report
                .missing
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

/// The settings of a manifest shown side by side: every `experiment` key, the program, the
/// layout format and the build's provenance (flattened as `provenance.build.commit`).
fn settings(manifest: &serde_json::Value) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for key in ["program", "format"] {
        if let Some(v) = manifest.get(key) {
            out.insert(key.to_string(), show(v));
        }
    }
    let mut flatten = |prefix: &str, v: Option<&serde_json::Value>| {
        if let Some(serde_json::Value::Object(m)) = v {
            for (k, v) in m {
                out.insert(format!("{prefix}{k}"), show(v));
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

fn show(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The rows of a figure's CSV, read by column name; rows of an unknown method are skipped.
fn curve_rows(path: &Path, run: &'static str) -> Result<Vec<CurveRow>, ReportError> {
    let bad = |reason: String| ReportError::BadFile {
        path: path.to_path_buf(),
        reason,
    };
    let mut reader = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
    let header = reader.headers().map_err(|e| bad(e.to_string()))?.clone();
    let col = |name: &str| header.iter().position(|h| h == name);
    let (Some(m), Some(g), Some(mean)) = (col("method"), col("generation"), col("mean")) else {
        return Err(bad(
            "a compared figure needs the columns method, generation and mean".into(),
        ));
    };
    let (low, high) = (col("ci95_low"), col("ci95_high"));
    let mut rows = Vec::new();
    for (line, record) in reader.records().enumerate() {
        let record = record.map_err(|e| bad(e.to_string()))?;
        let cell = |i: usize| record.get(i).unwrap_or_default();
        let number = |i: Option<usize>| -> Option<f64> {
            i.map(cell)
                .filter(|c| !c.is_empty())
                .and_then(|c| c.parse().ok())
        };
        let Ok(method) = cell(m).parse::<Method>() else {
            continue;
        };
        let generation = cell(g).parse().map_err(|_| {
            bad(format!(
                "line {}: generation = {:?} is not a whole number",
                line + 2,
                cell(g)
            ))
        })?;
        let Some(mean) = number(Some(mean)) else {
            return Err(bad(format!(
                "line {}: mean = {:?} is not a number",
                line + 2,
                cell(mean)
            )));
        };
        rows.push(CurveRow {
            run,
            method,
            generation,
            mean,
            ci95_low: number(low),
            ci95_high: number(high),
        });
    }
    Ok(rows)
}

/// The colour of a method in run `A` (the paper's) or `B`.
fn color(run: &str, method: Method) -> plotters::style::RGBColor {
    match (run, method) {
        ("A", m) => plot::method_color(m),
        (_, Method::Precog) => plot::palette(2),
        (_, Method::Afpo) => plot::palette(3),
    }
}

fn overlay_panel(overlay: &Overlay, rows: &[CurveRow]) -> Panel {
    let mut series = Vec::new();
    for run in ["A", "B"] {
        for method in METHODS {
            let of: Vec<&CurveRow> = rows
                .iter()
                .filter(|r| r.run == run && r.method == method)
                .collect();
            if of.is_empty() {
                continue;
            }
            series.push(Series::band(
                format!("{run}: {}", method.label()),
                color(run, method),
                of.iter()
                    .map(|r| (r.generation, r.mean, r.ci95_low, r.ci95_high)),
            ));
        }
    }
    Panel {
        title: overlay.title.to_string(),
        x_label: "generation".into(),
        y_label: overlay.y_label.into(),
        series,
        ..Panel::default()
    }
}

/// Every knee robot of both runs: efficacy against predictability.
fn knee_panel(sides: &[Side]) -> Panel {
    let mut series = Vec::new();
    for side in sides {
        for method in METHODS {
            let Some(m) = side.report.summary.methods.get(method.name()) else {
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

fn page(sides: &[Side], differing: &[String], sections: &str, knees_svg: &str) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
         <title>precog: comparison of two runs</title><style>{STYLE}</style></head><body>\n\
         <h1>Two runs compared</h1><ul>"
    );
    for s in sides {
        let _ = write!(
            h,
            "<li>Run {}: <code>{}</code> (<a href=\"run-{}/index.html\">its report</a>): {}</li>",
            s.tag,
            esc(&s.dir.display().to_string()),
            s.tag.to_lowercase(),
            esc(&s.report.verdict)
        );
    }
    h.push_str("</ul>\n<h2>Settings</h2>");
    if differing.is_empty() {
        h.push_str("<p>The runs have the same settings.</p>");
    } else {
        let _ = write!(
            h,
            "<p>Highlighted: the {} setting(s) that differ ({}).</p>",
            differing.len(),
            esc(&differing.join(", "))
        );
    }
    h.push_str("<table><tr><th>setting</th><th>run A</th><th>run B</th></tr>");
    let keys: BTreeSet<&String> = sides.iter().flat_map(|s| s.settings.keys()).collect();
    for key in keys {
        let class = if differing.contains(key) {
            " class=\"differs\""
        } else {
            ""
        };
        let value = |s: &Side| esc(s.settings.get(key).map_or("-", String::as_str));
        let _ = write!(
            h,
            "<tr{class}><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(key),
            value(&sides[0]),
            value(&sides[1])
        );
    }
    h.push_str("</table>\n");
    h.push_str(sections);
    h.push_str("<h2>Knee robots (paper Figure 4)</h2>");
    let _ = write!(
        h,
        "<figure><img src=\"{knees_svg}\" alt=\"knee robots\"><figcaption>One point per \
         finished trial's knee robot (colours as above).</figcaption></figure>"
    );
    h.push_str(
        "<table><tr><th>run</th><th>method</th><th>knees</th><th>efficacy mean (std)</th>\
         <th>predictability mean (std)</th></tr>",
    );
    let cell = |mean: Option<f64>, std: Option<f64>, digits: usize| match (mean, std) {
        (Some(m), Some(s)) => format!("{m:.digits$} ({s:.digits$})"),
        (Some(m), None) => format!("{m:.digits$}"),
        _ => "-".to_string(),
    };
    for s in sides {
        for method in METHODS {
            let Some(m) = s.report.summary.methods.get(method.name()) else {
                continue;
            };
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                s.tag,
                method.label(),
                m.knees.len(),
                cell(m.mean.efficacy, m.std.efficacy, 3),
                cell(m.mean.predictability, m.std.predictability, 4)
            );
        }
    }
    h.push_str("</table>\n<h2>Mann-Whitney U tests</h2>");
    h.push_str(
        "<p>One-sided, on the knee robots of each run (as in the paper): PRECOG's efficacy less \
         than AFPO's, PRECOG's predictability greater than AFPO's.</p><table><tr><th>run</th>\
         <th>efficacy: U</th><th>p</th><th>predictability: U</th><th>p</th></tr>",
    );
    for s in sides {
        let t = |t: Option<UTest>| match t {
            Some(t) => format!("<td>{:.1}</td><td>{}</td>", t.u, esc(&fmt_p(t.p))),
            None => "<td>-</td><td>-</td>".to_string(),
        };
        let Summary { tests, .. } = &s.report.summary;
        let _ = write!(
            h,
            "<tr><td>{}</td>{}{}</tr>",
            s.tag,
            t(tests.efficacy),
            t(tests.predictability)
        );
    }
    h.push_str("</table>\n</body></html>\n");
    h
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

    #[test]
    fn curves_are_read_by_column_name() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.csv");
        fs::write(
            &p,
            "generation,method,trials,mean,ci95_low,ci95_high\n0,precog,1,1.5,,\n1,afpo,2,2,1,3\n\
             2,nsga,1,0,,\n",
        )
        .unwrap();
        let rows = curve_rows(&p, "B").unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].method, Method::Precog);
        assert_eq!((rows[0].mean, rows[0].ci95_low), (1.5, None));
        assert_eq!(
            (rows[1].ci95_low, rows[1].ci95_high),
            (Some(1.0), Some(3.0))
        );
        fs::write(&p, "generation,mean\n0,1\n").unwrap();
        let err = curve_rows(&p, "A").unwrap_err().to_string();
        assert!(err.contains("method, generation and mean"), "{err}");
        fs::write(&p, "method,generation,mean\nprecog,x,1\n").unwrap();
        let err = curve_rows(&p, "A").unwrap_err().to_string();
        assert!(err.contains("line 2: generation = \"x\""), "{err}");
    }
}
