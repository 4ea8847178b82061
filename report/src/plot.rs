//! Drawing the report's figures as SVG with plotters.
//!
//! Every figure is a grid of [`Panel`]s, each a cartesian chart of line, dashed, point and band
//! series and bars with error bars, with optional lines of text (equations) underneath. SVG text
//! needs no font file, so the figures draw on any machine (plotters is built without its `ttf`
//! feature, so no fontconfig or freetype either).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::ReportError;
use results::Method;

/// AFPO's colour in the paper's figures (blue).
pub const AFPO_COLOR: RGBColor = RGBColor(31, 119, 180);
/// PRECOG's colour in the paper's figures (orange).
pub const PRECOG_COLOR: RGBColor = RGBColor(255, 127, 14);
/// Colour of x(t) in trajectory figures (green, as in the paper).
pub const X_COLOR: RGBColor = RGBColor(44, 160, 44);
/// Colour of y(t) in trajectory figures (blue, as in the paper).
pub const Y_COLOR: RGBColor = RGBColor(31, 119, 180);

/// The colour of a method.
pub fn method_color(method: Method) -> RGBColor {
    if method == Method::Afpo {
        AFPO_COLOR
    } else {
        PRECOG_COLOR
    }
}

/// A colour from a fixed qualitative palette, by index.
pub fn palette(i: usize) -> RGBColor {
    const P: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    P[i % P.len()]
}

/// How a series is drawn.
#[derive(Debug, Clone)]
pub enum Style {
    /// A solid line.
    Line,
    /// A dashed line.
    Dashed,
    /// Markers only.
    Points,
    /// A solid line with markers.
    LinePoints,
    /// A shaded band between `low` and `high` at each x (the series' points give the mean line).
    Band(Vec<(f64, f64, f64)>),
}

/// One data series of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label; empty for none.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// (x, y) points; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: Style,
}

/// A bar with an optional symmetric error bar.
#[derive(Debug, Clone)]
pub struct Bar {
    /// Centre on the x axis.
    pub x: f64,
    /// Width in x units.
    pub width: f64,
    /// Height.
    pub value: f64,
    /// Half-length of the error bar.
    pub error: Option<f64>,
    /// Colour.
    pub color: RGBColor,
    /// Legend label; empty for none (labels repeated across bars appear once).
    pub label: String,
}

/// One chart of a figure.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Chart title.
    pub title: String,
    /// x axis description.
    pub x_label: String,
    /// y axis description.
    pub y_label: String,
    /// Line, point and band series.
    pub series: Vec<Series>,
    /// Bars.
    pub bars: Vec<Bar>,
    /// Category names at x = 0, 1, 2, ... instead of numeric x labels.
    pub categories: Option<Vec<String>>,
    /// Lines of text under the chart (equations), wrapped to the panel's width.
    pub notes: Vec<String>,
}

fn draw_error(path: &Path) -> impl Fn(String) -> ReportError + '_ {
    move |reason| ReportError::Draw {
        path: path.to_path_buf(),
        reason,
    }
}

