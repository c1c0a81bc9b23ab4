//! Coupled hydraulic fracturing: fluid pressure in the fracture network ↔ rock
//! deformation, by relaxed Picard iteration (eq. 2.62–2.63), then failure checks between
//! equilibria.
//!
//! One time step [t, t + Δt]:
//! 1. the flow network is the set of broken interfaces connected to the injection points;
//! 2. Picard loop: the nodal pressures load the faces of the network's elements; the
//!    mechanics gives the widths (opening of each element's springs, never below
//!    w_ini = √(12 k)); the lubrication equation gives new pressures; both are relaxed
//!    with ε; it stops when the pressure change is below the tolerance;
//! 3. interfaces over their strength break (at most `max_breaks_per_step`), and the
//!    network grows on the next step.
//!
//! The flow solve carries a storage term S (m²/Pa per node, the width response to a
//! pressure change estimated from a pressurised crack of the network's size: S_i = ℓ_i
//! 4 a / E'), so that each Picard iterate is a regular problem; the term vanishes at
//! convergence, and the volume balance is then met to the Picard tolerance.

use crate::flow::leakoff::{leaked_volume, LeakoffProperties};
use crate::flow::lubrication::{stored_volume, LubricationStep};
use crate::flow::network::FlowNetwork;
use crate::mechanics::{
    apply_failure, check_failure, commit, spring_kinematics, Loads, MechError, MechModel,
    MechState, Solver,
};
use std::collections::BTreeMap;

/// Numerical parameters of the coupling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CouplingSettings {
    /// Picard relaxation ε of pressure and width, (0, 0.5].
    pub relaxation: f64,
    /// Relative pressure change that ends the Picard loop.
    pub tolerance: f64,
    /// Picard iterations allowed per step before the step is cut.
    pub max_iterations: usize,
    /// Interfaces allowed to break per step.
    pub max_breaks_per_step: usize,
}

impl Default for CouplingSettings {
    fn default() -> Self {
        Self {
            relaxation: 0.5,
            tolerance: 1e-6,
            max_iterations: 400,
            max_breaks_per_step: 4,
        }
    }
}

