//! Verification cases of `fracnet verify`: each compares a computed quantity with an
//! analytical reference under a stated tolerance, for each quasi-static solver.
//!
//! | case | what | tolerance and why |
//! |---|---|---|
//! | `patch` | far-field stress kept with no load; effective moduli under added uniaxial loads | 1e-6 on stress (round-off of a pre-stressed equilibrium); 1 % on moduli (the interface springs' compliance, ~0.5 % at β = 1e-3) |
//! | `sneddon` | pressurised crack 2a = 10 m in a 100 m domain, two element sizes | 3 % on the maximum opening, 5 % RMS on the profile (CST elements and the tip singularity); the error must fall with h |
//! | `tensile_strength` | specimen pulled until its first interface fails | 5 % (a random mesh has interfaces within a few degrees of normal to the load; the interface traction follows the element stresses to the springs' compliance, ~0.5 %) |
//! | `shear_slip` | weak plane under normal stress, shear raised until it slips | 5 % (the same reasons) |
//! | `force_fd` | forces vs finite-difference derivative of the stored energy; K vs force increments | 1e-6 relative (central differences of a piecewise-quadratic energy are exact up to round-off) |
//! | `kgd_viscosity` | fluid-driven plane-strain fracture on a prescribed straight path vs the M-vertex, h = 0.5 and 0.25 m (implicit mechanics, the monolithic Newton, at least 200 steps) | the issue's: half-length 5 %, inlet opening 10 %, inlet net pressure 15 % over the last half with ≥ 30 elements per wing; volume balance 1e-6 (`mass_balance`); errors must fall with h |
//! | `leakoff_dominated` | the KGD path with Carter leak-off C_L = 3e-4 m/s^0.5 and μ = 0.01 Pa·s, h = 0.5 m, 200 s | the 10 % on the large-time half-length vs Q0 √t / (π C') (the front moves by whole 0.5 m elements: 6.7 % of the 7.5 m; measured −6.7 %); fluid efficiency ≤ 0.15 so that the limit applies (measured 0.09) |
//! | `mass_balance` | every coupled case's volume balance at every step (its checks come with `kgd_viscosity` and `leakoff_dominated`; `--case mass_balance` runs those and keeps only them) | 1e-6 (the issue's; measured ≤ 5e-9 on the nested Newton and ≤ 3.2e-8 on the monolithic one, whose attempts out of iterations may end within the step's allowance of 1e-6 of its volume) |
//! | `layered_equilibrium` | a section with a pay half as stiff as its barriers and its own horizontal stress, no load | 1e-12 on the initial residual / load and on the displacement of a solve (round-off: the layered stress is in equilibrium by construction) |
//! | `gravity` | the layered section under its own weight (σyy rising by ρ g, σxx by 0.7 ρ g, soft pay), after the initial solve | 1e-10 on the balance of the applied loads (round-off); 1 % of ρ g h on every element's stress against the far field at its centroid (constant-stress elements in a linear field: 0.15 % measured); 1e-6 m on the displacement |
//! | `containment` | fracture started in an 8 m pay between barriers 4 MPa more compressed (`scenarios/containment.toml`), thin fluid pumped slowly, vs the zero-toughness equilibrium height (Simonson et al.) | 10 % of the contrast on the net pressure over heights 1.25–2.5 H (apparent toughness ≈ 4 %, one element of height 1–2 %); the final height above 2.5 H; net pressure at most 1.05 × the contrast; volume balance 1e-6 |
//! | `dilation` | closed frictional crack 2a = 10 m (σn 10, τ 4 MPa, φr 20°, ψ 10°) under a uniform fluid pressure: mode II slip, the aperture its dilation adds, and the pressure rise when it is pumped slowly (module `dilation`) | slip: 3 % on the maximum, 5 % RMS (as `sneddon`); dilation volume 7 % (measured 5.6 % at a/16 and 3.0 % at a/32: it must fall); pressure rise 5 % of q E' t / (2π tanψ μ a²) (the volume error at a/32) and 2 % of the mesh's own storage (uniform-pressure assumption: measured 0.15 %); ≤ 6 coupled iterations per step (measured 3.75; 8.2 before sliding springs were committed at their force); volume balance 1e-6 |
//! | `carter_leakoff` | uniform-width fracture, elements opening as the front passes, leak-off through the stepper's routines, vs Carter's ℓ(t) at β = 0.87 and 4.3 | 1e-3 (front tracking on 4000 steps, 2 cm cells; measured 6e-5 and 3e-4) |

