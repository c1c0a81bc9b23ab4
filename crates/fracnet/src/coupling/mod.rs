//! Coupled hydraulic fracturing: fluid pressure in the fracture network ↔ rock
//! deformation, then failure checks between equilibria.
//!
//! One time step [t, t + Δt] on a fixed network (the broken interfaces connected to the
//! injection points):
//!
//! ```text
//!   R_i(p) = Δt Σ_e K_e(w) p |_i + Σ_e (h_e/2)(w_e,i − w⁰_e,i) + Σ_e V_L,e/2 − Q_i Δt = 0
//!   w = W(p):  the mechanical equilibrium with p on the faces of the network's elements
//! ```
//!
//! Two schemes solve it:
//! - **Newton** (default, implicit mechanics): the Jacobian is
//!   J = Δt K(w) + (∂R/∂w) C, where C = ∂W/∂p is the compliance of the fracture
//!   widths to the nodal pressures, one back-substitution per flow node with the
//!   mechanics' sparse factor. It converges in a few iterations whatever the rock's
//!   stiffness, where relaxed Picard needs an ε that shrinks as the fracture grows.
//! - **Picard** (the seed's scheme, eq. 2.62–2.63, with Anderson acceleration): the
//!   flow is solved for p at fixed w with a diagonal storage estimate, the mechanics for
//!   w at fixed p, and the pressure is relaxed. Used with dynamic relaxation (no factor).
//!
//! Both stop when the relative pressure change is below `tolerance` and the node
//! balances hold to `balance_tolerance` of the step's injected volume, so that the
//! volume balance (injected = stored + leaked) holds to that level at every step.
//!
//! Failure (`advance`): after the step converges, bonded interfaces are checked and the
//! most overstressed ones break (at most `max_breaks_per_step`); the network takes the
//! new broken edges that touch it at the next step. A step that does not converge is
//! redone with half the Δt (down to `min_dt`); the next Δt is halved when more
//! interfaces were overstressed than could break, and grows by 1.5 after a quiet step.
//! With the cohesive law, a converged step whose zones opened past their committed
//! damage is solved again from its start with the damage raised (`raise_damage`).

use crate::flow::leakoff::{leaked_volume, Leakoff};
use crate::flow::lubrication::{stored_volume, LubricationStep};
use crate::flow::network::FlowNetwork;
use crate::mechanics::implicit::{Border, Correction};
use crate::mechanics::{
    apply_failure, check_failure_with_fluid, commit, face_shares, lag_friction_limit,
    live_friction_limit, natural_friction, shear_offset, spring_kinematics, Friction, Loads,
    MechError, MechModel, MechState, Overstress, SolveReport, Solver, TangentStrategy,
};
use std::collections::BTreeMap;
use std::time::Instant;

mod holds;
mod monolithic;
mod picard;
mod pressure;

use holds::Cycling;
use picard::{Anderson, ANDERSON_DEPTH};
use pressure::{exact_step, hold_below_floor, newton_step, MAX_LAG_ROUNDS};

/// How the pressure/width fixed point of a step is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CouplingScheme {
    /// Newton on the fracture pressures with the mechanics' compliance (implicit
    /// mechanics only; falls back to Picard with dynamic relaxation).
    Newton,
    /// Relaxed Picard with Anderson acceleration (eq. 2.62–2.63).
    Picard,
}

/// How the Newton scheme solves a step with the sparse tangent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CoupledNewton {
    /// The pressure Newton around mechanical equilibria (each iterate's mechanics solved
    /// by a Newton of its own, the pressure correction as one bordered system), with the
    /// regime holds and retries of [`Simulation::advance`].
    Nested,
    /// One Newton in the displacements and pressures together, the contact and friction
    /// laws evaluated at every iterate, the mechanics re-equilibrated only at trial
    /// points where its imbalance dominates, a shorter Δt the only retry (`monolithic`;
    /// the default).
    #[default]
    Monolithic,
}

/// Numerical parameters of the coupling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CouplingSettings {
    pub scheme: CouplingScheme,
    /// Picard relaxation ε of the pressure update, (0, 0.5].
    pub relaxation: f64,
    /// Relative pressure change that ends the iteration.
    pub tolerance: f64,
    /// Σ_i |R_i| / (injected in the step) that ends the iteration.
    pub balance_tolerance: f64,
    /// Iterations allowed per step before the step is cut.
    pub max_iterations: usize,
    /// Interfaces allowed to break per step (more: the step is cut).
    pub max_breaks_per_step: usize,
    /// Shortest time step, s: below it the breaks are taken as they come.
    pub min_dt: f64,
    /// Longest time step, s.
    pub max_dt: f64,
    /// How Newton solves a step with the sparse tangent (the condensed one is always
    /// nested).
    pub coupled_newton: CoupledNewton,
    /// The nested Newton holds the regime of broken springs that cycle between its
    /// iterates (`Simulation::hold_cycling_friction`), and repeats a failed attempt with
    /// the holds of `Retry`. Off: every iterate takes each spring's own law, and a failed
    /// attempt is cut (the last resorts at the smallest Δt remain).
    pub regime_holds: bool,
    /// The monolithic Newton's line search judges a trial point against the largest merit
    /// of the last `merit_window` iterates it accepted (1: a monotone search; see
    /// `coupling/monolithic.rs`, `MERIT_WINDOW`).
    pub merit_window: usize,
}

impl Default for CouplingSettings {
    fn default() -> Self {
        Self {
            scheme: CouplingScheme::Newton,
            relaxation: 0.5,
            tolerance: 1e-6,
            balance_tolerance: 1e-8,
            max_iterations: 400,
            max_breaks_per_step: 4,
            min_dt: 1e-4,
            max_dt: 1.0,
            coupled_newton: CoupledNewton::Monolithic,
            regime_holds: true,
            merit_window: monolithic::MERIT_WINDOW,
        }
    }
}

/// ", largest at (x, y) m where p = … MPa" for a `NotConverged` message.
fn where_worst(worst: &Option<([f64; 2], f64)>) -> String {
    match worst {
        Some(([x, y], p)) => format!(
            "; largest at ({x:.2}, {y:.2}) m, where p = {:.3} MPa",
            p * 1e-6
        ),
        None => String::new(),
    }
}

/// The clause of a stop's message naming an interface whose friction regime the step
/// could not settle.
fn where_undecided(at: &Option<[f64; 2]>) -> String {
    match at {
        Some([x, y]) => format!(
            "; the spring of a closed interface at ({x:.2}, {y:.2}) m converged held sticking \
             and held sliding, and disagreed with its friction law both times"
        ),
        None => String::new(),
    }
}

/// Why a coupled step failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CouplingError {
    #[error("mechanics: {0}")]
    Mechanics(#[from] MechError),
    #[error("flow: {0}")]
    Flow(#[from] crate::flow::lubrication::FlowError),
    #[error("the coupled iteration did not converge in {iterations} iterations (relative pressure change {change:.3e}, balance residual {balance:.3e}{})", where_worst(worst))]
    NotConverged {
        iterations: usize,
        change: f64,
        balance: f64,
        /// Where the node balance was worst at the last iteration: the node's vertex
        /// (x, y), m, and its pressure, Pa.
        worst: Option<([f64; 2], f64)>,
    },
    #[error(
        "the time step fell below {min_dt:.3e} s without converging: {last}{}",
        where_undecided(undecided)
    )]
    StepTooSmall {
        min_dt: f64,
        last: Box<CouplingError>,
        /// Where (x, y), m, the last spring of the step sits that converged held
        /// sticking and held sliding and disagreed with its own friction law both times
        /// (`undecided` of the coupled state), if any.
        undecided: Option<[f64; 2]>,
    },
}

/// An injection point: geometric vertices sharing one pressure (the clusters of a well
/// pumped together) and the total rate into them.
#[derive(Debug, Clone, PartialEq)]
pub struct Source {
    pub vertices: Vec<u32>,
    /// Total rate per unit height, m²/s.
    pub rate: f64,
}

/// The fluid side of the model.
#[derive(Debug, Clone)]
pub struct HydraulicInput {
    pub sources: Vec<Source>,
    /// Fracturing-fluid viscosity, Pa·s.
    pub viscosity: f64,
    /// Pore pressure (initial pressure in new fracture elements), Pa.
    pub pore_pressure: f64,
    /// Leak-off law of each interface (empty: no leak-off anywhere).
    pub leakoff: Vec<Leakoff>,
    /// Minimum hydraulic width w_ini = √(12 k), m.
    pub min_width: f64,
    /// Aperture √(12 k) of each interface that lies on a permeable plane (a natural
    /// fracture or bedding plane), 0 elsewhere; empty: no such planes. While such an
    /// interface is intact and the network touches one of its vertices, fluid leaks from
    /// that node into the plane (`PlaneSink`).
    pub plane_apertures: Vec<f64>,
    /// tan ψ of each interface's dilation angle ψ (empty: no dilation anywhere). Once an
    /// interface is broken, the shear offset of its faces widens its hydraulic aperture
    /// by tan ψ |offset| ([`dilation_width`]).
    pub dilation: Vec<f64>,
}

/// Leak-off from a network node into an intact permeable plane (a natural fracture or
/// bedding plane not yet broken there) along one of its interfaces: eq. 2.2's q_lnf and
/// q_lbp.
///
/// The plane is a porous channel of aperture b = √(12 k) (eq. 2.8: the cubic law of an
/// aperture b carries what a layer of permeability k and thickness b carries) and the
/// plane's own k and φ. The node holds its pressure at the channel's mouth from the time τ
/// the network first touched it, so the fluid displaces the reservoir fluid along the
/// channel as it does normal to a fracture face (Dean et al., the combined coefficient C
/// of eq. 2.4–2.7): the flux into the channel is b C / √(t − τ) per unit height, and over
/// [t0, t1] the volume is 2 b C (√(t1 − τ) − √(t0 − τ)). Leak-off from the channel's own
/// faces into the matrix is left out (the plane's k exceeds the matrix's in every
/// dissertation case). Unlike a charge on some length of the plane, the sink does not
/// depend on the mesh. Once the interface breaks it joins the network, which wets it, and
/// its faces leak instead.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlaneSink {
    /// The intact interface on the plane.
    pub interface: u32,
    /// Its vertex on the network.
    pub vertex: u32,
}

