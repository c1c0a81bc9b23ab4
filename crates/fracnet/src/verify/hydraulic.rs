//! Coupled verification: a single plane-strain (KGD) fracture driven by fluid from one
//! injection point, against the similarity solutions of `reference::Kgd`.
//!
//! The fracture path is prescribed: a straight line of mesh edges through the injection
//! point, weak (the case's strength) while every other interface is unbreakable, as the
//! KGD solution assumes. The far field is stress-free with zero pore pressure, so the
//! strength criterion's apparent toughness ≈ 2 T0 √h is small (viscosity regime), and
//! the cohesive law with G_c sets the toughness in the toughness regime.

use super::{Check, VerifyError};
use crate::coupling::{CouplingSettings, HydraulicInput, Simulation, Source};
use crate::flow::leakoff::Leakoff;
use crate::material::Elasticity;
use crate::mechanics::{
    spring_kinematics, InterfaceStrength, MechModel, MechState, MechanicsSettings, Rock, Solver,
    SolverKind, Stress, TangentStrategy,
};
use crate::mesh::{ConstraintSegment, InterfaceTag, Mesh, MeshSpec, RefineZone};
use crate::reference::Kgd;
use serde::Serialize;

/// Inputs of one KGD run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KgdCase {
    /// Element size along the fracture path, m.
    pub element_size: f64,
    pub youngs_modulus: f64,
    pub poisson_ratio: f64,
    /// Fluid viscosity μ, Pa·s.
    pub viscosity: f64,
    /// Total rate per unit height Q0, m²/s.
    pub rate: f64,
    /// Tensile strength of the path, Pa.
    pub tensile_strength: f64,
    /// K_Ic for the cohesive law (None: strength only).
    pub toughness: Option<f64>,
    /// Carter leak-off coefficient C_L, m/s^0.5 (None: no leak-off).
    pub carter: Option<f64>,
    /// Isotropic far-field compression σ0, Pa (pore pressure zero).
    pub confining_stress: f64,
    /// End of pumping, s.
    pub end_time: f64,
    /// Largest half-length the path and refined band cover, m.
    pub path_half_length: f64,
    /// Side of the square domain, m.
    pub domain: f64,
    /// Mesh seed.
    pub seed: u64,
    /// How the implicit solver forms its tangent (and the coupled Newton its pressure
    /// correction): condensed by default.
    pub tangent: TangentStrategy,
    /// How Newton solves a step: monolithic by default.
    pub coupled_newton: crate::coupling::CoupledNewton,
}

impl KgdCase {
    /// The similarity solutions for this case (toughness 0 when strength only).
    pub fn reference(&self) -> Kgd {
        Kgd {
            e_prime: crate::reference::plane_strain_modulus(
                self.youngs_modulus,
                self.poisson_ratio,
            ),
            viscosity: self.viscosity,
            rate: self.rate,
            toughness: self.toughness.unwrap_or(0.0),
        }
    }
}

/// State of the fracture after one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KgdSample {
    pub time_s: f64,
    /// Half the extent of the fluid-filled fracture along the path (cohesive zones
    /// included), m.
    pub half_length_m: f64,
    /// Half the extent of its fully broken (traction-free) part, m: with the cohesive
    /// law the crack behind the process zones.
    pub broken_half_length_m: f64,
    /// Half-length of the equivalent elastic crack, m: the L of the LEFM opening
    /// w0 √(1 − x²/L²) fitted (least squares of w² on x²) to the opening over the inner
    /// `EQUIVALENT_FIT_SPAN` of the traction-free part. A cohesive crack has no single
    /// tip (its opening starts at the front of the process zones and its tractions end
    /// at their back); this is the crack of linear fracture mechanics it is equivalent to
    /// away from its tips. NaN with fewer than three vertices to fit.
    pub equivalent_half_length_m: f64,
    /// Opening at the injection point, m.
    pub inlet_width_m: f64,
    /// Pressure at the injection point minus the (zero) far-field stress, Pa.
    pub inlet_net_pressure_pa: f64,
    /// |injected − stored − leaked| / injected (initial content of joined elements
    /// counted as stored at the start).
    pub balance: f64,
    pub elements: usize,
    pub injected_m2: f64,
    pub leaked_m2: f64,
}

