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
use crate::mechanics::{
    spring_kinematics, FailureMode, MechModel, MechState, Solver, Stress, Zone,
};
use crate::mesh::{ConstraintSegment, InterfaceTag, Mesh, MeshError};
use crate::output::maps::{MapData, MapSegment, MapTriangle};
use crate::scenario::{Scenario, Step};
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
    #[error("the initial (geostatic) equilibrium of the section under its weight: {0}")]
    Geostatic(crate::mechanics::MechError),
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

/// A group of clusters sharing one node of the flow network (one wellbore pressure):
/// a step's clusters, fed at the step's rate while it pumps and at zero rate after.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Group {
    pub step: usize,
    pub well: usize,
    pub clusters: Vec<usize>,
    /// m³/s; zero in a shut-in and after the step.
    pub rate: f64,
}

/// One phase of the pumping schedule: the interval [start, end) between two consecutive
/// events (a step starting, ending its pumping or its shut-in, the end time), with the
/// cluster groups in the flow network: the steps pumping now first (in schedule order),
/// then every step already started and no longer pumping, most recently pumped first, at
/// zero rate. Earlier stages' fractures thus keep their fluid (less what leaks off), their
/// pressure and their stress shadow while later stages pump. A cluster pumped in several
/// steps belongs to the group of its latest.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Phase {
    pub start: f64,
    pub end: f64,
    pub groups: Vec<Group>,
}

impl Phase {
    /// Total rate pumped, m³/s.
    pub fn rate(&self) -> f64 {
        self.groups.iter().map(|g| g.rate).sum()
    }

    /// Index of the group that gives well `w`'s pressure: its step pumping now, or else
    /// its last step.
    pub fn well_group(&self, w: usize) -> Option<usize> {
        self.groups.iter().position(|g| g.well == w)
    }
}

/// The schedule as consecutive phases from 0 to the scenario's end time.
pub fn phases(s: &Scenario) -> Vec<Phase> {
    let tol = 1e-12 * s.end_time.max(1.0);
    let mut events: Vec<f64> = vec![0.0, s.end_time];
    for st in &s.schedule {
        events.extend([
            st.start,
            st.start + st.duration,
            st.start + st.duration + st.shut_in,
        ]);
    }
    events.retain(|&t| t <= s.end_time + tol);
    events.sort_by(f64::total_cmp);
    events.dedup_by(|a, b| (*a - *b).abs() <= tol);
    let mut out = Vec::new();
    for w in events.windows(2) {
        let (t0, t1) = (w[0], w[1].min(s.end_time));
        if t1 - t0 <= tol {
            continue;
        }
        let pumping = |st: &Step| st.start <= t0 + tol && t0 + tol < st.start + st.duration;
        let mut groups: Vec<Group> = Vec::new();
        let mut taken = BTreeSet::new();
        let mut push = |i: usize, st: &Step, rate: f64, groups: &mut Vec<Group>| {
            let clusters: Vec<usize> = st
                .clusters
                .iter()
                .copied()
                .filter(|&c| taken.insert(c))
                .collect();
            if !clusters.is_empty() {
                groups.push(Group {
                    step: i,
                    well: st.well,
                    clusters,
                    rate,
                });
            }
        };
        for (i, st) in s.schedule.iter().enumerate() {
            if pumping(st) {
                push(i, st, st.rate, &mut groups);
            }
        }
        let mut done: Vec<(usize, &Step)> = s
            .schedule
            .iter()
            .enumerate()
            .filter(|(_, st)| st.start <= t0 + tol && !pumping(st))
            .collect();
        done.sort_by(|a, b| {
            (b.1.start + b.1.duration)
                .total_cmp(&(a.1.start + a.1.duration))
                .then(b.0.cmp(&a.0))
        });
        for (i, st) in done {
            push(i, st, 0.0, &mut groups);
        }
        out.push(Phase {
            start: t0,
            end: t1,
            groups,
        });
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
    /// Each well's pressure (`ScenarioRun::well_pressures`), Pa.
    #[serde(default)]
    pub well_pressures_pa: Vec<f64>,
    /// Interfaces that failed in this step: in the rock (and natural fractures), and along
    /// bedding planes.
    #[serde(default)]
    pub new_matrix_breaks: usize,
    #[serde(default)]
    pub new_bedding_breaks: usize,
    /// Whether the fracture network reaches a bedding plane (a failed interface on one or
    /// ending on one).
    #[serde(default)]
    pub meets_bedding: bool,
}

/// What the stimulated network did to one natural fracture or bedding plane
/// (`ScenarioRun::natural_fracture_outcomes`, `ScenarioRun::bedding_plane_outcomes`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PlaneOutcome {
    pub touched: bool,
    pub opened: bool,
    pub crossed: bool,
    /// Network matrix fractures reach it from the left / right of its from → to line.
    #[serde(skip)]
    pub left: bool,
    #[serde(skip)]
    pub right: bool,
    /// Where they reach it from each side: distance along the plane from its `from` end, m.
    #[serde(skip)]
    pub left_at: Vec<f64>,
    #[serde(skip)]
    pub right_at: Vec<f64>,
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

/// How a fracture met a plane of weakness (Fig. 44 of the dissertation's section 6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Interaction {
    /// Crossed it: the network is on both sides, at about the same place.
    Penetration,
    /// Turned into it: the plane opened, the network stays on the side it came from.
    Diversion,
    /// Stepped over: the network is on both sides, re-initiated farther along the plane
    /// than it arrived, through an opened stretch of it.
    Offset,
    /// Stopped at it: touched from one side, hardly opened.
    Arrest,
}

impl PlaneOutcome {
    pub fn arrested(&self) -> bool {
        self.touched && !self.opened && !self.crossed
    }