/// Figures of one accepted step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StepReport {
    /// Length of the accepted step, s.
    pub dt: f64,
    /// Coupled iterations of the accepted attempt.
    pub iterations: usize,
    /// Coupled iterations of all attempts, the rejected ones included.
    pub total_iterations: usize,
    /// Mechanics iterations (all attempts).
    pub mechanics_iterations: usize,
    /// Attempts rejected (no convergence).
    pub cuts: usize,
    /// Why each rejected attempt failed, with its Δt.
    pub cut_reasons: Vec<(f64, String)>,
    /// Interfaces that broke (at most `max_breaks_per_step`).
    pub broken: usize,
    /// Interfaces that were over their strength.
    pub overstressed: usize,
    /// Suggested length of the next step, s.
    pub next_dt: f64,
    pub elements: usize,
    /// Times the step was solved again with the damage its cohesive zones reached
    /// (`Simulation::raise_damage`).
    pub damage_rounds: usize,
    /// Attempts repeated at the same Δt holding open the springs that cycled between open
    /// and in contact (`CONTACT_FLIPS_TO_HOLD`).
    pub open_retries: usize,
    /// Attempts repeated at the same Δt holding sliding the springs that slid in the
    /// rounded corner of their friction law within the contact band
    /// (`CORNER_ITERATIONS_TO_HOLD`).
    pub corner_retries: usize,
    /// Attempts repeated at the same Δt taking the full Newton steps that flipped a
    /// spring between open and in contact (`RELINEARISE_FLIPS`).
    pub relinearise_retries: usize,
    /// Springs whose friction limit the step lagged, having found no regime of their law
    /// in equilibrium (`mechanics::lag_friction_limit`).
    pub lagged_limits: usize,
    /// Times the step, failed down to the smallest Δt, was tried again from its first Δt
    /// with such springs' limits lagged.
    pub lag_retries: usize,
    /// Times the step, failed down to the smallest Δt after a Newton correction met a
    /// pocket, was tried again from its first Δt taking pockets toward the floor
    /// (`newton_step`).
    pub drain_retries: usize,
    /// Times the step, failed down to the smallest Δt after the mechanics itself failed
    /// to converge, was tried again from its first Δt with the mechanics relaxed
    /// (`ImplicitSolver::set_relaxation`).
    pub relax_retries: usize,
}

/// Wall time spent in each stage of the coupled steps so far, s.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct StageTimes {
    /// Mechanical equilibria (residuals, factorisations, Newton corrections).
    pub mechanics: f64,
    /// Compliance ∂w/∂p of the fracture widths (one tangent solve per flow node).
    pub compliance: f64,
    /// Flow residuals, Jacobians and their dense solves.
    pub flow: f64,
    /// Failure checks and network updates after accepted steps.
    pub failure: f64,
}

/// What every iteration of one attempt at a step works with.
struct StepFrame {
    /// The flow network of the step (fixed within it).
    net: FlowNetwork,
    /// Widths at the step's start, m.
    w_old: Vec<[f64; 2]>,
    /// Injection: (flow node, rate per unit height, m²/s).
    sources: Vec<(u32, f64)>,
    /// Nodes fed at a positive rate (never held at the floor).
    is_source: Vec<bool>,
    /// The pore pressure, below which no node pressure goes (Newton only), Pa.
    floor: f64,
    /// The volume the balance is judged against: the step's injection, or 1e-3 of the
    /// stored volume when larger, m².
    scale_v: f64,
    /// The node residual a stalled attempt may end with (`STALL_BALANCE`), m².
    stall_limit: f64,
    /// Step length, s.
    dt: f64,
    /// Newton (the floor holds) rather than Picard.
    newton: bool,
}

/// The flow of one iteration: widths, leak-off and the residual at its pressures.
struct FlowState {
    /// Widths at the element ends, m.
    w: Vec<[f64; 2]>,
    /// Leaked by each element over the step, m², and its slope in the element's mean
    /// pressure, m²/Pa.
    leaked: Vec<f64>,
    leak_slope: Vec<f64>,
    /// Leaked by each plane sink over the step, m², and per node with its slope.
    sink_leaked: Vec<f64>,
    node_leaked: Vec<f64>,
    node_slope: Vec<f64>,
    /// Node residuals R_i, m².
    r: Vec<f64>,
    /// Σ|R_i| (at a lag node only fluid to spare counts), m².
    rnorm: f64,
    /// Pore fluid drawn in at lag nodes, m².
    drawn: f64,
    /// rnorm / scale_v.
    balance: f64,
    /// Where the largest residual is, with its pressure.
    worst: Option<([f64; 2], f64)>,
}

impl FlowState {
    /// The lubrication step at these widths and leak-off.
    fn lubrication<'a>(&'a self, frame: &'a StepFrame, viscosity: f64) -> LubricationStep<'a> {
        LubricationStep {
            network: &frame.net,
            viscosity,
            dt: frame.dt,
            width: &self.w,
            width_old: &frame.w_old,
            leaked: &self.leaked,
            node_leaked: &self.node_leaked,
            sources: &frame.sources,
        }
    }
}

/// Result of one attempt at a step, before failure is applied.
struct Attempt {
    p: Vec<f64>,
    leaked: Vec<f64>,
    /// Leaked by each plane sink (`Simulation::sinks`) over the step, m² per unit height.
    sink_leaked: Vec<f64>,
    /// Pore fluid drawn into lag nodes over the step, m² per unit height.
    drawn: f64,
    iterations: usize,
    mechanics_iterations: usize,
}

/// What of a [`Simulation`] changes as it runs: enough, with the model and input it was
/// built from, to continue it exactly (`Simulation::save_state`, `Simulation::restore`).
/// The network, its plane sinks and the solver's factors follow from it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SimState {
    pub state: MechState,
    pub time: f64,
    pub pressure: BTreeMap<u32, f64>,
    pub opened_at: BTreeMap<u32, f64>,
    pub injected: f64,
    pub leaked: f64,
    pub joined: f64,
    pub leaked_by_interface: BTreeMap<u32, f64>,
    pub plane_leaked: f64,
    pub plane_leaked_by_interface: BTreeMap<u32, f64>,
    /// (interface, vertex, τ) of every plane sink seen.
    pub sink_opened_at: Vec<(u32, u32, f64)>,
    pub drawn: f64,
    pub times: StageTimes,
    /// The implicit solver's slot batches (`ImplicitSolver::slot_batches`) and its work
    /// counts (factorisations, back-substitutions, GMRES iterations); empty and zero with
    /// dynamic relaxation.
    #[serde(default)]
    pub slot_batches: Vec<Vec<usize>>,
    #[serde(default)]
    pub solver_counts: (usize, usize),
    #[serde(default)]
    pub krylov_iterations: usize,
    /// The implicit solver's anchor (`ImplicitSolver::anchor`); none in checkpoints of
    /// earlier versions.
    #[serde(default)]
    pub anchor: Option<crate::mechanics::implicit::Anchor>,
    /// Steps in a row that kept their Δt (`next_step_length`); none in checkpoints of
    /// earlier versions.
    #[serde(default)]
    pub kept_steps: usize,
}

/// Steps in a row kept at one Δt, with no cut and few breaks but more than
/// `EASY_ITERATIONS` coupled iterations, after which the next step is tried 1.5× longer.
/// An iteration count that does not fall as Δt does is not Δt's doing: measured on
/// section 4.4's 0.85 simultaneous case run to 35 s, cuts at 13.84 s left Δt near
/// 1.5e-6 s, where steps still took 9–13 iterations (a spring barely in contact at C2's
/// shut tip went stick → slip → stick in each), so Δt was kept and the run advanced
/// 0.03 s in 960 steps. A longer step that fails is cut back to this one.
pub const KEPT_STEPS_TO_GROW: usize = 10;

/// Coupled iterations within which a step counts as easy (the next one is longer).
pub const EASY_ITERATIONS: usize = 8;

/// The elongations a compliance probes: the normal one of each element end's spring
/// (2e + j), then the shear one of the ends whose width also follows their shear offset
/// (dilation); with each end's opening and dilation slope, and the rows of the sheared ends.
struct Probes {
    probes: Vec<(usize, usize)>,
    openings: Vec<(f64, f64)>,
    sheared: Vec<usize>,
}

/// What the step controller reads of an accepted step.
#[derive(Debug, Clone, Copy)]
pub struct StepOutcome {
    /// Length of the accepted step, s.
    pub dt: f64,
    /// Interfaces over their strength at its end.
    pub overstressed: usize,
    /// Attempts rejected before it.
    pub cuts: usize,
    /// Coupled iterations of the accepted attempt.
    pub iterations: usize,
}

/// The next step's length and the new count of steps kept in a row (`kept` before).
/// Shorter when more interfaces were over their strength than may break in one step
/// (the tip lags behind; a rejection would not help, since a cascade after the last
/// breaks does not shrink with Δt); longer when few were, nothing was cut and the
/// iteration was easy, or after `KEPT_STEPS_TO_GROW` steps kept in a row.
pub fn next_step_length(
    settings: &CouplingSettings,
    step: StepOutcome,
    kept: usize,
) -> (f64, usize) {
    let dt = step.dt;
    if step.overstressed > settings.max_breaks_per_step {
        return ((0.5 * dt).max(settings.min_dt), 0);
    }
    let calm = 2 * step.overstressed < settings.max_breaks_per_step && step.cuts == 0;
    if calm && (step.iterations <= EASY_ITERATIONS || kept + 1 >= KEPT_STEPS_TO_GROW) {
        return ((1.5 * dt).min(settings.max_dt), 0);
    }
    (dt, if calm { kept + 1 } else { 0 })
}

/// An attempt at a step that failed, as it happens (`Simulation::on_failed_attempt`):
/// the step's start, the attempt's Δt, why it failed and what is tried next.
#[derive(Debug, Clone, PartialEq)]
pub struct FailedAttempt {
    /// Start of the step, s.
    pub start: f64,
    /// Length of the failed attempt, s.
    pub dt: f64,
    /// Why it failed.
    pub reason: String,
    /// What comes next: the remedy, the halved Δt, or the stop.
    pub next: String,
}

/// What `Simulation::on_failed_attempt` calls.
pub type AttemptListener = Box<dyn FnMut(&FailedAttempt) + Send>;

