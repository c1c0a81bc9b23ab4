//! PNG charts: a run's histories (half-length, wellbore width, wellbore pressure and net
//! pressure against time, optionally beside analytical reference curves; the log–log
//! Nolte–Smith plot of net pressure) and the pressure and width along each cluster's main
//! fracture.
//!
//! Text is drawn with the DejaVu Sans font carried in `assets/` (no system font lookup), so
//! the charts render the same on every machine.

use crate::driver::{opening_modulus, Record};
use crate::output::tables::ProfileRow;
use crate::scenario::Scenario;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::prelude::*;
use std::path::Path;

/// The vendored font's bytes (licence beside it in `assets/`).
const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

static FONT_REGISTERED: std::sync::Once = std::sync::Once::new();

pub(crate) fn register_font() {
    FONT_REGISTERED.call_once(|| {
        // The bytes are a valid TrueType font (the unit test draws with it); were they
        // not, the text would be missing from the charts, nothing else.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Why a chart could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("drawing {0}: {1}")]
    Draw(String, String),
    #[error("writing {0}: {1}")]
    Io(String, std::io::Error),
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Line {
    /// The computed result: solid, thick.
    Computed,
    /// A reference solution: thinner, dashed.
    Reference,
}

/// One named line of a chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub line: Line,
}

/// Where a chart's legend sits (the corner its curves leave free).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    UpperLeft,
    UpperRight,
    LowerRight,
}

/// Linear axes (the y axis from zero, or fitted to the data) or logarithmic ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Axes {
    #[default]
    Linear,
    /// Linear, the y axis spanning the data only (pressures far from zero).
    LinearTight,
    LogLog,
}

/// A line chart: title, axis labels with their units, and the series.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub legend: Corner,
    pub axes: Axes,
}

/// The line colours, in order (shared with the natural-fracture map's sets).
pub(crate) const PALETTE: [RGBColor; 5] = [
    RGBColor(0, 90, 181),
    RGBColor(220, 50, 32),
    RGBColor(0, 140, 70),
    RGBColor(120, 60, 160),
    RGBColor(200, 130, 0),
];

/// Writes `chart` as a PNG of `size` pixels to `path` atomically (drawn to a temporary
/// sibling, then renamed).
pub fn write_chart(path: &Path, chart: &Chart, size: (u32, u32)) -> Result<(), PlotError> {
    write_png(path, |tmp| draw(tmp, chart, size))
}

/// Draws a PNG with `draw` into a temporary sibling of `path`, then renames it into place.
fn write_png(path: &Path, draw: impl FnOnce(&Path) -> Result<(), String>) -> Result<(), PlotError> {
    register_font();
    let name = path.display().to_string();
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| PlotError::Io(name.clone(), e))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}.png",
        path.file_stem()
            .map(|s| s.to_string_lossy())
            .unwrap_or_default(),
        std::process::id()
    ));
    draw(&tmp).map_err(|e| PlotError::Draw(name.clone(), e))?;
    std::fs::rename(&tmp, path).map_err(|e| PlotError::Io(name, e))
}

/// Font size of a title that fits `width` pixels (about 0.55 em per character), at most 22.
fn title_size(width: u32, title: &str) -> f64 {
    let chars = title.chars().count().max(1) as f64;
    (f64::from(width.saturating_sub(24)) / (0.55 * chars)).min(22.0)
}

/// Whether a point can be drawn on the chart's axes (finite; positive on log axes).
fn drawable(axes: Axes, p: &(f64, f64)) -> bool {
    p.0.is_finite() && p.1.is_finite() && (axes != Axes::LogLog || (p.0 > 0.0 && p.1 > 0.0))
}

fn bounds(chart: &Chart) -> ((f64, f64), (f64, f64)) {
    let pts = chart
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|p| drawable(chart.axes, p));
    if chart.axes == Axes::LogLog {
        // Whole decades on the axes around the data.
        let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        let decades = |a: f64, b: f64| {
            if !a.is_finite() || b <= 0.0 {
                return (1.0, 10.0);
            }
            let lo = 10f64.powf(a.log10().floor());
            let hi = 10f64.powf(b.log10().ceil());
            (lo, if hi > lo { hi } else { 10.0 * lo })
        };
        return (decades(x0, x1), decades(y0, y1));
    }
    let (mut x0, mut x1, mut y0, mut y1) = if chart.axes == Axes::LinearTight {
        (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        )
    } else {
        (f64::INFINITY, f64::NEG_INFINITY, 0.0f64, 0.0f64)
    };
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if !y0.is_finite() {
        (y0, y1) = (0.0, 1.0);
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let pad = 0.05 * (y1 - y0);
    if chart.axes == Axes::LinearTight {
        y0 -= pad;
    }
    ((x0, x1), (y0, y1 + pad))
}

