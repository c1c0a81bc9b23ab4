//! Generated natural-fracture networks (`[[dfn_sets]]`): straight fractures with
//! power-law lengths, uniform strikes and uniform centres, by count or by density
//! (fracture length per area), optionally denser or sparser in sub-regions (clustering).
//!
//! Lengths follow the truncated power law n(l) ∝ l^(−a) between `min` and `max`, the shape
//! of both the dissertation's eq. 5.1 (Gong & Rossen's scaled Pareto, which needs a > 1 to
//! be normalisable without an upper cut-off) and eq. 5.3 (Wu & Olson's frequency form,
//! any a > 0 once truncated). They are drawn by inverting the truncated CDF
//! F(l) = (l^(1−a) − min^(1−a)) / (max^(1−a) − min^(1−a)) (F = ln(l/min) / ln(max/min) at
//! a = 1). Every draw comes from one ChaCha8 stream seeded by the scenario seed and the set
//! index, so a scenario always gives the same network.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

type Point = [f64; 2];

/// Which equation of the dissertation the length law is written after: both are the
/// truncated power law n(l) ∝ l^(−a); the Pareto form (eq. 5.1) requires a > 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum LengthForm {
    Pareto,
    Frequency,
}

/// A rectangle of the domain, m.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Rect {
    pub min: Point,
    pub max: Point,
}

impl Rect {
    pub fn area(&self) -> f64 {
        (self.max[0] - self.min[0]) * (self.max[1] - self.min[1])
    }

    pub fn contains(&self, p: Point) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }

    /// The part of segment a–b inside the rectangle (Liang–Barsky), if any.
    pub fn clip(&self, a: Point, b: Point) -> Option<(Point, Point)> {
        let d = [b[0] - a[0], b[1] - a[1]];
        let (mut t0, mut t1) = (0.0f64, 1.0f64);
        for k in 0..2 {
            for (p, q) in [(-d[k], a[k] - self.min[k]), (d[k], self.max[k] - a[k])] {
                if p == 0.0 {
                    if q < 0.0 {
                        return None;
                    }
                } else {
                    let r = q / p;
                    if p < 0.0 {
                        t0 = t0.max(r);
                    } else {
                        t1 = t1.min(r);
                    }
                }
            }
        }
        // Clamped so that round-off never leaves an end outside the rectangle.
        let at = |t: f64| {
            [
                (a[0] + t * d[0]).clamp(self.min[0], self.max[0]),
                (a[1] + t * d[1]).clamp(self.min[1], self.max[1]),
            ]
        };
        (t1 > t0).then(|| (at(t0), at(t1)))
    }
}

/// How many fractures a zone receives.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub enum Abundance {
    /// This many fractures, centres uniform in the zone.
    Count(usize),
    /// Fractures until their drawn lengths sum to density × area, m/m².
    Density(f64),
}

/// A zone of a set with its own density (clustering, the dissertation's Table 10).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct DensityZone {
    pub rect: Rect,
    /// Fracture length per area inside the zone, m/m².
    pub density: f64,
}

/// One generated set, in SI units (m, degrees).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DfnSet {
    pub abundance: Abundance,
    /// Strike range, degrees counter-clockwise from +x, min ≤ max.
    pub strike: [f64; 2],
    pub min_length: f64,
    pub max_length: f64,
    pub exponent: f64,
    pub form: LengthForm,
    /// Where the centres fall (default: the whole domain).
    pub region: Rect,
    /// Sub-regions with their own density; `Abundance::Density` then applies to the rest of
    /// the region.
    pub zones: Vec<DensityZone>,
}

/// A generated fracture: the segment inserted into the mesh (clipped to the domain) and
/// what was drawn.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Fracture {
    pub from: Point,
    pub to: Point,
    /// Strike drawn, degrees.
    pub strike: f64,
    /// Length drawn (before clipping), m.
    pub drawn_length: f64,
    pub set: usize,
}

impl Fracture {
    /// Length of the inserted (clipped) segment, m.
    pub fn length(&self) -> f64 {
        ((self.to[0] - self.from[0]).powi(2) + (self.to[1] - self.from[1]).powi(2)).sqrt()
    }
}