/// The coupled simulation state.
pub struct Simulation {
    pub model: MechModel,
    pub input: HydraulicInput,
    pub settings: CouplingSettings,
    pub state: MechState,
    pub solver: Solver,
    /// Simulated time, s.
    pub time: f64,
    /// Fluid pressure at each flow vertex, Pa.
    pub pressure: BTreeMap<u32, f64>,
    /// Time each interface joined the network (leak-off clock τ).
    pub opened_at: BTreeMap<u32, f64>,
    pub network: FlowNetwork,
    /// Volumes per unit height, m².
    pub injected: f64,
    pub leaked: f64,
    /// Volume the elements held when they joined the network (their floor width w_ini,
    /// or the opening they had when they broke), m² per unit height: counted as initial
    /// content of the network, not as injected fluid.
    pub joined: f64,
    /// Volume leaked through the faces of each interface so far, m² per unit height.
    pub leaked_by_interface: BTreeMap<u32, f64>,
    /// Of `leaked`, the volume that went into intact permeable planes, m² per unit height.
    pub plane_leaked: f64,
    /// The same by the plane's interface.
    pub plane_leaked_by_interface: BTreeMap<u32, f64>,
    /// Where the network touches intact permeable planes now.
    pub sinks: Vec<PlaneSink>,
    /// When each sink (interface, vertex) first appeared: its leak-off clock τ.
    pub sink_opened_at: BTreeMap<(u32, u32), f64>,
    /// Interfaces with a plane aperture (`HydraulicInput::plane_apertures`).
    planes: Vec<u32>,
    /// Pore fluid drawn from the formation into the fluid lag (nodes held at the pore
    /// pressure), m² per unit height.
    pub drawn: f64,
    /// Wall time by stage.
    pub times: StageTimes,
    /// How this attempt repeats a failed one at the same Δt ([`Retry`]).
    retry: Retry,
    /// The last attempt saw a spring cycle between open and in contact, or between stick
    /// and slip within the contact band (`hold_cycling_friction`).
    contact_cycled: bool,
    /// The last attempt saw a spring slide in the rounded corner of its friction law
    /// within the contact band (`hold_cycling_friction`).
    corner_seen: bool,
    /// The last spring of this step that converged held in each friction regime and
    /// disagreed with its own law both times (`iterate`): named in the stop's message.
    undecided: Option<usize>,
    /// Every spring of this step that converged held in each friction regime and
    /// disagreed with its own law both times (`iterate`).
    undecided_springs: std::collections::BTreeSet<usize>,
    /// At the last Newton iterate a broken spring not held went open <-> in contact
    /// (set by `hold_cycling_friction`).
    flipped_now: bool,
    /// An attempt at this Δt (damage rounds included) saw such a flip.
    flip_seen: bool,
    /// A Newton correction of this step met a pocket (`newton_step`).
    pocket_seen: bool,
    /// This step's attempts take pockets toward the floor (`advance`'s last resort).
    drain_pockets: bool,
    /// An attempt of this step failed in the mechanics solve.
    mechanics_failed: bool,
    /// The broken springs sticking at the start of the step (`hold_cycling_friction`).
    start_sticking: std::collections::BTreeSet<usize>,
    /// Steps in a row that kept their Δt (`next_step_length`).
    kept_steps: usize,
    /// Told of every failed attempt as it happens (progress on long steps: a step that
    /// climbs its retries can take minutes before its report).
    pub on_failed_attempt: Option<AttemptListener>,
}

impl Simulation {
    pub fn new(
        model: MechModel,
        state: MechState,
        solver: Solver,
        input: HydraulicInput,
        settings: CouplingSettings,
    ) -> Self {
        let mut sim = Self {
            model,
            input,
            settings,
            state,
            solver,
            time: 0.0,
            pressure: BTreeMap::new(),
            opened_at: BTreeMap::new(),
            network: FlowNetwork::default(),
            injected: 0.0,
            leaked: 0.0,
            joined: 0.0,
            leaked_by_interface: BTreeMap::new(),
            plane_leaked: 0.0,
            plane_leaked_by_interface: BTreeMap::new(),
            sinks: Vec::new(),
            sink_opened_at: BTreeMap::new(),
            planes: Vec::new(),
            drawn: 0.0,
            times: StageTimes::default(),
            retry: Retry::None,
            contact_cycled: false,
            corner_seen: false,
            undecided: None,
            undecided_springs: std::collections::BTreeSet::new(),
            flipped_now: false,
            flip_seen: false,
            pocket_seen: false,
            drain_pockets: false,
            mechanics_failed: false,
            start_sticking: std::collections::BTreeSet::new(),
            kept_steps: 0,
            on_failed_attempt: None,
        };
        sim.planes = (0..sim.input.plane_apertures.len() as u32)
            .filter(|&k| sim.input.plane_apertures[k as usize] > 0.0)
            .collect();
        sim.refresh_network();
        sim
    }

    /// The state that changes as the simulation runs.
    pub fn save_state(&self) -> SimState {
        SimState {
            state: self.state.clone(),
            time: self.time,
            pressure: self.pressure.clone(),
            opened_at: self.opened_at.clone(),
            injected: self.injected,
            leaked: self.leaked,
            joined: self.joined,
            leaked_by_interface: self.leaked_by_interface.clone(),
            plane_leaked: self.plane_leaked,
            plane_leaked_by_interface: self.plane_leaked_by_interface.clone(),
            sink_opened_at: self
                .sink_opened_at
                .iter()
                .map(|(&(k, v), &t)| (k, v, t))
                .collect(),
            drawn: self.drawn,
            times: self.times,
            slot_batches: self
                .solver
                .implicit()
                .map(|i| i.slot_batches().to_vec())
                .unwrap_or_default(),
            solver_counts: self
                .solver
                .implicit()
                .map_or((0, 0), |i| (i.total_factorizations, i.total_solves)),
            krylov_iterations: self
                .solver
                .implicit()
                .map_or(0, |i| i.total_krylov_iterations),
            anchor: self.solver.implicit().and_then(|i| i.anchor()),
            kept_steps: self.kept_steps,
        }
    }

    /// Continues from `saved` (taken from a simulation of the same model and input) with
    /// the injection `sources` of its phase: the network and its sinks are rebuilt from
    /// the mechanical state, the solver starts afresh from it.
    pub fn restore(&mut self, saved: SimState, sources: Vec<Source>) -> Result<(), MechError> {
        self.solver = Solver::new(self.solver.kind());
        self.state = saved.state;
        if let Some(i) = self.solver.implicit_mut() {
            i.replay_slots(&self.model, &self.state, &saved.slot_batches)?;
            (i.total_factorizations, i.total_solves) = saved.solver_counts;
            i.total_krylov_iterations = saved.krylov_iterations;
            i.set_anchor(saved.anchor);
        }
        self.time = saved.time;
        self.pressure = saved.pressure;
        self.opened_at = saved.opened_at;
        self.injected = saved.injected;
        self.leaked = saved.leaked;
        self.leaked_by_interface = saved.leaked_by_interface;
        self.plane_leaked = saved.plane_leaked;
        self.plane_leaked_by_interface = saved.plane_leaked_by_interface;
        self.sink_opened_at = saved
            .sink_opened_at
            .into_iter()
            .map(|(k, v, t)| ((k, v), t))
            .collect();
        self.drawn = saved.drawn;
        self.times = saved.times;
        self.kept_steps = saved.kept_steps;
        self.input.sources = sources;
        self.network = FlowNetwork::default();
        self.refresh_network();
        // refresh_network counts what the network holds as joined; the saved figure
        // already does.
        self.joined = saved.joined;
        Ok(())
    }

    /// Replaces the injection sources (a new pumping phase) and rebuilds the network.
    pub fn set_sources(&mut self, sources: Vec<Source>) {
        self.input.sources = sources;
        self.refresh_network();
    }

    /// Whether interface k carries fluid: broken, or softening in a cohesive zone (the
    /// fluid fills the process zone).
    fn is_open(&self, k: usize) -> bool {
        self.state.failures[k].is_some() || self.state.springs[2 * k].cohesive.is_some()
    }

    fn refresh_network(&mut self) {
        let sources: Vec<Vec<u32>> = self
            .input
            .sources
            .iter()
            .map(|s| s.vertices.clone())
            .collect();
        let before = self.stored();
        let net = FlowNetwork::connected(&self.model.mesh, |k| self.is_open(k), &sources);
        self.network = net;
        self.joined += self.stored() - before;
        // New nodes start at the pore pressure.
        for &v in &self.network.vertices {
            self.pressure.entry(v).or_insert(self.input.pore_pressure);
        }
        for e in &self.network.elements {
            self.opened_at.entry(e.interface).or_insert(self.time);
        }
        let net = &self.network;
        let sinks: Vec<PlaneSink> = self
            .planes
            .iter()
            .filter(|&&k| !self.is_open(k as usize))
            .flat_map(|&k| {
                self.model.mesh.interfaces[k as usize]
                    .vertices
                    .into_iter()
                    .filter(|v| net.node_of_vertex.contains_key(v))
                    .map(move |vertex| PlaneSink {
                        interface: k,
                        vertex,
                    })
            })
            .collect();
        for s in &sinks {
            self.sink_opened_at
                .entry((s.interface, s.vertex))
                .or_insert(self.time);
        }
        self.sinks = sinks;
    }

    /// Elongations (g, s) of spring `s` now: from the implicit solver's pending solution
    /// while one is pending (the state's u is then out of date), else from u.
    fn gap(&self, s: usize) -> (f64, f64) {
        self.solver
            .implicit()
            .and_then(|i| i.pending_kinematics(s))
            .unwrap_or_else(|| spring_kinematics(&self.model, &self.state, &self.state.u, s))
    }

    /// The aperture dilation adds to spring `s` at shear elongation `sh`, m, and its
    /// derivative with respect to `sh` (both 0 without dilation).
    fn dilation(&self, s: usize, sh: f64) -> (f64, f64) {
        let tan_psi = self.input.dilation.get(s / 2).copied().unwrap_or(0.0);
        if tan_psi <= 0.0 {
            return (0.0, 0.0);
        }
        shear_offset(&self.state, s, sh).map_or((0.0, 0.0), |x| {
            dilation_width(tan_psi, x, self.input.min_width)
        })
    }

    /// The opening of spring `s` that the fluid sees, m: its normal elongation g plus the
    /// dilation of its faces' shear offset; and the derivative of the dilation with
    /// respect to the shear elongation (0 without dilation).
    fn opening(&self, s: usize) -> (f64, f64) {
        let (g, sh) = self.gap(s);
        let (d, dd) = self.dilation(s, sh);
        (g + d, dd)
    }

    /// Aperture added by dilation at each end [P, Q] of each network element, m.
    pub fn dilation_widths(&self) -> Vec<[f64; 2]> {
        self.network
            .elements
            .iter()
            .map(|e| {
                let k = e.interface as usize;
                [2 * k, 2 * k + 1].map(|s| self.dilation(s, self.gap(s).1).0)
            })
            .collect()
    }

    /// Widths [P, Q] of each network element at the current displacement, m.
    pub fn widths(&self) -> Vec<[f64; 2]> {
        self.network
            .elements
            .iter()
            .map(|e| {
                let k = e.interface as usize;
                [2 * k, 2 * k + 1]
                    .map(|s| hydraulic_width(self.opening(s).0, self.input.min_width).0)
            })
            .collect()
    }

    /// Stored volume per unit height, m².
    pub fn stored(&self) -> f64 {
        stored_volume(&self.network, &self.widths())
    }

    /// Pumped fluid held in the network, m² per unit height: the stored volume less the
    /// initial content of joined elements and the pore fluid drawn into the lag.
    pub fn stored_pumped(&self) -> f64 {
        self.stored() - self.joined - self.drawn
    }

