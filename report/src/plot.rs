//! Drawing the report's figures as SVG with plotters.
//!
//! Every figure is a grid of [`Panel`]s, each a cartesian chart of line, dashed, point and band
//! series, bars and interval whiskers, with its legend in a strip under the chart (never over the
//! data) and optional lines of text (equations) under that. Sizes are for print: a figure
//! [`COLUMN_PX`] pixels wide fills a 3.3 in column at 300 dpi, and every font scales with the
//! figure's width so that its tick labels are at least 8 pt at that width, whatever the figure's
//! size. SVG text needs no font file, so the SVGs draw on any machine (plotters is built without its
//! `ttf` feature); [`crate::export`] renders them to PNG and PDF with the font the report ships.

use std::path::Path;

use plotters::coord::Shift;
use plotters::coord::ranged1d::Ranged;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// The colour type of every figure element.
pub use plotters::style::RGBColor;

use super::ReportError;
use results::Method;

/// A figure this many pixels wide is one 3.3 in column at 300 dpi.
pub const COLUMN_PX: u32 = 990;
/// Tick label height, pixels, in a figure [`COLUMN_PX`] wide: 8.2 pt at 3.3 in.
const TICK_PX: f64 = 34.0;
/// AFPO's colour in the paper's figures (blue).
pub const AFPO_COLOR: RGBColor = RGBColor(31, 119, 180);
/// PRECOG's colour in the paper's figures (orange).
pub const PRECOG_COLOR: RGBColor = RGBColor(255, 127, 14);
/// Colour of x(t) in trajectory figures (green, as in the paper).
pub const X_COLOR: RGBColor = RGBColor(44, 160, 44);
/// Colour of y(t) in trajectory figures (blue, as in the paper).
pub const Y_COLOR: RGBColor = RGBColor(31, 119, 180);

/// Black, for means and whiskers.
pub const BLACK: RGBColor = RGBColor(0, 0, 0);
/// White, for start markers.
pub const WHITE: RGBColor = RGBColor(255, 255, 255);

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
    /// Open circles only (e.g. knee robots that are fallbacks, not knees).
    Hollow,
    /// A solid line with markers.
    LinePoints,
    /// A shaded band between `low` and `high` at each x (the series' points give the mean line).
    Band(Vec<(f64, f64, f64)>),
    /// A large circle with a black rim: where a path starts.
    Start,
    /// A large square with a black rim: where a path ends.
    End,
}

/// One data series of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label; empty for none (labels repeated across series appear once).
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// (x, y) points; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: Style,
}

impl Series {
    /// A line through each generation's mean inside its band: `points` are `(generation, mean,
    /// low, high)`, and a point without a band (`None`) has none drawn.
    pub fn band(
        label: String,
        color: RGBColor,
        points: impl IntoIterator<Item = (u32, f64, Option<f64>, Option<f64>)>,
    ) -> Series {
        let (points, band) = points
            .into_iter()
            .map(|(generation, mean, low, high)| {
                let x = f64::from(generation);
                (
                    (x, mean),
                    (x, low.unwrap_or(f64::NAN), high.unwrap_or(f64::NAN)),
                )
            })
            .unzip();
        Series {
            label,
            color,
            points,
            style: Style::Band(band),
        }
    }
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

/// Bars grouped by category: category `c` is centred on x = c, and within it one bar per group
/// `g` (its colour and legend label from `groups`) of height `value(g, c)`, 0.8 wide in all.
pub fn grouped_bars(
    categories: usize,
    groups: &[(String, RGBColor)],
    value: impl Fn(usize, usize) -> f64,
) -> Vec<Bar> {
    let width = 0.8 / groups.len().max(1) as f64;
    let mut bars = Vec::with_capacity(categories * groups.len());
    for (g, (label, color)) in groups.iter().enumerate() {
        for c in 0..categories {
            bars.push(Bar {
                x: c as f64 - 0.4 + width * (g as f64 + 0.5),
                width,
                value: value(g, c),
                error: None,
                color: *color,
                label: label.clone(),
            });
        }
    }
    bars
}

/// A vertical whisker from `low` to `high` at `x` (e.g. the quartiles around a median bar).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// Position on the x axis.
    pub x: f64,
    /// Lower end.
    pub low: f64,
    /// Upper end.
    pub high: f64,
    /// Width of the caps, in x units.
    pub cap: f64,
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
    /// Whiskers, drawn in black over the bars.
    pub intervals: Vec<Interval>,
    /// Category names at x = 0, 1, 2, ... instead of numeric x labels.
    pub categories: Option<Vec<String>>,
    /// One metre is as long on the x axis as on the y axis (top-down paths).
    pub equal_axes: bool,
    /// Lines of text under the chart (equations), wrapped to the panel's width.
    pub notes: Vec<String>,
    /// Limits the y axis runs exactly to when every value lies within them, instead of a padded
    /// span past them: a score bounded by definition ([`UNIT`] for R^2 and predictability,
    /// whose axis must not run to 1.05). A value outside them widens the axis as usual.
    pub y_bounds: Option<(f64, f64)>,
}

