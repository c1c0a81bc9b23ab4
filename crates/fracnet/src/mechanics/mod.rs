//! Rock mechanics of the finite–discrete element model.
//!
//! Each constant-strain triangle owns its three nodes; neighbouring triangles are tied by
//! two interface springs per shared edge (one per nodal group). With δ = u_b − u_a the
//! relative displacement of a nodal group, n the edge normal (a → b) and t = n rotated by
//! +90°, a spring carries
//!
//! ```text
//!   F_n = k_n g,   g = δ·n + F_n0 / k_n      (normal, tension positive)
//!   F_s = k_s s,   s = δ·t + F_s0 / k_s      (shear)
//! ```
//!
//! where F_n0, F_s0 are its share of the initial (far-field) traction on the edge, so that
//! zero displacement is the initial equilibrium (elements pre-stressed with σ0, boundary
//! loaded with σ0·n). Stiffness follows eq. 2.26–2.27: k_n = E_n A / (2 B0),
//! k_s = G_n A / (2 B0), A = half the edge length (per unit thickness), B0 = β · edge length.
//!
//! A bonded interface fails in tension when its normal traction exceeds T0 (eq. 2.28) or in
//! shear when |T_s| > S0 + tan φ · max(−T_n, 0) (eq. 2.29, compression positive in the
//! friction term), the traction taken from the adjacent elements (see [`check_failure`]
//! for why); it breaks as a whole, both springs.
//! A broken spring carries no tension (a residual stiffness `open_stiffness_fraction · k`
//! keeps the system positive definite), resists interpenetration with the same penalty
//! k_n (smoothed over a band δ at the onset of contact), and obeys Coulomb friction with
//! the residual angle: |F_s| ≤ tan φ_r (−F_n). An interface that breaks in compression
//! keeps the normal force it carried (its elongation is shifted onto the contact law:
//! [`MechState::break_interface`]).
//!
//! Two quasi-static solvers find the equilibrium f_int(u) = f_ext behind one interface
//! ([`Solver`]): dynamic relaxation (the dissertation's method) and an implicit
//! Newton/active-set solver on a sparse Cholesky factor (the default).

pub mod dynamic_relaxation;
pub mod implicit;
mod krylov;
pub mod model;
mod sparse_tangent;

pub use model::{InterfaceStrength, MechModel, Rock, Spring, Zone};

use serde::{Deserialize, Serialize};

/// A plane stress tensor, Pa, **tension positive**.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Stress {
    pub xx: f64,
    pub yy: f64,
    pub xy: f64,
}

impl Stress {
    /// From far-field stresses given compression positive (the scenario's convention).
    pub fn from_compressive(sxx: f64, syy: f64, sxy: f64) -> Self {
        Self {
            xx: -sxx,
            yy: -syy,
            xy: -sxy,
        }
    }

    /// Traction σ·n on a plane with unit normal n.
    pub fn traction(&self, n: [f64; 2]) -> [f64; 2] {
        [
            self.xx * n[0] + self.xy * n[1],
            self.xy * n[0] + self.yy * n[1],
        ]
    }

    pub fn add(&self, o: &Stress) -> Stress {
        Stress {
            xx: self.xx + o.xx,
            yy: self.yy + o.yy,
            xy: self.xy + o.xy,
        }
    }
}

/// Which quasi-static solver to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SolverKind {
    /// Sparse Cholesky on the frozen-state stiffness with an active-set loop (default).
    #[default]
    Implicit,
    /// Explicit dynamic relaxation with mass scaling and adaptive damping.
    DynamicRelaxation,
}

impl std::fmt::Display for SolverKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SolverKind::Implicit => "implicit",
            SolverKind::DynamicRelaxation => "dynamic_relaxation",
        })
    }
}

/// Numerical parameters of the mechanics, each with the reason for its default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MechanicsSettings {
    /// β = B0 / edge length, the pseudo block size of eq. 2.26–2.27. The dissertation
    /// uses 1 %; measured here that softens a bonded mesh by 4.9 % (each interface
    /// adds a compliant layer of thickness 2 B0), failing the 1 % patch test, while
    /// 0.3 % by 1.5 % and 0.1 % by 0.51 % (20 m patch, 820 triangles). Default 1e-3.
    pub spring_thickness_fraction: f64,
    /// Stiffness left in an open broken spring, as a fraction of k_n and k_s: keeps the
    /// stiffness positive definite when a block is cut free; at 1e-10 its force is below
    /// 1e-5 of any fluid pressure on the faces. Default 1e-10.
    pub open_stiffness_fraction: f64,
    /// Width δ of the contact smoothing band of broken springs as a fraction c of the edge
    /// length L (see [`contact_force`]). The band's largest traction is k_n δ / (2A) =
    /// E c / (4 β) (β = `spring_thickness_fraction`): 5 MPa for E = 20 GPa at c = 1e-6,
    /// so under reservoir closure a shut face sits just beyond the band, overlapping its
    /// partner by about 2 µm. The opening of a closing face then changes with pressure
    /// on a scale (≈ 1.5 µm) far below the flow's floor width (10–16 µm), so a tip
    /// spring at g ≈ 0 can flip between open and in contact at every coupled iteration;
    /// a failed attempt is then repeated holding such springs open (`CONTACT_FLIPS_TO_HOLD`
    /// in `coupling`; without it section 6.4's "sequential, 6 clusters" stopped at
    /// 32.64 s). A band of c = 1e-5 also let that run go on, but it moves the KGD
    /// M-vertex half-length at h = 0.25 m from 4.4 % to 5.7 % off (tolerance 5 %): the
    /// closing tip region sees the softer contact. Default 1e-6.
    pub contact_smoothing: f64,
    /// Half-width of the rounded corner of the friction law, as a fraction of the friction
    /// limit (see [`friction_force`]): the shear force follows the trial force up to
    /// (1 − δ) of the limit and reaches the limit at (1 + δ), C¹ in between, so that
    /// Newton iterations do not cycle across the stick–slip kink. The force is at most
    /// δ/4 of the limit below plain Coulomb friction, and only inside the corner.
    /// Default 0.05 (1.25 %).
    pub friction_smoothing: f64,
    /// Dynamic relaxation stops when ‖r‖ ≤ tol · ‖r(u = 0)‖ (out-of-balance force
    /// relative to the applied unbalanced load). Default 1e-7: at 1e-6 the Sneddon
    /// opening still differed from the implicit solution by ~0.1 %.
    pub dr_tolerance: f64,
    /// Damping scheme of dynamic relaxation (kinetic or adaptive viscous). Default
    /// kinetic: about 10× fewer iterations than viscous on the patch test.
    pub dr_damping: dynamic_relaxation::DrDamping,
    /// Iteration cap of dynamic relaxation. Default 5 000 000.
    pub dr_max_iterations: usize,
    /// Fictitious nodal mass as a multiple of the Gershgorin row sum Σ|K_ij| (unit time
    /// step). Stability of central differences needs > 0.25; 0.3 leaves 20 % margin.
    pub dr_mass_factor: f64,
    /// Implicit solver stops when ‖r‖ ≤ tol · ‖r(u = 0)‖. Default 1e-10 (direct solves
    /// reach round-off in one step when no interface changes state).
    pub implicit_tolerance: f64,
    /// Newton/active-set iterations allowed per implicit solve. Default 100.
    pub implicit_max_iterations: usize,
    /// How the implicit solver's Newton corrections are solved ([`TangentStrategy`]).
    /// Default `Condensed`: the measured faster path on the shipped scenarios
    /// (docs/benchmarks.md).
    pub tangent: TangentStrategy,
}

/// How the implicit solver solves its Newton corrections and compliances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TangentStrategy {
    /// The broken and cohesive springs condensed onto a dense Green's matrix against
    /// one factor of the bonded mesh (`implicit`): cheap while they are few, O(m²)
    /// memory and O(m³) time per iteration in their number m.
    #[default]
    Condensed,
    /// The whole mesh's tangent as one sparse matrix with the bonded pattern, refactored
    /// numerically when it changes or preconditioning GMRES (`sparse_tangent`), and the
    /// coupled Newton's pressure correction as one bordered sparse (u, p) system
    /// (`ImplicitSolver::bordered_solve`): O(nnz(L + U)) memory and time independent of
    /// m, but factorisations at every coupled iteration.
    Sparse,
    /// Condensed until the springs that depart from the bonded law reach the measured
    /// crossover ([`crossover_springs`]), sparse from there on (m never falls).
    Auto,
}

