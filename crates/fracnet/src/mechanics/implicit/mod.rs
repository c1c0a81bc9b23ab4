//! Implicit quasi-static solver: one sparse factor of the bonded mesh, the nonlinearity
//! condensed onto the springs that can change.
//!
//! The triangles are linear and a bonded spring is linear, so the internal force is
//!
//! ```text
//!   f_int(u) = K₀ u + c₀ + V φ(q),   q = Vᵀ u + offsets
//! ```
//!
//! where K₀ is the stiffness of the fully bonded mesh, c₀ its initial-stress force, V the
//! normal and shear directions (δ·n, δ·t of the two nodes) of the *slot* springs — the
//! broken and cohesive ones, the only ones whose law is not the bonded one — and
//! φ_s(q_s) = F_s(q_s) − diag(k_n, k_s) q_s the departure of a slot's law from the bonded
//! law, a 2-vector per slot. K₀ is factorised once per model (sparse Cholesky); the
//! Green's matrix G = Vᵀ K₀⁻¹ V of the slots is kept and grown by one back-substitution
//! per new direction when interfaces break. Equilibrium then reduces to 2m equations in
//! the slots' elongations (m slots):
//!
//! ```text
//!   H(q) = q − q_lin + G φ(q) = 0,   q_lin = Vᵀ u_lin,  u_lin = u + K₀⁻¹ (r(u) + V φ(q(u)))
//! ```
//!
//! solved by Newton on the dense (I + Φ' G), on the rows of the slots whose law departs
//! from the bonded one (`newton_solve`), with a backtracking line search; the mesh
//! displacement follows as u = u_lin − K₀⁻¹ V φ(q). So a solve costs two sparse
//! back-substitutions whatever the regime changes, where refactoring the whole stiffness
//! for every change of contact state cost 52 factorisations per time step on the Table 3
//! case. The true residual of the reconstructed u is checked, and the solve repeated
//! from it when round-off leaves it above the tolerance.
//!
//! Within a time step only the fracture pressures change, and a face pressure on a slot
//! spring loads the mesh along that slot's own normal direction: f = V β. From the u_lin
//! of the step's first (full) solve, another set of pressures moves q_lin by G Δβ, so
//! [`ImplicitSolver::solve_near`] is the condensed Newton alone, with no back-substitution;
//! its solution stays pending in the slots' space (the coupling reads the slot springs'
//! elongations from it) and u is rebuilt by one back-substitution when the step's
//! iteration has converged ([`ImplicitSolver::materialise`]). Measured on the validation
//! case: 530 back-substitutions for 20 s of pumping instead of 2 163.
//!
//! The same factor gives the tangent solves the coupling needs: J = K₀ + V Φ' Vᵀ, with
//! Φ' each slot's tangent less the bonded one (Woodbury), and [`ImplicitSolver::normal_compliance`]
//! the normal elongations of slots under unit normal loads on slots, entirely in the
//! condensed space.
//!
//! The Newton matrix departs from the exact tangent in two documented places
//! ([`newton_tangent`]): a closing spring keeps at least the open residual stiffness, and
//! a sliding spring keeps 1e-3 k_s in shear, so that blocks bounded by sliding faces keep
//! a stiffness.

mod slot_newton;
pub use slot_newton::{SlotCorrection, SlotIterate};

use super::sparse_tangent::{directions, spring_entries, SparseTangent, Work};
pub use super::sparse_tangent::{Border, Correction};
use super::{
    residual, spring_kinematics, spring_law, spring_tangent, Loads, MechError, MechModel,
    MechState, Regime, SolveReport, SolveStart, SolverKind, TangentStrategy,
};
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{Pair, SparseColMat, SymbolicSparseColMat};
use faer::Mat;
use rayon::prelude::*;
use std::collections::HashMap;

/// The factor of the bonded stiffness K₀ over the free degrees of freedom.
struct Base {
    /// Equation index of each degree of freedom (`usize::MAX` for fixed ones).
    eq: Vec<usize>,
    neq: usize,
    llt: Llt<usize, f64>,
    /// Identity of the model the factor belongs to (DOF count and spring count).
    key: (usize, usize),
}

/// The slot springs and their Green's matrix.
struct Slots {
    springs: Vec<usize>,
    /// Slot position of each slot spring.
    index: HashMap<usize, usize>,
    /// G = Vᵀ K₀⁻¹ V, 2m × 2m: rows and columns 2i (normal) and 2i + 1 (shear) of slot i.
    green: Mat<f64>,
}

impl Default for Slots {
    fn default() -> Self {
        Self {
            springs: Vec::new(),
            index: HashMap::new(),
            green: Mat::zeros(0, 0),
        }
    }
}

/// u_lin = K₀⁻¹ (f_ext − c₀) for the loads of a full solve, with the slot weights β of
/// their face pressures (`face_weights`) and their boundary stress. Face pressures on
/// slot springs load the mesh along the slots' own normal directions, f = V β, so for
/// other face pressures on slots, u_lin' = u_lin + K₀⁻¹ V Δβ and q_lin' = q_lin + G Δβ:
/// [`ImplicitSolver::solve_near`] needs no back-substitution until it rebuilds u.
/// A checkpoint carries it (`ImplicitSolver::anchor`): a full solve that finds the state
/// already in equilibrium keeps the anchor of an earlier one, and the steps after it
/// start from that anchor.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Anchor {
    u_lin: Vec<f64>,
    beta: HashMap<usize, f64>,
    boundary_stress: super::Stress,
}

/// An equilibrium of [`ImplicitSolver::solve_near`] kept in the slots' space:
/// u = u_lin + K₀⁻¹ V x (x = Δβ − ψ, per slot at the time) and the slots' elongations q
/// there. The state's u is rebuilt from it only when the whole mesh is needed
/// ([`ImplicitSolver::materialise`]); in between, the slots' kinematics come from q.
#[derive(Clone)]
pub struct Pending {
    x: Vec<f64>,
    q: Vec<f64>,
}

/// What [`ImplicitSolver::snapshot`] saves: the anchor and the pending solution.
#[derive(Clone)]
pub struct Snapshot {
    anchor: Option<std::sync::Arc<Anchor>>,
    pending: Option<Pending>,
}

/// Sparse-Cholesky solver of the bonded mesh with the slots condensed; see the module
/// documentation.
#[derive(Default)]
pub struct ImplicitSolver {
    base: Option<Base>,
    slots: Slots,
    /// The bonded mesh's response to the loads of the last full solve (`Anchor`).
    anchor: Option<std::sync::Arc<Anchor>>,
    /// A solution of [`Self::solve_near`] not yet written into the state's u.
    pending: Option<Pending>,
    /// Factorisations over all solves (one per model).
    pub total_factorizations: usize,
    /// Sparse back-substitutions (columns) over all solves.
    pub total_solves: usize,
    /// GMRES iterations of the sparse tangent's preconditioned corrections.
    pub total_krylov_iterations: usize,
    /// The springs made slots, batch by batch, in order: the Green's matrix's round-off
    /// depends on how its columns were added, so a restored run replays them
    /// (`replay_slots`) to continue bit for bit.
    slot_batches: Vec<Vec<usize>>,
    /// When set, a Newton correction whose line search finds no decrease is followed by
    /// initial-stiffness iterations (`relax`); the coupling sets it for one step's last
    /// retry ([`Self::set_relaxation`]).
    relaxation: bool,
    /// The sparse tangent's pattern, once the sparse strategy is in use
    /// (`MechanicsSettings::tangent`); the condensed slots are then dropped.
    sparse: Option<SparseTangent>,
    /// The active block's factor of the monolithic Newton's last correction, or of the
    /// re-equilibration's last factorised step, which the re-equilibration's Newton
    /// corrections update to their tangents (`slot_equilibrate`, `updated_solve`). Dropped with the
    /// slots it was made on and at the start of every coupled attempt, so that an
    /// attempt depends on its start state alone (a resumed run repeats it to the bit).
    held_factor: Option<ActiveFactor>,
    /// f_int(0) of the state of a coupled attempt (`hold_rest_forces`): every evaluation
    /// of the attempt measures its residual's target against ‖f_ext − f_int(0)‖, and the
    /// state's springs do not change within it, so the springs need not be swept for it
    /// at each one.
    rest: Option<Vec<f64>>,
}

/// Initial-stiffness iterations one stalled Newton correction may be followed by, and
/// their total in one condensed Newton solve. Each costs one product with the Green's
/// matrix and one sweep of the slots' laws, no factorisation. Measured on section 5.3's
/// 0.9 Pa s case (scenarios/studies/nf_multicluster.toml) with the iteration on every
/// stall of the whole run: 48 to 1 284 iterations halved the residual (12 stalls), the
/// contraction of a sliding spring's mode, whose tangent is near zero against the bonded
/// k_s, being close to 1.
const RELAX_ITERATIONS: usize = 2000;
const RELAX_BUDGET: usize = 10_000;

/// Rounds of (condensed Newton, reconstruction, true residual) a solve may take.
const ROUNDS: usize = 4;

/// A solve aims at this fraction of `implicit_tolerance` and accepts the tolerance itself
/// only once a round has stopped gaining (at round-off). Within the coupled iteration the
/// pressure corrections shrink far below the tolerance's load (validation case at
/// t = 7.05 s: 0.03 Pa on a 28 m crack, 1e-11 of the reference load); a solve that left
/// them unanswered froze the widths and the balance stalled at 2e-5 of the step's volume
/// down to the smallest Δt.
pub(crate) const AIM: f64 = 1e-3;

/// Slots whose directions are back-substituted together.
const SLOT_BLOCK: usize = 64;

