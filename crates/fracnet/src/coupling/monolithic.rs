//! The coupled step as one Newton iteration in the displacements and the fracture
//! pressures together.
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
//! one sparse LU per iteration on the sparse tangent (plus the lag floor's active-set
//! rounds), or on the condensed one the same system by the Schur complement of the
//! displacements, the mechanics kept in the slots' space (`implicit::SlotIterate`: one
//! dense solve of the slots' block per iteration, no back-substitution over the mesh until
//! the step ends); with the contact and friction laws evaluated at every iterate: no
//! regime is held, and a failed attempt has one remedy, a shorter Δt. The iteration is
//! globalised by a non-monotone backtracking line search (`MERIT_WINDOW`) with a
//! watchdog on the merit ‖(r_u / t_u, R / t_R)‖₂, each residual scaled by the value it
//! must reach (t_u the mechanics' target force, t_R the balance tolerance times the
//! step's volume scale), so that the merit is below one only near a solution of both.
//! A non-monotone search with a watchdog is the globalisation of PATH (Dirkse & Ferris,
//! Optim. Methods Softw. 5, 1995) for complementarity problems such as the lag floor's.
//!
//! A trial point whose forces are off their target is first re-equilibrated at its
//! pressures by the mechanics' Newton, started from the trial displacements, so that the
//! line search judges the flow at mechanical equilibrium. Without it the search stalled
//! after every step that broke interfaces: along u + α δu the contact response is far
//! from linear, and the forces stayed 1e8–4e11 times their target (the smoke case with
//! the sparse tangent stopped at 0.32 s; with the correction only at full steps, at
//! 0.38 s, docs/convergence.md). It once applied only to points whose forces were
//! further from their target than their flow from its own. The merit along the search
//! line then jumped between points judged at equilibrium and points judged off it, and
//! no fraction of a correction descended (measured: multicluster's 0.3 Pa s case, with
//! the watchdog, crept from 28.49 s at steps of a few µs, each out of iterations, until
//! the balance guard stopped it at 28.51 s; with every off-target point re-equilibrated
//! it completes its 60 s in 134 steps). On the condensed tangent the re-equilibration's
//! Newton corrections are solved with the factor of the coupled correction's active
//! block, updated to their tangents by a low-rank correction
//! (`ImplicitSolver::slot_equilibrate`), not each by a factorisation of its own.

use super::{
    along, displace, exact_step, CouplingError, FlowState, Simulation, NEWTON_MAX_ITERATIONS,
    ROUNDOFF_BALANCE,
};
use crate::mechanics::implicit::{slip_reversal_fraction, SlotIterate};
use crate::mechanics::{residual, MechError, SolveStart};
use std::time::Instant;

/// Where a monolithic iterate's mechanics lives: the mesh's displacements (the state's
/// u), or the condensed slots' departure forces (`SlotIterate`, the state's u rebuilt
/// only at the end).
enum Mechanics {
    Mesh,
    Slots(SlotIterate),
}

/// The mechanics' part of an iterate the line search returns to, with its correction:
/// (u, δu) on the mesh, (ψ, δψ) in the slots' space.
#[derive(Clone)]
enum Origin {
    Mesh { u: Vec<f64>, du: Vec<f64> },
    Slots { it: SlotIterate, dpsi: Vec<f64> },
}

/// An iterate the line search returns to: its mechanics and p, its merit, and the
/// correction from it.
#[derive(Clone)]
struct Iterate {
    origin: Origin,
    p: Vec<f64>,
    merit: f64,
    dp: Vec<f64>,
}

/// The best iterate an attempt has seen within the mechanics' target and the step's
/// balance allowance (`step_allowance`): taken when the attempt runs out of iterations.
struct Best {
    merit: f64,
    mechanics: Origin,
    p: Vec<f64>,
    leaked: Vec<f64>,
    sink_leaked: Vec<f64>,
    drawn: f64,
}

/// A correction's mechanics part: δu, or δψ with the displacement change in slot weights.
enum Step {
    Mesh { du: Vec<f64> },
    Slots { dpsi: Vec<f64>, dx: Vec<f64> },
}

