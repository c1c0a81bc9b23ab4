//! Shear dilation of a closed frictional crack, and the storage it gives a fluid pumped
//! into it.
//!
//! A crack of length 2a in an infinite plane-strain solid under a normal stress σn and a
//! shear stress τ on its plane, filled with fluid at a uniform pressure p < σn (so it stays
//! shut) and sliding with friction μ = tan φr, carries the friction μ (σn − p) on its faces:
//! a uniform stress drop Δτ = τ − μ (σn − p), and the slip of a mode II crack,
//!
//!   δ(x) = (4 Δτ / E') √(a² − x²),        E' = E / (1 − ν²),
//!
//! the same ellipse as Sneddon's opening. With a dilation angle ψ the faces stand apart by
//! tan ψ |δ|, so the crack stores
//!
//!   V(p) = tan ψ ∫ δ dx = 2π tan ψ Δτ(p) a² / E'
//!
//! per unit height. Pumped at a rate q small enough for the pressure to stay uniform and
//! below σn, the stored volume is the injected one (no leak-off), and the pressure rises at
//!
//!   dp/dt = q / (dV/dp) = q E' / (2π tan ψ μ a²).
//!
//! The case checks the slip profile, the dilation volume and that rate: the first two test
//! the frictional mechanics and the dilation width of the flow, the third the coupling of
//! the two (the flow's Newton Jacobian carries the derivative of the dilation through the
//! mechanics' shear compliance).

use super::{Check, VerifyError};
use crate::coupling::{CouplingSettings, HydraulicInput, Simulation, Source};
use crate::flow::lubrication::stored_volume;
use crate::material::Elasticity;
use crate::mechanics::{
    shear_offset, spring_kinematics, InterfaceStrength, Loads, MechModel, MechState,
    MechanicsSettings, Rock, Solver, SolverKind, Stress,
};
use crate::mesh::{ConstraintSegment, InterfaceTag, Mesh, MeshSpec, RefineZone};
use crate::reference::plane_strain_modulus;

const HALF_LENGTH: f64 = 5.0;
const CENTRE: f64 = 50.0;
const YOUNGS: f64 = 50.33e9;
const POISSON: f64 = 0.2;
const NORMAL: f64 = 10e6;
const SHEAR: f64 = 4e6;
const FRICTION_DEG: f64 = 20.0;
const DILATION_DEG: f64 = 10.0;
const PORE: f64 = 5e6;
/// Rate per unit height, m²/s: the pressure rises ≈ 3 MPa over the pumping time.
const RATE: f64 = 2.5e-5;
const PUMPING: f64 = 24.0;
const STEPS: f64 = 24.0;
/// Thin enough for the pressure to stay uniform along the crack (spread/rise ∝ μ/t).
const VISCOSITY: f64 = 1e-4;
/// Elements per half-length of the two meshes.
const REFINEMENTS: [usize; 2] = [16, 32];

fn stress_drop(p: f64) -> f64 {
    SHEAR - FRICTION_DEG.to_radians().tan() * (NORMAL - p)
}