fn draw(path: &Path, chart: &Chart, size: (u32, u32)) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let full = BitMapBackend::new(path, size).into_drawing_area();
    full.fill(&WHITE).map_err(|e| err(&e))?;
    // The title on its own row, then the y quantity and unit on the next, above the axis.
    // A long title is set smaller to fit the width.
    let root = full
        .titled(
            &chart.title,
            ("sans-serif", title_size(size.0, &chart.title)),
        )
        .map_err(|e| err(&e))?;
    let ((x0, x1), (y0, y1)) = bounds(chart);
    let mut builder = ChartBuilder::on(&root);
    builder
        .margin(14)
        .margin_top(26)
        .x_label_area_size(44)
        .y_label_area_size(70);
    match chart.axes {
        Axes::Linear | Axes::LinearTight => {
            let ctx = builder
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| err(&e))?;
            draw_series(ctx, chart)?;
        }
        Axes::LogLog => {
            let ctx = builder
                .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
                .map_err(|e| err(&e))?;
            draw_series(ctx, chart)?;
        }
    }
    // The y quantity and unit, written along the top of the axis (the font backend draws
    // no rotated text).
    root.draw(&Text::new(
        chart.y_label.clone(),
        (10, 4),
        ("sans-serif", 15).into_font(),
    ))
    .map_err(|e| err(&e))?;
    full.present().map_err(|e| err(&e))?;
    Ok(())
}

/// `v` to `digits` significant digits, without trailing zeros (12345.6 → 12346,
/// 431.6915 → 431.7, 0.0012346 → 0.001235).
pub fn significant(v: f64, digits: usize) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let magnitude = v.abs().log10().floor() as i64;
    let decimals = (digits as i64 - 1 - magnitude).max(0) as usize;
    let text = format!("{v:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

/// A bar chart: one horizontal bar per (label, value), the labels on the left and each
/// value written at the end of its bar, so that many long case names stay legible.
#[derive(Debug, Clone, PartialEq)]
pub struct Bars {
    pub title: String,
    /// The quantity and its unit, written over the value axis.
    pub y_label: String,
    pub bars: Vec<(String, f64)>,
}

/// Writes `bars` as a PNG to `path`, atomically: `size` pixels, taller when there are
/// more bars than fit (26 px per bar).
pub fn write_bars(path: &Path, bars: &Bars, size: (u32, u32)) -> Result<(), PlotError> {
    let height = size.1.max(110 + 26 * bars.bars.len() as u32);
    write_png(path, |tmp| draw_bars(tmp, bars, (size.0, height)))
}

fn draw_bars(path: &Path, bars: &Bars, size: (u32, u32)) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let full = BitMapBackend::new(path, size).into_drawing_area();
    full.fill(&WHITE).map_err(|e| err(&e))?;
    let root = full
        .titled(&bars.title, ("sans-serif", title_size(size.0, &bars.title)))
        .map_err(|e| err(&e))?;
    let n = bars.bars.len().max(1);
    let finite = || bars.bars.iter().map(|b| b.1).filter(|v| v.is_finite());
    let hi = finite().fold(0.0f64, f64::max);
    let lo = finite().fold(0.0f64, f64::min);
    // Room on the right for the value written after the longest bar.
    let pad = 0.18 * (hi - lo).max(f64::MIN_POSITIVE);
    let (x0, x1) = if hi == lo {
        (lo - 1.0, hi + 1.0)
    } else {
        (lo - if lo < 0.0 { pad } else { 0.0 }, hi + pad)
    };
    let longest = bars
        .bars
        .iter()
        .map(|b| b.0.chars().count())
        .max()
        .unwrap_or(1) as u32;
    let label_area = (7 * longest + 16).clamp(60, size.0 * 45 / 100);
    let mut ctx = ChartBuilder::on(&root)
        .margin(14)
        .margin_top(30)
        .x_label_area_size(30)
        .y_label_area_size(label_area)
        .build_cartesian_2d(x0..x1, 0.0..n as f64)
        .map_err(|e| err(&e))?;
    ctx.configure_mesh()
        .disable_y_mesh()
        .disable_y_axis()
        .label_style(("sans-serif", 14))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| err(&e))?;
    let zero = 0.0f64.clamp(x0, x1);
    for (i, (label, v)) in bars.bars.iter().enumerate() {
        // The first bar at the top.
        let y = (n - 1 - i) as f64;
        let color = PALETTE[i % PALETTE.len()];
        if v.is_finite() {
            ctx.draw_series(std::iter::once(Rectangle::new(
                [(zero, y + 0.15), (*v, y + 0.85)],
                color.filled(),
            )))
            .map_err(|e| err(&e))?;
        }
        let shown = if v.is_finite() {
            significant(*v, 4)
        } else {
            "no value".into()
        };
        let end = if v.is_finite() { v.max(zero) } else { zero };
        // backend_coord is in the whole image's pixels, so these go on `full`.
        let (px, py) = ctx.backend_coord(&(end, y + 0.5));
        full.draw(&Text::new(
            shown,
            (px + 4, py - 7),
            ("sans-serif", 13).into_font(),
        ))
        .map_err(|e| err(&e))?;
        let (_, ly) = ctx.backend_coord(&(x0, y + 0.5));
        full.draw(&Text::new(
            label.clone(),
            (14, ly - 7),
            ("sans-serif", 13).into_font(),
        ))
        .map_err(|e| err(&e))?;
    }
    root.draw(&Text::new(
        bars.y_label.clone(),
        (10, 4),
        ("sans-serif", 15).into_font(),
    ))
    .map_err(|e| err(&e))?;
    full.present().map_err(|e| err(&e))?;
    Ok(())
}