/// The bounds of an R^2 or predictability axis: 0 to 1.
pub const UNIT: Option<(f64, f64)> = Some((0.0, 1.0));

fn draw_error(path: &Path) -> impl Fn(String) -> ReportError + '_ {
    move |reason| ReportError::Draw {
        path: path.to_path_buf(),
        reason,
    }
}

/// Font and stroke sizes of a figure, in pixels, scaled with its width.
#[derive(Debug, Clone, Copy)]
struct Sizes {
    title: f64,
    label: f64,
    tick: f64,
    legend: f64,
    note: f64,
    stroke: u32,
    marker: i32,
}

impl Sizes {
    fn for_width(width: u32) -> Sizes {
        let k = f64::from(width) / f64::from(COLUMN_PX);
        Sizes {
            title: 38.0 * k,
            label: 36.0 * k,
            tick: TICK_PX * k,
            legend: TICK_PX * k,
            note: 30.0 * k,
            stroke: (4.0 * k).round().max(1.0) as u32,
            marker: (10.0 * k).round().max(2.0) as i32,
        }
    }

    /// Height of one line of legend.
    fn legend_line(&self) -> u32 {
        (self.legend * 1.5).ceil() as u32
    }

    /// Height of one line of notes.
    fn note_line(&self) -> u32 {
        (self.note * 1.3).ceil() as u32
    }
}

/// A font of `px` pixels as plotters sizes it (its SVG writes `font-size` as size / 1.24).
fn font(family: &str, px: f64) -> (&str, f64) {
    (family, px * 1.24)
}

/// How a legend entry's swatch is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Swatch {
    Line,
    Dashed,
    Point,
    Hollow,
    Start,
    End,
    Block,
}

/// The legend's entries of a panel: each label once, in order.
fn legend_entries(panel: &Panel) -> Vec<(String, RGBColor, Swatch)> {
    let mut out: Vec<(String, RGBColor, Swatch)> = Vec::new();
    let mut push = |label: &str, color, swatch| {
        if !label.is_empty() && !out.iter().any(|(l, _, _)| l == label) {
            out.push((label.to_string(), color, swatch));
        }
    };
    for s in &panel.series {
        let swatch = match s.style {
            Style::Line | Style::Band(_) | Style::LinePoints => Swatch::Line,
            Style::Dashed => Swatch::Dashed,
            Style::Points => Swatch::Point,
            Style::Hollow => Swatch::Hollow,
            Style::Start => Swatch::Start,
            Style::End => Swatch::End,
        };
        push(&s.label, s.color, swatch);
    }
    for b in &panel.bars {
        push(&b.label, b.color, Swatch::Block);
    }
    out
}

/// Width in pixels of text of `chars` characters in DejaVu Sans of `px` pixels (about 0.6 em
/// each, a little more than its average so text never overruns).
fn text_width(chars: usize, px: f64) -> f64 {
    chars as f64 * px * 0.6
}

/// The legend laid out in rows within `width` pixels: each entry's row and x offset.
fn legend_layout(
    entries: &[(String, RGBColor, Swatch)],
    width: u32,
    sz: &Sizes,
) -> Vec<(usize, f64)> {
    let mut out = Vec::new();
    let (mut row, mut x) = (0, 0.0);
    for (label, _, _) in entries {
        let w = sz.legend * 3.4 + text_width(label.chars().count(), sz.legend) * 1.15;
        if x > 0.0 && x + w > f64::from(width) {
            row += 1;
            x = 0.0;
        }
        out.push((row, x));
        x += w;
    }
    out
}

