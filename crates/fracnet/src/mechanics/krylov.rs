//! Restarted-free GMRES (Saad & Schultz, SIAM J. Sci. Stat. Comput. 7, 1986) with right
//! preconditioning: the sparse tangent's Newton corrections solved against the factor of
//! a nearby tangent instead of a factorisation of their own (`correction`). The condensed
//! tangent updates its held factor exactly instead (`ImplicitSolver::updated_solve`).

/// GMRES iterations a Newton correction may take with a held factor as its
/// preconditioner before the tangent is factorised anew. Each costs a solve with the
/// factor and a product with the tangent: a few per cent of a sparse factorisation.
pub(crate) const KRYLOV_ITERATIONS: usize = 20;

/// Relative residual ‖b − A x‖ / ‖b‖ at which a preconditioned correction, or the
/// condensed tangent's updated one, is taken:
/// the Newton iteration then gains at least eight decades per step until the force
/// residual reaches its aim (1e-13 of the load), so the inexact corrections do not add
/// iterations where the exact ones converge quadratically to round-off.
pub(crate) const KRYLOV_TOLERANCE: f64 = 1e-8;

/// x with A x = b by GMRES preconditioned on the right by M (`precondition` applies
/// M⁻¹, `apply` applies A), from x = 0, until ‖b − A x‖ ≤ `KRYLOV_TOLERANCE` ‖b‖;
/// `None` after `KRYLOV_ITERATIONS` without (or on a breakdown, or a non-finite x).
/// Returns x and the iterations taken. Every sum runs in a fixed order: the result is
/// the same to the bit on any number of threads when `apply` and `precondition` are.
pub(crate) fn gmres(
    apply: impl Fn(&[f64]) -> Vec<f64>,
    precondition: impl Fn(&[f64]) -> Vec<f64>,
    b: &[f64],
) -> Option<(Vec<f64>, usize)> {
    let n = b.len();
    let beta = b.iter().map(|x| x * x).sum::<f64>().sqrt();
    if beta == 0.0 {
        return Some((vec![0.0; n], 0));
    }
    let k = KRYLOV_ITERATIONS;
    let mut basis: Vec<Vec<f64>> = vec![b.iter().map(|x| x / beta).collect()];
    let mut h = vec![vec![0.0; k]; k + 1];
    let (mut cs, mut sn) = (vec![0.0; k], vec![0.0; k]);
    let mut g = vec![0.0; k + 1];
    g[0] = beta;
    for it in 0..k {
        let mut v = apply(&precondition(&basis[it]));
        for (i, q) in basis.iter().enumerate() {
            let d: f64 = v.iter().zip(q).map(|(a, b)| a * b).sum();
            h[i][it] = d;
            v.iter_mut().zip(q).for_each(|(a, b)| *a -= d * b);
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        h[it + 1][it] = norm;
        for i in 0..it {
            let t = cs[i] * h[i][it] + sn[i] * h[i + 1][it];
            h[i + 1][it] = -sn[i] * h[i][it] + cs[i] * h[i + 1][it];
            h[i][it] = t;
        }
        let r = h[it][it].hypot(h[it + 1][it]);
        if r == 0.0 || !r.is_finite() {
            return None;
        }
        cs[it] = h[it][it] / r;
        sn[it] = h[it + 1][it] / r;
        h[it][it] = r;
        h[it + 1][it] = 0.0;
        g[it + 1] = -sn[it] * g[it];
        g[it] *= cs[it];
        let done = g[it + 1].abs() <= KRYLOV_TOLERANCE * beta;
        if done || norm == 0.0 {
            // y from the triangular system, x = M⁻¹ (Q y).
            let steps = it + 1;
            let mut y = vec![0.0; steps];
            for i in (0..steps).rev() {
                let s: f64 = (i + 1..steps).map(|c| h[i][c] * y[c]).sum();
                y[i] = (g[i] - s) / h[i][i];
            }
            let mut qy = vec![0.0; n];
            for (c, q) in basis.iter().enumerate().take(steps) {
                for (i, x) in q.iter().enumerate() {
                    qy[i] += y[c] * x;
                }
            }
            let x = precondition(&qy);
            return x.iter().all(|v| v.is_finite()).then_some((x, steps));
        }
        basis.push(v.iter().map(|x| x / norm).collect());
    }
    None
}

#[cfg(test)]
mod tests {
    use super::gmres;

    /// A tridiagonal system, preconditioned by its diagonal, and by the exact inverse of
    /// a nearby matrix (the use in the Newton corrections): the solution to 1e-7 of its
    /// size (the tolerance is 1e-8 of ‖b‖ on the residual; the matrix's condition number
    /// is below 10), and with the exact inverse of A itself in one iteration.
    #[test]
    fn gmres_solves_a_preconditioned_system() {
        let n = 40;
        let a = |x: &[f64]| -> Vec<f64> {
            (0..n)
                .map(|i| {
                    let left = if i > 0 { x[i - 1] } else { 0.0 };
                    let right = if i + 1 < n { x[i + 1] } else { 0.0 };
                    4.0 * x[i] - left - right + 0.1 * (i as f64 / n as f64) * x[i]
                })
                .collect()
        };
        let exact: Vec<f64> = (0..n).map(|i| ((i * 7) % 11) as f64 - 5.0).collect();
        let b = a(&exact);
        let jacobi = |x: &[f64]| x.iter().map(|v| v / 4.0).collect::<Vec<f64>>();
        let (x, its) = gmres(a, jacobi, &b).expect("converges");
        let size = exact.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = x
            .iter()
            .zip(&exact)
            .fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(err <= 1e-7 * size, "error {err:e} after {its} iterations");
        assert!(its < 20, "{its} iterations");
        // A diagonal system with its own inverse as the preconditioner: one iteration.
        let d = |x: &[f64]| {
            x.iter()
                .enumerate()
                .map(|(i, v)| (1.0 + i as f64) * v)
                .collect()
        };
        let inv = |x: &[f64]| {
            x.iter()
                .enumerate()
                .map(|(i, v)| v / (1.0 + i as f64))
                .collect()
        };
        let (x, its) = gmres(d, inv, &b).expect("converges");
        assert_eq!(its, 1);
        for (i, v) in x.iter().enumerate() {
            assert!((v * (1.0 + i as f64) - b[i]).abs() <= 1e-12 * b[i].abs().max(1.0));
        }
    }
}