/// The grid, the series and the legend of `chart` in a built coordinate system.
fn draw_series<'a, DB, X, Y>(
    mut ctx: ChartContext<'a, DB, Cartesian2d<X, Y>>,
    chart: &Chart,
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let err = |e: &dyn std::fmt::Display| e.to_string();
    ctx.configure_mesh()
        .x_desc(&chart.x_label)
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| err(&e))?;
    for (i, s) in chart.series.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|p| drawable(chart.axes, p))
            .collect();
        let anno = match s.line {
            Line::Computed => ctx
                .draw_series(LineSeries::new(pts, color.stroke_width(3)))
                .map_err(|e| err(&e))?,
            Line::Reference => ctx
                .draw_series(DashedLineSeries::new(pts, 9, 6, color.stroke_width(2)))
                .map_err(|e| err(&e))?,
        };
        let width = if s.line == Line::Computed { 3 } else { 2 };
        anno.label(&s.label).legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(width))
        });
    }
    ctx.configure_series_labels()
        .position(match chart.legend {
            Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
            Corner::UpperRight => SeriesLabelPosition::UpperRight,
            Corner::LowerRight => SeriesLabelPosition::LowerRight,
        })
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .draw()
        .map_err(|e| err(&e))?;
    Ok(())
}

/// One history chart: its file, title, y label, legend corner, display scale of the SI
/// value, and the value in a record.
struct History {
    file: &'static str,
    title: &'static str,
    y_label: &'static str,
    legend: Corner,
    scale: f64,
    of: fn(&Record) -> f64,
}

/// The history charts, in the order the references give their three quantities.
const HISTORIES: [History; 3] = [
    History {
        file: "half_length.png",
        title: "Fracture half-length",
        y_label: "half-length, m",
        legend: Corner::UpperLeft,
        scale: 1.0,
        of: |r| r.half_length_m,
    },
    History {
        file: "wellbore_width.png",
        title: "Wellbore fracture width",
        y_label: "width, mm",
        legend: Corner::LowerRight,
        scale: 1e3,
        of: |r| r.wellbore_width_m,
    },
    History {
        file: "net_pressure.png",
        title: "Wellbore net pressure",
        y_label: "net pressure, MPa",
        legend: Corner::UpperRight,
        scale: 1e-6,
        of: |r| r.net_pressure_pa,
    },
];