/// What the generator did beyond the fractures it kept.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DfnStats {
    /// Candidates redrawn because they would have come closer than `clearance` to another
    /// segment without crossing it, or put two mesh vertices (ends, crossings) closer
    /// than that on a segment or the boundary (the mesh cannot honour either without
    /// slivers or tiny edges).
    pub redrawn: usize,
}

/// A length from the truncated power law by inversion of its CDF at u ∈ [0, 1).
pub fn power_law_length(min: f64, max: f64, exponent: f64, u: f64) -> f64 {
    if (exponent - 1.0).abs() < 1e-12 {
        min * (max / min).powf(u)
    } else {
        let e = 1.0 - exponent;
        let (lo, hi) = (min.powf(e), max.powf(e));
        (lo + u * (hi - lo)).powf(1.0 / e)
    }
}

/// The truncated power law's CDF at length l.
pub fn power_law_cdf(min: f64, max: f64, exponent: f64, l: f64) -> f64 {
    if l <= min {
        return 0.0;
    }
    if l >= max {
        return 1.0;
    }
    if (exponent - 1.0).abs() < 1e-12 {
        (l / min).ln() / (max / min).ln()
    } else {
        let e = 1.0 - exponent;
        (l.powf(e) - min.powf(e)) / (max.powf(e) - min.powf(e))
    }
}

/// The smallest distance between segments a and b when they do not cross (∞ when they
/// cross or touch).
#[cfg(test)]
fn clearance_between(a: (Point, Point), b: (Point, Point)) -> f64 {
    use crate::mesh::geometry::{intersect, Meeting};
    if !matches!(intersect(a.0, a.1, b.0, b.1, 1e-9), Meeting::None) {
        return f64::INFINITY;
    }
    end_gap(a, b)
}

/// The smallest distance from an end of either segment to the other segment: their gap
/// when they do not meet.
fn end_gap(a: (Point, Point), b: (Point, Point)) -> f64 {
    use crate::mesh::geometry::point_segment_distance;
    [
        point_segment_distance(a.0, b.0, b.1),
        point_segment_distance(a.1, b.0, b.1),
        point_segment_distance(b.0, a.0, a.1),
        point_segment_distance(b.1, a.0, a.1),
    ]
    .into_iter()
    .fold(f64::INFINITY, f64::min)
}

/// The point at parameter t of segment seg.
fn at(seg: (Point, Point), t: f64) -> Point {
    [
        seg.0[0] + t * (seg.1[0] - seg.0[0]),
        seg.0[1] + t * (seg.1[1] - seg.0[1]),
    ]
}

/// The network placed so far, with the points the mesh will make vertices of on each
/// segment (its ends and its crossings) and on the domain boundary.
struct Placed {
    segments: Vec<(Point, Point)>,
    marks: Vec<Vec<Point>>,
    boundary: Vec<Point>,
    domain: Rect,
}

impl Placed {
    fn new(domain: Rect, existing: &[(Point, Point)]) -> Self {
        let mut p = Placed {
            segments: Vec::new(),
            marks: Vec::new(),
            boundary: vec![
                domain.min,
                [domain.max[0], domain.min[1]],
                domain.max,
                [domain.min[0], domain.max[1]],
            ],
            domain,
        };
        for &seg in existing {
            let crossings = p.crossings(seg);
            p.add(seg, crossings);
        }
        p
    }

    fn on_boundary(&self, q: Point) -> bool {
        let tol = 1e-9
            * (self.domain.max[0] - self.domain.min[0])
                .max(self.domain.max[1] - self.domain.min[1]);
        (q[0] - self.domain.min[0]).abs() <= tol
            || (q[0] - self.domain.max[0]).abs() <= tol
            || (q[1] - self.domain.min[1]).abs() <= tol
            || (q[1] - self.domain.max[1]).abs() <= tol
    }