impl Step {
    fn is_empty(&self) -> bool {
        match self {
            Step::Mesh { du } => du.is_empty(),
            Step::Slots { dpsi, .. } => dpsi.is_empty(),
        }
    }

    fn scale(&mut self, by: f64) {
        let parts: Vec<&mut Vec<f64>> = match self {
            Step::Mesh { du } => vec![du],
            Step::Slots { dpsi, dx } => vec![dpsi, dx],
        };
        for part in parts {
            part.iter_mut().for_each(|d| *d *= by);
        }
    }
}

/// A correction in the slots' space: δψ, the displacement change in slot weights, δp.
struct SlotStep {
    dpsi: Vec<f64>,
    dx: Vec<f64>,
    dp: Vec<f64>,
}

/// Smallest fraction of a correction the line search tries before taking it anyway.
const MIN_STEP_FRACTION: f64 = 1.0 / 64.0;

/// Iterates whose largest merit a trial point is judged against: the line search is
/// non-monotone (Grippo, Lampariello & Lucidi, SIAM J. Numer. Anal. 23, 1986), the usual
/// globalisation of a semismooth Newton, whose full steps cross kinks of the residual
/// (faces that come into contact, a node reaching the lag floor) where the merit rises
/// for an iteration or two before it falls. With a monotone search (a window of 1) such a
/// full step is rejected and the backtracked points, short of the kink, are judged with
/// the linearisation of the far side's regime each time: the corrections halve toward the
/// kink and the attempt runs out of iterations at every Δt (measured: the shipped
/// `laminated_staging.toml` with `coupled_newton = "monolithic"` stopped at 32.51 s, a
/// node at (19.88, 58.03) m whose faces close as its pressure falls; with a window of 3,
/// 5 or 10 it completes its 96 s, docs/convergence.md).
pub(super) const MERIT_WINDOW: usize = 5;

