//! PNG maps of the model in plan (or section) view: the fracture network coloured by fluid
//! pressure, by opening (grey below the effective width) or by failure mode, and the rock's
//! far-field-plus-induced stresses σxx and σyy per triangle with the network drawn over them.
//!
//! Every map has axes in metres, a title with the simulated time, and a colour bar with its
//! unit (or, for the failure mode, a legend of the modes).

use super::plots::{register_font, PlotError};
use crate::mechanics::FailureMode;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One broken interface as drawn: end points (m), failure mode, fluid pressure if the
/// interface is in the flow network (Pa), mean opening (m).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapSegment {
    pub a: [f64; 2],
    pub b: [f64; 2],
    pub mode: FailureMode,
    pub pressure_pa: Option<f64>,
    pub opening_m: f64,
}

/// One triangle as drawn: corners (m) and its stresses σxx, σyy (Pa, compression positive,
/// the scenario's convention).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapTriangle {
    pub corners: [[f64; 2]; 3],
    pub sxx_pa: f64,
    pub syy_pa: f64,
}

/// Everything the maps show at one time (kept beside the maps as `map_data.json`, from
/// which `fracnet plot` redraws them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapData {
    /// Domain size [width, height], m (the domain is [0, width] × [0, height]).
    pub domain: [f64; 2],
    pub segments: Vec<MapSegment>,
    pub triangles: Vec<MapTriangle>,
    /// Natural fractures and bedding planes as given (m), drawn thin under the network.
    #[serde(default)]
    pub weaknesses: Vec<([f64; 2], [f64; 2])>,
    /// Well paths (polylines, m) and cluster points (m).
    pub wells: Vec<Vec<[f64; 2]>>,
    pub clusters: Vec<[f64; 2]>,
    /// The far-field stresses σxx, σyy (Pa, compression positive): the stress maps' colour
    /// scales are centred on them, so blue is less and red more compressed than far away.
    pub far_field_pa: [f64; 2],
    /// Openings below this are drawn grey on the width map, m.
    pub effective_width_m: f64,
    /// Scenario name and simulated time, for the titles.
    pub name: String,
    pub time_s: f64,
}

/// The maps `[output] maps` may name, with their file names.
pub const MAPS: [(&str, &str); 5] = [
    ("pressure", "pressure.png"),
    ("width", "width.png"),
    ("failure_mode", "failure_mode.png"),
    ("stress_xx", "stress_xx.png"),
    ("stress_yy", "stress_yy.png"),
];

const PLOT_WIDTH: u32 = 860;
const BAR_WIDTH: u32 = 150;
const GREY: RGBColor = RGBColor(175, 175, 175);
const TENSILE: RGBColor = RGBColor(220, 50, 32);
const SHEAR: RGBColor = RGBColor(0, 90, 181);
const INITIAL: RGBColor = RGBColor(30, 30, 30);

/// Writes the named maps into `dir` (each atomically: drawn to a temporary sibling, then
/// renamed). Unknown names are skipped (the scenario validates them).
pub fn write_maps(dir: &Path, names: &[String], data: &MapData) -> Result<(), PlotError> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|e| PlotError::Io(dir.display().to_string(), e))?;
    // The maps are independent images: drawn side by side on the pool, while the
    // stepping waits for them.
    use rayon::prelude::*;
    MAPS.par_iter()
        .filter(|(name, _)| names.iter().any(|n| n == name))
        .try_for_each(|(name, file)| {
            let path = dir.join(file);
            let tmp = dir.join(format!(".{name}.tmp{}.png", std::process::id()));
            draw_map(&tmp, name, data)
                .map_err(|e| PlotError::Draw(path.display().to_string(), e))?;
            std::fs::rename(&tmp, &path).map_err(|e| PlotError::Io(path.display().to_string(), e))
        })
}

