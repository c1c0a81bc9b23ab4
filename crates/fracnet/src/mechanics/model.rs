//! The immutable mechanical model: constant-strain triangles, lumped masses and the
//! interface springs, all precomputed from the mesh and the materials.
//!
//! Everything is per unit thickness (forces in N/m, spring stiffness in N/m per m).
//! Sign convention: stresses are tension positive inside the mechanics (σ), the opposite
//! of the scenario's far-field stresses, which are compression positive.

use super::{MechanicsSettings, Stress};
use crate::material::{Elasticity, Mat3};
use crate::mesh::{InterfaceTag, Mesh};
use serde::{Deserialize, Serialize};

/// Strength of an interface (eq. 2.28–2.29) and its friction once broken.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InterfaceStrength {
    /// Tensile strength T0, Pa.
    pub tensile_strength: f64,
    /// Cohesion S0, Pa.
    pub cohesion: f64,
    /// Internal friction angle of the intact interface, degrees.
    pub friction_angle_deg: f64,
    /// Friction angle of the broken, closed interface, degrees.
    pub residual_friction_angle_deg: f64,
}

impl InterfaceStrength {
    /// A strength with the same friction angle before and after failure.
    pub fn new(tensile_strength: f64, cohesion: f64, friction_angle_deg: f64) -> Self {
        Self {
            tensile_strength,
            cohesion,
            friction_angle_deg,
            residual_friction_angle_deg: friction_angle_deg,
        }
    }
}

/// The rock of the model: one matrix material and the strengths of each interface kind.
#[derive(Debug, Clone, PartialEq)]
pub struct Rock {
    pub elasticity: Elasticity,
    /// Density, kg/m³ (enters only the dynamic-relaxation masses' physical scale).
    pub density: f64,
    /// Strength of intact rock interfaces.
    pub matrix: InterfaceStrength,
    /// Strength of natural fracture `id` (falls back to the last entry, then to matrix).
    pub natural_fractures: Vec<InterfaceStrength>,
    /// Strength of bedding plane `id` (falls back like natural fractures).
    pub bedding_planes: Vec<InterfaceStrength>,
    /// Fracture energy G_c of the linear-softening cohesive law, J/m²; `None` keeps the
    /// pure strength criterion (the default).
    pub fracture_energy: Option<f64>,
}

impl Rock {
    /// Strength of an interface with `tag`.
    pub fn strength(&self, tag: InterfaceTag) -> InterfaceStrength {
        let pick = |list: &[InterfaceStrength], id: u32| {
            list.get(id as usize)
                .or(list.last())
                .copied()
                .unwrap_or(self.matrix)
        };
        match tag {
            InterfaceTag::Matrix => self.matrix,
            InterfaceTag::NaturalFracture(id) => pick(&self.natural_fractures, id),
            InterfaceTag::BeddingPlane(id) => pick(&self.bedding_planes, id),
        }
    }
}

/// Constant data of one interface spring (one of the two nodal groups of an edge).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spring {
    /// Node of triangle a, node of triangle b.
    pub nodes: [u32; 2],
    /// Unit normal from a into b.
    pub normal: [f64; 2],
    /// Normal stiffness k_n = E_n A / (2 B0), eq. 2.26, N/m per m.
    pub kn: f64,
    /// Shear stiffness k_s = G_n A / (2 B0), eq. 2.27, N/m per m.
    pub ks: f64,
    /// Contact area A of this spring: half the edge length (per unit thickness), m.
    pub area: f64,
    /// Index of the interface (edge) the spring belongs to.
    pub interface: u32,
}

impl Spring {
    /// Tangent t = n rotated by +90°.
    pub fn tangent(&self) -> [f64; 2] {
        [-self.normal[1], self.normal[0]]
    }
}

/// A degree of freedom held fixed to remove rigid-body motion.
pub type Dof = usize;