impl std::fmt::Display for TangentStrategy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TangentStrategy::Condensed => "condensed",
            TangentStrategy::Sparse => "sparse",
            TangentStrategy::Auto => "auto",
        })
    }
}

impl Default for MechanicsSettings {
    fn default() -> Self {
        Self {
            spring_thickness_fraction: 1e-3,
            open_stiffness_fraction: 1e-10,
            contact_smoothing: 1e-6,
            friction_smoothing: 0.05,
            dr_tolerance: 1e-7,
            dr_damping: dynamic_relaxation::DrDamping::Kinetic,
            dr_max_iterations: 5_000_000,
            dr_mass_factor: 0.3,
            implicit_tolerance: 1e-10,
            implicit_max_iterations: 100,
            tangent: TangentStrategy::Condensed,
        }
    }
}

/// How an interface failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureMode {
    Tensile,
    Shear,
    /// Broken before the run (a pre-cut crack or a cohesionless natural fracture).
    Initial,
}

/// When and how an interface broke.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    pub mode: FailureMode,
    /// Simulated time of failure, s.
    pub time: f64,
}

/// Mutable state of one spring.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpringState {
    /// F_n0 / k_n: the initial traction share expressed as an elongation, m.
    pub g_offset: f64,
    /// F_s0 / k_s, m.
    pub s_offset: f64,
    /// Accumulated frictional slip of a broken spring, m.
    pub slip: f64,
    pub broken: bool,
    /// Cohesive zone, once the interface reached its strength under the fracture-energy
    /// law (linear softening); `None` for bonded or broken springs. Boxed to keep the
    /// state of the common springs at 32 bytes for the force sweep.
    pub cohesive: Option<Box<CohesiveZone>>,
}

/// Linear-softening cohesive zone of one spring (mesh-objective fracture energy).
///
/// After onset at opening g_on with force F0 = k_n g_on, the normal force falls linearly to
/// zero at g_c = 2 G_c A / F0, so the work of separation is G_c A per spring whatever the
/// element size. Damage is irreversible: below the largest opening reached, g_max, the
/// spring unloads along the secant F(g_max) / g_max; the shear stiffness is scaled by the
/// same secant ratio; in compression the full contact penalty acts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CohesiveZone {
    /// Force at onset F0, N/m.
    pub onset_force: f64,
    /// Elongation at onset g_on, m.
    pub onset_opening: f64,
    /// Elongation where the force vanishes, g_c, m.
    pub critical_opening: f64,
    /// Largest elongation reached in committed states, m.
    pub max_opening: f64,
}

impl CohesiveZone {
    /// Force on the softening branch at elongation g (≥ g_on), N/m.
    pub fn softening_force(&self, g: f64) -> f64 {
        self.onset_force
            * ((self.critical_opening - g) / (self.critical_opening - self.onset_opening))
                .clamp(0.0, 1.0)
    }

    /// Normal force, the ratio of the secant to the initial stiffness (for shear) and the
    /// regime at elongation g. Within a solve the zone's law is fixed by its committed
    /// largest opening g_max: up to g_max it unloads and reloads along the secant
    /// F(g_max) / g_max (regime `Cohesive`); beyond it, it holds the force F(g_max)
    /// (regime `Softening`). The law never falls with g, so the mechanics stays convex
    /// at fixed fluid pressures, and the force it holds is at least the softening
    /// curve's, so the opening it gives is at most the equilibrium one: raising g_max to
    /// it and solving again ([`commit`]; `coupling::Simulation::raise_damage`) climbs
    /// to the equilibrium on the softening curve, by the factor |F'| / (stiffness of
    /// the mesh at the spring) per round (a few per cent on the KGD cases).
    pub fn normal(&self, kn: f64, g: f64) -> (f64, f64, Regime) {
        let gm = self.max_opening;
        let f_m = self.softening_force(gm);
        let ratio = f_m / (kn * gm);
        if g <= 0.0 {
            (kn * g, ratio, Regime::Cohesive)
        } else if g <= gm {
            (kn * ratio * g, ratio, Regime::Cohesive)
        } else {
            (f_m, ratio, Regime::Softening)
        }
    }

    /// Work done on the normal spring from g = 0 to g > 0 along [`CohesiveZone::normal`],
    /// J/m.
    pub fn normal_work(&self, g: f64) -> f64 {
        let gm = self.max_opening;
        let f_m = self.softening_force(gm);
        if g <= gm {
            0.5 * f_m * g * g / gm
        } else {
            0.5 * f_m * gm + f_m * (g - gm)
        }
    }
}

/// The friction state of a closed broken spring: sticking, or sliding with the sign of its
/// shear force; or, as a held regime only (`MechState::held_friction`), apart.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Friction {
    Stick,
    /// Sliding, with the shear force's sign (±1).
    Slip(f64),
    /// Held open: the open law even where the faces overlap (g < 0). Never a natural
    /// regime ([`natural_friction`] is `None` for an open spring).
    Open,
}

/// The regime a spring is in at a given displacement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u8)]
pub enum Regime {
    Bonded,
    /// Broken and open: no force beyond the residual stiffness.
    Open,
    /// Broken, closed, sticking.
    Stick,
    /// Broken, closed, sliding at the friction limit.
    Slip,
    /// Cohesive zone below its largest opening (secant unloading or contact).
    Cohesive,
    /// Cohesive zone opening beyond its largest opening: on the softening branch.
    Softening,
}

/// The mutable mechanical state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MechState {
    /// Nodal displacements (u_x, u_y per FDEM node), m.
    pub u: Vec<f64>,
    pub springs: Vec<SpringState>,
    /// Failure of each interface, if it broke.
    pub failures: Vec<Option<Failure>>,
    /// Closed broken springs held in one friction regime (stick or slip) whatever their
    /// trial force, while the coupled iteration of a step converges (see
    /// `coupling::Simulation::attempt`); empty between steps.
    #[serde(default)]
    pub held_friction: std::collections::BTreeMap<usize, Friction>,
    /// Shear elongation of each broken spring at the moment its interface broke, m: the
    /// origin of the faces' shear offset (see [`shear_offset`]).
    #[serde(default)]
    pub break_shear: std::collections::BTreeMap<usize, f64>,
    /// Closed broken springs whose friction limit is lagged, N/m: the limit μ|F_n| at the
    /// start of the step, used in place of the current one (see [`lag_friction_limit`]).
    #[serde(default)]
    pub lagged_limit: std::collections::BTreeMap<usize, f64>,
}

impl MechState {
    /// The initial equilibrium state: zero displacement, springs preloaded with the
    /// initial traction.
    pub fn initial(model: &MechModel) -> Self {
        let springs = model
            .springs
            .iter()
            .enumerate()
            .map(|(s, sp)| {
                let tr = model.initial_traction(s);
                let t = sp.tangent();
                let fn0 = (tr[0] * sp.normal[0] + tr[1] * sp.normal[1]) * sp.area;
                let fs0 = (tr[0] * t[0] + tr[1] * t[1]) * sp.area;
                SpringState {
                    g_offset: fn0 / sp.kn,
                    s_offset: fs0 / sp.ks,
                    slip: 0.0,
                    broken: false,
                    cohesive: None,
                }
            })
            .collect();
        Self {
            u: vec![0.0; model.dof_count()],
            springs,
            failures: vec![None; model.mesh.interfaces.len()],
            held_friction: std::collections::BTreeMap::new(),
            break_shear: std::collections::BTreeMap::new(),
            lagged_limit: std::collections::BTreeMap::new(),
        }
    }

