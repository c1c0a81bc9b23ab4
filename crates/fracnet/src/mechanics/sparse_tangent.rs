//! The Newton tangent of the whole mesh as one sparse matrix with a fixed pattern.
//!
//! A broken or cohesive spring joins the same two nodes as its bonded self, so the
//! tangent of the internal force
//!
//! ```text
//!   J = ∂f_int/∂u = Σ_triangles Bᵀ D B A  +  Σ_springs V_s D_s V_sᵀ
//! ```
//!
//! (V_s the normal and shear directions of spring s over its four degrees of freedom,
//! D_s its 2 × 2 law tangent ∂(F_n, F_s)/∂(g, s), N/m per m) has the pattern of the
//! bonded stiffness K₀ whatever the springs' regimes. The pattern and its fill-reducing
//! symbolic LU are computed once per model; each Newton iteration only refills the
//! values (the bonded ones are kept, the springs that depart from the bonded law
//! overwrite their own sixteen entries) and refactors numerically with the symbolic
//! analysis reused. Friction makes D_s unsymmetric (the limit follows the normal force),
//! hence LU rather than Cholesky.
//!
//! Memory is that of the factor, O(nnz(L + U)), whatever the number of broken springs:
//! nothing here is dense in them. The implicit solver uses it instead of the condensed
//! Green's matrix when `MechanicsSettings::tangent` says so (`TangentStrategy`).

use super::implicit::{converged, departs, newton_tangent, non_finite, slip_reversal_limit, AIM};
use super::{
    residual, spring_kinematics, Loads, MechError, MechModel, MechState, SolveReport, SolveStart,
    SolverKind,
};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Lu, SymbolicLu};
use faer::sparse::{Pair, SparseColMat, SymbolicSparseColMat};
use faer::Mat;

mod bordered;
pub use bordered::{Border, Correction};

/// Sparse factorisations split their work into this many tasks whatever the thread
/// count, so that the round-off is the same on 1 and 2 threads (as for the bonded
/// factor, `implicit::FACTOR_TASKS`).
const FACTOR_TASKS: usize = 2;

/// Right-hand sides solved together; bounds the block's memory (columns × equations).
/// Measured on `fracnet bench --scaling` at 50 k triangles and 1 056 broken springs: the
/// compliance's 528 columns took 8.1 s in blocks of 32, 9.4 s in blocks of 128 (and
/// 0.9 GB more memory), 9.5 s in blocks of 16.
const RHS_BLOCK: usize = 32;

/// The fixed pattern of the tangent and what a refill needs.
pub(crate) struct SparseTangent {
    /// Equation index of each degree of freedom (`usize::MAX` for fixed ones).
    eq: Vec<usize>,
    neq: usize,
    symbolic: SymbolicSparseColMat<usize>,
    argsort: faer::sparse::Argsort<usize>,
    lu_symbolic: SymbolicLu<usize>,
    /// The bonded stiffness's values, in emission order (`emit`).
    bonded: Vec<f64>,
    /// First emitted entry of each spring.
    spring_start: Vec<usize>,
    /// Identity of the model the pattern belongs to (DOF count and spring count).
    pub(crate) key: (usize, usize),
    /// The last factor with the departing springs and tangents it was made from: a
    /// tangent equal to the bit is not factorised again (open springs, whose law is
    /// linear, keep theirs from one iteration, solve and compliance to the next). The
    /// factor of equal values is the same whichever solve made it, so the reuse leaves
    /// results unchanged (and a resumed run, which starts without it, the same).
    last: Option<Factor>,
    /// The pattern of the last bordered system (`bordered_solve`).
    border: Option<bordered::BorderPattern>,
}

/// A numeric factor, shared between the cache and its users.
type SharedLu = std::sync::Arc<Lu<usize, f64>>;

/// A numeric factor and the tangent it was made from.
struct Factor {
    departing: Vec<usize>,
    tangents: Vec<[[f64; 2]; 2]>,
    lu: SharedLu,
    /// Made in the current time step (`begin_step`): usable as a preconditioner.
    within_step: bool,
}

/// Degrees of freedom [2a, 2a+1, 2b, 2b+1] of spring `s` and the coefficients of its
/// normal and shear directions on them (elongation = direction · u).
pub(crate) fn directions(model: &MechModel, s: usize) -> ([usize; 4], [[f64; 4]; 2]) {
    let sp = &model.springs[s];
    let [a, b] = sp.nodes.map(|x| x as usize);
    let (n, t) = (sp.normal, sp.tangent());
    (
        [2 * a, 2 * a + 1, 2 * b, 2 * b + 1],
        [[-n[0], -n[1], n[0], n[1]], [-t[0], -t[1], t[0], t[1]]],
    )
}

