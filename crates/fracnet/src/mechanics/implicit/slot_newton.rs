//! The mechanics of the monolithic coupled Newton on the condensed tangent, kept in the
//! slots' space (`coupling/monolithic.rs`).
//!
//! An iterate's displacements are u(ψ) = u_lin + K₀⁻¹ V (Δβ − ψ): the bonded mesh's
//! response to the loads (the anchor's, plus the slot weights Δβ of the face-pressure
//! change) less its response to the slots' departure forces ψ. The slots' elongations are
//! then q = q_lin − G ψ, and the out-of-balance forces are V F with F = ψ − φ(q)
//! (`condensed_residual`), so the iteration needs no back-substitution over the mesh until
//! it ends ([`ImplicitSolver::materialise`]). Its Newton correction in (ψ, p) comes out of
//! the compliance's own solve with F as one column more: with B the slot weights of unit
//! node pressures and X = (I + Φ' G)⁻¹ [B | F],
//!
//! ```text
//!   δq = G X [δp; 1],   δψ = B δp − X [δp; 1],
//! ```
//!
//! the elongation change the pressure correction is built on, and the departure forces'
//! change that goes with it (from (I + Φ' G) δψ − Φ' G B δp = −F). The displacement change
//! is K₀⁻¹ V (B δp − δψ) = K₀⁻¹ V X [δp; 1], the full-space correction J⁻¹ (r_u + S δp).

use super::{ImplicitSolver, Pending, AIM};
use crate::mechanics::{Loads, MechError, MechModel, MechState};
use faer::Mat;

/// A monolithic iterate's mechanics in the slots' space: its departure forces ψ and, once
/// evaluated ([`ImplicitSolver::slot_evaluate`]), F = ψ − φ(q) there.
#[derive(Clone)]
pub struct SlotIterate {
    psi: Vec<f64>,
    f: Vec<f64>,
}

impl SlotIterate {
    /// The iterate at ψ + α δψ (F to be evaluated).
    pub fn moved(&self, dpsi: &[f64], alpha: f64) -> SlotIterate {
        let mut psi = self.psi.clone();
        psi.resize(psi.len().max(dpsi.len()), 0.0);
        for (p, d) in psi.iter_mut().zip(dpsi) {
            *p += alpha * d;
        }
        SlotIterate { psi, f: Vec::new() }
    }
}

/// The mechanics of a Newton correction ([`ImplicitSolver::slot_correction`]).
pub struct SlotCorrection {
    /// Elongation changes at the probes: per unit pressure at each node (columns 0..n) and
    /// under F at fixed pressures (column n), m.
    pub compliance: Mat<f64>,
    /// X = (I + Φ' G)⁻¹ [B | F].
    x: Mat<f64>,
}

fn unserved() -> MechError {
    MechError::Factorization("the slots' iterate needs loads its anchor serves".into())
}

impl ImplicitSolver {
    /// The slots' form of the solution [`Self::solve_near`] left pending at `loads`:
    /// ψ = Δβ − x. `None` on the sparse path, without a pending solution, or for loads the
    /// anchor does not serve.
    pub fn slot_iterate(
        &mut self,
        model: &MechModel,
        state: &MechState,
        loads: &Loads,
    ) -> Option<SlotIterate> {
        self.held_factor = None;
        if self.sparse.is_some() || !self.anchor_serves(loads) {
            return None;
        }
        let x = self.pending.as_ref()?.x.clone();
        let (dbeta, _) = self.near_linear(model, state, loads)?;
        let psi = dbeta
            .iter()
            .enumerate()
            .map(|(i, d)| d - x.get(i).copied().unwrap_or(0.0))
            .collect();
        Some(SlotIterate { psi, f: Vec::new() })
    }

    /// Evaluates `it` at `loads`: F into it, its (x, q) left pending (so the slots'
    /// kinematics, and the fracture widths, are the iterate's). Returns ‖V F‖, the
    /// out-of-balance force of u(ψ), and the mechanics' target for it, N/m.
    pub fn slot_evaluate(
        &mut self,
        model: &MechModel,
        state: &MechState,
        loads: &Loads,
        it: &mut SlotIterate,
    ) -> Result<(f64, f64), MechError> {
        let (dbeta, q_lin) = self.near_linear(model, state, loads).ok_or_else(unserved)?;
        it.psi.resize(dbeta.len(), 0.0);
        let (rn, f, q) = self.condensed_residual(model, state, &it.psi, &q_lin);
        let x = dbeta.iter().zip(&it.psi).map(|(d, p)| d - p).collect();
        self.pending = Some(Pending { x, q });
        it.f = f;
        let start = self.start(model, state, loads);
        Ok((rn, start.target))
    }