/// Draws `panels` in a grid of `columns` columns, each `panel_size` pixels plus its legend and
/// notes, into the SVG file `path`.
pub fn draw(
    path: &Path,
    panels: &[Panel],
    columns: usize,
    panel_size: (u32, u32),
) -> Result<(), ReportError> {
    let err = draw_error(path);
    let columns = columns.max(1).min(panels.len().max(1));
    let rows = panels.len().div_ceil(columns).max(1);
    let sz = Sizes::for_width(panel_size.0 * columns as u32);
    let inner = panel_size.0.saturating_sub(2 * MARGIN);
    let width = note_width(inner, &sz);
    let notes: Vec<Vec<String>> = panels
        .iter()
        .map(|p| p.notes.iter().flat_map(|n| wrap(n, width)).collect())
        .collect();
    let note_lines = notes.iter().map(Vec::len).max().unwrap_or(0) as u32;
    let legends: Vec<_> = panels.iter().map(legend_entries).collect();
    let legend_rows = legends
        .iter()
        .map(|e| {
            legend_layout(e, inner, &sz)
                .last()
                .map_or(0, |(row, _)| row + 1)
        })
        .max()
        .unwrap_or(0) as u32;
    let extra = sz.legend_line() * legend_rows + sz.note_line() * note_lines;
    let cell = (panel_size.0, panel_size.1 + extra);
    let size = (cell.0 * columns as u32, cell.1 * rows as u32);
    let root = SVGBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let areas = root.split_evenly((rows, columns));
    for (((panel, notes), legend), area) in
        panels.iter().zip(&notes).zip(&legends).zip(areas.iter())
    {
        let layout = Layout {
            legend,
            legend_rows,
            notes,
            note_lines,
            sz,
        };
        draw_panel(panel, &layout, area).map_err(&err)?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// What [`draw_panel`] needs besides the panel: the strips under the chart, as tall in every
/// panel of the figure so the charts line up.
struct Layout<'a> {
    legend: &'a [(String, RGBColor, Swatch)],
    legend_rows: u32,
    notes: &'a [String],
    note_lines: u32,
    sz: Sizes,
}

/// Margin around a chart, pixels.
const MARGIN: u32 = 12;

/// How many characters of the notes' monospace font fit on a line `pixels` wide.
fn note_width(pixels: u32, sz: &Sizes) -> usize {
    ((f64::from(pixels) / (sz.note * 0.602)) as usize).max(20)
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

/// The largest magnitude a figure draws: beyond it (a poisoned or absurd value, e.g. `f64::MAX`
/// in a CSV file) a value is left out like a non-finite one, because the axis arithmetic of a
/// range that wide overflows (and plotters' tick loop never ends on an infinite range).
pub const MAX_DRAWN: f64 = 1e12;

/// Whether `v` can be drawn: finite and within [`MAX_DRAWN`].
fn drawable(v: f64) -> bool {
    v.is_finite() && v.abs() <= MAX_DRAWN
}

fn finite(p: &(f64, f64)) -> bool {
    drawable(p.0) && drawable(p.1)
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
                if drawable(x) && drawable(lo) && drawable(hi) {
                    xs.push(x);
                    ys.push(lo);
                    ys.push(hi);
                }
            }
        }
    }
    for b in &panel.bars {
        if drawable(b.value) {
            xs.push(b.x - b.width / 2.0);
            xs.push(b.x + b.width / 2.0);
            ys.push(0.0);
            let e = b.error.filter(|e| drawable(*e)).unwrap_or(0.0);
            ys.push(b.value + e);
            ys.push(b.value - e);
        }
    }
    for i in &panel.intervals {
        if drawable(i.low) && drawable(i.high) {
            xs.push(i.x);
            ys.push(i.low);
            ys.push(i.high);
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
        // At least a millionth of the values' magnitude, so that a tick step never vanishes
        // next to the values it is added to.
        let least = lo.abs().max(hi.abs()).max(1.0) * 1e-6;
        let pad = if hi > lo {
            ((hi - lo) * pad_frac).max(least)
        } else {
            lo.abs().max(1.0) * 0.1
        };
        (lo - pad)..(hi + pad)
    };
    let x = if panel.categories.is_some() {
        span(&xs, 0.0)
    } else {
        span(&xs, 0.03)
    };
    let mut y = span(&ys, 0.05);
    if let Some((lo, hi)) = panel.y_bounds {
        if ys.iter().all(|&v| v >= lo) {
            y.start = lo;
        }
        if ys.iter().all(|&v| v <= hi) {
            y.end = hi;
        }
    }
    (x, y)
}

