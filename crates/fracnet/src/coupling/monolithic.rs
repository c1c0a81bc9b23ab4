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
    along, displace, CouplingError, FlowState, Simulation, NEWTON_MAX_ITERATIONS, ROUNDOFF_BALANCE,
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
                self.times.mechanics += clock.elapsed().as_secs_f64();
                match solved {
                    Ok(report) => {
                        mechanics_iterations += report.iterations;
                        (force, target, fs) = self.evaluate(&frame, &p, &mut r_u);
                    }
                    Err(crate::mechanics::MechError::NotConverged { .. }) => {
                        // Judged as it stands (the line search backs off from it).
                        let acc = accepted.as_ref().expect("a trial point has an origin");
                        displace(&mut self.state.u, &acc.u, &acc.du, alpha);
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
                    displace(&mut self.state.u, &acc.u, &acc.du, alpha);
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
            let correction =
                self.bordered_step(&flow, &p, slopes, &fs.r, &frame.is_source, Some(&r_u));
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
            displace(&mut self.state.u, &u0, &du, alpha);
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