    /// Marks interface `k` broken (both its springs) at the current displacement, which
    /// becomes the origin of its faces' shear offset. A spring in compression keeps the
    /// normal force it carried: its elongation is shifted to where the contact law
    /// ([`contact_force`]) gives the bonded force k_n g. Without the shift the contact's
    /// smoothing band takes up to k_n δ/2 of the force away at the break, so the faces
    /// close by up to δ/2 within the next step whatever its length, and the fluid of the
    /// closed element has nowhere to go.
    pub fn break_interface(&mut self, model: &MechModel, k: usize, failure: Failure) {
        for s in [2 * k, 2 * k + 1] {
            let (g, sh) = spring_kinematics(model, self, &self.u, s);
            if g < 0.0 {
                let sp = &model.springs[s];
                let closed = contact_elongation(sp.kn, sp.kn * g, contact_band(model, sp));
                self.springs[s].g_offset += closed - g;
            }
            self.break_shear.insert(s, sh);
            self.springs[s].broken = true;
            self.springs[s].cohesive = None;
        }
        self.failures[k] = Some(failure);
    }

    /// Breaks, as pre-existing (mode `Initial` at t = 0), every interface whose tag
    /// satisfies `pick`: pre-cut cracks and cohesionless natural fractures. Returns them.
    pub fn precut(
        &mut self,
        model: &MechModel,
        pick: impl Fn(crate::mesh::InterfaceTag) -> bool,
    ) -> Vec<usize> {
        self.precut_where(model, |k| pick(model.mesh.interfaces[k].tag))
    }

    /// Breaks, as pre-existing, every interface k with `pick(k)` (an initial flaw chosen
    /// by position). Returns them.
    pub fn precut_where(&mut self, model: &MechModel, pick: impl Fn(usize) -> bool) -> Vec<usize> {
        let picked: Vec<usize> = (0..model.mesh.interfaces.len())
            .filter(|&k| pick(k))
            .collect();
        for &k in &picked {
            self.break_interface(
                model,
                k,
                Failure {
                    mode: FailureMode::Initial,
                    time: 0.0,
                },
            );
        }
        picked
    }

    /// Opens a cohesive zone on interface `k` with fracture energy `gc` (J/m²): each of
    /// its springs gets the linear-softening law with the interface's tensile strength T0
    /// as onset traction (F0 = T0 A, g_on = F0 / k_n) and g_c = 2 G_c A / F0, so that the
    /// law, and the energy it dissipates, does not depend on how far past its strength the
    /// interface was found (a spring found beyond g_on is at once on its softening line).
    /// The zone's springs carry the bridging traction in effective stress: once fluid
    /// enters the zone its pressure loads the faces. An interface without strength, or
    /// whose critical opening would not exceed the onset opening, breaks at once.
    pub fn start_softening(&mut self, model: &MechModel, k: usize, gc: f64, time: f64) {
        let t0 = model.strengths[k].tensile_strength;
        let zones = [2 * k, 2 * k + 1].map(|s| {
            let sp = &model.springs[s];
            let f0 = t0 * sp.area;
            let g_on = f0 / sp.kn;
            let gcrit = 2.0 * gc * sp.area / f0;
            (f0 > 0.0 && gcrit > g_on).then_some(CohesiveZone {
                onset_force: f0,
                onset_opening: g_on,
                critical_opening: gcrit,
                max_opening: g_on,
            })
        });
        let [Some(z0), Some(z1)] = zones else {
            self.break_interface(
                model,
                k,
                Failure {
                    mode: FailureMode::Tensile,
                    time,
                },
            );
            return;
        };
        self.springs[2 * k].cohesive = Some(Box::new(z0));
        self.springs[2 * k + 1].cohesive = Some(Box::new(z1));
    }
}

/// Normal and shear elongations (g, s) of spring `s` at displacements `u`, m.
pub fn spring_kinematics(model: &MechModel, state: &MechState, u: &[f64], s: usize) -> (f64, f64) {
    let sp = &model.springs[s];
    let st = &state.springs[s];
    let [a, b] = sp.nodes.map(|n| n as usize);
    let d = [u[2 * b] - u[2 * a], u[2 * b + 1] - u[2 * a + 1]];
    let t = sp.tangent();
    (
        d[0] * sp.normal[0] + d[1] * sp.normal[1] + st.g_offset,
        d[0] * t[0] + d[1] * t[1] + st.s_offset,
    )
}

/// Shear offset of the faces of broken spring `s` at shear elongation `sh` since its
/// interface broke, m; `None` while it is not broken.
pub fn shear_offset(state: &MechState, s: usize, sh: f64) -> Option<f64> {
    if !state.springs[s].broken {
        return None;
    }
    state.break_shear.get(&s).map(|&origin| sh - origin)
}

/// The spring law: forces (F_n, F_s) and regime for elongations (g, s).
pub fn spring_law(
    model: &MechModel,
    state: &MechState,
    s: usize,
    g: f64,
    sh: f64,
) -> (f64, f64, Regime) {
    let sp = &model.springs[s];
    let st = &state.springs[s];
    if !st.broken {
        if let Some(cz) = &st.cohesive {
            let (fnn, ratio, regime) = cz.normal(sp.kn, g);
            return (fnn, ratio * sp.ks * sh, regime);
        }
        return (sp.kn * g, sp.ks * sh, Regime::Bonded);
    }
    let eps = model.settings.open_stiffness_fraction;
    if g >= 0.0 || held_open(state, s) {
        return (eps * sp.kn * g, eps * sp.ks * (sh - st.slip), Regime::Open);
    }
    let (fnc, trial, limit) = friction(model, state, s, g, sh);
    // A held slip keeps the sign it was held with, so that the held law stays continuous
    // when the trial force passes through zero.
    match state.held_friction.get(&s).copied() {
        Some(Friction::Slip(sign)) => (fnc, limit * sign, Regime::Slip),
        Some(Friction::Stick) => (fnc, trial, Regime::Stick),
        Some(Friction::Open) | None => {
            let f = friction_force(trial, limit, model.settings.friction_smoothing);
            let regime = if f.sliding {
                Regime::Slip
            } else {
                Regime::Stick
            };
            (fnc, f.force, regime)
        }
    }
}

/// The shear force of a closed broken spring and its derivatives (`friction_force`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionForce {
    /// F_s, N/m, with the sign of the trial force.
    pub force: f64,
    /// ∂|F_s|/∂|trial|: 1 sticking, 0 sliding at the limit.
    pub d_trial: f64,
    /// ∂|F_s|/∂limit: 0 sticking, 1 sliding at the limit.
    pub d_limit: f64,
    /// Beyond (1 − δ) of the limit: some of the trial elongation is slip.
    pub sliding: bool,
}

/// Coulomb friction with a rounded corner: |F_s| = a for a = |trial| ≤ (1 − δ)L, L for
/// a ≥ (1 + δ)L, and a − (a − (1 − δ)L)² / (4δL) between (value and slope continuous at
/// both ends; at most δL/4 below min(a, L), at a = L). δ = 0 is plain Coulomb friction.
pub fn friction_force(trial: f64, limit: f64, delta: f64) -> FrictionForce {
    let a = trial.abs();
    let lo = (1.0 - delta) * limit;
    let hi = (1.0 + delta) * limit;
    let (m, d_trial, d_limit, sliding) = if a <= lo && a <= limit {
        (a, 1.0, 0.0, false)
    } else if a >= hi || delta <= 0.0 {
        (limit, 0.0, 1.0, true)
    } else {
        let b = a - lo;
        let w = 4.0 * delta * limit;
        (
            a - b * b / w,
            1.0 - 2.0 * b / w,
            (2.0 * b * (1.0 - delta) * limit + b * b) / (w * limit),
            true,
        )
    };
    FrictionForce {
        force: m.copysign(trial),
        d_trial,
        d_limit,
        sliding,
    }
}