/// Widens the shorter of two ranges so a unit is as many pixels on both axes of a plot area
/// `w` x `h` pixels.
fn equalize(
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    w: f64,
    h: f64,
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let per_px = ((x.end - x.start) / w).max((y.end - y.start) / h);
    let grow = |r: std::ops::Range<f64>, px: f64| {
        let mid = (r.start + r.end) / 2.0;
        (mid - per_px * px / 2.0)..(mid + per_px * px / 2.0)
    };
    (grow(x, w), grow(y, h))
}

fn draw_panel(
    panel: &Panel,
    layout: &Layout,
    area: &DrawingArea<SVGBackend, Shift>,
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let sz = layout.sz;
    let legend_h = sz.legend_line() * layout.legend_rows;
    let note_h = sz.note_line() * layout.note_lines;
    let (w, h) = area.dim_in_pixel();
    let (chart_area, below) = area.split_vertically(h - legend_h - note_h);
    let (legend_area, note_area) = below.split_vertically(legend_h);
    let frame = Frame::of(panel, &sz, w, h - legend_h - note_h);
    let mut builder = ChartBuilder::on(&chart_area);
    if !panel.title.is_empty() {
        // A long title shrinks to the figure's width rather than run off both sides.
        let fit =
            (f64::from(w) - f64::from(2 * MARGIN)) / text_width(panel.title.chars().count(), 1.0);
        builder.caption(&panel.title, font("sans-serif", sz.title.min(fit)));
    }
    let mut chart = builder
        .margin(MARGIN)
        .margin_right(frame.right)
        .x_label_area_size(frame.x_area)
        .y_label_area_size(frame.y_area)
        .build_cartesian_2d(frame.x.clone(), frame.y.clone())
        .map_err(|x| e(&x))?;
    draw_mesh(&mut chart, panel, &frame, &sz).map_err(|x| e(&x))?;
    for s in &panel.series {
        draw_series(&mut chart, s, &sz).map_err(|x| e(&x))?;
    }
    draw_bars(&mut chart, panel, sz.stroke).map_err(|x| e(&x))?;
    draw_legend(&legend_area, layout.legend, w, &sz).map_err(|x| e(&x))?;
    for (i, line) in layout.notes.iter().enumerate() {
        note_area
            .draw_text(
                line,
                &font("monospace", sz.note).into_text_style(&note_area),
                (MARGIN as i32, (sz.note_line() * i as u32) as i32),
            )
            .map_err(|x| e(&x))?;
    }
    Ok(())
}

/// A chart's axes and the room around them: the ranges, the label areas sized to the tick labels
/// drawn, and how many tick labels each axis gets so that none touches its neighbour.
#[derive(Debug, Clone, PartialEq)]
struct Frame {
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    /// Width of the y labels' area (tick labels and the axis description), pixels.
    y_area: u32,
    /// Height of the x labels' area, pixels.
    x_area: u32,
    /// Right margin: room for half the last x tick label, centred on the plot's edge.
    right: u32,
    x_labels: usize,
    y_labels: usize,
}

