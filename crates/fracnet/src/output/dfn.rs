//! What `fracnet dfn` writes: a scenario's natural-fracture network (explicit and
//! generated) as CSV, VTK and a PNG map, the drawn lengths of each generated set against
//! the power law it was drawn from, and the realised densities.

use super::plots::{
    register_font, write_chart, Axes, Chart, Corner, Line, PlotError, Series, PALETTE,
};
use crate::dfn::{power_law_cdf, realised_density, Abundance, Fracture, Rect};
use crate::scenario::Scenario;
use plotters::prelude::*;
use std::path::Path;

/// The generated fracture behind natural fracture `i` of `s.natural_fractures` (the
/// generated ones follow the explicit ones), `None` for an explicit one.
fn generated(s: &Scenario, i: usize) -> Option<&Fracture> {
    let explicit = s.natural_fractures.len() - s.dfn.len();
    i.checked_sub(explicit).map(|j| &s.dfn[j])
}

/// The set label of natural fracture `i`: "explicit" or the generated set's index.
fn set_label(s: &Scenario, i: usize) -> String {
    generated(s, i).map_or("explicit".into(), |f| f.set.to_string())
}

fn strike_deg(a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = (b[1] - a[1]).atan2(b[0] - a[0]).to_degrees();
    // A segment's strike is defined modulo 180°: report it in (−90, 90].
    if d > 90.0 {
        d - 180.0
    } else if d <= -90.0 {
        d + 180.0
    } else {
        d
    }
}

/// `natural_fractures.csv`: `x1_m, y1_m, x2_m, y2_m, length_m, strike_deg, set` (the
/// inserted segments, clipped to the domain), then `drawn_length_m` for generated ones.
pub fn network_csv(s: &Scenario) -> csv::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "x1_m",
        "y1_m",
        "x2_m",
        "y2_m",
        "length_m",
        "strike_deg",
        "set",
        "drawn_length_m",
    ])?;
    for (i, (a, b, _)) in s.natural_fractures.iter().enumerate() {
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
        let drawn = generated(s, i).map_or(String::new(), |f| format!("{}", f.drawn_length));
        w.write_record([
            format!("{}", a[0]),
            format!("{}", a[1]),
            format!("{}", b[0]),
            format!("{}", b[1]),
            format!("{len}"),
            format!("{}", strike_deg(*a, *b)),
            set_label(s, i),
            drawn,
        ])?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

/// Per generated set: fractures, drawn and inserted length, and the realised density
/// (inserted length per area) in its region and in each zone, with what was asked.
pub fn network_summary(s: &Scenario) -> serde_json::Value {
    let sets: Vec<serde_json::Value> = s
        .dfn_sets
        .iter()
        .enumerate()
        .map(|(k, set)| {
            let of: Vec<Fracture> = s.dfn.iter().filter(|f| f.set == k).cloned().collect();
            let zones: Vec<serde_json::Value> = set
                .zones
                .iter()
                .map(|z| {
                    serde_json::json!({
                        "min": z.rect.min, "max": z.rect.max,
                        "requested_density_m_per_m2": z.density,
                        "realised_density_m_per_m2": realised_density(&of, z.rect),
                    })
                })
                .collect();
            let (count, density) = match set.abundance {
                Abundance::Count(n) => (Some(n), None),
                Abundance::Density(d) => (None, Some(d)),
            };
            serde_json::json!({
                "set": k,
                "fractures": of.len(),
                "requested_count": count,
                "requested_density_m_per_m2": density,
                "drawn_length_m": of.iter().map(|f| f.drawn_length).sum::<f64>(),
                "inserted_length_m": of.iter().map(|f| f.length()).sum::<f64>(),
                "region": { "min": set.region.min, "max": set.region.max },
                "realised_density_m_per_m2": realised_density(&of, set.region),
                "zones": zones,
            })
        })
        .collect();
    let domain = Rect {
        min: [0.0, 0.0],
        max: [s.width, s.height],
    };
    serde_json::json!({
        "scenario": s.name,
        "seed": s.seed,
        "explicit_fractures": s.natural_fractures.len() - s.dfn.len(),
        "generated_fractures": s.dfn.len(),
        "redrawn_candidates": s.dfn_redrawn,
        "domain_density_m_per_m2": realised_density(&s.dfn, domain),
        "sets": sets,
    })
}

/// Width of the length bins of the histogram, m: a tenth of the widest set's range.
fn bin_width(s: &Scenario) -> f64 {
    s.dfn_sets
        .iter()
        .map(|d| (d.max_length - d.min_length) / 10.0)
        .fold(0.0, f64::max)
}

/// The drawn lengths of each generated set (fractures per bin) against what its power law
/// expects per bin (the dissertation's Fig. 38), as a chart.
pub fn length_histogram(s: &Scenario) -> Chart {
    let mut series = Vec::new();
    for (k, set) in s.dfn_sets.iter().enumerate() {
        let lengths: Vec<f64> = s
            .dfn
            .iter()
            .filter(|f| f.set == k)
            .map(|f| f.drawn_length)
            .collect();
        let n = lengths.len() as f64;
        let dl = (set.max_length - set.min_length) / 10.0;
        let bins: Vec<(f64, f64)> = (0..10)
            .map(|b| {
                let lo = set.min_length + b as f64 * dl;
                let hi = lo + dl;
                let count = lengths
                    .iter()
                    .filter(|&&l| l >= lo && (l < hi || (b == 9 && l <= hi)))
                    .count() as f64;
                (lo, count)
            })
            .collect();
        // Steps: each bin drawn flat over its width.
        let steps = |values: &dyn Fn(usize, f64) -> f64| -> Vec<(f64, f64)> {
            bins.iter()
                .enumerate()
                .flat_map(|(b, &(lo, c))| [(lo, values(b, c)), (lo + dl, values(b, c))])
                .collect()
        };
        series.push(Series {
            label: format!("set {k}: {} fractures drawn", lengths.len()),
            points: steps(&|_, c| c),
            line: Line::Computed,
        });
        let (min, max, a) = (set.min_length, set.max_length, set.exponent);
        series.push(Series {
            label: format!("set {k}: power law, a = {a}"),
            points: steps(&|b, _| {
                let lo = min + b as f64 * dl;
                n * (power_law_cdf(min, max, a, lo + dl) - power_law_cdf(min, max, a, lo))
            }),
            line: Line::Reference,
        });
    }
    Chart {
        title: format!("Natural-fracture lengths — {}", s.name),
        x_label: format!(
            "fracture length, m (ten bins per set: {:.2} m for the widest)",
            bin_width(s)
        ),
        y_label: "fractures per bin".into(),
        series,
        legend: Corner::UpperRight,
        axes: Axes::Linear,
    }
}

/// The network over the domain, one colour per set (explicit fractures black), with the
/// wells, the clusters and each set's region and zones outlined.
pub fn write_network_map(path: &Path, s: &Scenario) -> Result<(), PlotError> {
    register_font();
    let name = path.display().to_string();
    let draw = || -> Result<(), String> {
        let err = |e: &dyn std::fmt::Display| e.to_string();
        let width = 900u32;
        let inner = f64::from(width - 70 - 28);
        let height = ((inner * s.height / s.width) as u32 + 44 + 50 + 28).clamp(300, 1400);
        let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let mut ctx = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Natural fractures — {} ({} explicit, {} generated)",
                    s.name,
                    s.natural_fractures.len() - s.dfn.len(),
                    s.dfn.len()
                ),
                ("sans-serif", 18),
            )
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..s.width, 0.0..s.height)
            .map_err(|e| err(&e))?;
        ctx.configure_mesh()
            .x_desc("x, m")
            .y_desc("y, m")
            .disable_mesh()
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| err(&e))?;
        for set in &s.dfn_sets {
            for r in std::iter::once(set.region).chain(set.zones.iter().map(|z| z.rect)) {
                ctx.draw_series(std::iter::once(Rectangle::new(
                    [(r.min[0], r.min[1]), (r.max[0], r.max[1])],
                    RGBColor(200, 200, 200).stroke_width(1),
                )))
                .map_err(|e| err(&e))?;
            }
        }
        let mut labelled = std::collections::BTreeSet::new();
        for (i, (a, b, _)) in s.natural_fractures.iter().enumerate() {
            let (colour, label) = match generated(s, i) {
                None => (BLACK, "explicit".to_string()),
                Some(f) => (PALETTE[f.set % PALETTE.len()], format!("set {}", f.set)),
            };
            let anno = ctx
                .draw_series(std::iter::once(PathElement::new(
                    vec![(a[0], a[1]), (b[0], b[1])],
                    colour.stroke_width(2),
                )))
                .map_err(|e| err(&e))?;
            if labelled.insert(label.clone()) {
                anno.label(label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            }
        }
        for w in &s.wells {
            ctx.draw_series(std::iter::once(PathElement::new(
                w.path.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
                RGBColor(120, 120, 120).stroke_width(1),
            )))
            .map_err(|e| err(&e))?;
        }
        ctx.draw_series(
            s.clusters
                .iter()
                .map(|c| Circle::new((c.at[0], c.at[1]), 4, BLACK.stroke_width(2))),
        )
        .map_err(|e| err(&e))?;
        ctx.configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .draw()
            .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))
    };
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| PlotError::Io(name.clone(), e))?;
    draw().map_err(|e| PlotError::Draw(name, e))
}