pub mod dilation;
pub mod hydraulic;
pub mod layers;

use crate::material::Elasticity;
use crate::mechanics::{
    check_failure, external_forces, internal_forces, potential_energy, residual, spring_kinematics,
    FailureMode, InterfaceStrength, Loads, MechError, MechModel, MechState, MechanicsSettings,
    Rock, Solver, SolverKind, Stress, TangentStrategy,
};
use crate::mesh::{ConstraintSegment, InterfaceTag, Mesh, MeshError, MeshSpec, RefineZone};
use crate::reference;
use rand::{RngExt, SeedableRng};
use serde::Serialize;

/// One checked quantity.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Check {
    pub case: String,
    pub quantity: String,
    pub reference: f64,
    pub computed: f64,
    pub relative_error: f64,
    pub tolerance: f64,
    pub pass: bool,
}

impl Check {
    /// A check of |computed − reference| / |scale| ≤ tolerance.
    pub fn relative(
        case: &str,
        quantity: String,
        reference: f64,
        computed: f64,
        scale: f64,
        tolerance: f64,
    ) -> Self {
        let relative_error = (computed - reference).abs() / scale.abs();
        Self {
            case: case.into(),
            quantity,
            reference,
            computed,
            relative_error,
            tolerance,
            pass: relative_error <= tolerance,
        }
    }

    /// A check that `computed` is at most `limit` (the error is computed / limit).
    pub fn at_most(case: &str, quantity: String, limit: f64, computed: f64) -> Self {
        Self {
            case: case.into(),
            quantity,
            reference: limit,
            computed,
            relative_error: computed,
            tolerance: limit,
            pass: computed <= limit,
        }
    }
}

/// One row of the `fracnet verify` table: case, quantity, reference, computed, relative
/// error, tolerance, pass/FAIL.
impl std::fmt::Display for Check {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:<17} {:<78} {:>12.5e} {:>12.5e} {:>10.3e} {:>9.1e}  {}",
            self.case,
            self.quantity,
            self.reference,
            self.computed,
            self.relative_error,
            self.tolerance,
            if self.pass { "pass" } else { "FAIL" }
        )
    }
}

