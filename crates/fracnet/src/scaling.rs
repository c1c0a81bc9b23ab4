//! Cases of the solver scaling benchmark (`fracnet bench --scaling`): a square of rock
//! with a given number of triangles, cut by parallel straight fractures holding a given
//! number of broken springs, pressurised on their faces; and the measure of one coupled
//! iteration's mechanics on it.
//!
//! A coupled (pressure Newton) iteration asks the mechanics for two things: the
//! equilibrium at the new fracture pressures, and the pressure correction, which needs
//! the widths' dependence on the pressures: the condensed path forms the compliance ∂w/∂p
//! of every element end's opening to a unit pressure at every flow node and solves the
//! dense pressure system; the sparse one solves the bordered (u, p) system instead
//! (`ImplicitSolver::bordered_solve`). [`measure`] times both after a first solve (the set-up: the factor of the bonded mesh and the condensed Green's
//! matrix, or the sparse pattern), with the pressure raised by 1 %, as the coupled
//! iteration does between its iterates. Every fracture is open, so every broken spring
//! departs from the bonded law: the condensed path's worst case, and that of a
//! pressurised network.

use crate::material::Elasticity;
use crate::mechanics::implicit::{dense_lu_solve, Border};
use crate::mechanics::{
    InterfaceStrength, Loads, MechModel, MechState, MechanicsSettings, Rock, Solver, SolverKind,
    TangentStrategy,
};
use crate::mesh::{ConstraintSegment, InterfaceTag, Mesh, MeshSpec};
use std::time::Instant;

/// Side of the square, m.
const SIDE: f64 = 100.0;
/// Compressive far-field stress, both directions, Pa.
const STRESS: f64 = 10e6;
/// Pressure on the fractures' faces, Pa: above the closure stress, so they open.
const PRESSURE: f64 = 12e6;
/// The solves' tolerance (`MechanicsSettings::implicit_tolerance`): 1e-9, not the
/// default 1e-10, at which the condensed path stalls on these networks (measured: relative
/// residuals 1.3e-10 at 10 k triangles and 2.5e-10 at 50 k with 1 000 broken springs,
/// after 100 iterations); both tangents are measured at the same tolerance.
const TOLERANCE: f64 = 1e-9;
/// Solves that raise the pressure to `PRESSURE` before the measured iteration.
const RAMP: usize = 4;
/// Fracture length as a fraction of the side (centred; the strips between fractures
/// stay bonded at both ends).
const LENGTH_FRACTION: f64 = 0.9;
/// Conductance between pressure unknowns that share a vertex, m³/(Pa·s) per unit height
/// times the step (Δt w³ / 12 μ h with w = 1 mm, μ = 1 mPa·s, h = 1 m, Δt = 0.1 s).
const CONDUCTANCE: f64 = 1e-8;

/// A benchmark case: the model, its initial state with the fractures cut, the loads and
/// the cut interfaces.
pub struct Case {
    pub model: MechModel,
    pub state: MechState,
    pub loads: Loads,
    pub cut: Vec<usize>,
}

/// Why a case cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    #[error("mesh: {0}")]
    Mesh(String),
    #[error(
        "{broken} broken springs need {fractures} fractures {spacing:.2} m apart, closer than \
         1.5 elements ({element_size:.2} m): use more triangles or fewer broken springs"
    )]
    TooDense {
        broken: usize,
        fractures: usize,
        spacing: f64,
        element_size: f64,
    },
}

/// Element size whose mesh of the square has about `triangles` triangles.
fn element_size_for(triangles: usize) -> f64 {
    let (mut lo, mut hi) = (1e-3 * SIDE, 0.5 * SIDE);
    for _ in 0..60 {
        let mid = (lo * hi).sqrt();
        let est = MeshSpec::rectangle(SIDE, SIDE, mid, 1).estimated_triangles();
        if est > triangles as f64 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo * hi).sqrt()
}

