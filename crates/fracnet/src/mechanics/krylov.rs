//! GMRES with right preconditioning, for Newton corrections whose true Jacobian is only
//! available as a product (finite differences of the residual) while a symmetric
//! approximation of it is factorised.

/// Result of [`gmres`].
#[derive(Debug, Clone, PartialEq)]
pub struct Krylov {
    pub x: Vec<f64>,
    pub iterations: usize,
    /// ‖b − A x‖ / ‖b‖ at the end.
    pub relative_residual: f64,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// Solves A x = b by GMRES (one cycle of at most `max_iterations`, no restart) with right
/// preconditioner M: minimises ‖b − A M⁻¹ y‖ over the Krylov space of A M⁻¹ and returns
/// x = M⁻¹ y. Stops when the residual falls to `rtol` ‖b‖. `apply(v, out)` sets
/// out = A v; `precondition(v)` returns M⁻¹ v. Modified Gram–Schmidt Arnoldi with Givens
/// rotations (Saad & Schultz 1986).
pub fn gmres(
    mut apply: impl FnMut(&[f64], &mut [f64]),
    mut precondition: impl FnMut(&[f64]) -> Vec<f64>,
    b: &[f64],
    rtol: f64,
    max_iterations: usize,
) -> Krylov {
    let n = b.len();
    let beta = norm(b);
    if beta == 0.0 {
        return Krylov {
            x: vec![0.0; n],
            iterations: 0,
            relative_residual: 0.0,
        };
    }
    let m = max_iterations.max(1);
    let mut basis: Vec<Vec<f64>> = vec![b.iter().map(|v| v / beta).collect()];
    let mut z: Vec<Vec<f64>> = Vec::new();
    // Hessenberg columns, rotated in place.
    let mut h: Vec<Vec<f64>> = Vec::new();
    let (mut cs, mut sn): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut g = vec![beta];
    let mut w = vec![0.0; n];
    let mut k = 0;
    while k < m {
        let zk = precondition(&basis[k]);
        apply(&zk, &mut w);
        z.push(zk);
        let mut col = vec![0.0; k + 2];
        for (i, v) in basis.iter().enumerate() {
            let hij = dot(&w, v);
            col[i] = hij;
            for (wj, vj) in w.iter_mut().zip(v) {
                *wj -= hij * vj;
            }
        }
        let hn = norm(&w);
        col[k + 1] = hn;
        for i in 0..k {
            let (a, c) = (col[i], col[i + 1]);
            col[i] = cs[i] * a + sn[i] * c;
            col[i + 1] = -sn[i] * a + cs[i] * c;
        }
        let r = col[k].hypot(col[k + 1]);
        let (c, s) = if r == 0.0 {
            (1.0, 0.0)
        } else {
            (col[k] / r, col[k + 1] / r)
        };
        cs.push(c);
        sn.push(s);
        col[k] = r;
        col[k + 1] = 0.0;
        g.push(-s * g[k]);
        g[k] *= c;
        h.push(col);
        k += 1;
        let res = g[k].abs() / beta;
        if res <= rtol || hn == 0.0 {
            break;
        }
        basis.push(w.iter().map(|v| v / hn).collect());
    }
    // Back substitution H y = g on the k × k upper triangle.
    let mut y = vec![0.0; k];
    for i in (0..k).rev() {
        let mut acc = g[i];
        for j in i + 1..k {
            acc -= h[j][i] * y[j];
        }
        y[i] = if h[i][i] != 0.0 { acc / h[i][i] } else { 0.0 };
    }
    let mut x = vec![0.0; n];
    for (yj, zj) in y.iter().zip(&z) {
        for (xi, zi) in x.iter_mut().zip(zj) {
            *xi += yj * zi;
        }
    }
    Krylov {
        x,
        iterations: k,
        relative_residual: g[k].abs() / beta,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A nonsymmetric 40 × 40 system (convection–diffusion stencil) preconditioned by its
    /// symmetric part's diagonal: GMRES reaches 1e-10 within n iterations and the answer
    /// satisfies A x = b to that tolerance.
    #[test]
    fn solves_a_nonsymmetric_system() {
        let n = 40;
        let apply = |v: &[f64], out: &mut [f64]| {
            for i in 0..n {
                let left = if i > 0 { v[i - 1] } else { 0.0 };
                let right = if i + 1 < n { v[i + 1] } else { 0.0 };
                out[i] = 4.0 * v[i] - 1.5 * left - 0.5 * right;
            }
        };
        let b: Vec<f64> = (0..n).map(|i| ((i * 7 % 11) as f64) - 5.0).collect();
        let k = gmres(apply, |v| v.iter().map(|x| x / 4.0).collect(), &b, 1e-10, n);
        let mut ax = vec![0.0; n];
        apply(&k.x, &mut ax);
        let err: f64 = ax
            .iter()
            .zip(&b)
            .map(|(a, c)| (a - c).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(k.relative_residual <= 1e-10, "{k:?}");
        assert!(err <= 1e-9 * norm(&b), "true residual {err}");
        assert!(k.iterations < n);
    }

    /// An exact preconditioner: one iteration.
    #[test]
    fn exact_preconditioner_takes_one_iteration() {
        let d = [2.0, 3.0, 5.0];
        let k = gmres(
            |v, out| {
                for i in 0..3 {
                    out[i] = d[i] * v[i];
                }
            },
            |v| v.iter().zip(&d).map(|(x, di)| x / di).collect(),
            &[1.0, 1.0, 1.0],
            1e-12,
            10,
        );
        assert_eq!(k.iterations, 1);
        assert!((k.x[2] - 0.2).abs() < 1e-15);
    }
}
