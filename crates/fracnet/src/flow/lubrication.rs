//! Lubrication flow in the fracture network by Galerkin FEM with linear elements
//! (eq. 2.36–2.46), backward Euler in time, per unit height.
//!
//! Mass balance at node i over a step Δt:
//!
//! ```text
//!   Δt Σ_e K_e p  +  Σ_e (h_e/2) (w_e,i − w⁰_e,i)  +  Σ_e V_L,e / 2  +  V_L,i  =  Q_i Δt
//!   K_e = w̄³ / (12 μ h_e) [1 −1; −1 1],   w̄³ = 2 w_P² w_Q² / (w_P + w_Q)
//! ```
//!
//! w̄³ is the conductance of a channel whose opening varies linearly from w_P to w_Q
//! (1 / w̄³ = mean of 1/w³ along it, the series resistance of the cubic law). The mean
//! of the nodal cubes (w_P³ + w_Q³)/2, which DESIGN.md names as one consistent choice,
//! overstates the conductance of tip elements many times (a tip element from 0.29 mm to
//! shut: 20×) and let the fluid, and with it the fracture, run ahead: on the M-vertex
//! case the half-length came out 13–19 % long at h = 0.5 m and 10–14 % at h = 0.25 m;
//! with the series form −6 % and +2.6 % (see `verify::hydraulic`).
//!
//! (V_L,i: leak-off at the node itself, into intact permeable planes it touches;
//! consistent storage lumped to the nodes: the stored volume is the trapezoid
//! Σ_e h_e (w_P + w_Q) / 2). The rows of K sum to zero, so summing the node equations
//! gives injected = Δ stored + leaked exactly whatever p is, once each equation holds.
//! With the width fixed the system is a pure Neumann problem; [`LubricationStep::solve`]
//! therefore takes a storage term S (m²/Pa per node: the width response to pressure, or
//! a fluid compressibility) and solves (Δt K + S) p = b + S p_ref, which is regular and
//! reduces to the balance when p = p_ref (the coupling iterates to that point).

use super::network::FlowNetwork;
use faer::linalg::solvers::Solve;
use faer::sparse::linalg::solvers::{Llt, SymbolicLlt};
use faer::sparse::{SparseColMat, Triplet};

/// Why a flow solve failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FlowError {
    #[error("the flow system could not be factorised: {0}")]
    Factorization(String),
    #[error("flow node {node} has no storage and no conductance: give it a positive storage")]
    Isolated { node: usize },
}

/// One time step of the lubrication equation on a fixed network.
#[derive(Debug, Clone, Copy)]
pub struct LubricationStep<'a> {
    pub network: &'a FlowNetwork,
    /// Fluid viscosity μ, Pa·s.
    pub viscosity: f64,
    /// Step length Δt, s.
    pub dt: f64,
    /// Widths at each element's nodes [P, Q] at the end of the step, m.
    pub width: &'a [[f64; 2]],
    /// The same at the start of the step, m.
    pub width_old: &'a [[f64; 2]],
    /// Volume leaked by each element over the step, m² (per unit height).
    pub leaked: &'a [f64],
    /// Volume leaked at each node over the step by sinks other than the elements' faces
    /// (intact permeable planes the node touches), m²; empty: none.
    pub node_leaked: &'a [f64],
    /// Injection: (flow node, rate per unit height, m²/s).
    pub sources: &'a [(u32, f64)],
}

/// Stored volume Σ_e h_e (w_P + w_Q) / 2 per unit height, m².
pub fn stored_volume(network: &FlowNetwork, width: &[[f64; 2]]) -> f64 {
    network
        .elements
        .iter()
        .zip(width)
        .map(|(e, w)| 0.5 * e.length * (w[0] + w[1]))
        .sum()
}

/// The element's w³ for the cubic law from its end widths a, b > 0: 2a²b²/(a + b), the
/// exact conductance of a linearly varying opening, with its derivatives
/// ∂/∂a = 2ab²(a + 2b)/(a + b)² and ∂/∂b (symmetric).
pub fn element_cube(a: f64, b: f64) -> (f64, f64, f64) {
    let s = a + b;
    (
        2.0 * a * a * b * b / s,
        2.0 * a * b * b * (a + 2.0 * b) / (s * s),
        2.0 * b * a * a * (b + 2.0 * a) / (s * s),
    )
}