    /// Fluid not accounted for, m² per unit height: injected + joined + drawn − stored −
    /// leaked (signed; a step that holds its balance leaves it almost unchanged).
    pub fn unaccounted(&self) -> f64 {
        self.injected + self.joined + self.drawn - self.stored() - self.leaked
    }

    /// |injected + joined + drawn − stored − leaked| / injected.
    pub fn balance_error(&self) -> f64 {
        self.unaccounted().abs() / self.injected.max(f64::MIN_POSITIVE)
    }

    /// Vertices where the fracture fluid enters the failure criterion: the tips of the
    /// wet network — vertices with exactly one wet element (open above twice the floor
    /// width at one end at least) — and sources not yet inside a wet element's body.
    ///
    /// Only tips: an intact interface that touches the fracture at a vertex along its
    /// body would otherwise be judged with the fracture pressure in it, while the rock
    /// beside a pressurised crack carries a total normal stress ≈ −p on planes parallel
    /// to it, so its effective stress sits at ≈ 0 ± the discretisation error and it
    /// breaks at any small T0 (measured: a pumped 8 m flaw grew 13 m of parallel strands
    /// 0.2 m beside itself and none at its tips). Shut elements pass no pressure on: the
    /// tip would run ahead of the fluid through broken but shut elements (M-vertex case
    /// at h = 0.25 m: 3–4 shut elements ahead before, one after).
    fn wet_vertices(&self) -> std::collections::BTreeSet<u32> {
        let mut degree: BTreeMap<u32, usize> = BTreeMap::new();
        for e in &self.network.elements {
            let k = e.interface as usize;
            let open = [2 * k, 2 * k + 1].iter().any(|&s| {
                spring_kinematics(&self.model, &self.state, &self.state.u, s).0
                    > 2.0 * self.input.min_width
            });
            if open {
                for v in self.model.mesh.interfaces[k].vertices {
                    *degree.entry(v).or_insert(0) += 1;
                }
            }
        }
        let mut wet: std::collections::BTreeSet<u32> = degree
            .iter()
            .filter(|(_, &d)| d == 1)
            .map(|(&v, _)| v)
            .collect();
        for src in &self.input.sources {
            wet.extend(
                src.vertices
                    .iter()
                    .copied()
                    .filter(|v| degree.get(v).copied().unwrap_or(0) <= 1),
            );
        }
        wet
    }

    /// Pressure scale of the model: the largest far-field stress component or pore
    /// pressure, at least 0.1 MPa.
    fn pressure_scale(&self) -> f64 {
        let s = &self.model.initial_stress;
        [s.xx, s.yy, s.xy, self.input.pore_pressure]
            .iter()
            .fold(1e5f64, |m, v| m.max(v.abs()))
    }

    /// Fluid pressure at geometric vertex `v`, Pa: that of its flow node (every vertex of a
    /// source group shares the group's node), `None` off the network.
    pub fn vertex_pressure(&self, v: u32) -> Option<f64> {
        let node = *self.network.node_of_vertex.get(&v)?;
        let first = *self.network.vertices.get(node as usize)?;
        self.pressure.get(&first).copied()
    }

    /// Pressure at the flow node of source `i`, Pa.
    pub fn source_pressure(&self, i: usize) -> f64 {
        let v = self.input.sources[i].vertices[0];
        self.pressure
            .get(&v)
            .copied()
            .unwrap_or(self.input.pore_pressure)
    }

    fn loads(&self, p: &[f64]) -> Loads {
        Loads {
            face_pressure: self
                .network
                .elements
                .iter()
                .map(|e| (e.interface, e.nodes.map(|n| p[n as usize])))
                .collect(),
            ..Default::default()
        }
    }

    /// Volume leaked by each element over [t0, t1] at pressures p (`out`), and its
    /// derivative with respect to the element's mean pressure (`slope`, m²/Pa).
    fn leaked_in_step(&self, p: &[f64], t0: f64, t1: f64, out: &mut [f64], slope: &mut [f64]) {
        for (e, el) in self.network.elements.iter().enumerate() {
            (out[e], slope[e]) = match self.input.leakoff.get(el.interface as usize) {
                None | Some(Leakoff::None) => (0.0, 0.0),
                Some(lk) => {
                    let dp = 0.5 * (p[el.nodes[0] as usize] + p[el.nodes[1] as usize])
                        - self.input.pore_pressure;
                    let (c, dc) = lk.coefficient_and_slope(dp);
                    let per_c =
                        leaked_volume(1.0, self.opened_at[&el.interface], t0, t1) * el.length;
                    (c * per_c, dc * per_c)
                }
            };
        }
    }

    /// Volume leaked over [t0, t1] by each plane sink at pressures p (`out`), its
    /// derivative with respect to its node's pressure (`slope`, m²/Pa), and both summed
    /// per node (`node_out`, `node_slope`).
    fn sinks_in_step(&self, p: &[f64], t0: f64, t1: f64, out: &mut [f64], slope: &mut [f64]) {
        for (i, sink) in self.sinks.iter().enumerate() {
            let k = sink.interface as usize;
            let node = self.network.node_of_vertex[&sink.vertex] as usize;
            let (c, dc) =
                self.input.leakoff[k].coefficient_and_slope(p[node] - self.input.pore_pressure);
            let tau = self.sink_opened_at[&(sink.interface, sink.vertex)];
            // leaked_volume counts both faces of a fracture (4 C ...); a channel's mouth
            // is one cross-section of aperture b (2 C b ...).
            let per_c = 0.5 * leaked_volume(1.0, tau, t0, t1) * self.input.plane_apertures[k];
            (out[i], slope[i]) = (c * per_c, dc * per_c);
        }
    }

    /// Per-node sums of the plane sinks' volumes and slopes.
    fn sinks_by_node(&self, n: usize, out: &[f64], slope: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (mut v, mut d) = (vec![0.0; n], vec![0.0; n]);
        for (i, sink) in self.sinks.iter().enumerate() {
            let node = self.network.node_of_vertex[&sink.vertex] as usize;
            v[node] += out[i];
            d[node] += slope[i];
        }
        (v, d)
    }

    /// The face loads of a unit pressure at each flow node: (spring, force share) with
    /// the consistent load of a unit pressure at an element end, l/3 along the normal
    /// direction of its own spring and l/6 along the other's.
    fn pressure_loads(&self) -> Vec<Vec<(usize, f64)>> {
        let net = &self.network;
        let mut loads: Vec<Vec<(usize, f64)>> = vec![Vec::new(); net.node_count()];
        for el in &net.elements {
            let k = el.interface as usize;
            let length = self.model.mesh.interfaces[k].length;
            for (j, &node) in el.nodes.iter().enumerate() {
                let unit = [f64::from(u8::from(j == 0)), f64::from(u8::from(j == 1))];
                for (g, share) in face_shares(length, unit).into_iter().enumerate() {
                    loads[node as usize].push((2 * k + g, share));
                }
            }
        }
        loads
    }

    /// The hydraulic width of each element end (2e + j) linearised in its spring's
    /// elongations: (spring, ∂w/∂(normal elongation), ∂w/∂(shear elongation)), the shear
    /// one nonzero where the width follows the shear offset (dilation).
    fn width_rows(&self) -> Vec<(usize, f64, f64)> {
        self.network
            .elements
            .iter()
            .flat_map(|el| (0..2).map(move |j| 2 * el.interface as usize + j))
            .map(|s| {
                let (o, d) = self.opening(s);
                let dw = hydraulic_width(o, self.input.min_width).1;
                (s, dw, dw * d)
            })
            .collect()
    }

    /// ∂w/∂p: the hydraulic width of each element end (2e + j) per unit pressure at each
    /// flow node, with the mechanics' Newton tangent at the current state (condensed onto
    /// the network's springs: the consistent load of a unit pressure at an element end is
    /// l/3 along the normal direction of its own spring and l/6 along the other's).
    /// `None` with dynamic relaxation (no factor).
    fn compliance(&mut self) -> Result<Option<faer::Mat<f64>>, MechError> {
        if self.solver.implicit().is_none() {
            return Ok(None);
        }
        let loads = self.pressure_loads();
        let probes = self.compliance_probes();
        let implicit = self.solver.implicit_mut().expect("checked above");
        let full =
            implicit.elongation_compliance(&self.model, &self.state, &loads, &probes.probes)?;
        Ok(Some(self.width_compliance(&full, &probes)))
    }

    /// The elongations a compliance probes ([`Probes`]).
    fn compliance_probes(&self) -> Probes {
        let net = &self.network;
        let mut probes: Vec<(usize, usize)> = net
            .elements
            .iter()
            .flat_map(|el| (0..2).map(move |j| (2 * el.interface as usize + j, 0)))
            .collect();
        let openings: Vec<(f64, f64)> = probes.iter().map(|&(s, _)| self.opening(s)).collect();
        let sheared: Vec<usize> = (0..probes.len())
            .filter(|&row| openings[row].1 != 0.0)
            .collect();
        let shear_probes: Vec<(usize, usize)> =
            sheared.iter().map(|&row| (probes[row].0, 1)).collect();
        probes.extend(shear_probes);
        Probes {
            probes,
            openings,
            sheared,
        }
    }

    /// The hydraulic widths' compliance from the elongations' at the probes of
    /// [`Self::compliance_probes`] (`full`, any number of columns).
    fn width_compliance(&self, full: &faer::Mat<f64>, probes: &Probes) -> faer::Mat<f64> {
        let (openings, sheared) = (&probes.openings, &probes.sheared);
        let rows = 2 * self.network.elements.len();
        let mut c = full.as_ref().subrows(0, rows).to_owned();
        for (i, &row) in sheared.iter().enumerate() {
            let d = openings[row].1;
            for col in 0..c.ncols() {
                c[(row, col)] += d * full[(rows + i, col)];
            }
        }
        for (row, &(o, _)) in openings.iter().enumerate() {
            let dw = hydraulic_width(o, self.input.min_width).1;
            for col in 0..c.ncols() {
                c[(row, col)] *= dw;
            }
        }
        c
    }

    /// Solves the step's fixed point on the current network from the current state, and
    /// leaves the state's u up to date (the coupled iteration keeps the mechanics in the
    /// implicit solver's slot space: `ImplicitSolver::solve_near`).
    fn attempt(&mut self, dt: f64) -> Result<Attempt, CouplingError> {
        let result = if self.monolithic() {
            self.iterate_monolithic(dt)
        } else {
            self.iterate(dt)
        };
        let Some(implicit) = self.solver.implicit_mut() else {
            return result;
        };
        implicit.release_rest_forces();
        match result {
            // Newton's iterate was solved in full before it was accepted (`iterate`).
            Ok(a) if self.settings.scheme == CouplingScheme::Newton => Ok(a),
            Ok(a) => {
                implicit.materialise(&self.model, &mut self.state);
                // The rebuilt u is checked against its loads (a full solve takes over
                // from it when round-off left it above the tolerance).
                let loads = self.loads(&a.p);
                let clock = Instant::now();
                let solved = self.solver.solve(&self.model, &mut self.state, &loads);
                self.times.mechanics += clock.elapsed().as_secs_f64();
                solved?;
                Ok(a)
            }
            Err(e) => {
                implicit.discard_pending();
                Err(e)
            }
        }
    }