/// The smallest trial force magnitude at which [`friction_force`] gives the shear force
/// magnitude `force` (at most `limit`): `force` itself up to (1 − δ)L, the inverse of the
/// corner's quadratic inside it, (1 + δ)L at the limit. A spring committed after sliding
/// keeps its force with its slip set to this trial force: set to the force itself (plain
/// Coulomb's rule) its trial force lands inside the corner, where the law gives up to δL/4
/// less, so every commit of a sliding spring shed up to 1.25 % of its friction and the
/// next step started out of equilibrium. Measured on section 6.4's six-cluster Texas
/// two-step, whose steps are the same under both rules to 32.6 s: at the start of the 48
/// steps that followed no break, the fracture volume at unchanged pressures differed from
/// the committed one by up to 1.2e-7 m² (at 32.10 s: 5e-7 of the stored volume, 50 times
/// the node residual a step may be accepted with); with the force kept, by 5e-18 m².
pub fn friction_trial_for(force: f64, limit: f64, delta: f64) -> f64 {
    let lo = (1.0 - delta) * limit;
    if force <= lo || delta <= 0.0 {
        return force;
    }
    if force >= limit {
        return (1.0 + delta) * limit;
    }
    // a − (a − lo)² / w = m with b = a − lo: b² − w b + w (m − lo) = 0, the smaller root.
    let w = 4.0 * delta * limit;
    let b = 0.5 * (w - (w * (w - 4.0 * (force - lo))).max(0.0).sqrt());
    lo + b
}

/// Whether spring `s` is held open (`Friction::Open`) in the current iteration.
fn held_open(state: &MechState, s: usize) -> bool {
    state.held_friction.get(&s) == Some(&Friction::Open)
}

/// The friction state a closed broken spring would take at (g, sh) by its law alone,
/// whatever it is held in (`MechState::held_friction`); `None` for other springs.
pub fn natural_friction(
    model: &MechModel,
    state: &MechState,
    s: usize,
    g: f64,
    sh: f64,
) -> Option<Friction> {
    if !state.springs[s].broken || g >= 0.0 {
        return None;
    }
    let (_, trial, limit) = friction(model, state, s, g, sh);
    Some(
        if !friction_force(trial, limit, model.settings.friction_smoothing).sliding {
            Friction::Stick
        } else {
            Friction::Slip(trial.signum())
        },
    )
}

/// Whether closed broken spring `s` at (g, sh) is in the rounded corner of its friction
/// law ([`friction_force`]): its trial shear force between (1 − δ) and (1 + δ) of the
/// friction limit L, where the shear tangent falls from k_s to 0 over a trial force of
/// 2δL. Within the contact band L = μ k_n g² / 2δ_c vanishes as the faces part, so
/// there the law bends on shear elongations of 1e-9 m.
pub fn in_friction_corner(model: &MechModel, state: &MechState, s: usize, g: f64, sh: f64) -> bool {
    if !state.springs[s].broken || g >= 0.0 {
        return false;
    }
    let (_, trial, limit) = friction(model, state, s, g, sh);
    let f = friction_force(trial, limit, model.settings.friction_smoothing);
    // Sliding with some shear stiffness left: the corner, by the law's own branches.
    f.sliding && f.d_trial > 0.0
}

/// Contact force, trial shear force and friction limit of a closed broken spring at
/// normal elongation g < 0 (the shear elongation taken from `state`'s slip), N/m.
/// A lagged spring's limit is its `MechState::lagged_limit`.
fn friction(model: &MechModel, state: &MechState, s: usize, g: f64, sh: f64) -> (f64, f64, f64) {
    let sp = &model.springs[s];
    let fnc = contact_force(sp.kn, g, contact_band(model, sp));
    let limit = match state.lagged_limit.get(&s) {
        Some(&lagged) => lagged,
        None => friction_coefficient(model, s) * (-fnc),
    };
    (fnc, sp.ks * (sh - state.springs[s].slip), limit)
}

/// μ = tan φ_r of spring `s`'s interface.
fn friction_coefficient(model: &MechModel, s: usize) -> f64 {
    model.strengths[model.springs[s].interface as usize]
        .residual_friction_angle_deg
        .to_radians()
        .tan()
}

/// The friction limit μ|F_n(g)| of closed broken spring `s` at normal elongation g < 0 by
/// its contact force alone (not lagged), N/m; 0 where it is open.
pub fn live_friction_limit(model: &MechModel, s: usize, g: f64) -> f64 {
    if g >= 0.0 {
        return 0.0;
    }
    let sp = &model.springs[s];
    friction_coefficient(model, s) * (-contact_force(sp.kn, g, contact_band(model, sp)))
}

/// Lags the friction limit of closed broken spring `s` at `limit` (N/m): within a step the
/// spring slides at `limit` whatever its normal force, and its tangent has no ∂L/∂g.
/// This is for a spring with no admissible regime in the current step: when the normal
/// compression falls with slip faster than the rest of the model unloads the spring
/// (dL/dF_s > 1, the frictional instability), no force in its stick cone or on its limit
/// is in equilibrium, and the step cannot be solved with the limit implicit in g at any
/// Δt. With the limit fixed the spring's law is plain elastic-plastic, which has a
/// solution. The commit keeps the spring's force as far as the live limit allows, and
/// while the spring slides lags its limit again at the committed μ|F_n|, so a slip event
/// plays out over the steps that follow; the lag ends once the spring sticks or opens.
pub fn lag_friction_limit(state: &mut MechState, s: usize, limit: f64) {
    state.lagged_limit.insert(s, limit.max(0.0));
}

/// Width δ of the band over which a closing broken spring's contact stiffness rises from
/// zero to k_n, m: `contact_smoothing` × edge length.
pub fn contact_band(model: &MechModel, sp: &Spring) -> f64 {
    model.settings.contact_smoothing * 2.0 * sp.area
}

/// Contact force of a closed broken spring (g < 0), C¹ in g: −k_n g² / (2δ) for
/// −δ ≤ g < 0, then k_n (g + δ/2). A plain kink at g = 0 makes Newton iterations cycle
/// between open and closed for crack-tip springs that sit at g ≈ 0.
pub fn contact_force(kn: f64, g: f64, band: f64) -> f64 {
    if g >= -band {
        -kn * g * g / (2.0 * band)
    } else {
        kn * (g + 0.5 * band)
    }
}

/// The elongation g < 0 at which [`contact_force`] is `force` (≤ 0), m: its inverse.
pub fn contact_elongation(kn: f64, force: f64, band: f64) -> f64 {
    let linear = force / kn;
    if linear <= -0.5 * band {
        linear - 0.5 * band
    } else {
        -(-2.0 * band * linear).max(0.0).sqrt()
    }
}

/// Tangent stiffness of [`contact_force`] at g < 0.
pub fn contact_stiffness(kn: f64, g: f64, band: f64) -> f64 {
    if g >= -band {
        -kn * g / band
    } else {
        kn
    }
}

fn contact_energy(kn: f64, g: f64, band: f64) -> f64 {
    if g >= -band {
        -kn * g * g * g / (6.0 * band)
    } else {
        kn * (0.5 * g * g + 0.5 * band * g + band * band / 6.0)
    }
}

/// Stored energy of spring `s` in a conservative regime (bonded, open or sticking), J/m.
fn spring_energy(model: &MechModel, state: &MechState, s: usize, g: f64, sh: f64) -> f64 {
    let sp = &model.springs[s];
    let st = &state.springs[s];
    let eps = model.settings.open_stiffness_fraction;
    match spring_law(model, state, s, g, sh).2 {
        Regime::Bonded => 0.5 * sp.kn * g * g + 0.5 * sp.ks * sh * sh,
        Regime::Open => 0.5 * eps * (sp.kn * g * g + sp.ks * (sh - st.slip).powi(2)),
        Regime::Stick | Regime::Slip => {
            contact_energy(sp.kn, g, contact_band(model, sp)) + 0.5 * sp.ks * (sh - st.slip).powi(2)
        }
        Regime::Cohesive | Regime::Softening => {
            let cz = st.cohesive.as_deref().expect("cohesive regime has a zone");
            let ratio = cz.softening_force(cz.max_opening) / (sp.kn * cz.max_opening);
            let normal = if g > 0.0 {
                cz.normal_work(g)
            } else {
                0.5 * sp.kn * g * g
            };
            normal + 0.5 * ratio * sp.ks * sh * sh
        }
    }
}

/// The consistent loads of a linear pressure [p_P, p_Q] on an edge of `length`, at its
/// nodal groups P and Q (along the normal), N/m: l (2 p_P + p_Q) / 6 and l (p_P + 2 p_Q) / 6.
pub fn face_shares(length: f64, [pp, pq]: [f64; 2]) -> [f64; 2] {
    [
        length * (2.0 * pp + pq) / 6.0,
        length * (pp + 2.0 * pq) / 6.0,
    ]
}