/// The precomputed model.
#[derive(Debug, Clone)]
pub struct MechModel {
    pub mesh: Mesh,
    pub rock: Rock,
    pub settings: MechanicsSettings,
    /// Reference far-field stress (that of the base rock), tension positive, Pa.
    pub initial_stress: Stress,
    /// Initial stress of each triangle at its centroid, tension positive, Pa: that of the
    /// triangle's zone (layer; zone 0 the reference stress) at the datum, plus the
    /// gradient times the height above the datum.
    pub tri_stress: Vec<Stress>,
    /// Initial stress of each zone at the datum, tension positive, Pa.
    pub zone_stress: Vec<Stress>,
    /// Rate of change of the initial stress with y, tension positive, Pa/m (a stress that
    /// rises with depth has a positive rate: it grows less compressive upwards).
    pub stress_gradient: Stress,
    /// y at which the zones' stresses hold, m.
    pub datum: f64,
    /// Body force per unit volume, N/m³ (gravity: [0, −ρ g]).
    pub body_force: [f64; 2],
    /// Plane-strain stiffness of each material, Pa.
    pub materials: Vec<Mat3>,
    /// Material index of each triangle.
    pub tri_material: Vec<u16>,
    /// Area of each triangle, m².
    pub tri_area: Vec<f64>,
    /// Shape function gradients of each triangle: [dN0/dx, dN1/dx, dN2/dx, dN0/dy, dN1/dy, dN2/dy], 1/m.
    pub tri_grad: Vec<[f64; 6]>,
    /// Two springs per interface: springs 2k and 2k+1 sit at vertices P and Q of interface k.
    pub springs: Vec<Spring>,
    /// Strength of each interface.
    pub strengths: Vec<InterfaceStrength>,
    /// For each FDEM node, the springs touching it with the sign of their force on it
    /// (+1 for node b, −1 for node a); at most two.
    pub node_springs: Vec<[(u32, f64); 2]>,
    /// Degrees of freedom fixed at zero: ux, uy near the lower-left corner and uy near the
    /// lower-right corner (the loads are self-balanced, so their reactions vanish).
    pub fixed: [Dof; 3],
    /// Per-degree-of-freedom Gershgorin bound Σ_j |K_ij| of the bonded stiffness, N/m.
    pub row_stiffness: Vec<f64>,
    /// The elements' forces at u = 0 (their initial stress), N/m, swept at first use
    /// (`mechanics::rest_forces`); the builders that change the initial stress or the
    /// materials empty it.
    pub(crate) rest_element_forces: std::sync::OnceLock<Vec<f64>>,
}

/// A zone (layer) of the rock with its own stiffness, far-field stress and matrix
/// strength.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    pub elasticity: Elasticity,
    /// Initial stress, tension positive, Pa.
    pub stress: Stress,
    pub matrix: InterfaceStrength,
}

/// Sentinel for an absent spring in `node_springs`.
pub const NO_SPRING: u32 = u32::MAX;

impl MechModel {
    /// Where spring `s` sits, m: the vertex at its end of its interface, which both of
    /// its nodes (node 3t + i is corner i of triangle t) share.
    pub fn spring_position(&self, s: usize) -> [f64; 2] {
        let n = self.springs[s].nodes[0] as usize;
        self.mesh.vertices[self.mesh.triangles[n / 3][n % 3] as usize]
    }