/// A square of about `triangles` triangles cut by parallel horizontal fractures holding
/// about `broken` broken springs (two per cut interface), open under `PRESSURE`.
pub fn case(triangles: usize, broken: usize, tangent: TangentStrategy) -> Result<Case, CaseError> {
    let h = element_size_for(triangles);
    let length = LENGTH_FRACTION * SIDE;
    let per_fracture = 2.0 * length / h;
    let fractures = ((broken as f64 / per_fracture).ceil() as usize).max(1);
    let spacing = SIDE / (fractures + 1) as f64;
    if spacing < 1.5 * h {
        return Err(CaseError::TooDense {
            broken,
            fractures,
            spacing,
            element_size: h,
        });
    }
    let mut spec = MeshSpec::rectangle(SIDE, SIDE, h, 1);
    let x0 = 0.5 * (SIDE - length);
    for i in 0..fractures {
        let y = spacing * (i + 1) as f64;
        spec.constraints.push(ConstraintSegment {
            from: [x0, y],
            to: [x0 + length, y],
            tag: InterfaceTag::Matrix,
        });
    }
    let mesh = Mesh::build(&spec).map_err(|e| CaseError::Mesh(e.to_string()))?;
    let rock = Rock {
        elasticity: Elasticity::isotropic(20e9, 0.2),
        density: 2600.0,
        matrix: InterfaceStrength::new(5e6, 20e6, 30.0),
        natural_fractures: vec![],
        bedding_planes: vec![],
        fracture_energy: None,
    };
    let settings = MechanicsSettings {
        tangent,
        implicit_tolerance: TOLERANCE,
        ..MechanicsSettings::default()
    };
    let model = MechModel::new(
        mesh,
        rock,
        crate::mechanics::Stress::from_compressive(STRESS, STRESS, 0.0),
        settings,
    );
    let mut state = MechState::initial(&model);
    let on_fracture = |v: u32| {
        let [x, y] = model.mesh.vertices[v as usize];
        let k = (y / spacing).round();
        k >= 1.0
            && k <= fractures as f64
            && (y - k * spacing).abs() < 1e-9
            && (x0 - 1e-9..=x0 + length + 1e-9).contains(&x)
    };
    let cut = state.precut_where(&model, |k| {
        model.mesh.interfaces[k]
            .vertices
            .iter()
            .all(|&v| on_fracture(v))
    });
    let loads = Loads {
        face_pressure: cut.iter().map(|&k| (k as u32, [PRESSURE; 2])).collect(),
        ..Loads::default()
    };
    Ok(Case {
        model,
        state,
        loads,
        cut,
    })
}

/// What one coupled iteration's mechanics cost on a case.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Measure {
    pub triangles: usize,
    pub degrees_of_freedom: usize,
    pub broken_springs: usize,
    /// `condensed` or `sparse`.
    pub solver: String,
    /// The first solve: factor(s), Green's matrix or pattern, equilibrium, s.
    pub setup_seconds: f64,
    /// Equilibrium at the raised pressure, s.
    pub solve_seconds: f64,
    /// The pressure correction with one unknown per cut interface: the compliance of
    /// every cut spring's normal elongation to a unit pressure on every cut interface and
    /// the dense pressure system (condensed), or the bordered (u, p) system (sparse), s.
    pub pressure_seconds: f64,
    /// `solve_seconds + pressure_seconds`.
    pub seconds_per_iteration: f64,
    /// Numeric factorisations within the iteration.
    pub factorizations: usize,
    /// Pressure unknowns (flow nodes of a real network).
    pub pressure_unknowns: usize,
    /// Peak resident memory of the process that measured the case alone, bytes (0 when
    /// not known: set by the caller, `fracnet bench --scaling`).
    pub peak_memory_bytes: u64,
}

