//! The coupled Newton correction as one sparse system in displacements and pressures.
//!
//! A coupled iteration linearises the fracture flow at the mechanical equilibrium of the
//! current pressures. Its correction (δu, δp) solves
//!
//! ```text
//!   ⎡ J   −S ⎤ ⎡δu⎤   ⎡ 0 ⎤
//!   ⎣ R    B ⎦ ⎣δp⎦ = ⎣ b ⎦
//! ```
//!
//! with J the mechanics' Newton tangent (`SparseTangent`), S the face forces of a unit
//! pressure at each unknown, R the rows' dependence on spring elongations (the stored
//! volume and the conductances through the widths), B the pressure–pressure block
//! (conduction at frozen widths, leak-off) and b the rows' right-hand side. Eliminating
//! δu gives the pressure system (B + R J⁻¹ S) δp = b that the condensed path forms as a
//! dense matrix from the compliance J⁻¹ S, one back-substitution per flow node; here the
//! bordered matrix is factorised once instead, and nothing is dense in the number of flow
//! nodes. The pattern (J's plus the border) is analysed once per network and reused for
//! every numeric factorisation while the network stays the same.

use super::{directions, SparseTangent, Work, FACTOR_TASKS};
use crate::mechanics::{MechError, MechModel, MechState};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{Pair, SparseColMat, SymbolicSparseColMat};

/// The pressure unknowns' columns and rows that border the mechanics' tangent.
pub struct Border<'a> {
    /// Column i: the forces of a unit value of unknown i, Σ w · (normal direction of
    /// spring s) over (s, w) in `loads[i]`, N/m per unit value (as the loads of
    /// `ImplicitSolver::elongation_compliance`).
    pub loads: &'a [Vec<(usize, f64)>],
    /// Row i's dependence on the displacements: Σ c · (elongation `component` of spring
    /// s; 0 normal, 1 shear) over (s, component, c) in `rows[i]`.
    pub rows: &'a [Vec<(usize, usize, f64)>],
    /// Entries (row, column, value) of the pressure–pressure block, summed where
    /// repeated.
    pub block: &'a [(usize, usize, f64)],
    /// Rows replaced by δp_i = b_i (an unknown held at a bound).
    pub held: &'a [bool],
    /// Right-hand side b of the pressure rows.
    pub rhs: &'a [f64],
    /// Right-hand side of the force rows, per degree of freedom (the out-of-balance
    /// forces f_ext − f_int of a monolithic Newton step, N/m); `None`: zero, the
    /// mechanics in equilibrium.
    pub forces: Option<&'a [f64]>,
}

/// The solution of a bordered system.
#[derive(Debug, Clone, PartialEq)]
pub struct Correction {
    /// δu per degree of freedom (zero at the fixed ones), m.
    pub du: Vec<f64>,
    /// δp per pressure unknown (its right-hand side where held).
    pub dp: Vec<f64>,
}

/// The bordered pattern of one network and its symbolic LU.
pub(super) struct BorderPattern {
    /// The border's entries (after the tangent's, whose pattern is the model's own and
    /// never changes): what decides whether the analysis can be reused.
    border_pairs: Vec<Pair<usize, usize>>,
    symbolic: SymbolicSparseColMat<usize>,
    argsort: faer::sparse::Argsort<usize>,
    lu: SymbolicLu<usize>,
}