    /// Builds the model of `mesh` with `rock`, an initial stress (tension positive) and
    /// the numerical settings.
    pub fn new(
        mesh: Mesh,
        rock: Rock,
        initial_stress: Stress,
        settings: MechanicsSettings,
    ) -> Self {
        let d = rock.elasticity.plane_strain_stiffness();
        let nt = mesh.triangles.len();
        let mut tri_area = Vec::with_capacity(nt);
        let mut tri_grad = Vec::with_capacity(nt);
        for tri in &mesh.triangles {
            let [p0, p1, p2] = tri.map(|v| mesh.vertices[v as usize]);
            let area2 = (p1[0] - p0[0]) * (p2[1] - p0[1]) - (p2[0] - p0[0]) * (p1[1] - p0[1]);
            // b_i = y_j − y_k, c_i = x_k − x_j (i, j, k cyclic), dN_i/dx = b_i / 2A.
            let p = [p0, p1, p2];
            let mut g = [0.0; 6];
            for i in 0..3 {
                let (j, k) = ((i + 1) % 3, (i + 2) % 3);
                g[i] = (p[j][1] - p[k][1]) / area2;
                g[3 + i] = (p[k][0] - p[j][0]) / area2;
            }
            tri_area.push(0.5 * area2);
            tri_grad.push(g);
        }
        let mut springs = Vec::with_capacity(2 * mesh.interfaces.len());
        let mut strengths = Vec::with_capacity(mesh.interfaces.len());
        for (k, itf) in mesh.interfaces.iter().enumerate() {
            let (en, gn) = rock.elasticity.directional_moduli(itf.normal);
            let area = 0.5 * itf.length;
            let b0 = settings.spring_thickness_fraction * itf.length;
            for group in itf.nodes {
                springs.push(Spring {
                    nodes: group,
                    normal: itf.normal,
                    kn: en * area / (2.0 * b0),
                    ks: gn * area / (2.0 * b0),
                    area,
                    interface: k as u32,
                });
            }
            strengths.push(rock.strength(itf.tag));
        }
        let nn = mesh.node_count();
        let mut node_springs = vec![[(NO_SPRING, 0.0); 2]; nn];
        for (s, sp) in springs.iter().enumerate() {
            for (side, sign) in [(0usize, -1.0), (1, 1.0)] {
                let slot = &mut node_springs[sp.nodes[side] as usize];
                let free = slot
                    .iter()
                    .position(|e| e.0 == NO_SPRING)
                    .expect("a node touches at most two interfaces");
                slot[free] = (s as u32, sign);
            }
        }
        let fixed = pick_fixed_dofs(&mesh);
        let mut model = Self {
            mesh,
            rock,
            settings,
            initial_stress,
            tri_stress: vec![initial_stress; nt],
            zone_stress: vec![initial_stress],
            stress_gradient: Stress::default(),
            datum: 0.0,
            body_force: [0.0; 2],
            materials: vec![d],
            tri_material: vec![0; nt],
            tri_area,
            tri_grad,
            springs,
            strengths,
            node_springs,
            fixed,
            row_stiffness: Vec::new(),
            rest_element_forces: std::sync::OnceLock::new(),
        };
        model.row_stiffness = model.gershgorin_rows();
        model
    }

    /// Number of degrees of freedom (two per FDEM node).
    pub fn dof_count(&self) -> usize {
        6 * self.mesh.triangles.len()
    }

    /// Element stiffness K_e = A Bᵀ D B (6×6, DOF order u0, v0, u1, v1, u2, v2), N/m.
    pub fn element_stiffness(&self, t: usize) -> [[f64; 6]; 6] {
        let d = &self.materials[self.tri_material[t] as usize];
        let g = &self.tri_grad[t];
        let a = self.tri_area[t];
        // B (3×6): rows ε_xx, ε_yy, γ_xy.
        let mut b = [[0.0; 6]; 3];
        for i in 0..3 {
            b[0][2 * i] = g[i];
            b[1][2 * i + 1] = g[3 + i];
            b[2][2 * i] = g[3 + i];
            b[2][2 * i + 1] = g[i];
        }
        let mut db = [[0.0; 6]; 3];
        for r in 0..3 {
            for c in 0..6 {
                db[r][c] = (0..3).map(|k| d[r][k] * b[k][c]).sum();
            }
        }
        let mut k = [[0.0; 6]; 6];
        for r in 0..6 {
            for c in 0..6 {
                k[r][c] = a * (0..3).map(|m| b[m][r] * db[m][c]).sum::<f64>();
            }
        }
        k
    }