    /// Where `seg` crosses or touches the placed segments: (segment, point).
    fn crossings(&self, seg: (Point, Point)) -> Vec<(usize, Point)> {
        use crate::mesh::geometry::{intersect, Meeting};
        self.segments
            .iter()
            .enumerate()
            .filter_map(|(i, o)| match intersect(seg.0, seg.1, o.0, o.1, 1e-9) {
                Meeting::Point { t, .. } => Some((i, at(seg, t))),
                _ => None,
            })
            .collect()
    }

    /// The crossings of `seg` when it keeps `clearance` from everything placed: from the
    /// segments it does not cross, and between any two vertices the mesh would have on a
    /// segment or on the boundary (so no edge shorter than the clearance). `None` when
    /// it does not (overlapping segments included).
    fn fits(&self, seg: (Point, Point), clearance: f64) -> Option<Vec<(usize, Point)>> {
        use crate::mesh::geometry::{intersect, Meeting};
        let dist = |a: Point, b: Point| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
        let mut crossings = Vec::new();
        for (i, o) in self.segments.iter().enumerate() {
            match intersect(seg.0, seg.1, o.0, o.1, 1e-9) {
                Meeting::Overlap => return None,
                Meeting::Point { t, .. } => crossings.push((i, at(seg, t))),
                Meeting::None if end_gap(seg, *o) < clearance => return None,
                Meeting::None => {}
            }
        }
        let mut own = vec![seg.0, seg.1];
        for &(i, x) in &crossings {
            if self.marks[i].iter().any(|&m| dist(m, x) < clearance)
                || own.iter().any(|&m| dist(m, x) < clearance)
            {
                return None;
            }
            own.push(x);
        }
        for end in [seg.0, seg.1] {
            if self.on_boundary(end) && self.boundary.iter().any(|&m| dist(m, end) < clearance) {
                return None;
            }
        }
        Some(crossings)
    }

    fn add(&mut self, seg: (Point, Point), crossings: Vec<(usize, Point)>) {
        let mut own = vec![seg.0, seg.1];
        for (i, x) in crossings {
            self.marks[i].push(x);
            own.push(x);
        }
        for end in [seg.0, seg.1] {
            if self.on_boundary(end) {
                self.boundary.push(end);
            }
        }
        self.segments.push(seg);
        self.marks.push(own);
    }
}

/// Most candidates drawn per fracture kept before the set is given up as too dense.
pub const MAX_DRAWS_PER_FRACTURE: usize = 50;

/// Why a set could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DfnError {
    #[error(
        "set {set}: {kept} fractures placed, then {MAX_DRAWS_PER_FRACTURE} candidates in a row would have come closer than {clearance} m to another segment, a crossing or an end; lower the density or the element size"
    )]
    TooDense {
        set: usize,
        kept: usize,
        clearance: f64,
    },
}

