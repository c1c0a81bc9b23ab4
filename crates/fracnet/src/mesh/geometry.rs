//! Plane geometry of constraint segments: intersections, distances, validation.

/// A point in the model plane, m.
pub type Point = [f64; 2];

pub(crate) fn sub(a: Point, b: Point) -> Point {
    [a[0] - b[0], a[1] - b[1]]
}

pub(crate) fn cross(a: Point, b: Point) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

pub(crate) fn dot(a: Point, b: Point) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

pub(crate) fn norm(a: Point) -> f64 {
    a[0].hypot(a[1])
}

pub(crate) fn lerp(a: Point, b: Point, t: f64) -> Point {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}

/// Distance from `p` to the segment `a`–`b`, m.
pub fn point_segment_distance(p: Point, a: Point, b: Point) -> f64 {
    let ab = sub(b, a);
    let l2 = dot(ab, ab);
    let t = if l2 > 0.0 {
        (dot(sub(p, a), ab) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    norm(sub(p, lerp(a, b, t)))
}

/// How two segments meet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Meeting {
    /// No common point.
    None,
    /// One common point at parameters (t on the first, u on the second).
    Point { t: f64, u: f64 },
    /// Collinear and overlapping over a positive length.
    Overlap,
}

/// Intersection of segments p0–p1 and q0–q1 with a relative tolerance on the
/// parameters (endpoints touching count as meeting).
pub fn intersect(p0: Point, p1: Point, q0: Point, q1: Point, tol: f64) -> Meeting {
    let r = sub(p1, p0);
    let s = sub(q1, q0);
    let denom = cross(r, s);
    let qp = sub(q0, p0);
    let scale = norm(r) * norm(s);
    if denom.abs() <= 1e-12 * scale {
        // Parallel: collinear when q0 lies on the line of p.
        let dist = cross(qp, r).abs() / norm(r);
        if dist > tol * norm(r).max(norm(s)) {
            return Meeting::None;
        }
        let rr = dot(r, r);
        let t0 = dot(qp, r) / rr;
        let t1 = t0 + dot(s, r) / rr;
        let (lo, hi) = (t0.min(t1), t0.max(t1));
        let overlap = hi.min(1.0) - lo.max(0.0);
        return if overlap > tol {
            Meeting::Overlap
        } else if overlap >= -tol {
            // Touching end to end.
            let t = if (lo - 1.0).abs() <= tol { 1.0 } else { 0.0 };
            let u = if (t0 - t).abs() <= tol { 0.0 } else { 1.0 };
            Meeting::Point { t, u }
        } else {
            Meeting::None
        };
    }
    let t = cross(qp, s) / denom;
    let u = cross(qp, r) / denom;
    if t >= -tol && t <= 1.0 + tol && u >= -tol && u <= 1.0 + tol {
        Meeting::Point {
            t: t.clamp(0.0, 1.0),
            u: u.clamp(0.0, 1.0),
        }
    } else {
        Meeting::None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossing_touching_parallel_and_overlapping() {
        let m = intersect([0.0, 0.0], [2.0, 0.0], [1.0, -1.0], [1.0, 1.0], 1e-9);
        assert_eq!(m, Meeting::Point { t: 0.5, u: 0.5 });
        let m = intersect([0.0, 0.0], [2.0, 0.0], [2.0, 0.0], [3.0, 1.0], 1e-9);
        assert!(matches!(m, Meeting::Point { t, u } if t == 1.0 && u == 0.0));
        let m = intersect([0.0, 0.0], [2.0, 0.0], [0.0, 1.0], [2.0, 1.0], 1e-9);
        assert_eq!(m, Meeting::None);
        let m = intersect([0.0, 0.0], [2.0, 0.0], [1.0, 0.0], [3.0, 0.0], 1e-9);
        assert_eq!(m, Meeting::Overlap);
        assert!((point_segment_distance([1.0, 1.0], [0.0, 0.0], [2.0, 0.0]) - 1.0).abs() < 1e-15);
    }
}