    /// What every iteration of a step's attempt works with (`StepFrame`).
    fn step_frame(&self, dt: f64, newton: bool) -> StepFrame {
        let net = self.network.clone();
        let n = net.node_count();
        let w_old = self.widths();
        let sources: Vec<(u32, f64)> = self
            .input
            .sources
            .iter()
            .filter_map(|s| {
                net.node_of_vertex
                    .get(&s.vertices[0])
                    .map(|&node| (node, s.rate))
            })
            .collect();
        let injected: f64 = sources.iter().map(|s| s.1).sum::<f64>() * dt;
        // Fed nodes are never held at the pore-pressure floor; a closed group (zero rate:
        // an earlier stage's clusters) is an ordinary node.
        let mut is_source = vec![false; n];
        for &(node, rate) in &sources {
            if rate > 0.0 {
                is_source[node as usize] = true;
            }
        }
        let stored0 = stored_volume(&net, &w_old);
        StepFrame {
            scale_v: injected.max(1e-3 * stored0).max(f64::MIN_POSITIVE),
            stall_limit: step_allowance(injected, stored0),
            net,
            w_old,
            sources,
            is_source,
            floor: self.input.pore_pressure,
            dt,
            newton,
        }
    }

    /// The flow residual of the step at the current widths and the pressures p, with the
    /// leak-off over the step and the norms the coupled iteration judges it by
    /// (`FlowState`).
    fn flow_state(&self, frame: &StepFrame, p: &[f64]) -> FlowState {
        let net = &frame.net;
        let n = net.node_count();
        let (t0, t1) = (self.time, self.time + frame.dt);
        let mut leaked = vec![0.0; net.elements.len()];
        let mut leak_slope = vec![0.0; net.elements.len()];
        let mut sink_leaked = vec![0.0; self.sinks.len()];
        let mut sink_slope = vec![0.0; self.sinks.len()];
        let w = self.widths();
        self.leaked_in_step(p, t0, t1, &mut leaked, &mut leak_slope);
        self.sinks_in_step(p, t0, t1, &mut sink_leaked, &mut sink_slope);
        let (node_leaked, node_slope) = self.sinks_by_node(n, &sink_leaked, &sink_slope);
        let mut fs = FlowState {
            w,
            leaked,
            leak_slope,
            sink_leaked,
            node_leaked,
            node_slope,
            r: Vec::new(),
            rnorm: 0.0,
            drawn: 0.0,
            balance: 0.0,
            worst: None,
        };
        let r = fs.lubrication(frame, self.input.viscosity).residual(p);
        // At a lag node (held at the floor) a positive residual is pore fluid drawn
        // in; only a negative one (fluid to spare) is an error there.
        let at_floor = |i: usize| frame.newton && p[i] <= frame.floor && !frame.is_source[i];
        fs.rnorm = r
            .iter()
            .enumerate()
            .map(|(i, x)| {
                if at_floor(i) {
                    x.min(0.0).abs()
                } else {
                    x.abs()
                }
            })
            .sum();
        fs.drawn = (0..n).filter(|&i| at_floor(i)).map(|i| r[i].max(0.0)).sum();
        fs.balance = fs.rnorm / frame.scale_v;
        fs.worst = (0..n)
            .filter(|&i| !at_floor(i) || r[i] < 0.0)
            .max_by(|&a, &b| r[a].abs().total_cmp(&r[b].abs()))
            .and_then(|i| {
                let v = *net.vertices.get(i)?;
                Some((self.model.mesh.vertices[v as usize], p[i]))
            });
        fs.r = r;
        fs
    }

    /// Whether the step is solved by the monolithic Newton (`monolithic`): when asked
    /// for, with the Newton scheme and the implicit solver.
    fn monolithic(&self) -> bool {
        self.settings.coupled_newton == CoupledNewton::Monolithic
            && self.settings.scheme == CouplingScheme::Newton
            && self.solver.implicit().is_some()
    }

    /// Whether the implicit solver is on its sparse tangent now.
    fn sparse_in_use(&self) -> bool {
        self.solver
            .implicit()
            .is_some_and(|i| i.tangent_in_use() == TangentStrategy::Sparse)
    }