    fn gershgorin_rows(&self) -> Vec<f64> {
        let mut rows = vec![0.0; self.dof_count()];
        for t in 0..self.mesh.triangles.len() {
            let k = self.element_stiffness(t);
            for r in 0..6 {
                rows[6 * t + r] += k[r].iter().map(|v| v.abs()).sum::<f64>();
            }
        }
        for sp in &self.springs {
            let (n, t) = (sp.normal, sp.tangent());
            let m = |i: usize, j: usize| sp.kn * n[i] * n[j] + sp.ks * t[i] * t[j];
            for node in sp.nodes {
                for i in 0..2 {
                    rows[2 * node as usize + i] += 2.0 * (m(i, 0).abs() + m(i, 1).abs());
                }
            }
        }
        rows
    }

    /// Stress of triangle `t` for nodal displacements `u`: σ = σ0 + D B u, Pa.
    pub fn element_stress(&self, u: &[f64], t: usize) -> Stress {
        let eps = self.element_strain(u, t);
        let d = &self.materials[self.tri_material[t] as usize];
        let s = |r: usize| d[r][0] * eps[0] + d[r][1] * eps[1] + d[r][2] * eps[2];
        let s0 = &self.tri_stress[t];
        Stress {
            xx: s0.xx + s(0),
            yy: s0.yy + s(1),
            xy: s0.xy + s(2),
        }
    }

    /// Gives the triangles their zones (layers): triangle t takes `zones[tri_zone[t] − 1]`,
    /// zone 0 is the base rock and stress of the model. Elements take their zone's
    /// stiffness and initial stress; an interface spring takes the harmonic mean of the
    /// directional moduli of its two sides (the two half-thicknesses of the bond in
    /// series); a matrix interface takes its zone's strength, the weaker one (lower
    /// tensile strength) on a contact between zones. Natural fractures and bedding planes
    /// keep their own strengths.
    pub fn with_zones(mut self, zones: &[Zone], tri_zone: Vec<u16>) -> Self {
        assert_eq!(tri_zone.len(), self.mesh.triangles.len());
        let mut elasticity = vec![self.rock.elasticity.clone()];
        let mut stress = vec![self.initial_stress];
        let mut strength = vec![self.rock.matrix];
        for z in zones {
            elasticity.push(z.elasticity.clone());
            stress.push(z.stress);
            strength.push(z.matrix);
        }
        assert!(tri_zone.iter().all(|&z| (z as usize) < elasticity.len()));
        self.materials = elasticity
            .iter()
            .map(|e| e.plane_strain_stiffness())
            .collect();
        self.zone_stress = stress;
        for (k, itf) in self.mesh.interfaces.iter().enumerate() {
            let [za, zb] = itf.triangles.map(|t| tri_zone[t as usize] as usize);
            let (ea, ga) = elasticity[za].directional_moduli(itf.normal);
            let (eb, gb) = elasticity[zb].directional_moduli(itf.normal);
            let harmonic = |a: f64, b: f64| 2.0 * a * b / (a + b);
            let (en, gn) = (harmonic(ea, eb), harmonic(ga, gb));
            let b0 = self.settings.spring_thickness_fraction * itf.length;
            for s in [2 * k, 2 * k + 1] {
                let sp = &mut self.springs[s];
                sp.kn = en * sp.area / (2.0 * b0);
                sp.ks = gn * sp.area / (2.0 * b0);
            }
            if itf.tag == InterfaceTag::Matrix {
                let (a, b) = (strength[za], strength[zb]);
                self.strengths[k] = if b.tensile_strength < a.tensile_strength {
                    b
                } else {
                    a
                };
            }
        }
        self.tri_material = tri_zone;
        self.row_stiffness = self.gershgorin_rows();
        self.tri_stress = self.centroid_stresses();
        self.rest_element_forces = std::sync::OnceLock::new();
        self
    }

