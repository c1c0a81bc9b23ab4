//! Dynamic relaxation (eq. 2.56–2.61): the static problem f_int(u) = f_ext solved as the
//! late-time limit of a damped pseudo-dynamic one, M ü + C u̇ + f_int(u) = f_ext, by
//! central differences (leapfrog) with a unit time step.
//!
//! - Mass scaling: m_i = `dr_mass_factor` · Σ_j |K_ij| (Gershgorin bound of the bonded
//!   stiffness), which makes the unit step stable for every node whatever its stiffness.
//! - Damping, adaptive in one of two ways ([`DrDamping`]):
//!   * kinetic (default): no viscous damping; whenever the kinetic energy passes a peak
//!     the velocities are reset to zero and the leapfrog restarts from rest;
//!   * viscous (Underwood 1983): C = c M with c = 2 ω₀, ω₀² the Rayleigh quotient of the
//!     displacement change since the start of the solve,
//!     ω₀² = Δuᵀ (f_int(u) − f_int(u₀)) / (Δuᵀ M Δu).
//!
//!   Measured on the 20 m patch (820 triangles, β = 1e-3), kinetic damping converged in
//!   24 k iterations and viscous in 233 k: the stiff interface springs keep high modes
//!   in Δu, so the Rayleigh quotient over-estimates ω₀ and over-damps.
//! - Convergence on the out-of-balance force relative to the applied unbalanced load:
//!   ‖f_ext − f_int(u)‖ ≤ tol · ‖f_ext − f_int(0)‖; the iteration cap returns
//!   [`MechError::NotConverged`] with the last iterate kept in the state.

use super::{
    internal_forces_with, Loads, MechError, MechModel, MechState, SolveReport, SolveStart,
    SolverKind,
};
use serde::{Deserialize, Serialize};

/// How dynamic relaxation damps the pseudo-dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DrDamping {
    #[default]
    Kinetic,
    Viscous,
}

/// Dynamic-relaxation solver; keeps its work arrays between solves.
#[derive(Debug, Default)]
pub struct DynamicRelaxation {
    /// Total iterations over all solves.
    pub total_iterations: usize,
}

impl DynamicRelaxation {
    pub fn solve(
        &mut self,
        model: &MechModel,
        state: &mut MechState,
        loads: &Loads,
    ) -> Result<SolveReport, MechError> {
        let n = model.dof_count();
        let settings = &model.settings;
        let viscous = settings.dr_damping == DrDamping::Viscous;
        let start = SolveStart::new(model, state, loads, settings.dr_tolerance);
        let (f_ext, target, reference) = (&start.f_ext, start.target, start.reference);
        let mass: Vec<f64> = model
            .row_stiffness
            .iter()
            .map(|k| settings.dr_mass_factor * k)
            .collect();
        // 1 for free degrees of freedom, 0 for the fixed ones.
        let mut free = vec![1.0; n];
        for &d in &model.fixed {
            free[d] = 0.0;
        }
        let u0 = state.u.clone();
        let mut spring_force = vec![[0.0; 2]; model.springs.len()];
        let mut f0 = vec![0.0; n];
        if viscous {
            internal_forces_with(model, state, &u0, &mut f0, &mut spring_force);
        }
        let mut f = vec![0.0; n];
        let mut v = vec![0.0; n];
        let mut last_ke = 0.0;
        let mut restart = true;
        let mut rel = f64::INFINITY;
        for it in 0..settings.dr_max_iterations {
            internal_forces_with(model, state, &state.u, &mut f, &mut spring_force);
            let c = if viscous {
                let (mut num, mut den) = (0.0, 0.0);
                for i in 0..n {
                    let du = state.u[i] - u0[i];
                    num += du * (f[i] - f0[i]);
                    den += du * du * mass[i];
                }
                if den > 0.0 && num > 0.0 {
                    (2.0 * (num / den).sqrt()).min(1.9)
                } else {
                    0.0
                }
            } else {
                0.0
            };
            let a = (2.0 - c) / (2.0 + c);
            // Leapfrog start from rest: v^{1/2} = (Δt/2) a^0.
            let b = if restart { 0.5 } else { 2.0 / (2.0 + c) };
            // One fused sweep: residual norm, velocity, kinetic energy and position.
            let (mut rn2, mut ke) = (0.0, 0.0);
            for i in 0..n {
                let ri = (f_ext[i] - f[i]) * free[i];
                rn2 += ri * ri;
                let vi = a * v[i] + b * ri / mass[i];
                v[i] = vi;
                ke += mass[i] * vi * vi;
                state.u[i] += vi;
            }
            let rn = rn2.sqrt();
            rel = rn / reference;
            if !rn.is_finite() {
                let dof = (0..n)
                    .position(|i| !(f[i].is_finite() && state.u[i].is_finite()))
                    .unwrap_or(0);
                return Err(MechError::NonFinite {
                    dof,
                    node: dof / 2,
                    iterations: it,
                });
            }
            if rn <= target || (!viscous && ke < last_ke) {
                // Converged at the current point, or the kinetic energy peaked: take the
                // step back and (when not converged) restart from rest.
                for (ui, vi) in state.u.iter_mut().zip(v.iter_mut()) {
                    *ui -= *vi;
                    *vi = 0.0;
                }
                if rn <= target {
                    self.total_iterations += it;
                    return Ok(start.report(it, rn, 0));
                }
                restart = true;
                ke = 0.0;
            } else {
                restart = false;
            }
            last_ke = ke;
        }
        self.total_iterations += settings.dr_max_iterations;
        Err(MechError::NotConverged {
            solver: SolverKind::DynamicRelaxation,
            iterations: settings.dr_max_iterations,
            residual: rel,
        })
    }
}
