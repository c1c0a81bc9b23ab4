//! The FDEM mesh: a constrained Delaunay triangulation of the rectangular domain
//! [0, W] × [0, H] with every natural fracture and bedding plane inserted as constraint
//! edges, and the explicit list of interfaces (interior edges) between triangles.
//!
//! Points are a seeded Poisson-disk sample of the spacing field h(x) (global element size,
//! finer in refine zones, growing away from them at `SIZE_GROWTH` m per m), constraint
//! segments and the boundary are discretised at the same spacing, and spade's Delaunay
//! refinement then enforces the minimum angle (25° by default). Near constraint crossings
//! and small constraint angles that minimum cannot be reached; `MeshStats` reports the
//! achieved minimum both over all triangles and away from crossings.
//!
//! In FDEM neighbouring triangles do not share nodes: triangle t owns nodes 3t, 3t+1, 3t+2
//! (its vertices in counter-clockwise order). An interface is an interior edge P–Q with its
//! two triangles a, b and its two nodal groups: (node of a at P, node of b at P) and the
//! same at Q (Fig. 14 of the dissertation).

pub mod geometry;
pub mod sampling;

use geometry::{intersect, lerp, norm, point_segment_distance, sub, Meeting, Point};
use rstar::primitives::{GeomWithData, Line};
use rstar::{PointDistance, RTree};
use serde::{Deserialize, Serialize};
use spade::{
    AngleLimit, ConstrainedDelaunayTriangulation, Point2, RefinementParameters, Triangulation,
};

/// Growth of the element size away from a refine zone, m per m (a gentle grading keeps
/// the Delaunay refinement from adding points).
pub const SIZE_GROWTH: f64 = 0.25;
/// Poisson-disk exclusion radius as a fraction of the target edge length; chosen so the
/// mean Delaunay edge length matches the requested element size (checked by a test).
pub const RADIUS_FRACTION: f64 = 0.72;
/// Memory a run takes per triangle, bytes: measured peak resident memory of
/// `scenarios/regional_nf.toml` (101 035 triangles, 1.59 GB: 15.7 kB per triangle, the
/// sparse factor of the bonded mesh most of it), rounded up. A large fracture network
/// adds its dense slot matrix on top (8 (2m)² bytes for m broken springs).
pub const BYTES_PER_TRIANGLE: f64 = 16e3;

/// This machine's memory, bytes (`MemTotal` of /proc/meminfo; 24 GiB where that cannot be
/// read).
pub fn machine_memory() -> f64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("MemTotal:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(24.0 * 1024f64.powi(3), |kb| kb * 1024.0)
}

/// Largest mesh accepted, triangles: what fits in 80 % of this machine's memory at
/// `BYTES_PER_TRIANGLE`.
pub fn max_triangles() -> usize {
    (0.8 * machine_memory() / BYTES_PER_TRIANGLE) as usize
}

/// What an interface is made of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InterfaceTag {
    /// Intact rock between two matrix triangles.
    Matrix,
    /// A piece of natural fracture number `id` (index of the input segment set).
    NaturalFracture(u32),
    /// A piece of bedding plane number `id`.
    BeddingPlane(u32),
}

/// A pre-existing weakness to lie on element edges.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConstraintSegment {
    pub from: Point,
    pub to: Point,
    pub tag: InterfaceTag,
}

/// A circular zone meshed finer than the rest.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RefineZone {
    /// Centre, m.
    pub center: Point,
    /// Radius inside which `element_size` applies, m.
    pub radius: f64,
    /// Target edge length inside the zone, m.
    pub element_size: f64,
}

/// Everything the mesher needs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshSpec {
    /// Domain extent along x, m.
    pub width: f64,
    /// Domain extent along y, m.
    pub height: f64,
    /// Target edge length, m.
    pub element_size: f64,
    pub refine: Vec<RefineZone>,
    pub constraints: Vec<ConstraintSegment>,
    /// Points that must be mesh vertices (perforation clusters), m; one within 5 % of the
    /// local element size of a constraint is moved onto it.
    pub points: Vec<Point>,
    /// Seed of the point sampling.
    pub seed: u64,
    /// Minimum angle the refinement enforces, degrees.
    pub min_angle_deg: f64,
}

impl MeshSpec {
    /// A plain rectangle with uniform element size.
    pub fn rectangle(width: f64, height: f64, element_size: f64, seed: u64) -> Self {
        Self {
            width,
            height,
            element_size,
            refine: Vec::new(),
            constraints: Vec::new(),
            points: Vec::new(),
            seed,
            min_angle_deg: 25.0,
        }
    }