/// A finished KGD run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KgdRun {
    pub samples: Vec<KgdSample>,
    pub triangles: usize,
    pub steps: usize,
    pub coupled_iterations: usize,
    pub mechanics_iterations: usize,
    pub cuts: usize,
    /// Sparse factorisations of the implicit solver.
    pub factorizations: usize,
    /// Final (x − centre, pressure − σ0, mean opening) at each fracture vertex, by x.
    pub profile: Vec<[f64; 3]>,
}

/// Builds the simulation of `case`: mesh with the path and its refined band, rock, a
/// flaw of two elements each side of the injection point.
pub fn kgd_simulation(case: &KgdCase) -> Result<Simulation, VerifyError> {
    let (c, h) = (0.5 * case.domain, case.element_size);
    let mut spec = MeshSpec::rectangle(case.domain, case.domain, case.domain / 20.0, case.seed);
    let reach = case.path_half_length + 2.0 * h;
    let radius = (6.0 * h).max(1.0);
    let n = (2.0 * reach / radius).ceil() as usize;
    for i in 0..=n {
        spec.refine.push(RefineZone {
            center: [c - reach + 2.0 * reach * i as f64 / n as f64, c],
            radius,
            element_size: h,
        });
    }
    spec.constraints.push(ConstraintSegment {
        from: [c - reach, c],
        to: [c + reach, c],
        tag: InterfaceTag::NaturalFracture(0),
    });
    spec.points.push([c, c]);
    let mesh = Mesh::build(&spec)?;
    let source = mesh.nearest_vertex([c, c]) as u32;
    let path = InterfaceStrength::new(case.tensile_strength, 1e12, 30.0);
    let rock = Rock {
        elasticity: Elasticity::isotropic(case.youngs_modulus, case.poisson_ratio),
        density: 2600.0,
        matrix: InterfaceStrength::new(1e12, 1e12, 30.0),
        natural_fractures: vec![path],
        bedding_planes: vec![],
        fracture_energy: case
            .toughness
            .map(|k| k * k * (1.0 - case.poisson_ratio * case.poisson_ratio) / case.youngs_modulus),
    };
    let model = MechModel::new(
        mesh,
        rock,
        Stress::from_compressive(case.confining_stress, case.confining_stress, 0.0),
        MechanicsSettings {
            tangent: case.tangent,
            ..MechanicsSettings::default()
        },
    );
    let mut state = MechState::initial(&model);
    let flaw = 2.0 * h + 1e-9;
    state.precut_where(&model, |k| {
        let itf = &model.mesh.interfaces[k];
        itf.tag == InterfaceTag::NaturalFracture(0)
            && itf
                .vertices
                .iter()
                .all(|&v| (model.mesh.vertices[v as usize][0] - c).abs() <= flaw)
    });
    let leakoff = match case.carter {
        Some(cl) => model
            .mesh
            .interfaces
            .iter()
            .map(|i| {
                if i.tag == InterfaceTag::Matrix {
                    Leakoff::None
                } else {
                    Leakoff::Carter(cl)
                }
            })
            .collect(),
        None => Vec::new(),
    };
    let input = HydraulicInput {
        sources: vec![Source {
            vertices: vec![source],
            rate: case.rate,
        }],
        viscosity: case.viscosity,
        pore_pressure: 0.0,
        leakoff,
        min_width: 1e-5,
        plane_apertures: Vec::new(),
        dilation: Vec::new(),
    };
    let settings = CouplingSettings {
        max_breaks_per_step: 2,
        max_dt: case.end_time / MIN_STEPS as f64,
        min_dt: case.end_time * 1e-7,
        coupled_newton: case.coupled_newton,
        ..CouplingSettings::default()
    };
    Ok(Simulation::new(
        model,
        state,
        Solver::new(SolverKind::Implicit),
        input,
        settings,
    ))
}

