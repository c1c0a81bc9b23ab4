//! A scenario's run: the coupled simulation built from a validated [`Scenario`] and stepped
//! through its pumping schedule, with the per-step record and the end-of-run figures that
//! `fracnet run` writes (timeseries.csv, profile.csv, summary.json).
//!
//! Set-up, from the scenario:
//! - the mesh carries every natural fracture and bedding plane, a point at each cluster and
//!   each cluster's initial flaw as constraints; the flaw's interfaces are cut before the
//!   first step;
//! - every interface leaks off with the Dean coefficient of its own material (matrix,
//!   natural fracture or bedding plane: k, φ), the rock's total compressibility, the
//!   fracturing and reservoir fluids' viscosities;
//! - a 2D map view of thickness H injecting Q m³/s is a KGD-type fracture fed with Q/H per
//!   unit height: every volume below is per unit height times H;
//! - the clusters pumped in one step share one flow node (one wellbore pressure, no
//!   perforation friction yet): the total rate splits among them by that condition.

use crate::coupling::{
    CouplingError, CouplingSettings, HydraulicInput, SimState, Simulation, Source, StepReport,
};
use crate::flow::leakoff::{Leakoff, LeakoffProperties};
use crate::mechanics::{spring_kinematics, FailureMode, MechModel, MechState, Solver, Stress};
use crate::mesh::{ConstraintSegment, InterfaceTag, Mesh, MeshError};
use crate::output::maps::{MapData, MapSegment, MapTriangle};
use crate::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// Why a run could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("mesh: {0}")]
    Mesh(#[from] MeshError),
    #[error("cluster {name} at ({x:.3}, {y:.3}) m: its flaw found no mesh edge to cut")]
    NoFlaw { name: String, x: f64, y: f64 },
    #[error(
        "stopped at t = {time:.6} s: the fracture network reached the domain boundary at \
         ({x:.2}, {y:.2}) m, where the far-field loading no longer stands for the rock beyond; \
         enlarge the domain or shorten the pumping"
    )]
    ReachedBoundary { time: f64, x: f64, y: f64 },
    #[error("stopped at t = {time:.6} s: {source}")]
    Step {
        time: f64,
        #[source]
        source: CouplingError,
    },
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    #[error("stopped at t = {time:.6} s: {what} is {value} at ({x:.3}, {y:.3}) m ({place}): the solution broke down")]
    NotFinite {
        time: f64,
        what: &'static str,
        value: f64,
        place: String,
        x: f64,
        y: f64,
    },
    #[error(
        "stopped at t = {time:.6} s: the faces of interface {interface} at ({x:.3}, {y:.3}) m overlap by {overlap:.3e} m, beyond the contact penalty's reach ({limit:.1e} m): the solution broke down"
    )]
    Interpenetration {
        time: f64,
        interface: usize,
        x: f64,
        y: f64,
        overlap: f64,
        limit: f64,
    },
    #[error(
        "stopped at t = {time:.6} s: the volume balance |injected − stored − leaked| / injected drifted to {error:.3e}, past {limit:.0e}"
    )]
    BalanceDrift { time: f64, error: f64, limit: f64 },
}

/// Largest volume balance error a run may reach (DESIGN.md: 1e-6 of the injected volume).
pub const BALANCE_LIMIT: f64 = 1e-6;

/// Overlap of a broken interface's faces, as a fraction of the element size, beyond which
/// the contact penalty has failed: the penalty's own overlap under the far-field stress is
/// about 2 B0 σ / E ≈ 2e-5 of the element size (B0 = 1 % of it, σ / E ≈ 1e-3).
pub const OVERLAP_LIMIT: f64 = 1e-3;

/// The mutable state of a run (a checkpoint's content): the simulation's and the
/// driver's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunState {
    pub phase: usize,
    pub next_dt: f64,
    pub counters: Counters,
    pub max_pressure: Vec<f64>,
    pub sim: SimState,
}

/// One phase of the pumping schedule: [start, end) with the clusters fed and the total
/// rate (m³/s; zero in a shut-in).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Phase {
    pub step: usize,
    pub start: f64,
    pub end: f64,
    pub clusters: Vec<usize>,
    pub rate: f64,
}

/// The schedule as consecutive phases: each step's pumping, then its shut-in if any, then
/// a shut-in of the last step's clusters up to the scenario's end time.
pub fn phases(s: &Scenario) -> Vec<Phase> {
    let mut out = Vec::new();
    let mut t = 0.0;
    for (i, st) in s.schedule.iter().enumerate() {
        out.push(Phase {
            step: i,
            start: t,
            end: t + st.duration,
            clusters: st.clusters.clone(),
            rate: st.rate,
        });
        t += st.duration;
        if st.shut_in > 0.0 {
            out.push(Phase {
                step: i,
                start: t,
                end: t + st.shut_in,
                clusters: st.clusters.clone(),
                rate: 0.0,
            });
            t += st.shut_in;
        }
    }
    if let Some(last) = out.last().cloned() {
        if s.end_time > t * (1.0 + 1e-12) {
            out.push(Phase {
                step: last.step,
                start: t,
                end: s.end_time,
                clusters: last.clusters,
                rate: 0.0,
            });
        }
    }
    out.retain(|p| p.start < s.end_time * (1.0 - 1e-12));
    if let Some(p) = out.last_mut() {
        p.end = p.end.min(s.end_time);
    }
    out
}

/// A cluster's fracture at one instant.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ClusterState {
    pub name: String,
    /// Fluid volume in the cluster's fractures and leaked from them, m³.
    pub volume_m3: f64,
    /// Total length of the broken interfaces connected to the cluster, m.
    pub fracture_length_m: f64,
    /// Largest distance from the cluster to its fracture network, m.
    pub half_length_m: f64,
    /// Largest opening in the cluster's fractures, m.
    pub max_width_m: f64,
    /// Opening at the cluster, m.
    pub inlet_width_m: f64,
}

/// A row of timeseries.csv.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Record {
    pub time_s: f64,
    pub injected_m3: f64,
    pub stored_m3: f64,
    pub leaked_m3: f64,
    pub wellbore_pressure_pa: f64,
    pub net_pressure_pa: f64,
    pub half_length_m: f64,
    pub wellbore_width_m: f64,
    pub broken_interfaces: usize,
    pub dt_s: f64,
    pub rate_m3_s: f64,
    pub coupling_iterations: usize,
    pub mechanics_iterations: usize,
    pub cuts: usize,
    pub mass_balance_error: f64,
    pub clusters: Vec<ClusterState>,
}