/// The crack model at `per_half` elements per half-length, its springs on the crack
/// broken, solved under the pore pressure on the faces.
fn model(per_half: usize) -> Result<(MechModel, MechState, u32), VerifyError> {
    let (a, c) = (HALF_LENGTH, CENTRE);
    let h = a / per_half as f64;
    let mut spec = MeshSpec::rectangle(2.0 * c, 2.0 * c, 8.0, 5);
    spec.refine.push(RefineZone {
        center: [c, c],
        radius: a + 2.0 * h,
        element_size: h,
    });
    spec.constraints.push(ConstraintSegment {
        from: [c - a, c],
        to: [c + a, c],
        tag: InterfaceTag::NaturalFracture(0),
    });
    spec.points.push([c, c]);
    let mesh = Mesh::build(&spec)?;
    let source = mesh.nearest_vertex([c, c]) as u32;
    let rock = Rock {
        elasticity: Elasticity::isotropic(YOUNGS, POISSON),
        density: 2600.0,
        matrix: InterfaceStrength::new(1e12, 1e12, 30.0),
        natural_fractures: vec![InterfaceStrength::new(0.0, 0.0, FRICTION_DEG)],
        bedding_planes: vec![],
        fracture_energy: None,
    };
    let model = MechModel::new(
        mesh,
        rock,
        Stress::from_compressive(NORMAL, NORMAL, SHEAR),
        MechanicsSettings::default(),
    );
    let mut state = MechState::initial(&model);
    let cut = state.precut(&model, |tag| tag == InterfaceTag::NaturalFracture(0));
    let loads = Loads {
        face_pressure: cut.iter().map(|&k| (k as u32, [PORE, PORE])).collect(),
        ..Default::default()
    };
    Solver::new(SolverKind::Implicit).solve(&model, &mut state, &loads)?;
    Ok((model, state, source))
}

/// (x − centre, mean |shear offset|) per crack vertex, by x.
fn slip_profile(model: &MechModel, state: &MechState) -> Vec<(f64, f64)> {
    super::crack_profile_of(model, |s| {
        let (_, sh) = spring_kinematics(model, state, &state.u, s);
        shear_offset(state, s, sh).unwrap_or(0.0).abs()
    })
}

/// The pumped crack: its springs dilate at tan ψ = `tan_psi`.
fn simulation(model: MechModel, state: MechState, source: u32, tan_psi: f64) -> Simulation {
    let dilation: Vec<f64> = model
        .mesh
        .interfaces
        .iter()
        .map(|i| {
            if i.tag == InterfaceTag::NaturalFracture(0) {
                tan_psi
            } else {
                0.0
            }
        })
        .collect();
    let input = HydraulicInput {
        sources: vec![Source {
            vertices: vec![source],
            rate: RATE,
        }],
        viscosity: VISCOSITY,
        pore_pressure: PORE,
        leakoff: Vec::new(),
        min_width: 1e-6,
        plane_apertures: Vec::new(),
        dilation,
    };
    let settings = CouplingSettings {
        max_dt: PUMPING / STEPS,
        min_dt: PUMPING * 1e-7,
        ..CouplingSettings::default()
    };
    Simulation::new(
        model,
        state,
        Solver::new(SolverKind::Implicit),
        input,
        settings,
    )
}

/// Volume the dilation adds to the network, m² per unit height.
fn dilation_volume(sim: &Simulation) -> f64 {
    stored_volume(&sim.network, &sim.dilation_widths())
}