/// Generates the sets over `domain` with `seed`. `existing` are the segments already in
/// the model (explicit natural fractures, bedding planes, flaws): no fracture may pass
/// closer than `clearance` to any segment without crossing it. Centres fall in the zone
/// drawn; segments are clipped to the domain.
pub fn generate(
    sets: &[DfnSet],
    domain: Rect,
    existing: &[(Point, Point)],
    clearance: f64,
    seed: u64,
) -> Result<(Vec<Fracture>, DfnStats), DfnError> {
    let mut out: Vec<Fracture> = Vec::new();
    let mut placed = Placed::new(domain, existing);
    let mut stats = DfnStats::default();
    for (k, set) in sets.iter().enumerate() {
        let mut rng =
            ChaCha8Rng::seed_from_u64(seed ^ (0x9E37_79B9_7F4A_7C15u64.wrapping_mul(k as u64 + 1)));
        // The zones of the set: its sub-regions, then the rest of its region.
        let mut zones: Vec<(Rect, Abundance, bool)> = set
            .zones
            .iter()
            .map(|z| (z.rect, Abundance::Density(z.density), false))
            .collect();
        zones.push((set.region, set.abundance, true));
        for (rect, abundance, rest) in zones {
            let inside_other = |p: Point| rest && set.zones.iter().any(|z| z.rect.contains(p));
            // Density over the rest of the region: its area without the sub-regions.
            let area = if rest {
                rect.area()
                    - set
                        .zones
                        .iter()
                        .filter_map(|z| intersection(z.rect, rect))
                        .map(|r| r.area())
                        .sum::<f64>()
            } else {
                rect.area()
            };
            let (mut count, mut length) = (0usize, 0.0f64);
            let done = |count: usize, length: f64| match abundance {
                Abundance::Count(n) => count >= n,
                Abundance::Density(d) => length >= d * area,
            };
            let mut misses = 0;
            while !done(count, length) {
                let l =
                    power_law_length(set.min_length, set.max_length, set.exponent, rng.random());
                let strike = set.strike[0] + (set.strike[1] - set.strike[0]) * rng.random::<f64>();
                let c = [
                    rect.min[0] + (rect.max[0] - rect.min[0]) * rng.random::<f64>(),
                    rect.min[1] + (rect.max[1] - rect.min[1]) * rng.random::<f64>(),
                ];
                if inside_other(c) {
                    continue;
                }
                let (s, co) = strike.to_radians().sin_cos();
                let a = [c[0] - 0.5 * l * co, c[1] - 0.5 * l * s];
                let b = [c[0] + 0.5 * l * co, c[1] + 0.5 * l * s];
                let clipped = domain.clip(a, b).filter(|(p, q)| {
                    ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt() > clearance
                });
                let ok = clipped.and_then(|seg| placed.fits(seg, clearance).map(|x| (seg, x)));
                match ok {
                    Some(((p, q), crossings)) => {
                        placed.add((p, q), crossings);
                        out.push(Fracture {
                            from: p,
                            to: q,
                            strike,
                            drawn_length: l,
                            set: k,
                        });
                        count += 1;
                        length += l;
                        misses = 0;
                    }
                    None => {
                        stats.redrawn += 1;
                        misses += 1;
                        if misses >= MAX_DRAWS_PER_FRACTURE {
                            return Err(DfnError::TooDense {
                                set: k,
                                kept: out.iter().filter(|f| f.set == k).count(),
                                clearance,
                            });
                        }
                    }
                }
            }
        }
    }
    Ok((out, stats))
}

/// The overlap of two rectangles, if any.
pub fn intersection(a: Rect, b: Rect) -> Option<Rect> {
    let min = [a.min[0].max(b.min[0]), a.min[1].max(b.min[1])];
    let max = [a.max[0].min(b.max[0]), a.max[1].min(b.max[1])];
    (max[0] > min[0] && max[1] > min[1]).then_some(Rect { min, max })
}