/// What the stimulated network did to one natural fracture
/// (`ScenarioRun::natural_fracture_outcomes`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct NaturalFractureOutcome {
    pub touched: bool,
    pub opened: bool,
    pub crossed: bool,
    /// Network matrix fractures reach it from the left / right of its from → to line.
    #[serde(skip)]
    pub left: bool,
    #[serde(skip)]
    pub right: bool,
    /// Length of its own failed interfaces in the network, m.
    pub opened_length_m: f64,
    /// Of that, failed in tension and in shear, m (the rest were broken from the start).
    pub tensile_length_m: f64,
    pub shear_length_m: f64,
    /// Volume leaked through it per unit height, m²: through the faces of its opened
    /// interfaces and into its intact part where the network touched it.
    #[serde(skip)]
    pub leaked: f64,
}

impl NaturalFractureOutcome {
    pub fn arrested(&self) -> bool {
        self.touched && !self.opened && !self.crossed
    }
}

/// Coefficient of variation (population standard deviation over the mean) of `values`;
/// 0 for fewer than two values or a zero mean. Of the clusters' fracture lengths it says
/// how evenly they share the fluid (0: equally).
pub fn spread(values: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = values.collect();
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    if v.len() < 2 || mean == 0.0 {
        return 0.0;
    }
    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt() / mean
}

/// Treatment metrics of the stimulated network (the fractures connected to the clusters).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Treatment {
    /// Area of the convex hull of the stimulated network's vertices (map view), m².
    pub stimulated_area_m2: f64,
    /// Clusters whose main fracture turns by more than `KINK_DEG` from its initial flaw
    /// within `NEAR_WELLBORE_ELEMENTS` element sizes of the cluster.
    pub near_wellbore_tortuosity: usize,
    /// Length of the stimulated network within `NEAR_WELL_ELEMENTS` element sizes of a
    /// well's path and within `LONGITUDINAL_DEG` of its direction: fractures running
    /// along the well, m.
    pub longitudinal_length_m: f64,
    pub clusters: Vec<ClusterTreatment>,
}

/// Treatment metrics of one cluster's fracture network.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ClusterTreatment {
    pub name: String,
    /// Fractured length × thickness, m².
    pub fractured_area_m2: f64,
    /// Length with mean opening above the effective (propped) width × thickness, m².
    pub effective_area_m2: f64,
    /// 1 − effective / fractured.
    pub unpropped_fraction: f64,
    /// Largest turn of a wing's chord, from the cluster to the point
    /// `NEAR_WELLBORE_ELEMENTS` element sizes along it, from the flaw's line, degrees.
    pub near_wellbore_turn_deg: f64,
}

/// The near-wellbore region, in element sizes along each wing (a chord over several
/// elements sees the fracture's course, not the mesh's zigzag).
pub const NEAR_WELLBORE_ELEMENTS: f64 = 5.0;
/// A turn of the near-wellbore chord beyond this counts as tortuosity, degrees.
pub const KINK_DEG: f64 = 30.0;
/// Distance from a well's path, in element sizes, within which a fracture is near it.
pub const NEAR_WELL_ELEMENTS: f64 = 2.0;
/// Largest angle to the well's direction of a longitudinal fracture element, degrees.
pub const LONGITUDINAL_DEG: f64 = 30.0;

/// Acute angle between the lines along a and b, degrees.
fn line_angle(a: [f64; 2], b: [f64; 2]) -> f64 {
    let cross = a[0] * b[1] - a[1] * b[0];
    let dot = a[0] * b[0] + a[1] * b[1];
    let t = cross.abs().atan2(dot.abs()).to_degrees();
    if t.is_finite() {
        t
    } else {
        0.0
    }
}

/// Area of the convex hull of `points` (Andrew's monotone chain), m².
pub fn convex_hull_area(points: &[[f64; 2]]) -> f64 {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return 0.0;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    let n = hull.len();
    0.5 * (0..n)
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        .abs()
}

/// Counters of the whole run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    pub time_steps: usize,
    pub picard_iterations: usize,
    pub mechanics_iterations: usize,
    pub cuts: usize,
}

/// A scenario being run.
pub struct ScenarioRun {
    pub scenario: Scenario,
    pub sim: Simulation,
    /// Mesh vertex of each cluster.
    pub cluster_vertices: Vec<u32>,
    pub phases: Vec<Phase>,
    /// Index of the phase in force.
    pub phase: usize,
    pub counters: Counters,
    /// Largest wellbore pressure seen, per well, Pa.
    pub max_pressure: Vec<f64>,
    next_dt: f64,
}

/// The smallest far-field principal compression, Pa.
pub fn smallest_compression(s: &Scenario) -> f64 {
    let centre = 0.5 * (s.sxx + s.syy);
    let radius = (0.25 * (s.sxx - s.syy).powi(2) + s.sxy * s.sxy).sqrt();
    centre - radius
}

/// Plane-strain modulus across a fracture opening against the smallest far-field
/// compression of `s`: E' = 1 / (a · S' a), a = (c², s², cs) of that direction's unit
/// normal, S' the rock's plane-strain compliance (isotropic: E / (1 − ν²)), Pa.
pub fn opening_modulus(s: &Scenario) -> f64 {
    let major = 0.5 * (2.0 * s.sxy).atan2(s.sxx - s.syy);
    let (sn, cs) = (major + std::f64::consts::FRAC_PI_2).sin_cos();
    let a = [cs * cs, sn * sn, cs * sn];
    let c = s.elasticity.plane_strain_compliance();
    let mut e = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            e += a[i] * c[i][j] * a[j];
        }
    }
    1.0 / e
}

/// Numerical floor of the hydraulic width when the scenario gives none, m: shut and barely
/// open elements keep w³ ≥ (10 µm)³ (the material floor √(12 k) of shale, ~nm, would leave
/// the pressure of shut elements undetermined to round-off).
pub const DEFAULT_MIN_WIDTH: f64 = 1e-5;