/// Loads beyond the initial far-field stress.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Loads {
    /// Additional uniform stress applied as traction on the outer boundary, Pa (tension
    /// positive).
    pub boundary_stress: Stress,
    /// Fluid pressure on the faces of interfaces: (interface, [p at P, p at Q]), Pa.
    /// Pushes triangle b along +n and triangle a along −n.
    pub face_pressure: Vec<(u32, [f64; 2])>,
}

/// External nodal forces of the far field plus `loads`, N/m.
pub fn external_forces(model: &MechModel, loads: &Loads) -> Vec<f64> {
    let mut f = vec![0.0; model.dof_count()];
    // The initial stress varies linearly along an edge: consistent nodal loads
    // L (2 t_a + t_b) / 6 and L (t_a + 2 t_b) / 6.
    for be in &model.mesh.boundary {
        let [ta, tb] = be.nodes.map(|n| {
            let t = model.initial_traction_at_node(n as usize, be.normal);
            let e = loads.boundary_stress.traction(be.normal);
            [t[0] + e[0], t[1] + e[1]]
        });
        for (n, (near, far)) in be.nodes.iter().zip([(ta, tb), (tb, ta)]) {
            for i in 0..2 {
                f[2 * *n as usize + i] += be.length * (2.0 * near[i] + far[i]) / 6.0;
            }
        }
    }
    if model.body_force != [0.0; 2] {
        for (t, fe) in f.chunks_exact_mut(6).enumerate() {
            let share = model.tri_area[t] / 3.0;
            for node in fe.chunks_exact_mut(2) {
                node[0] += share * model.body_force[0];
                node[1] += share * model.body_force[1];
            }
        }
    }
    for &(k, [pp, pq]) in &loads.face_pressure {
        let itf = &model.mesh.interfaces[k as usize];
        let share = face_shares(itf.length, [pp, pq]);
        for (g, [na, nb]) in itf.nodes.iter().enumerate() {
            for i in 0..2 {
                f[2 * *na as usize + i] -= share[g] * itf.normal[i];
                f[2 * *nb as usize + i] += share[g] * itf.normal[i];
            }
        }
    }
    f
}

/// Internal nodal forces f_int(u) = ∂Π_int/∂u (elements and springs), N/m.
///
/// Parallel over triangles (each owns its six degrees of freedom) and over springs; the
/// spring forces are then gathered per node in a fixed order, so the result is the same
/// bit for bit on any number of threads.
pub fn internal_forces(model: &MechModel, state: &MechState, u: &[f64], f: &mut [f64]) {
    let mut spring_force = vec![[0.0f64; 2]; model.springs.len()];
    internal_forces_with(model, state, u, f, &mut spring_force);
}

/// [`internal_forces`] with a caller-provided spring force buffer (one entry per spring).
pub fn internal_forces_with(
    model: &MechModel,
    state: &MechState,
    u: &[f64],
    f: &mut [f64],
    spring_force: &mut [[f64; 2]],
) {
    sweep(model, u, true, f, spring_force, |s, d| {
        spring_force_vector(model, state, s, d)
    });
}

/// The force of spring `s` on its node b (in x, y) at the relative displacement `d` of
/// its nodes.
fn spring_force_vector(model: &MechModel, state: &MechState, s: usize, d: [f64; 2]) -> [f64; 2] {
    let sp = &model.springs[s];
    let st = &state.springs[s];
    let (n, t) = (sp.normal, [-sp.normal[1], sp.normal[0]]);
    let g = d[0] * n[0] + d[1] * n[1] + st.g_offset;
    let sh = d[0] * t[0] + d[1] * t[1] + st.s_offset;
    let (fnn, fs) = if st.broken || st.cohesive.is_some() {
        let (fnn, fs, _) = spring_law(model, state, s, g, sh);
        (fnn, fs)
    } else {
        (sp.kn * g, sp.ks * sh)
    };
    [fnn * n[0] + fs * t[0], fnn * n[1] + fs * t[1]]
}

/// The internal forces at u = 0, f_int(0), as [`internal_forces`] gives them, to the bit:
/// the elements' part (their initial stress) is the model's and is swept once
/// (`MechModel::rest_element_forces`); only the springs, whose offsets and laws are the
/// state's, are swept each time. Every solve and every coupled evaluation measures its
/// tolerance against ‖f_ext − f_int(0)‖ ([`SolveStart`]).
pub(crate) fn rest_forces(model: &MechModel, state: &MechState) -> Vec<f64> {
    let zero = vec![0.0; model.dof_count()];
    let rest = model.rest_element_forces.get_or_init(|| {
        let mut e = vec![0.0; model.dof_count()];
        element_sweep(model, &zero, true, &mut e);
        e
    });
    let mut f = rest.clone();
    let mut spring_force = vec![[0.0f64; 2]; model.springs.len()];
    spring_sweep(model, &zero, &mut f, &mut spring_force, |s, d| {
        spring_force_vector(model, state, s, d)
    });
    f
}

/// The tangent stiffness at u applied to v, J v = ∂f_int/∂u · v, exact for every regime
/// (the elements are linear; each spring's 2 × 2 tangent of its law at u, including the
/// dependence of sliding friction on the normal gap, which the symmetric K of the implicit
/// solver leaves out). One-sided at the regime boundaries: the tangent of the regime the
/// spring is in.
pub fn tangent_product(
    model: &MechModel,
    state: &MechState,
    u: &[f64],
    v: &[f64],
    out: &mut [f64],
) {
    let mut spring_force = vec![[0.0f64; 2]; model.springs.len()];
    sweep(model, v, false, out, &mut spring_force, |s, dv| {
        let sp = &model.springs[s];
        let (n, t) = (sp.normal, [-sp.normal[1], sp.normal[0]]);
        let (dg, dsh) = (dv[0] * n[0] + dv[1] * n[1], dv[0] * t[0] + dv[1] * t[1]);
        let (g, sh) = spring_kinematics(model, state, u, s);
        let m = spring_tangent(model, state, s, g, sh);
        let dfn = m[0][0] * dg + m[0][1] * dsh;
        let dfs = m[1][0] * dg + m[1][1] * dsh;
        [dfn * n[0] + dfs * t[0], dfn * n[1] + dfs * t[1]]
    });
}

/// Tangent [[∂F_n/∂g, ∂F_n/∂s], [∂F_s/∂g, ∂F_s/∂s]] of [`spring_law`] at (g, s).
pub fn spring_tangent(
    model: &MechModel,
    state: &MechState,
    s: usize,
    g: f64,
    sh: f64,
) -> [[f64; 2]; 2] {
    let sp = &model.springs[s];
    let st = &state.springs[s];
    if !st.broken && st.cohesive.is_none() {
        return [[sp.kn, 0.0], [0.0, sp.ks]];
    }
    if st.cohesive.is_some() {
        // The cohesive law by central differences on its smooth pieces, with a step far
        // below its onset opening.
        let h = 1e-9 * (g.abs() + sh.abs()) + 1e-15;
        let f = |g: f64, sh: f64| {
            let (a, b, _) = spring_law(model, state, s, g, sh);
            [a, b]
        };
        let (gp, gm) = (f(g + h, sh), f(g - h, sh));
        let (sp_, sm) = (f(g, sh + h), f(g, sh - h));
        return [
            [(gp[0] - gm[0]) / (2.0 * h), (sp_[0] - sm[0]) / (2.0 * h)],
            [(gp[1] - gm[1]) / (2.0 * h), (sp_[1] - sm[1]) / (2.0 * h)],
        ];
    }
    let eps = model.settings.open_stiffness_fraction;
    if g >= 0.0 || held_open(state, s) {
        return [[eps * sp.kn, 0.0], [0.0, eps * sp.ks]];
    }
    let band = contact_band(model, sp);
    let kc = contact_stiffness(sp.kn, g, band);
    // A lagged limit does not follow g.
    let mu = if state.lagged_limit.contains_key(&s) {
        0.0
    } else {
        friction_coefficient(model, s)
    };
    match state.held_friction.get(&s).copied() {
        // F_s = −μ F_n(g) sign: ∂F_s/∂g = −μ k_c sign.
        Some(Friction::Slip(sign)) => [[kc, 0.0], [-mu * kc * sign, 0.0]],
        Some(Friction::Stick) => [[kc, 0.0], [0.0, sp.ks]],
        Some(Friction::Open) | None => {
            let (_, trial, limit) = friction(model, state, s, g, sh);
            let f = friction_force(trial, limit, model.settings.friction_smoothing);
            // |F_s| = m(|trial|, L) with L = −μ F_n(g): ∂F_s/∂s = m_a k_s,
            // ∂F_s/∂g = sign · m_L · (−μ k_c).
            let sign = if trial < 0.0 { -1.0 } else { 1.0 };
            [[kc, 0.0], [-mu * kc * f.d_limit * sign, f.d_trial * sp.ks]]
        }
    }
}