/// Shear stiffness kept in the fallback Newton matrix for sliding springs, as a fraction
/// of k_s. The true shear tangent of a sliding spring is zero; with zero, blocks bounded
/// by sliding faces have no stiffness in the correction and run away. Not the default:
/// the modified Newton iteration converges only linearly (contraction ≈ 1/3 measured on
/// scenarios/smoke.toml, 20–38 iterations per solve, and the coupled Newton that used
/// its compliance stalled at a balance residual of 6 times the step's volume).
const SLIP_STIFFNESS_FRACTION: f64 = 1e-3;

/// Tasks the sparse factorisation and its back-substitutions split their work into,
/// whatever the number of threads: with faer's default (one task per thread of the pool)
/// the round-off, and so every displacement's last bits, changed between one and two
/// threads (measured: 136 366 of 136 536 values differed on the a/48 Sneddon mesh); with a
/// fixed split the result is the same bit for bit (`tests/reproducible.rs`). One task
/// would be faster on 2 cores but moves the round-off of every solve, and with it
/// trajectories that sit on the edge of a stop (measured: section 6.4's nine-cluster Texas
/// two-step then stopped at 36.52 s instead of completing). The factorisation and the
/// back-substitutions set it through faer's process-wide setting, which is safe only while
/// every setter in the process sets this same value (the cases of a study share it); the
/// dense solves pass their own (`dense_lu_solve`).
const FACTOR_TASKS: usize = 2;

/// Rows from which a dense LU, and its solves of at least [`DENSE_SPLIT_COLUMNS`]
/// right-hand sides, are split over [`FACTOR_TASKS`] tasks.
///
/// The dense solves (the condensed Newton, the compliance, the coupled Jacobian) run
/// hundreds of times a time step. On the blocks of a few hundred rows of the built-in
/// Table 3 case, splitting them over the pool cost more in waking its threads than it
/// saved, so below this size they run on one thread (the built-in default's blocks stay
/// below it: its results are the same to the bit as before the split). On 1 400 rows, the
/// active block of full-size two-well design 1 at 60 s, the split factorisation took
/// 0.77–0.93 of the time of the unsplit one and a solve of 375 right-hand sides (the
/// compliance's) 0.60–0.69, while a solve of one (a GMRES iteration's) took 0.87–1.85 of
/// it (a timing test on a matrix of that size, not kept; four runs on the 2-core
/// workplace machine, 2026-12-25). The split is fixed, not one task per thread of the
/// pool, so a factor is the same to the bit on pools of one and two threads
/// (`a_split_dense_lu_is_the_same_on_one_and_two_threads`). It also gave the
/// unsplit one's results to the bit: full-size two-well design 2 wrote the same
/// timeseries.csv to the byte split and unsplit, in 0.95 of the wall time.
pub(crate) const DENSE_SPLIT_ROWS: usize = 512;

/// Right-hand sides from which a solve with a dense factor of [`DENSE_SPLIT_ROWS`] rows
/// or more is split.
pub(crate) const DENSE_SPLIT_COLUMNS: usize = 32;

/// The largest rank of a low-rank update of a held factor
/// ([`ImplicitSolver::updated_solve`]), as a fraction of its rows; above it the tangent is
/// factorised anew. An update of rank r costs about r solves with the factor the first
/// time its rows change (its columns of the inverse, then kept) and 2 r² products per
/// row of the block; a factorisation, about a third of the block's rows in solves. At an
/// eighth the update's first use costs at most a third of a factorisation. Blocks of
/// fewer than 128 rows (the built-in default's) may be updated up to rank 16, where
/// either way costs little.
const UPDATE_RANK_FRACTION: f64 = 0.125;

/// The largest rank of an update of a factor of `rows` rows ([`UPDATE_RANK_FRACTION`]).
fn update_rank_limit(rows: usize) -> f64 {
    (UPDATE_RANK_FRACTION * rows as f64).max(16.0)
}

/// Rows of G (2 per slot) from which its products with a vector are split over the pool
/// ([`ImplicitSolver::green_times`]), in blocks of this many.
const GREEN_SPLIT_ROWS: usize = 512;

/// The parallelism of a dense LU (`columns` = its rows) or of a solve of `columns`
/// right-hand sides with it, on `rows` rows ([`DENSE_SPLIT_ROWS`]). It is passed to faer
/// call by call, not through its process-wide setting, which the cases of a study running
/// at the same time would otherwise change under each other's solves.
fn dense_par(rows: usize, columns: usize) -> faer::Par {
    if rows >= DENSE_SPLIT_ROWS && columns >= DENSE_SPLIT_COLUMNS {
        faer::Par::rayon(FACTOR_TASKS)
    } else {
        faer::Par::Seq
    }
}

/// A X = B by dense LU with partial pivoting ([`DENSE_SPLIT_ROWS`]).
pub(crate) fn dense_lu_solve(a: Mat<f64>, b: faer::MatRef<'_, f64>) -> Mat<f64> {
    DenseLu::new(a).solve(b)
}

/// A dense LU factor with partial pivoting ([`dense_lu_solve`]), kept to solve further
/// right-hand sides.
pub(crate) struct DenseLu {
    /// L (unit lower) and U in one matrix; each solve reads its own triangle.
    lu: Mat<f64>,
    fwd: Vec<usize>,
    bwd: Vec<usize>,
}

impl DenseLu {
    pub(crate) fn new(mut a: Mat<f64>) -> DenseLu {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::lu::partial_pivoting::factor;
        let n = a.nrows();
        assert_eq!(n, a.ncols(), "dense_lu_solve: square matrices only");
        let par = dense_par(n, n);
        let mut fwd = vec![0usize; n];
        let mut bwd = vec![0usize; n];
        let scratch = factor::lu_in_place_scratch::<usize, f64>(n, n, par, Default::default());
        let mut buffer = MemBuffer::new(scratch);
        factor::lu_in_place(
            a.as_mut(),
            &mut fwd,
            &mut bwd,
            par,
            MemStack::new(&mut buffer),
            Default::default(),
        );
        DenseLu { lu: a, fwd, bwd }
    }

    pub(crate) fn solve(&self, b: faer::MatRef<'_, f64>) -> Mat<f64> {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::lu::partial_pivoting::solve;
        let n = self.lu.nrows();
        let par = dense_par(n, b.ncols());
        let perm = faer::perm::PermRef::new_checked(&self.fwd, &self.bwd, n);
        let scratch = solve::solve_in_place_scratch::<usize, f64>(n, b.ncols(), par);
        let mut buffer = MemBuffer::new(scratch);
        let mut x = b.to_owned();
        let lu = self.lu.as_ref();
        solve::solve_in_place(lu, lu, perm, x.as_mut(), par, MemStack::new(&mut buffer));
        x
    }
}

/// The factorised active block of I + Φ' G ([`ImplicitSolver::factor_active`]): the
/// departure tangents it was made at, the rows whose tangent is nonzero, of `rows` in
/// all, and their block's LU.
pub(crate) struct ActiveFactor {
    rows: usize,
    tangents: Vec<[[f64; 2]; 2]>,
    active: Vec<usize>,
    lu: DenseLu,
    /// Columns of the block's inverse, by active row, made as the low-rank updates of
    /// [`ImplicitSolver::updated_solve`] need them.
    inverse: Vec<Option<Vec<f64>>>,
}

impl ActiveFactor {
    /// Whether a correction at `tangents` may be preconditioned with this factor: it was
    /// made on the same slots (rows may have started or stopped departing since).
    fn serves(&self, tangents: &[[[f64; 2]; 2]]) -> bool {
        self.rows == 2 * tangents.len()
    }
}

/// Whether row `r` of I + Φ' G departs from the identity's (its slot's departure
/// tangent in that direction is nonzero).
fn departs_row(tangents: &[[[f64; 2]; 2]], r: usize) -> bool {
    tangents[r / 2][r % 2] != [0.0, 0.0]
}

/// The face pressures of `loads` as weights on their springs' normal directions: spring
/// 2k (at P) and 2k + 1 (at Q) take the consistent loads [`super::face_shares`], N/m.
fn face_weights(model: &MechModel, loads: &Loads) -> HashMap<usize, f64> {
    let mut out = HashMap::new();
    for &(k, p) in &loads.face_pressure {
        let k = k as usize;
        let share = super::face_shares(model.mesh.interfaces[k].length, p);
        for (g, w) in share.into_iter().enumerate() {
            *out.entry(2 * k + g).or_insert(0.0) += w;
        }
    }
    out
}

/// Whether spring `s` follows a law other than the bonded one (broken or cohesive).
pub(crate) fn departs(state: &MechState, s: usize) -> bool {
    state.springs[s].broken || state.springs[s].cohesive.is_some()
}

/// The tangent of spring `s`'s law at (g, sh) used in Newton corrections: the exact one
/// ([`spring_tangent`], with the friction force's dependence on the normal gap) except
/// that a closed broken spring keeps at least the open residual stiffness in its normal
/// direction (the contact band's tangent vanishes at g = 0⁻), and, with `slip_stiffness`,
/// a sliding one keeps `SLIP_STIFFNESS_FRACTION` k_s in shear (the fallback when the
/// exact tangent is singular).
pub fn newton_tangent(
    model: &MechModel,
    state: &MechState,
    s: usize,
    (g, sh): (f64, f64),
    slip_stiffness: bool,
) -> [[f64; 2]; 2] {
    let mut m = spring_tangent(model, state, s, g, sh);
    let sp = &model.springs[s];
    if state.springs[s].broken && g < 0.0 {
        let eps = model.settings.open_stiffness_fraction;
        m[0][0] = m[0][0].max(eps * sp.kn);
        if slip_stiffness && spring_law(model, state, s, g, sh).2 == Regime::Slip {
            m[1][1] += SLIP_STIFFNESS_FRACTION * sp.ks;
        }
    }
    m
}