impl ScenarioRun {
    /// Builds the mesh, the model and the simulation of `s`.
    pub fn new(s: &Scenario) -> Result<Self, RunError> {
        let mut spec = s.mesh_spec();
        let flaws: Vec<([f64; 2], [f64; 2])> = s.clusters.iter().map(|c| c.flaw()).collect();
        spec.constraints
            .extend(flaws.iter().map(|&(from, to)| ConstraintSegment {
                from,
                to,
                tag: InterfaceTag::Matrix,
            }));
        let mesh = Mesh::build(&spec)?;
        let cluster_vertices: Vec<u32> = s
            .clusters
            .iter()
            .map(|c| mesh.nearest_vertex(c.at) as u32)
            .collect();
        let model = MechModel::new(
            mesh,
            s.rock(),
            Stress::from_compressive(s.sxx, s.syy, s.sxy),
            s.mechanics,
        );
        let mut state = MechState::initial(&model);
        let tol = 1e-6 * s.element_size;
        for (c, (a, b)) in s.clusters.iter().zip(&flaws) {
            let cut = state.precut_where(&model, |k| {
                let itf = &model.mesh.interfaces[k];
                itf.vertices.iter().all(|&v| {
                    crate::mesh::geometry::point_segment_distance(
                        model.mesh.vertices[v as usize],
                        *a,
                        *b,
                    ) <= tol
                })
            });
            if cut.is_empty() {
                return Err(RunError::NoFlaw {
                    name: c.name.clone(),
                    x: c.at[0],
                    y: c.at[1],
                });
            }
        }
        let props = |k: f64, phi: f64| {
            Leakoff::Dean(LeakoffProperties {
                permeability: k,
                porosity: phi,
                total_compressibility: s.compressibility,
                fluid_viscosity: s.viscosity,
                reservoir_viscosity: s.reservoir_viscosity,
            })
        };
        let leakoff = model
            .mesh
            .interfaces
            .iter()
            .map(|i| match i.tag {
                InterfaceTag::Matrix => props(s.matrix.permeability, s.matrix.porosity),
                InterfaceTag::NaturalFracture(j) => {
                    let p = &s.natural_fractures[j as usize].2;
                    props(p.permeability, p.porosity)
                }
                InterfaceTag::BeddingPlane(_) => match &s.bedding_properties {
                    Some(p) => props(p.permeability, p.porosity),
                    None => Leakoff::None,
                },
            })
            .collect::<Vec<_>>();
        // Natural fractures and bedding planes are permeable planes (eq. 2.8).
        let plane_apertures = model
            .mesh
            .interfaces
            .iter()
            .zip(&leakoff)
            .map(|(i, lk)| match (i.tag, lk) {
                (InterfaceTag::Matrix, _) => 0.0,
                (_, Leakoff::Dean(p)) => (12.0 * p.permeability).sqrt(),
                _ => 0.0,
            })
            .collect();
        let w_ini = (12.0 * s.matrix.permeability).sqrt();
        let ph = phases(s);
        let input = HydraulicInput {
            sources: Vec::new(),
            viscosity: s.viscosity,
            pore_pressure: s.pore_pressure,
            leakoff,
            min_width: w_ini.max(s.min_width),
            plane_apertures,
        };
        let settings = CouplingSettings {
            relaxation: s.picard_relaxation,
            tolerance: s.picard_tolerance,
            max_dt: s.max_time_step,
            min_dt: (s.end_time * 1e-8).max(1e-9),
            ..CouplingSettings::default()
        };
        let mut sim = Simulation::new(model, state, Solver::new(s.solver), input, settings);
        let mut run = Self {
            scenario: s.clone(),
            sim: {
                if !ph.is_empty() {
                    sim.set_sources(sources_of(&ph, 0, &cluster_vertices, s.thickness));
                }
                sim
            },
            cluster_vertices,
            max_pressure: vec![s.pore_pressure; s.wells.len()],
            phases: ph,
            phase: 0,
            counters: Counters::default(),
            next_dt: (s.max_time_step).min(s.end_time / 200.0),
        };
        run.next_dt = run.next_dt.max(run.sim.settings.min_dt);
        Ok(run)
    }