/// Half-length, inlet opening and inlet pressure of the simulation's fracture.
pub fn kgd_sample(sim: &Simulation, confining: f64) -> KgdSample {
    let mesh = &sim.model.mesh;
    // Half the extent along x of some vertices, m.
    let half_extent = |vs: &mut dyn Iterator<Item = u32>| {
        let (lo, hi) = vs
            .map(|v| mesh.vertices[v as usize][0])
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            });
        0.5 * (hi - lo).max(0.0)
    };
    let half_length_m = half_extent(&mut sim.network.vertices.iter().copied());
    let broken_half_length_m = half_extent(
        &mut sim
            .network
            .elements
            .iter()
            .filter(|e| {
                sim.state.springs[2 * e.interface as usize]
                    .cohesive
                    .is_none()
            })
            .flat_map(|e| mesh.interfaces[e.interface as usize].vertices),
    );
    let source = sim.input.sources[0].vertices[0];
    let centre = mesh.vertices[source as usize][0];
    let reach = EQUIVALENT_FIT_SPAN * broken_half_length_m;
    let inner: Vec<(f64, f64)> = fracture_profile(sim, centre, confining)
        .into_iter()
        .filter(|v| v[0].abs() <= reach)
        .map(|v| (v[0] * v[0], v[2] * v[2]))
        .collect();
    let equivalent_half_length_m = match least_squares_line(&inner) {
        Some((a, b)) if inner.len() >= 3 && a > 0.0 && b < 0.0 => (a / -b).sqrt(),
        _ => f64::NAN,
    };
    let mut w_sum = 0.0;
    let mut count = 0;
    for e in &sim.network.elements {
        let itf = &mesh.interfaces[e.interface as usize];
        for j in 0..2 {
            if itf.vertices[j] == source {
                let s = 2 * e.interface as usize + j;
                w_sum += spring_kinematics(&sim.model, &sim.state, &sim.state.u, s).0;
                count += 1;
            }
        }
    }
    KgdSample {
        time_s: sim.time,
        half_length_m,
        broken_half_length_m,
        equivalent_half_length_m,
        inlet_width_m: w_sum / count.max(1) as f64,
        inlet_net_pressure_pa: sim.source_pressure(0) - confining,
        balance: sim.balance_error(),
        elements: sim.network.elements.len(),
        injected_m2: sim.injected,
        leaked_m2: sim.leaked,
    }
}

/// The fewest steps a coupled case's run takes (its `max_dt` is the end time over this):
/// enough that the time discretisation's error lies below the mesh's, so that the
/// cases measure the h-convergence they claim. The front advances once per step, after
/// its equilibrium, so a long step errs to first order in Δt. Measured on `kgd_viscosity`
/// at h = 0.25 m, monolithic Newton: the half-length error is 9.3 % at end / 50 (Δt grew
/// to its 1 s ceiling and the h-refinement ratio was 1.16), 5.9 % at end / 100 and 2.8 %
/// at end / 200; the nested Newton, whose rejected attempts hold its Δt shorter, 2.4 % at
/// end / 50 and 2.6 % at end / 200. The other coupled cases' errors move by at most 0.4
/// percentage points between end / 50 and end / 200.
pub const MIN_STEPS: usize = 200;

/// The part of the traction-free crack, from its centre, whose opening the equivalent
/// elastic crack is fitted to: away from the process zones (where the opening departs
/// from the LEFM ellipse) and long enough to fix its curvature. Measured on
/// `kgd_toughness` at 50 s: spans of 0.3 to 0.9 give lengths within 0.4 % of each other.
pub const EQUIVALENT_FIT_SPAN: f64 = 0.8;

/// Intercept and slope (a, b) of the least-squares line y = a + b x through `points`
/// (x, y); `None` without two distinct x.
fn least_squares_line(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), &(x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let (sxx, sxy) = points.iter().fold((0.0, 0.0), |(a, b), &(x, y)| {
        (a + (x - mx) * (x - mx), b + (x - mx) * (y - my))
    });
    (sxx > 0.0).then(|| (my - sxy / sxx * mx, sxy / sxx))
}

/// (x − centre, net pressure, mean opening) at each vertex of the fluid network, by x.
pub fn fracture_profile(sim: &Simulation, centre: f64, confining: f64) -> Vec<[f64; 3]> {
    let mesh = &sim.model.mesh;
    let mut by_vertex: std::collections::BTreeMap<u32, (f64, usize)> = Default::default();
    for e in &sim.network.elements {
        let itf = &mesh.interfaces[e.interface as usize];
        for j in 0..2 {
            let s = 2 * e.interface as usize + j;
            let g = spring_kinematics(&sim.model, &sim.state, &sim.state.u, s).0;
            let entry = by_vertex.entry(itf.vertices[j]).or_insert((0.0, 0));
            entry.0 += g;
            entry.1 += 1;
        }
    }
    let mut out: Vec<[f64; 3]> = by_vertex
        .into_iter()
        .map(|(v, (sum, n))| {
            let p = sim.vertex_pressure(v).unwrap_or(sim.input.pore_pressure);
            [
                mesh.vertices[v as usize][0] - centre,
                p - confining,
                sum / n as f64,
            ]
        })
        .collect();
    out.sort_by(|a, b| a[0].total_cmp(&b[0]));
    out
}