/// Entries (row dof, column dof, value) of spring `s` with law tangent `d`, in the fixed
/// order every emission of that spring follows: V D Vᵀ over its four degrees of freedom.
pub(crate) fn spring_entries(
    model: &MechModel,
    s: usize,
    d: [[f64; 2]; 2],
    mut emit: impl FnMut(usize, usize, f64),
) {
    let (dofs, v) = directions(model, s);
    for r in 0..4 {
        for c in 0..4 {
            let mut value = 0.0;
            for a in 0..2 {
                for b in 0..2 {
                    value += v[a][r] * d[a][b] * v[b][c];
                }
            }
            emit(dofs[r], dofs[c], value);
        }
    }
}

impl SparseTangent {
    /// The pattern of K₀ over the free degrees of freedom and its symbolic LU.
    pub(crate) fn new(model: &MechModel) -> Result<Self, MechError> {
        let n = model.dof_count();
        let mut eq = vec![usize::MAX; n];
        let mut neq = 0;
        for (i, e) in eq.iter_mut().enumerate() {
            if !model.fixed.contains(&i) {
                *e = neq;
                neq += 1;
            }
        }
        // Entries in emission order (fixed degrees of freedom left out): the triangles,
        // then the springs, each remembering where its entries start.
        let mut pairs = Vec::new();
        let mut bonded = Vec::new();
        let put = |pairs: &mut Vec<Pair<usize, usize>>,
                   bonded: &mut Vec<f64>,
                   i: usize,
                   j: usize,
                   v: f64| {
            let (ri, rj) = (eq[i], eq[j]);
            if ri != usize::MAX && rj != usize::MAX {
                pairs.push(Pair { row: ri, col: rj });
                bonded.push(v);
            }
        };
        for t in 0..model.mesh.triangles.len() {
            let k = model.element_stiffness(t);
            for r in 0..6 {
                for c in 0..6 {
                    put(&mut pairs, &mut bonded, 6 * t + r, 6 * t + c, k[r][c]);
                }
            }
        }
        let mut spring_start = vec![0; model.springs.len()];
        for (s, sp) in model.springs.iter().enumerate() {
            spring_start[s] = bonded.len();
            spring_entries(model, s, [[sp.kn, 0.0], [0.0, sp.ks]], |i, j, v| {
                put(&mut pairs, &mut bonded, i, j, v)
            });
        }
        let err = |e: &dyn std::fmt::Debug| MechError::Factorization(format!("{e:?}"));
        let (symbolic, argsort) =
            SymbolicSparseColMat::try_new_from_indices(neq, neq, &pairs).map_err(|e| err(&e))?;
        let lu_symbolic = SymbolicLu::try_new(symbolic.as_ref()).map_err(|e| err(&e))?;
        Ok(Self {
            eq,
            neq,
            symbolic,
            argsort,
            lu_symbolic,
            bonded,
            spring_start,
            key: (model.dof_count(), model.springs.len()),
            last: None,
            border: None,
        })
    }

    /// The tangent with the springs `departing` given their law tangents `tangents` (the
    /// others bonded), over the free degrees of freedom.
    fn matrix(
        &self,
        model: &MechModel,
        departing: &[usize],
        tangents: &[[[f64; 2]; 2]],
    ) -> Result<SparseColMat<usize, f64>, MechError> {
        let mut values = self.bonded.clone();
        let eq = &self.eq;
        for (&s, &d) in departing.iter().zip(tangents) {
            let mut at = self.spring_start[s];
            spring_entries(model, s, d, |i, j, v| {
                if eq[i] != usize::MAX && eq[j] != usize::MAX {
                    values[at] = v;
                    at += 1;
                }
            });
        }
        SparseColMat::<usize, f64>::new_from_argsort(self.symbolic.clone(), &self.argsort, &values)
            .map_err(|e| MechError::Factorization(format!("{e:?}")))
    }

