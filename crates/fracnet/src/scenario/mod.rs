//! Scenario files (TOML, the contract of docs/scenario-reference.md): parsing, units, validation and
//! resolution to SI.
//!
//! A file is refused before any work starts when it misses a required key, has an unknown
//! key, a value of the wrong type, unit or dimension, or a value out of its physical range;
//! every [`ScenarioError`] names the file, line, key, what is wrong and what would be right.

pub mod units;

use crate::dfn::DfnSet;
use crate::material::Elasticity;
use crate::mechanics::{InterfaceStrength, MechanicsSettings, SolverKind, TangentStrategy};
use crate::mesh::{ConstraintSegment, InterfaceTag, MeshSpec, RefineZone};
use serde::{Deserialize, Serialize};
use units::{Dimension, Quantity};

/// The built-in default scenario (dissertation Table 3, three clusters).
pub const DEFAULT_SCENARIO: &str = include_str!("../../../../scenarios/default.toml");

/// One problem in a scenario file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{}: {key}: {message}", line.map(|l| l.to_string()).unwrap_or_else(|| "?".into()))]
pub struct ScenarioError {
    pub file: String,
    /// 1-based line, when it could be located.
    pub line: Option<usize>,
    /// Dotted key path, e.g. `rock.poisson_ratio` or `wells[0].clusters[1].at`.
    pub key: String,
    /// What is wrong and what would be right.
    pub message: String,
}

// ---------------------------------------------------------------- raw (as written)

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    simulation: RawSimulation,
    domain: RawDomain,
    stress: RawStress,
    rock: RawRock,
    fluid: RawFluid,
    #[serde(default)]
    natural_fractures: Vec<RawNaturalFracture>,
    natural_fracture_properties: Option<RawInterfaceProperties>,
    #[serde(default)]
    dfn_sets: Vec<RawDfnSet>,
    bedding_planes: Option<RawBeddingPlanes>,
    #[serde(default)]
    layers: Vec<RawLayer>,
    #[serde(default)]
    wells: Vec<RawWell>,
    #[serde(default)]
    schedule: Vec<RawStep>,
    #[serde(default)]
    solver: RawSolver,
    #[serde(default)]
    output: RawOutput,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawSimulation {
    name: String,
    #[serde(default = "default_seed")]
    seed: u64,
    output_interval: Option<Quantity>,
    end_time: Option<Quantity>,
}