/// Runs `case` to its end time, calling `progress` after every step.
pub fn run_kgd(
    case: &KgdCase,
    mut progress: impl FnMut(&KgdSample),
) -> Result<KgdRun, VerifyError> {
    let mut sim = kgd_simulation(case)?;
    let mut run = KgdRun {
        samples: Vec::new(),
        triangles: sim.model.mesh.triangles.len(),
        steps: 0,
        coupled_iterations: 0,
        mechanics_iterations: 0,
        cuts: 0,
        factorizations: 0,
        profile: Vec::new(),
    };
    let mut dt = case.end_time / 1000.0;
    while sim.time < case.end_time * (1.0 - 1e-12) {
        let rep = sim.advance(dt.min(case.end_time - sim.time))?;
        run.steps += 1;
        run.coupled_iterations += rep.total_iterations;
        run.mechanics_iterations += rep.mechanics_iterations;
        run.cuts += rep.cuts;
        let sample = kgd_sample(&sim, case.confining_stress);
        progress(&sample);
        run.samples.push(sample);
        dt = rep.next_dt;
    }
    run.profile = fracture_profile(&sim, 0.5 * case.domain, case.confining_stress);
    run.factorizations = sim.solver.factorizations();
    Ok(run)
}

/// The viscosity-dominated case at element size `h`: E = 10 GPa, ν = 0.2, μ = 0.1 Pa·s,
/// Q0 = 1e-3 m²/s, T0 = 0.05 MPa (𝒦 ≈ 0.03 from the apparent toughness 2 T0 √h), 50 s
/// of pumping: ℓ = 0.88 t^(2/3) reaches 7.5 m (30 elements of 0.25 m) at 25 s and 12 m
/// at the end.
pub fn kgd_viscosity_case(h: f64) -> KgdCase {
    KgdCase {
        element_size: h,
        youngs_modulus: 10e9,
        poisson_ratio: 0.2,
        viscosity: 0.1,
        rate: 1e-3,
        tensile_strength: 0.05e6,
        toughness: None,
        carter: None,
        confining_stress: 5e6,
        end_time: 50.0,
        path_half_length: 16.0,
        domain: 160.0,
        seed: 11,
        tangent: TangentStrategy::Condensed,
        coupled_newton: crate::coupling::CoupledNewton::Monolithic,
    }
}

/// The leak-off-dominated case at element size `h`: the viscosity case's rock and rate,
/// Carter leak-off C_L on the path and a thinner fluid, so that after a short storage
/// phase nearly all the pumped fluid leaks off and ℓ → Q0 √t / (π C') (C' = 2 C_L).
pub fn kgd_leakoff_case(h: f64, carter: f64, viscosity: f64) -> KgdCase {
    KgdCase {
        viscosity,
        carter: Some(carter),
        ..kgd_viscosity_case(h)
    }
}

/// The toughness-dominated case at element size `h`: the viscosity case's rock and rate,
/// water (μ = 1e-3 Pa·s), the cohesive law with K_Ic = `toughness` (G_c = K_Ic² (1 − ν²) /
/// E) and onset strength `strength` on the path: 𝒦 = 5.0 at K_Ic = 3 MPa·m^0.5, and the
/// K-vertex ℓ = 0.932 (E' Q0 t / K')^(2/3) reaches 13.4 m at 50 s.
pub fn kgd_toughness_case(h: f64, toughness: f64, strength: f64) -> KgdCase {
    KgdCase {
        viscosity: 1e-3,
        toughness: Some(toughness),
        tensile_strength: strength,
        ..kgd_viscosity_case(h)
    }
}

