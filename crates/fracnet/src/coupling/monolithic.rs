//! The coupled step as one Newton iteration in the displacements and the fracture
//! pressures together (the sparse tangent only).
//!
//! The nested iteration ([`Simulation::iterate`]) solves the mechanics to equilibrium at
//! every pressure iterate, a Newton of its own with a factorisation whenever a spring's
//! tangent changes, and then factorises the bordered system once more for the pressure
//! correction. Here both residuals, the out-of-balance forces r_u = f_ext(p) − f_int(u)
//! and the node balances R(u, p), are driven to zero by one Newton:
//!
//! ```text
//!   ⎡ J   −S ⎤ ⎡δu⎤   ⎡  r_u ⎤
//!   ⎣ R    B ⎦ ⎣δp⎦ = ⎣ −R   ⎦
//! ```
//!
//! one sparse LU per iteration (plus the lag floor's active-set rounds), with the contact
//! and friction laws evaluated at every iterate: no regime is held, and a failed attempt
//! has one remedy, a shorter Δt. The iteration is globalised by a backtracking line
//! search on the merit ‖(r_u / t_u, R / t_R)‖₂, each residual scaled by the value it must
//! reach (t_u the mechanics' target force, t_R the balance tolerance times the step's
//! volume scale), so that the merit is below one only near a solution of both.
//!
//! A trial point whose forces are further from their target than its flow is from its
//! own (relative to each tolerance) is first re-equilibrated at its pressures by the
//! mechanics' Newton, started from the trial displacements. Without it the merit search
//! stalled after every step that broke interfaces: along u + α δu the contact response is
//! far from linear, and the forces stayed 1e8–4e11 times their target (the smoke case
//! with the sparse tangent stopped at 0.32 s; with the correction only at full steps, at
//! 0.38 s; with it at every trial point it completes, docs/convergence.md). Where the
//! mechanics is nearly linear the correction is skipped, and an iteration costs one
//! bordered factorisation.

use super::{
    along, displace, exact_step, CouplingError, FlowState, Simulation, NEWTON_MAX_ITERATIONS,
    ROUNDOFF_BALANCE,
};
use crate::mechanics::implicit::slip_reversal_fraction;
use crate::mechanics::{residual, SolveStart};
use std::time::Instant;

/// An iterate the line search returns to: (u, p), its merit, and the correction from it.
struct Iterate {
    u: Vec<f64>,
    p: Vec<f64>,
    merit: f64,
    du: Vec<f64>,
    dp: Vec<f64>,
}

/// Smallest fraction of a correction the line search tries before taking it anyway.
const MIN_STEP_FRACTION: f64 = 1.0 / 64.0;