    /// Re-equilibrates `it` at `loads` by the condensed Newton from its ψ (F to be
    /// evaluated again); returns the iterations taken.
    ///
    /// Its corrections are solved with the held factor (of the coupled correction's
    /// active block, or of this iteration's last factorised step) updated exactly to
    /// their tangents by a low-rank correction (`updated_solve`), and factorised anew
    /// only where that update is too large or inexact: a trial point lies along a
    /// correction from the iterate that factor was made at, and its tangents differ from
    /// it in a few dozen of the active block's rows (full-size two-well design 1 from its
    /// 60 s checkpoint, about 1 400 rows). Before, GMRES preconditioned with the same
    /// factor took 2–11 iterations a correction, each a solve with the factor.
    pub fn slot_equilibrate(
        &mut self,
        model: &MechModel,
        state: &MechState,
        loads: &Loads,
        it: &mut SlotIterate,
    ) -> Result<usize, MechError> {
        let (dbeta, q_lin) = self.near_linear(model, state, loads).ok_or_else(unserved)?;
        it.psi.resize(dbeta.len(), 0.0);
        let start = self.start(model, state, loads);
        let aim = start.aim(AIM * model.settings.implicit_tolerance);
        let mut held = self.held_factor.take();
        let (psi, its, _) = self.condensed_newton(
            model,
            state,
            std::mem::take(&mut it.psi),
            &q_lin,
            0.5 * aim,
            model.settings.implicit_max_iterations,
            Some(&mut held),
        );
        self.held_factor = held;
        it.psi = psi;
        Ok(its)
    }

    /// The mechanics of the Newton correction at `it` (as last evaluated, its state
    /// pending): the elongation compliance at `probes` to the unit node-pressure `loads`
    /// and to F ([`SlotCorrection::compliance`]), and X for [`Self::slot_step`].
    pub fn slot_correction(
        &mut self,
        model: &MechModel,
        state: &MechState,
        loads: &[Vec<(usize, f64)>],
        probes: &[(usize, usize)],
        it: &SlotIterate,
    ) -> Result<SlotCorrection, MechError> {
        self.ensure_slots_for(model, state, loads, probes)?;
        let (compliance, x, factor) =
            self.condensed_compliance(model, state, loads, probes, Some(&it.f));
        self.held_factor = factor;
        Ok(SlotCorrection { compliance, x })
    }

    /// For the pressure correction `dp` at the node-pressure `loads` of
    /// [`Self::slot_correction`]: δψ = B δp − X [δp; 1] and the displacement change in
    /// slot weights, X [δp; 1] (δu = K₀⁻¹ V X [δp; 1]).
    pub fn slot_step(
        &self,
        loads: &[Vec<(usize, f64)>],
        c: &SlotCorrection,
        dp: &[f64],
    ) -> (Vec<f64>, Vec<f64>) {
        let n = dp.len();
        let dx: Vec<f64> = (0..c.x.nrows())
            .map(|r| {
                let x = c.x.row(r);
                x[n] + (0..n).map(|col| x[col] * dp[col]).sum::<f64>()
            })
            .collect();
        let mut dpsi: Vec<f64> = dx.iter().map(|v| -v).collect();
        for (load, &dpc) in loads.iter().zip(dp) {
            for &(s, w) in load {
                dpsi[2 * self.slots.index[&s]] += w * dpc;
            }
        }
        (dpsi, dx)
    }

    /// The largest fraction of a correction whose displacement change in slot weights is
    /// `dx` ([`Self::slot_step`]) that takes no sliding spring past the centre of its
    /// stick cone (`slip_reversal_limit`), from the pending iterate.
    pub fn slot_slip_fraction(&self, model: &MechModel, state: &MechState, dx: &[f64]) -> f64 {
        let Some(pending) = self.pending.as_ref() else {
            return 1.0;
        };
        let dq = self.green_times(dx);
        self.slip_reversal_step(model, state, &pending.q, &dq)
    }
}