    /// The state's guards, after each step: every displacement and fluid pressure finite,
    /// no broken interface's faces overlapping beyond `OVERLAP_LIMIT` of the element size,
    /// the volume balance within `BALANCE_LIMIT`. The first that fails is the error,
    /// with what, where and when.
    pub fn check_guards(&self) -> Result<(), RunError> {
        let time = self.sim.time;
        let mesh = &self.sim.model.mesh;
        if let Some((i, &v)) = self
            .sim
            .state
            .u
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            let [x, y] = mesh.node_position(i / 2);
            return Err(RunError::NotFinite {
                time,
                what: if i % 2 == 0 {
                    "the x displacement"
                } else {
                    "the y displacement"
                },
                value: v,
                place: format!("node {} of triangle {}", i / 2 % 3, i / 6),
                x,
                y,
            });
        }
        if let Some((&vertex, &p)) = self.sim.pressure.iter().find(|(_, p)| !p.is_finite()) {
            let [x, y] = mesh.vertices[vertex as usize];
            return Err(RunError::NotFinite {
                time,
                what: "the fluid pressure",
                value: p,
                place: format!("vertex {vertex}"),
                x,
                y,
            });
        }
        let limit = OVERLAP_LIMIT * self.scenario.element_size;
        for e in &self.sim.network.elements {
            let k = e.interface as usize;
            for s in [2 * k, 2 * k + 1] {
                let g = self.opening(s);
                if g < -limit {
                    let v = mesh.interfaces[k].vertices[s - 2 * k];
                    let [x, y] = mesh.vertices[v as usize];
                    return Err(RunError::Interpenetration {
                        time,
                        interface: k,
                        x,
                        y,
                        overlap: -g,
                        limit,
                    });
                }
            }
        }
        let error = self.sim.balance_error();
        if error.is_nan() || error > BALANCE_LIMIT {
            return Err(RunError::BalanceDrift {
                time,
                error,
                limit: BALANCE_LIMIT,
            });
        }
        Ok(())
    }

    /// The run's mutable state, for a checkpoint.
    pub fn save_state(&self) -> RunState {
        RunState {
            phase: self.phase,
            next_dt: self.next_dt,
            counters: self.counters,
            max_pressure: self.max_pressure.clone(),
            sim: self.sim.save_state(),
        }
    }

    /// The run of `s` continued from a checkpoint's state: the model is built again from
    /// the scenario (the same mesh and flaws: both are seeded), then the state replaces
    /// the initial one.
    pub fn restore(s: &Scenario, state: RunState) -> Result<Self, RunError> {
        let mut run = Self::new(s)?;
        if state.phase >= run.phases.len().max(1)
            || state.max_pressure.len() != run.max_pressure.len()
            || state.sim.state.springs.len() != run.sim.state.springs.len()
            || state.sim.state.u.len() != run.sim.state.u.len()
        {
            return Err(RunError::Checkpoint(
                "the checkpoint does not fit this scenario's model (another mesh or schedule)"
                    .into(),
            ));
        }
        run.phase = state.phase;
        run.next_dt = state.next_dt;
        run.counters = state.counters;
        run.max_pressure = state.max_pressure;
        let sources = if run.phase < run.phases.len() {
            sources_of(&run.phases, run.phase, &run.cluster_vertices, s.thickness)
        } else {
            Vec::new()
        };
        run.sim
            .restore(state.sim, sources)
            .map_err(|e| RunError::Checkpoint(format!("the solver could not be rebuilt: {e}")))?;
        Ok(run)
    }

    /// Whether the run has reached its end time.
    pub fn finished(&self) -> bool {
        self.sim.time >= self.scenario.end_time * (1.0 - 1e-12) || self.phases.is_empty()
    }

    /// Advances one time step, ending exactly on phase boundaries.
    pub fn step(&mut self) -> Result<(StepReport, Record), RunError> {
        let t = self.sim.time;
        if let Some([x, y]) = self.boundary_reached() {
            return Err(RunError::ReachedBoundary { time: t, x, y });
        }
        while self.phase + 1 < self.phases.len() && t >= self.phases[self.phase].end * (1.0 - 1e-12)
        {
            self.phase += 1;
            self.sim.set_sources(sources_of(
                &self.phases,
                self.phase,
                &self.cluster_vertices,
                self.scenario.thickness,
            ));
        }
        let end = self.phases[self.phase].end;
        let mut dt = self.next_dt.min(end - t);
        // Do not leave a sliver of a step before the boundary.
        if end - t - dt < 0.25 * dt {
            dt = end - t;
        }
        let rep = self
            .sim
            .advance(dt)
            .map_err(|source| RunError::Step { time: t, source })?;
        self.next_dt = rep.next_dt;
        self.counters.time_steps += 1;
        self.counters.picard_iterations += rep.total_iterations;
        self.counters.mechanics_iterations += rep.mechanics_iterations;
        self.counters.cuts += rep.cuts;
        self.check_guards()?;
        let rec = self.record(&rep);
        let well = self.scenario.clusters[self.phases[self.phase].clusters[0]].well;
        self.max_pressure[well] = self.max_pressure[well].max(rec.wellbore_pressure_pa);
        Ok((rep, rec))
    }

    /// The rate in force, m³/s.
    pub fn rate(&self) -> f64 {
        self.phases.get(self.phase).map_or(0.0, |p| p.rate)
    }

    /// Wellbore pressure of the clusters in force, Pa.
    pub fn wellbore_pressure(&self) -> f64 {
        if self.sim.input.sources.is_empty() {
            return self.scenario.pore_pressure;
        }
        self.sim.source_pressure(0)
    }

    fn record(&self, rep: &StepReport) -> Record {
        let h = self.scenario.thickness;
        let clusters = self.cluster_states();
        let p = self.wellbore_pressure();
        Record {
            time_s: self.sim.time,
            injected_m3: self.sim.injected * h,
            stored_m3: self.sim.stored_pumped() * h,
            leaked_m3: self.sim.leaked * h,
            wellbore_pressure_pa: p,
            net_pressure_pa: p - smallest_compression(&self.scenario),
            half_length_m: clusters.iter().map(|c| c.half_length_m).fold(0.0, f64::max),
            wellbore_width_m: clusters.iter().map(|c| c.inlet_width_m).fold(0.0, f64::max),
            broken_interfaces: self.sim.state.failures.iter().flatten().count(),
            dt_s: rep.dt,
            rate_m3_s: self.rate(),
            coupling_iterations: rep.total_iterations,
            mechanics_iterations: rep.mechanics_iterations,
            cuts: rep.cuts,
            mass_balance_error: self.sim.balance_error(),
            clusters,
        }
    }

    /// Opening of spring s (both faces), m.
    fn opening(&self, s: usize) -> f64 {
        spring_kinematics(&self.sim.model, &self.sim.state, &self.sim.state.u, s).0
    }

    /// Interfaces of the fracture network reached from vertex `v` through broken (or
    /// softening) interfaces.
    pub fn component(&self, v: u32) -> Vec<usize> {
        let mesh = &self.sim.model.mesh;
        let by_vertex = self.fractured_by_vertex();
        let mut seen_v = BTreeSet::from([v]);
        let mut seen_k = BTreeSet::new();
        let mut stack = vec![v];
        while let Some(x) = stack.pop() {
            for &k in by_vertex.get(&x).map_or(&[][..], |v| v.as_slice()) {
                if seen_k.insert(k) {
                    for &y in &mesh.interfaces[k].vertices {
                        if seen_v.insert(y) {
                            stack.push(y);
                        }
                    }
                }
            }
        }
        seen_k.into_iter().collect()
    }

    /// The broken (or softening) interfaces at each vertex.
    fn fractured_by_vertex(&self) -> BTreeMap<u32, Vec<usize>> {
        let mut by_vertex: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        for (k, itf) in self.sim.model.mesh.interfaces.iter().enumerate() {
            if self.is_fractured(k) {
                for &x in &itf.vertices {
                    by_vertex.entry(x).or_default().push(k);
                }
            }
        }
        by_vertex
    }

    fn is_fractured(&self, k: usize) -> bool {
        self.sim.state.failures[k].is_some() || self.sim.state.springs[2 * k].cohesive.is_some()
    }

    /// The fracture of each cluster now.
    pub fn cluster_states(&self) -> Vec<ClusterState> {
        let mesh = &self.sim.model.mesh;
        let h = self.scenario.thickness;
        self.scenario
            .clusters
            .iter()
            .zip(&self.cluster_vertices)
            .map(|(c, &v)| {
                let comp = self.component(v);
                let mut st = ClusterState {
                    name: c.name.clone(),
                    volume_m3: 0.0,
                    fracture_length_m: 0.0,
                    half_length_m: 0.0,
                    max_width_m: 0.0,
                    inlet_width_m: 0.0,
                };
                let mut inlet = (0.0, 0usize);
                for &k in &comp {
                    let itf = &mesh.interfaces[k];
                    st.fracture_length_m += itf.length;
                    let g = [self.opening(2 * k), self.opening(2 * k + 1)];
                    st.volume_m3 += 0.5 * itf.length * (g[0].max(0.0) + g[1].max(0.0)) * h;
                    st.volume_m3 += self
                        .sim
                        .leaked_by_interface
                        .get(&(k as u32))
                        .unwrap_or(&0.0)
                        * h;
                    for j in 0..2 {
                        let x = mesh.vertices[itf.vertices[j] as usize];
                        let d = ((x[0] - c.at[0]).powi(2) + (x[1] - c.at[1]).powi(2)).sqrt();
                        st.half_length_m = st.half_length_m.max(d);
                        st.max_width_m = st.max_width_m.max(g[j]);
                        if itf.vertices[j] == v {
                            // A shut fracture in contact has a slightly negative gap
                            // (the penalty's overlap): its width is zero.
                            inlet.0 += g[j].max(0.0);
                            inlet.1 += 1;
                        }
                    }
                }
                st.inlet_width_m = inlet.0 / inlet.1.max(1) as f64;
                st
            })
            .collect()
    }

    /// Fluid pressure of each interface, Pa: the mean of its two vertices' on the fluid
    /// network, the pore pressure elsewhere.
    pub fn interface_pressures(&self) -> Vec<f64> {
        let pore = self.scenario.pore_pressure;
        let mut out = vec![pore; self.sim.model.mesh.interfaces.len()];
        for e in &self.sim.network.elements {
            let itf = &self.sim.model.mesh.interfaces[e.interface as usize];
            let [a, b] = itf
                .vertices
                .map(|v| self.sim.vertex_pressure(v).unwrap_or(pore));
            out[e.interface as usize] = 0.5 * (a + b);
        }
        out
    }

    /// Pressure and opening along the main fracture of each cluster: from the cluster, each
    /// wing follows the broken interface best aligned with its current direction; the first
    /// wing has s < 0, the second s > 0. Rows (cluster, s, x, y, pressure, width).
    pub fn profiles(&self) -> Vec<crate::output::tables::ProfileRow> {
        let mesh = &self.sim.model.mesh;
        let by_vertex = self.fractured_by_vertex();
        let pressure = |v: u32| {
            self.sim
                .vertex_pressure(v)
                .unwrap_or(self.scenario.pore_pressure)
        };
        // Mean opening at vertex v over the fractured interfaces touching it.
        let width_at = |v: u32| {
            let ks = by_vertex.get(&v).map_or(&[][..], |x| x.as_slice());
            let mut sum = 0.0;
            for &k in ks {
                let j = if mesh.interfaces[k].vertices[0] == v {
                    0
                } else {
                    1
                };
                sum += self.opening(2 * k + j).max(0.0);
            }
            sum / ks.len().max(1) as f64
        };
        let mut rows = Vec::new();
        for (c, &v0) in self.scenario.clusters.iter().zip(&self.cluster_vertices) {
            let starts: Vec<usize> = by_vertex.get(&v0).cloned().unwrap_or_default();
            let mut wings: Vec<Vec<(f64, u32)>> = Vec::new();
            let mut used = BTreeSet::new();
            for &k0 in &starts {
                if wings.len() == 2 || used.contains(&k0) {
                    continue;
                }
                let mut wing = Vec::new();
                let (mut v, mut k, mut s) = (v0, k0, 0.0);
                loop {
                    used.insert(k);
                    let itf = &mesh.interfaces[k];
                    let next = if itf.vertices[0] == v {
                        itf.vertices[1]
                    } else {
                        itf.vertices[0]
                    };
                    s += itf.length;
                    wing.push((s, next));
                    let (a, b) = (mesh.vertices[v as usize], mesh.vertices[next as usize]);
                    let dir = [(b[0] - a[0]) / itf.length, (b[1] - a[1]) / itf.length];
                    let best = by_vertex
                        .get(&next)
                        .into_iter()
                        .flatten()
                        .filter(|&&kk| !used.contains(&kk))
                        .map(|&kk| {
                            let o = &mesh.interfaces[kk];
                            let far = if o.vertices[0] == next {
                                o.vertices[1]
                            } else {
                                o.vertices[0]
                            };
                            let f = mesh.vertices[far as usize];
                            let cos = ((f[0] - b[0]) * dir[0] + (f[1] - b[1]) * dir[1]) / o.length;
                            (cos, kk)
                        })
                        .filter(|(cos, _)| *cos > 0.0)
                        .max_by(|a, b| a.0.total_cmp(&b.0));
                    match best {
                        Some((_, kk)) => {
                            v = next;
                            k = kk;
                        }
                        None => break,
                    }
                }
                wings.push(wing);
            }
            let mut pts: Vec<(f64, u32)> = Vec::new();
            if let Some(w) = wings.first() {
                pts.extend(w.iter().rev().map(|&(s, v)| (-s, v)));
            }
            pts.push((0.0, v0));
            if let Some(w) = wings.get(1) {
                pts.extend(w.iter().copied());
            }
            if starts.is_empty() {
                pts.clear();
            }
            for (s, v) in pts {
                let x = mesh.vertices[v as usize];
                rows.push((c.name.clone(), s, x[0], x[1], pressure(v), width_at(v)));
            }
        }
        rows
    }

    /// What the maps show now: the broken interfaces (with their fluid pressure when they
    /// are in the flow network, and mean opening), the triangles' stresses (compression
    /// positive), the wells and the clusters.
    pub fn map_data(&self) -> MapData {
        let mesh = &self.sim.model.mesh;
        let in_network: BTreeSet<u32> = self
            .sim
            .network
            .elements
            .iter()
            .map(|e| e.interface)
            .collect();
        let pressures = self.interface_pressures();
        let segments = (0..mesh.interfaces.len())
            .filter(|&k| self.is_fractured(k))
            .map(|k| {
                let itf = &mesh.interfaces[k];
                let [a, b] = itf.vertices.map(|v| mesh.vertices[v as usize]);
                let pressure_pa = in_network.contains(&(k as u32)).then(|| pressures[k]);
                MapSegment {
                    a,
                    b,
                    mode: self.sim.state.failures[k].map_or(FailureMode::Tensile, |f| f.mode),
                    pressure_pa,
                    opening_m: 0.5 * (self.opening(2 * k) + self.opening(2 * k + 1)).max(0.0),
                }
            })
            .collect();
        let triangles = mesh
            .triangles
            .iter()
            .enumerate()
            .map(|(t, tri)| {
                let s = self.sim.model.element_stress(&self.sim.state.u, t);
                MapTriangle {
                    corners: tri.map(|v| mesh.vertices[v as usize]),
                    sxx_pa: -s.xx,
                    syy_pa: -s.yy,
                }
            })
            .collect();
        MapData {
            domain: [self.scenario.width, self.scenario.height],
            segments,
            triangles,
            weaknesses: self
                .scenario
                .natural_fractures
                .iter()
                .map(|(a, b, _)| (*a, *b))
                .chain(self.scenario.bedding_planes.iter().copied())
                .collect(),
            wells: self.scenario.wells.iter().map(|w| w.path.clone()).collect(),
            clusters: self.scenario.clusters.iter().map(|c| c.at).collect(),
            far_field_pa: [
                -self.sim.model.initial_stress.xx,
                -self.sim.model.initial_stress.yy,
            ],
            effective_width_m: self.scenario.effective_width,
            name: self.scenario.name.clone(),
            time_s: self.sim.time,
        }
    }

    /// A vertex on the domain boundary touched by an interface that broke (or softens)
    /// during the run, if any; flaws and natural fractures cut before it do not count.
    pub fn boundary_reached(&self) -> Option<[f64; 2]> {
        let mesh = &self.sim.model.mesh;
        let (w, h) = (self.scenario.width, self.scenario.height);
        let tol = 1e-9 * w.max(h);
        let on_boundary =
            |p: [f64; 2]| p[0] <= tol || p[1] <= tol || p[0] >= w - tol || p[1] >= h - tol;
        (0..mesh.interfaces.len())
            .filter(|&k| match self.sim.state.failures[k] {
                Some(f) => f.mode != FailureMode::Initial,
                None => self.sim.state.springs[2 * k].cohesive.is_some(),
            })
            .flat_map(|k| mesh.interfaces[k].vertices)
            .map(|v| mesh.vertices[v as usize])
            .find(|&p| on_boundary(p))
    }

    /// Fracture length by failure mode (tensile, shear, initial flaw), m.
    /// What happened to each natural fracture, from the fractured interfaces connected to
    /// a cluster (the stimulated network):
    /// - `opened`: interfaces of the natural fracture itself failed (in tension or shear)
    ///   and belong to that network — fluid entered it and it failed along its length;
    /// - `crossed`: matrix fractures of the network reach its line from both sides;
    /// - `arrested`: the network reaches it, from one side only, without opening it;
    /// - `untouched`: the network does not reach it.
    ///
    /// A fracture may be both opened and crossed.
    pub fn natural_fracture_outcomes(&self) -> Vec<NaturalFractureOutcome> {
        let mesh = &self.sim.model.mesh;
        let mut network: BTreeSet<usize> = BTreeSet::new();
        for &v in &self.cluster_vertices {
            network.extend(self.component(v));
        }
        let n = self.scenario.natural_fractures.len();
        let mut out = vec![NaturalFractureOutcome::default(); n];
        // The natural fractures whose chain passes through each vertex.
        let mut on: BTreeMap<u32, BTreeSet<usize>> = BTreeMap::new();
        for itf in &mesh.interfaces {
            if let InterfaceTag::NaturalFracture(j) = itf.tag {
                for v in itf.vertices {
                    on.entry(v).or_default().insert(j as usize);
                }
            }
        }
        let none = BTreeSet::new();
        let on_at = |v: u32| on.get(&v).unwrap_or(&none);
        for &k in &network {
            let itf = &mesh.interfaces[k];
            match itf.tag {
                InterfaceTag::NaturalFracture(j) => {
                    let o = &mut out[j as usize];
                    o.touched = true;
                    if let Some(f) = &self.sim.state.failures[k] {
                        o.opened_length_m += itf.length;
                        match f.mode {
                            FailureMode::Tensile => o.tensile_length_m += itf.length,
                            FailureMode::Shear => o.shear_length_m += itf.length,
                            FailureMode::Initial => {}
                        }
                    }
                }
                _ => {
                    // A network edge with one end on a natural fracture: which side of
                    // its line the other end lies on.
                    for e in 0..2 {
                        let far = on_at(itf.vertices[1 - e]);
                        for &j in on_at(itf.vertices[e]).iter().filter(|j| !far.contains(j)) {
                            let (a, b, _) = &self.scenario.natural_fractures[j];
                            let p = mesh.vertices[itf.vertices[1 - e] as usize];
                            let side =
                                (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
                            let o = &mut out[j];
                            o.touched = true;
                            if side > 0.0 {
                                o.left = true;
                            } else if side < 0.0 {
                                o.right = true;
                            }
                        }
                    }
                }
            }
        }
        let leaks = [
            &self.sim.leaked_by_interface,
            &self.sim.plane_leaked_by_interface,
        ];
        for (&k, v) in leaks.into_iter().flatten() {
            if let InterfaceTag::NaturalFracture(j) = mesh.interfaces[k as usize].tag {
                out[j as usize].leaked += v;
            }
        }
        for o in &mut out {
            o.opened = o.opened_length_m > 0.0;
            o.crossed = o.left && o.right;
        }
        out
    }

    /// The treatment metrics of the current state ([`Treatment`]).
    pub fn treatment(&self) -> Treatment {
        let s = &self.scenario;
        let mesh = &self.sim.model.mesh;
        let h = s.element_size;
        let profile = self.profiles();
        let mut out = Treatment::default();
        let mut network: BTreeSet<usize> = BTreeSet::new();
        for (c, &v) in s.clusters.iter().zip(&self.cluster_vertices) {
            let comp = self.component(v);
            let (mut length, mut wide) = (0.0, 0.0);
            for &k in &comp {
                let l = mesh.interfaces[k].length;
                length += l;
                if 0.5 * (self.opening(2 * k) + self.opening(2 * k + 1)) > s.effective_width {
                    wide += l;
                }
            }
            network.extend(comp);
            let axis = {
                let (a, b) = c.flaw();
                [b[0] - a[0], b[1] - a[1]]
            };
            let reach = NEAR_WELLBORE_ELEMENTS * h;
            let mut turn: f64 = 0.0;
            for wing in [1.0, -1.0] {
                let end = profile
                    .iter()
                    .filter(|r| r.0 == c.name && r.1 * wing > 0.0 && r.1.abs() <= reach * 1.0001)
                    .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()));
                if let Some(r) = end {
                    turn = turn.max(line_angle(axis, [r.2 - c.at[0], r.3 - c.at[1]]));
                }
            }
            out.near_wellbore_tortuosity += usize::from(turn > KINK_DEG);
            out.clusters.push(ClusterTreatment {
                name: c.name.clone(),
                fractured_area_m2: length * s.thickness,
                effective_area_m2: wide * s.thickness,
                unpropped_fraction: if length > 0.0 {
                    1.0 - wide / length
                } else {
                    0.0
                },
                near_wellbore_turn_deg: turn,
            });
        }
        let points: Vec<[f64; 2]> = network
            .iter()
            .flat_map(|&k| mesh.interfaces[k].vertices)
            .map(|v| mesh.vertices[v as usize])
            .collect();
        out.stimulated_area_m2 = convex_hull_area(&points);
        for &k in &network {
            let [a, b] = mesh.interfaces[k]
                .vertices
                .map(|v| mesh.vertices[v as usize]);
            let along = s.wells.iter().any(|w| {
                w.path.windows(2).any(|seg| {
                    let near = [a, b].iter().all(|&p| {
                        crate::mesh::geometry::point_segment_distance(p, seg[0], seg[1])
                            <= NEAR_WELL_ELEMENTS * h
                    });
                    near && line_angle(
                        [b[0] - a[0], b[1] - a[1]],
                        [seg[1][0] - seg[0][0], seg[1][1] - seg[0][1]],
                    ) < LONGITUDINAL_DEG
                })
            });
            if along {
                out.longitudinal_length_m += mesh.interfaces[k].length;
            }
        }
        out
    }

    pub fn lengths_by_mode(&self) -> (f64, f64, f64) {
        let mesh = &self.sim.model.mesh;
        let mut out = (0.0, 0.0, 0.0);
        for (k, f) in self.sim.state.failures.iter().enumerate() {
            if let Some(f) = f {
                let l = mesh.interfaces[k].length;
                match f.mode {
                    FailureMode::Tensile => out.0 += l,
                    FailureMode::Shear => out.1 += l,
                    FailureMode::Initial => out.2 += l,
                }
            }
        }
        out
    }

    /// Length of broken interfaces whose mean opening exceeds `w`, m; and the total.
    pub fn length_wider_than(&self, w: f64) -> (f64, f64) {
        let mesh = &self.sim.model.mesh;
        let mut out = (0.0, 0.0);
        for k in 0..mesh.interfaces.len() {
            if self.sim.state.failures[k].is_some() {
                let l = mesh.interfaces[k].length;
                out.1 += l;
                if 0.5 * (self.opening(2 * k) + self.opening(2 * k + 1)) > w {
                    out.0 += l;
                }
            }
        }
        out
    }
}