/// Puts the PNG images `inputs` side by side, `columns` to a row, into one PNG at `out`
/// (atomically), each scaled to the width of the first; a missing image leaves its cell
/// blank. Each map carries its own title (the case's name), axes and colour bar.
pub fn montage(inputs: &[std::path::PathBuf], columns: usize, out: &Path) -> Result<(), PlotError> {
    let io = |e: std::io::Error| PlotError::Io(out.display().to_string(), e);
    let draw = |m: String| PlotError::Draw(out.display().to_string(), m);
    let images: Vec<Option<image::RgbImage>> = inputs
        .iter()
        .map(|p| image::open(p).ok().map(|i| i.to_rgb8()))
        .collect();
    let Some(first) = images.iter().flatten().next() else {
        return Err(draw("none of the maps to put side by side exists".into()));
    };
    let cell_w = first.width();
    let scaled: Vec<Option<image::RgbImage>> = images
        .iter()
        .map(|i| {
            i.as_ref().map(|i| {
                let h = (f64::from(i.height()) * f64::from(cell_w) / f64::from(i.width())) as u32;
                image::imageops::resize(i, cell_w, h.max(1), image::imageops::FilterType::Triangle)
            })
        })
        .collect();
    let columns = columns.clamp(1, inputs.len().max(1));
    let rows = inputs.len().div_ceil(columns);
    let row_h: Vec<u32> = (0..rows)
        .map(|r| {
            scaled[r * columns..((r + 1) * columns).min(scaled.len())]
                .iter()
                .flatten()
                .map(|i| i.height())
                .max()
                .unwrap_or(1)
        })
        .collect();
    let mut canvas = image::RgbImage::from_pixel(
        cell_w * columns as u32,
        row_h.iter().sum::<u32>().max(1),
        image::Rgb([255, 255, 255]),
    );
    let mut y = 0;
    for (r, h) in row_h.iter().enumerate() {
        for c in 0..columns {
            if let Some(Some(img)) = scaled.get(r * columns + c) {
                image::imageops::overlay(
                    &mut canvas,
                    img,
                    i64::from(c as u32 * cell_w),
                    i64::from(y),
                );
            }
        }
        y += h;
    }
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io)?;
    let tmp = dir.join(format!(".montage.tmp{}.png", std::process::id()));
    canvas
        .save_with_format(&tmp, image::ImageFormat::Png)
        .map_err(|e| draw(e.to_string()))?;
    std::fs::rename(&tmp, out).map_err(io)
}

/// A continuous colour scale: value range, unit label, and how a value maps to a colour.
struct Scale {
    lo: f64,
    hi: f64,
    label: String,
    color: fn(f64) -> RGBColor,
}

impl Scale {
    fn new(values: impl Iterator<Item = f64>, label: &str, color: fn(f64) -> RGBColor) -> Self {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if hi - lo < 1e-9 * hi.abs().max(1.0) {
            (lo, hi) = (lo - 0.5, hi + 0.5);
        }
        Self {
            lo,
            hi,
            label: label.into(),
            color,
        }
    }

    fn of(&self, v: f64) -> RGBColor {
        (self.color)(((v - self.lo) / (self.hi - self.lo)).clamp(0.0, 1.0))
    }
}

fn viridis(h: f64) -> RGBColor {
    ViridisRGB::get_color(h)
}