    /// The interaction, for a plane the network met, with `h` the element size: the plane
    /// counts as opened when more than 2 h of it failed, and a crossing as an offset when
    /// the nearest arrivals from the two sides are more than 2 h apart along it (and it
    /// opened between them).
    pub fn interaction(&self, h: f64) -> Option<Interaction> {
        if !self.touched {
            return None;
        }
        let opened = self.opened_length_m > 2.0 * h;
        if self.crossed {
            let gap = self
                .left_at
                .iter()
                .flat_map(|a| self.right_at.iter().map(move |b| (a - b).abs()))
                .fold(f64::INFINITY, f64::min);
            return Some(if opened && gap > 2.0 * h {
                Interaction::Offset
            } else {
                Interaction::Penetration
            });
        }
        Some(if opened {
            Interaction::Diversion
        } else {
            Interaction::Arrest
        })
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

/// The bedding planes and the stimulated network (summary.json `bedding_planes`).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct BeddingSummary {
    /// Bedding planes in the domain, and those the network met.
    pub count: usize,
    pub met: usize,
    /// Length of bedding-plane interfaces failed inside the stimulated network, m, and of
    /// that in tension and in shear.
    pub opened_length_m: f64,
    pub tensile_length_m: f64,
    pub shear_length_m: f64,
    /// Vertical extent (along y) of the stimulated network, m.
    pub fracture_height_m: f64,
    /// Opened bedding-plane length over the fracture height (eq. 6.2).
    pub opening_ratio: f64,
    /// Fluid leaked through bedding planes (their opened faces and their intact parts
    /// the network touched), m³.
    pub leaked_volume_m3: f64,
    /// Length of the fluid network on bedding planes whose faces' shear offset opens them
    /// (their dilation, the mean of the two ends, above the floor width `min_width`), m,
    /// and the largest dilation there, m (0 without a `dilation_angle`).
    pub dilated_length_m: f64,
    pub max_dilation_m: f64,
    /// How many of the planes met were crossed, turned into, stepped over and stopped at.
    pub interactions: BTreeMap<&'static str, usize>,
    /// Each plane met: its index (from the bottom of the domain), interaction, opened
    /// length.
    pub planes: Vec<BeddingPlaneMet>,
}

/// One layer of `[[layers]]` and the stimulated network in it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LayerSummary {
    pub name: String,
    /// Where the lower and upper contacts cross x = 0, m.
    pub between_m: [f64; 2],
    /// The layer's far-field stresses (compression positive), Pa.
    pub sxx_pa: f64,
    pub syy_pa: f64,
    /// Length of the network's interfaces whose midpoints lie in the layer, m.
    pub fracture_length_m: f64,
    /// How far the network reaches beyond the layer's lower and upper contacts, measured
    /// normal to them (0 when it stays inside or does not reach the layer), m.
    pub below_m: f64,
    pub above_m: f64,
}

/// One bedding plane the stimulated network met.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BeddingPlaneMet {
    pub index: usize,
    pub interaction: Interaction,
    pub opened_length_m: f64,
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
    /// Severe kinks along the clusters' main fractures (`ClusterTreatment::severe_kinks`).
    pub severe_kinks: usize,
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
    /// Places along its main fracture (both wings, profile.csv's path) where the course,
    /// taken over chords of `KINK_CHORD_ELEMENTS` element sizes from the cluster on,
    /// turns by more than `SEVERE_KINK_DEG` from one chord to the next.
    pub severe_kinks: usize,
}

/// The near-wellbore region, in element sizes along each wing (a chord over several
/// elements sees the fracture's course, not the mesh's zigzag).
pub const NEAR_WELLBORE_ELEMENTS: f64 = 5.0;
/// A turn of the near-wellbore chord beyond this counts as tortuosity, degrees.
pub const KINK_DEG: f64 = 30.0;
/// Chord length, in element sizes, over which a fracture's course is followed for kinks.
pub const KINK_CHORD_ELEMENTS: f64 = 2.0;
/// A turn between successive chords beyond this is a severe kink, degrees.
pub const SEVERE_KINK_DEG: f64 = 60.0;

