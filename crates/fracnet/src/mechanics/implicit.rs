//! Implicit quasi-static solver.
//!
//! With every spring's regime frozen (bonded, open, sticking, sliding) the FDEM system is
//! linear and symmetric positive definite: K Δu = r with K = Σ_e A Bᵀ D B + Σ_s (spring
//! blocks), r = f_ext − f_int(u). The solver iterates
//!
//! 1. r = f_ext − f_int(u) (the same force routine as dynamic relaxation);
//! 2. regimes at u; if they differ from those of the cached factor in more than
//!    `REUSE_OUTDATED_SPRINGS` springs, refill K's values on the fixed sparsity pattern
//!    and refactor (the symbolic analysis with its fill-reducing ordering is computed once
//!    per model);
//! 3. u += K⁻¹ r — or, when springs slide or the kept factor is out of date in a few
//!    springs, u += J⁻¹ r by GMRES on the exact tangent J with the factor as
//!    preconditioner (refactored if GMRES does not converge). Measured on
//!    `scenarios/smoke.toml`: 358 → 156 factorisations and 53 → 35 s, the same steps and
//!    iterations; with 12 springs allowed the run took another path (43 steps, 75 s);
//!
//! until ‖r‖ ≤ tol · ‖r(u = 0)‖: an active-set (semi-smooth Newton) loop on the contact
//! and failure states, with a backtracking line search and the sliding-reversal cut
//! (`slip_reversal_step`). A bonded system converges in one step; the factor is reused
//! across load changes while no spring changes regime. K itself stays symmetric (the
//! friction force's dependence on the normal gap is only in the exact tangent product).

use super::{
    residual, spring_kinematics, spring_law, Loads, MechError, MechModel, MechState, Regime,
    SolveReport, SolveStart, SolverKind,
};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{Argsort, Pair, SparseColMat, SymbolicSparseColMat};

/// The sparsity pattern and its symbolic factorisation, made once per model.
struct Pattern {
    /// Equation index of each degree of freedom (`usize::MAX` for fixed ones).
    /// Shared so that a solve can hold it while it refactors.
    eq: std::sync::Arc<[usize]>,
    neq: usize,
    symbolic: SymbolicSparseColMat<usize>,
    argsort: Argsort<usize>,
    llt_symbolic: SymbolicLlt<usize>,
    /// Number of triplet slots the value loop must fill.
    slots: usize,
    /// Identity of the model the pattern belongs to (DOF count and spring count).
    key: (usize, usize),
}

/// A numeric factor and the spring states it was made for.
struct Factor {
    regimes: Vec<Regime>,
    epoch: u64,
    /// Contact stiffness of each sticking or sliding spring inside the contact band (0
    /// for the others), N/m per m.
    band_stiffness: Vec<f64>,
    llt: Llt<usize, f64>,
}

/// Relative change of a contact-band spring's stiffness that makes the factor stale.
/// Inside the C¹ band the stiffness rises linearly with the overlap; a factor kept while
/// it changes turns Newton into a linearly converging iteration (measured on a
/// pressurised flaw under 0.5 MPa closure: contraction 0.47 per iteration in the coupled
/// loop), while refactoring for every small change costs a factorisation per iteration.
const BAND_STIFFNESS_CHANGE: f64 = 0.1;

/// Sparse-Cholesky solver with a cached factor.
#[derive(Default)]
pub struct ImplicitSolver {
    pattern: Option<Pattern>,
    factor: Option<Factor>,
    /// Factorisations over all solves.
    pub total_factorizations: usize,
    /// Linear solves over all solves.
    pub total_solves: usize,
}

impl ImplicitSolver {
    fn ensure_pattern(&mut self, model: &MechModel) -> Result<(), MechError> {
        let key = (model.dof_count(), model.springs.len());
        if self.pattern.as_ref().is_none_or(|p| p.key != key) {
            self.factor = None;
            self.pattern = Some(build_pattern(model)?);
        }
        Ok(())
    }

