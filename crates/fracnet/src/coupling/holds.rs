//! The nested Newton's regime holds: broken springs whose regime cycles between its
//! iterates are held in one (`[solver] regime_holds`).

use super::{Retry, Simulation};
use crate::mechanics::{contact_band, in_friction_corner, natural_friction, Friction};
use std::collections::BTreeMap;

/// What [`Simulation::hold_cycling_friction`] saw of one broken spring over the coupled
/// iterations of an attempt: its last regime and how often it flipped.
#[derive(Debug, Clone, Copy)]
pub(super) struct Cycling {
    closed: bool,
    /// Open ↔ closed flips.
    contact_flips: usize,
    /// Whether it slid when last closed, and its stick ↔ slip flips (closed iterations
    /// only).
    friction: Option<(bool, usize)>,
    /// Iterations it was seen sliding in the friction corner within the contact band.
    corner: usize,
}

/// Stick/slip changes of one spring within a step's coupled iteration after which its
/// regime is held (`Simulation::hold_cycling_friction`).
const FLIPS_TO_HOLD: usize = 2;

/// Iterations of a step's coupled iteration in which a spring sliding within the contact
/// band is seen in the rounded corner of its friction law before it is held sliding
/// (`Simulation::hold_cycling_friction`): as for stick ↔ slip flips, once is chance.
const CORNER_ITERATIONS_TO_HOLD: usize = 2;

/// Open ↔ closed flips after which a broken spring counts as cycling between open and in
/// contact; an attempt that fails with one is repeated at the same Δt holding such springs
/// open (`Simulation::hold_cycling_friction`). Measured with the hold in every attempt:
/// at 2 the 0.03 Pa·s case of the section 4.3 study stopped at 14.3 s (springs flipping in
/// the first, trust-region-capped iterations were held open) and completes at 3; but
/// holding open in every attempt also stopped a case that completes without it (section
/// 6.4's 9-cluster sequential, at 34.7 s), hence the hold only in a repeated attempt.
const CONTACT_FLIPS_TO_HOLD: usize = 3;