    /// Target edge length at `p`, m.
    pub fn size_at(&self, p: Point) -> f64 {
        self.refine.iter().fold(self.element_size, |h, z| {
            let d = (norm(sub(p, z.center)) - z.radius).max(0.0);
            h.min(z.element_size + SIZE_GROWTH * d)
        })
    }

    /// Estimated number of triangles, from the spacing field on a coarse grid.
    pub fn estimated_triangles(&self) -> f64 {
        let n = 64;
        let (dx, dy) = (self.width / n as f64, self.height / n as f64);
        let mut total = 0.0;
        for i in 0..n {
            for j in 0..n {
                let p = [(i as f64 + 0.5) * dx, (j as f64 + 0.5) * dy];
                let h = self.size_at(p);
                total += dx * dy / (0.433 * h * h);
            }
        }
        total
    }
}

/// Why a mesh could not be made; each names the offending input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("domain: {0}")]
    BadDomain(String),
    #[error("constraint segment {index} has zero length (from {from:?} to {to:?})")]
    ZeroLength {
        index: usize,
        from: Point,
        to: Point,
    },
    #[error("constraint segment {index} has a point {point:?} outside the domain [0, {width}] × [0, {height}]")]
    OutsideDomain {
        index: usize,
        point: Point,
        width: f64,
        height: f64,
    },
    #[error("constraint segments {a} and {b} overlap along a common line: merge them into one")]
    Overlapping { a: usize, b: usize },
    #[error("constraint segments {a} and {b} are nearly coincident ({distance:.3e} m apart, below {limit:.3e} m): merge or separate them")]
    NearlyCoincident {
        a: usize,
        b: usize,
        distance: f64,
        limit: f64,
    },
    #[error("point {index} at {point:?} lies outside the domain")]
    PointOutside { index: usize, point: Point },
    #[error(
        "the mesh would have about {estimate:.0} triangles and need about {:.1} GB, more than the limit of {limit} triangles ({:.1} GB, 80 % of this machine's memory at {:.0} kB per triangle): raise element_size or shrink the refine zones",
        estimate * BYTES_PER_TRIANGLE / 1e9,
        *limit as f64 * BYTES_PER_TRIANGLE / 1e9,
        BYTES_PER_TRIANGLE / 1e3
    )]
    TooLarge { estimate: f64, limit: usize },
    #[error("triangulation failed: {0}")]
    Triangulation(String),
}

/// An interior edge between triangles `triangles[0]` (a) and `triangles[1]` (b).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interface {
    pub triangles: [u32; 2],
    /// Geometric vertices P and Q of the edge.
    pub vertices: [u32; 2],
    /// Nodal groups: `nodes[k] = [node of a, node of b]` at vertex k (P, then Q).
    pub nodes: [[u32; 2]; 2],
    /// Edge length, m.
    pub length: f64,
    /// Unit normal pointing from triangle a into triangle b.
    pub normal: Point,
    pub tag: InterfaceTag,
}

/// An edge on the outer boundary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoundaryEdge {
    pub triangle: u32,
    /// The triangle's nodes at the two ends.
    pub nodes: [u32; 2],
    pub length: f64,
    /// Outward unit normal.
    pub normal: Point,
}

/// Quality and size figures of a mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshStats {
    pub triangles: usize,
    pub vertices: usize,
    pub nodes: usize,
    pub interfaces: usize,
    pub boundary_edges: usize,
    /// Smallest angle over all triangles, degrees.
    pub min_angle_deg: f64,
    /// Smallest angle over triangles farther than two element sizes from any constraint
    /// crossing or constraint–boundary meeting, degrees.
    pub min_angle_away_from_crossings_deg: f64,
    pub mean_edge_length_m: f64,
    pub min_edge_length_m: f64,
    pub max_edge_length_m: f64,
    /// Whether the Delaunay refinement reached its angle target everywhere it could.
    pub refinement_complete: bool,
}

/// The triangulated domain with its interfaces.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Mesh {
    pub width: f64,
    pub height: f64,
    /// Geometric vertices, m.
    pub vertices: Vec<Point>,
    /// Vertex indices of each triangle, counter-clockwise.
    pub triangles: Vec<[u32; 3]>,
    pub interfaces: Vec<Interface>,
    pub boundary: Vec<BoundaryEdge>,
    /// Points where constraints cross one another or meet the boundary, m.
    pub crossings: Vec<Point>,
    pub stats: MeshStats,
}

impl Mesh {
    /// Position of FDEM node `n` (owned by triangle n / 3) in the undeformed mesh, m.
    pub fn node_position(&self, n: usize) -> Point {
        self.vertices[self.triangles[n / 3][n % 3] as usize]
    }

    /// Number of FDEM nodes (three per triangle).
    pub fn node_count(&self) -> usize {
        3 * self.triangles.len()
    }