    /// Gives the initial stress a gradient with y (`gradient`, tension positive, Pa/m) from
    /// the zones' stresses at y = `datum`, with a body force per unit volume (N/m³). The
    /// stress must balance the body force (∂σxy/∂x + ∂σyy/∂y + b_y = 0: a gradient of σyy
    /// equal to −b_y) for the section to start near equilibrium; the rest is left to an
    /// initial solve.
    pub fn with_gradient(mut self, gradient: Stress, datum: f64, body_force: [f64; 2]) -> Self {
        self.stress_gradient = gradient;
        self.datum = datum;
        self.body_force = body_force;
        self.tri_stress = self.centroid_stresses();
        self.rest_element_forces = std::sync::OnceLock::new();
        self
    }

    /// Initial stress of zone `zone` at height `y`, tension positive, Pa.
    pub fn initial_stress_at(&self, zone: usize, y: f64) -> Stress {
        let s = &self.zone_stress[zone];
        let g = &self.stress_gradient;
        let dy = y - self.datum;
        Stress {
            xx: s.xx + g.xx * dy,
            yy: s.yy + g.yy * dy,
            xy: s.xy + g.xy * dy,
        }
    }

    fn centroid_stresses(&self) -> Vec<Stress> {
        self.mesh
            .triangles
            .iter()
            .zip(&self.tri_material)
            .map(|(tri, &z)| {
                let y = tri
                    .iter()
                    .map(|&v| self.mesh.vertices[v as usize][1])
                    .sum::<f64>()
                    / 3.0;
                self.initial_stress_at(z as usize, y)
            })
            .collect()
    }

    /// Initial traction at FDEM node `node` on a plane with normal `n`, from the stress of
    /// its triangle's zone at the node's height, Pa.
    pub fn initial_traction_at_node(&self, node: usize, n: [f64; 2]) -> [f64; 2] {
        let zone = self.tri_material[node / 3] as usize;
        let y = self.mesh.node_position(node)[1];
        self.initial_stress_at(zone, y).traction(n)
    }

    /// Initial traction carried by spring `s` (σ0·n, n from a into b), Pa: the mean of the
    /// initial stresses of its two sides at its vertex (equal where zones meet, as the
    /// scenario checks).
    pub fn initial_traction(&self, s: usize) -> [f64; 2] {
        let sp = &self.springs[s];
        let [a, b] = sp
            .nodes
            .map(|n| self.initial_traction_at_node(n as usize, sp.normal));
        [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])]
    }

    /// Strain [ε_xx, ε_yy, γ_xy] of triangle `t`.
    pub fn element_strain(&self, u: &[f64], t: usize) -> [f64; 3] {
        let g = &self.tri_grad[t];
        let ue = &u[6 * t..6 * t + 6];
        let mut eps = [0.0; 3];
        for i in 0..3 {
            eps[0] += g[i] * ue[2 * i];
            eps[1] += g[3 + i] * ue[2 * i + 1];
            eps[2] += g[3 + i] * ue[2 * i] + g[i] * ue[2 * i + 1];
        }
        eps
    }
}

/// Three degrees of freedom that remove the rigid-body modes: both components at the
/// node nearest the lower-left corner and the vertical one at the node nearest the
/// lower-right corner.
fn pick_fixed_dofs(mesh: &Mesh) -> [Dof; 3] {
    let nearest_node = |p: [f64; 2]| -> usize {
        let v = mesh.nearest_vertex(p) as u32;
        let t = mesh
            .triangles
            .iter()
            .position(|tri| tri.contains(&v))
            .expect("every vertex belongs to a triangle");
        3 * t + mesh.triangles[t].iter().position(|&x| x == v).unwrap()
    };
    let a = nearest_node([0.0, 0.0]);
    let b = nearest_node([mesh.width, 0.0]);
    [2 * a, 2 * a + 1, 2 * b + 1]
}