/// Errors of a run against a reference over the samples of the last half of the run
/// with the fracture at least `min_elements` long each side: the largest relative
/// errors of half-length (the sample's `length`), inlet opening and inlet net pressure.
pub fn vertex_errors(
    run: &KgdRun,
    case: &KgdCase,
    vertex: impl Fn(f64) -> (f64, f64, f64),
    length: impl Fn(&KgdSample) -> f64,
    min_elements: f64,
) -> Option<[f64; 3]> {
    let t_half = 0.5 * case.end_time;
    let mut worst: Option<[f64; 3]> = None;
    for s in &run.samples {
        if s.time_s < t_half || s.half_length_m < min_elements * case.element_size {
            continue;
        }
        let (l, w, p) = vertex(s.time_s);
        let e = [
            (length(s) - l).abs() / l,
            (s.inlet_width_m - w).abs() / w,
            (s.inlet_net_pressure_pa - p).abs() / p,
        ]
        // A quantity the sample could not give fails.
        .map(|x| if x.is_nan() { f64::INFINITY } else { x });
        let acc = worst.get_or_insert([0.0; 3]);
        for i in 0..3 {
            acc[i] = acc[i].max(e[i]);
        }
    }
    worst
}

/// `kgd_viscosity`: M-vertex length within 5 %, inlet opening 10 %, inlet net pressure
/// 15 % over the last half of the run with ≥ 30 elements per wing at h = 0.25 m; the
/// errors must fall from h = 0.5 m; volume balance ≤ 1e-6 at every step.
pub fn kgd_viscosity(solver: super::CoupledSolver) -> Result<Vec<Check>, VerifyError> {
    let case_name = "kgd_viscosity";
    let mut out = Vec::new();
    let mut errs = Vec::new();
    // The two sizes run side by side (one per core).
    let sizes = [0.5, 0.25];
    let runs: Vec<Result<KgdRun, VerifyError>> = std::thread::scope(|scope| {
        let handles: Vec<_> = sizes
            .iter()
            .map(|&h| {
                let case = KgdCase {
                    tangent: solver.tangent,
                    coupled_newton: solver.newton,
                    ..kgd_viscosity_case(h)
                };
                scope.spawn(move || run_kgd(&case, |_| {}))
            })
            .collect();
        handles
            .into_iter()
            .map(|t| t.join().expect("a KGD run panicked"))
            .collect()
    });
    for (h, run) in sizes.into_iter().zip(runs) {
        let case = kgd_viscosity_case(h);
        let run = run?;
        let kgd = case.reference();
        let min_elements = if h <= 0.25 { 30.0 } else { 0.0 };
        let label = format!("h = {h} m, 𝒦 = {:.3}", apparent_toughness(&case));
        let Some(e) = vertex_errors(
            &run,
            &case,
            |t| kgd.viscosity_vertex(t),
            |s| s.half_length_m,
            min_elements,
        ) else {
            out.push(Check::at_most(
                case_name,
                format!("fracture reached {min_elements} elements per wing, {label}"),
                0.0,
                1.0,
            ));
            continue;
        };
        if h <= 0.25 {
            for (i, (q, tol)) in [
                ("half-length", 0.05),
                ("inlet opening", 0.10),
                ("inlet net pressure", 0.15),
            ]
            .iter()
            .enumerate()
            {
                out.push(Check::at_most(
                    case_name,
                    format!("max relative error of {q} vs M-vertex, last half, {label}"),
                    *tol,
                    e[i],
                ));
            }
        }
        errs.push(e);
        out.push(balance_check(case_name, &case, &run));
    }
    if errs.len() == 2 {
        let sum = |e: &[f64; 3]| e.iter().sum::<f64>();
        out.push(Check::at_most(
            case_name,
            "sum of the three errors, h = 0.25 m / h = 0.5 m (must fall)".into(),
            1.0,
            sum(&errs[1]) / sum(&errs[0]),
        ));
    }
    Ok(out)
}