    /// Regimes of all springs at `state.u`.
    fn regimes(model: &MechModel, state: &MechState) -> Vec<Regime> {
        (0..model.springs.len())
            .map(|s| {
                let (g, sh) = spring_kinematics(model, state, &state.u, s);
                spring_law(model, state, s, g, sh).2
            })
            .collect()
    }

    /// Makes the cached factor the tangent at `state` unless it already is (same
    /// regimes and stiffness epoch, contact-band stiffnesses within
    /// `BAND_STIFFNESS_CHANGE`). Returns whether it factorised.
    pub fn refactor_if_stale(
        &mut self,
        model: &MechModel,
        state: &MechState,
    ) -> Result<bool, MechError> {
        Ok(self.refresh(model, state, 0)?.0)
    }

    /// Like [`Self::refactor_if_stale`], but keeps a factor that differs from the tangent
    /// at `state` in at most `reuse` springs (same stiffness epoch). Returns whether it
    /// factorised, how many springs the kept factor has out of date, and the regimes at
    /// `state`.
    fn refresh(
        &mut self,
        model: &MechModel,
        state: &MechState,
        reuse: usize,
    ) -> Result<(bool, usize, Vec<Regime>), MechError> {
        self.ensure_pattern(model)?;
        let regimes = Self::regimes(model, state);
        let band: Vec<f64> = (0..model.springs.len())
            .map(|s| match regimes[s] {
                Regime::Stick | Regime::Slip => {
                    let sp = &model.springs[s];
                    let (g, _) = spring_kinematics(model, state, &state.u, s);
                    let b = super::contact_band(model, sp);
                    if g >= -b {
                        super::contact_stiffness(sp.kn, g, b)
                    } else {
                        0.0
                    }
                }
                _ => 0.0,
            })
            .collect();
        let outdated = self.factor.as_ref().and_then(|f| {
            (f.epoch == state.stiffness_epoch).then(|| {
                (0..regimes.len())
                    .filter(|&s| {
                        let (a, b) = (f.band_stiffness[s], band[s]);
                        f.regimes[s] != regimes[s]
                            || (a - b).abs() > BAND_STIFFNESS_CHANGE * a.abs().max(b.abs())
                    })
                    .count()
            })
        });
        if let Some(count) = outdated.filter(|&c| c <= reuse) {
            return Ok((false, count, regimes));
        }
        let pattern = self.pattern.as_ref().unwrap();
        let values = stiffness_values(model, state, &regimes, pattern);
        let k = SparseColMat::<usize, f64>::new_from_argsort(
            pattern.symbolic.clone(),
            &pattern.argsort,
            &values,
        )
        .map_err(|e| MechError::Factorization(format!("{e:?}")))?;
        faer::set_global_parallelism(faer::Par::rayon(FACTOR_TASKS));
        let llt =
            Llt::try_new_with_symbolic(pattern.llt_symbolic.clone(), k.as_ref(), faer::Side::Lower)
                .map_err(|e| MechError::Factorization(format!("{e:?}")))?;
        self.factor = Some(Factor {
            regimes: regimes.clone(),
            epoch: state.stiffness_epoch,
            band_stiffness: band,
            llt,
        });
        self.total_factorizations += 1;
        Ok((true, 0, regimes))
    }