impl Frame {
    /// The frame of `panel` in a chart area `w` x `h` pixels.
    fn of(panel: &Panel, sz: &Sizes, w: u32, h: u32) -> Frame {
        let (mut x, mut y) = ranges(panel);
        let caption_h = if panel.title.is_empty() {
            0.0
        } else {
            sz.title * 1.5
        };
        let x_area = (sz.tick * 1.5 + sz.label * 1.6) as u32;
        // A first guess of the y labels' width from the range's ends; the labels drawn may be
        // wider (0.0025 between 0 and 0.01), and then the area grows to hold them.
        let guess = [y.start, y.end, (y.start + y.end) / 2.0]
            .iter()
            .map(|v| tick(&((v * 100.0).round() / 100.0)).chars().count())
            .max()
            .unwrap_or(3)
            .max(2);
        let y_area_of = |chars: usize| (text_width(chars, sz.tick) + sz.label * 1.6 + 8.0) as u32;
        let x_end_chars = tick(&((x.end * 100.0).round() / 100.0)).chars().count();
        let right = MARGIN.max((text_width(x_end_chars, sz.tick) / 2.0).ceil() as u32 + 4);
        let plot_h = f64::from(h) - f64::from(x_area + 2 * MARGIN) - caption_h;
        let plot_w = |y_area: u32| f64::from(w) - f64::from(y_area + MARGIN + right);
        let equal = panel.equal_axes && plot_h > 0.0;
        let mut y_area = y_area_of(guess);
        if equal && plot_w(y_area) > 0.0 {
            (x, y) = equalize(x, y, plot_w(y_area), plot_h);
        }
        let (mut y_labels, chars) = y_ticks(&y, plot_h, sz);
        if chars > guess {
            y_area = y_area_of(chars);
            if equal && plot_w(y_area) > 0.0 {
                (x, y) = equalize(x, y, plot_w(y_area), plot_h);
                y_labels = y_ticks(&y, plot_h, sz).0;
            }
        }
        let x_labels = if let Some(c) = &panel.categories {
            c.len() * 4 + 1
        } else {
            let most = ((plot_w(y_area) / (sz.tick * 4.0)) as usize).clamp(2, 10);
            let width = |v: &f64| text_width(tick(v).chars().count(), sz.tick);
            label_count(&x, plot_w(y_area), sz.tick * 0.8, width, most)
        };
        Frame {
            x,
            y,
            y_area,
            x_area,
            right,
            x_labels,
            y_labels,
        }
    }
}

/// How many y tick labels an axis `pixels` tall over `range` gets (none touching the next), and
/// the characters of the longest of them.
fn y_ticks(range: &std::ops::Range<f64>, pixels: f64, sz: &Sizes) -> (usize, usize) {
    let most = ((pixels / (sz.tick * 2.2)) as usize).clamp(2, 10);
    let n = label_count(range, pixels, sz.tick * 0.3, |_| sz.tick, most);
    let chars = RangedCoordf64::from(range.clone())
        .key_points(n)
        .iter()
        .map(|v| tick(v).chars().count())
        .max()
        .unwrap_or(0);
    (n, chars)
}

/// The most tick labels, at most `most`, that plotters may put on an axis `pixels` long over
/// `range` with none touching the next: between the near edges of two neighbours (`extent` of a
/// label along the axis, centred on its tick) at least `gap` pixels. One label always fits.
fn label_count(
    range: &std::ops::Range<f64>,
    pixels: f64,
    gap: f64,
    extent: impl Fn(&f64) -> f64,
    most: usize,
) -> usize {
    let span = range.end - range.start;
    if !span.is_finite() || span <= 0.0 || !pixels.is_finite() || pixels <= 0.0 {
        return 1;
    }
    let coord = RangedCoordf64::from(range.clone());
    (2..=most.max(2))
        .rev()
        .find(|&n| {
            coord.key_points(n).windows(2).all(|pair| {
                let apart = (pair[1] - pair[0]) / span * pixels;
                apart >= (extent(&pair[0]) + extent(&pair[1])) / 2.0 + gap
            })
        })
        .unwrap_or(1)
}

/// The grid, the axes and their tick labels and descriptions.
fn draw_mesh(
    chart: &mut Chart,
    panel: &Panel,
    frame: &Frame,
    sz: &Sizes,
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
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
        .label_style(font("sans-serif", sz.tick))
        .axis_desc_style(font("sans-serif", sz.label))
        .axis_style(BLACK.stroke_width((sz.stroke / 2).max(1)))
        .bold_line_style(RGBColor(225, 225, 225).stroke_width((sz.stroke / 2).max(1)))
        .light_line_style(TRANSPARENT)
        .x_labels(frame.x_labels)
        .y_labels(frame.y_labels)
        .x_label_formatter(&tick)
        .y_label_formatter(&tick);
    if panel.categories.is_some() {
        mesh.x_label_formatter(&label_of).disable_x_mesh();
    }
    mesh.draw()
}