/// `kgd_toughness`: the cohesive law (K_Ic = 3 MPa·m^0.5, T0 = 1.5 MPa, 𝒦 = 5.0) on the
/// KGD path at h = 0.25 m against the K-vertex over the last half of the 50 s run with
/// ≥ 30 elements per wing: inlet opening within 5 % (measured 1.7 %), inlet net pressure
/// within 10 % (2.3 %), volume balance ≤ 1e-6 (3e-11). The process zone of the
/// linear-softening law is ≈ K_Ic² / T0² ≈ 3 m long here (a fifth to a third of the
/// half-length; 12 elements: at T0 = 3 MPa its 3 elements made the tip 40 % too tough),
/// and LEFM's tip lies inside it: the K-vertex half-length must lie between the
/// traction-free crack and the zone's front at every sample of the last half (the front
/// is 7–13 % ahead). The half-length compared with the K-vertex, within 5 %, is that of
/// the equivalent elastic crack (`KgdSample::equivalent_half_length_m`; measured 2.3 %
/// at worst, −1.8 % at 50 s).
pub fn kgd_toughness(solver: super::CoupledSolver) -> Result<Vec<Check>, VerifyError> {
    let case_name = "kgd_toughness";
    let case = KgdCase {
        tangent: solver.tangent,
        coupled_newton: solver.newton,
        ..kgd_toughness_case(0.25, 3e6, 1.5e6)
    };
    let run = run_kgd(&case, |_| {})?;
    let kgd = case.reference();
    let label = format!(
        "h = {} m, 𝒦 = {:.2}",
        case.element_size,
        kgd.dimensionless_toughness()
    );
    let mut out = vec![balance_check(case_name, &case, &run)];
    let t_half = 0.5 * case.end_time;
    let outside = run
        .samples
        .iter()
        .filter(|s| s.time_s >= t_half)
        .filter(|s| {
            let l = kgd.toughness_vertex(s.time_s).0;
            l < s.broken_half_length_m || l > s.half_length_m
        })
        .count();
    out.push(Check::at_most(
        case_name,
        format!("samples of the last half with the K-vertex tip outside the process zone, {label}"),
        0.0,
        outside as f64,
    ));
    let Some(e) = vertex_errors(
        &run,
        &case,
        |t| kgd.toughness_vertex(t),
        |s| s.equivalent_half_length_m,
        30.0,
    ) else {
        out.push(Check::at_most(
            case_name,
            format!("fracture reached 30 elements per wing, {label}"),
            0.0,
            1.0,
        ));
        return Ok(out);
    };
    for (i, (q, tol)) in [
        ("equivalent elastic crack half-length", 0.05),
        ("inlet opening", 0.05),
        ("inlet net pressure", 0.10),
    ]
    .iter()
    .enumerate()
    {
        out.push(Check::at_most(
            case_name,
            format!("max relative error of {q} vs K-vertex, last half, {label}"),
            *tol,
            e[i],
        ));
    }
    Ok(out)
}

/// The `leakoff_dominated` inputs: h = 0.5 m, C_L = 3e-4 m/s^0.5 on the path, μ = 0.01
/// Pa·s, 200 s of pumping: ℓ → Q0 √t / (π C') = 7.5 m at the end, with 91 % of the fluid
/// leaked.
pub fn leakoff_dominated_case() -> KgdCase {
    KgdCase {
        end_time: 200.0,
        ..kgd_leakoff_case(0.5, 3e-4, 0.01)
    }
}

/// `leakoff_dominated`: the large-time half-length against Q0 √t / (π C') within the
/// issue's 10 % at the end of pumping (the front advances by whole elements of 0.5 m, 6.7 %
/// of the 7.5 m; measured −6.7 %); the fluid efficiency (stored / injected) at the end
/// must be ≤ 0.15, or the case would not be in the leak-off-dominated regime the limit
/// describes (measured 0.09); volume balance ≤ 1e-6 at every step (`mass_balance`).
pub fn leakoff_dominated(solver: super::CoupledSolver) -> Result<Vec<Check>, VerifyError> {
    let case_name = "leakoff_dominated";
    let case = KgdCase {
        tangent: solver.tangent,
        coupled_newton: solver.newton,
        ..leakoff_dominated_case()
    };
    let run = run_kgd(&case, |_| {})?;
    let cl = case.carter.unwrap_or(0.0);
    let last = run.samples.last().copied();
    let mut out = Vec::new();
    if let Some(s) = last {
        let limit = crate::reference::leakoff_dominated_half_length(case.rate, cl, s.time_s);
        out.push(Check::relative(
            case_name,
            format!(
                "half-length at {:.0} s vs Q0 √t / (π C'), C_L = {cl:e} m/s^0.5, h = {} m",
                s.time_s, case.element_size
            ),
            limit,
            s.half_length_m,
            limit,
            0.10,
        ));
        out.push(Check::at_most(
            case_name,
            format!("fluid efficiency at {:.0} s (leak-off dominated)", s.time_s),
            0.15,
            1.0 - s.leaked_m2 / s.injected_m2,
        ));
    }
    out.push(balance_check(case_name, &case, &run));
    Ok(out)
}