    /// The coupled iteration of [`Self::attempt`].
    fn iterate(&mut self, dt: f64) -> Result<Attempt, CouplingError> {
        let newton =
            self.settings.scheme == CouplingScheme::Newton && self.solver.implicit().is_some();
        let frame = self.step_frame(dt, newton);
        let net = &frame.net;
        let n = net.node_count();
        let mut p: Vec<f64> = net.vertices.iter().map(|v| self.pressure[v]).collect();
        // Fluid lag: no node pressure below the pore pressure (Newton only). Ahead of
        // the fluid the opening tip fills with pore fluid drained from the formation
        // (the drained lag of Garagash & Detournay) instead of sucking itself shut.
        let floor = frame.floor;
        let (is_source, stall_limit) = (&frame.is_source, frame.stall_limit);
        if newton {
            p.iter_mut().for_each(|v| *v = v.max(floor));
        }
        // Picard: storage estimate of a pressurised crack of the network's size.
        let e_prime = 1.0 / self.model.rock.elasticity.plane_strain_compliance()[0][0];
        let half: f64 = 0.5 * net.elements.iter().map(|e| e.length).sum::<f64>();
        let mut storage = vec![0.0; n];
        for e in &net.elements {
            for node in e.nodes {
                storage[node as usize] += 0.5 * e.length * 4.0 * half.max(e.length) / e_prime;
            }
        }
        let mut anderson = Anderson::new(ANDERSON_DEPTH);
        let mut mech_its = 0;
        let mut change = f64::INFINITY;
        let mut balance = f64::INFINITY;
        let mut worst: Option<([f64; 2], f64)> = None;
        // Newton line search: the last accepted iterate, its residual norm, the step.
        let mut accepted: Option<(Vec<f64>, f64, Vec<f64>)> = None;
        // The mechanical state at the accepted iterate (with the implicit solver's
        // pending solution there).
        let mut accepted_state: Option<(MechState, Option<crate::mechanics::implicit::Snapshot>)> =
            None;
        let mut alpha = 1.0;
        // With the bordered correction: its δu from the accepted iterate, the start of
        // the mechanics solve at each trial pressure (`predict`).
        let mut predictor: Option<Vec<f64>> = None;
        // Newton converges in well under NEWTON_MAX_ITERATIONS when it converges at all; a
        // failing attempt is cut sooner (measured on the h = 0.5 m M-vertex case: failed
        // attempts of 400 iterations cost 100 s each).
        let mut max_iterations = if newton {
            self.settings.max_iterations.min(NEWTON_MAX_ITERATIONS)
        } else {
            self.settings.max_iterations
        };
        // Regime cycling (`hold_cycling_friction`), per spring; springs held a second
        // time, springs let go.
        let mut friction_seen: BTreeMap<usize, Cycling> = BTreeMap::new();
        let mut reheld = std::collections::BTreeSet::new();
        let mut released = std::collections::BTreeSet::new();
        self.contact_cycled = false;
        self.corner_seen = false;
        let mut relinearised = 0;
        let mut it = 0;
        let mut extensions = 0;
        let mut resolved = false;
        while it < max_iterations {
            it += 1;
            let loads = self.loads(&p);
            let clock = Instant::now();
            // The first solve of an attempt starts afresh (the state was committed and
            // interfaces broke since the last one); later ones change only the fracture
            // pressures.
            // Right after the full solve that checks a converged iterate (below), the
            // state is already in equilibrium at these pressures.
            let checked = std::mem::take(&mut resolved);
            let solved = if checked {
                Ok(SolveReport {
                    iterations: 0,
                    relative_residual: 0.0,
                    residual_over_load: 0.0,
                    factorizations: 0,
                })
            } else if it == 1 {
                self.solver.solve(&self.model, &mut self.state, &loads)
            } else {
                self.solver.solve_near(&self.model, &mut self.state, &loads)
            };
            self.times.mechanics += clock.elapsed().as_secs_f64();
            // A mechanics failure at a Newton trial point is a failed line-search step:
            // back to the last accepted iterate's state, half the step.
            let solved = match (solved, &accepted) {
                (Err(MechError::NotConverged { .. }), Some((p_acc, _, dp)))
                    if newton && alpha > 1.0 / 64.0 =>
                {
                    if let Some((st, snap)) = &accepted_state {
                        self.state.clone_from(st);
                        if let (Some(i), Some(snap)) = (self.solver.implicit_mut(), snap) {
                            i.restore(snap.clone());
                        }
                    }
                    alpha *= 0.5;
                    p = along(p_acc, dp, alpha, floor);
                    self.predict(&accepted_state, &predictor, alpha);
                    continue;
                }
                (solved, _) => solved,
            };
            mech_its += solved?.iterations;
            self.flipped_now = false;
            if newton && self.settings.regime_holds {
                self.hold_cycling_friction(&mut friction_seen, &mut released);
            }
            let clock = Instant::now();
            let fs = self.flow_state(&frame, &p);
            let flow = fs.lubrication(&frame, self.input.viscosity);
            let (r, rnorm, drawn) = (&fs.r, fs.rnorm, fs.drawn);
            balance = fs.balance;
            worst = fs.worst;
            self.times.flow += clock.elapsed().as_secs_f64();
            if !newton {
                let p_new = flow.solve(&storage, &p)?;
                change = relative_change(&p, &p_new);
                if change <= self.settings.tolerance
                    && balance <= self.settings.balance_tolerance.max(self.settings.tolerance)
                {
                    return Ok(Attempt {
                        p,
                        leaked: fs.leaked,
                        sink_leaked: fs.sink_leaked,
                        drawn: 0.0,
                        iterations: it,
                        mechanics_iterations: mech_its,
                    });
                }
                p = anderson.next(&p, &p_new, self.settings.relaxation);
                continue;
            }
            // On the last iteration allowed: stalled within STALL_BALANCE with a small
            // correction (accepted below; backtracking from it would end the attempt).
            let stalled =
                it == max_iterations && change <= self.settings.tolerance && rnorm <= stall_limit;
            // Newton with backtracking on Σ|R|. In a relinearising attempt a full step
            // that flipped a spring between open and in contact is taken even when it
            // raised Σ|R| (at most RELINEARISE_FLIPS times): the next Newton step is
            // then built on the side of the contact the step landed on.
            let take_flip = self.retry == Retry::Relinearise
                && self.flipped_now
                && alpha == 1.0
                && relinearised < RELINEARISE_FLIPS
                && accepted.as_ref().is_some_and(|a| rnorm > a.1);
            if take_flip {
                relinearised += 1;
            }
            if let Some((p_acc, r_acc, dp)) = accepted.as_ref().filter(|_| !take_flip) {
                if rnorm > (1.0 - 1e-4 * alpha) * r_acc
                    && alpha > 1.0 / 64.0
                    && balance > self.settings.balance_tolerance
                    && change > 1e-9
                    && !stalled
                {
                    alpha *= 0.5;
                    p = along(p_acc, dp, alpha, floor);
                    self.predict(&accepted_state, &predictor, alpha);
                    continue;
                }
            }
            // Converged; or stalled at round-off (the Newton correction below 1e-9 of
            // the pressure while the balance is within ROUNDOFF_BALANCE); or stalled on
            // the last iteration.
            if (balance <= self.settings.balance_tolerance && change <= self.settings.tolerance)
                || (change <= 1e-9 && balance <= ROUNDOFF_BALANCE)
                || stalled
            {
                // Held springs must agree with their own law at the solution; one that
                // does not is held in the other regime once, then let go.
                let disagree: Vec<(usize, Friction)> = self
                    .state
                    .held_friction
                    .iter()
                    .filter_map(|(&s, &held)| {
                        let (g, sh) = self.gap(s);
                        natural_friction(&self.model, &self.state, s, g, sh)
                            .filter(|&r| r != held)
                            .map(|r| (s, r))
                    })
                    .collect();
                if disagree.is_empty() {
                    // The iterate lives in the implicit solver's slot space: it is
                    // rebuilt and solved in full, and when that moves it (the mechanics'
                    // tolerance can shift the stored volume by more than the balance
                    // tolerance: measured 1e-4 of the step's volume at 11.81 s of the
                    // section 4.4 "0.85 sequential" case, which stopped on the run's
                    // balance guard at 11.97 s) the balance is judged again from there.
                    if !checked {
                        let loads = self.loads(&p);
                        let clock = Instant::now();
                        if let Some(implicit) = self.solver.implicit_mut() {
                            implicit.materialise(&self.model, &mut self.state);
                        }
                        let full = self.solver.solve(&self.model, &mut self.state, &loads);
                        self.times.mechanics += clock.elapsed().as_secs_f64();
                        let full = full?;
                        mech_its += full.iterations;
                        if full.iterations > 0 {
                            resolved = true;
                            accepted = None;
                            predictor = None;
                            max_iterations = max_iterations.max(it + 1);
                            continue;
                        }
                    }
                    self.state.held_friction.clear();
                    return Ok(Attempt {
                        p,
                        leaked: fs.leaked,
                        sink_leaked: fs.sink_leaked,
                        drawn,
                        iterations: it,
                        mechanics_iterations: mech_its,
                    });
                }
                if it == max_iterations {
                    // Converged, but held springs disagree with their own law: the
                    // iteration is given a few more tries with them re-held or let go
                    // (measured: a two-well case stopped with change 4.5e-9 and balance
                    // 3e-10, so rejected at the last iteration only for this check).
                    if extensions == REHOLD_EXTENSIONS {
                        break;
                    }
                    extensions += 1;
                    max_iterations += REHOLD_ITERATIONS;
                }
                for (s, natural) in disagree {
                    if reheld.insert(s) {
                        self.state.held_friction.insert(s, natural);
                    } else {
                        // Neither regime of its law is in equilibrium: let go (should the
                        // step fail at every Δt, it is tried again with this spring's
                        // limit lagged, `advance`).
                        self.state.held_friction.remove(&s);
                        released.insert(s);
                        self.undecided = Some(s);
                        self.undecided_springs.insert(s);
                    }
                }
                accepted = None;
                predictor = None;
                continue;
            }
            let mut dp = if self.sparse_in_use() {
                let clock = Instant::now();
                let slopes = (&fs.leak_slope[..], &fs.node_slope[..]);
                let dp = self.bordered_step(&flow, &p, slopes, r, is_source, None);
                self.times.compliance += clock.elapsed().as_secs_f64();
                let c = dp?;
                predictor = Some(c.du);
                c.dp
            } else {
                let clock = Instant::now();
                let compliance = self.compliance()?;
                self.times.compliance += clock.elapsed().as_secs_f64();
                let Some(c) = &compliance else {
                    unreachable!("Newton runs with the implicit solver only")
                };
                let clock = Instant::now();
                let (dp, pocket) = newton_step(
                    &flow,
                    &p,
                    &fs.w,
                    c,
                    (&fs.leak_slope, &fs.node_slope),
                    r,
                    floor,
                    is_source,
                    self.drain_pockets,
                );
                self.pocket_seen |= pocket;
                self.times.flow += clock.elapsed().as_secs_f64();
                dp
            };
            // Trust region: a shut network has almost no storage, and its first Newton
            // corrections overshoot by orders of magnitude (measured: 1e11 Pa from a
            // closed flaw under 10 MPa). Corrections are capped at half the model's
            // pressure scale (far-field stress, pore pressure, current pressures).
            let cap = 0.5 * p.iter().fold(self.pressure_scale(), |m, v| m.max(v.abs()));
            let largest = dp.iter().fold(0.0f64, |m, d| m.max(d.abs()));
            if largest > cap {
                dp.iter_mut().for_each(|d| *d *= cap / largest);
                if let Some(du) = predictor.as_mut() {
                    du.iter_mut().for_each(|d| *d *= cap / largest);
                }
            }
            if dp.iter().any(|d| !d.is_finite()) {
                return Err(CouplingError::NotConverged {
                    iterations: it,
                    change: f64::INFINITY,
                    balance,
                    worst,
                });
            }
            change = dp.iter().map(|d| d.abs()).fold(0.0, f64::max)
                / p.iter().map(|v| v.abs()).fold(0.0, f64::max).max(1.0);
            accepted = Some((p.clone(), rnorm, dp.clone()));
            accepted_state = Some((
                self.state.clone(),
                self.solver.implicit().map(|i| i.snapshot()),
            ));
            alpha = 1.0;
            for (pi, d) in p.iter_mut().zip(&dp) {
                *pi = (*pi + d).max(floor);
            }
            self.predict(&accepted_state, &predictor, alpha);
        }
        Err(CouplingError::NotConverged {
            iterations: max_iterations,
            change,
            balance,
            worst,
        })
    }

    /// Starts the mechanics solve at a trial pressure from the accepted iterate's
    /// displacements plus `alpha` of the bordered correction's δu (`predictor`), where
    /// the mechanics' own Newton would start from the last trial's: the linearised
    /// response to the pressure change, so that the solve corrects only what the
    /// linearisation missed. Nothing without a predictor.
    fn predict(
        &mut self,
        accepted: &Option<(MechState, Option<crate::mechanics::implicit::Snapshot>)>,
        predictor: &Option<Vec<f64>>,
        alpha: f64,
    ) {
        if let (Some((st, _)), Some(du)) = (accepted, predictor) {
            displace(&mut self.state.u, &st.u, du, alpha);
        }
    }

    /// The Newton correction of the fracture pressures with the sparse tangent: the same
    /// equations as [`newton_step`] (conduction, leak-off, storage and conductances
    /// through the widths' dependence on the pressures), solved with the mechanics as one
    /// bordered sparse system (`ImplicitSolver::bordered_solve`) instead of through the
    /// dense compliance. Every row is the full Newton row: the rows that `newton_step`
    /// alters by the sign of a diagonal of the dense pressure Jacobian (lag rows,
    /// pockets, rows without the conductances' dependence) have no counterpart, since
    /// that diagonal is not formed. The floor p ≥ p_pore is a primal–dual active set: a
    /// node at the floor that draws pore fluid in (R > 0) is held there, and a free node
    /// that the correction takes below it is held and the correction solved again. A
    /// singular system gives a non-finite correction (the attempt then fails). With
    /// `forces` (the out-of-balance forces at the state's u) the force rows carry them:
    /// the monolithic Newton's correction (`iterate_monolithic`).
    fn bordered_step(
        &mut self,
        flow: &LubricationStep<'_>,
        p: &[f64],
        leak_slope: (&[f64], &[f64]),
        r: &[f64],
        is_source: &[bool],
        forces: Option<&[f64]>,
    ) -> Result<Correction, CouplingError> {
        let net = flow.network;
        let n = net.node_count();
        let (mu, dt) = (flow.viscosity, flow.dt);
        let floor = self.input.pore_pressure;
        let loads = self.pressure_loads();
        let widths = self.width_rows();
        let mut rows: Vec<Vec<(usize, usize, f64)>> = vec![Vec::new(); n];
        let mut block = Vec::with_capacity(8 * net.elements.len() + n);
        for (e, el) in net.elements.iter().enumerate() {
            let [i, j] = el.nodes.map(|x| x as usize);
            let h = el.length;
            let w = flow.width[e];
            let (w3, dw3a, dw3b) = crate::flow::lubrication::element_cube(w[0], w[1]);
            let cond = dt * w3 / (12.0 * mu * h);
            block.extend([(i, i, cond), (j, j, cond), (i, j, -cond), (j, i, -cond)]);
            let dl = 0.25 * leak_slope.0[e];
            block.extend([(i, i, dl), (i, j, dl), (j, i, dl), (j, j, dl)]);
            let dpij = p[i] - p[j];
            for end in 0..2 {
                let own = el.nodes[end] as usize;
                let dcond = dt * [dw3a, dw3b][end] / (12.0 * mu * h) * dpij;
                let (spring, normal, shear) = widths[2 * e + end];
                for (row, coef) in [(own, 0.5 * h), (i, dcond), (j, -dcond)] {
                    rows[row].push((spring, 0, coef * normal));
                    if shear != 0.0 {
                        rows[row].push((spring, 1, coef * shear));
                    }
                }
            }
        }
        for (i, &d) in leak_slope.1.iter().enumerate() {
            block.push((i, i, d));
        }
        let mut held: Vec<bool> = (0..n)
            .map(|i| !is_source[i] && p[i] <= floor && r[i] > 0.0)
            .collect();
        let mut du = Vec::new();
        let mut dp = vec![f64::NAN; n];
        for _ in 0..=n.min(MAX_LAG_ROUNDS) {
            let rhs: Vec<f64> = (0..n)
                .map(|i| if held[i] { floor - p[i] } else { -r[i] })
                .collect();
            let border = Border {
                loads: &loads,
                rows: &rows,
                block: &block,
                held: &held,
                rhs: &rhs,
                forces,
            };
            let implicit = self
                .solver
                .implicit_mut()
                .expect("the bordered step runs with the implicit solver");
            let Some(solved) = implicit.bordered_solve(&self.model, &self.state, &border)? else {
                return Ok(Correction {
                    du: Vec::new(),
                    dp: vec![f64::NAN; n],
                });
            };
            (du, dp) = (solved.du, solved.dp);
            if !hold_below_floor(&mut held, p, &dp, floor, is_source) {
                break;
            }
        }
        Ok(Correction { du, dp })
    }