impl LubricationStep<'_> {
    /// Conductance w̄³ / (12 μ h_e) of element e, m³/(Pa·s) per unit height.
    fn conductance(&self, e: usize) -> f64 {
        let w = self.width[e];
        element_cube(w[0], w[1]).0 / (12.0 * self.viscosity * self.network.elements[e].length)
    }

    /// Right-hand side b_i = Q_i Δt − Δ stored_i − leaked_i / 2, m².
    pub fn rhs(&self) -> Vec<f64> {
        let mut b = vec![0.0; self.network.node_count()];
        for &(n, q) in self.sources {
            b[n as usize] += q * self.dt;
        }
        for (e, el) in self.network.elements.iter().enumerate() {
            for j in 0..2 {
                let n = el.nodes[j] as usize;
                b[n] -= 0.5 * el.length * (self.width[e][j] - self.width_old[e][j]);
                b[n] -= 0.5 * self.leaked[e];
            }
        }
        for (bn, v) in b.iter_mut().zip(self.node_leaked) {
            *bn -= v;
        }
        b
    }

    /// Mass-balance residual Δt K p − b per node, m² (zero at the solution).
    pub fn residual(&self, p: &[f64]) -> Vec<f64> {
        let mut r: Vec<f64> = self.rhs().into_iter().map(|b| -b).collect();
        for (e, el) in self.network.elements.iter().enumerate() {
            let [i, j] = el.nodes.map(|n| n as usize);
            let flux = self.dt * self.conductance(e) * (p[i] - p[j]);
            r[i] += flux;
            r[j] -= flux;
        }
        r
    }

    /// Solves (Δt K + S) p = b + S p_ref for the nodal pressures, Pa.
    pub fn solve(&self, storage: &[f64], p_ref: &[f64]) -> Result<Vec<f64>, FlowError> {
        let n = self.network.node_count();
        let mut triplets = Vec::with_capacity(n + 3 * self.network.elements.len());
        let mut diag = storage.to_vec();
        for (e, el) in self.network.elements.iter().enumerate() {
            let c = self.dt * self.conductance(e);
            let [i, j] = el.nodes.map(|x| x as usize);
            diag[i] += c;
            diag[j] += c;
            let (r, col) = if i > j { (i, j) } else { (j, i) };
            triplets.push(Triplet::new(r, col, -c));
        }
        for (i, d) in diag.iter().enumerate() {
            if *d <= 0.0 {
                return Err(FlowError::Isolated { node: i });
            }
            triplets.push(Triplet::new(i, i, *d));
        }
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &triplets)
            .map_err(|e| FlowError::Factorization(format!("{e:?}")))?;
        let sym = SymbolicLlt::try_new(a.symbolic(), faer::Side::Lower)
            .map_err(|e| FlowError::Factorization(format!("{e:?}")))?;
        let llt = Llt::try_new_with_symbolic(sym, a.as_ref(), faer::Side::Lower)
            .map_err(|e| FlowError::Factorization(format!("{e:?}")))?;
        let b = self.rhs();
        let rhs = faer::Col::<f64>::from_fn(n, |i| b[i] + storage[i] * p_ref[i]);
        let x = llt.solve(&rhs);
        Ok((0..n).map(|i| x[i]).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::network::FlowElement;

    /// A straight chain of `n` elements of length h centred on the source.
    fn chain(n: usize, h: f64) -> FlowNetwork {
        let mut net = FlowNetwork::default();
        for i in 0..=n {
            net.vertices.push(i as u32);
            net.node_of_vertex.insert(i as u32, i as u32);
        }
        for i in 0..n {
            net.elements.push(FlowElement {
                interface: i as u32,
                nodes: [i as u32, i as u32 + 1],
                length: h,
            });
        }
        net
    }

    /// Fixed width and a storage coefficient c (m²/Pa per m): the equation becomes 1D
    /// diffusion, c ∂p/∂t = k ∂²p/∂x² + Q δ(x), k = w³/(12μ), D = k/c, whose source-point
    /// value for a continuous source on an infinite line is p(0, t) = Q √t / √(π k c).
    /// The line (40 m) is eight diffusion lengths √(D t) long, so it acts as infinite.
    /// Backward Euler with 400 steps on h = 0.02 m: within 2 % (first order in Δt);
    /// and volume balance Σ c h (p − p0) = Q t to 1e-10.
    #[test]
    fn fixed_width_diffusion_matches_the_point_source_solution() {
        let (n, h) = (2000, 0.02);
        let net = chain(n, h);
        let (w, mu, c, q) = (1e-3, 1e-3, 6.7e-9, 1e-4);
        let widths = vec![[w, w]; n];
        let leaked = vec![0.0; n];
        let source = (n / 2) as u32;
        let sources = [(source, q)];
        // Nodal storage: c times the length each node represents.
        let storage_len: Vec<f64> = (0..=n)
            .map(|i| if i == 0 || i == n { 0.5 * h } else { h })
            .collect();
        let t_end = 2.0;
        let steps = 400;
        let dt = t_end / steps as f64;
        let step = LubricationStep {
            network: &net,
            viscosity: mu,
            dt,
            width: &widths,
            width_old: &widths,
            leaked: &leaked,
            node_leaked: &[],
            sources: &sources,
        };
        let storage: Vec<f64> = storage_len.iter().map(|l| c * l).collect();
        let mut p = vec![0.0; n + 1];
        for _ in 0..steps {
            p = step.solve(&storage, &p).unwrap();
        }
        let k = w.powi(3) / (12.0 * mu);
        let exact = q * t_end.sqrt() / (std::f64::consts::PI * k * c).sqrt();
        let stored: f64 = p.iter().zip(&storage).map(|(p, s)| p * s).sum();
        assert!(
            (stored - q * t_end).abs() <= 1e-10 * q * t_end,
            "balance {stored} vs {}",
            q * t_end
        );
        let got = p[n / 2];
        assert!(
            (got - exact).abs() / exact < 0.02,
            "p(0) = {got}, exact {exact}"
        );
        // Symmetric about the source.
        assert!((p[n / 2 - 100] - p[n / 2 + 100]).abs() <= 1e-9 * got);
    }

    /// The series conductance of a linear taper: n sub-elements of the taper in series
    /// (each with its midpoint w³) approach 2a²b²/(a + b) (second order in 1/n: 1.3e-4 at
    /// n = 400 and 5e-6 at n = 2000 for a 10:1 taper), the mean of cubes does not; the derivatives match
    /// central differences.
    #[test]
    fn element_cube_is_the_series_conductance_of_a_taper() {
        let (a, b) = (1e-3, 1e-4);
        let n = 2000;
        let resistance: f64 = (0..n)
            .map(|i| {
                let w = a + (b - a) * (i as f64 + 0.5) / n as f64;
                1.0 / (w * w * w * n as f64)
            })
            .sum();
        let (w3, da, db) = element_cube(a, b);
        assert!(
            (1.0 / resistance - w3).abs() <= 1e-5 * w3,
            "{} vs {w3}",
            1.0 / resistance
        );
        assert!(0.5 * (a * a * a + b * b * b) > 10.0 * w3);
        let h = 1e-9;
        let fa = (element_cube(a + h, b).0 - element_cube(a - h, b).0) / (2.0 * h);
        let fb = (element_cube(a, b + h).0 - element_cube(a, b - h).0) / (2.0 * h);
        assert!((fa - da).abs() <= 1e-6 * da.abs() && (fb - db).abs() <= 1e-6 * db.abs());
    }

    /// With widths changing and leak-off, the node equations summed give
    /// injected = Δ stored + leaked: the residual's sum vanishes for any pressure.
    #[test]
    fn node_balances_sum_to_the_global_balance() {
        let net = chain(10, 0.5);
        let width: Vec<[f64; 2]> = (0..10).map(|i| [1e-3 + 1e-5 * i as f64, 1.1e-3]).collect();
        let old: Vec<[f64; 2]> = (0..10).map(|_| [1e-3, 1e-3]).collect();
        let leaked: Vec<f64> = (0..10).map(|i| 1e-7 * i as f64).collect();
        let sources = [(5u32, 2e-4)];
        let step = LubricationStep {
            network: &net,
            viscosity: 1e-3,
            dt: 0.1,
            width: &width,
            width_old: &old,
            leaked: &leaked,
            node_leaked: &[],
            sources: &sources,
        };
        let p: Vec<f64> = (0..11).map(|i| 1e6 * (i as f64).sin()).collect();
        let sum: f64 = step.residual(&p).iter().sum();
        let injected = 2e-4 * 0.1;
        let expect = -(injected
            - (stored_volume(&net, &width) - stored_volume(&net, &old))
            - leaked.iter().sum::<f64>());
        assert!(
            (sum - expect).abs() <= 1e-12 * injected,
            "{sum} vs {expect}"
        );
    }
}