/// Why a verification case could not run at all.
#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    #[error("mesh: {0}")]
    Mesh(#[from] MeshError),
    #[error("solver: {0}")]
    Mech(#[from] MechError),
    #[error("coupled run: {0}")]
    Coupling(#[from] crate::coupling::CouplingError),
    #[error("scenario run: {0}")]
    Run(#[from] crate::driver::RunError),
    #[error("built-in scenario: {0}")]
    Scenario(String),
}

/// Names of all cases, in the order a full `fracnet verify` runs them.
pub const CASES: [&str; 14] = [
    "patch",
    "sneddon",
    "tensile_strength",
    "shear_slip",
    "force_fd",
    "kgd_viscosity",
    "kgd_toughness",
    "carter_leakoff",
    "leakoff_dominated",
    "layered_equilibrium",
    "gravity",
    "containment",
    "dilation",
    "mass_balance",
];

/// The coupled cases, each of which also reports its `mass_balance` checks.
pub const COUPLED_CASES: [&str; 5] = [
    "kgd_viscosity",
    "kgd_toughness",
    "leakoff_dominated",
    "containment",
    "dilation",
];

/// The cases a full `fracnet verify` runs: all but `mass_balance`, whose checks come with
/// every coupled case.
pub fn default_cases() -> impl Iterator<Item = &'static str> {
    CASES.into_iter().filter(|&c| c != "mass_balance")
}

/// How the coupled (KGD) cases are solved (`fracnet verify --tangent --coupled-newton`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CoupledSolver {
    pub tangent: TangentStrategy,
    pub newton: crate::coupling::CoupledNewton,
}

/// Runs the named case with every solver, the coupled cases with the condensed tangent
/// and the monolithic Newton (the defaults).
pub fn run_case(name: &str) -> Result<Vec<Check>, VerifyError> {
    run_case_with(name, CoupledSolver::default())
}

/// Runs the named case with every solver, the coupled (KGD) cases with `tangent`
/// and the coupled Newton of `tangent.newton`.
pub fn run_case_with(name: &str, tangent: CoupledSolver) -> Result<Vec<Check>, VerifyError> {
    let solvers = [SolverKind::Implicit, SolverKind::DynamicRelaxation];
    let mut out = Vec::new();
    for kind in solvers {
        match name {
            "patch" => out.extend(patch(kind)?),
            "sneddon" => out.extend(sneddon(kind, &[16, 24])?),
            "tensile_strength" => out.extend(tensile_strength(kind)?),
            "shear_slip" => out.extend(shear_slip(kind)?),
            "force_fd" if kind == SolverKind::Implicit => out.extend(force_fd()?),
            "force_fd" => {}
            "kgd_viscosity" if kind == SolverKind::Implicit => {
                out.extend(hydraulic::kgd_viscosity(tangent)?)
            }
            "kgd_viscosity" => {}
            "kgd_toughness" if kind == SolverKind::Implicit => {
                out.extend(hydraulic::kgd_toughness(tangent)?)
            }
            "kgd_toughness" => {}
            "carter_leakoff" if kind == SolverKind::Implicit => {
                out.extend(hydraulic::carter_leakoff())
            }
            "carter_leakoff" => {}
            "leakoff_dominated" if kind == SolverKind::Implicit => {
                out.extend(hydraulic::leakoff_dominated(tangent)?)
            }
            "leakoff_dominated" => {}
            "layered_equilibrium" if kind == SolverKind::Implicit => {
                out.extend(layers::layered_equilibrium()?)
            }
            "layered_equilibrium" => {}
            "gravity" if kind == SolverKind::Implicit => out.extend(layers::gravity()?),
            "gravity" => {}
            "containment" if kind == SolverKind::Implicit => out.extend(layers::containment()?),
            "containment" => {}
            "dilation" if kind == SolverKind::Implicit => out.extend(dilation::dilation()?),
            "dilation" => {}
            "mass_balance" if kind == SolverKind::Implicit => {
                for c in COUPLED_CASES {
                    out.extend(
                        run_case_with(c, tangent)?
                            .into_iter()
                            .filter(|k| k.case == "mass_balance"),
                    );
                }
            }
            "mass_balance" => {}
            other => panic!("unknown verification case {other}"),
        }
    }
    Ok(out)
}

fn strong() -> InterfaceStrength {
    InterfaceStrength::new(1e12, 1e12, 30.0)
}

fn rock(elasticity: Elasticity, matrix: InterfaceStrength, weak: InterfaceStrength) -> Rock {
    Rock {
        elasticity,
        density: 2600.0,
        matrix,
        natural_fractures: vec![weak],
        bedding_planes: vec![weak],
        fracture_energy: None,
    }
}

/// Mean strain of the domain from its boundary displacements, ε̄ = (1/A) ∮ sym(u ⊗ n) ds,
/// which includes the interface jumps.
fn mean_strain(model: &MechModel, u: &[f64]) -> [f64; 3] {
    let mut e = [0.0; 3];
    for be in &model.mesh.boundary {
        let [p, q] = be.nodes.map(|n| n as usize);
        let um = [
            0.5 * (u[2 * p] + u[2 * q]),
            0.5 * (u[2 * p + 1] + u[2 * q + 1]),
        ];
        let n = be.normal;
        e[0] += um[0] * n[0] * be.length;
        e[1] += um[1] * n[1] * be.length;
        e[2] += (um[0] * n[1] + um[1] * n[0]) * be.length;
    }
    let area = model.mesh.width * model.mesh.height;
    e.map(|v| v / area)
}

/// Patch test: far field kept exactly, then effective moduli under added uniaxial loads.
pub fn patch(kind: SolverKind) -> Result<Vec<Check>, VerifyError> {
    let case = "patch";
    let mut out = Vec::new();
    let mesh = Mesh::build(&MeshSpec::rectangle(20.0, 20.0, 1.0, 17))?;
    let far = Stress::from_compressive(30e6, 40e6, 5e6);
    let materials = [
        ("isotropic", Elasticity::isotropic(50.33e9, 0.2)),
        (
            "transversely isotropic",
            Elasticity::TransverselyIsotropic {
                e_h: 40e9,
                e_v: 26.7e9,
                nu_h: 0.2,
                nu_v: 0.28,
                g_v: None,
                dip: 0.0,
            },
        ),
    ];
    for (label, elasticity) in materials {
        let model = MechModel::new(
            mesh.clone(),
            rock(
                elasticity.clone(),
                InterfaceStrength::new(4e6, 4e6, 30.0),
                strong(),
            ),
            far,
            MechanicsSettings::default(),
        );
        let mut solver = Solver::new(kind);
        let mut state = MechState::initial(&model);
        // (1) No load: the pre-stressed mesh must stay in equilibrium.
        let f_ext = external_forces(&model, &Loads::default());
        let mut r = vec![0.0; model.dof_count()];
        let r0 = residual(&model, &state, &state.u, &f_ext, &mut r);
        let fnorm = f_ext.iter().map(|v| v * v).sum::<f64>().sqrt();
        out.push(Check::at_most(
            case,
            format!("{label}, {kind}: initial out-of-balance ‖r(0)‖/‖f_ext‖"),
            1e-10,
            r0 / fnorm,
        ));
        solver.solve(&model, &mut state, &Loads::default())?;
        let scale = far.xx.abs().max(far.yy.abs());
        let dev = (0..model.mesh.triangles.len())
            .map(|t| {
                let s = model.element_stress(&state.u, t);
                (s.xx - far.xx)
                    .abs()
                    .max((s.yy - far.yy).abs())
                    .max((s.xy - far.xy).abs())
            })
            .fold(0.0, f64::max);
        out.push(Check::at_most(
            case,
            format!("{label}, {kind}: max element stress deviation from far field / |σ0|"),
            1e-6,
            dev / scale,
        ));
        out.push(Check::at_most(
            case,
            format!("{label}, {kind}: interfaces failing under the far field"),
            0.0,
            check_failure(&model, &state).len() as f64,
        ));
        // (2) Uniaxial increments along x and along y give the plane-strain compliance.
        let ds = 1e6;
        let mut compliance = [[0.0; 2]; 2];
        for (axis, load) in [
            (
                0,
                Stress {
                    xx: ds,
                    ..Default::default()
                },
            ),
            (
                1,
                Stress {
                    yy: ds,
                    ..Default::default()
                },
            ),
        ] {
            let mut st = MechState::initial(&model);
            solver.solve(
                &model,
                &mut st,
                &Loads {
                    boundary_stress: load,
                    ..Default::default()
                },
            )?;
            let e = mean_strain(&model, &st.u);
            compliance[axis] = [e[0] / ds, e[1] / ds];
        }
        let exact = elasticity.plane_strain_compliance();
        match elasticity {
            Elasticity::Isotropic {
                youngs_modulus,
                poisson_ratio,
            } => {
                // Invert the plane-strain compliance for E and ν.
                let q = compliance[0][1] / compliance[0][0];
                let nu = -q / (1.0 - q);
                let e = (1.0 - nu * nu) / compliance[0][0];
                out.push(Check::relative(
                    case,
                    format!("{label}, {kind}: effective Young's modulus E (Pa)"),
                    youngs_modulus,
                    e,
                    youngs_modulus,
                    0.01,
                ));
                out.push(Check::relative(
                    case,
                    format!("{label}, {kind}: effective Poisson's ratio"),
                    poisson_ratio,
                    nu,
                    poisson_ratio,
                    0.05,
                ));
            }
            Elasticity::TransverselyIsotropic { e_h, e_v, .. } => {
                // E_h scales S'_xx, E_v dominates S'_yy: report the input modulus scaled by
                // the measured-to-exact compliance ratio.
                out.push(Check::relative(
                    case,
                    format!("{label}, {kind}: effective E_h along bedding (Pa)"),
                    e_h,
                    e_h * exact[0][0] / compliance[0][0],
                    e_h,
                    0.01,
                ));
                out.push(Check::relative(
                    case,
                    format!("{label}, {kind}: effective E_v across bedding (Pa)"),
                    e_v,
                    e_v * exact[1][1] / compliance[1][1],
                    e_v,
                    0.01,
                ));
            }
            Elasticity::Orthotropic { .. } => {}
        }
    }
    Ok(out)
}

/// The Sneddon crack model: 100 m × 100 m, crack |x − 50| < 5 at y = 50, refined to
/// a / `per_half` along the crack.
pub fn sneddon_model(
    per_half: usize,
    kind: SolverKind,
) -> Result<(MechModel, MechState, Loads, f64), VerifyError> {
    let a = 5.0;
    let h = a / per_half as f64;
    let mut spec = MeshSpec::rectangle(100.0, 100.0, 8.0, 5);
    spec.refine.push(RefineZone {
        center: [50.0, 50.0],
        radius: a + 2.0 * h,
        element_size: h,
    });
    spec.constraints.push(ConstraintSegment {
        from: [50.0 - a, 50.0],
        to: [50.0 + a, 50.0],
        tag: InterfaceTag::NaturalFracture(0),
    });
    let mesh = Mesh::build(&spec)?;
    let far = Stress::from_compressive(4e6, 5e6, 0.0);
    let model = MechModel::new(
        mesh,
        rock(
            Elasticity::isotropic(50.33e9, 0.2),
            strong(),
            InterfaceStrength::new(0.0, 0.0, 30.0),
        ),
        far,
        MechanicsSettings::default(),
    );
    let mut state = MechState::initial(&model);
    let mut loads = Loads::default();
    let p = 6e6;
    for k in state.precut(&model, |tag| tag == InterfaceTag::NaturalFracture(0)) {
        loads.face_pressure.push((k as u32, [p, p]));
    }
    let _ = kind;
    Ok((model, state, loads, p - 5e6))
}

/// Opening along the Sneddon crack: (x − 50, mean opening) per crack vertex, sorted by x.
pub fn crack_profile(model: &MechModel, state: &MechState) -> Vec<(f64, f64)> {
    crack_profile_of(model, |s| {
        spring_kinematics(model, state, &state.u, s).0.max(0.0)
    })
}

/// (x − 50, mean of `value(spring)` over the springs at the vertex) per vertex of the
/// crack on natural fracture 0 at y = 50 (`sneddon_model` and the `dilation` case),
/// sorted by x.
pub fn crack_profile_of(model: &MechModel, value: impl Fn(usize) -> f64) -> Vec<(f64, f64)> {
    let mut by_vertex: std::collections::BTreeMap<u32, (f64, usize)> = Default::default();
    for (k, itf) in model.mesh.interfaces.iter().enumerate() {
        if itf.tag != InterfaceTag::NaturalFracture(0) {
            continue;
        }
        for j in 0..2 {
            let e = by_vertex.entry(itf.vertices[j]).or_insert((0.0, 0));
            e.0 += value(2 * k + j);
            e.1 += 1;
        }
    }
    let mut out: Vec<(f64, f64)> = by_vertex
        .into_iter()
        .map(|(v, (sum, n))| (model.mesh.vertices[v as usize][0] - 50.0, sum / n as f64))
        .collect();
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

/// Sneddon's pressurised crack at the given refinements (elements per half-length).
pub fn sneddon(kind: SolverKind, refinements: &[usize]) -> Result<Vec<Check>, VerifyError> {
    let case = "sneddon";
    let mut out = Vec::new();
    let mut errors = Vec::new();
    for &per_half in refinements {
        let (model, mut state, loads, p_net) = sneddon_model(per_half, kind)?;
        let mut solver = Solver::new(kind);
        solver.solve(&model, &mut state, &loads)?;
        let e_prime = reference::plane_strain_modulus(50.33e9, 0.2);
        let a = 5.0;
        let profile = crack_profile(&model, &state);
        let (xm, wm) =
            profile.iter().copied().fold(
                (0.0, f64::NEG_INFINITY),
                |b, p| if p.1 > b.1 { p } else { b },
            );
        let w_ref_max = reference::sneddon_opening(xm, a, p_net, e_prime);
        let w0 = reference::sneddon_opening(0.0, a, p_net, e_prime);
        let rms = (profile
            .iter()
            .map(|&(x, w)| (w - reference::sneddon_opening(x, a, p_net, e_prime)).powi(2))
            .sum::<f64>()
            / profile.len() as f64)
            .sqrt();
        let label = format!("{kind}, h = a/{per_half}");
        out.push(Check::relative(
            case,
            format!("maximum opening (m), {label}"),
            w_ref_max,
            wm,
            w_ref_max,
            0.03,
        ));
        out.push(Check::at_most(
            case,
            format!("opening profile RMS error / w_max, {label}"),
            0.05,
            rms / w0,
        ));
        errors.push(rms / w0);
    }
    if errors.len() >= 2 {
        let (coarse, fine) = (errors[0], errors[errors.len() - 1]);
        out.push(Check::at_most(
            case,
            format!("{kind}: RMS error ratio fine / coarse (must fall)"),
            1.0,
            fine / coarse,
        ));
    }
    Ok(out)
}

/// Finds the smallest load factor λ ∈ (0, λ_max] at which `fails(λ)` holds, by a ramp of
/// `steps` increments then bisection to `rel_tol`.
fn first_failure(
    mut fails: impl FnMut(f64) -> Result<bool, VerifyError>,
    lambda_max: f64,
    steps: usize,
    rel_tol: f64,
) -> Result<Option<f64>, VerifyError> {
    let mut lo = 0.0;
    let mut hi = None;
    for i in 1..=steps {
        let l = lambda_max * i as f64 / steps as f64;
        if fails(l)? {
            hi = Some(l);
            break;
        }
        lo = l;
    }
    let Some(mut hi) = hi else { return Ok(None) };
    while hi - lo > rel_tol * hi {
        let mid = 0.5 * (lo + hi);
        if fails(mid)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(Some(0.5 * (lo + hi)))
}

/// A bonded specimen pulled along x until its first interface fails in tension.
pub fn tensile_strength(kind: SolverKind) -> Result<Vec<Check>, VerifyError> {
    let case = "tensile_strength";
    let t0 = 4e6;
    let mesh = Mesh::build(&MeshSpec::rectangle(10.0, 10.0, 0.5, 23))?;
    let model = MechModel::new(
        mesh,
        rock(
            Elasticity::isotropic(50.33e9, 0.2),
            InterfaceStrength::new(t0, 40e6, 30.0),
            strong(),
        ),
        Stress::default(),
        MechanicsSettings::default(),
    );
    let mut solver = Solver::new(kind);
    let mut state = MechState::initial(&model);
    let mut mode = None;
    let found = first_failure(
        |sigma| {
            let loads = Loads {
                boundary_stress: Stress {
                    xx: sigma,
                    ..Default::default()
                },
                ..Default::default()
            };
            solver.solve(&model, &mut state, &loads)?;
            let over = check_failure(&model, &state);
            if let Some(o) = over.first() {
                mode = Some(o.mode);
            }
            Ok(!over.is_empty())
        },
        2.0 * t0,
        10,
        1e-4,
    )?;
    let sigma = found.unwrap_or(f64::INFINITY);
    Ok(vec![
        Check::relative(
            case,
            format!("applied stress at first failure (Pa), {kind}"),
            t0,
            sigma,
            t0,
            0.05,
        ),
        Check::at_most(
            case,
            format!("first failure is tensile (0 = yes), {kind}"),
            0.0,
            if mode == Some(FailureMode::Tensile) {
                0.0
            } else {
                1.0
            },
        ),
    ])
}

/// A horizontal weak plane under normal stress, sheared until it slips.
pub fn shear_slip(kind: SolverKind) -> Result<Vec<Check>, VerifyError> {
    let case = "shear_slip";
    let (s0, phi, sn) = (1e6, 30.0, 10e6);
    let mut spec = MeshSpec::rectangle(10.0, 10.0, 0.5, 29);
    spec.constraints.push(ConstraintSegment {
        from: [0.0, 5.0],
        to: [10.0, 5.0],
        tag: InterfaceTag::NaturalFracture(0),
    });
    let mesh = Mesh::build(&spec)?;
    let model = MechModel::new(
        mesh,
        rock(
            Elasticity::isotropic(50.33e9, 0.2),
            strong(),
            InterfaceStrength::new(50e6, s0, phi),
        ),
        Stress::from_compressive(sn, sn, 0.0),
        MechanicsSettings::default(),
    );
    let mut solver = Solver::new(kind);
    let mut state = MechState::initial(&model);
    let mut first = None;
    let found = first_failure(
        |tau| {
            let loads = Loads {
                boundary_stress: Stress {
                    xy: tau,
                    ..Default::default()
                },
                ..Default::default()
            };
            solver.solve(&model, &mut state, &loads)?;
            let over = check_failure(&model, &state);
            if let Some(o) = over.first() {
                first = Some((o.mode, model.mesh.interfaces[o.interface].tag));
            }
            Ok(!over.is_empty())
        },
        2.0 * reference::coulomb_shear_strength(s0, phi, sn),
        10,
        1e-4,
    )?;
    let tau_c = reference::coulomb_shear_strength(s0, phi, sn);
    let tau = found.unwrap_or(f64::INFINITY);
    let on_plane = first == Some((FailureMode::Shear, InterfaceTag::NaturalFracture(0)));
    Ok(vec![
        Check::relative(
            case,
            format!("shear stress at slip, S0 + tanφ σn (Pa), {kind}"),
            tau_c,
            tau,
            tau_c,
            0.05,
        ),
        Check::at_most(
            case,
            format!("first failure is shear on the weak plane (0 = yes), {kind}"),
            0.0,
            if on_plane { 0.0 } else { 1.0 },
        ),
    ])
}

/// Forces against the finite-difference derivative of the stored energy, and the
/// implicit stiffness against force increments.
pub fn force_fd() -> Result<Vec<Check>, VerifyError> {
    let case = "force_fd";
    let mut spec = MeshSpec::rectangle(6.0, 6.0, 1.0, 31);
    spec.constraints.push(ConstraintSegment {
        from: [1.0, 3.0],
        to: [5.0, 3.0],
        tag: InterfaceTag::NaturalFracture(0),
    });
    let mesh = Mesh::build(&spec)?;
    let elasticity = Elasticity::TransverselyIsotropic {
        e_h: 40e9,
        e_v: 25e9,
        nu_h: 0.2,
        nu_v: 0.3,
        g_v: None,
        dip: 20.0,
    };
    let model = MechModel::new(
        mesh,
        rock(
            elasticity,
            InterfaceStrength::new(4e6, 4e6, 30.0),
            InterfaceStrength {
                residual_friction_angle_deg: 89.0,
                ..InterfaceStrength::new(0.0, 0.0, 25.0)
            },
        ),
        Stress::from_compressive(20e6, 30e6, 3e6),
        MechanicsSettings::default(),
    );
    let mut state = MechState::initial(&model);
    state.precut(&model, |tag| tag != InterfaceTag::Matrix);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let n = model.dof_count();
    // Displacements of the order of the spring elongations, so that broken springs are
    // a mix of open and closed.
    let scale = 1e-5;
    state.u = (0..n)
        .map(|_| scale * (rng.random::<f64>() - 0.5))
        .collect();
    let loads = Loads {
        face_pressure: vec![(0, [1e6, 2e6])],
        ..Default::default()
    };
    let f_ext = external_forces(&model, &loads);
    let mut f = vec![0.0; n];
    internal_forces(&model, &state, &state.u, &mut f);
    let mut worst: f64 = 0.0;
    let h = 1e-4 * scale;
    for _ in 0..20 {
        let v: Vec<f64> = (0..n).map(|_| rng.random::<f64>() - 0.5).collect();
        let plus: Vec<f64> = state.u.iter().zip(&v).map(|(u, d)| u + h * d).collect();
        let minus: Vec<f64> = state.u.iter().zip(&v).map(|(u, d)| u - h * d).collect();
        let fd = (potential_energy(&model, &state, &plus, &f_ext)
            - potential_energy(&model, &state, &minus, &f_ext))
            / (2.0 * h);
        let exact: f64 = f
            .iter()
            .zip(&f_ext)
            .zip(&v)
            .map(|((fi, fe), d)| (fi - fe) * d)
            .sum();
        let mag: f64 = f
            .iter()
            .zip(&f_ext)
            .zip(&v)
            .map(|((fi, fe), d)| ((fi - fe) * d).abs())
            .sum();
        worst = worst.max((fd - exact).abs() / mag);
    }
    let mut out = vec![Check::at_most(
        case,
        "max |dΠ/du·v (central difference) − (f_int − f_ext)·v| / Σ|terms|, 20 random directions"
            .into(),
        1e-6,
        worst,
    )];
    // Tangent: K v = (f_int(u + v) − f_int(u − v)) / 2 for a step that keeps every regime
    // (central, so exact for the quadratic force of the contact smoothing band too).
    let k = crate::mechanics::implicit::dense_tangent_for_check(&model, &state, true);
    let v: Vec<f64> = (0..n)
        .map(|_| 1e-4 * scale * (rng.random::<f64>() - 0.5))
        .collect();
    let plus: Vec<f64> = state.u.iter().zip(&v).map(|(u, d)| u + d).collect();
    let minus: Vec<f64> = state.u.iter().zip(&v).map(|(u, d)| u - d).collect();
    let mut f2 = vec![0.0; n];
    let mut f1 = vec![0.0; n];
    internal_forces(&model, &state, &plus, &mut f2);
    internal_forces(&model, &state, &minus, &mut f1);
    let mut err: f64 = 0.0;
    let mut mag: f64 = 0.0;
    for i in 0..n {
        let kv: f64 = k[i].iter().zip(&v).map(|(a, b)| a * b).sum();
        err = err.max((kv - 0.5 * (f2[i] - f1[i])).abs());
        mag = mag.max(kv.abs());
    }
    out.push(Check::at_most(
        case,
        "max |K v − (f_int(u + v) − f_int(u − v))/2| / max |K v| (implicit tangent)".into(),
        1e-6,
        err / mag,
    ));
    Ok(out)
}