    /// Advances by at most `dt`: the step is cut (halved) when it does not converge,
    /// down to `min_dt`. An attempt that fails after a spring cycled between open and in
    /// contact, or between stick and slip within the contact band, is first repeated at
    /// the same Δt holding such springs open (`hold_cycling_friction`); one that fails
    /// after a spring slid in the rounded corner of its friction law within the contact
    /// band (and its open-hold repetition, if any) is repeated holding such springs
    /// sliding. Last, before the cut, when an attempt at this Δt saw a spring flip between
    /// open and in contact, the attempt is repeated with no spring held, taking the full
    /// Newton steps that flip one (`RELINEARISE_FLIPS`). A step that failed so down to
    /// `min_dt` after a spring had no regime of its friction law in equilibrium is tried
    /// again from its first Δt with such springs' limits lagged (`lag_undecided`). On
    /// error the state is left at the start of the step.
    pub fn advance(&mut self, dt: f64) -> Result<StepReport, CouplingError> {
        let mut start_state = self.state.clone();
        if let Some(i) = self.solver.implicit_mut() {
            i.begin_step();
        }
        self.retry = Retry::None;
        self.flip_seen = false;
        self.pocket_seen = false;
        self.drain_pockets = false;
        self.mechanics_failed = false;
        self.set_relax_mechanics(false);
        self.undecided = None;
        self.undecided_springs.clear();
        self.start_sticking = (0..self.model.springs.len())
            .filter(|&s| self.state.springs[s].broken)
            .filter(|&s| {
                let (g, sh) = spring_kinematics(&self.model, &self.state, &self.state.u, s);
                natural_friction(&self.model, &self.state, s, g, sh) == Some(Friction::Stick)
            })
            .collect();
        let mut dt = dt.min(self.settings.max_dt);
        let first_dt = dt;
        let mut report = StepReport::default();
        loop {
            let result = self.attempt(dt);
            let (attempt, over): (Attempt, Vec<Overstress>) = match result {
                Ok(_) if report.damage_rounds < MAX_DAMAGE_ROUNDS && self.raise_damage() => {
                    // Cohesive zones opened past their committed damage: the step is
                    // solved again, from its start, with the damage the solution reached.
                    report.damage_rounds += 1;
                    let mut again = start_state.clone();
                    for (s, st) in self.state.springs.iter().enumerate() {
                        if st.cohesive.is_some() || st.broken != again.springs[s].broken {
                            again.springs[s].clone_from(st);
                        }
                    }
                    again.failures.clone_from(&self.state.failures);
                    self.state = again;
                    continue;
                }
                Ok(a) => {
                    let clock = Instant::now();
                    let mut trial = self.state.clone();
                    commit(&self.model, &mut trial, self.time + dt);
                    let wet = self.wet_vertices();
                    let over = check_failure_with_fluid(&self.model, &trial, |v| {
                        match self.network.node_of_vertex.get(&v) {
                            Some(&node) if wet.contains(&v) => {
                                a.p[node as usize].max(self.input.pore_pressure)
                            }
                            _ => self.input.pore_pressure,
                        }
                    });
                    self.times.failure += clock.elapsed().as_secs_f64();
                    (a, over)
                }
                Err(e) => {
                    self.state = start_state.clone();
                    self.mechanics_failed |= matches!(e, CouplingError::Mechanics(_));
                    let next = match self.retry {
                        // Once more at the same Δt, holding the cycling springs open.
                        Retry::None if self.contact_cycled => Retry::HoldOpen,
                        // Once more, holding sliding the springs in the friction corner.
                        Retry::None | Retry::HoldOpen if self.corner_seen => Retry::HoldCorner,
                        // Once more, taking the full steps that flip a spring between open
                        // and in contact.
                        Retry::None | Retry::HoldOpen | Retry::HoldCorner if self.flip_seen => {
                            Retry::Relinearise
                        }
                        _ => Retry::None,
                    };
                    self.retry = next;
                    match next {
                        Retry::HoldOpen => report.open_retries += 1,
                        Retry::HoldCorner => report.corner_retries += 1,
                        Retry::Relinearise => report.relinearise_retries += 1,
                        Retry::None => {}
                    }
                    if next != Retry::None {
                        self.tell(dt, &e, next.describe());
                        continue;
                    }
                    self.flip_seen = false;
                    report.cuts += 1;
                    report.cut_reasons.push((dt, e.to_string()));
                    if dt * 0.5 < self.settings.min_dt {
                        // The last resort, where the run would stop: springs that had no
                        // regime in equilibrium get their friction limits lagged at the
                        // start of the step (`lag_friction_limit`), and the step is tried
                        // again from its first Δt. Before this a run is what it was.
                        let lagged = self.lag_undecided(&mut start_state);
                        if lagged > 0 {
                            self.tell(
                                dt,
                                &e,
                                format!(
                                    "at the smallest Δt: again from Δt = {first_dt:.3e} s with {lagged} friction limit(s) lagged"
                                ),
                            );
                            self.state = start_state.clone();
                            report.lagged_limits += lagged;
                            report.lag_retries += 1;
                            self.retry = Retry::None;
                            dt = first_dt;
                            continue;
                        }
                        // Then, when a correction met a pocket, once more from the first
                        // Δt with pockets taken toward the floor (`newton_step`).
                        if self.pocket_seen && !self.drain_pockets {
                            self.tell(
                                dt,
                                &e,
                                format!("at the smallest Δt: again from Δt = {first_dt:.3e} s with pockets taken to the lag floor"),
                            );
                            self.drain_pockets = true;
                            self.state = start_state.clone();
                            report.drain_retries += 1;
                            self.retry = Retry::None;
                            dt = first_dt;
                            continue;
                        }
                        // Then, when the (implicit) mechanics itself failed, once more from
                        // the first Δt with its stalled Newton corrections relaxed (the
                        // condensed path's; the sparse tangent has no relaxation, and the
                        // retry would repeat the step for nothing).
                        if self.mechanics_failed
                            && self.solver.implicit().is_some_and(|i| {
                                !i.relaxation() && i.tangent_in_use() == TangentStrategy::Condensed
                            })
                        {
                            self.tell(
                                dt,
                                &e,
                                format!("at the smallest Δt: again from Δt = {first_dt:.3e} s with the mechanics relaxed"),
                            );
                            self.set_relax_mechanics(true);
                            self.state = start_state.clone();
                            report.relax_retries += 1;
                            self.retry = Retry::None;
                            dt = first_dt;
                            continue;
                        }
                        self.tell(dt, &e, "below the smallest Δt: the run stops".into());
                        self.drain_pockets = false;
                        self.set_relax_mechanics(false);
                        return Err(CouplingError::StepTooSmall {
                            min_dt: self.settings.min_dt,
                            last: Box::new(e),
                            undecided: self.undecided.map(|s| self.model.spring_position(s)),
                        });
                    }
                    self.tell(dt, &e, format!("again with Δt = {:.3e} s", 0.5 * dt));
                    dt *= 0.5;
                    continue;
                }
            };
            report.total_iterations += attempt.iterations;
            report.mechanics_iterations += attempt.mechanics_iterations;
            report.iterations = attempt.iterations;
            report.dt = dt;
            report.overstressed = over.len();
            (report.next_dt, self.kept_steps) = next_step_length(
                &self.settings,
                StepOutcome {
                    dt,
                    overstressed: over.len(),
                    cuts: report.cuts,
                    iterations: attempt.iterations,
                },
                self.kept_steps,
            );
            self.retry = Retry::None;
            self.drain_pockets = false;
            self.set_relax_mechanics(false);
            let clock = Instant::now();
            self.accept(attempt, dt, &over, &mut report);
            self.times.failure += clock.elapsed().as_secs_f64();
            return Ok(report);
        }
    }

    /// Tells `on_failed_attempt` of a failed attempt of length `dt` at the current step.
    fn tell(&mut self, dt: f64, e: &CouplingError, next: String) {
        let start = self.time;
        if let Some(f) = self.on_failed_attempt.as_mut() {
            f(&FailedAttempt {
                start,
                dt,
                reason: e.to_string(),
                next,
            });
        }
    }

    /// Sets whether this step's mechanics solves relax stalled Newton corrections
    /// (`advance`'s last resort; the implicit solver only, the explicit one has no Newton
    /// corrections). Reset when the step ends, so that no solve outside it relaxes.
    fn set_relax_mechanics(&mut self, on: bool) {
        if let Some(i) = self.solver.implicit_mut() {
            i.set_relaxation(on);
        }
    }

    /// Lags, in the step's start state `start`, the friction limits of this step's
    /// undecided springs not lagged there yet, at their limits in that state; the count.
    /// The step's repeated attempts start from `start`, so they keep the lags.
    fn lag_undecided(&self, start: &mut MechState) -> usize {
        let unlagged: Vec<usize> = self
            .undecided_springs
            .iter()
            .copied()
            .filter(|s| !start.lagged_limit.contains_key(s))
            .collect();
        for &s in &unlagged {
            let (g, _) = spring_kinematics(&self.model, start, &start.u, s);
            lag_friction_limit(start, s, live_friction_limit(&self.model, s, g));
        }
        unlagged.len()
    }

    /// Raises the committed damage (largest opening g_max) of every cohesive spring of
    /// the converged state that opened past it by more than `DAMAGE_TOLERANCE` of its
    /// softening range, and says whether any did. Within a solve a zone never softens:
    /// past its committed damage it holds the force there (`CohesiveZone::normal`), so
    /// the mechanics stays convex at the fixed pressures of the coupled iteration (with
    /// the softening law itself it is not: a toughness-dominated crack is unstable under
    /// pressure control, and the pressure Newton straddled the fold, measured on the
    /// 𝒦 = 5 KGD case). Repeating the step with the raised damage climbs to the
    /// equilibrium on the softening curve under the step's fluid volume (0–9 rounds on
    /// the KGD path); without the repetition the zone's damage lagged one commit per step,
    /// which held the h = 0.25 m KGD tip at five times the K-vertex pressure.
    fn raise_damage(&mut self) -> bool {
        let mut raised = false;
        for s in 0..self.model.springs.len() {
            let Some(cz) = self.state.springs[s].cohesive.as_deref() else {
                continue;
            };
            let (g, _) = spring_kinematics(&self.model, &self.state, &self.state.u, s);
            let range = cz.critical_opening - cz.onset_opening;
            raised |= g.min(cz.critical_opening) > cz.max_opening + DAMAGE_TOLERANCE * range;
        }
        if raised {
            commit(&self.model, &mut self.state, self.time);
        }
        raised
    }