/// Springs departing from the bonded law at which `TangentStrategy::Auto` leaves the
/// condensed path for the sparse one, for a model of `dofs` degrees of freedom:
/// 535 (dofs / 61 500)^0.41, where one coupled iteration (the mechanics' equilibrium and
/// the pressure correction) costs the same on both paths in `fracnet bench --scaling`
/// (docs/benchmarks.md; 2-core workplace machine): about 535 broken springs at 10 k
/// triangles (61 500 DOF), 1 010 at 50 k and 1 440 at 100 k (each the condensed rows
/// extended at their own slope to the mean of the sparse rows), which the power law meets
/// within 5 %. Below it the condensed path's dense algebra in the springs is cheaper than
/// the sparse path's factorisations; above it the condensed cost grows as m^2.5–3.2 and
/// its Green's matrix as m², while the sparse cost does not grow with m.
pub fn crossover_springs(dofs: usize) -> usize {
    (535.0 * (dofs as f64 / 61_500.0).powf(0.41)).round() as usize
}

impl ImplicitSolver {
    /// Holds f_int(0) of `state` for the solves that follow, until
    /// [`Self::release_rest_forces`]: for a coupled attempt, within which the state's
    /// springs (offsets, slips, regimes held) do not change, only its displacements and
    /// the pending slots' iterate.
    pub fn hold_rest_forces(&mut self, model: &MechModel, state: &MechState) {
        self.rest = Some(crate::mechanics::rest_forces(model, state));
    }

    /// Ends [`Self::hold_rest_forces`].
    pub fn release_rest_forces(&mut self) {
        self.rest = None;
    }

    /// The start of a solve at `loads` from `state`, with the held f_int(0) if any.
    fn start(&self, model: &MechModel, state: &MechState, loads: &Loads) -> SolveStart {
        let tol = model.settings.implicit_tolerance;
        match &self.rest {
            Some(rest) => SolveStart::from_rest(model, loads, tol, rest),
            None => SolveStart::new(model, state, loads, tol),
        }
    }

    /// Whether the solves go through the sparse tangent, switching to it first when
    /// `TangentStrategy::Auto` finds the departing springs at the crossover (only here
    /// and in `replay_slots`, where no condensed solution is pending).
    fn switch_if_due(&mut self, model: &MechModel, state: &MechState) -> Result<bool, MechError> {
        let due = match model.settings.tangent {
            TangentStrategy::Condensed => false,
            TangentStrategy::Sparse => true,
            TangentStrategy::Auto => {
                self.sparse_ready(model)?
                    || (0..model.springs.len())
                        .filter(|&s| departs(state, s))
                        .count()
                        >= crossover_springs(model.dof_count())
            }
        };
        if due {
            self.ensure_sparse(model)?;
        }
        Ok(due)
    }

    /// Whether the sparse tangent is in use (`TangentStrategy::Sparse`, or `Auto` once
    /// switched), its pattern built.
    fn sparse_ready(&mut self, model: &MechModel) -> Result<bool, MechError> {
        let key = (model.dof_count(), model.springs.len());
        match model.settings.tangent {
            TangentStrategy::Condensed => Ok(false),
            TangentStrategy::Sparse => {
                self.ensure_sparse(model)?;
                Ok(true)
            }
            TangentStrategy::Auto => Ok(self.sparse.as_ref().is_some_and(|t| t.key == key)),
        }
    }

    /// Builds the sparse tangent's pattern and drops the condensed path's factor, slots
    /// and anchor (nothing is pending: see `switch_if_due`).
    fn ensure_sparse(&mut self, model: &MechModel) -> Result<(), MechError> {
        let key = (model.dof_count(), model.springs.len());
        if self.sparse.as_ref().is_none_or(|t| t.key != key) {
            self.sparse = Some(SparseTangent::new(model)?);
            self.base = None;
            self.slots = Slots::default();
            self.slot_batches.clear();
            self.held_factor = None;
            self.anchor = None;
            self.pending = None;
        }
        Ok(())
    }

    /// The path the solves take now: `Condensed` or `Sparse` (`Auto` resolved).
    pub fn tangent_in_use(&self) -> TangentStrategy {
        if self.sparse.is_some() {
            TangentStrategy::Sparse
        } else {
            TangentStrategy::Condensed
        }
    }

    /// Marks the start of a time step: the sparse tangent's last factor is no longer
    /// used as a preconditioner (a step's solves then depend on its start state alone).
    pub fn begin_step(&mut self) {
        if let Some(t) = &mut self.sparse {
            t.begin_step();
        }
    }

    /// Runs `f` on the sparse tangent and adds its work to the totals.
    fn with_sparse<T>(
        &mut self,
        f: impl FnOnce(&mut SparseTangent, &mut Work) -> Result<T, MechError>,
    ) -> Result<T, MechError> {
        let mut work = Work::default();
        let result = f(
            self.sparse.as_mut().expect("sparse tangent built"),
            &mut work,
        );
        self.total_factorizations += work.factorizations;
        self.total_solves += work.solves;
        self.total_krylov_iterations += work.krylov_iterations;
        result
    }

    fn ensure_base(&mut self, model: &MechModel) -> Result<(), MechError> {
        let key = (model.dof_count(), model.springs.len());
        if self.base.as_ref().is_none_or(|b| b.key != key) {
            self.slots = Slots::default();
            self.slot_batches.clear();
            self.held_factor = None;
            self.base = Some(factor_bonded(model)?);
            self.total_factorizations += 1;
        }
        Ok(())
    }

    /// K₀⁻¹ B for B over all degrees of freedom (columns), the result over all of them
    /// (zero at fixed ones).
    fn base_solve(&mut self, b: faer::MatRef<'_, f64>) -> Mat<f64> {
        let base = self.base.as_ref().expect("base factor");
        self.total_solves += b.ncols();
        let mut rhs = Mat::<f64>::zeros(base.neq, b.ncols());
        for j in 0..b.ncols() {
            for (i, &e) in base.eq.iter().enumerate() {
                if e != usize::MAX {
                    rhs[(e, j)] = b[(i, j)];
                }
            }
        }
        faer::set_global_parallelism(faer::Par::rayon(FACTOR_TASKS));
        let x = base.llt.solve(&rhs);
        let mut out = Mat::<f64>::zeros(b.nrows(), b.ncols());
        for j in 0..b.ncols() {
            for (i, &e) in base.eq.iter().enumerate() {
                if e != usize::MAX {
                    out[(i, j)] = x[(e, j)];
                }
            }
        }
        out
    }

    /// K₀⁻¹ r for one vector.
    fn base_solve_vec(&mut self, r: &[f64]) -> Vec<f64> {
        let x = self.base_solve(faer::ColRef::from_slice(r).as_mat());
        (0..r.len()).map(|i| x[(i, 0)]).collect()
    }

    /// Makes every spring that departs from the bonded law, and every spring of `extra`,
    /// a slot (new columns of G by block back-substitution).
    fn ensure_slots(
        &mut self,
        model: &MechModel,
        state: &MechState,
        extra: &[usize],
    ) -> Result<(), MechError> {
        self.ensure_base(model)?;
        let mut new: Vec<usize> = (0..model.springs.len())
            .filter(|&s| departs(state, s))
            .chain(extra.iter().copied())
            .filter(|s| !self.slots.index.contains_key(s))
            .collect();
        new.sort_unstable();
        new.dedup();
        self.add_slots(model, state, new)
    }

    /// The slot batches so far (`slot_batches`).
    pub fn slot_batches(&self) -> &[Vec<usize>] {
        &self.slot_batches
    }

    /// Adds the slot `batches` of another solver of the same model, in their order, to
    /// a fresh solver: its Green's matrix then equals the other's bit for bit.
    pub fn replay_slots(
        &mut self,
        model: &MechModel,
        state: &MechState,
        batches: &[Vec<usize>],
    ) -> Result<(), MechError> {
        if self.switch_if_due(model, state)? {
            return Ok(());
        }
        self.ensure_base(model)?;
        for b in batches {
            let new: Vec<usize> = b
                .iter()
                .copied()
                .filter(|s| !self.slots.index.contains_key(s))
                .collect();
            self.add_slots(model, state, new)?;
        }
        Ok(())
    }

    /// Makes the springs `new` (none a slot yet) slots: new columns of G by block
    /// back-substitution.
    fn add_slots(
        &mut self,
        model: &MechModel,
        state: &MechState,
        new: Vec<usize>,
    ) -> Result<(), MechError> {
        if new.is_empty() {
            return Ok(());
        }
        self.slot_batches.push(new.clone());
        self.held_factor = None;
        let old = self.slots.springs.len();
        let total = old + new.len();
        let mut green = Mat::<f64>::zeros(2 * total, 2 * total);
        for j in 0..2 * old {
            for i in 0..2 * old {
                green[(i, j)] = self.slots.green[(i, j)];
            }
        }
        for (k, &s) in new.iter().enumerate() {
            self.slots.index.insert(s, old + k);
            self.slots.springs.push(s);
        }
        let ndof = model.dof_count();
        let dirs: Vec<([usize; 4], [[f64; 4]; 2])> = self
            .slots
            .springs
            .iter()
            .map(|&s| directions(model, s))
            .collect();
        for chunk in (old..total).collect::<Vec<_>>().chunks(SLOT_BLOCK) {
            let mut b = Mat::<f64>::zeros(ndof, 2 * chunk.len());
            for (c, &slot) in chunk.iter().enumerate() {
                let (dofs, v) = &dirs[slot];
                for d in 0..2 {
                    for (i, &dof) in dofs.iter().enumerate() {
                        b[(dof, 2 * c + d)] += v[d][i];
                    }
                }
            }
            let z = self.base_solve(b.as_ref());
            for (c, &slot) in chunk.iter().enumerate() {
                for d in 0..2 {
                    let col = 2 * slot + d;
                    for (row_slot, (dofs, v)) in dirs.iter().enumerate() {
                        for e in 0..2 {
                            let value: f64 =
                                (0..4).map(|i| v[e][i] * z[(dofs[i], 2 * c + d)]).sum();
                            green[(2 * row_slot + e, col)] = value;
                            if row_slot < old {
                                green[(col, 2 * row_slot + e)] = value;
                            }
                        }
                    }
                }
            }
        }
        // The new block is filled column by column; make it exactly symmetric.
        for j in 2 * old..2 * total {
            for i in 2 * old..j {
                let v = 0.5 * (green[(i, j)] + green[(j, i)]);
                green[(i, j)] = v;
                green[(j, i)] = v;
            }
        }
        self.slots.green = green;
        // A pending solution's elongations of the new slots: q_lin + G x at their rows.
        if let (Some(mut p), Some(anchor)) = (self.pending.take(), self.anchor.clone()) {
            // New slots carry no departure force yet (x = 0 there).
            p.x.resize(2 * total, 0.0);
            let gx = self.green_times(&p.x);
            for i in p.q.len() / 2..total {
                let (g, sh) = spring_kinematics(model, state, &anchor.u_lin, self.slots.springs[i]);
                p.q.push(g + gx[2 * i]);
                p.q.push(sh + gx[2 * i + 1]);
            }
            self.pending = Some(p);
        }
        Ok(())
    }