    /// The numeric LU of the tangent ([`Self::matrix`]), and whether it was factorised
    /// now (not the last factor reused: equal to the bit). `None` when it is singular.
    pub(crate) fn factor(
        &mut self,
        model: &MechModel,
        departing: &[usize],
        tangents: &[[[f64; 2]; 2]],
    ) -> Result<Option<(SharedLu, bool)>, MechError> {
        if let Some(f) = &self.last {
            if f.departing == departing && f.tangents == tangents {
                return Ok(Some((f.lu.clone(), false)));
            }
        }
        let j = self.matrix(model, departing, tangents)?;
        faer::set_global_parallelism(faer::Par::rayon(FACTOR_TASKS));
        let Ok(lu) = Lu::try_new_with_symbolic(self.lu_symbolic.clone(), j.as_ref()) else {
            return Ok(None);
        };
        let lu = std::sync::Arc::new(lu);
        self.last = Some(Factor {
            departing: departing.to_vec(),
            tangents: tangents.to_vec(),
            lu: lu.clone(),
            within_step: true,
        });
        Ok(Some((lu, true)))
    }

    /// Forgets the last factor's use as a preconditioner (`correction`): called at the
    /// start of each time step, so that a step's corrections depend on its start state
    /// alone (a resumed run starts each step as the first run did). A factor equal to the
    /// bit is still reused.
    pub(crate) fn begin_step(&mut self) {
        if let Some(f) = &mut self.last {
            f.within_step = false;
        }
    }

    /// J⁻¹ B for the columns of B over all degrees of freedom (rows of fixed ones are
    /// ignored), the result over all of them (zero at fixed ones), in blocks of
    /// `RHS_BLOCK` columns.
    pub(crate) fn back_substitute(
        &self,
        lu: &Lu<usize, f64>,
        b: faer::MatRef<'_, f64>,
    ) -> Mat<f64> {
        let mut out = Mat::<f64>::zeros(b.nrows(), b.ncols());
        faer::set_global_parallelism(faer::Par::rayon(FACTOR_TASKS));
        let mut start = 0;
        while start < b.ncols() {
            let width = RHS_BLOCK.min(b.ncols() - start);
            let mut rhs = Mat::<f64>::zeros(self.neq, width);
            for j in 0..width {
                for (i, &e) in self.eq.iter().enumerate() {
                    if e != usize::MAX {
                        rhs[(e, j)] = b[(i, start + j)];
                    }
                }
            }
            let x = lu.solve(&rhs);
            for j in 0..width {
                for (i, &e) in self.eq.iter().enumerate() {
                    if e != usize::MAX {
                        out[(i, start + j)] = x[(e, j)];
                    }
                }
            }
            start += width;
        }
        out
    }

    /// J⁻¹ r for one vector over all degrees of freedom.
    pub(crate) fn back_substitute_vec(&self, lu: &Lu<usize, f64>, r: &[f64]) -> Vec<f64> {
        let x = self.back_substitute(lu, faer::ColRef::from_slice(r).as_mat());
        (0..r.len()).map(|i| x[(i, 0)]).collect()
    }
}

/// Counters a sparse solve adds to (the implicit solver's totals).
#[derive(Debug, Default, Clone, Copy)]
pub(crate) struct Work {
    pub factorizations: usize,
    pub solves: usize,
    pub krylov_iterations: usize,
}

impl SparseTangent {
    /// The springs that depart from the bonded law and their Newton tangents at `u`
    /// (`implicit::newton_tangent`, with the sliding springs' shear floor when
    /// `slip_stiffness`).
    fn tangents(
        model: &MechModel,
        state: &MechState,
        departing: &[usize],
        u: &[f64],
        slip_stiffness: bool,
    ) -> Vec<[[f64; 2]; 2]> {
        departing
            .iter()
            .map(|&s| {
                let kin = spring_kinematics(model, state, u, s);
                newton_tangent(model, state, s, kin, slip_stiffness)
            })
            .collect()
    }

    /// The Newton correction J⁻¹ r at the state's u: with the exact tangents, or, when
    /// they make J singular or the correction non-finite, with the sliding springs'
    /// shear floor (as the condensed Newton does). `None` when neither gives one.
    fn correction(
        &mut self,
        model: &MechModel,
        state: &MechState,
        departing: &[usize],
        r: &[f64],
        work: &mut Work,
    ) -> Result<Option<Vec<f64>>, MechError> {
        for stiff in [false, true] {
            let tangents = Self::tangents(model, state, departing, &state.u, stiff);
            if let Some(du) = self.preconditioned(model, departing, &tangents, r, work)? {
                return Ok(Some(du));
            }
            let Some((lu, fresh)) = self.factor(model, departing, &tangents)? else {
                continue;
            };
            work.factorizations += usize::from(fresh);
            work.solves += 1;
            let du = self.back_substitute_vec(&lu, r);
            if du.iter().all(|x| x.is_finite()) {
                return Ok(Some(du));
            }
        }
        Ok(None)
    }