/// Times one coupled iteration's mechanics on `case` with its model's tangent strategy.
pub fn measure(case: &Case) -> Result<Measure, crate::mechanics::MechError> {
    let Case {
        model,
        state,
        loads,
        cut,
    } = case;
    let mut state = state.clone();
    let mut solver = Solver::new(SolverKind::Implicit);
    // The pressure is raised to its value in `RAMP` solves (from the shut far-field
    // state in one, the Newton iterations of both tangents stalled at 3e-3 of the load
    // with 4 000 broken springs in 50 k triangles).
    let clock = Instant::now();
    for step in 1..=RAMP {
        let part = Loads {
            face_pressure: loads
                .face_pressure
                .iter()
                .map(|&(k, p)| (k, p.map(|x| x * step as f64 / RAMP as f64)))
                .collect(),
            ..loads.clone()
        };
        solver.solve(model, &mut state, &part)?;
    }
    let setup_seconds = clock.elapsed().as_secs_f64();
    let raised = Loads {
        face_pressure: loads
            .face_pressure
            .iter()
            .map(|&(k, p)| (k, p.map(|x| 1.01 * x)))
            .collect(),
        ..loads.clone()
    };
    let implicit = solver.implicit_mut().expect("implicit solver");
    let before = implicit.total_factorizations;
    let clock = Instant::now();
    implicit.solve_near(model, &mut state, &raised)?;
    let solve_seconds = clock.elapsed().as_secs_f64();
    // The pressure correction of a flow network with one unknown per cut interface:
    // a unit pressure on both of its ends, its stored volume following both springs'
    // normal elongations, conduction to the interfaces it shares a vertex with.
    let columns: Vec<Vec<(usize, f64)>> = cut
        .iter()
        .map(|&k| {
            let shares = crate::mechanics::face_shares(model.mesh.interfaces[k].length, [1.0; 2]);
            vec![(2 * k, shares[0]), (2 * k + 1, shares[1])]
        })
        .collect();
    let rows: Vec<Vec<(usize, usize, f64)>> = cut
        .iter()
        .map(|&k| {
            let half = 0.5 * model.mesh.interfaces[k].length;
            vec![(2 * k, 0, half), (2 * k + 1, 0, half)]
        })
        .collect();
    let mut by_vertex: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
    for (i, &k) in cut.iter().enumerate() {
        for &v in &model.mesh.interfaces[k].vertices {
            by_vertex.entry(v).or_default().push(i);
        }
    }
    let mut block = Vec::new();
    for list in by_vertex.values() {
        for &a in list {
            for &b in list {
                let value = if a == b { CONDUCTANCE } else { -CONDUCTANCE };
                block.push((a, b, value));
            }
        }
    }
    let held = vec![false; cut.len()];
    let rhs: Vec<f64> = (0..cut.len()).map(|i| 1e-6 * (i as f64).sin()).collect();
    let clock = Instant::now();
    if implicit.tangent_in_use() == TangentStrategy::Sparse {
        let border = Border {
            loads: &columns,
            rows: &rows,
            block: &block,
            held: &held,
            rhs: &rhs,
            forces: None,
        };
        implicit.bordered_solve(model, &state, &border)?;
    } else {
        let probes: Vec<(usize, usize)> = cut
            .iter()
            .flat_map(|&k| [(2 * k, 0), (2 * k + 1, 0)])
            .collect();
        let c = implicit.elongation_compliance(model, &state, &columns, &probes)?;
        let n = cut.len();
        let mut jac = faer::Mat::<f64>::zeros(n, n);
        for (i, row) in rows.iter().enumerate() {
            for (j, &(_, _, coef)) in row.iter().enumerate() {
                for col in 0..n {
                    jac[(i, col)] += coef * c[(2 * i + j, col)];
                }
            }
        }
        for &(a, b, v) in &block {
            jac[(a, b)] += v;
        }
        let b = faer::Mat::<f64>::from_fn(n, 1, |i, _| rhs[i]);
        dense_lu_solve(jac, b.as_ref());
    }
    let pressure_seconds = clock.elapsed().as_secs_f64();
    Ok(Measure {
        triangles: model.mesh.triangles.len(),
        degrees_of_freedom: model.dof_count(),
        broken_springs: 2 * cut.len(),
        solver: model.settings.tangent.to_string(),
        setup_seconds,
        solve_seconds,
        pressure_seconds,
        seconds_per_iteration: solve_seconds + pressure_seconds,
        factorizations: implicit.total_factorizations - before,
        pressure_unknowns: columns.len(),
        peak_memory_bytes: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanics::implicit::crossover_springs;

    /// `TangentStrategy::Auto` keeps the condensed path below the crossover and switches
    /// to the sparse tangent at it, where it reaches the equilibrium the condensed path
    /// finds (displacements within 1e-8 of the largest: both stop at 1e-9 of the load).
    #[test]
    fn auto_switches_at_the_crossover_and_keeps_the_equilibrium() {
        let few = case(2_000, 60, TangentStrategy::Auto).unwrap();
        let dofs = few.model.dof_count();
        let crossover = crossover_springs(dofs);
        assert!(
            2 * few.cut.len() < crossover,
            "{} vs {crossover}",
            2 * few.cut.len()
        );
        let mut solver = Solver::new(SolverKind::Implicit);
        let mut st = few.state.clone();
        solver.solve(&few.model, &mut st, &few.loads).unwrap();
        let used = solver.implicit().unwrap().tangent_in_use();
        assert_eq!(used, TangentStrategy::Condensed);

        let many = case(2_000, crossover + 100, TangentStrategy::Auto).unwrap();
        assert!(2 * many.cut.len() >= crossover);
        let mut solver = Solver::new(SolverKind::Implicit);
        let mut auto = many.state.clone();
        solver.solve(&many.model, &mut auto, &many.loads).unwrap();
        let used = solver.implicit().unwrap().tangent_in_use();
        assert_eq!(used, TangentStrategy::Sparse);
        let mut settings = many.model.settings;
        settings.tangent = TangentStrategy::Condensed;
        let condensed = MechModel {
            settings,
            ..many.model.clone()
        };
        let mut reference = many.state.clone();
        Solver::new(SolverKind::Implicit)
            .solve(&condensed, &mut reference, &many.loads)
            .unwrap();
        let mag = reference.u.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        let gap = auto
            .u
            .iter()
            .zip(&reference.u)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(gap <= 1e-8 * mag, "{gap:e} of {mag:e}");
    }
}