impl Simulation {
    /// The coupled iteration of [`Simulation::attempt`] as one Newton in (u, p).
    ///
    /// It starts from the mechanical equilibrium at the step's first pressures (a full
    /// mechanics solve: the interfaces that broke since the last step release their
    /// forces there) and ends when the forces balance to the mechanics' target, the node
    /// balances to `balance_tolerance` of the step's volume and the last pressure
    /// correction is below `tolerance` (or, at round-off, below 1e-9 with the balance
    /// within `ROUNDOFF_BALANCE`).
    pub(super) fn iterate_monolithic(&mut self, dt: f64) -> Result<super::Attempt, CouplingError> {
        let frame = self.step_frame(dt, true);
        let floor = frame.floor;
        let mut p: Vec<f64> = frame
            .net
            .vertices
            .iter()
            .map(|v| self.pressure[v].max(floor))
            .collect();
        self.state.held_friction.clear();
        self.contact_cycled = false;
        self.corner_seen = false;
        let loads = self.loads(&p);
        let clock = Instant::now();
        let first = self.solver.solve(&self.model, &mut self.state, &loads);
        self.times.mechanics += clock.elapsed().as_secs_f64();
        let mut mechanics_iterations = first?.iterations;
        let max_iterations = self.settings.max_iterations.min(NEWTON_MAX_ITERATIONS);
        let mut r_u = vec![0.0; self.model.dof_count()];
        let mut accepted: Option<Iterate> = None;
        let mut alpha = 1.0;
        let mut change = f64::INFINITY;
        let mut last: Option<FlowState> = None;
        for it in 1..=max_iterations {
            let (mut force, mut target, mut fs) = self.evaluate(&frame, &p, &mut r_u);
            // A trial point (after the first) whose forces are further from balance
            // than its flow: the mechanics is re-equilibrated at its pressures from
            // there (the correction as the predictor), and the point judged from that.
            let btol = self.settings.balance_tolerance;
            if it > 1 && force > target && force / target > fs.balance / btol {
                let loads = self.loads(&p);
                let clock = Instant::now();
                let solved = self.solver.solve_near(&self.model, &mut self.state, &loads);
                // The condensed path leaves its solution pending in the slots' space.
                if let Some(implicit) = self.solver.implicit_mut() {
                    implicit.materialise(&self.model, &mut self.state);
                }
                self.times.mechanics += clock.elapsed().as_secs_f64();
                match solved {
                    Ok(report) => {
                        mechanics_iterations += report.iterations;
                        (force, target, fs) = self.evaluate(&frame, &p, &mut r_u);
                    }
                    Err(crate::mechanics::MechError::NotConverged { .. }) => {
                        // Judged as it stands (the line search backs off from it).
                        let acc = accepted.as_ref().expect("a trial point has an origin");
                        self.displace_state(&acc.u, &acc.du, alpha);
                        (force, target, fs) = self.evaluate(&frame, &p, &mut r_u);
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            let merit = (force / target).hypot(fs.balance / btol);
            if !merit.is_finite() {
                break;
            }
            if let Some(acc) = accepted.as_ref() {
                if merit > (1.0 - 1e-4 * alpha) * acc.merit && alpha > MIN_STEP_FRACTION {
                    alpha *= 0.5;
                    self.displace_state(&acc.u, &acc.du, alpha);
                    p = along(&acc.p, &acc.dp, alpha, floor);
                    last = Some(fs);
                    continue;
                }
            }
            let balanced = (fs.balance <= self.settings.balance_tolerance
                && change <= self.settings.tolerance)
                || (change <= 1e-9 && fs.balance <= ROUNDOFF_BALANCE);
            if force <= target && balanced {
                return Ok(super::Attempt {
                    p,
                    leaked: fs.leaked,
                    sink_leaked: fs.sink_leaked,
                    drawn: fs.drawn,
                    iterations: it,
                    mechanics_iterations,
                });
            }
            if it == max_iterations {
                last = Some(fs);
                break;
            }
            let clock = Instant::now();
            let flow = fs.lubrication(&frame, self.input.viscosity);
            let slopes = (&fs.leak_slope[..], &fs.node_slope[..]);
            let correction = if self.sparse_in_use() {
                self.bordered_step(&flow, &p, slopes, &fs.r, &frame.is_source, Some(&r_u))
            } else {
                self.condensed_step(&flow, &p, &fs, &r_u, &frame)
            };
            self.times.compliance += clock.elapsed().as_secs_f64();
            let super::Correction { mut du, mut dp } = correction?;
            if du.is_empty() || dp.iter().any(|d| !d.is_finite()) {
                last = Some(fs);
                break;
            }
            // The trust region of the nested iteration (corrections capped at half the
            // model's pressure scale), applied to both parts alike.
            let cap = 0.5 * p.iter().fold(self.pressure_scale(), |m, v| m.max(v.abs()));
            let largest = dp.iter().fold(0.0f64, |m, d| m.max(d.abs()));
            if largest > cap {
                let shrink = cap / largest;
                dp.iter_mut().for_each(|d| *d *= shrink);
                du.iter_mut().for_each(|d| *d *= shrink);
            }
            change = dp.iter().map(|d| d.abs()).fold(0.0, f64::max)
                / p.iter().map(|v| v.abs()).fold(0.0, f64::max).max(1.0);
            // No sliding spring is taken past the centre of its stick cone in one
            // correction (as in the mechanics' own Newton).
            alpha = slip_reversal_fraction(&self.model, &self.state, &du);
            let u0 = self.state.u.clone();
            self.displace_state(&u0, &du, alpha);
            let p0 = std::mem::take(&mut p);
            p = along(&p0, &dp, alpha, floor);
            accepted = Some(Iterate {
                u: u0,
                p: p0,
                merit,
                du,
                dp,
            });
            last = Some(fs);
        }
        let (balance, worst) = last.map_or((f64::INFINITY, None), |fs| (fs.balance, fs.worst));
        Err(CouplingError::NotConverged {
            iterations: max_iterations,
            change,
            balance,
            worst,
        })
    }

    /// u = origin + α δu, with no solution of the implicit solver left pending.
    fn displace_state(&mut self, origin: &[f64], du: &[f64], alpha: f64) {
        displace(&mut self.state.u, origin, du, alpha);
        if let Some(implicit) = self.solver.implicit_mut() {
            implicit.discard_pending();
        }
    }

    /// The monolithic correction on the condensed tangent, by the Schur complement of
    /// the displacements: with y = J⁻¹ r_u (the mechanics' Newton correction at fixed
    /// pressures) and C = ∂w/∂p (the nested iteration's compliance), the pressures solve
    /// (∂R/∂p + (∂R/∂w) C) δp = −(R + (∂R/∂w) δw(y)) ([`exact_step`], the width change
    /// δw(y) as the compliance's extra column), and δu = J⁻¹ (r_u + S δp) =
    /// J⁻¹ (f_ext(p + δp) − f_int(u)): the bordered sparse system's correction, by the
    /// dense algebra of the condensed springs.
    fn condensed_step(
        &mut self,
        flow: &crate::flow::lubrication::LubricationStep<'_>,
        p: &[f64],
        fs: &FlowState,
        r_u: &[f64],
        frame: &super::StepFrame,
    ) -> Result<super::Correction, CouplingError> {
        let y = self.tangent_solve(r_u)?;
        let Some(c) = self.compliance()? else {
            unreachable!("the monolithic Newton runs with the implicit solver only")
        };
        let (rows, n) = (c.nrows(), c.ncols());
        let shift: Vec<f64> = self
            .network
            .elements
            .iter()
            .flat_map(|el| (0..2).map(move |j| 2 * el.interface as usize + j))
            .map(|s| self.width_change(s, &y))
            .collect();
        let c =
            faer::Mat::<f64>::from_fn(rows, n + 1, |i, j| if j < n { c[(i, j)] } else { shift[i] });
        let dp = exact_step(
            flow,
            p,
            &fs.w,
            &c,
            (&fs.leak_slope, &fs.node_slope),
            &fs.r,
            frame.floor,
            &frame.is_source,
        );
        if dp.iter().any(|d| !d.is_finite()) {
            return Ok(super::Correction { du: Vec::new(), dp });
        }
        let moved: Vec<f64> = p.iter().zip(&dp).map(|(a, b)| a + b).collect();
        let tol = self.model.settings.implicit_tolerance;
        let start = SolveStart::new(&self.model, &self.state, &self.loads(&moved), tol);
        let mut r = vec![0.0; self.model.dof_count()];
        residual(
            &self.model,
            &self.state,
            &self.state.u,
            &start.f_ext,
            &mut r,
        );
        let du = self.tangent_solve(&r)?;
        Ok(super::Correction { du, dp })
    }

    /// J⁻¹ b with the mechanics' Newton tangent at the state.
    fn tangent_solve(&mut self, b: &[f64]) -> Result<Vec<f64>, CouplingError> {
        let implicit = self.solver.implicit_mut().expect("the implicit solver");
        let x = implicit.solve_tangent(
            &self.model,
            &self.state,
            faer::ColRef::from_slice(b).as_mat(),
        )?;
        Ok((0..b.len()).map(|i| x[(i, 0)]).collect())
    }

    /// The change of spring `s`'s hydraulic width under a displacement change `du`, to
    /// first order (its normal elongation, and its shear elongation through dilation).
    fn width_change(&self, s: usize, du: &[f64]) -> f64 {
        let sp = &self.model.springs[s];
        let [a, b] = sp.nodes.map(|n| n as usize);
        let d = [du[2 * b] - du[2 * a], du[2 * b + 1] - du[2 * a + 1]];
        let t = sp.tangent();
        let dg = d[0] * sp.normal[0] + d[1] * sp.normal[1];
        let dsh = d[0] * t[0] + d[1] * t[1];
        let (o, dilation) = self.opening(s);
        super::hydraulic_width(o, self.input.min_width).1 * (dg + dilation * dsh)
    }

    /// The out-of-balance forces at the state's u under the pressures p (into `r_u`)
    /// with their norm and the norm they must reach, and the flow there.
    fn evaluate(
        &mut self,
        frame: &super::StepFrame,
        p: &[f64],
        r_u: &mut [f64],
    ) -> (f64, f64, FlowState) {
        let clock = Instant::now();
        let tol = self.model.settings.implicit_tolerance;
        let start = SolveStart::new(&self.model, &self.state, &self.loads(p), tol);
        let force = residual(&self.model, &self.state, &self.state.u, &start.f_ext, r_u);
        self.times.mechanics += clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        let fs = self.flow_state(frame, p);
        self.times.flow += clock.elapsed().as_secs_f64();
        (force, start.target, fs)
    }
}

#[cfg(test)]
mod tests {
    use super::Simulation;
    use crate::mechanics::TangentStrategy;
    use crate::verify::hydraulic::{kgd_simulation, kgd_viscosity_case};

    /// The monolithic correction of `sim` at its pressures raised by 2 % (the
    /// displacements kept): (δu, δp), on whichever tangent `sim` solves with.
    fn raised_correction(sim: &mut Simulation, dt: f64) -> (Vec<f64>, Vec<f64>) {
        let frame = sim.step_frame(dt, true);
        let p: Vec<f64> = frame.net.vertices.iter().map(|v| sim.pressure[v]).collect();
        // Equilibrium at the committed pressures first (it readies a fresh solver).
        let loads = sim.loads(&p);
        let report = sim
            .solver
            .solve(&sim.model, &mut sim.state, &loads)
            .unwrap();
        assert_eq!(
            report.iterations, 0,
            "the committed state is in equilibrium"
        );
        let p: Vec<f64> = p.iter().map(|v| 1.02 * v).collect();
        let mut r_u = vec![0.0; sim.model.dof_count()];
        let (force, target, fs) = sim.evaluate(&frame, &p, &mut r_u);
        assert!(force > 1e3 * target, "out of balance: {force} vs {target}");
        let flow = fs.lubrication(&frame, sim.input.viscosity);
        let slopes = (&fs.leak_slope[..], &fs.node_slope[..]);
        let c = if sim.sparse_in_use() {
            sim.bordered_step(&flow, &p, slopes, &fs.r, &frame.is_source, Some(&r_u))
        } else {
            sim.condensed_step(&flow, &p, &fs, &r_u, &frame)
        };
        let c = c.unwrap();
        (c.du, c.dp)
    }

    /// The condensed monolithic correction (the Schur complement of the displacements:
    /// `condensed_step`) is the bordered sparse system's (`bordered_step` with the forces
    /// as its top right-hand side) at the same out-of-balance iterate: the M-vertex case at
    /// 1 m elements grown for 12 steps, its state restored into a simulation on the sparse
    /// tangent, and in both every node's pressure raised by 2 % at the displacements of
    /// the equilibrium, which puts both the forces and the node balances out of balance.
    /// Both solve one linear system, by a dense Schur complement and by one sparse LU, so
    /// they agree to the round-off of those solves: δp and δu within 1e-6 of their largest
    /// entries (measured 6e-14 and 3e-12). The network then has 5 nodes, 2 of them tips
    /// that both corrections take to the pore-pressure floor (the lag active set).
    #[test]
    fn the_condensed_monolithic_correction_equals_the_bordered_one() {
        let mut case = kgd_viscosity_case(1.0);
        let mut sim = kgd_simulation(&case).unwrap();
        let mut dt = 0.05;
        for _ in 0..12 {
            dt = sim.advance(dt).unwrap().next_dt;
        }
        case.tangent = TangentStrategy::Sparse;
        let mut sparse = kgd_simulation(&case).unwrap();
        sparse
            .restore(sim.save_state(), sim.input.sources.clone())
            .unwrap();
        let (du_c, dp_c) = raised_correction(&mut sim, dt);
        let (du_s, dp_s) = raised_correction(&mut sparse, dt);
        assert!(sparse.sparse_in_use() && !sim.sparse_in_use());
        let gap = |a: &[f64], b: &[f64]| {
            let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            a.iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
                / scale
        };
        let (gp, gu) = (gap(&dp_c, &dp_s), gap(&du_c, &du_s));
        assert!(gp <= 1e-6, "δp differs by {gp:e} of its largest entry");
        assert!(gu <= 1e-6, "δu differs by {gu:e} of its largest entry");
    }
}