    /// Solves for equilibrium; see the module documentation.
    pub fn solve(
        &mut self,
        model: &MechModel,
        state: &mut MechState,
        loads: &Loads,
    ) -> Result<SolveReport, MechError> {
        let n = model.dof_count();
        let start = SolveStart::new(model, state, loads, model.settings.implicit_tolerance);
        let (f_ext, target, reference) = (&start.f_ext, start.target, start.reference);
        let mut r = vec![0.0; n];
        faer::set_global_parallelism(faer::Par::rayon(FACTOR_TASKS));
        self.ensure_pattern(model)?;
        let mut factorizations = 0;
        let mut rel = f64::INFINITY;
        for it in 0..=model.settings.implicit_max_iterations {
            let rn = residual(model, state, &state.u, f_ext, &mut r);
            rel = rn / reference;
            if !rn.is_finite() {
                let dof = r.iter().position(|x| !x.is_finite()).unwrap_or(0);
                return Err(MechError::NonFinite {
                    dof,
                    node: dof / 2,
                    iterations: it,
                });
            }
            if rn <= target {
                return Ok(start.report(it, rn, factorizations));
            }
            if it == model.settings.implicit_max_iterations {
                break;
            }
            let (mut fresh, mut outdated, regimes) =
                self.refresh(model, state, REUSE_OUTDATED_SPRINGS)?;
            let pattern = self.pattern.as_ref().unwrap();
            let (eq, neq) = (std::sync::Arc::clone(&pattern.eq), pattern.neq);
            let eq = &eq[..];
            let sliding = regimes.contains(&Regime::Slip);
            let mut du: Option<Vec<f64>> = None;
            while du.is_none() {
                if fresh {
                    factorizations += 1;
                }
                let llt = &self.factor.as_ref().unwrap().llt;
                du = if sliding || outdated > 0 {
                    // K leaves out the friction force's dependence on the normal gap,
                    // and with it Newton's quadratic convergence; with many sliding
                    // springs the plain iteration u += K⁻¹ r cycles (measured: a 3-cycle
                    // at ‖r‖ ≈ 0.1 of the load on a pumped flaw with four sliding
                    // springs). GMRES on the exact tangent with K as preconditioner gives
                    // the Newton correction.
                    // A factor kept out of date (`REUSE_OUTDATED_SPRINGS`) preconditions
                    // the same iteration; refactored when GMRES does not converge with it.
                    let (k, solves) = newton_krylov(model, state, &r, eq, neq, llt);
                    self.total_solves += solves;
                    if k.relative_residual > KRYLOV_TOLERANCE && outdated > 0 {
                        self.refactor_if_stale(model, state)?;
                        (fresh, outdated) = (true, 0);
                        None
                    } else {
                        Some(k.x)
                    }
                } else {
                    self.total_solves += 1;
                    let mut rhs = faer::Col::<f64>::zeros(neq);
                    for i in 0..n {
                        if eq[i] != usize::MAX {
                            rhs[eq[i]] = r[i];
                        }
                    }
                    let x = llt.solve(&rhs);
                    Some((0..neq).map(|i| x[i]).collect())
                };
            }
            let du = du.unwrap();
            // Backtracking line search on ‖r‖: a full step is taken when it reduces the
            // residual; otherwise the step is halved (up to 6 times). Piecewise-linear
            // contact laws can make full Newton steps cycle between two regime sets.
            let base = state.u.clone();
            // A sliding spring is not carried through its stick cone (`slip_reversal_step`).
            let mut alpha = slip_reversal_step(model, state, &regimes, eq, &du);
            for attempt in 0..7 {
                for i in 0..n {
                    state.u[i] = if eq[i] != usize::MAX {
                        base[i] + alpha * du[eq[i]]
                    } else {
                        base[i]
                    };
                }
                if attempt == 6 {
                    break;
                }
                let trial = residual(model, state, &state.u, f_ext, &mut r);
                if trial < (1.0 - 1e-4 * alpha) * rn || trial <= target {
                    break;
                }
                alpha *= 0.5;
            }
        }
        Err(MechError::NotConverged {
            solver: SolverKind::Implicit,
            iterations: model.settings.implicit_max_iterations,
            residual: rel,
        })
    }
}