/// Severe kinks of a path from `start` through `points` (in order along it, with their
/// arc length from the start): the path is sampled where its arc length first reaches
/// each multiple of `chord`, and a turn of more than `SEVERE_KINK_DEG` between two
/// successive chords is one kink.
pub fn severe_kinks(start: [f64; 2], points: &[(f64, [f64; 2])], chord: f64) -> usize {
    let mut samples = vec![start];
    let mut next = chord;
    for &(s, p) in points {
        if s >= next {
            samples.push(p);
            next = (s / chord).floor() * chord + chord;
        }
    }
    samples
        .windows(3)
        .filter(|w| {
            let a = [w[1][0] - w[0][0], w[1][1] - w[0][1]];
            let b = [w[2][0] - w[1][0], w[2][1] - w[1][1]];
            let cos = (a[0] * b[0] + a[1] * b[1]) / (a[0].hypot(a[1]) * b[0].hypot(b[1]));
            cos.clamp(-1.0, 1.0).acos().to_degrees() > SEVERE_KINK_DEG
        })
        .count()
}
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
    /// Failed attempts repeated holding open the springs that cycled between open and in
    /// contact (`StepReport::open_retries`).
    #[serde(default)]
    pub open_retries: usize,
    /// Failed attempts repeated holding sliding the springs that slid in the rounded
    /// corner of their friction law within the contact band
    /// (`StepReport::corner_retries`).
    #[serde(default)]
    pub corner_retries: usize,
    /// Failed attempts repeated taking the full Newton steps that flipped a spring
    /// between open and in contact (`StepReport::relinearise_retries`).
    #[serde(default)]
    pub relinearise_retries: usize,
    /// Springs whose friction limit was lagged (`StepReport::lagged_limits`).
    #[serde(default)]
    pub lagged_limits: usize,
    /// Steps tried again from their first Δt with such limits lagged
    /// (`StepReport::lag_retries`).
    #[serde(default)]
    pub lag_retries: usize,
    /// Steps tried again from their first Δt taking pockets toward the floor
    /// (`StepReport::drain_retries`).
    #[serde(default)]
    pub drain_retries: usize,
    /// Steps tried again from their first Δt with the mechanics relaxed
    /// (`StepReport::relax_retries`).
    #[serde(default)]
    pub relax_retries: usize,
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
        // Zone of each triangle: 0 the base rock, 1 + i layer i (by its centroid).
        let tri_zone: Vec<u16> = model
            .mesh
            .triangles
            .iter()
            .map(|tri| {
                let c = tri
                    .map(|v| model.mesh.vertices[v as usize])
                    .iter()
                    .fold([0.0; 2], |a, p| [a[0] + p[0] / 3.0, a[1] + p[1] / 3.0]);
                s.layer_of(c).map_or(0, |i| i as u16 + 1)
            })
            .collect();
        let model = if s.layers.is_empty() {
            model
        } else {
            let zones: Vec<Zone> = s
                .layers
                .iter()
                .map(|l| Zone {
                    elasticity: l.elasticity.clone(),
                    stress: Stress::from_compressive(l.sxx, l.syy, l.sxy),
                    matrix: l.matrix.strength,
                })
                .collect();
            model.with_zones(&zones, tri_zone.clone())
        };
        // A stress rising with depth, with the rock's weight when the vertical stress does.
        let model = if s.sxx_gradient != 0.0 || s.syy_gradient != 0.0 {
            let body = if s.syy_gradient != 0.0 {
                [0.0, -s.density * crate::scenario::GRAVITY]
            } else {
                [0.0; 2]
            };
            model.with_gradient(
                Stress {
                    xx: s.sxx_gradient,
                    yy: s.syy_gradient,
                    xy: 0.0,
                },
                s.stress_datum,
                body,
            )
        } else {
            model
        };
        // Matrix properties of each zone (leak-off through the faces of matrix interfaces).
        let zone_matrix: Vec<&crate::scenario::InterfaceProperties> = std::iter::once(&s.matrix)
            .chain(s.layers.iter().map(|l| &l.matrix))
            .collect();
        let mut state = MechState::initial(&model);
        if s.sxx_gradient != 0.0 || s.syy_gradient != 0.0 {
            // Element stresses are constant per triangle while the far field varies: the
            // intact section settles by a solve under its weight before any flaw is cut.
            Solver::new(s.solver)
                .solve(&model, &mut state, &crate::mechanics::Loads::default())
                .map_err(RunError::Geostatic)?;
        }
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
                InterfaceTag::Matrix => {
                    // On a contact between zones, the tighter side's.
                    let m = i
                        .triangles
                        .map(|t| zone_matrix[tri_zone[t as usize] as usize])
                        .into_iter()
                        .min_by(|a, b| a.permeability.total_cmp(&b.permeability))
                        .expect("two sides");
                    props(m.permeability, m.porosity)
                }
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
        // Dilation of broken natural fractures and bedding planes on shear slip (the rock
        // matrix has no dilation angle).
        let dilation = model
            .mesh
            .interfaces
            .iter()
            .map(|i| {
                let psi = match i.tag {
                    InterfaceTag::Matrix => 0.0,
                    InterfaceTag::NaturalFracture(j) => {
                        s.natural_fractures[j as usize].2.dilation_angle_deg
                    }
                    InterfaceTag::BeddingPlane(_) => s
                        .bedding_properties
                        .as_ref()
                        .map_or(0.0, |p| p.dilation_angle_deg),
                };
                psi.to_radians().tan()
            })
            .collect::<Vec<_>>();
        let dilation = if dilation.iter().any(|&d| d > 0.0) {
            dilation
        } else {
            Vec::new()
        };
        let w_ini = (12.0 * s.matrix.permeability).sqrt();
        let ph = phases(s);
        let input = HydraulicInput {
            sources: Vec::new(),
            viscosity: s.viscosity,
            pore_pressure: s.pore_pressure,
            leakoff,
            min_width: w_ini.max(s.min_width),
            plane_apertures,
            dilation,
        };
        let settings = CouplingSettings {
            relaxation: s.picard_relaxation,
            tolerance: s.picard_tolerance,
            coupled_newton: s.coupled_newton,
            regime_holds: s.regime_holds,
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
        self.counters.open_retries += rep.open_retries;
        self.counters.corner_retries += rep.corner_retries;
        self.counters.relinearise_retries += rep.relinearise_retries;
        self.counters.lagged_limits += rep.lagged_limits;
        self.counters.lag_retries += rep.lag_retries;
        self.counters.drain_retries += rep.drain_retries;
        self.counters.relax_retries += rep.relax_retries;
        self.check_guards()?;
        let rec = self.record(&rep);
        for (m, &p) in self.max_pressure.iter_mut().zip(&rec.well_pressures_pa) {
            *m = m.max(p);
        }
        Ok((rep, rec))
    }

    /// The rate in force, m³/s.
    pub fn rate(&self) -> f64 {
        self.phases.get(self.phase).map_or(0.0, Phase::rate)
    }

    /// Wellbore pressure of the clusters in force (the first step pumping now, or else the
    /// last one pumped), Pa.
    pub fn wellbore_pressure(&self) -> f64 {
        if self.sim.input.sources.is_empty() {
            return self.scenario.pore_pressure;
        }
        self.sim.source_pressure(0)
    }

    /// Each well's pressure, Pa: that of its step pumping now, or else of its last step;
    /// the pore pressure before its first step.
    pub fn well_pressures(&self) -> Vec<f64> {
        let phase = self.phases.get(self.phase);
        (0..self.scenario.wells.len())
            .map(|w| match phase.and_then(|p| p.well_group(w)) {
                Some(g) if g < self.sim.input.sources.len() => self.sim.source_pressure(g),
                _ => self.scenario.pore_pressure,
            })
            .collect()
    }

    fn record(&self, rep: &StepReport) -> Record {
        let h = self.scenario.thickness;
        let clusters = self.cluster_states();
        let p = self.wellbore_pressure();
        let (new_matrix_breaks, new_bedding_breaks, meets_bedding) =
            self.bedding_activity(self.sim.time - rep.dt);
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
            well_pressures_pa: self.well_pressures(),
            new_matrix_breaks,
            new_bedding_breaks,
            meets_bedding,
        }
    }

    /// Failures since `since` (s) off and on bedding planes, and whether a failed
    /// interface lies on or ends on a bedding plane.
    fn bedding_activity(&self, since: f64) -> (usize, usize, bool) {
        let mesh = &self.sim.model.mesh;
        if self.scenario.bedding_planes.is_empty() {
            let new = self
                .sim
                .state
                .failures
                .iter()
                .flatten()
                .filter(|f| f.time > since)
                .count();
            return (new, 0, false);
        }
        let on_plane: BTreeSet<u32> = mesh
            .interfaces
            .iter()
            .filter(|i| matches!(i.tag, InterfaceTag::BeddingPlane(_)))
            .flat_map(|i| i.vertices)
            .collect();
        let (mut matrix, mut bedding, mut meets) = (0, 0, false);
        for (k, f) in self.sim.state.failures.iter().enumerate() {
            let Some(f) = f else { continue };
            if f.mode == FailureMode::Initial {
                continue;
            }
            let itf = &mesh.interfaces[k];
            let on = matches!(itf.tag, InterfaceTag::BeddingPlane(_));
            meets |= on || itf.vertices.iter().any(|v| on_plane.contains(v));
            if f.time > since {
                if on {
                    bedding += 1;
                } else {
                    matrix += 1;
                }
            }
        }
        (matrix, bedding, meets)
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

    /// What happened to each natural fracture, from the fractured interfaces connected to
    /// a cluster (the stimulated network):
    /// - `opened`: interfaces of the natural fracture itself failed (in tension or shear)
    ///   and belong to that network — fluid entered it and it failed along its length;
    /// - `crossed`: matrix fractures of the network reach its line from both sides;
    /// - `arrested`: the network reaches it, from one side only, without opening it;
    /// - `untouched`: the network does not reach it.
    ///
    /// A fracture may be both opened and crossed.
    pub fn natural_fracture_outcomes(&self) -> Vec<PlaneOutcome> {
        let planes: Vec<([f64; 2], [f64; 2])> = self
            .scenario
            .natural_fractures
            .iter()
            .map(|(a, b, _)| (*a, *b))
            .collect();
        self.plane_outcomes(&planes, |t| match t {
            InterfaceTag::NaturalFracture(j) => Some(j as usize),
            _ => None,
        })
    }

    /// What the stimulated network did to each bedding plane (as
    /// `natural_fracture_outcomes` for the natural fractures).
    pub fn bedding_plane_outcomes(&self) -> Vec<PlaneOutcome> {
        self.plane_outcomes(&self.scenario.bedding_planes, |t| match t {
            InterfaceTag::BeddingPlane(j) => Some(j as usize),
            _ => None,
        })
    }

    /// The outcomes of `planes` (from, to), whose interfaces `index_of` picks out by tag.
    fn plane_outcomes(
        &self,
        planes: &[([f64; 2], [f64; 2])],
        index_of: impl Fn(InterfaceTag) -> Option<usize>,
    ) -> Vec<PlaneOutcome> {
        let mesh = &self.sim.model.mesh;
        let mut network: BTreeSet<usize> = BTreeSet::new();
        for &v in &self.cluster_vertices {
            network.extend(self.component(v));
        }
        let mut out = vec![PlaneOutcome::default(); planes.len()];
        // The planes whose chain passes through each vertex.
        let mut on: BTreeMap<u32, BTreeSet<usize>> = BTreeMap::new();
        for itf in &mesh.interfaces {
            if let Some(j) = index_of(itf.tag) {
                for v in itf.vertices {
                    on.entry(v).or_default().insert(j);
                }
            }
        }
        let none = BTreeSet::new();
        let on_at = |v: u32| on.get(&v).unwrap_or(&none);
        for &k in &network {
            let itf = &mesh.interfaces[k];
            if let Some(j) = index_of(itf.tag) {
                let o = &mut out[j];
                o.touched = true;
                if let Some(f) = &self.sim.state.failures[k] {
                    o.opened_length_m += itf.length;
                    match f.mode {
                        FailureMode::Tensile => o.tensile_length_m += itf.length,
                        FailureMode::Shear => o.shear_length_m += itf.length,
                        FailureMode::Initial => {}
                    }
                }
                continue;
            }
            // A network edge with one end on a plane: which side of its line the other
            // end lies on, and where along it the edge arrives.
            for e in 0..2 {
                let far = on_at(itf.vertices[1 - e]);
                for &j in on_at(itf.vertices[e]).iter().filter(|j| !far.contains(j)) {
                    let (a, b) = planes[j];
                    let p = mesh.vertices[itf.vertices[1 - e] as usize];
                    let q = mesh.vertices[itf.vertices[e] as usize];
                    let side = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
                    let len = (b[0] - a[0]).hypot(b[1] - a[1]);
                    let along =
                        ((q[0] - a[0]) * (b[0] - a[0]) + (q[1] - a[1]) * (b[1] - a[1])) / len;
                    let o = &mut out[j];
                    o.touched = true;
                    if side > 0.0 {
                        o.left = true;
                        o.left_at.push(along);
                    } else if side < 0.0 {
                        o.right = true;
                        o.right_at.push(along);
                    }
                }
            }
        }
        let leaks = [
            &self.sim.leaked_by_interface,
            &self.sim.plane_leaked_by_interface,
        ];
        for (&k, v) in leaks.into_iter().flatten() {
            if let Some(j) = index_of(mesh.interfaces[k as usize].tag) {
                out[j].leaked += v;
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
            let mut kinks = 0;
            for wing in [1.0, -1.0] {
                let mut path: Vec<(f64, [f64; 2])> = profile
                    .iter()
                    .filter(|r| r.0 == c.name && r.1 * wing > 0.0)
                    .map(|r| (r.1.abs(), [r.2, r.3]))
                    .collect();
                path.sort_by(|a, b| a.0.total_cmp(&b.0));
                kinks += severe_kinks(c.at, &path, KINK_CHORD_ELEMENTS * h);
            }
            out.severe_kinks += kinks;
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
                severe_kinks: kinks,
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

    /// The stimulated network's extent: (smallest x, y), (largest x, y) of its vertices,
    /// m; `None` without a network.
    pub fn network_extent(&self) -> Option<([f64; 2], [f64; 2])> {
        let mesh = &self.sim.model.mesh;
        let mut lo = [f64::INFINITY; 2];
        let mut hi = [f64::NEG_INFINITY; 2];
        for &v in &self.cluster_vertices {
            for k in self.component(v) {
                for &x in &mesh.interfaces[k].vertices {
                    let p = mesh.vertices[x as usize];
                    for d in 0..2 {
                        lo[d] = lo[d].min(p[d]);
                        hi[d] = hi[d].max(p[d]);
                    }
                }
            }
        }
        (lo[0] <= hi[0]).then_some((lo, hi))
    }

    /// Each layer and the stimulated network in it ([`LayerSummary`]).
    pub fn layer_summary(&self) -> Vec<LayerSummary> {
        let s = &self.scenario;
        let mesh = &self.sim.model.mesh;
        let n = s.layer_normal();
        let along = |p: [f64; 2]| n[0] * p[0] + n[1] * p[1];
        let network: BTreeSet<usize> = self
            .cluster_vertices
            .iter()
            .flat_map(|&v| self.component(v))
            .collect();
        let mut reach = (f64::INFINITY, f64::NEG_INFINITY);
        for &k in &network {
            for &v in &mesh.interfaces[k].vertices {
                let d = along(mesh.vertices[v as usize]);
                reach = (reach.0.min(d), reach.1.max(d));
            }
        }
        s.layers
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let [lo, hi] = l.between.map(|y| n[1] * y);
                let length = network
                    .iter()
                    .filter(|&&k| {
                        let [a, b] = mesh.interfaces[k]
                            .vertices
                            .map(|v| mesh.vertices[v as usize]);
                        s.layer_of([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]) == Some(i)
                    })
                    .map(|&k| mesh.interfaces[k].length)
                    .sum::<f64>();
                let inside = length > 0.0;
                LayerSummary {
                    name: l.name.clone(),
                    between_m: l.between,
                    sxx_pa: l.sxx,
                    syy_pa: l.syy,
                    fracture_length_m: length,
                    below_m: if inside { (lo - reach.0).max(0.0) } else { 0.0 },
                    above_m: if inside { (reach.1 - hi).max(0.0) } else { 0.0 },
                }
            })
            .collect()
    }

    /// The bedding planes' outcomes summed up ([`BeddingSummary`]); the interactions use
    /// the scenario's element size.
    pub fn bedding_summary(&self) -> BeddingSummary {
        let h = self.scenario.element_size;
        let outcomes = self.bedding_plane_outcomes();
        let mut out = BeddingSummary {
            count: outcomes.len(),
            fracture_height_m: self.network_extent().map_or(0.0, |(lo, hi)| hi[1] - lo[1]),
            interactions: ["penetration", "diversion", "offset", "arrest"]
                .into_iter()
                .map(|k| (k, 0))
                .collect(),
            ..BeddingSummary::default()
        };
        for (index, o) in outcomes.iter().enumerate() {
            out.opened_length_m += o.opened_length_m;
            out.tensile_length_m += o.tensile_length_m;
            out.shear_length_m += o.shear_length_m;
            out.leaked_volume_m3 += o.leaked * self.scenario.thickness;
            if let Some(i) = o.interaction(h) {
                out.met += 1;
                let key = match i {
                    Interaction::Penetration => "penetration",
                    Interaction::Diversion => "diversion",
                    Interaction::Offset => "offset",
                    Interaction::Arrest => "arrest",
                };
                *out.interactions.entry(key).or_default() += 1;
                out.planes.push(BeddingPlaneMet {
                    index,
                    interaction: i,
                    opened_length_m: o.opened_length_m,
                });
            }
        }
        if out.fracture_height_m > 0.0 {
            out.opening_ratio = out.opened_length_m / out.fracture_height_m;
        }
        let net = &self.sim.network;
        for (e, [a, b]) in net.elements.iter().zip(self.sim.dilation_widths()) {
            let tag = self.sim.model.mesh.interfaces[e.interface as usize].tag;
            if !matches!(tag, InterfaceTag::BeddingPlane(_)) {
                continue;
            }
            out.max_dilation_m = out.max_dilation_m.max(a).max(b);
            if 0.5 * (a + b) > self.sim.input.min_width {
                out.dilated_length_m += e.length;
            }
        }
        out
    }

    /// Fracture length by failure mode (tensile, shear, initial flaw), m.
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

    /// Branch points of the fracture network: places where three or more fracture arms
    /// meet. A vertex of the broken-interface graph is a junction when, inside the circle
    /// of radius 2 h around it (h the mean length of its broken interfaces), the network
    /// less the vertex falls into three or more pieces that each leave the circle: so a
    /// zig-zag or a small loop of broken edges along one fracture is not a branch, and each
    /// arm is at least 2 h long. Junctions closer than 4 h to one already counted are the
    /// same branch point.
    pub fn branch_points(&self) -> usize {
        let mesh = &self.sim.model.mesh;
        let by_vertex = self.fractured_by_vertex();
        let xy = |v: u32| mesh.vertices[v as usize];
        let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        let other = |k: usize, v: u32| {
            let [a, b] = mesh.interfaces[k].vertices;
            if a == v {
                b
            } else {
                a
            }
        };
        let mut junctions: Vec<([f64; 2], f64)> = Vec::new();
        for (&v, ks) in &by_vertex {
            if ks.len() < 3 {
                continue;
            }
            let h = ks.iter().map(|&k| mesh.interfaces[k].length).sum::<f64>() / ks.len() as f64;
            let (c, r) = (xy(v), 2.0 * h);
            let mut seen = BTreeSet::from([v]);
            let mut arms = 0;
            for &k0 in ks {
                let w0 = other(k0, v);
                if dist(xy(w0), c) >= r {
                    arms += 1;
                    continue;
                }
                if !seen.insert(w0) {
                    continue;
                }
                let mut leaves = false;
                let mut stack = vec![w0];
                while let Some(x) = stack.pop() {
                    for &k in by_vertex.get(&x).map_or(&[][..], |e| e.as_slice()) {
                        let y = other(k, x);
                        if y == v {
                            continue;
                        }
                        if dist(xy(y), c) >= r {
                            leaves = true;
                        } else if seen.insert(y) {
                            stack.push(y);
                        }
                    }
                }
                arms += usize::from(leaves);
            }
            if arms >= 3 {
                junctions.push((c, h));
            }
        }
        let mut counted: Vec<[f64; 2]> = Vec::new();
        for (c, h) in junctions {
            if counted.iter().all(|&q| dist(q, c) >= 4.0 * h) {
                counted.push(c);
            }
        }
        counted.len()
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

/// The injection sources of phase `i`: a node per cluster group, fed with its rate per
/// unit height.
fn sources_of(phases: &[Phase], i: usize, cluster_vertices: &[u32], thickness: f64) -> Vec<Source> {
    phases[i]
        .groups
        .iter()
        .map(|g| Source {
            vertices: g.clusters.iter().map(|&c| cluster_vertices[c]).collect(),
            rate: g.rate / thickness,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Phases of a two-well schedule: both wells' stage 1 pump together, then both stage
    /// 2, with the stage-1 groups closed at zero rate (the later-ending step first); a
    /// shut-in and a gap before the end time keep every started group, most recent first.
    #[test]
    fn phases_of_concurrent_steps_on_two_wells() {
        let text = include_str!("../../../scenarios/two_wells.toml");
        let s = Scenario::from_str(text, "two_wells.toml").unwrap();
        let ph = phases(&s);
        let view = |p: &Phase| -> Vec<(usize, Vec<usize>, f64)> {
            p.groups
                .iter()
                .map(|g| (g.step, g.clusters.clone(), g.rate))
                .collect()
        };
        assert_eq!(ph.len(), 2);
        assert_eq!(
            (ph[0].start, ph[0].end, ph[1].start, ph[1].end),
            (0.0, 12.0, 12.0, 24.0)
        );
        assert_eq!(
            view(&ph[0]),
            vec![(0, vec![0, 2], 0.16), (1, vec![4], 0.08)]
        );
        assert_eq!(
            view(&ph[1]),
            vec![
                (2, vec![1], 0.08),
                (3, vec![3, 5], 0.16),
                (1, vec![4], 0.0),
                (0, vec![0, 2], 0.0)
            ]
        );
        assert!((ph[1].rate() - 0.24).abs() < 1e-15);
        assert_eq!(
            (ph[1].well_group(0), ph[1].well_group(1)),
            (Some(0), Some(1))
        );
        // W2's stage 2 shut in for 4 s, then nothing pumps until a 30 s end.
        let text = text.replacen(
            "clusters = [\"B1\", \"B3\"]",
            "clusters = [\"B1\", \"B3\"]\nshut_in = \"4 s\"",
            1,
        ) + "\n";
        let mut s = Scenario::from_str(&text, "t.toml").unwrap();
        s.end_time = 30.0;
        let ph = phases(&s);
        let bounds: Vec<(f64, f64)> = ph.iter().map(|p| (p.start, p.end)).collect();
        assert_eq!(
            bounds,
            vec![(0.0, 12.0), (12.0, 24.0), (24.0, 28.0), (28.0, 30.0)]
        );
        for p in &ph[2..] {
            assert_eq!(p.rate(), 0.0);
            assert_eq!(p.groups[0].step, 3, "the most recent step first");
            assert_eq!(p.groups.len(), 4);
        }
    }

    /// Severe kinks of sampled paths: a straight line has none; an L (a right angle) one;
    /// a zig-zag of chord-scale teeth (±20° to its course) none; a gentle arc turning 90°
    /// over many chords none (each chord turns less than 60°); a U (two right angles) two.
    #[test]
    fn severe_kinks_count_sharp_turns_only() {
        let along = |pts: &[[f64; 2]]| -> Vec<(f64, [f64; 2])> {
            let mut s = 0.0;
            let mut prev = [0.0, 0.0];
            pts.iter()
                .map(|&p| {
                    s += (p[0] - prev[0]).hypot(p[1] - prev[1]);
                    prev = p;
                    (s, p)
                })
                .collect()
        };
        let line: Vec<[f64; 2]> = (1..=20).map(|i| [0.0, 0.5 * f64::from(i)]).collect();
        assert_eq!(severe_kinks([0.0, 0.0], &along(&line), 2.0), 0);
        let mut l = line.clone();
        l.extend((1..=20).map(|i| [0.5 * f64::from(i), 10.0]));
        assert_eq!(severe_kinks([0.0, 0.0], &along(&l), 2.0), 1);
        let zig: Vec<[f64; 2]> = (1..=40)
            .map(|i| [if i % 2 == 0 { 0.0 } else { 0.09 }, 0.25 * f64::from(i)])
            .collect();
        assert_eq!(severe_kinks([0.0, 0.0], &along(&zig), 2.0), 0);
        let arc: Vec<[f64; 2]> = (1..=60)
            .map(|i| {
                let t = std::f64::consts::FRAC_PI_2 * f64::from(i) / 60.0;
                [20.0 * (1.0 - t.cos()), 20.0 * t.sin()]
            })
            .collect();
        assert_eq!(severe_kinks([0.0, 0.0], &along(&arc), 2.0), 0);
        let mut u = l.clone();
        u.extend((1..=20).map(|i| [10.0, 10.0 - 0.5 * f64::from(i)]));
        assert_eq!(severe_kinks([0.0, 0.0], &along(&u), 2.0), 2);
    }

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

    /// Breaks (in tension) exactly the interfaces along `segments`, each drawn as the
    /// shortest path of mesh edges between the vertices nearest its ends (so it zig-zags
    /// unless it follows a constraint); every other interface is made intact.
    fn draw_network(r: &mut ScenarioRun, segments: &[([f64; 2], [f64; 2])]) {
        use crate::mechanics::Failure;
        let mesh = r.sim.model.mesh.clone();
        let nearest = |p: [f64; 2]| -> u32 {
            (0..mesh.vertices.len() as u32)
                .min_by(|&a, &b| {
                    let d = |v: u32| {
                        let q = mesh.vertices[v as usize];
                        (q[0] - p[0]).hypot(q[1] - p[1])
                    };
                    d(a).total_cmp(&d(b))
                })
                .unwrap()
        };
        let mut adj: BTreeMap<u32, Vec<(u32, usize)>> = BTreeMap::new();
        for (k, itf) in mesh.interfaces.iter().enumerate() {
            let [a, b] = itf.vertices;
            adj.entry(a).or_default().push((b, k));
            adj.entry(b).or_default().push((a, k));
        }
        // Dijkstra over edge lengths: the interfaces of the shortest path a → b.
        let path = |a: u32, b: u32| -> Vec<usize> {
            let mut best: BTreeMap<u32, (f64, usize)> = BTreeMap::from([(a, (0.0, usize::MAX))]);
            let mut heap = std::collections::BinaryHeap::new();
            heap.push((std::cmp::Reverse(0u64), a));
            while let Some((std::cmp::Reverse(dk), x)) = heap.pop() {
                let dx = f64::from_bits(dk);
                if x == b {
                    break;
                }
                if dx > best[&x].0 {
                    continue;
                }
                for &(y, k) in &adj[&x] {
                    let dy = dx + mesh.interfaces[k].length;
                    if best.get(&y).is_none_or(|&(d, _)| dy < d) {
                        best.insert(y, (dy, k));
                        heap.push((std::cmp::Reverse(dy.to_bits()), y));
                    }
                }
            }
            let mut out = Vec::new();
            let mut x = b;
            while x != a {
                let k = best[&x].1;
                out.push(k);
                let [p, q] = mesh.interfaces[k].vertices;
                x = if p == x { q } else { p };
            }
            out
        };
        r.sim.state.failures.iter_mut().for_each(|f| *f = None);
        for &(p, q) in segments {
            for k in path(nearest(p), nearest(q)) {
                r.sim.state.failures[k] = Some(Failure {
                    mode: FailureMode::Tensile,
                    time: 0.0,
                });
            }
        }
    }

    /// Branch points of drawn networks of broken edges on the smoke mesh (paths are
    /// shortest mesh-edge paths, so they zig-zag): one fracture has none; a T has one; a
    /// cross (four arms at one vertex) still one; a second T far away makes two.
    #[test]
    fn branch_points_count_where_three_arms_meet() {
        let s = Scenario::from_str(include_str!("../../../scenarios/smoke.toml"), "smoke.toml")
            .unwrap();
        let mut r = ScenarioRun::new(&s).unwrap();
        let draw = |r: &mut ScenarioRun, segments: &[([f64; 2], [f64; 2])]| {
            draw_network(r, segments);
            r.branch_points()
        };
        let m = [20.0, 20.0];
        let line = [([12.0, 20.0], m), (m, [28.0, 20.0])];
        assert_eq!(draw(&mut r, &line), 0);
        let t = [line[0], line[1], (m, [20.0, 28.0])];
        assert_eq!(draw(&mut r, &t), 1);
        let cross = [t[0], t[1], t[2], (m, [20.0, 12.0])];
        assert_eq!(draw(&mut r, &cross), 1);
        let n = [8.0, 31.0];
        let two = [
            t[0],
            t[1],
            t[2],
            ([1.0, 31.0], n),
            (n, [15.0, 31.0]),
            (n, [8.0, 38.0]),
        ];
        assert_eq!(draw(&mut r, &two), 2);
    }

    /// The four interactions of a fracture with bedding planes, on a network drawn by
    /// hand across horizontal planes 5 m apart (y = 2.5, 7.5, …) around the cluster at
    /// (20, 20), element size 2 m (so "opened" means more than 4 m of a plane): upwards it
    /// crosses y = 22.5 (penetration), then turns 5 m along y = 27.5 (diversion);
    /// downwards it runs 5 m along y = 17.5 and re-initiates below (offset), then stops
    /// at y = 12.5 (arrest). Height 15 m, opened 10 m: opening ratio 2/3 (within the
    /// vertices' distance from the drawn points, 0.25 m in the 0.5 m refinement).
    #[test]
    fn bedding_plane_interactions_on_a_network_made_by_hand() {
        let smoke = include_str!("../../../scenarios/smoke.toml");
        let text = smoke.to_string()
            + "\n[bedding_planes]\nspacing = 5.0\ndip = 0.0\noffset = 2.5\ntensile_strength = \"0.3 MPa\"\n\
               cohesion = \"1 MPa\"\nfriction_angle = 30.0\npermeability = \"1e-3 um2\"\nporosity = 0.1\n";
        let s = Scenario::from_str(&text, "bp.toml").unwrap();
        assert_eq!(s.bedding_planes.len(), 8);
        let mut r = ScenarioRun::new(&s).unwrap();
        let c = [20.0, 20.0];
        draw_network(
            &mut r,
            &[
                (c, [20.0, 25.5]),
                ([20.0, 25.5], [20.0, 27.5]),
                ([20.0, 27.5], [25.0, 27.5]),
                (c, [20.0, 17.5]),
                ([20.0, 17.5], [15.0, 17.5]),
                ([15.0, 17.5], [15.0, 12.5]),
            ],
        );
        let b = r.bedding_summary();
        let modes: Vec<(usize, Interaction)> =
            b.planes.iter().map(|p| (p.index, p.interaction)).collect();
        assert_eq!(
            modes,
            vec![
                (2, Interaction::Arrest),
                (3, Interaction::Offset),
                (4, Interaction::Penetration),
                (5, Interaction::Diversion),
            ]
        );
        assert_eq!((b.count, b.met), (8, 4));
        assert!(
            b.interactions.values().all(|&n| n == 1),
            "{:?}",
            b.interactions
        );
        assert!(
            (b.opened_length_m - 10.0).abs() < 0.5,
            "{}",
            b.opened_length_m
        );
        assert!(
            (b.fracture_height_m - 15.0).abs() < 0.5,
            "{}",
            b.fracture_height_m
        );
        assert!(
            (b.opening_ratio - 2.0 / 3.0).abs() < 0.05,
            "{}",
            b.opening_ratio
        );
    }

    /// Two wells pumped at the same time at different rates (2:1) are two sources: each
    /// well has its own pressure above closure, the balance holds at every step, and each
    /// well's cluster holds its own well's volume: its content (stored plus leaked,
    /// `ClusterState::volume_m3`) within `TOL` of rate × time. The content is taken from
    /// the mechanical openings and includes pore fluid drawn in at the tips; in this case
    /// the drawn and joined fluid came to a third of the pumped volume, and the contents
    /// measured +17 % and +4 %. The tolerance still tells the two rates apart: swapped or
    /// shared between the wells, a content would be off by a factor near 2.
    #[test]
    fn two_wells_pumped_at_once_take_their_own_rates() {
        const TOL: f64 = 0.25;
        let smoke = include_str!("../../../scenarios/smoke.toml");
        let text = smoke
            .replace(
                "[[wells]]\nname = \"W1\"\npath = [[0.0, 20.0], [40.0, 20.0]]\nclusters = [{ name = \"C1\", at = [20.0, 20.0] }]",
                "[[wells]]\nname = \"W1\"\npath = [[0.0, 20.0], [40.0, 20.0]]\nclusters = [{ name = \"C1\", at = [14.0, 20.0] }]\n\n\
                 [[wells]]\nname = \"W2\"\npath = [[0.0, 26.0], [40.0, 26.0]]\nclusters = [{ name = \"D1\", at = [26.0, 26.0] }]",
            )
            .replace(
                "refine = [{ center = [20, 20], radius = 10, element_size = 0.5 }]",
                "refine = [{ center = [20, 20], radius = 12, element_size = 0.5 }]",
            )
            .replace(
                "duration = \"0.5 s\"",
                "duration = \"0.5 s\"\n\n[[schedule]]\nclusters = [\"D1\"]\nrate = \"0.005 m3/s\"\nduration = \"0.5 s\"\nstart = \"0 s\"",
            );
        assert!(
            text.contains("start = \"0 s\"") && text.contains("D1"),
            "{text}"
        );
        let s = Scenario::from_str(&text, "two_wells.toml").unwrap();
        let mut r = ScenarioRun::new(&s).unwrap();
        assert_eq!(r.sim.input.sources.len(), 2);
        while !r.finished() {
            r.step().unwrap();
            assert!(r.sim.balance_error() <= 1e-6);
            let p = r.well_pressures();
            assert!(p.iter().all(|&p| p > s.sxx), "{p:?}");
        }
        let c = r.cluster_states();
        let p = r.well_pressures();
        for (cs, q) in c.iter().zip([0.01, 0.005]) {
            let pumped = q * 0.5;
            assert!(
                (cs.volume_m3 - pumped).abs() <= TOL * pumped,
                "{} holds {:e} m³ of the {pumped:e} m³ its well pumped",
                cs.name,
                cs.volume_m3
            );
        }
        assert!((p[0] - p[1]).abs() > 1e3, "{p:?}");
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
            let before = (r.sim.unaccounted(), r.sim.stored(), r.sim.injected);
            r.step().unwrap();
            // What a step may leave unaccounted for (tests/coupled.rs).
            let left = (r.sim.unaccounted() - before.0).abs();
            let bound = crate::coupling::step_allowance(r.sim.injected - before.2, before.1);
            assert!(left <= bound, "{left:e} > {bound:e} at {} s", r.sim.time);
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