    /// Vertex index of the FDEM node of triangle `t` nearest to `p`.
    pub fn nearest_vertex(&self, p: Point) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (i, v) in self.vertices.iter().enumerate() {
            let d = norm(sub(*v, p));
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    /// Builds the mesh of `spec`.
    pub fn build(spec: &MeshSpec) -> Result<Mesh, MeshError> {
        validate_domain(spec)?;
        let estimate = spec.estimated_triangles();
        let limit = max_triangles();
        if estimate.is_nan() || estimate > limit as f64 {
            return Err(MeshError::TooLarge { estimate, limit });
        }
        let pieces = split_constraints(spec)?;
        let (pieces, points) = split_at_points(spec, pieces)?;
        let mut builder = PointSet::default();
        // Corners and boundary, split where constraints touch it.
        let (w, h) = (spec.width, spec.height);
        let corners = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]];
        let mut constraint_edges: Vec<[usize; 2]> = Vec::new();
        let mut piece_lines: Vec<GeomWithData<Line<[f64; 2]>, InterfaceTag>> = Vec::new();
        let tol = 1e-9 * w.max(h);
        for side in 0..4 {
            let (a, b) = (corners[side], corners[(side + 1) % 4]);
            // The side's vertices: its corners and the piece ends on it, those exactly
            // (a point recomputed from its parameter would sit 1e-14 m beside the piece's
            // own end: an edge of zero length).
            let mut ts: Vec<(f64, Point)> = vec![(0.0, a), (1.0, b)];
            for pc in &pieces {
                for p in [pc.from, pc.to] {
                    if point_segment_distance(p, a, b) <= tol {
                        let t = geometry::dot(sub(p, a), sub(b, a))
                            / geometry::dot(sub(b, a), sub(b, a));
                        ts.push((t, p));
                    }
                }
            }
            ts.sort_by(|x, y| x.0.total_cmp(&y.0));
            ts.dedup_by(|x, y| (x.0 - y.0).abs() < 1e-12);
            for k in 0..ts.len() - 1 {
                builder.chain(ts[k].1, ts[k + 1].1, spec, &mut constraint_edges);
            }
        }
        for pc in &pieces {
            builder.chain(pc.from, pc.to, spec, &mut constraint_edges);
            piece_lines.push(GeomWithData::new(Line::new(pc.from, pc.to), pc.tag));
        }
        for p in points {
            builder.vertex(p);
        }
        let fixed_count = builder.points.len();
        let radius = |p: Point| RADIUS_FRACTION * spec.size_at(p);
        let all = sampling::poisson_disk(w, h, &builder.points, &radius, spec.seed);
        debug_assert_eq!(&all[..fixed_count], &builder.points[..]);

        let vertices: Vec<Point2<f64>> = all.iter().map(|p| Point2::new(p[0], p[1])).collect();
        let mut conflict = None;
        let mut cdt = ConstrainedDelaunayTriangulation::<Point2<f64>>::try_bulk_load_cdt(
            vertices,
            constraint_edges,
            |e| conflict = Some(e),
        )
        .map_err(|e| MeshError::Triangulation(format!("{e:?}")))?;
        if let Some(e) = conflict {
            return Err(MeshError::Triangulation(format!(
                "constraint edges cross near {:?}",
                all[e[0]]
            )));
        }
        let max_area = 2.0 * 0.433 * spec.element_size * spec.element_size;
        let refinement = cdt.refine(
            RefinementParameters::<f64>::new()
                .with_angle_limit(AngleLimit::from_deg(spec.min_angle_deg))
                .with_max_allowed_area(max_area)
                .with_max_additional_vertices(all.len() * 2 + 1000),
        );
        let piece_tree = RTree::bulk_load(piece_lines);
        let crossings = crossing_points(spec, &pieces);
        Ok(extract(
            spec,
            &cdt,
            &piece_tree,
            crossings,
            refinement.refinement_complete,
        ))
    }
}

fn validate_domain(spec: &MeshSpec) -> Result<(), MeshError> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if !ok(spec.width) || !ok(spec.height) {
        return Err(MeshError::BadDomain(format!(
            "width and height must be finite and > 0 m (got {} × {})",
            spec.width, spec.height
        )));
    }
    if !ok(spec.element_size) || spec.element_size > 0.5 * spec.width.min(spec.height) {
        return Err(MeshError::BadDomain(format!(
            "element_size must be > 0 and at most half the smaller side ({} m); got {}",
            0.5 * spec.width.min(spec.height),
            spec.element_size
        )));
    }
    for (i, z) in spec.refine.iter().enumerate() {
        if !ok(z.element_size) || !ok(z.radius) || !z.center.iter().all(|c| c.is_finite()) {
            return Err(MeshError::BadDomain(format!(
                "refine zone {i}: radius and element_size must be finite and > 0"
            )));
        }
    }
    if !(spec.min_angle_deg.is_finite() && spec.min_angle_deg > 0.0 && spec.min_angle_deg <= 33.0) {
        return Err(MeshError::BadDomain(format!(
            "min_angle_deg must lie in (0, 33] degrees (Delaunay refinement does not terminate above); got {}",
            spec.min_angle_deg
        )));
    }
    Ok(())
}