/// A reference solution's (t, [half-length, wellbore width, net pressure]) in SI units.
type Curve = Vec<(f64, [f64; 3])>;

/// The three history charts of a run (file name, chart): half-length, wellbore width and
/// wellbore net pressure (over the smallest far-field compression) against time, with the
/// scenario's `[output] compare` references for the first schedule step (its rate shared
/// equally by its clusters, each a two-winged fracture of height = the thickness).
pub fn history_charts(s: &Scenario, records: &[Record]) -> Vec<(&'static str, Chart)> {
    let mut refs: Vec<(&str, Curve)> = Vec::new();
    if let Some(step) = s.schedule.first() {
        let n = step.clusters.len().max(1) as f64;
        let at = |f: &dyn Fn(f64) -> (f64, f64, f64)| {
            (1..=200)
                .map(|i| {
                    let t = step.duration * i as f64 / 200.0;
                    let (l, w, p) = f(t);
                    (t, [l, w, p])
                })
                .collect()
        };
        let e_prime = opening_modulus(s);
        if s.compare.iter().any(|c| c == "pkn") {
            let pkn = crate::reference::Pkn {
                e_prime,
                viscosity: s.viscosity,
                wing_rate: step.rate / (2.0 * n),
                height: s.thickness,
            };
            refs.push(("PKN, Nordgren (exact)", at(&|t| pkn.nordgren(t))));
            refs.push(("PKN, 0.524 / 3.04 / 1.52", at(&|t| pkn.perkins_kern(t))));
        }
        if s.compare.iter().any(|c| c == "kgd") {
            let kgd = crate::reference::Kgd {
                e_prime,
                viscosity: s.viscosity,
                rate: step.rate / (n * s.thickness),
                toughness: s.fracture_toughness.unwrap_or(0.0),
            };
            refs.push(("KGD, M-vertex", at(&|t| kgd.viscosity_vertex(t))));
            if kgd.toughness > 0.0 {
                refs.push(("KGD, K-vertex", at(&|t| kgd.toughness_vertex(t))));
            }
        }
    }
    let end = records.last().map_or(0.0, |r| r.time_s);
    let title = |what: &str| format!("{what} — {}, t = 0–{end:.1} s", s.name);
    let mut charts: Vec<(&'static str, Chart)> = HISTORIES
        .iter()
        .enumerate()
        .map(|(k, h)| {
            let scale = h.scale;
            let mut series = vec![computed(records, |r| (h.of)(r) * scale)];
            series.extend(refs.iter().map(|(label, values)| Series {
                label: label.to_string(),
                points: values.iter().map(|(t, v)| (*t, v[k] * scale)).collect(),
                line: Line::Reference,
            }));
            let chart = Chart {
                title: title(h.title),
                x_label: "time, s".into(),
                y_label: h.y_label.into(),
                series,
                legend: h.legend,
                axes: Axes::Linear,
            };
            (h.file, chart)
        })
        .collect();
    let closure = crate::driver::smallest_compression(s) * 1e-6;
    charts.push((
        "wellbore_pressure.png",
        Chart {
            title: title("Wellbore pressure"),
            x_label: "time, s".into(),
            y_label: "wellbore pressure, MPa".into(),
            series: well_pressure_series(records, s)
                .into_iter()
                .chain([Series {
                    label: "smallest far-field compression (closure)".into(),
                    points: vec![(0.0, closure), (end, closure)],
                    line: Line::Reference,
                }])
                .chain(bedding_marks(records, closure))
                .collect(),
            legend: Corner::LowerRight,
            axes: Axes::LinearTight,
        },
    ));
    charts.push(("nolte_smith.png", nolte_smith(records, &title)));
    charts
}

/// The times that divide a laminated run into the three stages of its pressure history
/// (the dissertation's Fig. 50): the network first meets a bedding plane; after the last
/// step that broke rock, if bedding planes break later, propagation runs along bedding
/// planes only. Each is a vertical line from the closure stress to the highest pressure,
/// MPa.
fn bedding_marks(records: &[Record], closure: f64) -> Vec<Series> {
    let top = records
        .iter()
        .map(|r| r.wellbore_pressure_pa * 1e-6)
        .fold(closure, f64::max);
    let mark = |t: f64, what: &str| Series {
        label: format!("{what} ({t:.1} s)"),
        points: vec![(t, closure), (t, top)],
        line: Line::Reference,
    };
    let mut out = Vec::new();
    if let Some(r) = records.iter().find(|r| r.meets_bedding) {
        out.push(mark(r.time_s, "network meets a bedding plane"));
    }
    let last_rock = records.iter().rposition(|r| r.new_matrix_breaks > 0);
    if let Some(i) = last_rock {
        if records[i + 1..].iter().any(|r| r.new_bedding_breaks > 0) {
            out.push(mark(records[i].time_s, "then along bedding planes only"));
        }
    }
    out
}

/// The wellbore pressure, MPa: one computed line, or with several wells one per well
/// (named after it) when the records carry each well's pressure.
fn well_pressure_series(records: &[Record], s: &Scenario) -> Vec<Series> {
    let n = s.wells.len();
    if n < 2 || records.iter().any(|r| r.well_pressures_pa.len() != n) {
        return vec![computed(records, |r| r.wellbore_pressure_pa * 1e-6)];
    }
    s.wells
        .iter()
        .enumerate()
        .map(|(i, w)| Series {
            label: format!("{} (fracnet)", w.name),
            ..computed(records, |r| r.well_pressures_pa[i] * 1e-6)
        })
        .collect()
}

/// The run's values of one quantity against time, as the computed series.
fn computed(records: &[Record], value: impl Fn(&Record) -> f64) -> Series {
    Series {
        label: "fracnet".into(),
        points: records.iter().map(|r| (r.time_s, value(r))).collect(),
        line: Line::Computed,
    }
}

/// Slopes of log(net pressure) against log(time) that the Nolte–Smith plot is read by,
/// with what each indicates.
const NOLTE_SMITH_SLOPES: [(f64, &str); 4] = [
    (0.25, "slope 1/4: confined height (PKN)"),
    (0.0, "slope 0: height growth or fissure opening"),
    (-1.0 / 3.0, "slope −1/3: unconfined (KGD, viscous)"),
    (1.0, "slope 1: tip screen-out"),
];

/// Net pressure against time on log–log axes (the plot engineers read treatments by),
/// with the slopes of `NOLTE_SMITH_SLOPES` drawn over the last decade of the run through
/// its last point of positive net pressure.
fn nolte_smith(records: &[Record], title: &dyn Fn(&str) -> String) -> Chart {
    let mut series = vec![computed(records, |r| r.net_pressure_pa * 1e-6)];
    let last = records
        .iter()
        .rev()
        .find(|r| r.time_s > 0.0 && r.net_pressure_pa > 0.0);
    if let Some(r) = last {
        let (t1, p1) = (r.time_s, r.net_pressure_pa * 1e-6);
        let t0 = 0.1 * t1;
        series.extend(NOLTE_SMITH_SLOPES.iter().map(|&(m, label)| Series {
            label: label.into(),
            points: vec![(t0, p1 * 0.1f64.powf(m)), (t1, p1)],
            line: Line::Reference,
        }));
    }
    Chart {
        title: title("Nolte–Smith plot"),
        x_label: "time, s (log)".into(),
        y_label: "wellbore net pressure, MPa (log)".into(),
        series,
        legend: Corner::LowerRight,
        axes: Axes::LogLog,
    }
}

/// The pressure and width along each cluster's main fracture (`profile.csv`'s rows:
/// cluster, s, x, y, pressure, width) at time `time_s`, one line per cluster:
/// `profile_pressure.png` and `profile_width.png`.
pub fn profile_charts(
    s: &Scenario,
    rows: &[ProfileRow],
    time_s: f64,
) -> Vec<(&'static str, Chart)> {
    let mut clusters: Vec<&str> = Vec::new();
    for r in rows {
        if !clusters.contains(&r.0.as_str()) {
            clusters.push(&r.0);
        }
    }
    let along = |value: fn(&ProfileRow) -> f64| -> Vec<Series> {
        clusters
            .iter()
            .map(|c| Series {
                label: format!("cluster {c}"),
                points: rows
                    .iter()
                    .filter(|r| r.0 == *c)
                    .map(|r| (r.1, value(r)))
                    .collect(),
                line: Line::Computed,
            })
            .collect()
    };
    let title = |what: &str| format!("{what} — {}, t = {time_s:.1} s", s.name);
    let x_label = "arc length S along the main fracture from its cluster, m";
    vec![
        (
            "profile_pressure.png",
            Chart {
                title: title("Fluid pressure along the main fractures"),
                x_label: x_label.into(),
                y_label: "fluid pressure, MPa".into(),
                series: along(|r| r.4 * 1e-6),
                legend: Corner::LowerRight,
                axes: Axes::LinearTight,
            },
        ),
        (
            "profile_width.png",
            Chart {
                title: title("Width along the main fractures"),
                x_label: x_label.into(),
                y_label: "width, mm".into(),
                series: along(|r| r.5 * 1e3),
                legend: Corner::UpperRight,
                axes: Axes::Linear,
            },
        ),
    ]
}

/// Writes the history charts of a run and, given `profile.csv`'s rows, its profile charts
/// into `dir` (800 × 520 px each); returns how many.
pub fn write_histories(
    dir: &Path,
    s: &Scenario,
    records: &[Record],
    profile: &[ProfileRow],
) -> Result<usize, PlotError> {
    let time = records.last().map_or(0.0, |r| r.time_s);
    let charts: Vec<_> = history_charts(s, records)
        .into_iter()
        .chain(profile_charts(s, profile, time))
        .collect();
    // Independent images, drawn side by side on the pool.
    use rayon::prelude::*;
    charts
        .par_iter()
        .try_for_each(|(file, chart)| write_chart(&dir.join(file), chart, (800, 520)))?;
    Ok(charts.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bar_values_keep_four_significant_digits() {
        assert_eq!(significant(431.6915, 4), "431.7");
        assert_eq!(significant(12345.6, 4), "12346");
        assert_eq!(significant(0.0012346, 4), "0.001235");
        assert_eq!(significant(-2.5, 4), "-2.5");
        assert_eq!(significant(3.0, 4), "3");
        assert_eq!(significant(0.0, 4), "0");
    }

    #[test]
    fn a_chart_is_written_as_png_atomically() {
        let tmp = crate::scratch("fracnet-plot-");
        let dir = tmp.path();
        let path = dir.join("h.png");
        let chart = Chart {
            title: "test".into(),
            x_label: "time, s".into(),
            y_label: "length, m".into(),
            series: vec![
                Series {
                    label: "computed".into(),
                    points: (0..20).map(|i| (i as f64, (i as f64).sqrt())).collect(),
                    line: Line::Computed,
                },
                Series {
                    label: "reference".into(),
                    points: vec![(0.0, 0.0), (19.0, 4.0), (20.0, f64::NAN)],
                    line: Line::Reference,
                },
            ],
            legend: Corner::LowerRight,
            axes: Axes::Linear,
        };
        write_chart(&path, &chart, (640, 420)).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert_eq!(
            std::fs::read_dir(dir).unwrap().count(),
            1,
            "no temporary left"
        );
    }

    /// The three stages of a laminated run's pressure history: the network meets a
    /// bedding plane at the first record that says so; "along bedding planes only" starts
    /// at the last record that broke rock, when bedding planes break after it; without
    /// bedding breaks after the last rock break there is no second mark.
    #[test]
    fn bedding_marks_divide_the_three_stages() {
        let rec = |t: f64, m: usize, b: usize, meets: bool| Record {
            time_s: t,
            wellbore_pressure_pa: 45e6 + t,
            new_matrix_breaks: m,
            new_bedding_breaks: b,
            meets_bedding: meets,
            ..Record::default()
        };
        let records = [
            rec(1.0, 2, 0, false),
            rec(2.0, 1, 0, true),
            rec(3.0, 1, 1, true),
            rec(4.0, 0, 2, true),
            rec(5.0, 0, 0, true),
        ];
        let marks = bedding_marks(&records, 40.0);
        let times: Vec<f64> = marks.iter().map(|m| m.points[0].0).collect();
        assert_eq!(times, vec![2.0, 3.0]);
        assert!(marks
            .iter()
            .all(|m| m.points[0].1 == 40.0 && m.points[1].1 > 45.0));
        assert_eq!(bedding_marks(&records[..3], 40.0).len(), 1);
        assert!(bedding_marks(&records[..1], 40.0).is_empty());
    }
}