/// J v on the free DOFs (`eq` maps DOFs to equations), with two full-size buffers.
fn free_tangent_product(
    model: &MechModel,
    state: &MechState,
    eq: &[usize],
    v: &[f64],
    out: &mut [f64],
    (vf, jv): &mut (Vec<f64>, Vec<f64>),
) {
    for (i, &e) in eq.iter().enumerate() {
        vf[i] = if e != usize::MAX { v[e] } else { 0.0 };
    }
    super::tangent_product(model, state, &state.u, vf, jv);
    for (i, &e) in eq.iter().enumerate() {
        if e != usize::MAX {
            out[e] = jv[i];
        }
    }
}

/// Longest fraction of the Newton correction `du` (free DOFs) that takes no sliding spring
/// past the centre of its stick cone. A sliding spring's tangent has no shear stiffness,
/// so the correction can carry it through the cone (width 2 μ|F_n|/k_s, 1e-7 m for a
/// shut flaw under 40 MPa) into sliding the other way: measured on the pumped Table 3
/// flaws, the friction force of one spring flipped ±4e5 N/m on every iteration and the
/// residual 2-cycled at 1e-2 of the load for 100 iterations. Stopped at the centre, the
/// spring is next iterated as sticking, with its true stiffness.
fn slip_reversal_step(
    model: &MechModel,
    state: &MechState,
    regimes: &[Regime],
    eq: &[usize],
    du: &[f64],
) -> f64 {
    let mut moved = state.u.clone();
    for (i, &e) in eq.iter().enumerate() {
        if e != usize::MAX {
            moved[i] += du[e];
        }
    }
    let mut alpha = 1.0f64;
    for (s, r) in regimes.iter().enumerate() {
        if *r != Regime::Slip {
            continue;
        }
        let slip = state.springs[s].slip;
        let t0 = spring_kinematics(model, state, &state.u, s).1 - slip;
        let t1 = spring_kinematics(model, state, &moved, s).1 - slip;
        if t0 * t1 < 0.0 {
            alpha = alpha.min(t0 / (t0 - t1));
        }
    }
    alpha
}

/// Springs whose stiffness may be out of date in a kept factor during an equilibrium
/// iteration (GMRES on the exact tangent, the kept factor as preconditioner, converges in
/// about one iteration per changed stiffness entry); more, and the tangent is refactored.
const REUSE_OUTDATED_SPRINGS: usize = 4;

/// GMRES iterations allowed per Newton correction, and the relative residual they aim for.
const KRYLOV_ITERATIONS: usize = 30;
const KRYLOV_TOLERANCE: f64 = 1e-4;

/// The Newton correction J du = r (restricted to free DOFs) by GMRES with the factor of K
/// as right preconditioner and the exact tangent product J v (`tangent_product`: K plus
/// the friction–normal coupling of sliding springs). Finite differences of the residual
/// were tried first: with a step √ε_mach ‖u‖ they straddle the kinks of barely closed or
/// barely sliding springs (gaps of 1e-11 m against a step of 1e-10 m) and Newton then
/// crept at 0.7 % per iteration (measured on a pumped flaw at ‖r‖ = 7e-9 of the load).
/// Returns the correction and the number of factor solves.
fn newton_krylov(
    model: &MechModel,
    state: &MechState,
    r0: &[f64],
    eq: &[usize],
    neq: usize,
    llt: &Llt<usize, f64>,
) -> (super::krylov::Krylov, usize) {
    let n = r0.len();
    let mut b = vec![0.0; neq];
    for i in 0..n {
        if eq[i] != usize::MAX {
            b[eq[i]] = r0[i];
        }
    }
    let mut buffers = (vec![0.0; n], vec![0.0; n]);
    let mut solves = 0;
    let apply =
        |v: &[f64], out: &mut [f64]| free_tangent_product(model, state, eq, v, out, &mut buffers);
    let precondition = |v: &[f64]| {
        solves += 1;
        let x = llt.solve(faer::Col::<f64>::from_fn(neq, |i| v[i]));
        (0..neq).map(|i| x[i]).collect::<Vec<f64>>()
    };
    let k = super::krylov::gmres(apply, precondition, &b, KRYLOV_TOLERANCE, KRYLOV_ITERATIONS);
    (k, solves)
}