/// A constraint piece between crossings, with the index of the segment it came from.
#[derive(Debug, Clone, Copy)]
struct Piece {
    from: Point,
    to: Point,
    tag: InterfaceTag,
}

/// Checks the constraint segments and splits them where they cross.
fn split_constraints(spec: &MeshSpec) -> Result<Vec<Piece>, MeshError> {
    let (w, h) = (spec.width, spec.height);
    let tol = 1e-9 * w.max(h);
    // Ends within round-off of a side are put on it: a piece ending 1e-14 m inside the
    // boundary would otherwise leave a vertex beside the boundary's own (an edge of zero
    // length).
    let snap = |x: f64, side: f64| if (x - side).abs() <= tol { side } else { x };
    let segs: Vec<ConstraintSegment> = spec
        .constraints
        .iter()
        .map(|c| {
            let on = |p: Point| [snap(snap(p[0], 0.0), w), snap(snap(p[1], 0.0), h)];
            ConstraintSegment {
                from: on(c.from),
                to: on(c.to),
                ..*c
            }
        })
        .collect();
    let segs = &segs;
    for (index, s) in segs.iter().enumerate() {
        for p in [s.from, s.to] {
            let inside = p.iter().all(|c| c.is_finite())
                && p[0] >= -tol
                && p[0] <= w + tol
                && p[1] >= -tol
                && p[1] <= h + tol;
            if !inside {
                return Err(MeshError::OutsideDomain {
                    index,
                    point: p,
                    width: w,
                    height: h,
                });
            }
        }
        if norm(sub(s.to, s.from)) <= 1e-6 * spec.element_size {
            return Err(MeshError::ZeroLength {
                index,
                from: s.from,
                to: s.to,
            });
        }
    }
    // Intersection parameters per segment.
    let mut cuts: Vec<Vec<(f64, Point)>> = vec![Vec::new(); segs.len()];
    for i in 0..segs.len() {
        let (a0, a1) = (segs[i].from, segs[i].to);
        for j in i + 1..segs.len() {
            let (b0, b1) = (segs[j].from, segs[j].to);
            match intersect(a0, a1, b0, b1, 1e-9) {
                Meeting::Overlap => return Err(MeshError::Overlapping { a: i, b: j }),
                Meeting::Point { t, u } => {
                    let p = lerp(a0, a1, t);
                    cuts[i].push((t, p));
                    cuts[j].push((u, p));
                }
                Meeting::None => {
                    // Distinct segments closer than a fraction of the local element size
                    // would force slivers: refuse them.
                    let d = [
                        point_segment_distance(a0, b0, b1),
                        point_segment_distance(a1, b0, b1),
                        point_segment_distance(b0, a0, a1),
                        point_segment_distance(b1, a0, a1),
                    ]
                    .into_iter()
                    .fold(f64::INFINITY, f64::min);
                    let limit = 0.05 * spec.size_at(a0).min(spec.size_at(b0));
                    if d < limit {
                        return Err(MeshError::NearlyCoincident {
                            a: i,
                            b: j,
                            distance: d,
                            limit,
                        });
                    }
                }
            }
        }
    }
    let mut pieces = Vec::new();
    for (i, s) in segs.iter().enumerate() {
        let mut c = cuts[i].clone();
        c.push((0.0, s.from));
        c.push((1.0, s.to));
        c.sort_by(|x, y| x.0.total_cmp(&y.0));
        c.dedup_by(|x, y| (x.0 - y.0).abs() * norm(sub(s.to, s.from)) < 1e-9 * spec.element_size);
        for k in 0..c.len() - 1 {
            pieces.push(Piece {
                from: c[k].1,
                to: c[k + 1].1,
                tag: s.tag,
            });
        }
    }
    Ok(pieces)
}