/// The `mass_balance` check of a coupled run: the largest |injected − stored − leaked| /
/// injected over its steps, ≤ 1e-6.
fn balance_check(case_name: &str, case: &KgdCase, run: &KgdRun) -> Check {
    let worst = run.samples.iter().map(|s| s.balance).fold(0.0, f64::max);
    Check::at_most(
        "mass_balance",
        format!(
            "{case_name}, h = {} m: max |injected − stored − leaked| / injected",
            case.element_size
        ),
        1e-6,
        worst,
    )
}

/// 𝒦 of a strength-only case from the apparent toughness K ≈ 2 T0 √h (measured on the
/// Sneddon crack, see docs/results.md).
pub fn apparent_toughness(case: &KgdCase) -> f64 {
    let mut kgd = case.reference();
    if case.toughness.is_none() {
        kgd.toughness = 2.0 * case.tensile_strength * case.element_size.sqrt();
    }
    kgd.dimensionless_toughness()
}

/// `carter_leakoff`: a uniform-width fracture fed at a constant rate, with its elements
/// opening as the front passes and leaking through `Leakoff::Carter` and
/// `leaked_volume` (the routines the coupled stepper uses), against Carter's ℓ(t)
/// (REFERENCE_SOLUTIONS §4) at two leak-off levels. Tolerance 1e-3: the front is
/// tracked on `STEPS` steps with `CELL` cells, each cell's clock starting at the middle of
/// the step in which the front crossed it.
pub fn carter_leakoff() -> Vec<Check> {
    const STEPS: usize = 4000;
    const CELL: f64 = 0.02;
    let case = "carter_leakoff";
    let (q0, wbar) = (1e-3, 2e-3);
    let mut out = Vec::new();
    for (c, t_end) in [(2e-5, 600.0), (1e-4, 600.0)] {
        let leak = Leakoff::Carter(c);
        let l = carter_front(q0, wbar, &leak, t_end, STEPS, CELL);
        let exact = crate::reference::carter_half_length(q0, wbar, c, t_end);
        let beta = 2.0 * c * (std::f64::consts::PI * t_end).sqrt() / wbar;
        out.push(Check::relative(
            case,
            format!("half-length at {t_end} s, C_L = {c:e} m/s^0.5 (β = {beta:.2})"),
            exact,
            l,
            exact,
            1e-3,
        ));
    }
    out
}

/// Half-length at `t_end` of one wing fed at q0/2 with uniform width `wbar`: cells of
/// `dx` open when the volume allows, Q0/2 · t = w̄ ℓ + Σ leaked, the front placed inside
/// the partly filled cell.
fn carter_front(q0: f64, wbar: f64, leak: &Leakoff, t_end: f64, steps: usize, dx: f64) -> f64 {
    use crate::flow::leakoff::leaked_volume;
    let dt = t_end / steps as f64;
    let c = leak.coefficient(crate::flow::leakoff::CARTER_ONSET);
    let mut opened: Vec<f64> = Vec::new();
    let mut front = 0.0;
    for k in 0..steps {
        let (t0, t1) = (k as f64 * dt, (k + 1) as f64 * dt);
        let tau_new = 0.5 * (t0 + t1);
        let mut leaked: f64 = opened
            .iter()
            .map(|&tau| leaked_volume(c, tau, 0.0, t1) * dx)
            .sum();
        // Per unit length of a cell opened in this step: its storage and its leak-off.
        let per_length = wbar + leaked_volume(c, tau_new, 0.0, t1);
        loop {
            let spare = 0.5 * q0 * t1 - wbar * opened.len() as f64 * dx - leaked;
            if spare >= per_length * dx {
                opened.push(tau_new);
                leaked += leaked_volume(c, tau_new, 0.0, t1) * dx;
            } else {
                front = opened.len() as f64 * dx + (spare / per_length).clamp(0.0, dx);
                break;
            }
        }
    }
    front
}