/// Blue (low) – white – red (high).
fn diverging(h: f64) -> RGBColor {
    let mix = |a: (f64, f64, f64), b: (f64, f64, f64), t: f64| {
        RGBColor(
            (a.0 + (b.0 - a.0) * t) as u8,
            (a.1 + (b.1 - a.1) * t) as u8,
            (a.2 + (b.2 - a.2) * t) as u8,
        )
    };
    let (blue, white, red) = (
        (33.0, 102.0, 172.0),
        (247.0, 247.0, 247.0),
        (178.0, 24.0, 43.0),
    );
    if h < 0.5 {
        mix(blue, white, 2.0 * h)
    } else {
        mix(white, red, 2.0 * h - 1.0)
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// The region a map shows, ([x0, x1], [y0, y1]) in m: the whole domain for the stress maps;
/// for the network maps the fractured region and the clusters with a margin of half their
/// extent (at least a tenth of the domain's larger side) on every side, within the domain.
fn window(name: &str, d: &MapData) -> ([f64; 2], [f64; 2]) {
    let [w, h] = d.domain;
    if name.starts_with("stress") {
        return ([0.0, w], [0.0, h]);
    }
    let pts = d
        .segments
        .iter()
        .flat_map(|s| [s.a, s.b])
        .chain(d.clusters.iter().copied());
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in pts {
        for i in 0..2 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    if !lo[0].is_finite() {
        return ([0.0, w], [0.0, h]);
    }
    let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]);
    let margin = (0.5 * extent).max(0.1 * w.max(h));
    let clip = |a: f64, b: f64, size: f64| [(a - margin).max(0.0), (b + margin).min(size)];
    (clip(lo[0], hi[0], w), clip(lo[1], hi[1], h))
}

fn draw_map(path: &Path, name: &str, d: &MapData) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let ([x0, x1], [y0, y1]) = window(name, d);
    // Plot area in proportion to the window: 860 px wide less the label areas.
    let inner = f64::from(PLOT_WIDTH - 70 - 28);
    let height = ((inner * (y1 - y0) / (x1 - x0)) as u32 + 44 + 50 + 28).clamp(300, 1400);
    let root = BitMapBackend::new(path, (PLOT_WIDTH + BAR_WIDTH, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let (plot, bar) = root.split_horizontally(PLOT_WIDTH);
    let title = |what: &str| format!("{what} — {} at t = {}", d.name, fmt_time(d.time_s));
    let (caption, scale) = match name {
        "pressure" => (
            title("Fluid pressure"),
            Some(Scale::new(
                d.segments
                    .iter()
                    .filter_map(|s| s.pressure_pa.map(|p| p * 1e-6)),
                "pressure, MPa",
                viridis,
            )),
        ),
        "width" => (
            title("Fracture opening"),
            Some(Scale::new(
                d.segments
                    .iter()
                    .map(|s| s.opening_m * 1e3)
                    .filter(|&o| o >= d.effective_width_m * 1e3)
                    .chain(std::iter::once(d.effective_width_m * 1e3)),
                "opening, mm",
                viridis,
            )),
        ),
        "failure_mode" => (title("Failure mode"), None),
        "stress_xx" | "stress_yy" => {
            let xx = name == "stress_xx";
            let far = d.far_field_pa[usize::from(!xx)] * 1e-6;
            let reach = d
                .triangles
                .iter()
                .map(|t| (stress_mpa(name, t) - far).abs())
                .fold(0.0, f64::max);
            (
                title(if xx { "Stress σxx" } else { "Stress σyy" }),
                Some(Scale::new(
                    [far - reach, far + reach].into_iter(),
                    "compression, MPa",
                    diverging,
                )),
            )
        }
        other => return Err(format!("unknown map {other}")),
    };
    let mut ctx = ChartBuilder::on(&plot)
        .caption(&caption, ("sans-serif", 20))
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| err(&e))?;
    ctx.configure_mesh()
        .x_desc("x, m")
        .y_desc("y, m")
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 15))
        .disable_mesh()
        .draw()
        .map_err(|e| err(&e))?;
    // Stress maps: the triangles first, the network over them in black.
    if let (Some(sc), "stress_xx" | "stress_yy") = (&scale, name) {
        ctx.draw_series(d.triangles.iter().map(|t| {
            let v = stress_mpa(name, t);
            Polygon::new(t.corners.map(|c| (c[0], c[1])).to_vec(), sc.of(v).filled())
        }))
        .map_err(|e| err(&e))?;
        // Their outlines in the same colour close the pixel gaps between fills.
        ctx.draw_series(d.triangles.iter().map(|t| {
            let v = stress_mpa(name, t);
            let mut ring = t.corners.map(|c| (c[0], c[1])).to_vec();
            ring.push(ring[0]);
            PathElement::new(ring, sc.of(v).stroke_width(1))
        }))
        .map_err(|e| err(&e))?;
    }
    // Natural fractures and bedding planes (thin, light) under everything else drawn.
    // Clipped to the window: the backend would draw the parts outside along its edges.
    let view = crate::dfn::Rect {
        min: [x0, y0],
        max: [x1, y1],
    };
    ctx.draw_series(
        d.weaknesses
            .iter()
            .filter_map(|(a, b)| view.clip(*a, *b))
            .map(|(a, b)| {
                PathElement::new(
                    vec![(a[0], a[1]), (b[0], b[1])],
                    RGBColor(150, 170, 200).stroke_width(1),
                )
            }),
    )
    .map_err(|e| err(&e))?;
    // Wells (grey) and clusters (black rings) under the network.
    for well in &d.wells {
        ctx.draw_series(std::iter::once(PathElement::new(
            well.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
            RGBColor(150, 150, 150).stroke_width(1),
        )))
        .map_err(|e| err(&e))?;
    }
    let segment_color = |s: &MapSegment| -> RGBColor {
        match (name, &scale) {
            ("pressure", Some(sc)) => s.pressure_pa.map_or(GREY, |p| sc.of(p * 1e-6)),
            ("width", Some(sc)) if s.opening_m >= d.effective_width_m => sc.of(s.opening_m * 1e3),
            ("width", _) => GREY,
            ("failure_mode", _) => match s.mode {
                FailureMode::Tensile => TENSILE,
                FailureMode::Shear => SHEAR,
                FailureMode::Initial => INITIAL,
            },
            _ => BLACK,
        }
    };
    ctx.draw_series(d.segments.iter().map(|s| {
        PathElement::new(
            vec![(s.a[0], s.a[1]), (s.b[0], s.b[1])],
            segment_color(s).stroke_width(2),
        )
    }))
    .map_err(|e| err(&e))?;
    ctx.draw_series(
        d.clusters
            .iter()
            .map(|c| Circle::new((c[0], c[1]), 5, BLACK.stroke_width(2))),
    )
    .map_err(|e| err(&e))?;
    match &scale {
        Some(sc) => color_bar(&bar, sc, name == "width", d.effective_width_m * 1e3)?,
        None => mode_legend(&bar)?,
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// The stress a stress map shows for triangle `t`, MPa (compression positive).
fn stress_mpa(name: &str, t: &MapTriangle) -> f64 {
    if name == "stress_xx" {
        t.sxx_pa * 1e-6
    } else {
        t.syy_pa * 1e-6
    }
}

fn fmt_time(t: f64) -> String {
    if t >= 100.0 {
        format!("{t:.0} s")
    } else if t >= 1.0 {
        format!("{t:.2} s")
    } else {
        format!("{t:.3} s")
    }
}

/// A vertical colour bar with five labelled ticks and the unit on top; `grey_below` adds a
/// grey swatch for values under `threshold` (the width map's ineffective openings).
fn color_bar(area: &Area<'_>, sc: &Scale, grey_below: bool, threshold: f64) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let (_, h) = area.dim_in_pixel();
    let (top, bottom) = (70_i32, h as i32 - 70);
    let (x0, x1) = (12_i32, 36_i32);
    let font = ("sans-serif", 14).into_font();
    area.draw(&Text::new(sc.label.clone(), (6, top - 30), font.clone()))
        .map_err(|e| err(&e))?;
    let n = (bottom - top).max(1);
    for i in 0..n {
        let v = sc.hi - (sc.hi - sc.lo) * f64::from(i) / f64::from(n);
        area.draw(&Rectangle::new(
            [(x0, top + i), (x1, top + i + 1)],
            sc.of(v).filled(),
        ))
        .map_err(|e| err(&e))?;
    }
    area.draw(&Rectangle::new(
        [(x0, top), (x1, bottom)],
        BLACK.stroke_width(1),
    ))
    .map_err(|e| err(&e))?;
    for k in 0..=4 {
        let v = sc.hi - (sc.hi - sc.lo) * f64::from(k) / 4.0;
        let y = top + (f64::from(bottom - top) * f64::from(k) / 4.0) as i32;
        area.draw(&PathElement::new(vec![(x1, y), (x1 + 5, y)], BLACK))
            .map_err(|e| err(&e))?;
        area.draw(&Text::new(
            tick(v, sc.hi - sc.lo),
            (x1 + 8, y - 7),
            font.clone(),
        ))
        .map_err(|e| err(&e))?;
    }
    if grey_below {
        let y = bottom + 20;
        area.draw(&Rectangle::new([(x0, y), (x1, y + 14)], GREY.filled()))
            .map_err(|e| err(&e))?;
        area.draw(&Text::new(
            format!("< {}", tick(threshold, threshold)),
            (x1 + 8, y),
            font,
        ))
        .map_err(|e| err(&e))?;
    }
    Ok(())
}

fn tick(v: f64, range: f64) -> String {
    let digits = if range >= 10.0 {
        1
    } else if range >= 0.1 {
        2
    } else {
        4
    };
    format!("{v:.digits$}")
}

/// The failure-mode legend: tensile, shear, initial flaw.
fn mode_legend(area: &Area<'_>) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let font = ("sans-serif", 14).into_font();
    for (i, (label, color)) in [
        ("tensile", TENSILE),
        ("shear", SHEAR),
        ("initial flaw", INITIAL),
    ]
    .into_iter()
    .enumerate()
    {
        let y = 70 + 26 * i as i32;
        area.draw(&PathElement::new(
            vec![(10, y + 7), (36, y + 7)],
            color.stroke_width(3),
        ))
        .map_err(|e| err(&e))?;
        area.draw(&Text::new(label, (42, y), font.clone()))
            .map_err(|e| err(&e))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> MapData {
        MapData {
            domain: [20.0, 10.0],
            segments: vec![
                MapSegment {
                    a: [10.0, 3.0],
                    b: [10.0, 5.0],
                    mode: FailureMode::Tensile,
                    pressure_pa: Some(5e6),
                    opening_m: 1e-3,
                },
                MapSegment {
                    a: [10.0, 5.0],
                    b: [11.0, 7.0],
                    mode: FailureMode::Shear,
                    pressure_pa: None,
                    opening_m: 1e-5,
                },
            ],
            weaknesses: vec![([2.0, 2.0], [8.0, 6.0])],
            triangles: vec![MapTriangle {
                corners: [[0.0, 0.0], [20.0, 0.0], [0.0, 10.0]],
                sxx_pa: 3e6,
                syy_pa: 4e6,
            }],
            wells: vec![vec![[0.0, 5.0], [20.0, 5.0]]],
            clusters: vec![[10.0, 5.0]],
            far_field_pa: [3e6, 4e6],
            effective_width_m: 3e-4,
            name: "test".into(),
            time_s: 1.5,
        }
    }

    #[test]
    fn every_map_is_written_as_png_without_temporaries() {
        let tmp = crate::scratch("fracnet-maps-");
        let dir = tmp.path();
        let names: Vec<String> = MAPS.iter().map(|m| m.0.to_string()).collect();
        write_maps(dir, &names, &sample()).unwrap();
        let mut files: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        files.sort();
        let mut expected: Vec<String> = MAPS.iter().map(|m| m.1.to_string()).collect();
        expected.sort();
        assert_eq!(files, expected);
        for f in &files {
            let bytes = std::fs::read(dir.join(f)).unwrap();
            assert_eq!(&bytes[1..4], b"PNG", "{f}");
        }
    }

    #[test]
    fn network_maps_frame_the_fractures_and_stress_maps_the_domain() {
        let d = sample();
        assert_eq!(window("stress_xx", &d), ([0.0, 20.0], [0.0, 10.0]));
        // Fractures span x 10–11, y 3–7 (extent 4): margin max(2, 0.1·20) = 2.
        assert_eq!(window("pressure", &d), ([8.0, 13.0], [1.0, 9.0]));
    }

    #[test]
    fn scales_clamp_and_survive_a_single_value() {
        let s = Scale::new([2.0, 2.0].into_iter(), "x", viridis);
        assert!(s.hi > s.lo);
        let s = Scale::new([0.0, 10.0].into_iter(), "x", viridis);
        assert_eq!(s.of(-5.0), viridis(0.0));
        assert_eq!(s.of(50.0), viridis(1.0));
        assert_eq!(diverging(0.5), RGBColor(247, 247, 247));
    }
}