impl Simulation {
    /// The coupled iteration of [`Simulation::attempt`] as one Newton in (u, p).
    ///
    /// It starts from the mechanical equilibrium at the step's first pressures (a full
    /// mechanics solve: the interfaces that broke since the last step release their
    /// forces there) and ends when the forces balance to the mechanics' target, the node
    /// balances to `balance_tolerance` of the step's volume and the pressure change of
    /// the step taken to the iterate is below `tolerance` (or, at round-off, below 1e-9
    /// with the balance within `ROUNDOFF_BALANCE`); out of iterations, at the best point
    /// within the mechanics' target and the step's balance allowance, if any.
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
        // A start the mechanics' own Newton does not bring to equilibrium is taken as it
        // stands, in the mesh's displacements: this iteration balances the forces with
        // the pressures. (Measured: the shipped `laminated_staging.toml` at 92.18 s, after
        // a break, where that solve stopped at 2e-4 of the load after 100 iterations
        // whatever the Δt, and the run stopped.)
        let (mut mechanics_iterations, settled) =
            match self.solver.solve(&self.model, &mut self.state, &loads) {
                Ok(report) => (report.iterations, true),
                Err(MechError::NotConverged { iterations, .. }) => (iterations, false),
                Err(e) => return Err(e.into()),
            };
        // On the condensed path the iteration runs in the slots' space, from the
        // equilibrium's slot form (`solve_near` at the same loads).
        let mut mech = Mechanics::Mesh;
        if settled && !self.sparse_in_use() {
            let near = self
                .solver
                .solve_near(&self.model, &mut self.state, &loads)?;
            mechanics_iterations += near.iterations;
            let implicit = self.solver.implicit_mut().expect("the implicit solver");
            match implicit.slot_iterate(&self.model, &self.state, &loads) {
                Some(it) => mech = Mechanics::Slots(it),
                None => implicit.materialise(&self.model, &mut self.state),
            }
        }
        // From here on only the displacements and pressures change, not the springs'
        // state: their forces at u = 0 are held for the evaluations' targets (released
        // by `attempt`).
        if let Some(implicit) = self.solver.implicit_mut() {
            implicit.hold_rest_forces(&self.model, &self.state);
        }
        self.times.mechanics += clock.elapsed().as_secs_f64();
        let max_iterations = self.settings.max_iterations.min(NEWTON_MAX_ITERATIONS);
        let mut r_u = vec![0.0; self.model.dof_count()];
        let mut accepted: Option<Iterate> = None;
        let mut alpha = 1.0;
        let mut change = f64::INFINITY;
        let mut last: Option<FlowState> = None;
        let mut best: Option<Best> = None;
        // The merits of the last accepted iterates (the line search's reference).
        let mut merits = std::collections::VecDeque::with_capacity(self.settings.merit_window);
        // The watchdog: the accepted iterate of lowest merit, the fraction of its
        // correction last tried from it, and the iteration that last improved on it.
        let mut watch: Option<(Iterate, f64, usize)> = None;
        for it in 1..=max_iterations {
            let (mut force, mut target, mut fs) = self.evaluate(&mut mech, &frame, &p, &mut r_u)?;
            // A trial point (after the first) whose forces are off their target: the
            // mechanics is re-equilibrated at its pressures from there (the correction
            // as the predictor), and the point judged from that.
            let btol = self.settings.balance_tolerance;
            if it > 1 && force > target {
                let origin = &accepted
                    .as_ref()
                    .expect("a trial point has an origin")
                    .origin;
                mechanics_iterations += self.equilibrate(&mut mech, &p, origin, alpha)?;
                (force, target, fs) = self.evaluate(&mut mech, &frame, &p, &mut r_u)?;
            }
            let merit = (force / target).hypot(fs.balance / btol);
            if !merit.is_finite() {
                break;
            }
            if force <= target
                && fs.rnorm <= frame.stall_limit
                && best.as_ref().is_none_or(|b| merit < b.merit)
            {
                best = Some(Best {
                    merit,
                    mechanics: match &mech {
                        Mechanics::Mesh => Origin::Mesh {
                            u: self.state.u.clone(),
                            du: Vec::new(),
                        },
                        Mechanics::Slots(slots) => Origin::Slots {
                            it: slots.clone(),
                            dpsi: Vec::new(),
                        },
                    },
                    p: p.clone(),
                    leaked: fs.leaked.clone(),
                    sink_leaked: fs.sink_leaked.clone(),
                    drawn: fs.drawn,
                });
            }
            if let Some(acc) = accepted.as_ref() {
                let reference = merits.iter().copied().fold(acc.merit, f64::max);
                if merit > (1.0 - 1e-4 * alpha) * reference && alpha > MIN_STEP_FRACTION {
                    alpha *= 0.5;
                    self.place(&mut mech, &acc.origin, alpha);
                    p = along(&acc.p, &acc.dp, alpha, floor);
                    last = Some(fs);
                    continue;
                }
            }
            // The pressure change is the step this iterate took, α of the correction: a
            // backtracked point within both tolerances is a solution whatever the full
            // correction from its origin was (measured on full-size two-well design 1 at
            // 31.17 s: points of merit 0.73 after α = 1/4–1/64 were rejected for the full
            // correction's 3–12e-6 against the tolerance of 1e-6, at every Δt down to the
            // smallest, and the run stopped).
            let taken = alpha * change;
            let balanced = (fs.balance <= self.settings.balance_tolerance
                && taken <= self.settings.tolerance)
                || (taken <= 1e-9 && fs.balance <= ROUNDOFF_BALANCE);
            if force <= target && balanced {
                if let Some(implicit) = self.solver.implicit_mut() {
                    implicit.materialise(&self.model, &mut self.state);
                }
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
            // The watchdog (Chamberlain, Powell, Lemarechal & Pedersen, Math. Prog.
            // Study 16, 1982): the non-monotone search may take the iteration into a
            // cycle, full steps alternating between the two sides of a kink (measured:
            // multicluster's 0.3 Pa s case at 5.80 s, a node at (44.75, 36.39) m going
            // from the lag floor to 34.4 MPa and back on alternate iterations, each
            // accepted against the window's earlier merits, at every Δt). Once
            // `merit_window` points in a row have not improved on the best iterate, the
            // iteration returns to it and backtracks from it (half the fraction last
            // tried from it) with its window emptied: monotone until it improves. With
            // the default window the search is non-monotone for at most five points.
            let window = self.settings.merit_window.max(1);
            if let Some((w, tried, at)) = watch.as_mut() {
                if merit < (1.0 - 1e-4) * w.merit {
                    *at = it;
                } else if it - *at > window && window > 1 {
                    *tried *= 0.5;
                    *at = it;
                    alpha = *tried;
                    p = along(&w.p, &w.dp, alpha, floor);
                    merits.clear();
                    let back = accepted.insert(w.clone());
                    self.place(&mut mech, &back.origin, alpha);
                    last = Some(fs);
                    continue;
                }
            }
            let clock = Instant::now();
            let flow = fs.lubrication(&frame, self.input.viscosity);
            let slopes = (&fs.leak_slope[..], &fs.node_slope[..]);
            let (mut step, mut dp) = match &mech {
                Mechanics::Slots(slots) => {
                    let SlotStep { dpsi, dx, dp } =
                        self.slot_step(&flow, &p, &fs, &frame, slots)?;
                    (Step::Slots { dpsi, dx }, dp)
                }
                Mechanics::Mesh => {
                    let correction = if self.sparse_in_use() {
                        let r = &fs.r;
                        self.bordered_step(&flow, &p, slopes, r, &frame.is_source, Some(&r_u))
                    } else {
                        self.condensed_step(&flow, &p, &fs, &r_u, &frame)
                    };
                    let super::Correction { du, dp } = correction?;
                    (Step::Mesh { du }, dp)
                }
            };
            self.times.compliance += clock.elapsed().as_secs_f64();
            if step.is_empty() || dp.iter().any(|d| !d.is_finite()) {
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
                step.scale(shrink);
            }
            change = dp.iter().map(|d| d.abs()).fold(0.0, f64::max)
                / p.iter().map(|v| v.abs()).fold(0.0, f64::max).max(1.0);
            // No sliding spring is taken past the centre of its stick cone in one
            // correction (as in the mechanics' own Newton).
            let origin = match (step, &mech) {
                (Step::Mesh { du }, _) => {
                    alpha = slip_reversal_fraction(&self.model, &self.state, &du);
                    Origin::Mesh {
                        u: self.state.u.clone(),
                        du,
                    }
                }
                (Step::Slots { dpsi, dx }, Mechanics::Slots(slots)) => {
                    let implicit = self.solver.implicit().expect("the implicit solver");
                    alpha = implicit.slot_slip_fraction(&self.model, &self.state, &dx);
                    Origin::Slots {
                        it: slots.clone(),
                        dpsi,
                    }
                }
                (Step::Slots { .. }, Mechanics::Mesh) => {
                    unreachable!("a slots' step is in their space")
                }
            };
            self.place(&mut mech, &origin, alpha);
            let p0 = std::mem::take(&mut p);
            p = along(&p0, &dp, alpha, floor);
            if merits.len() >= self.settings.merit_window.max(1) {
                merits.pop_front();
            }
            merits.push_back(merit);
            let iterate = Iterate {
                origin,
                p: p0,
                merit,
                dp,
            };
            if watch.as_ref().is_none_or(|(w, _, _)| merit < w.merit) {
                watch = Some((iterate.clone(), alpha, it));
            }
            accepted = Some(iterate);
            last = Some(fs);
        }
        // Out of iterations: the best point within the mechanics' target and the step's
        // balance allowance, if any, is the step's solution. Near a solution where the
        // widths carry the mechanics' round-off (at short steps, 1e-8 of the step's
        // volume) the pressure corrections stall at 1e-6–1e-5 of the pressure, above the
        // tolerance, and a shorter step only repeats that (measured on full-size two-well
        // design 1 at 31.17 s: every attempt down to the smallest Δt ended with the balance
        // at 1.0e-8–2e-6 of its volume and was cut, and the run stopped). The nested
        // iteration accepts such a stall the same way (`STALL_BALANCE`).
        if let Some(b) = best {
            match b.mechanics {
                Origin::Mesh { u, .. } => {
                    self.state.u = u;
                    if let Some(implicit) = self.solver.implicit_mut() {
                        implicit.discard_pending();
                    }
                }
                Origin::Slots { it, .. } => {
                    let mut slots = Mechanics::Slots(it);
                    self.evaluate(&mut slots, &frame, &b.p, &mut r_u)?;
                }
            }
            if let Some(implicit) = self.solver.implicit_mut() {
                implicit.materialise(&self.model, &mut self.state);
            }
            return Ok(super::Attempt {
                p: b.p,
                leaked: b.leaked,
                sink_leaked: b.sink_leaked,
                drawn: b.drawn,
                iterations: max_iterations,
                mechanics_iterations,
            });
        }
        if let Some(implicit) = self.solver.implicit_mut() {
            implicit.materialise(&self.model, &mut self.state);
        }
        let (balance, worst) = last.map_or((f64::INFINITY, None), |fs| (fs.balance, fs.worst));
        Err(CouplingError::NotConverged {
            iterations: max_iterations,
            change,
            balance,
            worst,
        })
    }