impl ImplicitSolver {
    /// Solves J X = B with the true tangent J at `state` (`tangent_product`): the factor's
    /// solution when no spring slides (then K is J up to the contact-band refresh rule),
    /// otherwise each column by GMRES preconditioned with the factor. Same conventions as
    /// [`Self::solve_tangent`].
    pub fn solve_true_tangent(
        &self,
        model: &MechModel,
        state: &MechState,
        b: faer::MatRef<'_, f64>,
    ) -> Option<faer::Mat<f64>> {
        let factor = self.factor.as_ref()?;
        if !factor.regimes.contains(&Regime::Slip) {
            return self.solve_tangent(b);
        }
        let pattern = self.pattern.as_ref()?;
        let (eq, neq, n) = (&pattern.eq, pattern.neq, b.nrows());
        let mut out = faer::Mat::<f64>::zeros(n, b.ncols());
        let mut buffers = (vec![0.0; n], vec![0.0; n]);
        for j in 0..b.ncols() {
            let mut rhs = vec![0.0; neq];
            for i in 0..n {
                if eq[i] != usize::MAX {
                    rhs[eq[i]] = b[(i, j)];
                }
            }
            let apply = |v: &[f64], o: &mut [f64]| {
                free_tangent_product(model, state, eq, v, o, &mut buffers)
            };
            let precondition = |v: &[f64]| {
                let x = factor.llt.solve(faer::Col::<f64>::from_fn(neq, |i| v[i]));
                (0..neq).map(|i| x[i]).collect::<Vec<f64>>()
            };
            let k = super::krylov::gmres(
                apply,
                precondition,
                &rhs,
                KRYLOV_TOLERANCE,
                KRYLOV_ITERATIONS,
            );
            for i in 0..n {
                if eq[i] != usize::MAX {
                    out[(i, j)] = k.x[eq[i]];
                }
            }
        }
        Some(out)
    }

    /// Solves K X = B with the factor of the last solve (the tangent at its final
    /// regimes, contact-band stiffnesses to `BAND_STIFFNESS_CHANGE`).
    /// B and X run over all degrees of freedom: rows of fixed ones are ignored in B and
    /// zero in X. `None` before the first factorisation.
    pub fn solve_tangent(&self, b: faer::MatRef<'_, f64>) -> Option<faer::Mat<f64>> {
        let pattern = self.pattern.as_ref()?;
        let llt = &self.factor.as_ref()?.llt;
        let eq = &pattern.eq;
        let mut rhs = faer::Mat::<f64>::zeros(pattern.neq, b.ncols());
        for j in 0..b.ncols() {
            for (i, &e) in eq.iter().enumerate() {
                if e != usize::MAX {
                    rhs[(e, j)] = b[(i, j)];
                }
            }
        }
        faer::set_global_parallelism(faer::Par::rayon(FACTOR_TASKS));
        let x = llt.solve(&rhs);
        let mut out = faer::Mat::<f64>::zeros(b.nrows(), b.ncols());
        for j in 0..b.ncols() {
            for (i, &e) in eq.iter().enumerate() {
                if e != usize::MAX {
                    out[(i, j)] = x[(e, j)];
                }
            }
        }
        Some(out)
    }
}

/// Tasks the sparse factorisation splits its work into, whatever the number of threads:
/// with faer's default (one task per thread of the pool) the round-off, and so every
/// displacement's last bits, changed between one and two threads (measured: 136 366 of
/// 136 536 values differed on the a/48 Sneddon mesh); with a fixed split the result is the
/// same bit for bit (`tests/reproducible.rs`).
const FACTOR_TASKS: usize = 2;

/// Shear stiffness kept in K for sliding springs, as a fraction of k_s.
const SLIP_STIFFNESS_FRACTION: f64 = 1e-3;