    fn accept(&mut self, attempt: Attempt, dt: f64, over: &[Overstress], report: &mut StepReport) {
        for (i, v) in self.network.vertices.iter().enumerate() {
            self.pressure.insert(*v, attempt.p[i]);
        }
        self.injected += self.input.sources.iter().map(|s| s.rate).sum::<f64>() * dt;
        for (e, el) in self.network.elements.iter().enumerate() {
            *self.leaked_by_interface.entry(el.interface).or_insert(0.0) += attempt.leaked[e];
        }
        for (sink, v) in self.sinks.iter().zip(&attempt.sink_leaked) {
            *self
                .plane_leaked_by_interface
                .entry(sink.interface)
                .or_insert(0.0) += v;
        }
        let into_planes: f64 = attempt.sink_leaked.iter().sum();
        self.plane_leaked += into_planes;
        self.leaked += attempt.leaked.iter().sum::<f64>() + into_planes;
        self.drawn += attempt.drawn;
        self.time += dt;
        commit(&self.model, &mut self.state, self.time);
        // Most overstressed first, at most one per vertex: a break moves the tip and
        // unloads the bonds around it, so the others at its vertices wait for the next
        // equilibrium (breaking them together grew a side branch at ±60° beside the
        // tip's step forward, measured along the validation case's fracture).
        let mut at_vertex = std::collections::BTreeSet::new();
        let chosen: Vec<&Overstress> = over
            .iter()
            .filter(|o| {
                let vs = self.model.mesh.interfaces[o.interface].vertices;
                let free = vs.iter().all(|v| !at_vertex.contains(v));
                if free {
                    at_vertex.extend(vs);
                }
                free
            })
            .take(self.settings.max_breaks_per_step)
            .collect();
        let broken = chosen.len();
        if broken > 0 {
            // Breaking moves the elongation of a compressed spring (`break_interface`):
            // the content that changes in elements already in the network (a cohesive
            // zone failing in shear) is not pumped fluid, like the initial content of
            // joined ones.
            let before = self.stored();
            for o in chosen {
                apply_failure(
                    &self.model,
                    &mut self.state,
                    o,
                    self.model.rock.fracture_energy,
                    self.time,
                );
            }
            self.joined += self.stored() - before;
        }
        report.broken = broken;
        self.refresh_network();
        report.elements = self.network.elements.len();
    }
}

/// u = origin + alpha · du, in place: a displacement iterate along a correction.
fn displace(u: &mut [f64], origin: &[f64], du: &[f64], alpha: f64) {
    for ((u, a), d) in u.iter_mut().zip(origin).zip(du) {
        *u = a + alpha * d;
    }
}

/// p + α dp, no node below `floor`: a point of the Newton line search.
fn along(p: &[f64], dp: &[f64], alpha: f64, floor: f64) -> Vec<f64> {
    p.iter()
        .zip(dp)
        .map(|(a, d)| (a + alpha * d).max(floor))
        .collect()
}

/// Hydraulic width of an opening g with floor w_min, and its derivative:
/// w = w_min (1 + ln(1 + exp(g / w_min))), a smooth floor: w → w_min for a shut face,
/// w = g + w_min (to exp(−g/w_min)) for an open one. A kinked floor max(g, w_min) gives
/// Newton a wrong derivative at every shut tip end and stalls it (measured: the node
/// balance stuck at 6e-5 of the step's volume).
pub fn hydraulic_width(g: f64, w_min: f64) -> (f64, f64) {
    let x = g / w_min;
    let softplus = x.max(0.0) + (-x.abs()).exp().ln_1p();
    let sigmoid = if x >= 0.0 {
        1.0 / (1.0 + (-x).exp())
    } else {
        let e = x.exp();
        e / (1.0 + e)
    };
    (w_min * (1.0 + softplus), sigmoid)
}

/// Aperture added by dilation to faces offset by `x` in shear along a plane of dilation
/// angle ψ (`tan_psi` = tan ψ), and its derivative with respect to x, m:
/// tan ψ (√(x² + a²) − a), a rounded tan ψ |x| (at most tan ψ · a below it) whose slope
/// is continuous through x = 0, where the sign of the offset changes; `a` is the floor
/// width of the flow. Hydraulic only: the contact of the faces does not see it.
pub fn dilation_width(tan_psi: f64, x: f64, a: f64) -> (f64, f64) {
    let r = x.hypot(a);
    (tan_psi * (r - a), tan_psi * x / r)
}

/// Largest pressure change relative to the largest pressure.
fn relative_change(p: &[f64], q: &[f64]) -> f64 {
    let scale = p.iter().map(|v| v.abs()).fold(0.0, f64::max).max(1.0);
    p.iter()
        .zip(q)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
        / scale
}

/// How an attempt repeats a failed one at the same Δt before the step is cut
/// ([`Simulation::advance`]), in this order, each at most once per Δt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Retry {
    /// A first attempt, or one after a cut.
    None,
    /// Hold open the springs that cycle between open and in contact, or between stick
    /// and slip within the contact band.
    HoldOpen,
    /// Hold sliding the springs that slide in the rounded corner of their friction law
    /// within the contact band.
    HoldCorner,
    /// Take a full Newton step that flipped a spring between open and in contact and
    /// raised Σ|R|, instead of backtracking from it (`RELINEARISE_FLIPS`).
    Relinearise,
}

impl Retry {
    /// What a repeated attempt does, for `FailedAttempt::next`.
    fn describe(self) -> String {
        match self {
            Retry::None => "again".into(),
            Retry::HoldOpen => "again at the same Δt, holding open the springs that cycled".into(),
            Retry::HoldCorner => {
                "again at the same Δt, holding sliding the springs in the friction corner".into()
            }
            Retry::Relinearise => {
                "again at the same Δt, taking the Newton steps that flip a contact".into()
            }
        }
    }
}

/// Iterations a Newton attempt may take before the step is cut: failed attempts cost
/// more than half of all iterations of the M-vertex case at 60 (h = 0.5 m: 6.5 min at 60,
/// 4.3 min at 25, the same fracture at the end).
const NEWTON_MAX_ITERATIONS: usize = 25;

/// Opening past its committed damage, as a fraction of a zone's softening range g_c −
/// g_on, that makes a step be solved again with the damage raised (`raise_damage`).
const DAMAGE_TOLERANCE: f64 = 1e-3;

/// Repetitions of a step with raised damage before its state is taken as it is (the
/// rest of the damage then commits with the step).
const MAX_DAMAGE_ROUNDS: usize = 100;

/// Node-balance residual (relative to the step's volume) accepted when the Newton
/// correction has fallen to round-off: the widths come from a mechanical equilibrium
/// solved to 1e-10 of its load, which bounds how far the balance can be driven. The run's
/// balance error is at most the largest step's.
const ROUNDOFF_BALANCE: f64 = 1e-7;

/// Node-balance residual accepted from a Newton attempt that has used all its iterations
/// with a correction below the pressure tolerance, relative to the step's injected volume
/// or 1e-2 of the stored one when larger: the residual stalls at the mechanics' round-off,
/// measured 1.5e-8 of the step's volume (M-vertex case), 2.5e-9 and 4e-9 of the stored
/// volume (the validation case at Δt ≈ 2e-3 s and below, where it stopped at 17.6 s and
/// 9.1 s); cutting such a step only repeats the stall at smaller Δt. Each accepted step
/// adds at most this fraction of that volume to the run's balance error, which
/// summary.json reports.
const STALL_BALANCE: f64 = 1e-6;

/// The most a step that injects `injected` into a network storing `stored` (m² per unit
/// height) may leave unaccounted for: `STALL_BALANCE` of the larger of its injection and
/// 1e-2 of the stored volume. Every way the coupled iteration accepts a step keeps its
/// node residual within this, so it bounds the step's change of
/// [`Simulation::unaccounted`].
pub fn step_allowance(injected: f64, stored: f64) -> f64 {
    STALL_BALANCE * injected.max(1e-2 * stored).max(f64::MIN_POSITIVE)
}

/// Times an attempt that converged on its last iteration with held springs disagreeing
/// with their law is extended, and by how many iterations each time.
const REHOLD_EXTENSIONS: usize = 2;
const REHOLD_ITERATIONS: usize = 5;

/// Full Newton steps that flip a spring between open and in contact taken in a
/// relinearising attempt though they raise Σ|R| (`Simulation::iterate`; the attempt is
/// repeated so in `Simulation::advance`). Measured on the nine-cluster Texas two-step of
/// section 6.4 (Table 15), which stalled at 64.17 s with a bedding-plane spring going
/// open <-> in contact on alternate iterations: the compliance at the open spring misses
/// the contact the full step lands in, and backtracking keeps the iterate on the open
/// side. With at most two such steps in the repeated attempt the case completes its 96 s
/// from the start (418.9 m of fracture, balance 4.8e-9).
const RELINEARISE_FLIPS: usize = 2;

#[cfg(test)]
mod tests {
    use super::*;

    /// The step controller: an easy step lengthens Δt at once; a hard one keeps it, but
    /// only `KEPT_STEPS_TO_GROW` times in a row; a cut resets the count; a cascade of
    /// breaks halves Δt. Without the count a hard step keeps Δt for ever and the last
    /// assertion on the tenth hard step fails.
    #[test]
    fn a_step_length_kept_steps_in_a_row_is_tried_longer() {
        let settings = CouplingSettings {
            min_dt: 1e-6,
            ..CouplingSettings::default()
        };
        let hard = StepOutcome {
            dt: 1e-3,
            overstressed: 0,
            cuts: 0,
            iterations: EASY_ITERATIONS + 5,
        };
        let easy = StepOutcome {
            iterations: EASY_ITERATIONS,
            ..hard
        };
        assert_eq!(next_step_length(&settings, easy, 3), (1.5 * 1e-3, 0));
        let cut = StepOutcome { cuts: 1, ..hard };
        assert_eq!(
            next_step_length(&settings, cut, KEPT_STEPS_TO_GROW - 1),
            (1e-3, 0)
        );
        let cascade = StepOutcome {
            overstressed: settings.max_breaks_per_step + 1,
            ..hard
        };
        assert_eq!(next_step_length(&settings, cascade, 5), (0.5 * 1e-3, 0));
        let mut kept = 0;
        for n in 1..KEPT_STEPS_TO_GROW {
            let (dt, k) = next_step_length(&settings, hard, kept);
            assert_eq!((dt, k), (1e-3, n), "hard step {n}");
            kept = k;
        }
        assert_eq!(next_step_length(&settings, hard, kept), (1.5 * 1e-3, 0));
    }
}