    /// The mechanics at `origin` moved by `alpha` of its correction.
    fn place(&mut self, mech: &mut Mechanics, origin: &Origin, alpha: f64) {
        match origin {
            Origin::Mesh { u, du } => self.displace_state(u, du, alpha),
            Origin::Slots { it, dpsi } => *mech = Mechanics::Slots(it.moved(dpsi, alpha)),
        }
    }

    /// Re-equilibrates the mechanics at the pressures `p` from where it stands (`origin`
    /// moved by `alpha` is the point itself: a mesh solve that does not converge leaves
    /// it there); returns the mechanics iterations.
    fn equilibrate(
        &mut self,
        mech: &mut Mechanics,
        p: &[f64],
        origin: &Origin,
        alpha: f64,
    ) -> Result<usize, CouplingError> {
        let loads = self.loads(p);
        let clock = Instant::now();
        let implicit = self.solver.implicit_mut().expect("the implicit solver");
        let taken = match mech {
            Mechanics::Slots(slots) => {
                Ok(implicit.slot_equilibrate(&self.model, &self.state, &loads, slots)?)
            }
            Mechanics::Mesh => {
                let solved = self.solver.solve_near(&self.model, &mut self.state, &loads);
                // The condensed path leaves its solution pending in the slots' space.
                if let Some(implicit) = self.solver.implicit_mut() {
                    implicit.materialise(&self.model, &mut self.state);
                }
                match solved {
                    Ok(report) => Ok(report.iterations),
                    Err(crate::mechanics::MechError::NotConverged { .. }) => {
                        // Judged as it stands (the line search backs off from it).
                        self.place(mech, origin, alpha);
                        Ok(0)
                    }
                    Err(e) => Err(e.into()),
                }
            }
        };
        self.times.mechanics += clock.elapsed().as_secs_f64();
        taken
    }