/// The `dilation` case: slip profile and dilation volume at h = a/16 and a/32, and the
/// pressure rise of the crack pumped at a/32 (module docs).
pub fn dilation() -> Result<Vec<Check>, VerifyError> {
    let case = "dilation";
    let (a, e_prime) = (HALF_LENGTH, plane_strain_modulus(YOUNGS, POISSON));
    let tan_psi = DILATION_DEG.to_radians().tan();
    let mu = FRICTION_DEG.to_radians().tan();
    let slip_at = |x: f64| 4.0 * stress_drop(PORE) / e_prime * (a * a - x * x).max(0.0).sqrt();
    let volume = 2.0 * std::f64::consts::PI * tan_psi * stress_drop(PORE) * a * a / e_prime;
    let mut out = Vec::new();
    let mut volume_errors = Vec::new();
    let mut finest = None;
    for per_half in REFINEMENTS {
        let (model, state, source) = model(per_half)?;
        let profile = slip_profile(&model, &state);
        let (xm, dm) =
            profile.iter().copied().fold(
                (0.0, f64::NEG_INFINITY),
                |b, p| if p.1 > b.1 { p } else { b },
            );
        let rms = (profile
            .iter()
            .map(|&(x, d)| (d - slip_at(x)).powi(2))
            .sum::<f64>()
            / profile.len() as f64)
            .sqrt();
        let sim = simulation(model, state, source, tan_psi);
        let v = dilation_volume(&sim);
        let label = format!("h = a/{per_half}");
        out.push(Check::relative(
            case,
            format!("maximum slip (m), 4 Δτ a / E', {label}"),
            slip_at(xm),
            dm,
            slip_at(xm),
            0.03,
        ));
        out.push(Check::at_most(
            case,
            format!("slip profile RMS error / maximum slip, {label}"),
            0.05,
            rms / slip_at(0.0),
        ));
        out.push(Check::relative(
            case,
            format!("dilation volume (m²), 2π tanψ Δτ a² / E', {label}"),
            volume,
            v,
            volume,
            0.07,
        ));
        volume_errors.push((v - volume).abs() / volume);
        finest = Some((sim, v));
    }
    out.push(Check::at_most(
        case,
        "dilation volume error ratio fine / coarse (must fall)".into(),
        1.0,
        volume_errors[1] / volume_errors[0],
    ));
    let (mut sim, v0) = finest.expect("refinements");
    let elements = sim.network.elements.len();
    let mut worst_balance: f64 = 0.0;
    let mut spread: f64 = 0.0;
    let mut dt = PUMPING / STEPS;
    let (mut iterations, mut steps) = (0usize, 0usize);
    while sim.time < PUMPING - 1e-9 {
        let rep = sim.advance(dt.min(PUMPING - sim.time))?;
        dt = rep.next_dt;
        iterations += rep.total_iterations;
        steps += 1;
        worst_balance = worst_balance.max(sim.balance_error());
        let (lo, hi) = sim
            .pressure
            .values()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &p| {
                (l.min(p), h.max(p))
            });
        spread = spread.max(hi - lo);
    }
    let rise = sim.source_pressure(0) - PORE;
    let expected = RATE * e_prime / (2.0 * std::f64::consts::PI * tan_psi * mu * a * a) * PUMPING;
    out.push(Check::relative(
        case,
        format!("pressure rise over {PUMPING} s of pumping (Pa), q E' t / (2π tanψ μ a²)"),
        expected,
        rise,
        expected,
        0.05,
    ));
    // The discrete crack's own storage is linear in the stress drop: V(p) = V(p0) Δτ(p) /
    // Δτ(p0), so dV/dp = μ V(p0) / Δτ(p0) whatever the mesh's error on V.
    let discrete = RATE * PUMPING * stress_drop(PORE) / (mu * v0);
    out.push(Check::relative(
        case,
        "pressure rise (Pa) against the mesh's own storage q t Δτ(p0) / (μ V(p0))".into(),
        discrete,
        rise,
        discrete,
        0.02,
    ));
    out.push(Check::at_most(
        case,
        "pressure spread along the crack / rise (uniform pressure assumed)".into(),
        0.02,
        spread / rise,
    ));
    out.push(Check::at_most(
        case,
        "network elements added (the crack stays shut and does not grow)".into(),
        0.0,
        (sim.network.elements.len() - elements) as f64,
    ));
    // Newton on the pressures converges only with the dilation's derivative in its
    // Jacobian (with it left out the run had not finished after 14 minutes), and each step
    // starts in equilibrium only if committing the sliding springs keeps their force:
    // measured 3.75 iterations per step; 8.2 when the commit set the slip by plain
    // Coulomb's rule (`mechanics::friction_trial_for`). At most 6 catches either.
    out.push(Check::at_most(
        case,
        "coupled iterations per step (the Jacobian carries ∂(dilation)/∂p)".into(),
        6.0,
        iterations as f64 / steps.max(1) as f64,
    ));
    out.push(Check::at_most(
        "mass_balance",
        "dilation: largest volume balance error".into(),
        1e-6,
        worst_balance,
    ));
    Ok(out)
}