/// The element and spring sweep shared by the internal forces and the tangent product:
/// elements take the strain of x (plus the initial stress when `with_initial_stress`),
/// each spring gets the relative displacement of x across it and returns its force
/// vector on node b (−force on node a).
fn sweep(
    model: &MechModel,
    x: &[f64],
    with_initial_stress: bool,
    f: &mut [f64],
    spring_force: &mut [[f64; 2]],
    spring: impl Fn(usize, [f64; 2]) -> [f64; 2] + Sync,
) {
    element_sweep(model, x, with_initial_stress, f);
    spring_sweep(model, x, f, spring_force, spring);
}

/// Chunk of elements, springs and nodes a sweep hands to one task.
const SWEEP_CHUNK: usize = 1024;

/// The elements' part of [`sweep`]: each element's forces on its three nodes, written
/// (not added) into `f`.
fn element_sweep(model: &MechModel, x: &[f64], with_initial_stress: bool, f: &mut [f64]) {
    use rayon::prelude::*;
    const CHUNK: usize = SWEEP_CHUNK;
    let zero = Stress::default();
    let single = model.materials.len() == 1;
    // Below this size the threads' wake-up costs more than the sweep.
    let parallel = model.mesh.triangles.len() >= PARALLEL_MIN_TRIANGLES;
    let elements = |(c, fc): (usize, &mut [f64])| {
        let t0 = c * CHUNK;
        for (j, fe) in fc.chunks_exact_mut(6).enumerate() {
            let t = t0 + j;
            let g = &model.tri_grad[t];
            let ue = &x[6 * t..6 * t + 6];
            let e0 = g[0] * ue[0] + g[1] * ue[2] + g[2] * ue[4];
            let e1 = g[3] * ue[1] + g[4] * ue[3] + g[5] * ue[5];
            let e2 = g[3] * ue[0]
                + g[4] * ue[2]
                + g[5] * ue[4]
                + g[0] * ue[1]
                + g[1] * ue[3]
                + g[2] * ue[5];
            let d = if single {
                &model.materials[0]
            } else {
                &model.materials[model.tri_material[t] as usize]
            };
            let a = model.tri_area[t];
            let s0 = if with_initial_stress {
                &model.tri_stress[t]
            } else {
                &zero
            };
            let sxx = a * (s0.xx + d[0][0] * e0 + d[0][1] * e1 + d[0][2] * e2);
            let syy = a * (s0.yy + d[1][0] * e0 + d[1][1] * e1 + d[1][2] * e2);
            let sxy = a * (s0.xy + d[2][0] * e0 + d[2][1] * e1 + d[2][2] * e2);
            for i in 0..3 {
                fe[2 * i] = g[i] * sxx + g[3 + i] * sxy;
                fe[2 * i + 1] = g[3 + i] * syy + g[i] * sxy;
            }
        }
    };
    if parallel {
        f.par_chunks_mut(6 * CHUNK).enumerate().for_each(elements);
    } else {
        f.chunks_mut(6 * CHUNK).enumerate().for_each(elements);
    }
}

/// The springs' part of [`sweep`]: each spring's force from the relative displacement of
/// x across it, added onto the elements' forces in `f` node by node.
fn spring_sweep(
    model: &MechModel,
    x: &[f64],
    f: &mut [f64],
    spring_force: &mut [[f64; 2]],
    spring: impl Fn(usize, [f64; 2]) -> [f64; 2] + Sync,
) {
    use rayon::prelude::*;
    const CHUNK: usize = SWEEP_CHUNK;
    let parallel = model.mesh.triangles.len() >= PARALLEL_MIN_TRIANGLES;
    let springs = |(c, sc): (usize, &mut [[f64; 2]])| {
        for (j, out) in sc.iter_mut().enumerate() {
            let s = c * CHUNK + j;
            let [a, b] = model.springs[s].nodes.map(|n| n as usize);
            *out = spring(s, [x[2 * b] - x[2 * a], x[2 * b + 1] - x[2 * a + 1]]);
        }
    };
    if parallel {
        spring_force
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(springs);
    } else {
        spring_force.chunks_mut(CHUNK).enumerate().for_each(springs);
    }
    let sf = &*spring_force;
    let gather = |(c, fc): (usize, &mut [f64])| {
        for (j, fnode) in fc.chunks_exact_mut(2).enumerate() {
            let node = c * CHUNK + j;
            for &(s, sign) in &model.node_springs[node] {
                if s != model::NO_SPRING {
                    let force = sf[s as usize];
                    fnode[0] += sign * force[0];
                    fnode[1] += sign * force[1];
                }
            }
        }
    };
    if parallel {
        f.par_chunks_mut(2 * CHUNK).enumerate().for_each(gather);
    } else {
        f.chunks_mut(2 * CHUNK).enumerate().for_each(gather);
    }
}

/// Meshes smaller than this are swept on one thread.
pub const PARALLEL_MIN_TRIANGLES: usize = 16_384;

/// Residual r = f_ext − f_int(u), zero at the fixed degrees of freedom; returns ‖r‖₂.
pub fn residual(
    model: &MechModel,
    state: &MechState,
    u: &[f64],
    f_ext: &[f64],
    r: &mut [f64],
) -> f64 {
    internal_forces(model, state, u, r);
    for (ri, fe) in r.iter_mut().zip(f_ext) {
        *ri = fe - *ri;
    }
    for &d in &model.fixed {
        r[d] = 0.0;
    }
    r.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// Total potential energy Π(u) = Σ_e A (σ0 : ε + ½ εᵀ D ε) + Σ_springs E_s − f_ext · u, J/m
/// (valid where every spring is in a conservative regime; used by the force check).
pub fn potential_energy(model: &MechModel, state: &MechState, u: &[f64], f_ext: &[f64]) -> f64 {
    let mut e = 0.0;
    for t in 0..model.mesh.triangles.len() {
        let s0 = &model.tri_stress[t];
        let eps = model.element_strain(u, t);
        let d = &model.materials[model.tri_material[t] as usize];
        let mut q = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                q += eps[i] * d[i][j] * eps[j];
            }
        }
        e += model.tri_area[t] * (s0.xx * eps[0] + s0.yy * eps[1] + s0.xy * eps[2] + 0.5 * q);
    }
    for s in 0..model.springs.len() {
        let (g, sh) = spring_kinematics(model, state, u, s);
        e += spring_energy(model, state, s, g, sh);
    }
    e - u.iter().zip(f_ext).map(|(a, b)| a * b).sum::<f64>()
}

/// What both solvers start from.
pub(crate) struct SolveStart {
    /// External nodal forces, N/m.
    pub f_ext: Vec<f64>,
    /// ‖r(u = 0)‖: the unbalanced applied load (at least the smallest positive f64).
    pub reference: f64,
    /// The ‖r‖ to reach, see [`target_residual`].
    pub target: f64,
    /// ‖f_ext‖ (at least the smallest positive f64).
    pub load_norm: f64,
    /// ‖f_ext‖.
    f_ext_norm: f64,
}

impl SolveStart {
    pub(crate) fn new(model: &MechModel, state: &MechState, loads: &Loads, tol: f64) -> Self {
        Self::from_rest(model, loads, tol, &rest_forces(model, state))
    }