/// The flow sources of a phase: its clusters as one group sharing one node, fed with the
/// phase's rate per unit height.
/// The injection sources of phase `i`: its own clusters first (one group, sharing the
/// wellbore pressure, with the phase's rate), then the clusters of each earlier step not
/// pumped now, a closed group per step at zero rate. An earlier stage's fractures keep
/// their fluid (less what leaks off), their pressure and their stress shadow while later
/// stages pump; without the closed groups they left the network, and their fluid with
/// them. A cluster pumped in several earlier steps belongs to the latest.
fn sources_of(phases: &[Phase], i: usize, cluster_vertices: &[u32], thickness: f64) -> Vec<Source> {
    let p = &phases[i];
    let mut out = vec![Source {
        vertices: p.clusters.iter().map(|&c| cluster_vertices[c]).collect(),
        rate: p.rate / thickness,
    }];
    let mut taken: BTreeSet<usize> = p.clusters.iter().copied().collect();
    let mut last_step = None;
    for q in phases[..i].iter().rev() {
        if Some(q.step) == last_step || q.step == p.step {
            continue;
        }
        last_step = Some(q.step);
        let closed: Vec<u32> = q
            .clusters
            .iter()
            .filter(|&&c| taken.insert(c))
            .map(|&c| cluster_vertices[c])
            .collect();
        if !closed.is_empty() {
            out.push(Source {
                vertices: closed,
                rate: 0.0,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The convex hull's area of a square with interior points is the square's; of a
    /// triangle, half the base times the height; of collinear points, zero.
    #[test]
    fn convex_hull_areas() {
        let square = [
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 2.0],
            [0.0, 2.0],
            [1.0, 1.0],
            [0.5, 1.5],
        ];
        assert!((convex_hull_area(&square) - 4.0).abs() < 1e-12);
        assert!((convex_hull_area(&[[0.0, 0.0], [4.0, 0.0], [1.0, 3.0]]) - 6.0).abs() < 1e-12);
        assert_eq!(convex_hull_area(&[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]), 0.0);
        assert!((line_angle([1.0, 0.0], [-1.0, 1.0]) - 45.0).abs() < 1e-12);
        assert!((line_angle([0.0, 1.0], [0.0, -3.0])).abs() < 1e-12);
    }

    /// Sequential staging: while the second step pumps C2, the first step's fracture (C1,
    /// closed at zero rate) keeps its fluid: its content (stored plus leaked through its
    /// faces, `ClusterState::volume_m3`) stays within 2 % of what it was when its step
    /// ended (measured: +0.65 %; the content is taken from the mechanical openings, while
    /// the flow conserves the hydraulic widths, which add the floor width of shut
    /// elements, and the fluid lag draws pore fluid in at the tips), it keeps a pressure
    /// above the closure stress, and the whole run's volume balance holds at every step.
    /// Before, the first fracture left the network when its step ended: its pressure
    /// load vanished at once and this case stopped at 0.5 s (the mechanics could not
    /// converge).
    #[test]
    fn an_earlier_stage_keeps_its_fluid_while_a_later_one_pumps() {
        let smoke = include_str!("../../../scenarios/smoke.toml");
        let text = smoke
            .replace(
                r#"clusters = [{ name = "C1", at = [20.0, 20.0] }]"#,
                r#"clusters = [{ name = "C1", at = [14.0, 20.0] }, { name = "C2", at = [26.0, 20.0] }]"#,
            )
            .replace(
                "refine = [{ center = [20, 20], radius = 10, element_size = 0.5 }]",
                "refine = [{ center = [20, 20], radius = 12, element_size = 0.5 }]",
            )
            .replace(
                "[[schedule]]\nclusters = [\"C1\"]\nrate = \"0.01 m3/s\"\nduration = \"0.5 s\"",
                "[[schedule]]\nclusters = [\"C1\"]\nrate = \"0.01 m3/s\"\nduration = \"0.5 s\"\n\n[[schedule]]\nclusters = [\"C2\"]\nrate = \"0.01 m3/s\"\nduration = \"0.5 s\"",
            );
        assert!(text.contains("clusters = [\"C2\"]"), "{text}");
        let s = Scenario::from_str(&text, "stages.toml").unwrap();
        let mut r = ScenarioRun::new(&s).unwrap();
        let mut at_switch = None;
        while !r.finished() {
            r.step().unwrap();
            assert!(r.sim.balance_error() <= 1e-6);
            if at_switch.is_none() && r.sim.time >= 0.5 * (1.0 - 1e-12) {
                at_switch = Some(r.cluster_states()[0].volume_m3);
            }
        }
        let before = at_switch.unwrap();
        let c = r.cluster_states();
        assert!(before > 0.0 && c[1].volume_m3 > 0.0, "{c:?}");
        assert!(
            (c[0].volume_m3 - before).abs() <= 0.02 * before,
            "the first stage held {before:e} m³ when it closed, {:e} m³ at the end",
            c[0].volume_m3
        );
        let p1 = r.sim.vertex_pressure(r.cluster_vertices[0]).unwrap();
        assert!(
            p1 > s.sxx,
            "C1's pressure {p1:e} Pa fell below the closure stress"
        );
        // Treatment metrics of the two fractures, 12 m apart: each cluster's fractured
        // area is its length times the thickness, its effective area at most that; the
        // stimulated area (convex hull) lies between half the rectangle of the shorter
        // fracture's vertical extent across the 12 m and the box around both.
        let t = r.treatment();
        let mesh = &r.sim.model.mesh;
        let mut bbox = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let mut extent = f64::INFINITY;
        for (i, tc) in t.clusters.iter().enumerate() {
            let comp = r.component(r.cluster_vertices[i]);
            let length: f64 = comp.iter().map(|&k| mesh.interfaces[k].length).sum();
            assert!((tc.fractured_area_m2 - length * s.thickness).abs() < 1e-9);
            assert!(tc.effective_area_m2 <= tc.fractured_area_m2);
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            for &k in &comp {
                for v in mesh.interfaces[k].vertices {
                    let p = mesh.vertices[v as usize];
                    lo = lo.min(p[1]);
                    hi = hi.max(p[1]);
                    for d in 0..2 {
                        bbox.0[d] = bbox.0[d].min(p[d]);
                        bbox.1[d] = bbox.1[d].max(p[d]);
                    }
                }
            }
            extent = extent.min(hi - lo);
        }
        let low = 0.5 * 12.0 * extent;
        let high = (bbox.1[0] - bbox.0[0]) * (bbox.1[1] - bbox.0[1]);
        assert!(
            (low..=high).contains(&t.stimulated_area_m2),
            "hull {} m² outside [{low}, {high}]",
            t.stimulated_area_m2
        );
    }

    /// Each guard of `check_guards` stops a broken state with what, where and when: a
    /// displacement or pressure made NaN, faces made to overlap, the balance made to
    /// drift (the smoke case after two good steps, one value spoiled at a time).
    #[test]
    fn guards_name_what_broke_where_and_when() {
        let s = Scenario::from_str(include_str!("../../../scenarios/smoke.toml"), "smoke.toml")
            .unwrap();
        let mut r = ScenarioRun::new(&s).unwrap();
        r.step().unwrap();
        r.step().unwrap();
        assert!(r.check_guards().is_ok());
        let mut bad = ScenarioRun::restore(&s, r.save_state()).unwrap();
        bad.sim.state.u[1234] = f64::NAN;
        let e = bad.check_guards().unwrap_err().to_string();
        assert!(
            e.contains("x displacement is NaN") && e.contains("triangle 205"),
            "{e}"
        );
        let mut bad = ScenarioRun::restore(&s, r.save_state()).unwrap();
        let v = bad.sim.network.vertices[0];
        bad.sim.pressure.insert(v, f64::INFINITY);
        let e = bad.check_guards().unwrap_err().to_string();
        assert!(
            e.contains("fluid pressure is inf") && e.contains(&format!("vertex {v}")),
            "{e}"
        );
        let mut bad = ScenarioRun::restore(&s, r.save_state()).unwrap();
        bad.sim.injected *= 1.001;
        let e = bad.check_guards().unwrap_err().to_string();
        assert!(e.contains("volume balance") && e.contains("drifted"), "{e}");
        let mut bad = ScenarioRun::restore(&s, r.save_state()).unwrap();
        let k = bad.sim.network.elements[0].interface as usize;
        let spring = &bad.sim.model.springs[2 * k];
        let [a, b] = spring.nodes.map(|n| n as usize);
        let n = spring.normal;
        // Node b pushed into node a across the face by 1 % of the element size.
        let push = 0.01 * s.element_size;
        bad.sim.state.u[2 * b] -= push * n[0];
        bad.sim.state.u[2 * b + 1] -= push * n[1];
        let _ = a;
        let e = bad.check_guards().unwrap_err().to_string();
        assert!(
            e.contains(&format!("interface {k}")) && e.contains("overlap"),
            "{e}"
        );
    }

    /// The outcome of each natural fracture on a network made by hand: the smoke case's
    /// vertical flaw (x = 20 m, y = 18.5–21.5 m) crosses A at y = 21 and B at y = 19 and
    /// ends on D at y = 21.5; B's own interfaces are cut; C lies far away.
    #[test]
    fn natural_fracture_outcomes_on_a_network_made_by_hand() {
        let smoke = include_str!("../../../scenarios/smoke.toml");
        let text = smoke.replace(
            r#"clusters = [{ name = "C1", at = [20.0, 20.0] }]"#,
            r#"clusters = [{ name = "C1", at = [20.0, 20.0], initial_fracture = { half_length = 1.5, angle = 90.0 } }]"#,
        ) + r#"
[[natural_fractures]]
from = [18.0, 21.0]
to = [22.0, 21.0]

[[natural_fractures]]
from = [18.0, 19.0]
to = [22.0, 19.0]

[[natural_fractures]]
from = [5.0, 5.0]
to = [9.0, 7.0]

[[natural_fractures]]
from = [18.5, 21.5]
to = [21.5, 21.5]
"#;
        assert!(text.contains("half_length = 1.5"));
        let s = Scenario::from_str(&text, "outcomes.toml").unwrap();
        let mut r = ScenarioRun::new(&s).unwrap();
        let model = r.sim.model.clone();
        let cut = r.sim.state.precut_where(&model, |k| {
            let itf = &model.mesh.interfaces[k];
            itf.tag == InterfaceTag::NaturalFracture(1)
                && itf
                    .vertices
                    .iter()
                    .all(|&v| (model.mesh.vertices[v as usize][0] - 20.0).abs() <= 1.0)
        });
        assert!(!cut.is_empty());
        let o = r.natural_fracture_outcomes();
        let flags: Vec<(bool, bool, bool, bool)> = o
            .iter()
            .map(|o| (o.touched, o.opened, o.crossed, o.arrested()))
            .collect();
        assert_eq!(
            flags,
            vec![
                (true, false, true, false),
                (true, true, true, false),
                (false, false, false, false),
                (true, false, false, true),
            ]
        );
        let cut_length: f64 = cut.iter().map(|&k| model.mesh.interfaces[k].length).sum();
        assert!((o[1].opened_length_m - cut_length).abs() < 1e-9);
    }

    /// Leak-off into an intact natural fracture that passes through the pumped cluster
    /// (eq. 2.2's q_lnf, `PlaneSink`): the volume balance holds with it (1e-6, the
    /// coupling's tolerance), and what the run reports as leaked into planes equals the
    /// channel law 2 b C(p − p_pore) (√(t1 − τ) − √(t0 − τ)) summed over the steps and the
    /// sinks present at each step's start, recomputed here from the accepted pressures
    /// (1e-9 relative: the same sums in another order). The fracture is made very
    /// permeable (10⁻⁹ m², b = 0.11 mm) so that the sink takes a visible share.
    #[test]
    fn intact_natural_fractures_touched_by_the_network_take_leak_off() {
        let smoke = include_str!("../../../scenarios/smoke.toml");
        let text = smoke.to_owned()
            + r#"
[[natural_fractures]]
from = [14.0, 20.0]
to = [26.0, 20.0]

[natural_fracture_properties]
tensile_strength = "5 MPa"
cohesion = "8 MPa"
friction_angle = 30.0
permeability = "1e-9 m2"
porosity = 0.2
"#;
        let s = Scenario::from_str(&text, "plane_sink.toml").unwrap();
        let mut r = ScenarioRun::new(&s).unwrap();
        let mut expected = 0.0;
        let mut steps_with_sinks = 0;
        while !r.finished() {
            let sinks = r.sim.sinks.clone();
            let t0 = r.sim.time;
            r.step().unwrap();
            let t1 = r.sim.time;
            assert!(
                r.sim.balance_error() <= 1e-6,
                "balance {:e}",
                r.sim.balance_error()
            );
            steps_with_sinks += usize::from(!sinks.is_empty());
            for sink in sinks {
                let k = sink.interface as usize;
                let Leakoff::Dean(props) = r.sim.input.leakoff[k] else {
                    panic!("a natural fracture leaks through its k and phi");
                };
                assert!((props.permeability - 1e-9).abs() < 1e-21);
                let b = (12.0 * props.permeability).sqrt();
                let p = r.sim.vertex_pressure(sink.vertex).unwrap();
                let c = props.coefficient(p - s.pore_pressure);
                let tau = r.sim.sink_opened_at[&(sink.interface, sink.vertex)];
                expected += 2.0 * b * c * ((t1 - tau).sqrt() - (t0 - tau).sqrt());
            }
        }
        assert!(steps_with_sinks > 0);
        let got = r.sim.plane_leaked;
        assert!(
            got > 1e-3 * r.sim.injected,
            "{got:e} of {:e}",
            r.sim.injected
        );
        assert!(
            (got - expected).abs() <= 1e-9 * expected,
            "{got:e} vs {expected:e}"
        );
    }
}