/// Calls `emit(row, col, value)` for every lower-triangle entry of K in a fixed order;
/// `regimes` gives the spring stiffness (None: unit values for the pattern only).
fn for_each_entry(
    model: &MechModel,
    eq: &[usize],
    springs: Option<(&MechState, &[Regime])>,
    mut emit: impl FnMut(usize, usize, f64),
) {
    let mut put = |i: usize, j: usize, v: f64| {
        let (ri, rj) = (eq[i], eq[j]);
        if ri == usize::MAX || rj == usize::MAX {
            return;
        }
        if ri >= rj {
            emit(ri, rj, v);
        } else {
            emit(rj, ri, v);
        }
    };
    for t in 0..model.mesh.triangles.len() {
        let k = model.element_stiffness(t);
        for r in 0..6 {
            for c in 0..=r {
                put(6 * t + r, 6 * t + c, k[r][c]);
            }
        }
    }
    let eps = model.settings.open_stiffness_fraction;
    for (s, sp) in model.springs.iter().enumerate() {
        let contact_kn = |st: &MechState| {
            let (g, _) = spring_kinematics(model, st, &st.u, s);
            super::contact_stiffness(sp.kn, g, super::contact_band(model, sp)).max(eps * sp.kn)
        };
        let (kn, ks) = match springs.map(|(st, r)| (st, r[s])) {
            None | Some((_, Regime::Bonded)) => (sp.kn, sp.ks),
            Some((st, Regime::Stick)) => (contact_kn(st), sp.ks),
            Some((_, Regime::Open)) => (eps * sp.kn, eps * sp.ks),
            // Sliding: the friction force is known from the normal force, so the true
            // shear tangent is zero. K keeps 1e-3 k_s: with zero, blocks bounded by
            // sliding faces have no stiffness and run away; with the full k_s (500× the
            // elements' stiffness) the iteration contracts by only ~0.2 % per step; at
            // 1e-3 k_s the contraction factor is about k/(k + K_elements) ≈ 1/3.
            Some((st, Regime::Slip)) => (contact_kn(st), SLIP_STIFFNESS_FRACTION * sp.ks),
            Some((st, Regime::Cohesive | Regime::Softening)) => {
                // The zone is linear within a solve: secant stiffness in tension, the
                // contact penalty in compression.
                let (g, _) = spring_kinematics(model, st, &st.u, s);
                let cz = st.springs[s]
                    .cohesive
                    .as_deref()
                    .expect("cohesive regime has a zone");
                let ratio = cz.normal(sp.kn, g).1.max(eps);
                (if g > 0.0 { ratio * sp.kn } else { sp.kn }, ratio * sp.ks)
            }
        };
        let (nv, tv) = (sp.normal, sp.tangent());
        let m = |i: usize, j: usize| kn * nv[i] * nv[j] + ks * tv[i] * tv[j];
        let [a, b] = sp.nodes.map(|x| x as usize);
        let dofs = [2 * a, 2 * a + 1, 2 * b, 2 * b + 1];
        for r in 0..4 {
            for c in 0..=r {
                let sign = if (r < 2) == (c < 2) { 1.0 } else { -1.0 };
                put(dofs[r], dofs[c], sign * m(r % 2, c % 2));
            }
        }
    }
}

fn build_pattern(model: &MechModel) -> Result<Pattern, MechError> {
    let n = model.dof_count();
    let mut eq = vec![0usize; n];
    let mut next = 0;
    for (i, e) in eq.iter_mut().enumerate() {
        if model.fixed.contains(&i) {
            *e = usize::MAX;
        } else {
            *e = next;
            next += 1;
        }
    }
    let mut pairs = Vec::new();
    for_each_entry(model, &eq, None, |r, c, _| {
        pairs.push(Pair { row: r, col: c })
    });
    let (symbolic, argsort) = SymbolicSparseColMat::try_new_from_indices(next, next, &pairs)
        .map_err(|e| MechError::Factorization(format!("{e:?}")))?;
    let llt_symbolic = SymbolicLlt::try_new(symbolic.as_ref(), faer::Side::Lower)
        .map_err(|e| MechError::Factorization(format!("{e:?}")))?;
    Ok(Pattern {
        eq: eq.into(),
        neq: next,
        symbolic,
        argsort,
        llt_symbolic,
        slots: pairs.len(),
        key: (model.dof_count(), model.springs.len()),
    })
}