/// Why a coupled step failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CouplingError {
    #[error("mechanics: {0}")]
    Mechanics(#[from] MechError),
    #[error("flow: {0}")]
    Flow(#[from] crate::flow::lubrication::FlowError),
    #[error("Picard iteration did not converge in {iterations} iterations (relative pressure change {change:.3e})")]
    NotConverged { iterations: usize, change: f64 },
}

/// The fluid side of the model.
#[derive(Debug, Clone)]
pub struct HydraulicInput {
    /// Injection: (geometric vertex, rate per unit height, m²/s).
    pub sources: Vec<(u32, f64)>,
    /// Fracturing-fluid viscosity, Pa·s.
    pub viscosity: f64,
    /// Pore pressure (initial pressure in new fracture elements), Pa.
    pub pore_pressure: f64,
    /// Leak-off properties of each interface (`None`: no leak-off).
    pub leakoff: Option<LeakoffProperties>,
    /// Minimum hydraulic width w_ini = √(12 k), m.
    pub min_width: f64,
    /// Fracture energy for the cohesive law, J/m² (None: strength criterion).
    pub fracture_energy: Option<f64>,
}

/// Figures of one accepted step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    pub picard_iterations: usize,
    pub broken: usize,
    pub elements: usize,
}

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
        };
        sim.refresh_network();
        sim
    }

    fn refresh_network(&mut self) {
        let sources: Vec<u32> = self.input.sources.iter().map(|s| s.0).collect();
        let failures = &self.state.failures;
        let before = self.stored();
        self.network =
            FlowNetwork::connected(&self.model.mesh, |k| failures[k].is_some(), &sources);
        self.joined += self.stored() - before;
        for &v in &self.network.vertices {
            self.pressure.entry(v).or_insert(self.input.pore_pressure);
        }
        for e in &self.network.elements {
            self.opened_at.entry(e.interface).or_insert(self.time);
        }
    }

    /// Widths [P, Q] of each network element at the current displacement, m.
    pub fn widths(&self) -> Vec<[f64; 2]> {
        self.network
            .elements
            .iter()
            .map(|e| {
                let k = e.interface as usize;
                [2 * k, 2 * k + 1].map(|s| {
                    spring_kinematics(&self.model, &self.state, &self.state.u, s)
                        .0
                        .max(self.input.min_width)
                })
            })
            .collect()
    }

    /// Stored volume per unit height, m².
    pub fn stored(&self) -> f64 {
        stored_volume(&self.network, &self.widths())
    }

    /// |injected + joined − stored − leaked| / injected.
    pub fn balance_error(&self) -> f64 {
        (self.injected + self.joined - self.stored() - self.leaked).abs()
            / self.injected.max(f64::MIN_POSITIVE)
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

    /// Advances by `dt`; on error the state is left at the start of the step.
    pub fn step(&mut self, dt: f64) -> Result<StepReport, CouplingError> {
        let start_state = self.state.clone();
        let net = self.network.clone();
        let n = net.node_count();
        let w_old = self.widths();
        let mut p: Vec<f64> = net.vertices.iter().map(|v| self.pressure[v]).collect();
        let e_prime = 1.0 / self.model.rock.elasticity.plane_strain_compliance()[0][0];
        let half: f64 = 0.5 * net.elements.iter().map(|e| e.length).sum::<f64>();
        let mut storage = vec![0.0; n];
        for e in &net.elements {
            for node in e.nodes {
                storage[node as usize] += 0.5 * e.length * 4.0 * half.max(e.length) / e_prime;
            }
        }
        let sources: Vec<(u32, f64)> = self
            .input
            .sources
            .iter()
            .filter_map(|(v, q)| net.node_of_vertex.get(v).map(|&node| (node, *q)))
            .collect();
        let (t0, t1) = (self.time, self.time + dt);
        let mut iterations = 0;
        let mut change = f64::INFINITY;
        let mut leaked = vec![0.0; net.elements.len()];
        let mut anderson = Anderson::new(ANDERSON_DEPTH);
        while iterations < self.settings.max_iterations {
            iterations += 1;
            let loads = self.loads(&p);
            if let Err(e) = self.solver.solve(&self.model, &mut self.state, &loads) {
                self.state = start_state;
                return Err(e.into());
            }
            let w = self.widths();
            for (e, el) in net.elements.iter().enumerate() {
                leaked[e] = match &self.input.leakoff {
                    Some(lk) => {
                        let dp = 0.5 * (p[el.nodes[0] as usize] + p[el.nodes[1] as usize])
                            - self.input.pore_pressure;
                        leaked_volume(lk.coefficient(dp), self.opened_at[&el.interface], t0, t1)
                            * el.length
                    }
                    None => 0.0,
                };
            }
            let flow = LubricationStep {
                network: &net,
                viscosity: self.input.viscosity,
                dt,
                width: &w,
                width_old: &w_old,
                leaked: &leaked,
                sources: &sources,
            };
            let p_new = flow.solve(&storage, &p)?;
            let scale = p.iter().map(|v| v.abs()).fold(0.0, f64::max).max(1.0);
            change = p
                .iter()
                .zip(&p_new)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max)
                / scale;
            if change <= self.settings.tolerance {
                p = p_new;
                break;
            }
            p = anderson.next(&p, &p_new, self.settings.relaxation);
        }
        if change > self.settings.tolerance {
            self.state = start_state;
            return Err(CouplingError::NotConverged { iterations, change });
        }
        // Final mechanics at the converged pressure.
        let loads = self.loads(&p);
        self.solver.solve(&self.model, &mut self.state, &loads)?;
        for (i, v) in net.vertices.iter().enumerate() {
            self.pressure.insert(*v, p[i]);
        }
        self.injected += sources.iter().map(|s| s.1).sum::<f64>() * dt;
        self.leaked += leaked.iter().sum::<f64>();
        self.time = t1;
        commit(&self.model, &mut self.state, self.time);
        let over = check_failure(&self.model, &self.state);
        let broken = over.len().min(self.settings.max_breaks_per_step);
        for o in over.iter().take(broken) {
            apply_failure(
                &self.model,
                &mut self.state,
                o,
                self.input.fracture_energy,
                self.time,
            );
        }
        self.refresh_network();
        Ok(StepReport {
            picard_iterations: iterations,
            broken,
            elements: self.network.elements.len(),
        })
    }
}