/// The spec's points as mesh vertices, and the constraint pieces split at those on a
/// constraint. A point within `SNAP_FRACTION` of the local element size of a constraint
/// is moved onto it (onto a piece's end when that is as near): otherwise the chain's
/// vertices beside it would make slivers, or, closer still, edges of zero length.
fn split_at_points(
    spec: &MeshSpec,
    mut pieces: Vec<Piece>,
) -> Result<(Vec<Piece>, Vec<Point>), MeshError> {
    let (w, h) = (spec.width, spec.height);
    let mut points = Vec::with_capacity(spec.points.len());
    for (index, &p) in spec.points.iter().enumerate() {
        if !(p[0] > 0.0 && p[0] < w && p[1] > 0.0 && p[1] < h) {
            return Err(MeshError::PointOutside { index, point: p });
        }
        let snap = SNAP_FRACTION * spec.size_at(p);
        let nearest = pieces
            .iter()
            .enumerate()
            .map(|(i, pc)| (point_segment_distance(p, pc.from, pc.to), i))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        let Some((d, i)) = nearest.filter(|(d, _)| *d <= snap) else {
            points.push(p);
            continue;
        };
        let pc = pieces[i];
        let end = [pc.from, pc.to]
            .into_iter()
            .find(|&e| norm(sub(e, p)) <= snap.max(d));
        if let Some(e) = end {
            points.push(e);
            continue;
        }
        let ab = sub(pc.to, pc.from);
        let t = geometry::dot(sub(p, pc.from), ab) / geometry::dot(ab, ab);
        let on = lerp(pc.from, pc.to, t);
        pieces[i].to = on;
        pieces.push(Piece { from: on, ..pc });
        points.push(on);
    }
    Ok((pieces, points))
}

/// Points where two constraints cross or a constraint meets the boundary.
fn crossing_points(spec: &MeshSpec, pieces: &[Piece]) -> Vec<Point> {
    let tol = 1e-9 * spec.width.max(spec.height);
    let mut out: Vec<Point> = Vec::new();
    let mut push = |p: Point| {
        if !out.iter().any(|q| norm(sub(*q, p)) <= tol) {
            out.push(p);
        }
    };
    for (i, a) in pieces.iter().enumerate() {
        for p in [a.from, a.to] {
            let on_boundary =
                p[0] <= tol || p[1] <= tol || p[0] >= spec.width - tol || p[1] >= spec.height - tol;
            let shared = pieces.iter().enumerate().any(|(j, b)| {
                j != i && b.tag != a.tag && point_segment_distance(p, b.from, b.to) <= tol
            });
            if on_boundary || shared {
                push(p);
            }
        }
    }
    out
}

/// How near a constraint, in local element sizes, a point of the spec is moved onto it.
const SNAP_FRACTION: f64 = 0.05;

/// Points with constraint chains; deduplicates exact repeats of piece endpoints.
#[derive(Default)]
struct PointSet {
    points: Vec<Point>,
}

impl PointSet {
    fn vertex(&mut self, p: Point) -> usize {
        // Piece endpoints are shared exactly (same f64 values), so a linear scan over the
        // few endpoints suffices; chain interiors never repeat.
        if let Some(i) = self.points.iter().position(|q| *q == p) {
            return i;
        }
        self.points.push(p);
        self.points.len() - 1
    }

    /// Discretises p–q at the local spacing and records its constraint edges.
    fn chain(&mut self, p: Point, q: Point, spec: &MeshSpec, edges: &mut Vec<[usize; 2]>) {
        // Number of pieces from the integral of ds / h(s).
        let samples = 256;
        let len = norm(sub(q, p));
        let mut cumulative = vec![0.0; samples + 1];
        for k in 0..samples {
            let mid = lerp(p, q, (k as f64 + 0.5) / samples as f64);
            cumulative[k + 1] = cumulative[k] + len / samples as f64 / spec.size_at(mid);
        }
        let total = cumulative[samples];
        let n = (total.round() as usize).max(1);
        let mut prev = self.vertex(p);
        let mut k = 0;
        for i in 1..n {
            let target = total * i as f64 / n as f64;
            while cumulative[k + 1] < target {
                k += 1;
            }
            let frac = (target - cumulative[k]) / (cumulative[k + 1] - cumulative[k]);
            let t = (k as f64 + frac) / samples as f64;
            self.points.push(lerp(p, q, t));
            let cur = self.points.len() - 1;
            edges.push([prev, cur]);
            prev = cur;
        }
        let last = self.vertex(q);
        edges.push([prev, last]);
    }
}

fn angle_deg(a: Point, b: Point, c: Point) -> f64 {
    // Angle at a in triangle a, b, c.
    let (u, v) = (sub(b, a), sub(c, a));
    geometry::cross(u, v)
        .abs()
        .atan2(geometry::dot(u, v))
        .to_degrees()
}