fn stiffness_values(
    model: &MechModel,
    state: &MechState,
    regimes: &[Regime],
    pattern: &Pattern,
) -> Vec<f64> {
    let mut values = Vec::with_capacity(pattern.slots);
    for_each_entry(model, &pattern.eq, Some((state, regimes)), |_, _, v| {
        values.push(v)
    });
    values
}

/// Assembled stiffness as a dense matrix over all degrees of freedom, fixed ones
/// included: for checking the tangent on small models only.
pub fn dense_stiffness_for_check(
    model: &MechModel,
    state: &MechState,
    regimes: &[Regime],
) -> Vec<Vec<f64>> {
    let n = model.dof_count();
    let eq: Vec<usize> = (0..n).collect();
    let mut k = vec![vec![0.0; n]; n];
    for_each_entry(model, &eq, Some((state, regimes)), |r, c, v| {
        k[r][c] += v;
        if r != c {
            k[c][r] += v;
        }
    });
    k
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A broken interface pressed shut and sheared past its friction limit slides; a
    /// correction that would carry it through its stick cone into sliding the other way is
    /// cut where its elastic shear vanishes, and there the spring sticks.
    #[test]
    fn a_sliding_spring_is_stopped_inside_its_stick_cone() {
        let model = crate::mechanics::test_model(4.0, 4.0, 3, 10e6, 10e6);
        let mut state = MechState::initial(&model);
        state.precut_where(&model, |k| k == 0);
        let s = 0;
        let sp = &model.springs[s];
        let mu = model.strengths[sp.interface as usize]
            .residual_friction_angle_deg
            .to_radians()
            .tan();
        // Slide: elastic shear 10× the cone half-width at the initial (closed) gap.
        let (g0, _) = spring_kinematics(&model, &state, &state.u, s);
        assert!(g0 < 0.0, "the interface must start shut (g = {g0:e})");
        let fnc = super::super::contact_force(sp.kn, g0, super::super::contact_band(&model, sp));
        let cone = mu * (-fnc) / sp.ks;
        let t = sp.tangent();
        let b = sp.nodes[1] as usize;
        let push = 10.0 * cone - state.springs[s].s_offset;
        state.u[2 * b] += push * t[0];
        state.u[2 * b + 1] += push * t[1];
        let regimes = ImplicitSolver::regimes(&model, &state);
        assert_eq!(regimes[s], Regime::Slip);
        // A correction that moves node b back by 30 cone half-widths: to −20.
        let pattern = build_pattern(&model).unwrap();
        let mut du = vec![0.0; pattern.neq];
        for (i, d) in [-30.0 * cone * t[0], -30.0 * cone * t[1]]
            .into_iter()
            .enumerate()
        {
            let e = pattern.eq[2 * b + i];
            assert_ne!(e, usize::MAX, "node b must be free");
            du[e] = d;
        }
        let alpha = slip_reversal_step(&model, &state, &regimes, &pattern.eq, &du);
        assert!((alpha - 1.0 / 3.0).abs() < 1e-9, "alpha {alpha}");
        let mut moved = state.clone();
        for i in 0..2 {
            moved.u[2 * b + i] += alpha * du[pattern.eq[2 * b + i]];
        }
        assert_eq!(ImplicitSolver::regimes(&model, &moved)[s], Regime::Stick);
        // Moving further into the slide is not cut.
        du.iter_mut().for_each(|d| *d = -*d);
        assert_eq!(
            slip_reversal_step(&model, &state, &regimes, &pattern.eq, &du),
            1.0
        );
    }
}