/// One series: its band, then its line or markers.
fn draw_series(
    chart: &mut Chart,
    s: &Series,
    sz: &Sizes,
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
    let (color, stroke, r) = (s.color, sz.stroke, sz.marker);
    let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(finite).collect();
    if let Style::Band(band) = &s.style {
        draw_band(chart, band, color)?;
    }
    let line = || LineSeries::new(pts.clone(), color.stroke_width(stroke));
    let dots = |radius: i32, style: ShapeStyle| {
        pts.iter()
            .map(move |p| Circle::new(*p, radius, style))
            .collect::<Vec<_>>()
    };
    let squares = |style: ShapeStyle| {
        pts.iter()
            .map(move |p| {
                EmptyElement::at(*p) + Rectangle::new([(-r * 2, -r * 2), (r * 2, r * 2)], style)
            })
            .collect::<Vec<_>>()
    };
    match s.style {
        Style::Points => {
            chart.draw_series(dots(r, color.filled()))?;
        }
        Style::Hollow => {
            chart.draw_series(dots(r, color.stroke_width(stroke)))?;
        }
        Style::Dashed => {
            chart.draw_series(DashedLineSeries::new(
                pts.clone(),
                (6 * stroke) as i32,
                (4 * stroke) as i32,
                color.stroke_width(stroke),
            ))?;
        }
        Style::LinePoints => {
            chart.draw_series(dots(r, color.filled()))?;
            if pts.len() >= 2 {
                chart.draw_series(line())?;
            }
        }
        // A line needs two points; a lone point is drawn as a dot so that it still shows.
        Style::Line | Style::Band(_) if pts.len() < 2 => {
            chart.draw_series(dots(r, color.filled()))?;
        }
        Style::Line | Style::Band(_) => {
            chart.draw_series(line())?;
        }
        Style::Start => {
            chart.draw_series(dots(r * 2, color.filled()))?;
            chart.draw_series(dots(r * 2, BLACK.stroke_width(stroke)))?;
        }
        Style::End => {
            chart.draw_series(squares(color.filled()))?;
            chart.draw_series(squares(BLACK.stroke_width(stroke)))?;
        }
    }
    Ok(())
}

/// A shaded band between the low and high ends of a series' points (drawable ones only).
fn draw_band(
    chart: &mut Chart,
    band: &[(f64, f64, f64)],
    color: RGBColor,
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
    let mut poly: Vec<(f64, f64)> = band
        .iter()
        .filter(|b| drawable(b.0) && drawable(b.1))
        .map(|&(x, lo, _)| (x, lo))
        .collect();
    poly.extend(
        band.iter()
            .rev()
            .filter(|b| drawable(b.0) && drawable(b.2))
            .map(|&(x, _, hi)| (x, hi)),
    );
    if poly.len() >= 3 {
        chart.draw_series(std::iter::once(Polygon::new(
            poly,
            color.mix(0.25).filled(),
        )))?;
    }
    Ok(())
}