    /// The factor of the exact Newton tangent at the state's u ([`Self::factor`]).
    fn factor_at(
        &mut self,
        model: &MechModel,
        state: &MechState,
    ) -> Result<Option<(SharedLu, bool)>, MechError> {
        let (departing, tangents) = self.current_tangent(model, state);
        self.factor(model, &departing, &tangents)
    }

    /// The springs that depart from the bonded law at the state and their exact Newton
    /// tangents at its u.
    fn current_tangent(
        &self,
        model: &MechModel,
        state: &MechState,
    ) -> (Vec<usize>, Vec<[[f64; 2]; 2]>) {
        let departing: Vec<usize> = (0..model.springs.len())
            .filter(|&s| departs(state, s))
            .collect();
        let tangents = Self::tangents(model, state, &departing, &state.u, false);
        (departing, tangents)
    }

    /// J⁻¹ r by GMRES with the step's last factor as preconditioner, when it was made
    /// for the same departing springs with other tangents ([`super::krylov::gmres`]); `None` when there is
    /// none or GMRES does not converge.
    fn preconditioned(
        &self,
        model: &MechModel,
        departing: &[usize],
        tangents: &[[[f64; 2]; 2]],
        r: &[f64],
        work: &mut Work,
    ) -> Result<Option<Vec<f64>>, MechError> {
        let Some(f) = self
            .last
            .as_ref()
            .filter(|f| f.within_step && f.departing == departing && f.tangents != tangents)
        else {
            return Ok(None);
        };
        let j = self.matrix(model, departing, tangents)?;
        let b: Vec<f64> = (0..r.len())
            .filter(|&i| self.eq[i] != usize::MAX)
            .map(|i| r[i])
            .collect();
        faer::set_global_parallelism(faer::Par::rayon(FACTOR_TASKS));
        // J z, and M⁻¹ v with the held factor M, on the free degrees of freedom.
        let apply = |z: &[f64]| {
            let mut w = faer::Mat::<f64>::zeros(z.len(), 1);
            faer::sparse::linalg::matmul::sparse_dense_matmul(
                w.as_mut(),
                faer::Accum::Replace,
                j.as_ref(),
                faer::ColRef::from_slice(z).as_mat(),
                1.0,
                faer::Par::Seq,
            );
            (0..z.len()).map(|i| w[(i, 0)]).collect::<Vec<f64>>()
        };
        let precondition = |v: &[f64]| {
            let x = f.lu.solve(faer::ColRef::from_slice(v).as_mat());
            (0..v.len()).map(|i| x[(i, 0)]).collect::<Vec<f64>>()
        };
        let Some((x, iterations)) = super::krylov::gmres(apply, precondition, &b) else {
            return Ok(None);
        };
        work.krylov_iterations += iterations;
        work.solves += iterations + 1;
        let mut du = vec![0.0; r.len()];
        for (i, &e) in self.eq.iter().enumerate() {
            if e != usize::MAX {
                du[i] = x[e];
            }
        }
        Ok(Some(du))
    }