/// Fracture length per area inside `rect` (the segments clipped to it), m/m².
pub fn realised_density(fractures: &[Fracture], rect: Rect) -> f64 {
    let length: f64 = fractures
        .iter()
        .filter_map(|f| rect.clip(f.from, f.to))
        .map(|(p, q)| ((q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2)).sqrt())
        .sum();
    length / rect.area()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(abundance: Abundance, exponent: f64) -> DfnSet {
        DfnSet {
            abundance,
            strike: [40.0, 60.0],
            min_length: 8.0,
            max_length: 36.0,
            exponent,
            form: LengthForm::Frequency,
            region: Rect {
                min: [0.0, 0.0],
                max: [200.0, 300.0],
            },
            zones: vec![],
        }
    }

    /// Kolmogorov's limiting distribution: P(√n D > x) = 2 Σ (−1)^(k−1) e^(−2k²x²).
    fn ks_p_value(d: f64, n: usize) -> f64 {
        let x = (n as f64).sqrt() * d;
        let s: f64 = (1..=100)
            .map(|k| {
                let k = k as f64;
                2.0 * (-1f64).powf(k - 1.0) * (-2.0 * k * k * x * x).exp()
            })
            .sum();
        s.clamp(0.0, 1.0)
    }

    /// The drawn lengths follow the truncated power law: the Kolmogorov–Smirnov distance
    /// of 2000 seeded draws against the CDF has p > 0.05 for a = 1.2, 2 and 3 (the
    /// dissertation's Fig. 38 exponents); and the test has power: the a = 3 sample against
    /// the a = 1.2 law gives p < 1e-6.
    #[test]
    fn lengths_pass_kolmogorov_smirnov_against_the_power_law() {
        let domain = Rect {
            min: [0.0, 0.0],
            max: [200.0, 300.0],
        };
        let ks = |lengths: &mut Vec<f64>, a: f64| {
            lengths.sort_by(f64::total_cmp);
            let n = lengths.len();
            let d = lengths
                .iter()
                .enumerate()
                .map(|(i, &l)| {
                    let f = power_law_cdf(8.0, 36.0, a, l);
                    (f - i as f64 / n as f64)
                        .abs()
                        .max((f - (i + 1) as f64 / n as f64).abs())
                })
                .fold(0.0, f64::max);
            ks_p_value(d, n)
        };
        let mut samples = Vec::new();
        for a in [1.2, 2.0, 3.0] {
            let (fr, _) = generate(&[set(Abundance::Count(2000), a)], domain, &[], 0.0, 7).unwrap();
            let mut l: Vec<f64> = fr.iter().map(|f| f.drawn_length).collect();
            assert!(l.iter().all(|&x| (8.0..=36.0).contains(&x)));
            let p = ks(&mut l, a);
            assert!(p > 0.05, "a = {a}: KS p = {p:.3e}");
            samples.push(l);
        }
        let p = ks(&mut samples[2], 1.2);
        assert!(
            p < 1e-6,
            "a = 3 sample against the a = 1.2 law: p = {p:.3e}"
        );
    }

    /// Strikes stay in their range; a density set reaches its density (the drawn lengths
    /// sum to density × area, the realised one is lower only by what clipping at the domain
    /// edge cuts off); a clustered set is denser inside its zone (Table 10: 0.105 against
    /// 0.0375 m/m²); the same seed gives the same network.
    #[test]
    fn strikes_densities_and_clustering() {
        let domain = Rect {
            min: [0.0, 0.0],
            max: [200.0, 300.0],
        };
        let (fr, _) = generate(&[set(Abundance::Density(0.06), 2.0)], domain, &[], 0.5, 3).unwrap();
        assert!(fr.iter().all(|f| (40.0..=60.0).contains(&f.strike)));
        let drawn: f64 = fr.iter().map(|f| f.drawn_length).sum();
        assert!(drawn >= 0.06 * domain.area() && drawn <= 0.06 * domain.area() + 36.0);
        let realised = realised_density(&fr, domain);
        assert!((0.054..=0.0601).contains(&realised), "realised {realised}");
        let zone = Rect {
            min: [50.0, 100.0],
            max: [150.0, 200.0],
        };
        let clustered = DfnSet {
            zones: vec![DensityZone {
                rect: zone,
                density: 0.105,
            }],
            ..set(Abundance::Density(0.0375), 2.0)
        };
        let (fc, _) = generate(std::slice::from_ref(&clustered), domain, &[], 0.5, 3).unwrap();
        let inside = realised_density(&fc, zone);
        assert!(inside > 0.08, "zone density {inside}");
        let again = generate(&[clustered], domain, &[], 0.5, 3).unwrap().0;
        assert_eq!(fc, again);
    }

    /// No fracture runs closer than the clearance to another without crossing it, and a
    /// set too dense for its clearance is refused rather than looping.
    #[test]
    fn clearance_is_kept_and_impossible_sets_refused() {
        let domain = Rect {
            min: [0.0, 0.0],
            max: [100.0, 100.0],
        };
        let (fr, stats) = generate(&[set(Abundance::Count(80), 2.0)], domain, &[], 1.0, 5).unwrap();
        for (i, a) in fr.iter().enumerate() {
            for b in &fr[i + 1..] {
                assert!(clearance_between((a.from, a.to), (b.from, b.to)) >= 1.0);
            }
        }
        assert!(
            stats.redrawn > 0,
            "the clearance never acted: the test checks nothing"
        );
        let dense = DfnSet {
            strike: [0.0, 0.0],
            ..set(Abundance::Density(5.0), 2.0)
        };
        assert!(matches!(
            generate(&[dense], domain, &[], 1.0, 5),
            Err(DfnError::TooDense { .. })
        ));
    }
}