    /// The monolithic correction in the slots' space ([`SlotIterate`]): the compliance
    /// with F as its extra column ([`exact_step`] takes the width change under F at fixed
    /// pressures as the condensed step's δw(y)).
    fn slot_step(
        &mut self,
        flow: &crate::flow::lubrication::LubricationStep<'_>,
        p: &[f64],
        fs: &FlowState,
        frame: &super::StepFrame,
        slots: &SlotIterate,
    ) -> Result<SlotStep, CouplingError> {
        let loads = self.pressure_loads();
        let probes = self.compliance_probes();
        let implicit = self.solver.implicit_mut().expect("the implicit solver");
        let correction =
            implicit.slot_correction(&self.model, &self.state, &loads, &probes.probes, slots)?;
        let c = self.width_compliance(&correction.compliance, &probes);
        let dp = Self::pressure_correction(flow, p, fs, frame, &c);
        if dp.iter().any(|d| !d.is_finite()) {
            return Ok(SlotStep {
                dpsi: Vec::new(),
                dx: Vec::new(),
                dp,
            });
        }
        let implicit = self.solver.implicit().expect("the implicit solver");
        let (dpsi, dx) = implicit.slot_step(&loads, &correction, &dp);
        Ok(SlotStep { dpsi, dx, dp })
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
        let dp = Self::pressure_correction(flow, p, fs, frame, &c);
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

    /// δp of the monolithic correction ([`exact_step`]) for the width compliance `c`, whose
    /// last column is the width change under the force residual at fixed pressures.
    fn pressure_correction(
        flow: &crate::flow::lubrication::LubricationStep<'_>,
        p: &[f64],
        fs: &FlowState,
        frame: &super::StepFrame,
        c: &faer::Mat<f64>,
    ) -> Vec<f64> {
        let slopes = (&fs.leak_slope[..], &fs.node_slope[..]);
        exact_step(
            flow,
            p,
            &fs.w,
            c,
            slopes,
            &fs.r,
            frame.floor,
            &frame.is_source,
        )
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

    /// The out-of-balance forces of the mechanics under the pressures p (on the mesh:
    /// into `r_u`) with their norm and the norm they must reach, and the flow there.
    fn evaluate(
        &mut self,
        mech: &mut Mechanics,
        frame: &super::StepFrame,
        p: &[f64],
        r_u: &mut [f64],
    ) -> Result<(f64, f64, FlowState), CouplingError> {
        let clock = Instant::now();
        let loads = self.loads(p);
        let (force, target) = match mech {
            Mechanics::Slots(slots) => {
                let implicit = self.solver.implicit_mut().expect("the implicit solver");
                implicit.slot_evaluate(&self.model, &self.state, &loads, slots)?
            }
            Mechanics::Mesh => {
                let tol = self.model.settings.implicit_tolerance;
                let start = SolveStart::new(&self.model, &self.state, &loads, tol);
                let force = residual(&self.model, &self.state, &self.state.u, &start.f_ext, r_u);
                (force, start.target)
            }
        };
        self.times.mechanics += clock.elapsed().as_secs_f64();
        let clock = Instant::now();
        let fs = self.flow_state(frame, p);
        self.times.flow += clock.elapsed().as_secs_f64();
        Ok((force, target, fs))
    }
}

#[cfg(test)]
mod tests {
    use super::{Mechanics, Simulation};
    use crate::mechanics::TangentStrategy;
    use crate::verify::hydraulic::{kgd_simulation, kgd_viscosity_case};

    /// The monolithic correction of `sim` at its pressures raised by 2 % (the
    /// displacements kept), on whichever tangent `sim` solves with, and in the slots'
    /// space with `slots` (condensed only): δp, and the fracture widths after the full
    /// correction, at p + δp.
    fn raised_correction(sim: &mut Simulation, dt: f64, slots: bool) -> (Vec<f64>, Vec<f64>) {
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
        let mut mech = Mechanics::Mesh;
        if slots {
            // The equilibrium's slot form x, taken to the raised pressures with x (so u)
            // kept: ψ = Δβ − x there.
            sim.solver
                .solve_near(&sim.model, &mut sim.state, &loads)
                .unwrap();
            let raised = sim.loads(&p);
            let implicit = sim.solver.implicit_mut().unwrap();
            let it = implicit.slot_iterate(&sim.model, &sim.state, &raised);
            mech = Mechanics::Slots(it.expect("the anchor serves the fracture pressures"));
        }
        let mut r_u = vec![0.0; sim.model.dof_count()];
        let (force, target, fs) = sim.evaluate(&mut mech, &frame, &p, &mut r_u).unwrap();
        assert!(force > 1e3 * target, "out of balance: {force} vs {target}");
        let flow = fs.lubrication(&frame, sim.input.viscosity);
        let slopes = (&fs.leak_slope[..], &fs.node_slope[..]);
        let dp = match &mech {
            Mechanics::Slots(it) => {
                let it = it.clone();
                let step = sim.slot_step(&flow, &p, &fs, &frame, &it).unwrap();
                mech = Mechanics::Slots(it.moved(&step.dpsi, 1.0));
                step.dp
            }
            Mechanics::Mesh => {
                let c = if sim.sparse_in_use() {
                    let r = &fs.r;
                    sim.bordered_step(&flow, &p, slopes, r, &frame.is_source, Some(&r_u))
                } else {
                    sim.condensed_step(&flow, &p, &fs, &r_u, &frame)
                };
                let c = c.unwrap();
                let u0 = sim.state.u.clone();
                sim.displace_state(&u0, &c.du, 1.0);
                c.dp
            }
        };
        let moved: Vec<f64> = p.iter().zip(&dp).map(|(a, b)| a + b).collect();
        let (_, _, after) = sim.evaluate(&mut mech, &frame, &moved, &mut r_u).unwrap();
        (dp, after.w.iter().flatten().copied().collect())
    }

    /// The condensed monolithic correction, in the mesh's displacements (`condensed_step`,
    /// the Schur complement of the displacements) and in the slots' space (`slot_step`),
    /// is the bordered sparse system's (`bordered_step` with the forces as its top
    /// right-hand side) at the same out-of-balance iterate: the M-vertex case at 1 m
    /// elements grown for 12 steps on the nested Newton (whose accepted steps end at
    /// mechanical equilibria, which the iterate is built from), its state restored into a
    /// simulation on the sparse tangent, and in each every node's pressure raised by 2 %
    /// at the displacements of the equilibrium, which puts both the forces and the node
    /// balances out of balance. All
    /// three solve one linear system (two dense Schur complements and one sparse LU), so
    /// they agree to the round-off of those solves: δp, and the fracture widths after the
    /// full correction, within 1e-6 of their largest entries (measured: δp 6e-14 and
    /// 1.3e-13, widths 4e-15 and 5e-15). The network then has 5 nodes, 2 of them tips that
    /// the corrections take to the pore-pressure floor (the lag active set).
    #[test]
    fn the_condensed_monolithic_correction_equals_the_bordered_one() {
        let case = crate::verify::hydraulic::KgdCase {
            coupled_newton: crate::coupling::CoupledNewton::Nested,
            ..kgd_viscosity_case(1.0)
        };
        let mut sim = kgd_simulation(&case).unwrap();
        let mut dt = 0.05;
        for _ in 0..12 {
            dt = sim.advance(dt).unwrap().next_dt;
        }
        let saved = || sim.save_state();
        let sources = sim.input.sources.clone();
        let fresh = |tangent| {
            let mut c = case;
            c.tangent = tangent;
            let mut other = kgd_simulation(&c).unwrap();
            other.restore(saved(), sources.clone()).unwrap();
            other
        };
        let mut slots = fresh(TangentStrategy::Condensed);
        let mut sparse = fresh(TangentStrategy::Sparse);
        let (dp_s, w_s) = raised_correction(&mut sparse, dt, false);
        let (dp_c, w_c) = raised_correction(&mut sim, dt, false);
        let (dp_q, w_q) = raised_correction(&mut slots, dt, true);
        assert!(sparse.sparse_in_use() && !sim.sparse_in_use());
        let gap = |a: &[f64], b: &[f64]| {
            let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            a.iter()
                .zip(b)
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
                / scale
        };
        for (name, dp, w) in [("mesh", &dp_c, &w_c), ("slots", &dp_q, &w_q)] {
            let (gp, gw) = (gap(dp, &dp_s), gap(w, &w_s));
            assert!(
                gp <= 1e-6,
                "{name}: δp differs by {gp:e} of its largest entry"
            );
            assert!(
                gw <= 1e-6,
                "{name}: widths differ by {gw:e} of their largest"
            );
        }
    }
}