/// Draws `panels` in a grid of `columns` columns, each `panel_size` pixels, into the SVG file
/// `path`.
pub fn draw(
    path: &Path,
    panels: &[Panel],
    columns: usize,
    panel_size: (u32, u32),
) -> Result<(), ReportError> {
    let err = draw_error(path);
    let columns = columns.max(1).min(panels.len().max(1));
    let rows = panels.len().div_ceil(columns).max(1);
    let width = note_width(panel_size.0);
    let notes: Vec<Vec<String>> = panels
        .iter()
        .map(|p| p.notes.iter().flat_map(|n| wrap(n, width)).collect())
        .collect();
    let note_lines = notes.iter().map(Vec::len).max().unwrap_or(0) as u32;
    let cell = (panel_size.0, panel_size.1 + NOTE_LINE * note_lines);
    let size = (cell.0 * columns as u32, cell.1 * rows as u32);
    let root = SVGBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((rows, columns));
    for ((panel, notes), area) in panels.iter().zip(&notes).zip(areas.iter()) {
        draw_panel(panel, notes, note_lines, area).map_err(&err)?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// Height in pixels of one line of notes.
const NOTE_LINE: u32 = 16;

/// How many characters of 12 px monospace fit on a line of a panel `pixels` wide.
fn note_width(pixels: u32) -> usize {
    ((pixels.saturating_sub(24)) as usize * 10 / 73).max(20)
}

/// Splits `text` into lines of at most `width` characters, breaking after a space where one is
/// in the second half of the line.
pub fn wrap(text: &str, width: usize) -> Vec<String> {
    let chars: Vec<char> = text.chars().collect();
    let mut lines = Vec::new();
    let mut start = 0;
    let room = width.max(1);
    while start < chars.len() {
        let mut end = (start + room).min(chars.len());
        if end < chars.len()
            && let Some(space) = (start + room / 2..end).rev().find(|&i| chars[i] == ' ')
        {
            end = space + 1;
        }
        let line: String = chars[start..end].iter().collect();
        lines.push(line.trim_end().to_string());
        start = end;
    }
    lines
}

/// A tick label: the shortest text of the value, without a trailing `.0` (generation 10, not
/// 10.0).
fn tick(v: &f64) -> String {
    let text = format!("{}", (v * 1e9).round() / 1e9);
    text.strip_suffix(".0").map_or(text.clone(), str::to_string)
}

fn finite(p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite()
}

/// The x and y ranges covering everything drawn in the panel, padded by 5%.
fn ranges(panel: &Panel) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for s in &panel.series {
        for p in s.points.iter().filter(|p| finite(p)) {
            xs.push(p.0);
            ys.push(p.1);
        }
        if let Style::Band(b) = &s.style {
            for &(x, lo, hi) in b {
                if x.is_finite() && lo.is_finite() && hi.is_finite() {
                    xs.push(x);
                    ys.push(lo);
                    ys.push(hi);
                }
            }
        }
    }
    for b in &panel.bars {
        if b.value.is_finite() {
            xs.push(b.x - b.width / 2.0);
            xs.push(b.x + b.width / 2.0);
            ys.push(0.0);
            let e = b.error.filter(|e| e.is_finite()).unwrap_or(0.0);
            ys.push(b.value + e);
            ys.push(b.value - e);
        }
    }
    if let Some(c) = &panel.categories {
        xs.push(-0.5);
        xs.push(c.len() as f64 - 0.5);
    }
    let span = |v: &[f64], pad_frac: f64| -> std::ops::Range<f64> {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if !lo.is_finite() || !hi.is_finite() {
            return 0.0..1.0;
        }
        let pad = if hi > lo {
            (hi - lo) * pad_frac
        } else {
            lo.abs().max(1.0) * 0.1
        };
        (lo - pad)..(hi + pad)
    };
    let x = if panel.categories.is_some() {
        span(&xs, 0.0)
    } else {
        span(&xs, 0.02)
    };
    (x, span(&ys, 0.05))
}

fn draw_panel(
    panel: &Panel,
    notes: &[String],
    note_lines: u32,
    area: &DrawingArea<SVGBackend, Shift>,
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let note_height = NOTE_LINE * note_lines;
    let (chart_area, note_area) = area.split_vertically(area.dim_in_pixel().1 - note_height - 4);
    let (xr, yr) = ranges(panel);
    let mut chart = ChartBuilder::on(&chart_area)
        .caption(&panel.title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(xr, yr)
        .map_err(|x| e(&x))?;
    let categories = panel.categories.clone().unwrap_or_default();
    let label_of = |x: &f64| -> String {
        let i = x.round();
        if (x - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < categories.len() {
            categories[i as usize].clone()
        } else {
            String::new()
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .light_line_style(RGBColor(235, 235, 235))
        .x_label_formatter(&tick)
        .y_label_formatter(&tick);
    if panel.categories.is_some() {
        mesh.x_labels(categories.len() * 4 + 1)
            .x_label_formatter(&label_of)
            .disable_x_mesh();
    }
    mesh.draw().map_err(|x| e(&x))?;

    let mut labelled = false;
    for s in &panel.series {
        let color = s.color;
        let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(finite).collect();
        if let Style::Band(band) = &s.style {
            let mut poly: Vec<(f64, f64)> = band
                .iter()
                .filter(|b| b.0.is_finite() && b.1.is_finite())
                .map(|&(x, lo, _)| (x, lo))
                .collect();
            poly.extend(
                band.iter()
                    .rev()
                    .filter(|b| b.0.is_finite() && b.2.is_finite())
                    .map(|&(x, _, hi)| (x, hi)),
            );
            if poly.len() >= 3 {
                chart
                    .draw_series(std::iter::once(Polygon::new(poly, color.mix(0.2).filled())))
                    .map_err(|x| e(&x))?;
            }
        }
        let anno = match s.style {
            Style::Points => chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                .map_err(|x| e(&x))?,
            Style::Dashed => chart
                .draw_series(DashedLineSeries::new(
                    pts.clone(),
                    6,
                    4,
                    color.stroke_width(2),
                ))
                .map_err(|x| e(&x))?,
            Style::LinePoints => {
                chart
                    .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                    .map_err(|x| e(&x))?;
                chart
                    .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                    .map_err(|x| e(&x))?
            }
            Style::Line | Style::Band(_) => chart
                .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                .map_err(|x| e(&x))?,
        };
        if !s.label.is_empty() {
            labelled = true;
            let dashed = matches!(s.style, Style::Dashed);
            anno.label(s.label.as_str()).legend(move |(x, y)| {
                let end = if dashed { x + 8 } else { x + 20 };
                PathElement::new(vec![(x, y), (end, y)], color.stroke_width(2))
            });
        }
    }
    let mut seen_labels: Vec<&str> = Vec::new();
    for b in &panel.bars {
        if !b.value.is_finite() {
            continue;
        }
        let color = b.color;
        let (x0, x1) = (b.x - b.width / 2.0, b.x + b.width / 2.0);
        let anno = chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x0, 0.0), (x1, b.value)],
                color.mix(0.85).filled(),
            )))
            .map_err(|x| e(&x))?;
        if !b.label.is_empty() && !seen_labels.contains(&b.label.as_str()) {
            seen_labels.push(&b.label);
            labelled = true;
            anno.label(b.label.as_str()).legend(move |(x, y)| {
                Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled())
            });
        }
        if let Some(err) = b.error.filter(|e| e.is_finite()) {
            let cap = b.width / 6.0;
            let (lo, hi) = (b.value - err, b.value + err);
            let lines = [
                vec![(b.x, lo), (b.x, hi)],
                vec![(b.x - cap, lo), (b.x + cap, lo)],
                vec![(b.x - cap, hi), (b.x + cap, hi)],
            ];
            chart
                .draw_series(
                    lines
                        .into_iter()
                        .map(|l| PathElement::new(l, BLACK.stroke_width(1))),
                )
                .map_err(|x| e(&x))?;
        }
    }
    if labelled {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font(("sans-serif", 12))
            .draw()
            .map_err(|x| e(&x))?;
    }
    for (i, line) in notes.iter().enumerate() {
        note_area
            .draw_text(
                line,
                &("monospace", 12).into_text_style(&note_area),
                (12, 2 + (NOTE_LINE * i as u32) as i32),
            )
            .map_err(|x| e(&x))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::wrap;

    #[test]
    fn wrap_breaks_at_spaces_and_keeps_every_character() {
        let text = "0.5*sin(0.01*t + 1.5) + (t*(2.3e-6*t + (-0.004)) + 0.18)";
        let lines = wrap(text, 20);
        assert!(lines.len() > 2, "{lines:?}");
        assert!(lines.iter().all(|l| l.chars().count() <= 20), "{lines:?}");
        assert_eq!(lines.join(" ").replace(' ', ""), text.replace(' ', ""));
        assert_eq!(wrap("short", 20), vec!["short"]);
        let unbroken = "x".repeat(45);
        assert_eq!(wrap(&unbroken, 20).len(), 3);
    }
}
