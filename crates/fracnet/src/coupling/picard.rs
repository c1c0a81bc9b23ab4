//! Anderson acceleration of the Picard coupling scheme.

/// Iterates kept by Anderson acceleration of the Picard map.
pub(super) const ANDERSON_DEPTH: usize = 5;

/// Anderson acceleration (type II) of a fixed-point iteration x ← G(x), with damping β:
/// x⁺ = x + β f − (ΔX + β ΔF) γ, γ = argmin ‖f − ΔF γ‖, f = G(x) − x, over the last
/// `depth` differences. With depth 0 it is the relaxed Picard update of eq. 2.62.
pub(super) struct Anderson {
    depth: usize,
    xs: Vec<Vec<f64>>,
    fs: Vec<Vec<f64>>,
}

impl Anderson {
    pub(super) fn new(depth: usize) -> Self {
        Self {
            depth,
            xs: Vec::new(),
            fs: Vec::new(),
        }
    }

    pub(super) fn next(&mut self, x: &[f64], gx: &[f64], beta: f64) -> Vec<f64> {
        let f: Vec<f64> = gx.iter().zip(x).map(|(g, x)| g - x).collect();
        self.xs.push(x.to_vec());
        self.fs.push(f.clone());
        if self.xs.len() > self.depth + 1 {
            self.xs.remove(0);
            self.fs.remove(0);
        }
        let m = self.xs.len() - 1;
        let mut out: Vec<f64> = x.iter().zip(&f).map(|(x, f)| x + beta * f).collect();
        if m == 0 {
            return out;
        }
        let n = x.len();
        let df: Vec<Vec<f64>> = (0..m)
            .map(|j| (0..n).map(|i| self.fs[j + 1][i] - self.fs[j][i]).collect())
            .collect();
        let dx: Vec<Vec<f64>> = (0..m)
            .map(|j| (0..n).map(|i| self.xs[j + 1][i] - self.xs[j][i]).collect())
            .collect();
        // Normal equations (ΔFᵀΔF + λ I) γ = ΔFᵀ f, solved by Gaussian elimination.
        let mut a = vec![vec![0.0; m + 1]; m];
        for r in 0..m {
            for c in 0..m {
                a[r][c] = df[r].iter().zip(&df[c]).map(|(p, q)| p * q).sum();
            }
            a[r][m] = df[r].iter().zip(&f).map(|(p, q)| p * q).sum();
        }
        let trace: f64 = (0..m).map(|r| a[r][r]).sum::<f64>().max(f64::MIN_POSITIVE);
        for (r, row) in a.iter_mut().enumerate() {
            row[r] += 1e-10 * trace;
        }
        for col in 0..m {
            let piv = (col..m)
                .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
                .unwrap();
            a.swap(col, piv);
            if a[col][col].abs() < 1e-300 {
                return out;
            }
            for r in col + 1..m {
                let factor = a[r][col] / a[col][col];
                for c in col..=m {
                    a[r][c] -= factor * a[col][c];
                }
            }
        }
        let mut gamma = vec![0.0; m];
        for r in (0..m).rev() {
            let s: f64 = (r + 1..m).map(|c| a[r][c] * gamma[c]).sum();
            gamma[r] = (a[r][m] - s) / a[r][r];
        }
        for j in 0..m {
            for i in 0..n {
                out[i] -= gamma[j] * (dx[j][i] + beta * df[j][i]);
            }
        }
        out
    }
}