    /// Elongations (g, s) of the slots at `u`, interleaved.
    fn coordinates(&self, model: &MechModel, state: &MechState, u: &[f64]) -> Vec<f64> {
        let mut q = Vec::with_capacity(2 * self.slots.springs.len());
        for &s in &self.slots.springs {
            let (g, sh) = spring_kinematics(model, state, u, s);
            q.push(g);
            q.push(sh);
        }
        q
    }

    /// φ(q): each slot's force less the bonded law's, interleaved (F_n, F_s), N/m.
    fn departure(&self, model: &MechModel, state: &MechState, q: &[f64]) -> Vec<f64> {
        let mut phi = Vec::with_capacity(q.len());
        for (i, &s) in self.slots.springs.iter().enumerate() {
            let sp = &model.springs[s];
            let (g, sh) = (q[2 * i], q[2 * i + 1]);
            let (fnn, fs, _) = spring_law(model, state, s, g, sh);
            phi.push(fnn - sp.kn * g);
            phi.push(fs - sp.ks * sh);
        }
        phi
    }

    /// V x over all degrees of freedom, for x interleaved per slot.
    fn spread(&self, model: &MechModel, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; model.dof_count()];
        for (i, &s) in self.slots.springs.iter().enumerate() {
            let (dofs, v) = directions(model, s);
            for (k, &dof) in dofs.iter().enumerate() {
                out[dof] += v[0][k] * x[2 * i] + v[1][k] * x[2 * i + 1];
            }
        }
        out
    }

    /// G x. Each entry sums G's columns at x's nonzeros in their order, so the result is
    /// the same to the bit however the rows are split; from [`GREEN_SPLIT_ROWS`] rows
    /// they are split over the pool in blocks of that many (G is read from memory once a
    /// product: at full-size two-well design 1's 1 500 rows, 18 MB).
    fn green_times(&self, x: &[f64]) -> Vec<f64> {
        let g = &self.slots.green;
        let nonzero: Vec<usize> = (0..x.len()).filter(|&j| x[j] != 0.0).collect();
        let mut out = vec![0.0; x.len()];
        let block = |(b, out): (usize, &mut [f64])| {
            let first = b * GREEN_SPLIT_ROWS;
            for &j in &nonzero {
                let col = &g.col(j).try_as_col_major().expect("G is stored by columns");
                let col = &col.as_slice()[first..first + out.len()];
                for (o, gij) in out.iter_mut().zip(col) {
                    *o += gij * x[j];
                }
            }
        };
        if x.len() >= GREEN_SPLIT_ROWS {
            out.par_chunks_mut(GREEN_SPLIT_ROWS)
                .enumerate()
                .for_each(block);
        } else {
            block((0, &mut out));
        }
        out
    }

    /// Φ'(q): each slot's [`newton_tangent`] less the bonded stiffness, 2 × 2 per slot.
    fn departure_tangents(
        &self,
        model: &MechModel,
        state: &MechState,
        q: &[f64],
        slip_stiffness: bool,
    ) -> Vec<[[f64; 2]; 2]> {
        self.slots
            .springs
            .iter()
            .enumerate()
            .map(|(i, &s)| {
                let sp = &model.springs[s];
                let mut d =
                    newton_tangent(model, state, s, (q[2 * i], q[2 * i + 1]), slip_stiffness);
                d[0][0] -= sp.kn;
                d[1][1] -= sp.ks;
                d
            })
            .collect()
    }

    /// (I + Φ'(q) G)⁻¹ B. A row whose departure tangent is zero (a slot that behaves
    /// as bonded: a broken spring sticking beyond the contact band) is the identity's,
    /// so x = b there and only the other rows are solved, by dense LU with partial
    /// pivoting of their own block: the cost of a solve follows the slots whose law
    /// departs from the bonded one, not all the broken springs (non-finite entries when
    /// the block is singular).
    fn newton_solve(&self, tangents: &[[[f64; 2]; 2]], b: faer::MatRef<'_, f64>) -> Mat<f64> {
        self.solve_factored(self.factor_active(tangents).as_ref(), tangents, b)
    }

    /// The LU of the active block of I + Φ'(q) G for the departure `tangents`
    /// ([`Self::newton_solve`]); `None` when no slot's law departs.
    fn factor_active(&self, tangents: &[[[f64; 2]; 2]]) -> Option<ActiveFactor> {
        let m2 = 2 * tangents.len();
        let active: Vec<usize> = (0..m2).filter(|&r| departs_row(tangents, r)).collect();
        if active.is_empty() {
            return None;
        }
        // Φ' G's entry (r, c) is d₀ G(c, 2i) + d₁ G(c, 2i + 1) for the slot i = r / 2 of
        // row r. Each block below is filled by columns over the pool, every entry by the
        // same products as one at a time (the same block bit for bit), and reads G down
        // its columns: for the active block G's entries (c, 2i), (c, 2i + 1) are read as
        // the equal (2i, c), (2i + 1, c) (G is symmetric to the bit, `add_slots`). Read
        // across G's columns, as this block once was, every entry was a cache miss: G is
        // 2m × 2m over all m slots, at least 30 MB at two-well design 1's 71.9 s (full
        // size: 964 broken springs), where the fills cost more than the factorisation.
        let g = &self.slots.green;
        let n = active.len();
        let mut a = Mat::<f64>::zeros(n, n);
        a.as_mut()
            .par_col_iter_mut()
            .enumerate()
            .for_each(|(ca, mut out)| {
                let column = g.col(active[ca]);
                for (ra, &r) in active.iter().enumerate() {
                    let (d, i) = (tangents[r / 2][r % 2], r / 2);
                    out[ra] = d[0] * column[2 * i]
                        + d[1] * column[2 * i + 1]
                        + f64::from(u8::from(ra == ca));
                }
            });
        Some(ActiveFactor {
            rows: m2,
            tangents: tangents.to_vec(),
            lu: DenseLu::new(a),
            inverse: vec![None; active.len()],
            active,
        })
    }

    /// (I + Φ' G)⁻¹ B with the active block's factor `factor` ([`Self::factor_active`],
    /// at these `tangents`) and the identity rows' coupling at `tangents`.
    fn solve_factored(
        &self,
        factor: Option<&ActiveFactor>,
        tangents: &[[[f64; 2]; 2]],
        b: faer::MatRef<'_, f64>,
    ) -> Mat<f64> {
        let mut x = b.to_owned();
        let Some(factor) = factor else {
            return x;
        };
        let m2 = 2 * tangents.len();
        let active = &factor.active;
        let n = active.len();
        let g = &self.slots.green;
        let mut is_active = vec![false; m2];
        active.iter().for_each(|&r| is_active[r] = true);
        let fixed: Vec<usize> = (0..m2).filter(|&r| !is_active[r]).collect();
        // The rows' coupling to the identity rows, once for all columns of B (column ra:
        // row active[ra] of Φ' G at the identity rows), and B at those rows. Identity
        // rows where B is zero in every column add exact zeros: they are left out, which
        // leaves every sum bit for bit as it was (the compliance's B is zero but at the
        // wet springs).
        let fixed: Vec<usize> = fixed
            .into_iter()
            .filter(|&r| (0..b.ncols()).any(|j| b[(r, j)] != 0.0))
            .collect();
        let mut coupling = Mat::<f64>::zeros(fixed.len(), n);
        coupling
            .as_mut()
            .par_col_iter_mut()
            .enumerate()
            .for_each(|(ra, mut out)| {
                let r = active[ra];
                let (d, i) = (tangents[r / 2][r % 2], r / 2);
                let (g0, g1) = (g.col(2 * i), g.col(2 * i + 1));
                for (fc, &c) in fixed.iter().enumerate() {
                    out[fc] = d[0] * g0[c] + d[1] * g1[c];
                }
            });
        let b_fixed = Mat::<f64>::from_fn(fixed.len(), b.ncols(), |fc, j| b[(fixed[fc], j)]);
        let mut rhs = Mat::<f64>::zeros(n, b.ncols());
        for j in 0..b.ncols() {
            let known: Vec<f64> = (0..n)
                .into_par_iter()
                .map(|ra| {
                    coupling
                        .col(ra)
                        .iter()
                        .zip(b_fixed.col(j).iter())
                        .map(|(e, x)| e * x)
                        .sum()
                })
                .collect();
            for (ra, k) in known.iter().enumerate() {
                rhs[(ra, j)] = b[(active[ra], j)] - k;
            }
        }
        let xa = factor.lu.solve(rhs.as_ref());
        for (ra, &r) in active.iter().enumerate() {
            for j in 0..b.ncols() {
                x[(r, j)] = xa[(ra, j)];
            }
        }
        x
    }

    /// (I + Φ' G)⁻¹ b for one column `b` with `factor`, made for the same slots at other
    /// tangents ([`ActiveFactor::serves`]), updated by the Sherman–Morrison–Woodbury
    /// formula to the rows whose tangents changed since and the rows that started
    /// departing since, on the rows where either departs; rows that depart at neither
    /// are the identity's, b's.
    ///
    /// With M the factor's block (the identity on the rows departing since) and A this
    /// one, A − M = U Vᵀ of rank r = c + 2 n for c changed rows and n new ones: the
    /// changed rows' change of Φ' G, the new rows' Φ' G, and the new rows' columns of
    /// the others' Φ' G. Then A⁻¹ b = y − Z (I + Vᵀ Z)⁻¹ Vᵀ y with y = M⁻¹ b and
    /// Z = M⁻¹ U, whose columns for the changed rows are columns of M⁻¹, made once per
    /// factor in one block solve and kept. A correction then costs a solve with the
    /// factor and products with r rows of G, where GMRES on the same factor took one
    /// solve per iteration (2–20). The solution is checked: `None` when r exceeds
    /// [`update_rank_limit`], or when the residual of A x = b
    /// exceeds [`super::krylov::KRYLOV_TOLERANCE`] of ‖b‖ (the update's capacitance
    /// I + Vᵀ Z near singular); the caller then factorises anew. Returns x and G x,
    /// which the check has made.
    fn updated_solve(
        &self,
        factor: &mut ActiveFactor,
        tangents: &[[[f64; 2]; 2]],
        b: &Mat<f64>,
    ) -> Option<(Vec<f64>, Vec<f64>)> {
        let m2 = factor.rows;
        let g = &self.slots.green;
        // The factor's rows, then those departing since.
        let mut held = vec![false; m2];
        factor.active.iter().for_each(|&r| held[r] = true);
        let k = factor.active.len();
        let rows: Vec<usize> = factor
            .active
            .iter()
            .copied()
            .chain((0..m2).filter(|&r| !held[r] && departs_row(tangents, r)))
            .collect();
        let (nr, nn) = (rows.len(), rows.len() - k);
        let tangent = |t: &[[[f64; 2]; 2]], r: usize| t[r / 2][r % 2];
        // Of the factor's rows, those whose tangent changed, with the change.
        let changed: Vec<(usize, [f64; 2])> = (0..k)
            .filter_map(|ra| {
                let r = rows[ra];
                let (now, then) = (tangent(tangents, r), tangent(&factor.tangents, r));
                (now != then).then(|| (ra, [now[0] - then[0], now[1] - then[1]]))
            })
            .collect();
        let rank = changed.len() + 2 * nn;
        if rank as f64 > update_rank_limit(k) {
            return None;
        }
        // Row r of Φ' G y, for y given over all slot rows.
        let row = |r: usize, gy: &[f64]| {
            let (d, i) = (tangent(tangents, r), r / 2);
            d[0] * gy[2 * i] + d[1] * gy[2 * i + 1]
        };
        let mut x: Vec<f64> = (0..m2).map(|r| b[(r, 0)]).collect();
        let mut known = x.clone();
        rows.iter().for_each(|&r| known[r] = 0.0);
        let g_known = self.green_times(&known);
        let rhs: Vec<f64> = rows.iter().map(|&r| x[r] - row(r, &g_known)).collect();
        // A row of d · (G's rows 2i, 2i + 1) over the rows R, read as G's columns (G is
        // symmetric to the bit); `upto` of them (the factor's, or all).
        let g_row = |i: usize, d: [f64; 2], upto: usize| -> Vec<f64> {
            let (c0, c1) = (g.col(2 * i), g.col(2 * i + 1));
            rows[..upto]
                .iter()
                .map(|&c| d[0] * c0[c] + d[1] * c1[c])
                .collect()
        };
        // The columns of M⁻¹ for the changed rows, those not yet made in one block.
        let missing: Vec<usize> = changed
            .iter()
            .map(|&(ra, _)| ra)
            .filter(|&ra| factor.inverse[ra].is_none())
            .collect();
        if !missing.is_empty() {
            let units = Mat::<f64>::from_fn(k, missing.len(), |i, j| {
                f64::from(u8::from(i == missing[j]))
            });
            let z = factor.lu.solve(units.as_ref());
            for (j, &ra) in missing.iter().enumerate() {
                factor.inverse[ra] = Some(z.col(j).iter().copied().collect());
            }
        }
        // U's columns for the new rows' columns of the factor's rows: F (k × n), and
        // M⁻¹ F with y = M⁻¹ b in one solve.
        let mut kb = Mat::<f64>::zeros(k, nn + 1);
        for (j, &c) in rows[k..].iter().enumerate() {
            let col = g.col(c);
            for ra in 0..k {
                let (d, i) = (tangent(tangents, rows[ra]), rows[ra] / 2);
                kb[(ra, j)] = d[0] * col[2 * i] + d[1] * col[2 * i + 1];
            }
        }
        for ra in 0..k {
            kb[(ra, nn)] = rhs[ra];
        }
        let solved = factor.lu.solve(kb.as_ref());
        let y: Vec<f64> = (0..nr)
            .map(|ra| if ra < k { solved[(ra, nn)] } else { rhs[ra] })
            .collect();
        // Z (nr × rank): the changed rows' columns of M⁻¹, the new rows' unit vectors,
        // M⁻¹ F. Vᵀ (rank × nr): the changed rows' change of Φ' G on the factor's rows,
        // the new rows' Φ' G on all rows, the new rows' unit rows.
        let c = changed.len();
        let mut z = Mat::<f64>::zeros(nr, rank);
        let mut vt = Mat::<f64>::zeros(rank, nr);
        for (j, &(ra, d)) in changed.iter().enumerate() {
            let inv = factor.inverse[ra].as_ref().expect("made above");
            for (i, v) in inv.iter().enumerate() {
                z[(i, j)] = *v;
            }
            for (ca, v) in g_row(rows[ra] / 2, d, k).into_iter().enumerate() {
                vt[(j, ca)] = v;
            }
        }
        for j in 0..nn {
            let r = rows[k + j];
            z[(k + j, c + j)] = 1.0;
            for (ca, v) in g_row(r / 2, tangent(tangents, r), nr)
                .into_iter()
                .enumerate()
            {
                vt[(c + j, ca)] = v;
            }
            for ra in 0..k {
                z[(ra, c + nn + j)] = solved[(ra, j)];
            }
            vt[(c + nn + j, k + j)] = 1.0;
        }
        let yv = faer::ColRef::from_slice(&y);
        let mut capacitance = &vt * &z;
        for j in 0..rank {
            capacitance[(j, j)] += 1.0;
        }
        let vy = &vt * yv;
        let s = dense_lu_solve(capacitance, vy.as_mat());
        let zs = &z * s.col(0);
        let xs: Vec<f64> = (0..nr).map(|ra| y[ra] - zs[ra]).collect();
        // The residual of A x = rhs on the rows R.
        let mut full = vec![0.0; m2];
        rows.iter().zip(&xs).for_each(|(&r, v)| full[r] = *v);
        let gx = self.green_times(&full);
        let (residual, size) =
            rows.iter()
                .zip(&xs)
                .zip(&rhs)
                .fold((0.0, 0.0), |(res, size), ((&r, v), q)| {
                    let e = v + row(r, &gx) - q;
                    (res + e * e, size + q * q)
                });
        let tolerance = super::krylov::KRYLOV_TOLERANCE;
        // A non-finite residual fails the check too.
        let within = residual.sqrt() <= tolerance * size.sqrt();
        if !within {
            return None;
        }
        rows.iter().zip(&xs).for_each(|(&r, v)| x[r] = *v);
        let gx_all = gx.iter().zip(&g_known).map(|(a, b)| a + b).collect();
        Some((x, gx_all))
    }

    /// For departure forces ψ (the mesh at u(ψ) = u_lin − K₀⁻¹ V ψ, its slots at
    /// q(ψ) = q_lin − G ψ): the equation F = ψ − φ(q(ψ)) and the force residual of u(ψ),
    /// ‖V F‖₂ (exactly r(u(ψ)), since K₀ (u_lin − u) = V ψ). Returns (‖V F‖, F, q).
    fn condensed_residual(
        &self,
        model: &MechModel,
        state: &MechState,
        psi: &[f64],
        q_lin: &[f64],
    ) -> (f64, Vec<f64>, Vec<f64>) {
        let gpsi = self.green_times(psi);
        let q: Vec<f64> = q_lin.iter().zip(&gpsi).map(|(a, b)| a - b).collect();
        self.condensed_residual_at(model, state, psi, q)
    }

    /// [`Self::condensed_residual`] with the elongations q(ψ) given.
    fn condensed_residual_at(
        &self,
        model: &MechModel,
        state: &MechState,
        psi: &[f64],
        q: Vec<f64>,
    ) -> (f64, Vec<f64>, Vec<f64>) {
        let phi = self.departure(model, state, &q);
        let f: Vec<f64> = psi.iter().zip(&phi).map(|(a, b)| a - b).collect();
        (super::norm2(&self.spread(model, &f)), f, q)
    }

    /// Newton on F(ψ) = ψ − φ(q_lin − G ψ) = 0 from `psi` — the full-space Newton
    /// iteration J Δu = r restricted to the slots, Δu = −K₀⁻¹ V Δψ — with a backtracking
    /// line search on the force residual. Returns ψ, the iterations and ‖r‖ at the end
    /// (≤ `target`, or the last iterate when `max_iterations` run out).
    ///
    /// With [`Self::set_relaxation`], a correction whose line search finds no decrease
    /// is followed by initial-stiffness iterations from the point before it (`relax`).
    fn condensed_newton(
        &mut self,
        model: &MechModel,
        state: &MechState,
        mut psi: Vec<f64>,
        q_lin: &[f64],
        target: f64,
        max_iterations: usize,
        mut held: Option<&mut Option<ActiveFactor>>,
    ) -> (Vec<f64>, usize, f64) {
        let (mut rn, mut f, mut q) = self.condensed_residual(model, state, &psi, q_lin);
        let mut budget = RELAX_BUDGET;
        for it in 0..max_iterations {
            if rn <= target || psi.is_empty() {
                return (psi, it, rn);
            }
            let rhs = Mat::<f64>::from_fn(f.len(), 1, |i, _| -f[i]);
            let column = |x: Mat<f64>| (0..f.len()).map(|i| x[(i, 0)]).collect::<Vec<f64>>();
            let finite = |d: &Vec<f64>| d.iter().all(|x| x.is_finite());
            let tangents = self.departure_tangents(model, state, &q, false);
            // The Newton correction by the held factor updated to these tangents where it
            // was made on the same slots, else (or where the update is too large or
            // inexact) by a factorisation of its own, held from then on.
            let newton = match held.as_deref_mut() {
                Some(factor) => {
                    let updated = factor
                        .as_mut()
                        .filter(|f| f.serves(&tangents))
                        .and_then(|f| self.updated_solve(f, &tangents, &rhs));
                    match updated {
                        Some((dpsi, gdpsi)) => (dpsi, Some(gdpsi)),
                        None => {
                            *factor = self.factor_active(&tangents);
                            let x = self.solve_factored(factor.as_ref(), &tangents, rhs.as_ref());
                            (column(x), None)
                        }
                    }
                }
                None => (column(self.newton_solve(&tangents, rhs.as_ref())), None),
            };
            let Some((dpsi, gdpsi)) = Some(newton).filter(|n| finite(&n.0)).or_else(|| {
                let tangents = self.departure_tangents(model, state, &q, true);
                let dpsi = column(self.newton_solve(&tangents, rhs.as_ref()));
                finite(&dpsi).then_some((dpsi, None))
            }) else {
                return (psi, it, rn);
            };
            // The elongations move by −G Δψ along the correction: each trial point's are
            // q + α dq, not a product with G of its own.
            let gdpsi = gdpsi.unwrap_or_else(|| self.green_times(&dpsi));
            let dq: Vec<f64> = gdpsi.iter().map(|x| -x).collect();
            let mut alpha = self.slip_reversal_step(model, state, &q, &dq);
            let base = psi.clone();
            for attempt in 0..7 {
                psi = base.iter().zip(&dpsi).map(|(b, d)| b + alpha * d).collect();
                let q_trial = q.iter().zip(&dq).map(|(a, d)| a + alpha * d).collect();
                let trial = self.condensed_residual_at(model, state, &psi, q_trial);
                if trial.0 < (1.0 - 1e-4 * alpha) * rn || trial.0 <= target {
                    (rn, f, q) = trial;
                    break;
                }
                if attempt == 6 {
                    if self.relaxation && trial.0 >= rn && budget > 0 {
                        let limit = RELAX_ITERATIONS.min(budget);
                        let (relaxed, taken) =
                            self.relax(model, state, (base, rn, f), q_lin, target, limit);
                        budget -= taken;
                        (psi, (rn, f, q)) = relaxed;
                    } else {
                        (rn, f, q) = trial;
                    }
                    break;
                }
                alpha *= 0.5;
            }
        }
        (psi, max_iterations, rn)
    }

    /// Initial-stiffness iterations ψ ← φ(q_lin − G ψ) (ψ − F(ψ)) from `psi`, whose
    /// residual is `rn` and equation `f`: the mesh re-solved with the bonded stiffness
    /// under the departures of the last iterate, which is u ← u_lin − K₀⁻¹ V φ(Vᵀ u). The
    /// slots' laws are no stiffer than the bonded one along their own directions (contact
    /// rises to k_n, sticking keeps k_s, sliding and open ends far less), so, where a
    /// Newton correction through a friction cone overshoots and finds no decrease, the
    /// iteration creeps to the equilibrium with no line search, whatever the regimes do
    /// (not proven: the friction force's pull from the normal gap is not symmetric); its
    /// rate is that of the softest mode. Stops once the residual is half `rn`, or at
    /// `target`, or after `limit` iterations; the best iterate with its residual, equation
    /// and elongations, and the iterations taken.
    #[allow(clippy::type_complexity)]
    fn relax(
        &self,
        model: &MechModel,
        state: &MechState,
        (psi, rn, f): (Vec<f64>, f64, Vec<f64>),
        q_lin: &[f64],
        target: f64,
        limit: usize,
    ) -> ((Vec<f64>, (f64, Vec<f64>, Vec<f64>)), usize) {
        let mut current = (psi, f);
        let mut best: Option<(Vec<f64>, (f64, Vec<f64>, Vec<f64>))> = None;
        let mut best_rn = f64::INFINITY;
        let mut taken = 0;
        while taken < limit {
            let next: Vec<f64> = current
                .0
                .iter()
                .zip(&current.1)
                .map(|(p, e)| p - e)
                .collect();
            let trial = self.condensed_residual(model, state, &next, q_lin);
            taken += 1;
            let done = trial.0 <= 0.5 * rn || trial.0 <= target;
            if trial.0 < best_rn {
                best_rn = trial.0;
                best = Some((next.clone(), trial.clone()));
            }
            current = (next, trial.1);
            if done {
                break;
            }
        }
        (best.expect("at least one iteration"), taken)
    }

    /// Lets the condensed Newton follow a stalled correction by initial-stiffness
    /// iterations (see `relax`), or stops it.
    pub fn set_relaxation(&mut self, on: bool) {
        self.relaxation = on;
    }

    /// Whether stalled corrections are relaxed ([`Self::set_relaxation`]).
    pub fn relaxation(&self) -> bool {
        self.relaxation
    }

    /// Longest fraction of the correction `dq` that takes no sliding slot past the centre
    /// of its stick cone. A sliding spring's tangent has (almost) no shear stiffness, so
    /// the correction can carry it through the cone (width 2 μ|F_n|/k_s, 1e-7 m for a
    /// shut flaw under 40 MPa) into sliding the other way: measured on the pumped Table 3
    /// flaws, the friction force of one spring flipped ±4e5 N/m on every iteration and the
    /// residual 2-cycled at 1e-2 of the load for 100 iterations. Stopped at the centre, the
    /// spring is next iterated as sticking, with its true stiffness.
    fn slip_reversal_step(
        &self,
        model: &MechModel,
        state: &MechState,
        q: &[f64],
        dq: &[f64],
    ) -> f64 {
        slip_reversal_limit(
            model,
            state,
            self.slots
                .springs
                .iter()
                .enumerate()
                .map(|(i, &s)| (s, (q[2 * i], q[2 * i + 1]), dq[2 * i + 1])),
        )
    }

    /// The bonded mesh's response to the residual `r` of `state.u` with the slots'
    /// departures held at their current values: u_lin = u + K₀⁻¹ (r + V φ₀), the slots'
    /// elongations there, and φ₀.
    fn linearise(
        &mut self,
        model: &MechModel,
        state: &MechState,
        r: &[f64],
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let q0 = self.coordinates(model, state, &state.u);
        let phi0 = self.departure(model, state, &q0);
        let spread0 = self.spread(model, &phi0);
        let rhs: Vec<f64> = r.iter().zip(&spread0).map(|(a, b)| a + b).collect();
        let du = self.base_solve_vec(&rhs);
        let u_lin: Vec<f64> = state.u.iter().zip(&du).map(|(a, b)| a + b).collect();
        let q_lin = self.coordinates(model, state, &u_lin);
        (u_lin, q_lin, phi0)
    }

    /// Solves for equilibrium; see the module documentation.
    pub fn solve(
        &mut self,
        model: &MechModel,
        state: &mut MechState,
        loads: &Loads,
    ) -> Result<SolveReport, MechError> {
        self.materialise(model, state);
        if self.switch_if_due(model, state)? {
            return self.with_sparse(|t, w| t.solve(model, state, loads, w));
        }
        let n = model.dof_count();
        let start = SolveStart::new(model, state, loads, model.settings.implicit_tolerance);
        let (f_ext, target, reference) = (&start.f_ext, start.target, start.reference);
        let factorizations_before = self.total_factorizations;
        self.ensure_slots(model, state, &[])?;
        // Aim below the tolerance (`AIM`), accept the tolerance once a round stops
        // gaining (round-off).
        let aim = start.aim(AIM * model.settings.implicit_tolerance);
        let mut r = vec![0.0; n];
        let mut iterations = 0;
        let mut rel = f64::INFINITY;
        let mut last = f64::INFINITY;
        for _round in 0..=ROUNDS {
            let rn = residual(model, state, &state.u, f_ext, &mut r);
            rel = rn / reference;
            if !rn.is_finite() {
                return Err(non_finite(&r, iterations));
            }
            if converged(rn, aim, target, last) {
                let factorizations = self.total_factorizations - factorizations_before;
                return Ok(start.report(iterations, rn, factorizations));
            }
            last = rn;
            if iterations >= model.settings.implicit_max_iterations {
                break;
            }
            let (u_lin, q_lin, phi0) = self.linearise(model, state, &r);
            self.anchor = Some(std::sync::Arc::new(Anchor {
                u_lin: u_lin.clone(),
                beta: face_weights(model, loads),
                boundary_stress: loads.boundary_stress,
            }));
            let (psi, its, _) = self.condensed_newton(
                model,
                state,
                phi0,
                &q_lin,
                0.5 * aim,
                model.settings.implicit_max_iterations - iterations,
                None,
            );
            iterations += its.max(1);
            let back = self.base_solve_vec(&self.spread(model, &psi));
            for i in 0..n {
                state.u[i] = u_lin[i] - back[i];
            }
        }
        // Out of rounds or iterations: the state as it is, if within the tolerance.
        let rn = residual(model, state, &state.u, f_ext, &mut r);
        if rn <= target {
            let factorizations = self.total_factorizations - factorizations_before;
            return Ok(start.report(iterations, rn, factorizations));
        }
        rel = rel.min(rn / reference);
        Err(MechError::NotConverged {
            solver: SolverKind::Implicit,
            iterations,
            residual: rel,
        })
    }

    /// Writes a pending [`Self::solve_near`] solution into `state.u` (one
    /// back-substitution); nothing when none is pending.
    pub fn materialise(&mut self, model: &MechModel, state: &mut MechState) {
        let Some(p) = self.pending.take() else {
            return;
        };
        let Some(anchor) = self.anchor.clone() else {
            return;
        };
        let mut x = p.x;
        x.resize(2 * self.slots.springs.len(), 0.0);
        let back = self.base_solve_vec(&self.spread(model, &x));
        for (u, (a, b)) in state.u.iter_mut().zip(anchor.u_lin.iter().zip(&back)) {
            *u = a + b;
        }
    }

    /// Drops a pending solution (the caller restores the state it belongs to).
    pub fn discard_pending(&mut self) {
        self.pending = None;
    }

    /// The anchor and pending solution, to go with a saved copy of the state.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            anchor: self.anchor.clone(),
            pending: self.pending.clone(),
        }
    }

    /// The anchor of the last full solve that iterated, if any (for a checkpoint).
    pub fn anchor(&self) -> Option<Anchor> {
        self.anchor.as_deref().cloned()
    }

    /// Sets the anchor (from a checkpoint of a solver of the same model and slots).
    pub fn set_anchor(&mut self, anchor: Option<Anchor>) {
        self.anchor = anchor.map(std::sync::Arc::new);
    }

    /// Back to a [`Self::snapshot`] (with the state saved beside it).
    pub fn restore(&mut self, snapshot: Snapshot) {
        self.anchor = snapshot.anchor;
        self.pending = snapshot.pending;
    }

    /// Elongations (g, s) of slot spring `s` while a solution is pending (the state's u
    /// is then out of date); `None` otherwise or for other springs.
    pub fn pending_kinematics(&self, s: usize) -> Option<(f64, f64)> {
        let p = self.pending.as_ref()?;
        let i = *self.slots.index.get(&s)?;
        Some((*p.q.get(2 * i)?, *p.q.get(2 * i + 1)?))
    }

    /// The slots' elongations now: the pending ones, or those of the state's u.
    fn current_coordinates(&self, model: &MechModel, state: &MechState) -> Vec<f64> {
        match &self.pending {
            Some(p) => p.q.clone(),
            None => self.coordinates(model, state, &state.u),
        }
    }

    /// [`Self::solve`] from the anchor of the last full solve when the loads differ from
    /// its loads only in face pressures on slot springs: q_lin from G Δβ and the
    /// condensed Newton, whose residual ‖V F‖ is the true one; the solution is left
    /// pending (u is rebuilt by [`Self::materialise`]), and the full solve's rounds take
    /// over when it is above the tolerance.
    pub fn solve_near(
        &mut self,
        model: &MechModel,
        state: &mut MechState,
        loads: &Loads,
    ) -> Result<SolveReport, MechError> {
        if self.sparse_ready(model)? {
            return self.solve(model, state, loads);
        }
        if !self.anchor_serves(loads) {
            return self.solve(model, state, loads);
        }
        self.ensure_slots(model, state, &[])?;
        let start = self.start(model, state, loads);
        let aim = start.aim(AIM * model.settings.implicit_tolerance);
        let Some((dbeta, q_lin)) = self.near_linear(model, state, loads) else {
            return self.solve(model, state, loads);
        };
        let q0 = self.current_coordinates(model, state);
        let phi0 = self.departure(model, state, &q0);
        let (psi, its, rn) = self.condensed_newton(
            model,
            state,
            phi0,
            &q_lin,
            0.5 * aim,
            model.settings.implicit_max_iterations,
            None,
        );
        let x: Vec<f64> = dbeta.iter().zip(&psi).map(|(d, p)| d - p).collect();
        let gpsi = self.green_times(&psi);
        let q: Vec<f64> = q_lin.iter().zip(&gpsi).map(|(a, b)| a - b).collect();
        // ‖V F‖ is the true residual of u = u_lin + K₀⁻¹ V x (u_lin solved to round-off);
        // the state's u is rebuilt and checked when the whole mesh is needed.
        self.pending = Some(Pending { x, q });
        if rn <= start.target {
            return Ok(start.report(its.max(1), rn, 0));
        }
        let mut report = self.solve(model, state, loads)?;
        report.iterations += its.max(1);
        Ok(report)
    }

    /// Whether the anchor serves `loads` ([`Self::solve_near`]): the same boundary stress,
    /// and face pressures on slot springs only.
    fn anchor_serves(&self, loads: &Loads) -> bool {
        self.anchor.as_ref().is_some_and(|a| {
            a.boundary_stress == loads.boundary_stress
                && loads.face_pressure.iter().all(|&(k, _)| {
                    let k = k as usize;
                    self.slots.index.contains_key(&(2 * k))
                        && self.slots.index.contains_key(&(2 * k + 1))
                })
        })
    }

    /// For `loads` the anchor serves: their slot weights less the anchor's, Δβ, and the
    /// slots' elongations of the bonded response to them, q_lin = q(u_lin) + G Δβ.
    /// `None` when a loaded spring of the anchor is no longer a slot (start afresh).
    fn near_linear(
        &self,
        model: &MechModel,
        state: &MechState,
        loads: &Loads,
    ) -> Option<(Vec<f64>, Vec<f64>)> {
        let anchor = self.anchor.clone().expect("usable anchor");
        let beta = face_weights(model, loads);
        let mut dbeta = vec![0.0; 2 * self.slots.springs.len()];
        for (&sp, &w) in &beta {
            dbeta[2 * self.slots.index[&sp]] += w;
        }
        for (&sp, &w) in &anchor.beta {
            dbeta[2 * *self.slots.index.get(&sp)?] -= w;
        }
        let gd = self.green_times(&dbeta);
        let q_lin: Vec<f64> = self
            .coordinates(model, state, &anchor.u_lin)
            .iter()
            .zip(&gd)
            .map(|(a, b)| a + b)
            .collect();
        Some((dbeta, q_lin))
    }

    /// Solves J X = B with the Newton tangent J = K₀ + V Φ' Vᵀ at `state` (Woodbury:
    /// X = K₀⁻¹ B − K₀⁻¹ V ψ with (I + Φ' G) ψ = Φ' Vᵀ K₀⁻¹ B). B and X run over all
    /// degrees of freedom: rows of fixed ones are ignored in B and zero in X.
    pub fn solve_tangent(
        &mut self,
        model: &MechModel,
        state: &MechState,
        b: faer::MatRef<'_, f64>,
    ) -> Result<Mat<f64>, MechError> {
        if self.sparse_ready(model)? {
            return self.with_sparse(|t, w| t.solve_tangent(model, state, b, w));
        }
        self.ensure_slots(model, state, &[])?;
        let y = self.base_solve(b);
        let m2 = 2 * self.slots.springs.len();
        if m2 == 0 {
            return Ok(y);
        }
        let q = self.current_coordinates(model, state);
        let tangents = self.departure_tangents(model, state, &q, false);
        let mut rhs = Mat::<f64>::zeros(m2, b.ncols());
        for (i, &s) in self.slots.springs.iter().enumerate() {
            let (dofs, v) = directions(model, s);
            let d = &tangents[i];
            for j in 0..b.ncols() {
                let z: [f64; 2] =
                    std::array::from_fn(|e| (0..4).map(|k| v[e][k] * y[(dofs[k], j)]).sum());
                for r in 0..2 {
                    rhs[(2 * i + r, j)] = d[r][0] * z[0] + d[r][1] * z[1];
                }
            }
        }
        let psi = self.newton_solve(&tangents, rhs.as_ref());
        let mut spread = Mat::<f64>::zeros(b.nrows(), b.ncols());
        for j in 0..b.ncols() {
            let col: Vec<f64> = (0..m2).map(|i| psi[(i, j)]).collect();
            for (i, v) in self.spread(model, &col).into_iter().enumerate() {
                spread[(i, j)] = v;
            }
        }
        let back = self.base_solve(spread.as_ref());
        Ok(Mat::<f64>::from_fn(b.nrows(), b.ncols(), |i, j| {
            y[(i, j)] - back[(i, j)]
        }))
    }

    /// The correction (δu, δp) of the coupled Newton system bordered by `border`
    /// ([`Border`]: the mechanics' Newton tangent at `state` with the pressure unknowns'
    /// face loads, rows and block), solved as one sparse system; `None` when it is
    /// singular. Only with the sparse tangent in use (`tangent_in_use`): the condensed
    /// path forms the pressure system from `elongation_compliance` instead.
    pub fn bordered_solve(
        &mut self,
        model: &MechModel,
        state: &MechState,
        border: &Border<'_>,
    ) -> Result<Option<Correction>, MechError> {
        if self.sparse.is_none() {
            return Err(MechError::Factorization(
                "the bordered coupled system needs the sparse tangent".into(),
            ));
        }
        self.with_sparse(|t, w| t.bordered_solve(model, state, border, w))
    }

    /// Elongations `probes` — (spring, 0 for its normal elongation or 1 for its shear
    /// elongation) — under the loads `loads` (column c: forces Σ w · (normal direction of
    /// spring s) for (s, w) in `loads[c]`, N/m per unit value), with the Newton tangent at
    /// `state`: entry (p, c) = v_pᵀ J⁻¹ b_c, m per unit value. All in the condensed space
    /// (the springs become slots): Vᵀ J⁻¹ V β = G (I + Φ' G)⁻¹ β.
    pub fn elongation_compliance(
        &mut self,
        model: &MechModel,
        state: &MechState,
        loads: &[Vec<(usize, f64)>],
        probes: &[(usize, usize)],
    ) -> Result<Mat<f64>, MechError> {
        if self.sparse_ready(model)? {
            return self
                .with_sparse(|t, w| t.elongation_compliance(model, state, loads, probes, w));
        }
        self.ensure_slots_for(model, state, loads, probes)?;
        Ok(self
            .condensed_compliance(model, state, loads, probes, None)
            .0)
    }

    /// Makes the loaded and probed springs of a compliance slots.
    fn ensure_slots_for(
        &mut self,
        model: &MechModel,
        state: &MechState,
        loads: &[Vec<(usize, f64)>],
        probes: &[(usize, usize)],
    ) -> Result<(), MechError> {
        let mut extra: Vec<usize> = loads.iter().flatten().map(|&(s, _)| s).collect();
        extra.extend(probes.iter().map(|&(s, _)| s));
        self.ensure_slots(model, state, &extra)
    }

    /// [`Self::elongation_compliance`] on the condensed path, its slots made: the
    /// compliance G X at the probes with X = (I + Φ' G)⁻¹ [β | f] (β the loads' slot
    /// weights, f an optional further column in the slots' space, zero past its end),
    /// and X.
    fn condensed_compliance(
        &self,
        model: &MechModel,
        state: &MechState,
        loads: &[Vec<(usize, f64)>],
        probes: &[(usize, usize)],
        f: Option<&[f64]>,
    ) -> (Mat<f64>, Mat<f64>, Option<ActiveFactor>) {
        let m2 = 2 * self.slots.springs.len();
        let cols = loads.len() + usize::from(f.is_some());
        let q = self.current_coordinates(model, state);
        let tangents = self.departure_tangents(model, state, &q, false);
        let mut beta = Mat::<f64>::zeros(m2, cols);
        for (c, load) in loads.iter().enumerate() {
            for &(s, w) in load {
                beta[(2 * self.slots.index[&s], c)] += w;
            }
        }
        if let Some(f) = f {
            for (r, &v) in f.iter().enumerate() {
                beta[(r, loads.len())] = v;
            }
        }
        let factor = self.factor_active(&tangents);
        let x = self.solve_factored(factor.as_ref(), &tangents, beta.as_ref());
        // C = G X at the probes' rows, as one dense product over the rows where some column
        // of x is nonzero (x = β = 0 at the identity rows without a load, so the others
        // add nothing): G restricted to (probes, support) is gathered once, read down G's
        // columns (G is exactly symmetric, `add_slots`), and multiplied by faer's GEMM.
        // Done entry by entry, as gathered dot products, this product was about 70 % of
        // full-size two-well design 1's run past 70 s (`perf`; about 1 000 probes, 500
        // columns and 2 000 support rows). The columns are split into fixed blocks of
        // `PRODUCT_BLOCK`, each a sequential product, so that every entry's sum is the
        // same on any number of threads.
        let support: Vec<usize> = (0..m2)
            .filter(|&r| (0..cols).any(|c| x[(r, c)] != 0.0))
            .collect();
        let g = &self.slots.green;
        let rows: Vec<usize> = probes
            .iter()
            .map(|&(s, component)| 2 * self.slots.index[&s] + component.min(1))
            .collect();
        let mut g_block = Mat::<f64>::zeros(rows.len(), support.len());
        g_block
            .as_mut()
            .par_col_iter_mut()
            .enumerate()
            .for_each(|(k, mut out)| {
                let column = g.col(support[k]);
                for (p, &row) in rows.iter().enumerate() {
                    out[p] = column[row];
                }
            });
        let x_block = Mat::<f64>::from_fn(support.len(), cols, |k, c| x[(support[k], c)]);
        let mut c_out = Mat::<f64>::zeros(probes.len(), cols);
        let blocks: Vec<(usize, usize)> = (0..cols)
            .step_by(PRODUCT_BLOCK)
            .map(|start| (start, PRODUCT_BLOCK.min(cols - start)))
            .collect();
        let products: Vec<Mat<f64>> = blocks
            .par_iter()
            .map(|&(start, width)| {
                let mut out = Mat::<f64>::zeros(rows.len(), width);
                faer::linalg::matmul::matmul(
                    out.as_mut(),
                    faer::Accum::Replace,
                    g_block.as_ref(),
                    x_block.as_ref().subcols(start, width),
                    1.0,
                    faer::Par::Seq,
                );
                out
            })
            .collect();
        for (&(start, width), block) in blocks.iter().zip(&products) {
            c_out
                .as_mut()
                .subcols_mut(start, width)
                .copy_from(block.as_ref());
        }
        (c_out, x, factor)
    }
}