/// Writes the network into `dir`: `natural_fractures.csv`, `natural_fractures.vtu`,
/// `natural_fractures.png`, `lengths.png` (when a set is generated) and `dfn.json`.
pub fn write_network(dir: &Path, s: &Scenario) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let write = |file: &str, bytes: &[u8]| {
        super::write_atomic(&dir.join(file), bytes)
            .map_err(|e| format!("{}: {e}", dir.join(file).display()))
    };
    write(
        "natural_fractures.csv",
        &network_csv(s).map_err(|e| e.to_string())?,
    )?;
    let segments: Vec<([f64; 2], [f64; 2])> = s
        .natural_fractures
        .iter()
        .map(|(a, b, _)| (*a, *b))
        .collect();
    let sets: Vec<f64> = (0..segments.len())
        .map(|i| generated(s, i).map_or(-1.0, |f| f.set as f64))
        .collect();
    write(
        "natural_fractures.vtu",
        &super::vtk::segments_vtu(&segments, &sets).map_err(|e| e.to_string())?,
    )?;
    let json = serde_json::to_vec_pretty(&network_summary(s)).map_err(|e| e.to_string())?;
    write("dfn.json", &json)?;
    // The PNGs: drawn to a temporary sibling, then renamed.
    let tmp = dir.join(format!(".natural_fractures.tmp{}.png", std::process::id()));
    write_network_map(&tmp, s).map_err(|e| e.to_string())?;
    std::fs::rename(&tmp, dir.join("natural_fractures.png")).map_err(|e| e.to_string())?;
    if !s.dfn_sets.is_empty() {
        write_chart(&dir.join("lengths.png"), &length_histogram(s), (860, 540))
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}