    /// [`Self::new`] with the state's f_int(0) given ([`rest_forces`]).
    pub(crate) fn from_rest(model: &MechModel, loads: &Loads, tol: f64, rest: &[f64]) -> Self {
        let f_ext = external_forces(model, loads);
        let mut r: Vec<f64> = f_ext.iter().zip(rest).map(|(fe, f0)| fe - f0).collect();
        for &d in &model.fixed {
            r[d] = 0.0;
        }
        let reference = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        let f_ext_norm = norm2(&f_ext);
        Self {
            f_ext,
            reference: reference.max(f64::MIN_POSITIVE),
            target: target_from_norms(reference, f_ext_norm, tol),
            load_norm: f_ext_norm.max(f64::MIN_POSITIVE),
            f_ext_norm,
        }
    }

    /// [`target_residual`] of this start's reference and loads at the tolerance `tol`,
    /// with ‖f_ext‖ taken from the start instead of summed again.
    pub(crate) fn aim(&self, tol: f64) -> f64 {
        target_from_norms(self.reference, self.f_ext_norm, tol)
    }

    /// The report of a converged solve with final residual norm `rn`.
    pub(crate) fn report(&self, iterations: usize, rn: f64, factorizations: usize) -> SolveReport {
        SolveReport {
            iterations,
            relative_residual: rn / self.reference,
            residual_over_load: rn / self.load_norm,
            factorizations,
        }
    }
}

/// The out-of-balance force a solve must reach: `tol · ‖r(u = 0)‖`, but never below the
/// round-off of the far-field forces (1e-12 · ‖f_ext‖), which a pre-stressed
/// equilibrium with nothing applied already sits at.
pub fn target_residual(reference: f64, f_ext: &[f64], tol: f64) -> f64 {
    target_from_norms(reference, norm2(f_ext), tol)
}

/// [`target_residual`] with ‖f_ext‖ already summed.
fn target_from_norms(reference: f64, f_ext_norm: f64, tol: f64) -> f64 {
    (tol * reference).max(1e-12 * f_ext_norm)
}

/// Euclidean norm.
pub fn norm2(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Outcome of one quasi-static solve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SolveReport {
    pub iterations: usize,
    /// Final ‖r‖ / ‖r(u = 0)‖ (1 when nothing was applied beyond the far field).
    pub relative_residual: f64,
    /// Final ‖r‖ / ‖f_ext‖: the out-of-balance force relative to all external forces.
    pub residual_over_load: f64,
    /// Sparse factorisations made (implicit solver).
    pub factorizations: usize,
}

/// Why a solve stopped without an equilibrium. The state keeps the last iterate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MechError {
    #[error(
        "{solver} did not converge in {iterations} iterations (relative residual {residual:.3e})"
    )]
    NotConverged {
        solver: SolverKind,
        iterations: usize,
        residual: f64,
    },
    #[error("the stiffness could not be factorised: {0}")]
    Factorization(String),
    #[error("non-finite displacement at degree of freedom {dof} (node {node}) after {iterations} iterations")]
    NonFinite {
        dof: usize,
        node: usize,
        iterations: usize,
    },
}

/// The quasi-static solver chosen in the scenario's `[solver]`.
pub enum Solver {
    Implicit(Box<implicit::ImplicitSolver>),
    DynamicRelaxation(dynamic_relaxation::DynamicRelaxation),
}

impl Solver {
    pub fn new(kind: SolverKind) -> Self {
        match kind {
            SolverKind::Implicit => Solver::Implicit(Box::default()),
            SolverKind::DynamicRelaxation => {
                Solver::DynamicRelaxation(dynamic_relaxation::DynamicRelaxation::default())
            }
        }
    }

    /// The implicit solver, when it is the one in use (it can supply the tangent
    /// compliance the coupling's Newton iteration needs).
    /// Sparse factorisations so far (0 for dynamic relaxation).
    pub fn factorizations(&self) -> usize {
        self.implicit().map_or(0, |s| s.total_factorizations)
    }

    pub fn implicit(&self) -> Option<&implicit::ImplicitSolver> {
        match self {
            Solver::Implicit(s) => Some(s),
            Solver::DynamicRelaxation(_) => None,
        }
    }

    /// The implicit solver, mutable.
    pub fn implicit_mut(&mut self) -> Option<&mut implicit::ImplicitSolver> {
        match self {
            Solver::Implicit(s) => Some(s),
            Solver::DynamicRelaxation(_) => None,
        }
    }

    pub fn kind(&self) -> SolverKind {
        match self {
            Solver::Implicit(_) => SolverKind::Implicit,
            Solver::DynamicRelaxation(_) => SolverKind::DynamicRelaxation,
        }
    }

    /// Brings `state.u` to equilibrium under the far field and `loads`, springs in their
    /// current bonded/broken state.
    pub fn solve(
        &mut self,
        model: &MechModel,
        state: &mut MechState,
        loads: &Loads,
    ) -> Result<SolveReport, MechError> {
        match self {
            Solver::Implicit(s) => s.solve(model, state, loads),
            Solver::DynamicRelaxation(s) => s.solve(model, state, loads),
        }
    }

    /// [`Self::solve`] for loads near the last solve's (other face pressures on broken
    /// interfaces): the implicit solver's anchored path
    /// ([`implicit::ImplicitSolver::solve_near`]), no back-substitution until u is
    /// rebuilt; dynamic relaxation solves afresh.
    pub fn solve_near(
        &mut self,
        model: &MechModel,
        state: &mut MechState,
        loads: &Loads,
    ) -> Result<SolveReport, MechError> {
        match self {
            Solver::Implicit(s) => s.solve_near(model, state, loads),
            Solver::DynamicRelaxation(s) => s.solve(model, state, loads),
        }
    }
}

/// An interface whose spring force exceeds its strength.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Overstress {
    pub interface: usize,
    pub mode: FailureMode,
    /// Force over threshold (> 1 means failure).
    pub ratio: f64,
}

/// Traction on interface `k` from the mean stress of its two triangles,
/// T = ½ (σ_a + σ_b) · n, as (normal T_n tension positive, shear T_s along t), Pa.
pub fn interface_traction(model: &MechModel, u: &[f64], k: usize) -> (f64, f64) {
    let itf = &model.mesh.interfaces[k];
    let sa = model.element_stress(u, itf.triangles[0] as usize);
    let sb = model.element_stress(u, itf.triangles[1] as usize);
    let mean = Stress {
        xx: 0.5 * (sa.xx + sb.xx),
        yy: 0.5 * (sa.yy + sb.yy),
        xy: 0.5 * (sa.xy + sb.xy),
    };
    let n = itf.normal;
    let tr = mean.traction(n);
    (tr[0] * n[0] + tr[1] * n[1], -tr[0] * n[1] + tr[1] * n[0])
}

/// Bonded interfaces over their strength at the current displacement, most overstressed
/// first.
///
/// The criterion is eq. 2.28–2.29 written in tractions: tensile when T_n > T0, shear when
/// |T_s| > S0 + tan φ · max(−T_n, 0). The traction is taken from the mean stress of the two
/// triangles, not from the two spring forces: around a mesh vertex the nodal springs form
/// a statically indeterminate ring, and on a random mesh their forces scatter by ±16 %
/// (10th–90th percentile; extremes −56 %/+55 %) about the continuum traction under a
/// uniform stress, whatever the penalty, so a spring-force criterion fails a uniformly
/// loaded specimen at 0.73 T0. The element-stress traction is within 0.4 % (measured on
/// the `tensile_strength` specimen).
pub fn check_failure(model: &MechModel, state: &MechState) -> Vec<Overstress> {
    check_failure_with_fluid(model, state, |_| 0.0)
}

