//! Seeded Poisson-disk sampling of mesh points with a variable spacing (Bridson's
//! algorithm with a spacing field r(x)).
//!
//! Points from a random, blue-noise distribution give a Delaunay mesh with no privileged
//! direction, which matters here: fractures run along element edges, and a structured
//! mesh would steer them along its grid lines.

use super::geometry::Point;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rstar::RTree;

/// Candidates tried around each active point before it retires (Bridson's k).
const CANDIDATES: usize = 24;

/// Fills the rectangle [0, width] × [0, height] with points no closer than `radius(p)`
/// to any other point, starting from the `fixed` points (boundary and constraint
/// discretisations), which are kept and returned first.
pub fn poisson_disk(
    width: f64,
    height: f64,
    fixed: &[Point],
    radius: &dyn Fn(Point) -> f64,
    seed: u64,
) -> Vec<Point> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut points: Vec<Point> = fixed.to_vec();
    let mut tree: RTree<[f64; 2]> = RTree::bulk_load(fixed.to_vec());
    let mut active: Vec<usize> = (0..points.len()).collect();
    if active.is_empty() {
        let p = [width * rng.random::<f64>(), height * rng.random::<f64>()];
        points.push(p);
        tree.insert(p);
        active.push(0);
    }
    while !active.is_empty() {
        let slot = rng.random_range(0..active.len());
        let centre = points[active[slot]];
        let r0 = radius(centre);
        let mut placed = false;
        for _ in 0..CANDIDATES {
            let rho = r0 * (1.0 + rng.random::<f64>());
            let phi = std::f64::consts::TAU * rng.random::<f64>();
            let c = [centre[0] + rho * phi.cos(), centre[1] + rho * phi.sin()];
            if c[0] <= 0.0 || c[0] >= width || c[1] <= 0.0 || c[1] >= height {
                continue;
            }
            let rc = radius(c);
            if tree.locate_within_distance(c, rc * rc).next().is_some() {
                continue;
            }
            points.push(c);
            tree.insert(c);
            active.push(points.len() - 1);
            placed = true;
            break;
        }
        if !placed {
            active.swap_remove(slot);
        }
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spacing_is_respected_and_seeded() {
        let r = |_p: Point| 1.0;
        let a = poisson_disk(20.0, 10.0, &[], &r, 7);
        let b = poisson_disk(20.0, 10.0, &[], &r, 7);
        assert_eq!(a, b, "same seed, same points");
        let c = poisson_disk(20.0, 10.0, &[], &r, 8);
        assert_ne!(a, c);
        for (i, p) in a.iter().enumerate() {
            for q in &a[i + 1..] {
                assert!((p[0] - q[0]).hypot(p[1] - q[1]) >= 1.0 - 1e-12);
            }
        }
        // Maximal sampling: about 0.7 points per r² in 2D.
        let density = a.len() as f64 / 200.0;
        assert!(density > 0.5 && density < 0.9, "density {density}");
    }
}