impl Simulation {
    /// Holds the regime of broken springs that cycle from one coupled iteration to the
    /// next (`FLIPS_TO_HOLD`, `CONTACT_FLIPS_TO_HOLD` flips), so that the pressure Newton
    /// sees a law smooth in the step's unknowns; the converged state is then checked
    /// against each spring's own law (`iterate`).
    ///
    /// - Stick ↔ slip: held in the regime it is in (measured on the built-in Table 3 case
    ///   at t = 0.144 s: three springs at a fracture junction went slip → stick → slip on
    ///   alternate iterations, the balance stalled at 0.3 of the step's volume down to
    ///   Δt = 1e-6 s and the run stopped).
    /// - Open ↔ closed, in an attempt repeated after one that failed with such a spring
    ///   (`advance`): held open. At the onset of contact the tangent of the open side
    ///   has no contact stiffness, so each full Newton step from there overshoots into
    ///   contact and the line search backs off to the open side again (measured on
    ///   section 6.4's "sequential, 6 clusters" at 32.64 s: a tip spring of the shut-in
    ///   first stage went g = +4e-7 → −8e-8 → +1.6e-7 m, the balance stalled at 1.3e-3 of
    ///   the step's volume down to the smallest Δt and the run stopped). A held-open
    ///   spring that ends overlapping its partner is then iterated with its contact law
    ///   from the overlap, where the contact tangent is right. One that overlaps by more
    ///   than the contact band (`contact_band`) is let go of the open hold at once: there
    ///   the contact carries load, and a spring without it lets the faces pass through
    ///   each other (measured: the driver's two-well test run then stalled at its first
    ///   step). If it was sticking at the start of the step it is held sticking, the
    ///   regime a small enough step keeps (measured on section 6.4's "Texas two-step, 9
    ///   clusters" at 43.22 s: a tip spring of C1 sticking 2e-6 m into contact opened, was
    ///   held open, overlapped by 1.7e-6 m and was let go; with its contact law it then
    ///   went stick → slip → stick 3–4e-7 m into contact, its shear elongation jumping
    ///   between 5e-8 and 1.2e-5 m, the balance at 3e-2–0.3 of the step down to
    ///   Δt = 1.7e-6 s, and the run stopped). One that was sliding is let go to its law:
    ///   held sliding with the sign of the step's start, section 4.4's 0.85 simultaneous
    ///   case at 2 m stopped at 24.30 s (the balance at 1e2 of the step at the smallest Δt;
    ///   it completes with the sliding ones let go).
    /// - Stick ↔ slip within the contact band (barely in contact, where the friction
    ///   limit μ k_n g² / 2δ is nearly zero and the slip direction turns on elongations
    ///   of 1e-8 m): treated as open ↔ closed, held open in the repeated attempt
    ///   (measured on section 6.4's "Texas two-step, 6 clusters" at 37.35 s: a spring of
    ///   the shut-in first stage near C1, 9e-8 m into contact, went stick → slip → stick,
    ///   was held sliding one way and converged, then disagreed with its own law (sliding
    ///   the other way); held that way the balance went to 3e-2 of the step, down to
    ///   Δt = 1.8e-6 s, and the run stopped).
    /// - Sliding in the rounded corner of the friction law within the contact band
    ///   ([`in_friction_corner`]), in `CORNER_ITERATIONS_TO_HOLD` iterations, in an
    ///   attempt repeated after one that failed with such a spring (`advance`): held
    ///   sliding. It does not cycle, but there the limit is nearly zero and the shear
    ///   tangent falls from k_s to 0 over shear elongations of 1e-9 m, so the
    ///   compliance the pressure Newton is built on is wrong by more than the change it
    ///   predicts (measured on section 6.4's two-well design 1 at full size, 5.22 s: a
    ///   spring of A2's fracture 7.5e-7 m into contact, whose shear tangent went from
    ///   0.024 to 0.003 k_n between iterations; the fracture widths changed by 4–16
    ///   times the compliance's prediction, the balance stalled at 4.6e-6 of the
    ///   step down to the smallest Δt, and the run stopped. Held sliding, the same
    ///   attempt then converged quadratically, Σ|R| 4.7e-10 → 3.6e-13 m²). The held
    ///   law carries the full limit L, where the corner's carries (1 − δ) L to L: at
    ///   most δ = `friction_smoothing` of a limit that is itself nearly zero. Only in a
    ///   repeated attempt: held in every attempt, springs of the driver's two-well test
    ///   2e-7 m into contact were held sliding one way and found sliding the other at
    ///   convergence, and the run failed at 5 ms down to the smallest Δt (balance 52
    ///   times the step's volume).
    ///
    /// A spring not held that went open <-> in contact since the iterate it was last
    /// seen at sets `flipped_now` and `flip_seen` (the relinearising retry, `advance`).
    pub(super) fn hold_cycling_friction(
        &mut self,
        seen: &mut BTreeMap<usize, Cycling>,
        released: &mut std::collections::BTreeSet<usize>,
    ) {
        let deep: Vec<usize> = self
            .state
            .held_friction
            .iter()
            .filter(|&(&s, &held)| {
                held == Friction::Open
                    && self.gap(s).0 < -contact_band(&self.model, &self.model.springs[s])
            })
            .map(|(&s, _)| s)
            .collect();
        for s in deep {
            if self.start_sticking.contains(&s) {
                self.state.held_friction.insert(s, Friction::Stick);
            } else {
                self.state.held_friction.remove(&s);
            }
            released.insert(s);
        }
        for s in 0..self.model.springs.len() {
            if !self.state.springs[s].broken || self.state.held_friction.contains_key(&s) {
                continue;
            }
            let (g, sh) = self.gap(s);
            let now = natural_friction(&self.model, &self.state, s, g, sh);
            let entry = seen.entry(s).or_insert(Cycling {
                closed: now.is_some(),
                contact_flips: 0,
                friction: None,
                corner: 0,
            });
            if entry.closed != now.is_some() {
                entry.closed = now.is_some();
                entry.contact_flips += 1;
                self.flipped_now = true;
                self.flip_seen = true;
            }
            if entry.contact_flips >= CONTACT_FLIPS_TO_HOLD {
                self.contact_cycled = true;
                if self.retry == Retry::HoldOpen && !released.contains(&s) {
                    self.state.held_friction.insert(s, Friction::Open);
                    continue;
                }
            }
            let Some(now) = now else {
                continue;
            };
            let sliding = matches!(now, Friction::Slip(_));
            if sliding
                && !released.contains(&s)
                && g > -contact_band(&self.model, &self.model.springs[s])
                && in_friction_corner(&self.model, &self.state, s, g, sh)
            {
                entry.corner += 1;
                if entry.corner >= CORNER_ITERATIONS_TO_HOLD {
                    self.corner_seen = true;
                    if self.retry == Retry::HoldCorner {
                        self.state.held_friction.insert(s, now);
                        continue;
                    }
                }
            }
            let friction = entry.friction.get_or_insert((sliding, 0));
            if friction.0 != sliding {
                *friction = (sliding, friction.1 + 1);
            }
            if friction.1 >= FLIPS_TO_HOLD && !released.contains(&s) {
                if g > -contact_band(&self.model, &self.model.springs[s]) {
                    self.contact_cycled = true;
                    if self.retry == Retry::HoldOpen {
                        self.state.held_friction.insert(s, Friction::Open);
                        continue;
                    }
                }
                self.state.held_friction.insert(s, now);
            }
        }
    }
}