impl SparseTangent {
    /// (δu, δp) of the bordered system ([`Border`]) with the Newton tangent at the
    /// state's u, δu per degree of freedom (zero at the fixed ones); `None` when the
    /// bordered matrix is singular or the correction not finite.
    pub(crate) fn bordered_solve(
        &mut self,
        model: &MechModel,
        state: &MechState,
        border: &Border<'_>,
        work: &mut Work,
    ) -> Result<Option<Correction>, MechError> {
        let n = border.rhs.len();
        let neq = self.neq;
        let (departing, tangents) = self.current_tangent(model, state);
        let j = self.matrix(model, &departing, &tangents)?;
        // Entries in a fixed order: J by columns, then each unknown's column of −S, its
        // row of R, its diagonal (present whatever its value, for the held rows), and
        // the block.
        let mut pairs = Vec::with_capacity(j.compute_nnz() + 32 * n + border.block.len());
        let mut values = Vec::with_capacity(pairs.capacity());
        let (col_ptr, row_idx, jv) = (j.col_ptr(), j.row_idx(), j.val());
        for col in 0..neq {
            for at in col_ptr[col]..col_ptr[col + 1] {
                pairs.push(Pair {
                    row: row_idx[at],
                    col,
                });
                values.push(jv[at]);
            }
        }
        // A held unknown's value is known: its column moves to the right-hand side
        // (its entries stay in the pattern with value zero) and its row is the identity.
        let size = neq + n;
        let mut rhs = vec![0.0; size];
        let eq = &self.eq;
        if let Some(forces) = border.forces {
            for (d, &e) in eq.iter().enumerate() {
                if e != usize::MAX {
                    rhs[e] = forces[d];
                }
            }
        }
        for (i, load) in border.loads.iter().enumerate() {
            let known = border.held[i].then_some(border.rhs[i]);
            for &(s, w) in load {
                let (dofs, v) = directions(model, s);
                for k in 0..4 {
                    if eq[dofs[k]] != usize::MAX {
                        pairs.push(Pair {
                            row: eq[dofs[k]],
                            col: neq + i,
                        });
                        let value = -w * v[0][k];
                        match known {
                            Some(dp) => {
                                values.push(0.0);
                                rhs[eq[dofs[k]]] -= value * dp;
                            }
                            None => values.push(value),
                        }
                    }
                }
            }
        }
        for (i, row) in border.rows.iter().enumerate() {
            let keep = if border.held[i] { 0.0 } else { 1.0 };
            for &(s, component, c) in row {
                let (dofs, v) = directions(model, s);
                for k in 0..4 {
                    if eq[dofs[k]] != usize::MAX {
                        pairs.push(Pair {
                            row: neq + i,
                            col: eq[dofs[k]],
                        });
                        values.push(keep * c * v[component.min(1)][k]);
                    }
                }
            }
            pairs.push(Pair {
                row: neq + i,
                col: neq + i,
            });
            values.push(if border.held[i] { 1.0 } else { 0.0 });
        }
        for &(r, c, v) in border.block {
            pairs.push(Pair {
                row: neq + r,
                col: neq + c,
            });
            if border.held[r] || border.held[c] {
                values.push(0.0);
                if !border.held[r] {
                    rhs[neq + r] -= v * border.rhs[c];
                }
            } else {
                values.push(v);
            }
        }
        for i in 0..n {
            rhs[neq + i] += if border.held[i] { 0.0 } else { border.rhs[i] };
        }
        let err = |e: &dyn std::fmt::Debug| MechError::Factorization(format!("{e:?}"));
        let tangent_entries = col_ptr[neq];
        if self
            .border
            .as_ref()
            .is_none_or(|b| b.border_pairs[..] != pairs[tangent_entries..])
        {
            let size = neq + n;
            let (symbolic, argsort) =
                SymbolicSparseColMat::try_new_from_indices(size, size, &pairs)
                    .map_err(|e| err(&e))?;
            let lu = SymbolicLu::try_new(symbolic.as_ref()).map_err(|e| err(&e))?;
            self.border = Some(BorderPattern {
                border_pairs: pairs[tangent_entries..].to_vec(),
                symbolic,
                argsort,
                lu,
            });
        }
        let pattern = self.border.as_ref().expect("set above");
        let mut a = SparseColMat::<usize, f64>::new_from_argsort(
            pattern.symbolic.clone(),
            &pattern.argsort,
            &values,
        )
        .map_err(|e| err(&e))?;
        // Equilibration: the pressure columns scaled to the tangent's stiffness (their
        // face forces per pascal are a length), then every row to unit largest entry.
        let stiffness = (0..neq)
            .map(|c| {
                (col_ptr[c]..col_ptr[c + 1])
                    .filter(|&at| row_idx[at] == c)
                    .map(|at| jv[at].abs())
                    .sum::<f64>()
            })
            .sum::<f64>()
            / neq.max(1) as f64;
        let sigma = if stiffness > 0.0 { stiffness } else { 1.0 };
        let row_scale = {
            let col_ptr = a.col_ptr().to_vec();
            let row_idx = a.row_idx().to_vec();
            let val = a.val_mut();
            for col in neq..size {
                for v in &mut val[col_ptr[col]..col_ptr[col + 1]] {
                    *v *= sigma;
                }
            }
            let mut row_max = vec![0.0f64; size];
            for col in 0..size {
                for at in col_ptr[col]..col_ptr[col + 1] {
                    let r = row_idx[at];
                    row_max[r] = row_max[r].max(val[at].abs());
                }
            }
            let row_scale: Vec<f64> = row_max
                .iter()
                .map(|&m| if m > 0.0 { 1.0 / m } else { 1.0 })
                .collect();
            for col in 0..size {
                for at in col_ptr[col]..col_ptr[col + 1] {
                    val[at] *= row_scale[row_idx[at]];
                }
            }
            row_scale
        };
        faer::set_global_parallelism(faer::Par::rayon(FACTOR_TASKS));
        let Ok(lu) = Lu::try_new_with_symbolic(pattern.lu.clone(), a.as_ref()) else {
            return Ok(None);
        };
        work.factorizations += 1;
        work.solves += 1;
        let mut b = faer::Mat::<f64>::zeros(size, 1);
        for (i, v) in rhs.iter().enumerate() {
            b[(i, 0)] = v * row_scale[i];
        }
        let x = lu.solve(&b);
        let dp: Vec<f64> = (0..n)
            .map(|i| {
                if border.held[i] {
                    border.rhs[i]
                } else {
                    sigma * x[(neq + i, 0)]
                }
            })
            .collect();
        let du: Vec<f64> = eq
            .iter()
            .map(|&e| if e == usize::MAX { 0.0 } else { x[(e, 0)] })
            .collect();
        let finite = dp.iter().chain(&du).all(|v| v.is_finite());
        Ok(finite.then_some(Correction { du, dp }))
    }
}