    /// Newton on the force residual in the whole mesh's displacements, the sparse
    /// tangent refactored when it changed (or its correction preconditioned by the
    /// step's last factor, `preconditioned`), with the same line search, slip-reversal
    /// limit and stopping rule as the condensed Newton (`ImplicitSolver::solve`): it
    /// aims at `AIM` of the tolerance and accepts the tolerance once an iteration stops
    /// gaining. The relaxation retry of the condensed path has no counterpart here.
    pub(crate) fn solve(
        &mut self,
        model: &MechModel,
        state: &mut MechState,
        loads: &Loads,
        work: &mut Work,
    ) -> Result<SolveReport, MechError> {
        let n = model.dof_count();
        let tol = model.settings.implicit_tolerance;
        let start = SolveStart::new(model, state, loads, tol);
        let (f_ext, target, reference) = (&start.f_ext, start.target, start.reference);
        let aim = super::target_residual(reference, f_ext, AIM * tol);
        let factorizations_before = work.factorizations;
        let departing: Vec<usize> = (0..model.springs.len())
            .filter(|&s| departs(state, s))
            .collect();
        let mut r = vec![0.0; n];
        let mut trial_r = vec![0.0; n];
        let mut trial_u = vec![0.0; n];
        let mut rn = residual(model, state, &state.u, f_ext, &mut r);
        let mut last = f64::INFINITY;
        let mut iterations = 0;
        loop {
            if !rn.is_finite() {
                return Err(non_finite(&r, iterations));
            }
            if converged(rn, aim, target, last) {
                let factorizations = work.factorizations - factorizations_before;
                return Ok(start.report(iterations, rn, factorizations));
            }
            if iterations >= model.settings.implicit_max_iterations {
                break;
            }
            iterations += 1;
            let Some(du) = self.correction(model, state, &departing, &r, work)? else {
                break;
            };
            let mut alpha = slip_reversal_limit(
                model,
                state,
                departing.iter().map(|&s| {
                    let (dofs, v) = directions(model, s);
                    let dsh: f64 = (0..4).map(|k| v[1][k] * du[dofs[k]]).sum();
                    (s, spring_kinematics(model, state, &state.u, s), dsh)
                }),
            );
            for attempt in 0..7 {
                for ((t, u), d) in trial_u.iter_mut().zip(&state.u).zip(&du) {
                    *t = u + alpha * d;
                }
                let trial = residual(model, state, &trial_u, f_ext, &mut trial_r);
                if trial < (1.0 - 1e-4 * alpha) * rn || trial <= target || attempt == 6 {
                    last = rn;
                    rn = trial;
                    std::mem::swap(&mut state.u, &mut trial_u);
                    std::mem::swap(&mut r, &mut trial_r);
                    break;
                }
                alpha *= 0.5;
            }
        }
        if rn <= target {
            let factorizations = work.factorizations - factorizations_before;
            return Ok(start.report(iterations, rn, factorizations));
        }
        Err(MechError::NotConverged {
            solver: SolverKind::Implicit,
            iterations,
            residual: rn / reference,
        })
    }

    /// Elongations `probes` under the unit loads `loads` with the Newton tangent at the
    /// state's u (see `ImplicitSolver::elongation_compliance`): one factorisation and one
    /// block of back-substitutions per `RHS_BLOCK` loads. Non-finite entries when the
    /// tangent is singular.
    pub(crate) fn elongation_compliance(
        &mut self,
        model: &MechModel,
        state: &MechState,
        loads: &[Vec<(usize, f64)>],
        probes: &[(usize, usize)],
        work: &mut Work,
    ) -> Result<Mat<f64>, MechError> {
        let mut out = Mat::<f64>::zeros(probes.len(), loads.len());
        let Some((lu, fresh)) = self.factor_at(model, state)? else {
            out.fill(f64::NAN);
            return Ok(out);
        };
        work.factorizations += usize::from(fresh);
        let probe_dirs: Vec<([usize; 4], [f64; 4])> = probes
            .iter()
            .map(|&(s, component)| {
                let (dofs, v) = directions(model, s);
                (dofs, v[component.min(1)])
            })
            .collect();
        let ndof = model.dof_count();
        for first in (0..loads.len()).step_by(RHS_BLOCK) {
            let block = &loads[first..(first + RHS_BLOCK).min(loads.len())];
            let mut b = Mat::<f64>::zeros(ndof, block.len());
            for (c, load) in block.iter().enumerate() {
                for &(s, w) in load {
                    let (dofs, v) = directions(model, s);
                    for k in 0..4 {
                        b[(dofs[k], c)] += w * v[0][k];
                    }
                }
            }
            let x = self.back_substitute(&lu, b.as_ref());
            work.solves += block.len();
            for c in 0..block.len() {
                for (p, (dofs, v)) in probe_dirs.iter().enumerate() {
                    out[(p, first + c)] = (0..4).map(|k| v[k] * x[(dofs[k], c)]).sum();
                }
            }
        }
        Ok(out)
    }

    /// J X = B with the Newton tangent at the state's u (`ImplicitSolver::solve_tangent`).
    pub(crate) fn solve_tangent(
        &mut self,
        model: &MechModel,
        state: &MechState,
        b: faer::MatRef<'_, f64>,
        work: &mut Work,
    ) -> Result<Mat<f64>, MechError> {
        let Some((lu, fresh)) = self.factor_at(model, state)? else {
            return Err(MechError::Factorization("singular tangent".into()));
        };
        work.factorizations += usize::from(fresh);
        work.solves += b.ncols();
        Ok(self.back_substitute(&lu, b))
    }
}