/// [`check_failure`] in effective stress: the normal traction is T_n + p, where p =
/// `fluid(v)` is the largest fluid pressure at the interface's two vertices (the pore
/// pressure in intact rock, the fracture pressure where a vertex is on the fluid
/// network). With the total traction the far-field compression enters the crack-tip
/// criterion and the apparent toughness grows as (σ + T0)√h; in effective stress the
/// bond ahead of a fluid-filled tip sees only the singular part, T0 √h, and a dry tip
/// (fluid lag) is held by the full closure stress, so the tip follows the fluid.
///
/// The shear criterion of an intact matrix interface takes the smaller of the two
/// pressures: fluid at one end wedges the bond open but has not entered the tight rock,
/// whose frictional resistance still carries the closure stress. With the larger one,
/// every bond fanning out of a wet tip lost its friction, and the validation case grew a
/// shear branch at ±60° from nearly every tip position (26 of 61 m broken in shear at
/// 19.95 s; with this rule none in the 7.7 s it ran). Natural fractures and bedding
/// planes take the larger pressure in both criteria: the fluid enters their planes.
pub fn check_failure_with_fluid(
    model: &MechModel,
    state: &MechState,
    fluid: impl Fn(u32) -> f64,
) -> Vec<Overstress> {
    let mut out = Vec::new();
    for k in 0..model.mesh.interfaces.len() {
        if state.failures[k].is_some() || state.springs[2 * k].cohesive.is_some() {
            continue;
        }
        let st = &model.strengths[k];
        let [va, vb] = model.mesh.interfaces[k].vertices;
        let (tn, ts) = interface_traction(model, &state.u, k);
        let (pa, pb) = (fluid(va), fluid(vb));
        // Intact rock: the fracture fluid at one end pulls the bond apart, but it has not
        // entered the rock, so the frictional resistance sees the pressure both ends share.
        // A natural fracture or bedding plane takes the fluid in along its plane.
        let p_shear = match model.mesh.interfaces[k].tag {
            crate::mesh::InterfaceTag::Matrix => pa.min(pb),
            _ => pa.max(pb),
        };
        let tens = (tn + pa.max(pb)) / st.tensile_strength;
        let shear = ts.abs()
            / (st.cohesion + st.friction_angle_deg.to_radians().tan() * (-(tn + p_shear)).max(0.0));
        let worst = [(FailureMode::Tensile, tens), (FailureMode::Shear, shear)]
            .into_iter()
            .filter(|(_, r)| *r > 1.0)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((mode, ratio)) = worst {
            out.push(Overstress {
                interface: k,
                mode,
                ratio,
            });
        }
    }
    out.sort_by(|a, b| {
        b.ratio
            .total_cmp(&a.ratio)
            .then(a.interface.cmp(&b.interface))
    });
    // No fragment is cut loose: a break that would leave a group of at most
    // `FRAGMENT_LIMIT` triangles joined to the rest by no intact bond is not made (nor are
    // lower-ranked breaks that would, after the higher-ranked ones). A fragment floating
    // in the fracture has no stiffness to place it: its rigid motion opens one face as it
    // shuts another at no cost, and the coupled iteration cannot converge at any time
    // step (the containment section with seed 8 stopped so at 12.6 s on one triangle,
    // then at 15.1 s on three).
    let mut cut: std::collections::BTreeSet<u32> = std::collections::BTreeSet::new();
    let bonded = |k: u32, cut: &std::collections::BTreeSet<u32>| {
        state.failures[k as usize].is_none() && !cut.contains(&k)
    };
    // Whether the triangles bonded to `t` form a group of at most FRAGMENT_LIMIT.
    let small_group = |t: u32, cut: &std::collections::BTreeSet<u32>| {
        let mut seen = vec![t];
        let mut stack = vec![t];
        while let Some(x) = stack.pop() {
            // Neighbours through the springs at the triangle's three nodes (each
            // interface is met twice, once per vertex).
            for node in 3 * x as usize..3 * x as usize + 3 {
                for &(sp, _) in &model.node_springs[node] {
                    if sp == model::NO_SPRING {
                        continue;
                    }
                    let spring = &model.springs[sp as usize];
                    let k = spring.interface;
                    let y = spring.nodes[usize::from(spring.nodes[0] as usize == node)] / 3;
                    if !bonded(k, cut) || seen.contains(&y) {
                        continue;
                    }
                    if seen.len() == FRAGMENT_LIMIT {
                        return false;
                    }
                    seen.push(y);
                    stack.push(y);
                }
            }
        }
        true
    };
    out.retain(|o| {
        let k = o.interface as u32;
        cut.insert(k);
        let [a, b] = model.mesh.interfaces[o.interface].triangles;
        if small_group(a, &cut) || small_group(b, &cut) {
            cut.remove(&k);
            return false;
        }
        true
    });
    out
}

/// The largest group of triangles a break may not cut loose from the rest of the mesh.
pub const FRAGMENT_LIMIT: usize = 16;

/// Commits an accepted equilibrium at `time`: records the frictional slip of sliding
/// springs and the largest opening of cohesive zones; interfaces whose two cohesive
/// springs are fully softened break (tensile). Returns the interfaces that broke.
pub fn commit(model: &MechModel, state: &mut MechState, time: f64) -> Vec<usize> {
    let mut lags = std::collections::BTreeMap::new();
    for s in 0..model.springs.len() {
        let (g, sh) = spring_kinematics(model, state, &state.u, s);
        let (_, fs, regime) = spring_law(model, state, s, g, sh);
        match regime {
            // The slip that leaves the spring's own law at the same force: committing is
            // bookkeeping and must not move the equilibrium it records. A lagged spring's
            // force is kept as far as the live law allows: at most the live limit, which
            // sheds the overstress the lag left.
            Regime::Slip => {
                let limit = live_friction_limit(model, s, g);
                let a = friction_trial_for(fs.abs(), limit, model.settings.friction_smoothing);
                state.springs[s].slip = sh - a.copysign(fs) / model.springs[s].ks;
                if state.lagged_limit.contains_key(&s) {
                    lags.insert(s, limit);
                }
            }
            Regime::Softening => {
                if let Some(cz) = state.springs[s].cohesive.as_mut() {
                    cz.max_opening = g.min(cz.critical_opening);
                }
            }
            _ => {}
        }
    }
    // A lagged limit follows the committed normal force while its spring slides, and ends
    // once it sticks or opens.
    state.lagged_limit = lags;
    let mut broke = Vec::new();
    for k in 0..model.mesh.interfaces.len() {
        let done = |s: usize| {
            state.springs[s]
                .cohesive
                .as_deref()
                .is_some_and(|cz| cz.max_opening >= cz.critical_opening)
        };
        if done(2 * k) && done(2 * k + 1) {
            state.break_interface(
                model,
                k,
                Failure {
                    mode: FailureMode::Tensile,
                    time,
                },
            );
            broke.push(k);
        }
    }
    broke
}

/// Applies a failure found by [`check_failure`]: with a fracture energy `gc` (J/m²) a
/// tensile onset opens a cohesive zone; otherwise the interface breaks.
pub fn apply_failure(
    model: &MechModel,
    state: &mut MechState,
    over: &Overstress,
    gc: Option<f64>,
    time: f64,
) {
    match (over.mode, gc) {
        (FailureMode::Tensile, Some(gc)) => state.start_softening(model, over.interface, gc, time),
        (mode, _) => state.break_interface(model, over.interface, Failure { mode, time }),
    }
}

/// A small isotropic model for unit tests: a `width` × `height` rectangle meshed at 1 m,
/// E = 20 GPa, ν = 0.2, matrix T0 = 1 MPa, S0 = 5 MPa, 30°, under the compressive far
/// field (σx, σy).
#[cfg(test)]
pub(crate) fn test_model(width: f64, height: f64, seed: u64, sx: f64, sy: f64) -> MechModel {
    let mesh =
        crate::mesh::Mesh::build(&crate::mesh::MeshSpec::rectangle(width, height, 1.0, seed))
            .unwrap();
    let rock = Rock {
        elasticity: crate::material::Elasticity::isotropic(20e9, 0.2),
        density: 2600.0,
        matrix: InterfaceStrength::new(1e6, 5e6, 30.0),
        natural_fractures: vec![],
        bedding_planes: vec![],
        fracture_energy: None,
    };
    MechModel::new(
        mesh,
        rock,
        Stress::from_compressive(sx, sy, 0.0),
        MechanicsSettings::default(),
    )
}

#[cfg(test)]
mod tests;