/// Iterates kept by Anderson acceleration of the Picard map.
const ANDERSON_DEPTH: usize = 5;

/// Anderson acceleration (type II) of a fixed-point iteration x ← G(x), with damping β:
/// x⁺ = x + β f − (ΔX + β ΔF) γ, γ = argmin ‖f − ΔF γ‖, f = G(x) − x, over the last
/// `depth` differences. With depth 0 it is the relaxed Picard update of eq. 2.62.
struct Anderson {
    depth: usize,
    xs: Vec<Vec<f64>>,
    fs: Vec<Vec<f64>>,
}

impl Anderson {
    fn new(depth: usize) -> Self {
        Self {
            depth,
            xs: Vec::new(),
            fs: Vec::new(),
        }
    }

    fn next(&mut self, x: &[f64], gx: &[f64], beta: f64) -> Vec<f64> {
        let f: Vec<f64> = gx.iter().zip(x).map(|(g, x)| g - x).collect();
        self.xs.push(x.to_vec());
        self.fs.push(f.clone());
        if self.xs.len() > self.depth + 1 {
            self.xs.remove(0);
            self.fs.remove(0);
        }
        let m = self.xs.len() - 1;
        let mut out: Vec<f64> = x.iter().zip(&f).map(|(x, f)| x + beta * f).collect();
        if m == 0 {
            return out;
        }
        let n = x.len();
        let df: Vec<Vec<f64>> = (0..m)
            .map(|j| (0..n).map(|i| self.fs[j + 1][i] - self.fs[j][i]).collect())
            .collect();
        let dx: Vec<Vec<f64>> = (0..m)
            .map(|j| (0..n).map(|i| self.xs[j + 1][i] - self.xs[j][i]).collect())
            .collect();
        // Normal equations (ΔFᵀΔF + λ I) γ = ΔFᵀ f, solved by Gaussian elimination.
        let mut a = vec![vec![0.0; m + 1]; m];
        for r in 0..m {
            for c in 0..m {
                a[r][c] = df[r].iter().zip(&df[c]).map(|(p, q)| p * q).sum();
            }
            a[r][m] = df[r].iter().zip(&f).map(|(p, q)| p * q).sum();
        }
        let trace: f64 = (0..m).map(|r| a[r][r]).sum::<f64>().max(f64::MIN_POSITIVE);
        for (r, row) in a.iter_mut().enumerate() {
            row[r] += 1e-10 * trace;
        }
        for col in 0..m {
            let piv = (col..m)
                .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
                .unwrap();
            a.swap(col, piv);
            if a[col][col].abs() < 1e-300 {
                return out;
            }
            for r in col + 1..m {
                let factor = a[r][col] / a[col][col];
                for c in col..=m {
                    a[r][c] -= factor * a[col][c];
                }
            }
        }
        let mut gamma = vec![0.0; m];
        for r in (0..m).rev() {
            let s: f64 = (r + 1..m).map(|c| a[r][c] * gamma[c]).sum();
            gamma[r] = (a[r][m] - s) / a[r][r];
        }
        for j in 0..m {
            for i in 0..n {
                out[i] -= gamma[j] * (dx[j][i] + beta * df[j][i]);
            }
        }
        out
    }
}