/// The bars with their error bars, then the interval whiskers.
fn draw_bars(
    chart: &mut Chart,
    panel: &Panel,
    stroke: u32,
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
    for b in panel.bars.iter().filter(|b| drawable(b.value)) {
        // A zero bar has no area to draw (and a zero-height rectangle is invalid SVG).
        if b.value != 0.0 {
            let (x0, x1) = (b.x - b.width / 2.0, b.x + b.width / 2.0);
            chart.draw_series(std::iter::once(Rectangle::new(
                [(x0, 0.0), (x1, b.value)],
                b.color.mix(0.85).filled(),
            )))?;
        }
        if let Some(err) = b.error.filter(|e| drawable(*e)) {
            let cap = b.width / 6.0;
            whisker(chart, b.x, b.value - err, b.value + err, cap, stroke)?;
        }
    }
    for i in &panel.intervals {
        if drawable(i.low) && drawable(i.high) {
            whisker(chart, i.x, i.low, i.high, i.cap, stroke)?;
        }
    }
    Ok(())
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A black I-beam from `low` to `high` at `x`.
fn whisker(
    chart: &mut Chart,
    x: f64,
    low: f64,
    high: f64,
    cap: f64,
    stroke: u32,
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
    let lines = [
        vec![(x, low), (x, high)],
        vec![(x - cap, low), (x + cap, low)],
        vec![(x - cap, high), (x + cap, high)],
    ];
    chart.draw_series(
        lines
            .into_iter()
            .map(|l| PathElement::new(l, BLACK.stroke_width(stroke))),
    )?;
    Ok(())
}

/// The legend strip: a swatch and a label per entry, in rows, under the chart.
fn draw_legend(
    area: &DrawingArea<SVGBackend, Shift>,
    entries: &[(String, RGBColor, Swatch)],
    width: u32,
    sz: &Sizes,
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
    let inner = width.saturating_sub(2 * MARGIN);
    let layout = legend_layout(entries, inner, sz);
    let line = f64::from(sz.legend_line());
    let (stroke, r) = (sz.stroke, sz.marker);
    let text = font("sans-serif", sz.legend).into_text_style(area);
    for ((label, color, swatch), (row, x)) in entries.iter().zip(layout) {
        let x0 = f64::from(MARGIN) + x;
        let y = (row as f64 * line + line / 2.0) as i32;
        let (a, b) = (x0 as i32, (x0 + sz.legend * 1.8) as i32);
        let mid = (a + b) / 2;
        match swatch {
            Swatch::Line => area.draw(&PathElement::new(
                vec![(a, y), (b, y)],
                color.stroke_width(stroke),
            ))?,
            Swatch::Dashed => {
                let third = (b - a) / 3;
                area.draw(&PathElement::new(
                    vec![(a, y), (a + third, y)],
                    color.stroke_width(stroke),
                ))?;
                area.draw(&PathElement::new(
                    vec![(b - third, y), (b, y)],
                    color.stroke_width(stroke),
                ))?;
            }
            Swatch::Point => area.draw(&Circle::new((mid, y), r, color.filled()))?,
            Swatch::Hollow => area.draw(&Circle::new((mid, y), r, color.stroke_width(stroke)))?,
            Swatch::Start => {
                area.draw(&Circle::new((mid, y), r * 2, color.filled()))?;
                area.draw(&Circle::new((mid, y), r * 2, BLACK.stroke_width(stroke)))?;
            }
            Swatch::End => {
                let corners = [(mid - r * 2, y - r * 2), (mid + r * 2, y + r * 2)];
                area.draw(&Rectangle::new(corners, color.filled()))?;
                area.draw(&Rectangle::new(corners, BLACK.stroke_width(stroke)))?;
            }
            Swatch::Block => {
                let h = (sz.legend * 0.35) as i32;
                area.draw(&Rectangle::new(
                    [(a, y - h), (b, y + h)],
                    color.mix(0.85).filled(),
                ))?;
            }
        }
        area.draw_text(
            label,
            &text.pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Left,
                plotters::style::text_anchor::VPos::Center,
            )),
            ((x0 + sz.legend * 2.2) as i32, y),
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bounded_score_axis_runs_exactly_over_its_bounds() {
        let panel = |points: Vec<(f64, f64)>| Panel {
            series: vec![Series {
                label: "r2".into(),
                color: palette(0),
                points,
                style: Style::Points,
            }],
            y_bounds: UNIT,
            ..Panel::default()
        };
        let (_, y) = ranges(&panel(vec![(0.0, 0.31), (1.0, 0.99), (2.0, 1.0)]));
        assert_eq!(y, 0.0..1.0, "not 1.05 at the top");
        // A negative R^2 widens the axis below 0; the top stays at 1.
        let (_, y) = ranges(&panel(vec![(0.0, -0.5), (1.0, 0.9)]));
        assert!(y.start < -0.5 && y.end == 1.0, "{y:?}");
    }

    #[test]
    fn a_one_point_line_is_drawn_as_a_dot_not_a_one_point_polyline() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("one.svg");
        let series = |style| Series {
            label: "one".into(),
            color: palette(0),
            points: vec![(1.0, 2.0)],
            style,
        };
        let panel = Panel {
            title: "one point".into(),
            series: vec![series(Style::Line), series(Style::LinePoints)],
            ..Panel::default()
        };
        draw(&path, &[panel], 1, (400, 300)).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        let lone_polylines = svg
            .split("<polyline")
            .skip(1)
            .filter(|p| {
                let points = p.split("points=\"").nth(1).unwrap_or("");
                let points = &points[..points.find('"').unwrap_or(0)];
                points.split_whitespace().count() < 2
            })
            .count();
        assert_eq!(lone_polylines, 0, "{svg}");
        assert!(svg.matches("<circle").count() >= 2, "{svg}");
    }

    /// The x tick labels plotters draws for `n` labels over `range` on an axis `pixels` wide:
    /// each label's left and right edge, in pixels.
    fn label_edges(
        range: &std::ops::Range<f64>,
        pixels: f64,
        n: usize,
        px: f64,
    ) -> Vec<(f64, f64)> {
        let span = range.end - range.start;
        RangedCoordf64::from(range.clone())
            .key_points(n)
            .iter()
            .map(|v| {
                let at = (v - range.start) / span * pixels;
                let half = text_width(tick(v).chars().count(), px) / 2.0;
                (at - half, at + half)
            })
            .collect()
    }

    #[test]
    fn tick_labels_never_touch() {
        let sz = Sizes::for_width(COLUMN_PX);
        let width = |v: &f64| text_width(tick(v).chars().count(), sz.tick);
        let cases = [
            (0.0..50.0, 900.0),
            (-0.00123..0.0456, 400.0),
            (0.0..1.0e7, 500.0),
            (12_345.25..12_346.5, 600.0),
            (-3.75..2.5, 250.0),
            // Labels of ten characters and more, 0.2 apart: the old count made them overlap.
            (12_345_678.0..12_345_679.0, 990.0),
        ];
        let mut fewer = 0;
        for (range, pixels) in cases {
            let n = label_count(&range, pixels, sz.tick * 0.8, width, 10);
            let edges = label_edges(&range, pixels, n, sz.tick);
            for pair in edges.windows(2) {
                assert!(
                    pair[1].0 - pair[0].1 >= sz.tick * 0.8,
                    "{range:?}: {edges:?}"
                );
            }
            // The rule of thumb the count replaced: one label per four label heights.
            let old = ((pixels / (sz.tick * 4.0)) as usize).clamp(2, 10);
            let old_edges = label_edges(&range, pixels, old, sz.tick);
            if old_edges.windows(2).any(|p| p[1].0 < p[0].1) {
                assert!(
                    n < old,
                    "{range:?}: {n} labels, as many as the touching {old}"
                );
                fewer += 1;
            }
        }
        assert!(fewer > 0, "no case where the old count made labels touch");
        assert!(label_count(&(0.0..50.0), 3000.0, 0.0, width, 10) >= 5);
        assert_eq!(label_count(&(1.0..1.0), 500.0, 0.0, width, 10), 1);
    }

    #[test]
    fn the_y_label_area_holds_the_labels_drawn() {
        let sz = Sizes::for_width(COLUMN_PX);
        // Values between 0 and 0.0123: the ends round to "0" and "0.01", the labels drawn are
        // 0.002, 0.004, ... and need more room than the ends suggest.
        let panel = Panel {
            series: vec![Series {
                label: String::new(),
                color: BLACK,
                points: vec![(0.0, 0.0), (1.0, 0.0123)],
                style: Style::Line,
            }],
            ..Panel::default()
        };
        let frame = Frame::of(&panel, &sz, COLUMN_PX, 760);
        let widest = RangedCoordf64::from(frame.y.clone())
            .key_points(frame.y_labels)
            .iter()
            .map(|v| text_width(tick(v).chars().count(), sz.tick))
            .fold(0.0, f64::max);
        assert!(widest > text_width(4, sz.tick), "{frame:?}");
        assert!(
            f64::from(frame.y_area) >= widest + sz.label * 1.6,
            "{frame:?}: labels {widest} px wide"
        );
    }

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