/// Columns of one sequential block of the condensed compliance's product G X
/// (`condensed_compliance`): a fixed split, so that the product is the same to the bit on
/// any number of threads.
const PRODUCT_BLOCK: usize = 64;

/// The error of a solve whose residual `r` went non-finite after `iterations`.
pub(crate) fn non_finite(r: &[f64], iterations: usize) -> MechError {
    let dof = r.iter().position(|x| !x.is_finite()).unwrap_or(0);
    MechError::NonFinite {
        dof,
        node: dof / 2,
        iterations,
    }
}

/// A solve's stopping rule: its residual `rn` at the aim (`AIM` of the tolerance), or
/// within the tolerance's `target` once an iteration (or round) stopped gaining on the
/// `last` one (round-off).
pub(crate) fn converged(rn: f64, aim: f64, target: f64, last: f64) -> bool {
    rn <= aim || (rn <= target && rn > 0.5 * last)
}

/// Longest fraction (≤ 1) of a correction that takes no sliding spring past the centre
/// of its stick cone, over `springs`: (spring, its elongations (g, s), the correction's
/// change of s). See [`ImplicitSolver::slip_reversal_step`] for why.
pub(crate) fn slip_reversal_limit(
    model: &MechModel,
    state: &MechState,
    springs: impl Iterator<Item = (usize, (f64, f64), f64)>,
) -> f64 {
    let mut alpha = 1.0f64;
    for (s, (g, sh), dsh) in springs {
        // A held slip has no reversal (its force keeps its sign).
        if spring_law(model, state, s, g, sh).2 != Regime::Slip
            || state.held_friction.contains_key(&s)
        {
            continue;
        }
        let slip = state.springs[s].slip;
        let t0 = sh - slip;
        let t1 = sh + dsh - slip;
        if t0 * t1 < 0.0 {
            alpha = alpha.min(t0 / (t0 - t1));
        }
    }
    alpha
}