fn extract(
    spec: &MeshSpec,
    cdt: &ConstrainedDelaunayTriangulation<Point2<f64>>,
    pieces: &RTree<GeomWithData<Line<[f64; 2]>, InterfaceTag>>,
    crossings: Vec<Point>,
    refinement_complete: bool,
) -> Mesh {
    let vertices: Vec<Point> = cdt
        .vertices()
        .map(|v| [v.position().x, v.position().y])
        .collect();
    let mut face_index = vec![u32::MAX; cdt.num_all_faces()];
    let mut triangles = Vec::with_capacity(cdt.num_inner_faces());
    for f in cdt.inner_faces() {
        let vs = f.vertices().map(|v| v.fix().index() as u32);
        let [a, b, c] = vs.map(|i| vertices[i as usize]);
        let ccw = geometry::cross(sub(b, a), sub(c, a)) > 0.0;
        face_index[f.fix().index()] = triangles.len() as u32;
        triangles.push(if ccw { vs } else { [vs[0], vs[2], vs[1]] });
    }
    let local = |t: u32, v: u32| -> u32 {
        let tri = &triangles[t as usize];
        3 * t
            + tri
                .iter()
                .position(|&x| x == v)
                .expect("vertex of its face") as u32
    };
    let mut interfaces = Vec::new();
    let mut boundary = Vec::new();
    let tag_tol = 1e-7 * spec.element_size;
    for e in cdt.undirected_edges() {
        let d = e.as_directed();
        let [vp, vq] = d.vertices().map(|v| v.fix().index() as u32);
        let (p, q) = (vertices[vp as usize], vertices[vq as usize]);
        let left = d.face().as_inner().map(|f| face_index[f.fix().index()]);
        let right = d
            .rev()
            .face()
            .as_inner()
            .map(|f| face_index[f.fix().index()]);
        let len = norm(sub(q, p));
        // Unit normal to the right of p→q (the right face lies on that side).
        let n_right = [(q[1] - p[1]) / len, -(q[0] - p[0]) / len];
        match (left, right) {
            (Some(a), Some(b)) => {
                let tag = if e.is_constraint_edge() {
                    let mid = lerp(p, q, 0.5);
                    match pieces.nearest_neighbor(mid) {
                        Some(l) if l.geom().distance_2(&mid).sqrt() <= tag_tol => l.data,
                        _ => InterfaceTag::Matrix,
                    }
                } else {
                    InterfaceTag::Matrix
                };
                interfaces.push(Interface {
                    triangles: [a, b],
                    vertices: [vp, vq],
                    nodes: [[local(a, vp), local(b, vp)], [local(a, vq), local(b, vq)]],
                    length: len,
                    normal: n_right,
                    tag,
                });
            }
            (Some(a), None) => boundary.push(BoundaryEdge {
                triangle: a,
                nodes: [local(a, vp), local(a, vq)],
                length: len,
                normal: n_right,
            }),
            (None, Some(b)) => boundary.push(BoundaryEdge {
                triangle: b,
                nodes: [local(b, vp), local(b, vq)],
                length: len,
                normal: [-n_right[0], -n_right[1]],
            }),
            (None, None) => {}
        }
    }
    // Quality figures.
    let mut min_angle = f64::INFINITY;
    let mut min_away = f64::INFINITY;
    let (mut sum_len, mut n_len, mut min_len, mut max_len) = (0.0, 0usize, f64::INFINITY, 0.0f64);
    for tri in &triangles {
        let [a, b, c] = tri.map(|i| vertices[i as usize]);
        let m = angle_deg(a, b, c)
            .min(angle_deg(b, c, a))
            .min(angle_deg(c, a, b));
        min_angle = min_angle.min(m);
        let centre = [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0];
        let near = crossings
            .iter()
            .any(|x| norm(sub(*x, centre)) < 2.0 * spec.size_at(*x));
        if !near {
            min_away = min_away.min(m);
        }
    }
    for itf in &interfaces {
        sum_len += itf.length;
        n_len += 1;
        min_len = min_len.min(itf.length);
        max_len = max_len.max(itf.length);
    }
    for b in &boundary {
        sum_len += b.length;
        n_len += 1;
        min_len = min_len.min(b.length);
        max_len = max_len.max(b.length);
    }
    let stats = MeshStats {
        triangles: triangles.len(),
        vertices: vertices.len(),
        nodes: 3 * triangles.len(),
        interfaces: interfaces.len(),
        boundary_edges: boundary.len(),
        min_angle_deg: min_angle,
        min_angle_away_from_crossings_deg: min_away,
        mean_edge_length_m: sum_len / n_len.max(1) as f64,
        min_edge_length_m: min_len,
        max_edge_length_m: max_len,
        refinement_complete,
    };
    Mesh {
        width: spec.width,
        height: spec.height,
        vertices,
        triangles,
        interfaces,
        boundary,
        crossings,
        stats,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(m: &Mesh, t: usize) -> f64 {
        let [a, b, c] = m.triangles[t].map(|i| m.vertices[i as usize]);
        0.5 * geometry::cross(sub(b, a), sub(c, a))
    }

    #[test]
    fn rectangle_mesh_is_valid_and_sized() {
        let m = Mesh::build(&MeshSpec::rectangle(30.0, 20.0, 1.0, 3)).unwrap();
        let total: f64 = (0..m.triangles.len()).map(|t| area(&m, t)).sum();
        assert!((total - 600.0).abs() < 1e-9, "area {total}");
        assert!((0..m.triangles.len()).all(|t| area(&m, t) > 0.0), "all CCW");
        // Euler: interior edges = (3T − boundary) / 2.
        assert_eq!(
            2 * m.interfaces.len() + m.boundary.len(),
            3 * m.triangles.len()
        );
        let s = &m.stats;
        assert!(
            s.min_angle_deg >= 25.0 - 1e-9,
            "min angle {}",
            s.min_angle_deg
        );
        assert!(
            (s.mean_edge_length_m - 1.0).abs() < 0.1,
            "mean edge {} should be within 10 % of the element size",
            s.mean_edge_length_m
        );
        let perimeter: f64 = m.boundary.iter().map(|b| b.length).sum();
        assert!((perimeter - 100.0).abs() < 1e-9);
        for itf in &m.interfaces {
            // The normal points from a into b: b's centroid lies on its side.
            let cb = centroid(&m, itf.triangles[1] as usize);
            let p = m.vertices[itf.vertices[0] as usize];
            assert!(geometry::dot(sub(cb, p), itf.normal) > 0.0);
            for k in 0..2 {
                let [na, nb] = itf.nodes[k];
                assert_eq!(m.node_position(na as usize), m.node_position(nb as usize));
                assert_eq!(
                    m.node_position(na as usize),
                    m.vertices[itf.vertices[k] as usize]
                );
            }
        }
    }

    fn centroid(m: &Mesh, t: usize) -> Point {
        let [a, b, c] = m.triangles[t].map(|i| m.vertices[i as usize]);
        [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0]
    }

    #[test]
    fn constraints_lie_on_edges_and_crossings_are_split() {
        let mut spec = MeshSpec::rectangle(40.0, 40.0, 1.5, 11);
        spec.constraints = vec![
            ConstraintSegment {
                from: [5.0, 20.0],
                to: [35.0, 20.0],
                tag: InterfaceTag::BeddingPlane(0),
            },
            ConstraintSegment {
                from: [12.0, 8.0],
                to: [26.0, 31.0],
                tag: InterfaceTag::NaturalFracture(0),
            },
            ConstraintSegment {
                from: [0.0, 5.0],
                to: [10.0, 12.0],
                tag: InterfaceTag::NaturalFracture(1),
            },
        ];
        let m = Mesh::build(&spec).unwrap();
        let len_of = |tag| -> f64 {
            m.interfaces
                .iter()
                .filter(|i| i.tag == tag)
                .map(|i| i.length)
                .sum()
        };
        assert!((len_of(InterfaceTag::BeddingPlane(0)) - 30.0).abs() < 1e-9);
        let l0 = (14.0f64).hypot(23.0);
        assert!((len_of(InterfaceTag::NaturalFracture(0)) - l0).abs() < 1e-9);
        assert!((len_of(InterfaceTag::NaturalFracture(1)) - (10.0f64).hypot(7.0)).abs() < 1e-9);
        // One crossing inside, one boundary meeting.
        assert_eq!(m.crossings.len(), 2, "{:?}", m.crossings);
        assert!(m.stats.min_angle_away_from_crossings_deg >= 25.0 - 1e-9);
    }

    /// A point on a constraint, or off it by round-off or by less than the snap distance,
    /// becomes a vertex of the constraint's chain: no sliver edge beside it (before, a
    /// point 1e-14 m off a chain vertex made an interface of zero length).
    #[test]
    fn points_on_or_near_constraints_join_their_chain() {
        for offset in [0.0, 1e-14, 1e-3] {
            let mut spec = MeshSpec::rectangle(20.0, 20.0, 1.0, 4);
            spec.constraints.push(ConstraintSegment {
                from: [3.0, 10.0],
                to: [17.0, 10.0],
                tag: InterfaceTag::NaturalFracture(0),
            });
            // On a chain vertex (the chain of 14 m in 1 m pieces has one at x = 10)...
            spec.points.push([10.0 + offset, 10.0 - offset]);
            // ...and between chain vertices.
            spec.points.push([6.37, 10.0 + offset]);
            let m = Mesh::build(&spec).unwrap();
            let shortest = m
                .interfaces
                .iter()
                .map(|i| i.length)
                .fold(f64::INFINITY, f64::min);
            assert!(shortest > 0.2, "offset {offset}: an edge of {shortest} m");
            // Where they end up: on the constraint, as near as can be.
            for p in [[10.0 + offset, 10.0], [6.37, 10.0]] {
                let v = m.nearest_vertex(p);
                assert!(
                    norm(sub(m.vertices[v], p)) <= 1e-12,
                    "offset {offset}: {p:?} moved"
                );
                let on_chain = m.interfaces.iter().filter(|i| {
                    i.tag == InterfaceTag::NaturalFracture(0) && i.vertices.contains(&(v as u32))
                });
                assert_eq!(
                    on_chain.count(),
                    2,
                    "offset {offset}: {p:?} not on the chain"
                );
            }
        }
    }

    /// A constraint ending on the boundary, exactly or within round-off, shares the
    /// boundary's vertex there (a clipped natural fracture ending 1e-14 m inside x = 0
    /// made four edges of 1e-14 m before).
    #[test]
    fn constraints_ending_on_the_boundary_share_its_vertex() {
        for x0 in [0.0, 1e-14, -1e-14] {
            let mut spec = MeshSpec::rectangle(20.0, 20.0, 1.0, 4);
            spec.constraints.push(ConstraintSegment {
                from: [x0, 26.863040880075978 / 2.0],
                to: [14.8, 19.5],
                tag: InterfaceTag::NaturalFracture(0),
            });
            let m = Mesh::build(&spec).unwrap();
            let shortest = m
                .interfaces
                .iter()
                .map(|i| i.length)
                .fold(f64::INFINITY, f64::min);
            assert!(shortest > 0.2, "x0 = {x0:e}: an edge of {shortest:e} m");
        }
    }

    #[test]
    fn refine_zone_grades_the_mesh() {
        let mut spec = MeshSpec::rectangle(100.0, 100.0, 5.0, 1);
        spec.refine.push(RefineZone {
            center: [50.0, 50.0],
            radius: 5.0,
            element_size: 0.5,
        });
        let m = Mesh::build(&spec).unwrap();
        let near = m
            .interfaces
            .iter()
            .filter(|i| norm(sub(m.vertices[i.vertices[0] as usize], [50.0, 50.0])) < 4.0)
            .map(|i| i.length);
        let (s, n) = near.fold((0.0, 0), |(s, n), l| (s + l, n + 1));
        assert!(
            (s / n as f64 - 0.5).abs() < 0.1,
            "zone edge {}",
            s / n as f64
        );
        assert!(m.stats.min_angle_deg >= 25.0 - 1e-9);
        assert!(m.stats.triangles < 20_000);
    }

    #[test]
    fn same_seed_same_mesh() {
        let a = Mesh::build(&MeshSpec::rectangle(10.0, 10.0, 0.7, 5)).unwrap();
        let b = Mesh::build(&MeshSpec::rectangle(10.0, 10.0, 0.7, 5)).unwrap();
        assert_eq!(a.vertices, b.vertices);
        assert_eq!(a.triangles, b.triangles);
    }

    #[test]
    fn degenerate_constraints_get_clear_errors() {
        let seg = |from, to| ConstraintSegment {
            from,
            to,
            tag: InterfaceTag::NaturalFracture(0),
        };
        let mut spec = MeshSpec::rectangle(10.0, 10.0, 1.0, 1);
        spec.constraints = vec![seg([2.0, 2.0], [2.0, 2.0])];
        assert!(matches!(
            Mesh::build(&spec),
            Err(MeshError::ZeroLength { index: 0, .. })
        ));
        spec.constraints = vec![seg([2.0, 2.0], [12.0, 2.0])];
        assert!(matches!(
            Mesh::build(&spec),
            Err(MeshError::OutsideDomain { index: 0, .. })
        ));
        spec.constraints = vec![seg([2.0, 2.0], [8.0, 2.0]), seg([4.0, 2.0], [9.0, 2.0])];
        assert!(matches!(
            Mesh::build(&spec),
            Err(MeshError::Overlapping { a: 0, b: 1 })
        ));
        spec.constraints = vec![seg([2.0, 2.0], [8.0, 2.0]), seg([2.0, 2.01], [8.0, 2.01])];
        let e = Mesh::build(&spec).unwrap_err();
        assert!(
            matches!(e, MeshError::NearlyCoincident { a: 0, b: 1, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("segments 0 and 1"));
        let mut big = MeshSpec::rectangle(1e4, 1e4, 1.0, 1);
        big.element_size = 1.0;
        let e = Mesh::build(&big).unwrap_err();
        assert!(matches!(e, MeshError::TooLarge { .. }), "{e}");
        assert!(
            e.to_string().contains("GB") && e.to_string().contains("triangles"),
            "{e}"
        );
    }
}