fn default_seed() -> u64 {
    42
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawDomain {
    width: Quantity,
    height: Quantity,
    element_size: Quantity,
    thickness: Quantity,
    #[serde(default)]
    refine: Vec<RawRefine>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawRefine {
    center: [f64; 2],
    radius: Quantity,
    element_size: Quantity,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawStress {
    sxx: Quantity,
    syy: Quantity,
    sxy: Option<Quantity>,
    pore_pressure: Quantity,
    sxx_gradient: Option<Quantity>,
    syy_gradient: Option<Quantity>,
    datum: Option<Quantity>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawRock {
    youngs_modulus: Option<Quantity>,
    poisson_ratio: Option<f64>,
    elasticity: Option<toml::Value>,
    #[serde(default = "default_density")]
    density: f64,
    tensile_strength: Quantity,
    cohesion: Quantity,
    friction_angle: f64,
    residual_friction_angle: Option<f64>,
    permeability: Quantity,
    porosity: f64,
    compressibility: Option<Quantity>,
    fracture_toughness: Option<Quantity>,
}

fn default_density() -> f64 {
    2600.0
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawFluid {
    viscosity: Quantity,
    reservoir_viscosity: Option<Quantity>,
}

#[derive(Debug, Clone, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
struct RawInterfaceProperties {
    tensile_strength: Option<Quantity>,
    cohesion: Option<Quantity>,
    friction_angle: Option<f64>,
    residual_friction_angle: Option<f64>,
    dilation_angle: Option<f64>,
    permeability: Option<Quantity>,
    porosity: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawNaturalFracture {
    from: [f64; 2],
    to: [f64; 2],
    #[serde(flatten)]
    properties: RawInterfaceProperties,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawDfnSet {
    count: Option<i64>,
    /// Fracture length per area, m/m².
    density: Option<f64>,
    strike: [f64; 2],
    length: RawDfnLength,
    region: Option<RawRect>,
    #[serde(default)]
    zones: Vec<RawDensityZone>,
    #[serde(flatten)]
    properties: RawInterfaceProperties,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawDfnLength {
    min: Quantity,
    max: Quantity,
    exponent: f64,
    form: Option<String>,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawRect {
    min: [f64; 2],
    max: [f64; 2],
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawDensityZone {
    min: [f64; 2],
    max: [f64; 2],
    density: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawBeddingPlanes {
    spacing: Quantity,
    dip: f64,
    #[serde(default)]
    offset: f64,
    #[serde(flatten)]
    properties: RawInterfaceProperties,
}

/// A layer: the band between two contacts parallel to the bedding, with its own rock and
/// far-field stress (every key but `between` optional, defaulting to `[rock]` and
/// `[stress]`).
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawLayer {
    name: Option<String>,
    /// Where the lower and upper contacts cross x = 0, m.
    between: [Quantity; 2],
    youngs_modulus: Option<Quantity>,
    poisson_ratio: Option<f64>,
    elasticity: Option<toml::Value>,
    tensile_strength: Option<Quantity>,
    cohesion: Option<Quantity>,
    friction_angle: Option<f64>,
    residual_friction_angle: Option<f64>,
    permeability: Option<Quantity>,
    porosity: Option<f64>,
    sxx: Option<Quantity>,
    syy: Option<Quantity>,
    sxy: Option<Quantity>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawWell {
    name: String,
    path: Vec<[f64; 2]>,
    clusters: Vec<RawCluster>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawCluster {
    name: String,
    at: [f64; 2],
    perforations: Option<RawPerforations>,
    initial_fracture: Option<RawFlaw>,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawPerforations {
    count: u32,
    diameter: Quantity,
    #[serde(default = "default_cd")]
    discharge_coefficient: f64,
}

fn default_cd() -> f64 {
    0.8
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawFlaw {
    half_length: Quantity,
    angle: f64,
}

#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct RawStep {
    clusters: Vec<String>,
    rate: Quantity,
    duration: Option<Quantity>,
    volume: Option<Quantity>,
    shut_in: Option<Quantity>,
    start: Option<Quantity>,
}

#[derive(Debug, Clone, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
struct RawSolver {
    mechanics: Option<SolverKind>,
    tangent: Option<TangentStrategy>,
    coupled_newton: Option<crate::coupling::CoupledNewton>,
    regime_holds: Option<bool>,
    picard_relaxation: Option<f64>,
    picard_tolerance: Option<f64>,
    max_time_step: Option<Quantity>,
    min_width: Option<Quantity>,
    threads: Option<usize>,
    spring_thickness_fraction: Option<f64>,
    dr_tolerance: Option<f64>,
    dr_max_iterations: Option<usize>,
}

#[derive(Debug, Clone, Deserialize, Serialize, Default)]
#[serde(deny_unknown_fields)]
struct RawOutput {
    maps: Option<Vec<String>>,
    vtk: Option<bool>,
    effective_width: Option<Quantity>,
    compare: Option<Vec<String>>,
}

// ---------------------------------------------------------------- resolved (SI)

/// Strength, friction and flow properties of an interface family, SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct InterfaceProperties {
    pub strength: InterfaceStrength,
    /// Dilation angle on shear slip, degrees.
    pub dilation_angle_deg: f64,
    /// Permeability of the intact interface, m².
    pub permeability: f64,
    pub porosity: f64,
}

/// A layer of the section: the band between two contacts parallel to the bedding, with
/// its own rock and far-field stress.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Layer {
    pub name: String,
    /// Where the lower and upper contacts cross x = 0, m (`between`).
    pub between: [f64; 2],
    pub elasticity: Elasticity,
    /// Strength and leak-off properties of the layer's matrix.
    pub matrix: InterfaceProperties,
    /// Far-field total stresses in the layer, compression positive, Pa.
    pub sxx: f64,
    pub syy: f64,
    pub sxy: f64,
}

/// A perforation cluster.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cluster {
    pub name: String,
    pub well: usize,
    /// Position, m.
    pub at: [f64; 2],
    /// Initial flaw: half-length (m) and angle from +x (degrees).
    pub flaw_half_length: f64,
    pub flaw_angle_deg: f64,
    /// Limited-entry perforations: (count, diameter m, discharge coefficient).
    pub perforations: Option<(u32, f64, f64)>,
}

impl Cluster {
    /// The initial flaw's segment through the cluster, m.
    pub fn flaw(&self) -> ([f64; 2], [f64; 2]) {
        let (sn, cs) = self.flaw_angle_deg.to_radians().sin_cos();
        let h = self.flaw_half_length;
        (
            [self.at[0] - h * cs, self.at[1] - h * sn],
            [self.at[0] + h * cs, self.at[1] + h * sn],
        )
    }
}

/// A well.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Well {
    pub name: String,
    pub path: Vec<[f64; 2]>,
}

/// A pumping step.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Step {
    /// Cluster indices pumped together (all on one well).
    pub clusters: Vec<usize>,
    /// The well the clusters are on.
    pub well: usize,
    /// When pumping starts, s: the `start` key, or else the end of the previous step
    /// (with its shut-in).
    pub start: f64,
    /// Total rate, m³/s.
    pub rate: f64,
    /// Pumping time, s.
    pub duration: f64,
    /// Pause after the step, s.
    pub shut_in: f64,
}

/// A validated scenario in SI units with every default filled in.
#[derive(Debug, Clone, Serialize)]
pub struct Scenario {
    pub file: String,
    pub name: String,
    pub seed: u64,
    pub output_interval: f64,
    pub end_time: f64,
    pub width: f64,
    pub height: f64,
    pub element_size: f64,
    pub thickness: f64,
    pub refine: Vec<RefineZone>,
    /// Far-field total stresses, compression positive, Pa.
    pub sxx: f64,
    pub syy: f64,
    pub sxy: f64,
    pub pore_pressure: f64,
    /// Rise of sxx and syy with depth (−y), Pa/m; 0 without gradients.
    pub sxx_gradient: f64,
    pub syy_gradient: f64,
    /// y at which `sxx`, `syy` (and the layers' stresses) hold, m.
    pub stress_datum: f64,
    pub elasticity: Elasticity,
    pub density: f64,
    pub matrix: InterfaceProperties,
    pub compressibility: f64,
    pub fracture_toughness: Option<f64>,
    pub viscosity: f64,
    pub reservoir_viscosity: f64,
    /// Natural fracture segments (m) with their properties.
    /// Explicit natural fractures, then the generated ones (`dfn`, in the same order).
    pub natural_fractures: Vec<([f64; 2], [f64; 2], InterfaceProperties)>,
    /// The fractures generated by `[[dfn_sets]]` (also the tail of `natural_fractures`).
    pub dfn: Vec<crate::dfn::Fracture>,
    /// Candidates the generator redrew to keep its clearance.
    pub dfn_redrawn: usize,
    /// The `[[dfn_sets]]` the generated fractures were drawn from (their properties are
    /// on the fractures).
    pub dfn_sets: Vec<DfnSet>,
    /// Bedding plane segments clipped to the domain, with the set's properties.
    pub bedding_planes: Vec<([f64; 2], [f64; 2])>,
    pub bedding_properties: Option<InterfaceProperties>,
    /// Layers with their own rock and stress (`[[layers]]`), in the order written.
    pub layers: Vec<Layer>,
    /// Dip of the layer contacts, degrees: the bedding planes' dip, else 0.
    pub layer_dip: f64,
    pub wells: Vec<Well>,
    pub clusters: Vec<Cluster>,
    pub schedule: Vec<Step>,
    pub solver: SolverKind,
    pub mechanics: MechanicsSettings,
    /// How Newton solves a step (`[solver] coupled_newton`, default monolithic).
    pub coupled_newton: crate::coupling::CoupledNewton,
    /// Whether the nested Newton holds the regimes of cycling springs
    /// (`[solver] regime_holds`, default true).
    pub regime_holds: bool,
    pub picard_relaxation: f64,
    /// Largest relative pressure correction at which a step's coupled iteration ends
    /// (`[solver] picard_tolerance`, default 1e-6; the volume balance must hold too).
    pub picard_tolerance: f64,
    pub max_time_step: f64,
    /// Numerical floor of the hydraulic width, m (`[solver] min_width`, default 10 µm).
    pub min_width: f64,
    pub threads: usize,
    pub maps: Vec<String>,
    pub vtk: bool,
    /// Propped-width threshold, m.
    pub effective_width: f64,
    /// Analytical solutions drawn beside the run's histories (`COMPARE_NAMES`).
    pub compare: Vec<String>,
}

/// Acceleration of gravity, m/s², for the body force of a section whose vertical stress
/// rises with depth.
pub const GRAVITY: f64 = 9.80665;

/// Default `[solver] picard_tolerance`. Break decisions hang on the converged state, so
/// a looser tolerance changes which interfaces break when: on validation_pkn the
/// half-length at 20 s is 20.8 / 21.8 / 18.9 / 18.7 m at 1e-4 / 1e-5 / 1e-6 / 1e-8, and
/// on the Table 3 default 1e-4 lets the middle cluster take the fluid instead of an outer
/// one. 1e-6 and 1e-8 agree within 1 % on validation_pkn.
pub const DEFAULT_PICARD_TOLERANCE: f64 = 1e-6;

/// Reference solutions `[output] compare` accepts: `pkn` (Nordgren's exact solution and the
/// dissertation's Perkins–Kern curves, eq. 3.1–3.3) and `kgd` (plane-strain M- and
/// K-vertices), each for the first schedule step's rate shared by its clusters.
pub const COMPARE_NAMES: [&str; 2] = ["pkn", "kgd"];

/// Map names `[output] maps` accepts.
pub const MAP_NAMES: [&str; 5] = [
    "pressure",
    "width",
    "failure_mode",
    "stress_xx",
    "stress_yy",
];

/// The text of the input file at `path` (a `what`: scenario, study) and its name, or the
/// error naming it.
pub(crate) fn read_input(
    path: &std::path::Path,
    what: &str,
) -> Result<(String, String), Vec<ScenarioError>> {
    let file = path.display().to_string();
    match std::fs::read_to_string(path) {
        Ok(text) => Ok((text, file)),
        Err(e) => Err(vec![ScenarioError {
            file,
            line: None,
            key: "(file)".into(),
            message: format!("cannot read the {what}: {e}"),
        }]),
    }
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn from_file(path: &std::path::Path) -> Result<Scenario, Vec<ScenarioError>> {
        let (text, file) = read_input(path, "scenario")?;
        Scenario::from_str(&text, &file)
    }

    /// Parses and validates scenario text; `file` names it in messages.
    pub fn from_str(text: &str, file: &str) -> Result<Scenario, Vec<ScenarioError>> {
        let raw: RawScenario = toml::from_str(text).map_err(|e| vec![toml_error(e, text, file)])?;
        let mut r = Resolver {
            text,
            file,
            errors: Vec::new(),
        };
        let s = r.resolve(raw);
        if r.errors.is_empty() {
            Ok(s)
        } else {
            Err(r.errors)
        }
    }

    /// The built-in default scenario.
    pub fn default_scenario() -> Scenario {
        Scenario::from_str(DEFAULT_SCENARIO, "(built-in default)")
            .expect("the built-in scenario is valid")
    }

    /// Every weakness inserted into the mesh as a constraint.
    pub fn constraints(&self) -> Vec<ConstraintSegment> {
        let mut out: Vec<ConstraintSegment> = self
            .natural_fractures
            .iter()
            .enumerate()
            .map(|(i, (a, b, _))| ConstraintSegment {
                from: *a,
                to: *b,
                tag: InterfaceTag::NaturalFracture(i as u32),
            })
            .collect();
        out.extend(
            self.bedding_planes
                .iter()
                .enumerate()
                .map(|(i, (a, b))| ConstraintSegment {
                    from: *a,
                    to: *b,
                    tag: InterfaceTag::BeddingPlane(i as u32),
                }),
        );
        out.extend(
            self.layer_contacts()
                .into_iter()
                .map(|(from, to)| ConstraintSegment {
                    from,
                    to,
                    tag: InterfaceTag::Matrix,
                }),
        );
        out
    }

    /// Unit normal of the layer contacts (and bedding planes).
    pub fn layer_normal(&self) -> [f64; 2] {
        let (s, c) = self.layer_dip.to_radians().sin_cos();
        [-s, c]
    }

    /// The layer holding point `p` (its index in `layers`), `None` for the base rock.
    pub fn layer_of(&self, p: [f64; 2]) -> Option<usize> {
        let n = self.layer_normal();
        let d = n[0] * p[0] + n[1] * p[1];
        self.layers.iter().position(|l| {
            let [lo, hi] = l.between.map(|y| n[1] * y);
            d >= lo && d < hi
        })
    }

    /// Contacts of the layers inserted into the mesh: each layer bound crossing the
    /// domain that is not already a bedding plane, clipped to the domain.
    pub fn layer_contacts(&self) -> Vec<([f64; 2], [f64; 2])> {
        let mut out: Vec<([f64; 2], [f64; 2])> = Vec::new();
        let n = self.layer_normal();
        let on_plane = |seg: &([f64; 2], [f64; 2]), d: f64| {
            (n[0] * seg.0[0] + n[1] * seg.0[1] - d).abs() <= 1e-6 * self.element_size
        };
        for l in &self.layers {
            for y in l.between {
                let d = n[1] * y;
                let Some(seg) = domain_line(self.width, self.height, self.layer_dip, y) else {
                    continue;
                };
                if self.bedding_planes.iter().any(|b| on_plane(b, d))
                    || out.iter().any(|b| on_plane(b, d))
                {
                    continue;
                }
                out.push(seg);
            }
        }
        out
    }

    /// The mesh specification: domain, constraints, cluster points, seed.
    pub fn mesh_spec(&self) -> MeshSpec {
        MeshSpec {
            width: self.width,
            height: self.height,
            element_size: self.element_size,
            refine: self.refine.clone(),
            constraints: self.constraints(),
            points: self.clusters.iter().map(|c| c.at).collect(),
            seed: self.seed,
            min_angle_deg: 25.0,
        }
    }

    /// The rock of the mechanical model.
    pub fn rock(&self) -> crate::mechanics::Rock {
        crate::mechanics::Rock {
            elasticity: self.elasticity.clone(),
            density: self.density,
            matrix: self.matrix.strength,
            natural_fractures: self
                .natural_fractures
                .iter()
                .map(|(_, _, p)| p.strength)
                .collect(),
            bedding_planes: self.bedding_properties.iter().map(|p| p.strength).collect(),
            fracture_energy: self.fracture_energy(),
        }
    }

    /// Fracture energy G_c = K_Ic² (1 − ν²) / E (J/m²) when a fracture toughness is given;
    /// for anisotropic rock E and ν are those along the bedding (E_h, ν_h) or x.
    pub fn fracture_energy(&self) -> Option<f64> {
        let (e, nu) = match self.elasticity {
            Elasticity::Isotropic {
                youngs_modulus,
                poisson_ratio,
            } => (youngs_modulus, poisson_ratio),
            Elasticity::TransverselyIsotropic { e_h, nu_h, .. } => (e_h, nu_h),
            Elasticity::Orthotropic { e_x, nu_xy, .. } => (e_x, nu_xy),
        };
        self.fracture_toughness.map(|k| k * k * (1.0 - nu * nu) / e)
    }
}

/// Line number (1-based) of byte offset `pos` in `text`.
fn line_of(text: &str, pos: usize) -> usize {
    text[..pos.min(text.len())].matches('\n').count() + 1
}

pub(crate) fn toml_error(e: toml::de::Error, text: &str, file: &str) -> ScenarioError {
    let line = e.span().map(|s| line_of(text, s.start));
    let message = e.message().trim().replace('\n', " ");
    // The enclosing table: the nearest header at or above the error's line.
    let lines: Vec<&str> = text.lines().collect();
    let table = line
        .and_then(|l| {
            lines[..l.min(lines.len())]
                .iter()
                .rev()
                .find(|t| t.trim_start().starts_with('['))
                .map(|t| {
                    t.trim()
                        .trim_matches(|c| c == '[' || c == ']')
                        .trim()
                        .to_string()
                })
        })
        .unwrap_or_default();
    let join = |k: &str| {
        if table.is_empty() {
            k.to_string()
        } else {
            format!("{table}.{k}")
        }
    };
    let backticked = |m: &str, pat: &str| -> Option<String> {
        let i = m.find(pat)? + pat.len();
        let rest = &m[i..];
        Some(rest[..rest.find('`')?].to_string())
    };
    let key = if let Some(k) = backticked(&message, "missing field `") {
        join(&k)
    } else if let Some(k) = backticked(&message, "unknown field `") {
        join(&k)
    } else if let Some(t) = line
        .and_then(|l| lines.get(l - 1))
        .filter(|t| t.contains('='))
    {
        join(t.split('=').next().unwrap_or("").trim())
    } else {
        "(syntax)".into()
    };
    let hint = if message.contains("unknown field") {
        " (check the spelling against docs/scenario-reference.md)"
    } else if message.contains("missing field") {
        " (add it: see docs/scenario-reference.md for its meaning and unit)"
    } else {
        ""
    };
    ScenarioError {
        file: file.into(),
        line,
        key,
        message: format!("{message}{hint}"),
    }
}

struct Resolver<'a> {
    text: &'a str,
    file: &'a str,
    errors: Vec<ScenarioError>,
}

impl Resolver<'_> {
    /// Finds the line of `key` (last path segment) inside table `table` (the `index`-th
    /// occurrence for arrays of tables).
    fn locate(&self, table: &str, index: usize, key: &str) -> Option<usize> {
        let mut seen = 0usize;
        let mut inside = table.is_empty();
        let mut table_line = None;
        for (i, line) in self.text.lines().enumerate() {
            let t = line.trim();
            if t.starts_with('[') {
                let name = t.trim_matches(|c| c == '[' || c == ']').trim();
                let name = name.split(']').next().unwrap_or("").trim();
                if name == table {
                    if seen == index {
                        inside = true;
                        table_line = Some(i + 1);
                    } else {
                        inside = false;
                    }
                    seen += 1;
                } else {
                    inside = false;
                }
                continue;
            }
            if inside {
                let k = t.split('=').next().unwrap_or("").trim();
                if k == key || t.contains(&format!("{key} =")) || t.contains(&format!("{key}=")) {
                    return Some(i + 1);
                }
            }
        }
        table_line
    }

    /// Records an error at `path` for each of `names` not in `known` ("unknown WHAT 'x'
    /// (known: …)").
    fn known_names(&mut self, path: &str, names: &[String], known: &[&str], what: &str) {
        for n in names.iter().filter(|n| !known.contains(&n.as_str())) {
            self.err(
                path,
                format!("unknown {what} '{n}' (known: {})", known.join(", ")),
            );
        }
    }

    fn err(&mut self, path: &str, message: String) {
        let (table, index, key) = split_path(path);
        let line = self.locate(table, index, key);
        self.errors.push(ScenarioError {
            file: self.file.into(),
            line,
            key: path.into(),
            message,
        });
    }

    /// A quantity in SI, checked against a range; records an error and returns NaN.
    fn q(&mut self, path: &str, q: &Quantity, dim: Dimension, range: Range) -> f64 {
        match q.si(dim) {
            Ok(v) => {
                if let Some(msg) = range.check(v) {
                    self.err(path, format!("{v} {} is out of range: {msg}", dim.si()));
                    f64::NAN
                } else {
                    v
                }
            }
            Err(e) => {
                self.err(
                    path,
                    format!("{e} (expected {}, SI unit {})", dim.examples(), dim.si()),
                );
                f64::NAN
            }
        }
    }

    /// `rock.elasticity` with its moduli (E, G of any kind) written with units read as Pa,
    /// so that `e_h = "40 GPa"` reads like `youngs_modulus = "40 GPa"`; ratios and angles
    /// stay as written.
    fn moduli_in_pa(&mut self, prefix: &str, v: &toml::Value) -> toml::Value {
        let mut v = v.clone();
        if let Some(t) = v.as_table_mut() {
            for (key, x) in t.iter_mut() {
                let modulus =
                    key == "youngs_modulus" || key.starts_with("e_") || key.starts_with("g_");
                if let (true, Some(text)) = (modulus, x.as_str()) {
                    let q = Quantity::Text(text.to_string());
                    let pa = self.q(
                        &format!("{prefix}.elasticity.{key}"),
                        &q,
                        Dimension::Pressure,
                        Range::Positive,
                    );
                    *x = toml::Value::Float(pa);
                }
            }
        }
        v
    }

    /// `rock.elasticity` in Pa (`moduli_in_pa`) with the anisotropy axes following the
    /// laminae: a transversely isotropic rock without its own `dip` takes the bedding
    /// planes' dip, and one whose `dip` differs from theirs is refused.
    fn laminae_dip(
        &mut self,
        prefix: &str,
        v: &toml::Value,
        bedding_dip: Option<f64>,
    ) -> toml::Value {
        let mut v = self.moduli_in_pa(prefix, v);
        let dip_key = format!("{prefix}.elasticity.dip");
        let Some(t) = v.as_table_mut() else {
            return v;
        };
        if t.get("kind").and_then(|k| k.as_str()) != Some("transversely_isotropic") {
            return v;
        }
        let own = t
            .get("dip")
            .and_then(|d| d.as_float().or(d.as_integer().map(|i| i as f64)));
        match (own, bedding_dip) {
            (None, Some(b)) => {
                t.insert("dip".into(), toml::Value::Float(b));
            }
            (None, None) => self.err(
                &dip_key,
                "a transversely isotropic rock needs the direction of its bedding: give \
                 `dip` (degrees from +x), or a [bedding_planes] set whose dip it then takes"
                    .into(),
            ),
            (Some(d), Some(b)) if (d - b).abs() > 1e-9 => self.err(
                &dip_key,
                format!(
                    "the rock's bedding dips {d}° but the bedding planes dip {b}°: in laminated \
                     rock the anisotropy follows the laminae; drop `dip` here to take the \
                     bedding planes' {b}°"
                ),
            ),
            _ => {}
        }
        v
    }

    /// The elasticity under `prefix` from its `elasticity` table or its `youngs_modulus`
    /// and `poisson_ratio`, checked. A layer (`base` given) may give none (it takes the
    /// base rock's) or, over an isotropic base, only one of E and ν.
    fn elasticity_of(
        &mut self,
        prefix: &str,
        (table, youngs, poisson): (&Option<toml::Value>, &Option<Quantity>, Option<f64>),
        bedding_dip: Option<f64>,
        base: Option<&Elasticity>,
    ) -> Elasticity {
        let base_iso = match base {
            Some(Elasticity::Isotropic {
                youngs_modulus,
                poisson_ratio,
            }) => Some((*youngs_modulus, *poisson_ratio)),
            _ => None,
        };
        let key = |k: &str| format!("{prefix}.{k}");
        let e = match (table, youngs, poisson, base_iso) {
            (Some(v), None, None, _) => {
                match self
                    .laminae_dip(prefix, v, bedding_dip)
                    .try_into::<Elasticity>()
                {
                    Ok(e) => e,
                    Err(e) => {
                        self.err(
                            &key("elasticity"),
                            format!(
                                "{} (kinds: isotropic, transversely_isotropic, orthotropic)",
                                e.message()
                            ),
                        );
                        Elasticity::isotropic(1.0, 0.0)
                    }
                }
            }
            (None, None, None, _) if base.is_some() => base.cloned().unwrap(),
            (None, Some(e), Some(nu), _) => {
                let e = self.q(
                    &key("youngs_modulus"),
                    e,
                    Dimension::Pressure,
                    Range::Positive,
                );
                let nu = self.num(&key("poisson_ratio"), nu, Range::Poisson);
                Elasticity::isotropic(e, nu)
            }
            (None, Some(e), None, Some((_, nu))) => {
                let e = self.q(
                    &key("youngs_modulus"),
                    e,
                    Dimension::Pressure,
                    Range::Positive,
                );
                Elasticity::isotropic(e, nu)
            }
            (None, None, Some(nu), Some((e, _))) => {
                let nu = self.num(&key("poisson_ratio"), nu, Range::Poisson);
                Elasticity::isotropic(e, nu)
            }
            _ => {
                self.err(
                    &key("youngs_modulus"),
                    "give either youngs_modulus and poisson_ratio (isotropic) or elasticity = { kind = ... }, not both and not neither".into(),
                );
                Elasticity::isotropic(1.0, 0.0)
            }
        };
        if let Err(err) = e.validate() {
            if self.errors.is_empty() {
                self.err(&key("elasticity"), err.to_string());
            }
        }
        e
    }

    /// The `[[layers]]`, checked: contacts ordered and inside the domain, layers not
    /// overlapping, contacts on a bedding plane or clear of them, and a stress whose
    /// traction on the contacts is that of `[stress]` (equilibrium across a contact allows
    /// only the stress along it to differ).
    #[allow(clippy::too_many_arguments)]
    fn layers(
        &mut self,
        raw: &[RawLayer],
        base: (&Elasticity, &InterfaceProperties, [f64; 3]),
        dip: f64,
        bedding: &[([f64; 2], [f64; 2])],
        (width, height, element_size): (f64, f64, f64),
        bedding_dip: Option<f64>,
    ) -> Vec<Layer> {
        use Dimension as D;
        let (elasticity, matrix, [sxx, syy, sxy]) = base;
        let mut out: Vec<Layer> = Vec::new();
        if !raw.is_empty() && dip.abs() > 80.0 {
            self.err(
                "layers[0].between",
                format!(
 "layers follow the bedding, which dips {dip}° here: contacts that steep cannot be placed by where they cross x = 0 (use |dip| ≤ 80°)"
                ),
            );
            return out;
        }
        let (sn, cs) = dip.to_radians().sin_cos();
        let n = [-sn, cs];
        for (i, l) in raw.iter().enumerate() {
            let p = format!("layers[{i}]");
            let key = |k: &str| format!("{p}.{k}");
            let between =
                [0, 1].map(|k| self.q(&key("between"), &l.between[k], D::Length, Range::Any));
            if between[0].is_finite() && between[1].is_finite() {
                if between[0] >= between[1] {
                    self.err(
                        &key("between"),
                        format!(
 "[{}, {}]: give the lower contact first, then the upper one (where they cross x = 0, m)",
                            between[0], between[1]
                        ),
                    );
                }
                // Offsets of the domain's corners along the normal, over n_y.
                let ds = [[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]]
                    .map(|c: [f64; 2]| (n[0] * c[0] + n[1] * c[1]) / n[1]);
                let lo = ds.iter().copied().fold(f64::INFINITY, f64::min);
                let hi = ds.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                if between[1] <= lo || between[0] >= hi {
                    self.err(
                        &key("between"),
                        format!(
 "[{}, {}] m misses the domain: at this dip contacts crossing it cross x = 0 between {lo:.3} and {hi:.3} m",
                            between[0], between[1]
                        ),
                    );
                }
                for (j, other) in out.iter().enumerate() {
                    if between[0] < other.between[1] && other.between[0] < between[1] {
                        self.err(
                            &key("between"),
                            format!(
 "[{}, {}] overlaps layer {j} ('{}', [{}, {}]): layers must not overlap",
                                between[0], between[1], other.name, other.between[0],
                                other.between[1]
                            ),
                        );
                    }
                }
                for y in between {
                    let d = n[1] * y;
                    let gap = bedding
                        .iter()
                        .map(|b| (n[0] * b.0[0] + n[1] * b.0[1] - d).abs())
                        .fold(f64::INFINITY, f64::min);
                    if gap > 1e-6 * element_size && gap < 0.5 * element_size {
                        self.err(
                            &key("between"),
                            format!(
 "the contact at {y} m is {gap:.3} m from a bedding plane: put it on the plane or at least half an element size ({:.3} m) away",
                                0.5 * element_size
                            ),
                        );
                    }
                }
            }
            let e = self.elasticity_of(
                &p,
                (&l.elasticity, &l.youngs_modulus, l.poisson_ratio),
                bedding_dip,
                Some(elasticity),
            );
            let props = RawInterfaceProperties {
                tensile_strength: l.tensile_strength.clone(),
                cohesion: l.cohesion.clone(),
                friction_angle: l.friction_angle,
                residual_friction_angle: l.residual_friction_angle,
                dilation_angle: None,
                permeability: l.permeability.clone(),
                porosity: l.porosity,
            };
            let m = self.interface(&p, &props, matrix);
            let mut stress = |k: &str, q: &Option<Quantity>, d: f64| match q {
                Some(q) => self.q(&key(k), q, D::Pressure, Range::Any),
                None => d,
            };
            let (lx, ly, lxy) = (
                stress("sxx", &l.sxx, sxx),
                stress("syy", &l.syy, syy),
                stress("sxy", &l.sxy, sxy),
            );
            // Traction jump on the contacts, Pa.
            let (dx, dy, dxy) = (lx - sxx, ly - syy, lxy - sxy);
            let jump = [dx * n[0] + dxy * n[1], dxy * n[0] + dy * n[1]];
            let scale = [sxx, syy, sxy, lx, ly, lxy]
                .iter()
                .fold(1.0f64, |m, v| m.max(v.abs()));
            if jump[0].hypot(jump[1]) > 1e-9 * scale {
                let which = if l.syy.is_some() {
                    "syy"
                } else if l.sxy.is_some() {
                    "sxy"
                } else {
                    "sxx"
                };
                self.err(
                    &key(which),
                    format!(
 "the stress must be in equilibrium across the layer's contacts (dip {dip}°): its traction on them differs from that of [stress] by ({:.4}, {:.4}) MPa; only the stress along the contacts may differ between layers (with horizontal contacts: sxx alone)",
                        jump[0] * 1e-6,
                        jump[1] * 1e-6
                    ),
                );
            }
            out.push(Layer {
                name: l.name.clone().unwrap_or_else(|| format!("layer {i}")),
                between,
                elasticity: e,
                matrix: m,
                sxx: lx,
                syy: ly,
                sxy: lxy,
            });
        }
        out
    }

    /// One `[[dfn_sets]]` entry, checked, in SI units, with its interface properties.
    fn dfn_set(
        &mut self,
        k: usize,
        raw: &RawDfnSet,
        width: f64,
        height: f64,
        base: &InterfaceProperties,
    ) -> (DfnSet, InterfaceProperties) {
        use crate::dfn::{Abundance, DensityZone, LengthForm, Rect};
        let p = format!("dfn_sets[{k}]");
        let abundance = match (raw.count, raw.density) {
            (Some(n), None) if n >= 1 => Abundance::Count(n as usize),
            (Some(n), None) => {
                self.err(
                    &format!("{p}.count"),
                    format!("count = {n}: give at least 1 fracture"),
                );
                Abundance::Count(0)
            }
            (None, Some(d)) => {
                Abundance::Density(self.num(&format!("{p}.density"), d, Range::Positive))
            }
            _ => {
                self.err(&format!("{p}.count"), "give either count (fractures) or density (fracture length per area, m/m²), not both and not neither".into());
                Abundance::Count(0)
            }
        };
        let strike = raw.strike;
        let strike_ok = strike
            .iter()
            .all(|s| s.is_finite() && (-180.0..=180.0).contains(s));
        if !strike_ok || strike[0] > strike[1] {
            self.err(
                &format!("{p}.strike"),
                format!("strike = [{}, {}]: give [min, max] in degrees from +x, both within [-180, 180], min ≤ max", strike[0], strike[1]),
            );
        }
        let len = &raw.length;
        let min = self.q(
            &format!("{p}.length.min"),
            &len.min,
            Dimension::Length,
            Range::Positive,
        );
        let max = self.q(
            &format!("{p}.length.max"),
            &len.max,
            Dimension::Length,
            Range::Positive,
        );
        if min.is_finite() && max.is_finite() && max <= min {
            self.err(
                &format!("{p}.length.max"),
                format!(
                    "the length range [{min}, {max}] m is empty or inverted: max must exceed min"
                ),
            );
        }
        let form = match len.form.as_deref() {
            None | Some("frequency") => LengthForm::Frequency,
            Some("pareto") => LengthForm::Pareto,
            Some(other) => {
                self.err(&format!("{p}.length.form"), format!("unknown form '{other}': \"frequency\" (eq. 5.3, exponent > 0) or \"pareto\" (eq. 5.1, exponent > 1)"));
                LengthForm::Frequency
            }
        };
        let exponent = len.exponent;
        let least = if form == LengthForm::Pareto { 1.0 } else { 0.0 };
        if !(exponent.is_finite() && exponent > least) {
            self.err(
                &format!("{p}.length.exponent"),
                format!(
                    "exponent = {exponent}: the {} form needs a finite exponent > {least}",
                    if form == LengthForm::Pareto {
                        "pareto"
                    } else {
                        "frequency"
                    }
                ),
            );
        }
        let rect = |r: &mut Self, path: String, min: [f64; 2], max: [f64; 2]| {
            let a = r.point(&path, min, width, height);
            let b = r.point(&path, max, width, height);
            if !(a[0] < b[0] && a[1] < b[1]) {
                r.err(
                    &path,
                    "give min = [x, y] below and left of max = [x, y]".into(),
                );
            }
            Rect { min: a, max: b }
        };
        let region = match raw.region {
            Some(r) => rect(self, format!("{p}.region"), r.min, r.max),
            None => Rect {
                min: [0.0, 0.0],
                max: [width, height],
            },
        };
        let zones = raw
            .zones
            .iter()
            .enumerate()
            .map(|(i, z)| {
                let path = format!("{p}.zones[{i}]");
                let r = rect(self, path.clone(), z.min, z.max);
                let density = self.num(&format!("{path}.density"), z.density, Range::NonNegative);
                DensityZone { rect: r, density }
            })
            .collect();
        let props = self.interface(&p, &raw.properties, base);
        (
            DfnSet {
                abundance,
                strike,
                min_length: min,
                max_length: max,
                exponent,
                form,
                region,
                zones,
            },
            props,
        )
    }

    fn num(&mut self, path: &str, v: f64, range: Range) -> f64 {
        if !v.is_finite() {
            self.err(path, "the value is not a finite number".into());
            return f64::NAN;
        }
        if let Some(msg) = range.check(v) {
            self.err(path, format!("{v} is out of range: {msg}"));
            return f64::NAN;
        }
        v
    }

    fn point(&mut self, path: &str, p: [f64; 2], w: f64, h: f64) -> [f64; 2] {
        if !p.iter().all(|c| c.is_finite()) {
            self.err(path, "coordinates must be finite numbers".into());
        } else if !(p[0] >= 0.0 && p[0] <= w && p[1] >= 0.0 && p[1] <= h) {
            self.err(
                path,
                format!(
                    "point [{}, {}] lies outside the domain [0, {w}] × [0, {h}] m",
                    p[0], p[1]
                ),
            );
        }
        p
    }

    /// Interface properties under `prefix` (e.g. `rock`, `natural_fractures[2]`), each
    /// missing key taken from `base`.
    fn interface(
        &mut self,
        prefix: &str,
        raw: &RawInterfaceProperties,
        base: &InterfaceProperties,
    ) -> InterfaceProperties {
        let key = |k: &str| format!("{prefix}.{k}");
        let pressure = |r: &mut Self, k: &str, q: &Option<Quantity>, d: f64| match q {
            Some(q) => r.q(&key(k), q, Dimension::Pressure, Range::NonNegative),
            None => d,
        };
        let tensile = pressure(
            self,
            "tensile_strength",
            &raw.tensile_strength,
            base.strength.tensile_strength,
        );
        let cohesion = pressure(self, "cohesion", &raw.cohesion, base.strength.cohesion);
        let angle = |r: &mut Self, k: &str, v: Option<f64>, d: f64| match v {
            Some(v) => r.num(&key(k), v, Range::Angle),
            None => d,
        };
        let friction = angle(
            self,
            "friction_angle",
            raw.friction_angle,
            base.strength.friction_angle_deg,
        );
        // Unset, the residual angle is this level's friction angle when the level sets
        // one, else the residual angle of the level above.
        let residual_default = if raw.friction_angle.is_some() {
            friction
        } else {
            base.strength.residual_friction_angle_deg
        };
        let residual = angle(
            self,
            "residual_friction_angle",
            raw.residual_friction_angle,
            residual_default,
        );
        let dilation = angle(
            self,
            "dilation_angle",
            raw.dilation_angle,
            base.dilation_angle_deg,
        );
        let permeability = match &raw.permeability {
            Some(q) => self.q(
                &key("permeability"),
                q,
                Dimension::Permeability,
                Range::NonNegative,
            ),
            None => base.permeability,
        };
        let porosity = match raw.porosity {
            Some(v) => self.num(&key("porosity"), v, Range::Fraction),
            None => base.porosity,
        };
        InterfaceProperties {
            strength: InterfaceStrength {
                tensile_strength: tensile,
                cohesion,
                friction_angle_deg: friction,
                residual_friction_angle_deg: residual,
            },
            dilation_angle_deg: dilation,
            permeability,
            porosity,
        }
    }

    fn resolve(&mut self, raw: RawScenario) -> Scenario {
        use Dimension as D;
        use Range as R;
        let sim = &raw.simulation;
        let output_interval = match &sim.output_interval {
            Some(q) => self.q("simulation.output_interval", q, D::Time, R::Positive),
            None => 5.0,
        };
        let dom = &raw.domain;
        let width = self.q("domain.width", &dom.width, D::Length, R::Positive);
        let height = self.q("domain.height", &dom.height, D::Length, R::Positive);
        let element_size = self.q(
            "domain.element_size",
            &dom.element_size,
            D::Length,
            R::Positive,
        );
        let thickness = self.q("domain.thickness", &dom.thickness, D::Length, R::Positive);
        if element_size.is_finite()
            && width.is_finite()
            && height.is_finite()
            && element_size > 0.5 * width.min(height)
        {
            self.err(
                "domain.element_size",
                format!(
                    "{element_size} m is larger than half the smaller side of the domain ({} m)",
                    0.5 * width.min(height)
                ),
            );
        }
        let mut refine = Vec::new();
        for (i, z) in dom.refine.iter().enumerate() {
            let p = format!("domain.refine[{i}]");
            let radius = self.q(&format!("{p}.radius"), &z.radius, D::Length, R::Positive);
            let size = self.q(
                &format!("{p}.element_size"),
                &z.element_size,
                D::Length,
                R::Positive,
            );
            let center = self.point(&format!("{p}.center"), z.center, width, height);
            refine.push(RefineZone {
                center,
                radius,
                element_size: size,
            });
        }
        let st = &raw.stress;
        let sxx = self.q("stress.sxx", &st.sxx, D::Pressure, R::Any);
        let syy = self.q("stress.syy", &st.syy, D::Pressure, R::Any);
        let sxy = match &st.sxy {
            Some(q) => self.q("stress.sxy", q, D::Pressure, R::Any),
            None => 0.0,
        };
        let pore_pressure = self.q(
            "stress.pore_pressure",
            &st.pore_pressure,
            D::Pressure,
            R::NonNegative,
        );
        let gradient = |r: &mut Self, k: &str, q: &Option<Quantity>| match q {
            Some(q) => r.q(&format!("stress.{k}"), q, D::StressGradient, R::Any),
            None => 0.0,
        };
        let sxx_gradient = gradient(self, "sxx_gradient", &st.sxx_gradient);
        let syy_gradient = gradient(self, "syy_gradient", &st.syy_gradient);
        let stress_datum = match &st.datum {
            Some(q) => self.q("stress.datum", q, D::Length, R::Any),
            None => 0.5 * height,
        };
        let rock = &raw.rock;
        let bedding_dip = raw.bedding_planes.as_ref().map(|b| b.dip);
        let elasticity = self.elasticity_of(
            "rock",
            (&rock.elasticity, &rock.youngs_modulus, rock.poisson_ratio),
            bedding_dip,
            None,
        );
        let density = self.num("rock.density", rock.density, R::Positive);
        let weight = density * GRAVITY;
        if syy_gradient != 0.0 && (syy_gradient - weight).abs() > 1e-3 * weight {
            self.err(
                "stress.syy_gradient",
                format!(
                    "{:.4} kPa/m: in a vertical section the vertical stress rises with depth by \
                     the rock's weight, ρ g = {:.4} kPa/m for rock.density = {density} kg/m³, \
                     for the section to start in equilibrium; give syy_gradient = \"{:.4} \
                     kPa/m\" or change the density",
                    syy_gradient * 1e-3,
                    weight * 1e-3,
                    weight * 1e-3
                ),
            );
        }
        let base = InterfaceProperties {
            strength: InterfaceStrength::new(0.0, 0.0, 30.0),
            dilation_angle_deg: 0.0,
            permeability: 0.0,
            porosity: 0.0,
        };
        let matrix_raw = RawInterfaceProperties {
            tensile_strength: Some(rock.tensile_strength.clone()),
            cohesion: Some(rock.cohesion.clone()),
            friction_angle: Some(rock.friction_angle),
            residual_friction_angle: rock.residual_friction_angle,
            dilation_angle: None,
            permeability: Some(rock.permeability.clone()),
            porosity: Some(rock.porosity),
        };
        let matrix = self.interface("rock", &matrix_raw, &base);
        let compressibility = match &rock.compressibility {
            Some(q) => self.q(
                "rock.compressibility",
                q,
                D::Compressibility,
                R::NonNegative,
            ),
            None => 1e-9,
        };
        let fracture_toughness = rock
            .fracture_toughness
            .as_ref()
            .map(|q| self.q("rock.fracture_toughness", q, D::Toughness, R::Positive));
        let fl = &raw.fluid;
        let viscosity = self.q("fluid.viscosity", &fl.viscosity, D::Viscosity, R::Positive);
        let reservoir_viscosity = match &fl.reservoir_viscosity {
            Some(q) => self.q("fluid.reservoir_viscosity", q, D::Viscosity, R::Positive),
            None => 2e-5,
        };
        let nf_default = match &raw.natural_fracture_properties {
            Some(p) => self.interface("natural_fracture_properties", p, &matrix),
            None => matrix,
        };
        let mut natural_fractures = Vec::new();
        for (i, nf) in raw.natural_fractures.iter().enumerate() {
            let p = format!("natural_fractures[{i}]");
            let a = self.point(&format!("{p}.from"), nf.from, width, height);
            let b = self.point(&format!("{p}.to"), nf.to, width, height);
            let props = self.interface(&p, &nf.properties, &nf_default);
            natural_fractures.push((a, b, props));
        }
        let dfn_sets: Vec<(DfnSet, InterfaceProperties)> = raw
            .dfn_sets
            .iter()
            .enumerate()
            .map(|(k, set)| self.dfn_set(k, set, width, height, &nf_default))
            .collect();
        let (bedding_planes, bedding_properties) = match &raw.bedding_planes {
            Some(bp) => {
                let spacing = self.q(
                    "bedding_planes.spacing",
                    &bp.spacing,
                    D::Length,
                    R::Positive,
                );
                let dip = self.num("bedding_planes.dip", bp.dip, R::BeddingDip);
                let props = self.interface("bedding_planes", &bp.properties, &matrix);
                let segs = if spacing.is_finite()
                    && dip.is_finite()
                    && width.is_finite()
                    && height.is_finite()
                {
                    bedding_segments(width, height, spacing, dip, bp.offset)
                } else {
                    Vec::new()
                };
                (segs, Some(props))
            }
            None => (Vec::new(), None),
        };
        let layer_dip = raw
            .bedding_planes
            .as_ref()
            .map(|b| b.dip)
            .filter(|d| d.is_finite())
            .unwrap_or(0.0);
        let layers = self.layers(
            &raw.layers,
            (&elasticity, &matrix, [sxx, syy, sxy]),
            layer_dip,
            &bedding_planes,
            (width, height, element_size),
            bedding_dip,
        );
        let mut wells = Vec::new();
        let mut clusters: Vec<Cluster> = Vec::new();
        for (w, well) in raw.wells.iter().enumerate() {
            let p = format!("wells[{w}]");
            if well.path.len() < 2 {
                self.err(
                    &format!("{p}.path"),
                    "a well path needs at least two points".into(),
                );
            }
            for (k, pt) in well.path.iter().enumerate() {
                self.point(&format!("{p}.path[{k}]"), *pt, width, height);
            }
            if wells.iter().any(|x: &Well| x.name == well.name) {
                self.err(
                    &format!("{p}.name"),
                    format!("well name '{}' is used twice", well.name),
                );
            }
            for (c, cl) in well.clusters.iter().enumerate() {
                let cp = format!("{p}.clusters[{c}]");
                let at = self.point(&format!("{cp}.at"), cl.at, width, height);
                let off = well
                    .path
                    .windows(2)
                    .map(|s| crate::mesh::geometry::point_segment_distance(at, s[0], s[1]))
                    .fold(f64::INFINITY, f64::min);
                if well.path.len() >= 2 && off > 1e-6 * width.max(height) {
                    self.err(&format!("{cp}.at"),
                        format!("cluster '{}' at [{}, {}] is {off:.3} m off the path of well '{}': put it on the well", cl.name, at[0], at[1], well.name),
                    );
                }
                if clusters.iter().any(|x| x.name == cl.name) {
                    self.err(
                        &format!("{cp}.name"),
                        format!("cluster name '{}' is used twice", cl.name),
                    );
                }
                let (half, angle) = match &cl.initial_fracture {
                    Some(f) => {
                        let h = self.q(
                            &format!("{cp}.initial_fracture.half_length"),
                            &f.half_length,
                            D::Length,
                            R::Positive,
                        );
                        (
                            h,
                            self.num(&format!("{cp}.initial_fracture.angle"), f.angle, R::Dip),
                        )
                    }
                    None => {
                        // Along the largest far-field compression (normal to the smallest):
                        // ½ atan2(2 s_xy, s_xx − s_yy) is the direction of the largest.
                        // Two local element sizes (the finest refinement zone that
                        // covers the cluster, else the domain's size).
                        let theta = 0.5 * (2.0 * sxy).atan2(sxx - syy);
                        let local = refine
                            .iter()
                            .filter(|z| {
                                (at[0] - z.center[0]).hypot(at[1] - z.center[1]) <= z.radius
                            })
                            .map(|z| z.element_size)
                            .fold(element_size, f64::min);
                        (2.0 * local, theta.to_degrees())
                    }
                };
                let perforations = cl.perforations.as_ref().map(|pf| {
                    let d = self.q(
                        &format!("{cp}.perforations.diameter"),
                        &pf.diameter,
                        D::Length,
                        R::Positive,
                    );
                    let cd = self.num(
                        &format!("{cp}.perforations.discharge_coefficient"),
                        pf.discharge_coefficient,
                        R::UnitInterval,
                    );
                    (pf.count, d, cd)
                });
                clusters.push(Cluster {
                    name: cl.name.clone(),
                    well: w,
                    at,
                    flaw_half_length: half,
                    flaw_angle_deg: angle,
                    perforations,
                });
            }
            wells.push(Well {
                name: well.name.clone(),
                path: well.path.clone(),
            });
        }
        let mut schedule: Vec<Step> = Vec::new();
        for (i, step) in raw.schedule.iter().enumerate() {
            let p = format!("schedule[{i}]");
            let mut idx: Vec<usize> = Vec::new();
            for name in &step.clusters {
                match clusters.iter().position(|c| &c.name == name) {
                    Some(k) if idx.contains(&k) => self.err(
                        &format!("{p}.clusters"),
                        format!("cluster '{name}' is listed twice in one step"),
                    ),
                    Some(k) => idx.push(k),
                    None => {
                        let known: Vec<&str> = clusters.iter().map(|c| c.name.as_str()).collect();
                        self.err(
                            &format!("{p}.clusters"),
                            format!("unknown cluster '{name}' (known: {})", known.join(", ")),
                        );
                    }
                }
            }
            if step.clusters.is_empty() {
                self.err(
                    &format!("{p}.clusters"),
                    "a step must pump at least one cluster".into(),
                );
            }
            let well = idx.first().map_or(0, |&k| clusters[k].well);
            if let Some(&k) = idx.iter().find(|&&k| clusters[k].well != well) {
                let (a, b) = (&clusters[idx[0]], &clusters[k]);
                self.err(
                    &format!("{p}.clusters"),
                    format!(
                        "'{}' is on well {} and '{}' on well {}: a step pumps the clusters \
                         of one well; give each well its own step (with the same `start` to \
                         pump them at the same time)",
                        a.name, wells[a.well].name, b.name, wells[b.well].name
                    ),
                );
            }
            let rate = self.q(&format!("{p}.rate"), &step.rate, D::Rate, R::Positive);
            let duration = match (&step.duration, &step.volume) {
                (Some(d), None) => self.q(&format!("{p}.duration"), d, D::Time, R::Positive),
                (None, Some(v)) => self.q(&format!("{p}.volume"), v, D::Volume, R::Positive) / rate,
                _ => {
                    self.err(
                        &format!("{p}.duration"),
                        "give exactly one of duration or volume".into(),
                    );
                    f64::NAN
                }
            };
            let shut_in = match &step.shut_in {
                Some(q) => self.q(&format!("{p}.shut_in"), q, D::Time, R::NonNegative),
                None => 0.0,
            };
            let start = match &step.start {
                Some(q) => self.q(&format!("{p}.start"), q, D::Time, R::NonNegative),
                None => schedule
                    .last()
                    .map_or(0.0, |s| s.start + s.duration + s.shut_in),
            };
            if i == 0 && start != 0.0 && start.is_finite() {
                self.err(
                    &format!("{p}.start"),
                    format!("the first step must start at 0 s, not {start} s"),
                );
            }
            let this = Step {
                clusters: idx,
                well,
                start,
                rate,
                duration,
                shut_in,
            };
            // Steps on one well follow one another: none may start before an earlier one
            // (with its shut-in) is over.
            for (j, other) in schedule.iter().enumerate() {
                let (a0, a1) = (other.start, other.start + other.duration + other.shut_in);
                let (b0, b1) = (this.start, this.start + this.duration + this.shut_in);
                let tol = 1e-9 * a1.abs().max(b1.abs()).max(1.0);
                if !(a0 < b1 - tol && b0 < a1 - tol) {
                    continue;
                }
                let at = if step.start.is_some() {
                    format!("{p}.start")
                } else {
                    format!("{p}.clusters")
                };
                if let Some(&c) = this.clusters.iter().find(|c| other.clusters.contains(c)) {
                    self.err(
                        &at,
                        format!(
                            "cluster '{}' would be pumped by schedule[{j}] ({a0} to {a1} s) \
                             and by this step ({b0} to {b1} s) at once",
                            clusters[c].name
                        ),
                    );
                } else if other.well == this.well {
                    self.err(
                        &at,
                        format!(
                            "this step ({b0} to {b1} s) overlaps schedule[{j}] ({a0} to {a1} \
                             s, with its shut-in) on well {}: steps on one well follow one \
                             another; start this one at {a1} s or later",
                            wells[this.well].name
                        ),
                    );
                }
            }
            schedule.push(this);
        }
        let pumped: f64 = schedule
            .iter()
            .map(|s| s.start + s.duration + s.shut_in)
            .fold(0.0, f64::max);
        let end_time = match &sim.end_time {
            Some(q) => self.q("simulation.end_time", q, D::Time, R::Positive),
            None => pumped,
        };
        let sv = &raw.solver;
        let mut mechanics = MechanicsSettings::default();
        if let Some(b) = sv.spring_thickness_fraction {
            mechanics.spring_thickness_fraction =
                self.num("solver.spring_thickness_fraction", b, R::OpenUnit);
        }
        if let Some(t) = sv.dr_tolerance {
            mechanics.dr_tolerance = self.num("solver.dr_tolerance", t, R::OpenUnit);
        }
        if let Some(n) = sv.dr_max_iterations {
            mechanics.dr_max_iterations = n;
        }
        if let Some(t) = sv.tangent {
            mechanics.tangent = t;
        }
        let picard_relaxation = match sv.picard_relaxation {
            Some(v) => self.num("solver.picard_relaxation", v, R::Relaxation),
            None => 0.3,
        };
        let picard_tolerance = match sv.picard_tolerance {
            Some(v) => self.num("solver.picard_tolerance", v, R::OpenUnit),
            None => DEFAULT_PICARD_TOLERANCE,
        };
        let min_width = match &sv.min_width {
            Some(q) => self.q("solver.min_width", q, D::Length, R::Positive),
            None => crate::driver::DEFAULT_MIN_WIDTH,
        };
        let max_time_step = match &sv.max_time_step {
            Some(q) => self.q("solver.max_time_step", q, D::Time, R::Positive),
            None => 1.0,
        };
        let out = &raw.output;
        let maps = out
            .maps
            .clone()
            .unwrap_or_else(|| MAP_NAMES.iter().map(|s| s.to_string()).collect());
        self.known_names("output.maps", &maps, &MAP_NAMES, "map");
        let compare = out.compare.clone().unwrap_or_default();
        self.known_names(
            "output.compare",
            &compare,
            &COMPARE_NAMES,
            "reference solution",
        );
        let effective_width = match &out.effective_width {
            Some(q) => self.q("output.effective_width", q, D::Length, R::NonNegative),
            None => 318e-6,
        };
        // The generated fractures join the explicit ones, once the rest is valid: they
        // keep clear of every segment already in the model (explicit fractures, bedding
        // planes, the clusters' flaws) by half the finest element size.
        let mut dfn = Vec::new();
        let mut dfn_redrawn = 0;
        if !dfn_sets.is_empty() && self.errors.is_empty() {
            let mut existing: Vec<([f64; 2], [f64; 2])> = natural_fractures
                .iter()
                .map(|(a, b, _)| (*a, *b))
                .chain(bedding_planes.iter().copied())
                .collect();
            existing.extend(clusters.iter().map(|c| c.flaw()));
            let finest = refine
                .iter()
                .map(|z: &RefineZone| z.element_size)
                .fold(element_size, f64::min);
            let sets: Vec<DfnSet> = dfn_sets.iter().map(|(d, _)| d.clone()).collect();
            let domain = crate::dfn::Rect {
                min: [0.0, 0.0],
                max: [width, height],
            };
            match crate::dfn::generate(&sets, domain, &existing, 0.5 * finest, sim.seed) {
                Ok((fractures, stats)) => {
                    dfn_redrawn = stats.redrawn;
                    for f in &fractures {
                        natural_fractures.push((f.from, f.to, dfn_sets[f.set].1));
                    }
                    dfn = fractures;
                }
                Err(crate::dfn::DfnError::TooDense { set, kept, clearance }) => self.err(
                    &format!("dfn_sets[{set}]"),
                    format!("too dense for the mesh: after {kept} fractures, {} candidates in a row would have run closer than {clearance} m (half the finest element size) to another segment without crossing it; lower the density or count, or the element size", crate::dfn::MAX_DRAWS_PER_FRACTURE),
                ),
            }
        }
        Scenario {
            file: self.file.into(),
            name: sim.name.clone(),
            seed: sim.seed,
            output_interval,
            end_time,
            width,
            height,
            element_size,
            thickness,
            refine,
            sxx,
            syy,
            sxy,
            pore_pressure,
            sxx_gradient,
            syy_gradient,
            stress_datum,
            elasticity,
            density,
            matrix,
            compressibility,
            fracture_toughness,
            viscosity,
            reservoir_viscosity,
            natural_fractures,
            dfn,
            dfn_redrawn,
            dfn_sets: dfn_sets.into_iter().map(|(d, _)| d).collect(),
            bedding_planes,
            bedding_properties,
            layers,
            layer_dip,
            wells,
            clusters,
            schedule,
            solver: sv.mechanics.unwrap_or_default(),
            mechanics,
            coupled_newton: sv.coupled_newton.unwrap_or_default(),
            regime_holds: sv.regime_holds.unwrap_or(true),
            picard_relaxation,
            picard_tolerance,
            max_time_step,
            min_width,
            threads: sv.threads.unwrap_or(0),
            maps,
            vtk: out.vtk.unwrap_or(true),
            effective_width,
            compare,
        }
    }
}

/// Parallel bedding planes across the domain: lines at `dip` degrees from +x, `spacing`
/// apart (measured normal to the planes), the first crossing x = 0 at y = `offset`;
/// clipped to the domain.
pub fn bedding_segments(
    width: f64,
    height: f64,
    spacing: f64,
    dip: f64,
    offset: f64,
) -> Vec<([f64; 2], [f64; 2])> {
    let (s, c) = dip.to_radians().sin_cos();
    let n = [-s, c]; // unit normal of the planes
                     // Planes: n·p = d, with d = n·(0, offset) + k spacing.
    let d0 = n[1] * offset;
    let corners = [[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]];
    let ds: Vec<f64> = corners.iter().map(|p| n[0] * p[0] + n[1] * p[1]).collect();
    let (lo, hi) = ds
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &d| {
            (a.min(d), b.max(d))
        });
    let k0 = ((lo - d0) / spacing).ceil() as i64;
    let k1 = ((hi - d0) / spacing).floor() as i64;
    let mut out = Vec::new();
    for k in k0..=k1 {
        out.extend(clip_line(width, height, n, d0 + k as f64 * spacing));
    }
    out
}

/// The line n·p = d clipped to the domain [0, width] × [0, height]; `None` when it misses
/// the domain or only touches a corner.
fn clip_line(width: f64, height: f64, n: [f64; 2], d: f64) -> Option<([f64; 2], [f64; 2])> {
    let corners = [[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]];
    let ds: Vec<f64> = corners.iter().map(|p| n[0] * p[0] + n[1] * p[1]).collect();
    let mut pts: Vec<[f64; 2]> = Vec::new();
    for e in 0..4 {
        let (a, b) = (corners[e], corners[(e + 1) % 4]);
        let (da, db) = (ds[e] - d, ds[(e + 1) % 4] - d);
        if da * db <= 0.0 && (da - db).abs() > 0.0 {
            let t = da / (da - db);
            let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
            if !pts
                .iter()
                .any(|q| (q[0] - p[0]).hypot(q[1] - p[1]) < 1e-9 * width.max(height))
            {
                pts.push(p);
            }
        }
    }
    // Lines through a corner only touch the domain: skipped.
    (pts.len() == 2
        && (pts[0][0] - pts[1][0]).hypot(pts[0][1] - pts[1][1]) > 1e-6 * width.max(height))
    .then(|| (pts[0], pts[1]))
}

/// The line at `dip` degrees from +x crossing x = 0 at y = `offset`, clipped to the
/// domain [0, width] × [0, height]; `None` when it misses the domain or only touches it.
pub fn domain_line(width: f64, height: f64, dip: f64, offset: f64) -> Option<([f64; 2], [f64; 2])> {
    let (s, c) = dip.to_radians().sin_cos();
    clip_line(width, height, [-s, c], c * offset)
}

/// The table, its occurrence and the key a dotted path names, for locating its line:
/// `wells[0].clusters[1].at` → ("wells", 0, "clusters"); `rock.cohesion` → ("rock", 0,
/// "cohesion"); `dfn_sets` → ("dfn_sets", 0, "").
fn split_path(path: &str) -> (&str, usize, &str) {
    let (head, rest) = path.split_once('.').unwrap_or((path, ""));
    let (table, index) = match head.split_once('[') {
        Some((t, i)) => (t, i.trim_end_matches(']').parse().unwrap_or(0)),
        None => (head, 0),
    };
    let key = rest.split(['.', '[']).next().unwrap_or("");
    (table, index, key)
}

/// Admissible ranges.
#[derive(Debug, Clone, Copy)]
enum Range {
    Any,
    Positive,
    NonNegative,
    Poisson,
    Fraction,
    UnitInterval,
    OpenUnit,
    Angle,
    Dip,
    BeddingDip,
    Relaxation,
}

impl Range {
    fn check(self, v: f64) -> Option<&'static str> {
        let ok = match self {
            Range::Any => true,
            Range::Positive => v > 0.0,
            Range::NonNegative => v >= 0.0,
            Range::Poisson => v > -1.0 && v < 0.5,
            Range::Fraction => (0.0..1.0).contains(&v),
            Range::UnitInterval => v > 0.0 && v <= 1.0,
            Range::OpenUnit => v > 0.0 && v < 1.0,
            Range::Angle => (0.0..90.0).contains(&v),
            Range::Dip => (-180.0..=180.0).contains(&v),
            Range::BeddingDip => (-90.0..=90.0).contains(&v),
            Range::Relaxation => v > 0.0 && v <= 0.5,
        };
        if ok {
            None
        } else {
            Some(match self {
                Range::Any => "",
                Range::Positive => "must be > 0",
                Range::NonNegative => "must be ≥ 0",
                Range::Poisson => "Poisson's ratio must lie in (−1, 0.5)",
                Range::Fraction => "must lie in [0, 1)",
                Range::UnitInterval => "must lie in (0, 1]",
                Range::OpenUnit => "must lie in (0, 1)",
                Range::Angle => "an angle in degrees in [0, 90)",
                Range::Dip => "an angle in degrees in [−180, 180]",
                Range::BeddingDip => "a dip in degrees from +x in [−90, 90]",
                Range::Relaxation => "the relaxation ε must lie in (0, 0.5]",
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scenario_resolves_to_si() {
        let s = Scenario::default_scenario();
        assert_eq!(s.clusters.len(), 3);
        assert!((s.sxx - 43.44e6).abs() < 1e-3);
        assert!((s.viscosity - 3e-3).abs() < 1e-15);
        assert!((s.matrix.permeability - 1e-18).abs() < 1e-30);
        assert_eq!(s.schedule[0].clusters, vec![0, 1, 2]);
        assert!((s.end_time - 60.0).abs() < 1e-12);
        assert_eq!(s.solver, SolverKind::Implicit);
        // Default flaw normal to σ_min = σ_xx: vertical.
        assert!((s.clusters[0].flaw_angle_deg - 90.0).abs() < 1e-9);
    }

    /// The contract's form `elasticity = { kind = ..., e_h = "40 GPa", ... }`: moduli with
    /// units read as Pa, bare numbers as Pa, and a wrong unit refused at its key.
    #[test]
    fn elasticity_moduli_take_units() {
        let with = |e: &str| {
            DEFAULT_SCENARIO.replace(
                "youngs_modulus = \"50.33 GPa\"\npoisson_ratio = 0.2",
                &format!("elasticity = {e}"),
            )
        };
        let text = with(
            r#"{ kind = "transversely_isotropic", e_h = "40 GPa", e_v = 32e9, nu_h = 0.25, nu_v = 0.2, dip = 0.0 }"#,
        );
        assert_ne!(text, DEFAULT_SCENARIO);
        let s = Scenario::from_str(&text, "ti.toml").unwrap();
        let Elasticity::TransverselyIsotropic { e_h, e_v, .. } = s.elasticity else {
            panic!("{:?}", s.elasticity)
        };
        assert_eq!((e_h, e_v), (40e9, 32e9));
        let bad = with(r#"{ kind = "isotropic", youngs_modulus = "40 m", poisson_ratio = 0.2 }"#);
        let errors = Scenario::from_str(&bad, "bad.toml").unwrap_err();
        assert!(
            errors
                .iter()
                .any(|e| e.key == "rock.elasticity.youngs_modulus"),
            "{errors:?}"
        );
    }

    /// In laminated rock the anisotropy follows the laminae: a transversely isotropic rock
    /// without `dip` takes the bedding planes' dip; without either it is refused, as is a
    /// `dip` that differs from the bedding planes' or a bedding dip outside [−90, 90].
    #[test]
    fn anisotropy_axes_follow_the_bedding_dip() {
        let ti = |dip: &str| {
            DEFAULT_SCENARIO.replace(
                "youngs_modulus = \"50.33 GPa\"\npoisson_ratio = 0.2",
                &format!(
                    "elasticity = {{ kind = \"transversely_isotropic\", e_h = \"40 GPa\", e_v = \"32 GPa\", nu_h = 0.25, nu_v = 0.2{dip} }}"
                ),
            )
        };
        let bedding = |dip: f64| {
            format!(
                "\n[bedding_planes]\nspacing = 20.0\ndip = {dip}\ntensile_strength = \"0.3 MPa\"\ncohesion = \"1 MPa\"\nfriction_angle = 30.0\npermeability = \"1e-3 um2\"\nporosity = 0.1\n"
            )
        };
        let s = Scenario::from_str(&(ti("") + &bedding(15.0)), "t.toml").unwrap();
        let Elasticity::TransverselyIsotropic { dip, .. } = s.elasticity else {
            panic!("{:?}", s.elasticity)
        };
        assert_eq!(dip, 15.0);
        let key_of = |text: String| {
            let e = Scenario::from_str(&text, "t.toml").unwrap_err();
            (e[0].key.clone(), e[0].message.clone())
        };
        let (key, msg) = key_of(ti(""));
        assert_eq!(key, "rock.elasticity.dip");
        assert!(msg.contains("[bedding_planes]"), "{msg}");
        let (key, msg) = key_of(ti(", dip = 30.0") + &bedding(15.0));
        assert_eq!(key, "rock.elasticity.dip");
        assert!(msg.contains("15"), "{msg}");
        assert!(Scenario::from_str(&(ti(", dip = 15.0") + &bedding(15.0)), "t.toml").is_ok());
        let (key, msg) = key_of(ti("") + &bedding(95.0));
        assert_eq!(key, "bedding_planes.dip");
        assert!(msg.contains("[−90, 90]"), "{msg}");
    }

    /// Layers: defaults from `[rock]` / `[stress]`, contacts inserted unless on a bedding
    /// plane, points assigned by the band they fall in; refused: bounds in the wrong
    /// order, overlapping layers, a contact just off a bedding plane, a stress out of
    /// equilibrium across the contacts (with its key and line).
    #[test]
    fn layers_take_their_own_rock_and_stress() {
        const C: &str = include_str!("../../../../scenarios/containment.toml");
        let s = Scenario::from_str(C, "c.toml").unwrap();
        assert_eq!(s.layers.len(), 1);
        let l = &s.layers[0];
        assert_eq!((l.between, l.sxx, l.syy), ([26.0, 34.0], 2e6, s.syy));
        assert_eq!(l.elasticity, s.elasticity);
        assert_eq!(l.matrix, s.matrix);
        assert_eq!(s.layer_contacts().len(), 2);
        assert_eq!(s.layer_of([10.0, 30.0]), Some(0));
        assert_eq!(s.layer_of([10.0, 40.0]), None);
        let layer =
            |extra: &str| C.replace("sxx = \"2 MPa\"", &format!("sxx = \"2 MPa\"\n{extra}"));
        let soft = Scenario::from_str(&layer("youngs_modulus = \"10 GPa\""), "c.toml").unwrap();
        assert_eq!(
            soft.layers[0].elasticity,
            Elasticity::isotropic(10e9, 0.2),
            "E alone keeps the base ν"
        );
        // On a bedding plane the contact is the plane; off it by less than h/2: refused.
        let bedded = |offset: f64| {
            format!(
                "{C}\n[bedding_planes]\nspacing = 8.0\ndip = 0.0\noffset = {offset}\ntensile_strength = \"0.3 MPa\"\ncohesion = \"1 MPa\"\nfriction_angle = 30.0\npermeability = \"1e-3 um2\"\nporosity = 0.1\n"
            )
        };
        let on = Scenario::from_str(&bedded(2.0), "c.toml").unwrap();
        assert!(on.layer_contacts().is_empty());
        let refused = |text: &str| {
            let e = Scenario::from_str(text, "c.toml").unwrap_err();
            (e[0].key.clone(), e[0].line, e[0].message.clone())
        };
        let (key, line, msg) = refused(&bedded(2.1));
        assert_eq!(key, "layers[0].between");
        assert!(line.is_some() && msg.contains("bedding plane"), "{msg}");
        let (key, _, msg) = refused(&C.replace("[26.0, 34.0]", "[34.0, 26.0]"));
        assert_eq!(key, "layers[0].between");
        assert!(msg.contains("lower contact first"), "{msg}");
        let two = format!("{C}\n[[layers]]\nbetween = [30.0, 40.0]\n");
        let (key, _, msg) = refused(&two);
        assert_eq!(key, "layers[1].between");
        assert!(msg.contains("overlaps"), "{msg}");
        let (key, line, msg) = refused(&layer("syy = \"9 MPa\""));
        assert_eq!(key, "layers[0].syy");
        assert!(line.is_some() && msg.contains("equilibrium"), "{msg}");
    }

    /// Stress gradients: units per depth, the datum defaulting to mid-height, and a vertical
    /// gradient other than the rock's weight refused at its key.
    #[test]
    fn stress_gradients_follow_the_rock_weight() {
        const C: &str = include_str!("../../../../scenarios/containment.toml");
        let with = |keys: &str| {
            C.replace(
                "pore_pressure = \"1 MPa\"",
                &format!("pore_pressure = \"1 MPa\"\n{keys}"),
            )
        };
        let s = Scenario::from_str(&with("sxx_gradient = \"1 psi/ft\""), "c.toml").unwrap();
        assert!((s.sxx_gradient - 22620.6).abs() < 0.1, "{}", s.sxx_gradient);
        assert_eq!((s.syy_gradient, s.stress_datum), (0.0, 30.0));
        let s = Scenario::from_str(
            &with("syy_gradient = \"25.4973 kPa/m\"\ndatum = 10.0"),
            "c.toml",
        )
        .unwrap();
        assert_eq!(s.stress_datum, 10.0);
        let e = Scenario::from_str(&with("syy_gradient = \"22 kPa/m\""), "c.toml").unwrap_err();
        assert_eq!(e[0].key, "stress.syy_gradient");
        assert!(
            e[0].line.is_some() && e[0].message.contains("25.4973"),
            "{}",
            e[0].message
        );
        let e = Scenario::from_str(&with("sxx_gradient = \"3 MPa\""), "c.toml").unwrap_err();
        assert_eq!(e[0].key, "stress.sxx_gradient");
    }

    /// The residual friction angle: a fracture setting neither angle takes both from
    /// `[natural_fracture_properties]`; one setting only its friction angle has that as
    /// its residual angle.
    #[test]
    fn residual_friction_angles_inherit_level_by_level() {
        let text = format!(
            "{DEFAULT_SCENARIO}
[natural_fracture_properties]
friction_angle = 30.0
residual_friction_angle = 20.0

[[natural_fractures]]
from = [20.0, 10.0]
to = [30.0, 12.0]

[[natural_fractures]]
from = [20.0, 60.0]
to = [30.0, 62.0]
friction_angle = 35.0
"
        );
        let s = Scenario::from_str(&text, "nf.toml").unwrap();
        let angles: Vec<(f64, f64)> = s
            .natural_fractures
            .iter()
            .map(|(_, _, p)| {
                (
                    p.strength.friction_angle_deg,
                    p.strength.residual_friction_angle_deg,
                )
            })
            .collect();
        assert_eq!(angles, vec![(30.0, 20.0), (35.0, 35.0)]);
    }

    /// Steps on two wells may pump at the same time (`start`); steps on one well may not
    /// overlap, a cluster may not be pumped by two steps at once and a step may not mix
    /// wells: each refused at its key with what would be right.
    #[test]
    fn concurrent_steps_need_separate_wells() {
        const TWO: &str = include_str!("../../../../scenarios/two_wells.toml");
        let s = Scenario::from_str(TWO, "two_wells.toml").unwrap();
        let starts: Vec<(usize, f64)> = s.schedule.iter().map(|st| (st.well, st.start)).collect();
        assert_eq!(starts, vec![(0, 0.0), (1, 0.0), (0, 12.0), (1, 12.0)]);
        assert!((s.end_time - 24.0).abs() < 1e-12);
        let refused = |from: &str, to: &str| {
            let text = TWO.replacen(from, to, 1);
            assert_ne!(text, TWO, "{from}");
            let e = Scenario::from_str(&text, "t.toml").unwrap_err();
            assert!(e.len() <= 2, "{e:?}");
            e.into_iter().next().unwrap()
        };
        // Stage 2 on W1 starting at 6 s overlaps stage 1 on W1 (0 to 12 s).
        let e = refused(
            "clusters = [\"A2\"]\nrate = \"0.08 m3/s\"\nduration = \"12 s\"\nstart = \"12 s\"",
            "clusters = [\"A2\"]\nrate = \"0.08 m3/s\"\nduration = \"12 s\"\nstart = \"6 s\"",
        );
        assert_eq!(e.key, "schedule[2].start");
        assert!(
            e.message.contains("overlaps schedule[0]") && e.message.contains("12 s or later"),
            "{}",
            e.message
        );
        assert!(e.line.is_some());
        // The same cluster in two steps at once.
        let e = refused(
            "clusters = [\"B2\"]\nrate = \"0.08 m3/s\"\nduration = \"12 s\"\nstart = \"0 s\"",
            "clusters = [\"A1\"]\nrate = \"0.08 m3/s\"\nduration = \"12 s\"\nstart = \"0 s\"",
        );
        assert_eq!(e.key, "schedule[1].start");
        assert!(
            e.message
                .contains("cluster 'A1' would be pumped by schedule[0]"),
            "{}",
            e.message
        );
        // One step across both wells.
        let e = refused("clusters = [\"A1\", \"A3\"]", "clusters = [\"A1\", \"B3\"]");
        assert!(e.message.contains("its own step"), "{}", e.message);
        // A cluster twice in one step; a first step that does not start at 0.
        let e = refused("clusters = [\"A1\", \"A3\"]", "clusters = [\"A1\", \"A1\"]");
        assert!(e.message.contains("twice"), "{}", e.message);
        let e = refused(
            "duration = \"12 s\"\n\n",
            "duration = \"12 s\"\nstart = \"3 s\"\n\n",
        );
        assert_eq!(e.key, "schedule[0].start");
    }

    #[test]
    fn bedding_planes_cover_the_domain() {
        let segs = bedding_segments(100.0, 50.0, 10.0, 0.0, 5.0);
        assert_eq!(segs.len(), 5);
        assert!(segs
            .iter()
            .all(|(a, b)| (a[1] - b[1]).abs() < 1e-12 && (a[0] - b[0]).abs() == 100.0));
        let dipped = bedding_segments(100.0, 100.0, 10.0, 30.0, 0.0);
        assert!(dipped.len() > 5);
        for (a, b) in dipped {
            let ang = (b[1] - a[1])
                .atan2(b[0] - a[0])
                .to_degrees()
                .rem_euclid(180.0);
            assert!((ang - 30.0).abs() < 1e-9, "{ang}");
        }
    }
}