/// [`slip_reversal_limit`] over every spring departing from the bonded law, for the
/// correction `du` of the whole mesh's displacements.
pub(crate) fn slip_reversal_fraction(model: &MechModel, state: &MechState, du: &[f64]) -> f64 {
    slip_reversal_limit(
        model,
        state,
        (0..model.springs.len())
            .filter(|&s| departs(state, s))
            .map(|s| {
                let (dofs, v) = super::sparse_tangent::directions(model, s);
                let dsh: f64 = (0..4).map(|k| v[1][k] * du[dofs[k]]).sum();
                (s, spring_kinematics(model, state, &state.u, s), dsh)
            }),
    )
}

/// Calls `emit(row, col, value)` for every lower-triangle entry of the bonded stiffness
/// K₀ in a fixed order.
fn for_each_entry(model: &MechModel, eq: &[usize], mut emit: impl FnMut(usize, usize, f64)) {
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
    for (s, sp) in model.springs.iter().enumerate() {
        let (dofs, v) = directions(model, s);
        for r in 0..4 {
            for c in 0..=r {
                put(
                    dofs[r],
                    dofs[c],
                    sp.kn * v[0][r] * v[0][c] + sp.ks * v[1][r] * v[1][c],
                );
            }
        }
    }
}

/// Factorises the bonded stiffness K₀ (pattern, fill-reducing ordering, numeric factor).
fn factor_bonded(model: &MechModel) -> Result<Base, MechError> {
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
    let mut values = Vec::new();
    for_each_entry(model, &eq, |r, c, v| {
        pairs.push(Pair { row: r, col: c });
        values.push(v);
    });
    let err = |e: &dyn std::fmt::Debug| MechError::Factorization(format!("{e:?}"));
    let (symbolic, argsort) =
        SymbolicSparseColMat::try_new_from_indices(next, next, &pairs).map_err(|e| err(&e))?;
    let llt_symbolic =
        SymbolicLlt::try_new(symbolic.as_ref(), faer::Side::Lower).map_err(|e| err(&e))?;
    let k = SparseColMat::<usize, f64>::new_from_argsort(symbolic, &argsort, &values)
        .map_err(|e| err(&e))?;
    faer::set_global_parallelism(faer::Par::rayon(FACTOR_TASKS));
    let llt = Llt::try_new_with_symbolic(llt_symbolic, k.as_ref(), faer::Side::Lower)
        .map_err(|e| err(&e))?;
    Ok(Base {
        eq,
        neq: next,
        llt,
        key: (model.dof_count(), model.springs.len()),
    })
}

/// The Newton tangent K₀ + Σ_slots V Φ' Vᵀ as a dense matrix over all degrees of freedom,
/// fixed ones included, with the exact spring tangents ([`spring_tangent`]) when `exact`:
/// for checking on small models only.
pub fn dense_tangent_for_check(model: &MechModel, state: &MechState, exact: bool) -> Vec<Vec<f64>> {
    let n = model.dof_count();
    let eq: Vec<usize> = (0..n).collect();
    let mut k = vec![vec![0.0; n]; n];
    for_each_entry(model, &eq, |r, c, v| {
        k[r][c] += v;
        if r != c {
            k[c][r] += v;
        }
    });
    for s in (0..model.springs.len()).filter(|&s| departs(state, s)) {
        let sp = &model.springs[s];
        let (g, sh) = spring_kinematics(model, state, &state.u, s);
        let mut d = if exact {
            spring_tangent(model, state, s, g, sh)
        } else {
            newton_tangent(model, state, s, (g, sh), false)
        };
        d[0][0] -= sp.kn;
        d[1][1] -= sp.ks;
        spring_entries(model, s, d, |r, c, val| k[r][c] += val);
    }
    k
}

#[cfg(test)]
mod tests;
