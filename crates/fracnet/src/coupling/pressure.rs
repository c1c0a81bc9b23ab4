//! The pressure systems of the coupled Newton: the nested iteration's correction on the
//! condensed path ([`newton_step`], with its row changes), the monolithic iteration's
//! ([`exact_step`], the whole Jacobian), the Jacobian both assemble ([`flow_jacobian`])
//! and the lag active set on p ≥ p_pore they share.

use crate::flow::lubrication::LubricationStep;
use crate::flow::network::FlowNetwork;

/// The Newton correction δp solving J δp = −R with J = Δt K(w) + (∂R/∂w) C + ∂R/∂p|_leak.
///
/// Leak-off: element e leaks V_e(p̄_e) with p̄_e the mean of its nodes' pressures, half
/// to each node, so ∂R_a/∂p_b = ¼ dV_e/dp̄ for a, b its nodes (`leak_slope.0`); a node's
/// own sinks add their slope to its diagonal (`leak_slope.1`, per node, may be empty).
///
/// ∂R/∂w of element end (e, j): the storage h_e/2 on its own node, and the change of
/// the conductance c_e = w̄³/(12 μ h_e) (`element_cube`), times Δt (p_P − p_Q) on both
/// nodes. Rows are scaled to unit largest entry before the dense
/// LU: nodes of closed elements have rows many orders smaller than open ones.
///
/// Returns the correction and whether a node was a pocket (see the lag rows below);
/// `drain` takes pockets toward the floor.
pub(super) fn newton_step(
    flow: &LubricationStep<'_>,
    p: &[f64],
    w: &[[f64; 2]],
    c: &faer::Mat<f64>,
    leak_slope: (&[f64], &[f64]),
    r: &[f64],
    floor: f64,
    is_source: &[bool],
    drain: bool,
) -> (Vec<f64>, bool) {
    let net = flow.network;
    let n = net.node_count();
    let cols = c.ncols();
    let (mut jac, opening) = flow_jacobian(flow, p, w, c, leak_slope);
    // Lag nodes held at the floor with fluid to spare (R < 0) whose own pressure closes
    // their shut elements more than it drives fluid out: the compliance makes the row's
    // diagonal non-positive, the free correction takes the node below the floor, it is
    // held there with dp = 0 and the surplus is never passed on (measured: section 4.4's
    // 0.85 simultaneous case, a junction of three shut elements, every step from 27.94 s
    // stalled until the run's balance guard stopped it at 28.05 s). Their rows drop the
    // storage terms, keeping conduction and leak-off, whose diagonal is positive. Only the
    // direction changes: the step still converges on the full residual, so the solution
    // is that of the same equations.
    //
    // A pocket: a node above the floor short of fluid (R > 0) whose storage falls as its
    // pressure rises (non-positive diagonal: at a kink of the fracture, pressure on a
    // sliding contact end closes the open end beside it). Newton raises its pressure,
    // which only lowers the shortfall until the contact end opens; with both of its
    // elements pinched the flow cannot make it up, so at a small Δt no pressure above
    // the floor balances it (measured: full-size two-well design 6, node (24.20,
    // 103.88) m at 6.43 s, Σ|R| stalled at 4e-8 m² at every Δt down to 1.3e-6 s). The
    // one balance left is at the floor, where the drained lag draws in pore fluid. With
    // `drain` such rows drop their storage terms as the lag rows do, and the correction
    // lowers the node toward the floor; the second value tells whether a pocket was seen
    // (`Simulation::advance` tries `drain` only as its last resort).
    let pocket = |i: usize| !is_source[i] && p[i] > floor && r[i] > 0.0 && jac[(i, i)] <= 0.0;
    let pockets = (0..n).any(pocket);
    let lag_rows: Vec<usize> = (0..n)
        .filter(|&i| {
            (!is_source[i] && p[i] <= floor && r[i] < 0.0 && jac[(i, i)] <= 0.0)
                || (drain && pocket(i))
        })
        .collect();
    drop_storage(&mut jac, net, c, &lag_rows);
    // Full Newton, except in rows where opening a shut element toward a much higher
    // pressure draws in more than the node stores: there R_i falls as p_i rises (the
    // diagonal is negative) and the full row sends p_i down to the floor, where the
    // correction stalls with the surplus unabsorbed (measured: Table 3 at 0.85 m, seed 42,
    // 18.51 s, cut to the minimum step). Those rows keep the frozen conductances, whose
    // diagonal is positive.
    for i in 0..n {
        if jac[(i, i)] + opening[(i, i)] > 0.0 {
            for col in 0..cols {
                jac[(i, col)] += opening[(i, col)];
            }
        }
    }
    // Lag nodes (primal–dual active set on p ≥ floor): a node whose Newton-predicted
    // pressure p − R/J_ii is below the floor is held there: its row becomes
    // dp_i = floor − p_i. A free node that the correction would take below the floor is
    // then held too and the correction solved again, so that the clamp p ≥ floor does not
    // cut the correction afterwards (a clamped correction is not a descent direction).
    let mut held: Vec<bool> = (0..n)
        .map(|i| {
            let d = jac[(i, i)];
            !is_source[i] && d > 0.0 && r[i] > d * (p[i] - floor)
        })
        .collect();
    let mut dp = vec![0.0; n];
    for _ in 0..=n.min(MAX_LAG_ROUNDS) {
        dp = solve_held(&jac, r, p, floor, &held);
        if !hold_below_floor(&mut held, p, &dp, floor, is_source) {
            break;
        }
    }
    (dp, pockets)
}

/// The monolithic Newton's pressure correction on the condensed tangent (see
/// `coupling/monolithic.rs`): J δp = −(R + (∂R/∂w) δw_u) with the whole Jacobian, the
/// conductances' dependence on the openings in every row, and `c`'s extra column the
/// width change δw_u at fixed pressures. Its lag active set is the bordered sparse
/// system's (`Simulation::bordered_step`): a node at the floor short of fluid is held
/// there, and a free node the correction takes below the floor is held in a next round.
/// None of the row changes of [`newton_step`]: they change the direction of a pressure
/// Newton around mechanical equilibria, and the monolithic iteration, which takes the
/// displacements with the pressures, is judged by a merit of both residuals.
#[allow(clippy::too_many_arguments)]
pub(super) fn exact_step(
    flow: &LubricationStep<'_>,
    p: &[f64],
    w: &[[f64; 2]],
    c: &faer::Mat<f64>,
    leak_slope: (&[f64], &[f64]),
    r: &[f64],
    floor: f64,
    is_source: &[bool],
) -> Vec<f64> {
    let net = flow.network;
    let n = net.node_count();
    let (mut jac, opening) = flow_jacobian(flow, p, w, c, leak_slope);
    // A node with fluid to spare (R < 0) whose whole row has a non-positive diagonal:
    // raising its pressure draws in more than it stores (it opens a shut element toward a
    // much higher pressure, or closes its own ends). The whole row lowers it, and at the
    // floor it is held there with dp = 0 and the surplus is never passed on; the attempt
    // then runs out of iterations with corrections of 1e-14 of the pressure (measured:
    // the shipped `texas_two_step.toml` on the monolithic Newton at 4.25 s, a node at
    // (45.01, 45.54) m with a surplus of 3.5e-5 m² beside nodes 18.9 MPa above it,
    // diagonal −1.3e-12 m²/Pa). Its row keeps conduction at frozen conductances and
    // leak-off, whose diagonal is positive, so that the correction raises it, as the
    // nested iteration's rows do ([`newton_step`]). The rule holds off the floor too:
    // applied at the floor only, a node raised off it took the whole row again and went
    // back, and the iteration cycled between the two points (full-size two-well design 1
    // at 31.62 s, node (63.75, 306.56) m, which stopped the run). Only the direction
    // changes: the iterate is judged on the whole residual.
    let lag_rows: Vec<usize> = (0..n)
        .filter(|&i| !is_source[i] && r[i] < 0.0 && jac[(i, i)] + opening[(i, i)] <= 0.0)
        .collect();
    drop_storage(&mut jac, net, c, &lag_rows);
    for i in (0..n).filter(|i| !lag_rows.contains(i)) {
        for col in 0..c.ncols() {
            jac[(i, col)] += opening[(i, col)];
        }
    }
    let shifted: Vec<f64> = if c.ncols() > n {
        (0..n).map(|i| r[i] + jac[(i, n)]).collect()
    } else {
        r.to_vec()
    };
    let mut held: Vec<bool> = (0..n)
        .map(|i| !is_source[i] && p[i] <= floor && r[i] > 0.0)
        .collect();
    let mut dp = vec![f64::NAN; n];
    for _ in 0..=n.min(MAX_LAG_ROUNDS) {
        dp = solve_held(&jac, &shifted, p, floor, &held);
        if !hold_below_floor(&mut held, p, &dp, floor, is_source) {
            break;
        }
    }
    dp
}

/// The pressure Newton's Jacobian at frozen conductances, n × `c.ncols()` (conduction,
/// storage through the compliance `c`, leak-off), and the conductances' own dependence on
/// the openings (see [`newton_step`]).
fn flow_jacobian(
    flow: &LubricationStep<'_>,
    p: &[f64],
    w: &[[f64; 2]],
    c: &faer::Mat<f64>,
    leak_slope: (&[f64], &[f64]),
) -> (faer::Mat<f64>, faer::Mat<f64>) {
    let net = flow.network;
    let n = net.node_count();
    let mu = flow.viscosity;
    let dt = flow.dt;
    // The Jacobian at frozen conductances (conduction, storage through the compliance,
    // leak-off), and the conductances' own dependence on the openings.
    let cols = c.ncols();
    let mut jac = faer::Mat::<f64>::zeros(n, cols);
    let mut opening = faer::Mat::<f64>::zeros(n, cols);
    for (e, el) in net.elements.iter().enumerate() {
        let [i, j] = el.nodes.map(|x| x as usize);
        let h = el.length;
        let (w3, dw3a, dw3b) = crate::flow::lubrication::element_cube(w[e][0], w[e][1]);
        let cond = dt * w3 / (12.0 * mu * h);
        jac[(i, i)] += cond;
        jac[(j, j)] += cond;
        jac[(i, j)] -= cond;
        jac[(j, i)] -= cond;
        let dl = 0.25 * leak_slope.0[e];
        for a in [i, j] {
            for b in [i, j] {
                jac[(a, b)] += dl;
            }
        }
        let dpij = p[i] - p[j];
        for end in 0..2 {
            let row_own = el.nodes[end] as usize;
            let dcond = dt * [dw3a, dw3b][end] / (12.0 * mu * h) * dpij;
            let s = 2 * e + end;
            for col in 0..cols {
                let cs = c[(s, col)];
                if cs == 0.0 {
                    continue;
                }
                jac[(row_own, col)] += 0.5 * h * cs;
                opening[(i, col)] += dcond * cs;
                opening[(j, col)] -= dcond * cs;
            }
        }
    }
    for (i, d) in leak_slope.1.iter().enumerate() {
        jac[(i, i)] += d;
    }
    (jac, opening)
}

/// Takes the storage terms ([`storage_rows`]) out of the Newton rows `rows` of `jac`.
fn drop_storage(jac: &mut faer::Mat<f64>, net: &FlowNetwork, c: &faer::Mat<f64>, rows: &[usize]) {
    for (i, row) in rows.iter().zip(storage_rows(net, c, rows)) {
        for (col, v) in row.into_iter().enumerate() {
            jac[(*i, col)] -= v;
        }
    }
}

/// The storage terms 0.5 h_e C(s, ·) of the Newton rows `rows` (the Jacobian's
/// dependence of each row's stored volume on the nodal pressures through the
/// compliance `c`), summed in element order as in [`newton_step`].
fn storage_rows(net: &FlowNetwork, c: &faer::Mat<f64>, rows: &[usize]) -> Vec<Vec<f64>> {
    let mut out = vec![vec![0.0; c.ncols()]; rows.len()];
    if rows.is_empty() {
        return out;
    }
    for (e, el) in net.elements.iter().enumerate() {
        for end in 0..2 {
            let Some(k) = rows.iter().position(|&i| i == el.nodes[end] as usize) else {
                continue;
            };
            let s = 2 * e + end;
            for (col, v) in out[k].iter_mut().enumerate() {
                let cs = c[(s, col)];
                if cs != 0.0 {
                    *v += 0.5 * el.length * cs;
                }
            }
        }
    }
    out
}

/// One round of the lag active set: holds the free nodes (not sources) that the
/// correction `dp` takes below the floor; whether it held any.
pub(super) fn hold_below_floor(
    held: &mut [bool],
    p: &[f64],
    dp: &[f64],
    floor: f64,
    is_source: &[bool],
) -> bool {
    let below: Vec<usize> = (0..p.len())
        .filter(|&i| !held[i] && !is_source[i] && p[i] + dp[i] < floor)
        .collect();
    for &i in &below {
        held[i] = true;
    }
    !below.is_empty()
}

/// Rounds of the lag active set in one Newton correction.
pub(super) const MAX_LAG_ROUNDS: usize = 8;

/// The Newton correction with the rows of `held` nodes replaced by dp_i = floor − p_i,
/// rows scaled to unit largest entry before the dense LU (of `jac`'s first n columns).
fn solve_held(jac: &faer::Mat<f64>, r: &[f64], p: &[f64], floor: f64, held: &[bool]) -> Vec<f64> {
    let n = r.len();
    let mut jac = jac.as_ref().subcols(0, n).to_owned();
    for i in (0..n).filter(|&i| held[i]) {
        for col in 0..n {
            jac[(i, col)] = if col == i { 1.0 } else { 0.0 };
        }
    }
    let mut rhs = faer::Mat::<f64>::zeros(n, 1);
    for row in 0..n {
        let scale = (0..n).map(|col| jac[(row, col)].abs()).fold(0.0, f64::max);
        let scale = if scale > 0.0 { 1.0 / scale } else { 1.0 };
        for col in 0..n {
            jac[(row, col)] *= scale;
        }
        rhs[(row, 0)] = if held[row] {
            floor - p[row]
        } else {
            -r[row] * scale
        };
    }
    let x = crate::mechanics::implicit::dense_lu_solve(jac, rhs.as_ref());
    (0..n).map(|i| x[(i, 0)]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::network::FlowElement;

    /// The Newton correction never takes a non-source node below the pore-pressure floor
    /// (the lag active set is made consistent before the correction is returned, so the
    /// clamp p ≥ floor never cuts it). Checked on 200 seeded chains with coupled compliances, of which some must end with a
    /// node held at the floor. With the active set taken from the diagonal prediction only
    /// (`MAX_LAG_ROUNDS` = 0, the previous rule) this test fails.
    #[test]
    fn newton_corrections_respect_the_lag_floor_without_clamping() {
        let mut seed = 12345u64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let floor = 20e6;
        let mut at_floor = 0;
        for _ in 0..200 {
            let n = 5;
            let mut net = FlowNetwork::default();
            for i in 0..n {
                net.vertices.push(i as u32);
                net.node_of_vertex.insert(i as u32, i as u32);
            }
            for i in 0..n - 1 {
                net.elements.push(FlowElement {
                    interface: i as u32,
                    nodes: [i as u32, i as u32 + 1],
                    length: 1.0,
                });
            }
            let w: Vec<[f64; 2]> = (0..n - 1)
                .map(|_| [1e-4 * (0.5 + next()), 1e-4 * (0.5 + next())])
                .collect();
            // Old widths larger at some nodes: they must lose fluid, their pressure drop.
            let w_old: Vec<[f64; 2]> = w
                .iter()
                .map(|e| e.map(|x| x * (0.9 + 0.4 * next())))
                .collect();
            let p: Vec<f64> = (0..n).map(|_| floor + 2e6 * next()).collect();
            // A compliance with neighbours coupled: each end responds to its own node and,
            // more weakly, to the other end's.
            let mut c = faer::Mat::<f64>::zeros(2 * (n - 1), n);
            for (e, el) in net.elements.iter().enumerate() {
                for j in 0..2 {
                    let own = el.nodes[j] as usize;
                    let other = el.nodes[1 - j] as usize;
                    c[(2 * e + j, own)] = 1e-11 * (0.5 + next());
                    c[(2 * e + j, other)] = 0.8e-11 * next();
                }
            }
            let leaked = vec![0.0; n - 1];
            let sources = [(0u32, 1e-4)];
            let flow = LubricationStep {
                network: &net,
                viscosity: 0.01,
                dt: 0.1,
                width: &w,
                width_old: &w_old,
                leaked: &leaked,
                node_leaked: &[],
                sources: &sources,
            };
            let r = flow.residual(&p);
            let is_source: Vec<bool> = (0..n).map(|i| i == 0).collect();
            let dp = plain_step(&flow, &p, &w, &c, &r, floor, &is_source);
            for i in 1..n {
                assert!(
                    p[i] + dp[i] >= floor - 1e-6,
                    "node {i} taken to {:.6e} below the floor {floor:e}",
                    p[i] + dp[i]
                );
            }
            // Cases where the floor is active (a node held there).
            if (1..n).any(|i| (p[i] + dp[i] - floor).abs() < 1e-6) {
                at_floor += 1;
            }
        }
        assert!(
            at_floor > 0,
            "no case reached the floor: the test checks nothing"
        );
    }

    /// The Newton correction with no pocket drained, the leak-off slopes those of
    /// `flow`'s leaked volumes (none of the tests leaks).
    fn plain_step(
        flow: &LubricationStep<'_>,
        p: &[f64],
        w: &[[f64; 2]],
        c: &faer::Mat<f64>,
        r: &[f64],
        floor: f64,
        is_source: &[bool],
    ) -> Vec<f64> {
        newton_step(
            flow,
            p,
            w,
            c,
            (flow.leaked, &[]),
            r,
            floor,
            is_source,
            false,
        )
        .0
    }

    /// Three nodes in a row joined by two elements 0.78 m long.
    fn chain_of_three() -> FlowNetwork {
        let mut net = FlowNetwork::default();
        for i in 0..3u32 {
            net.vertices.push(i);
            net.node_of_vertex.insert(i, i);
        }
        for i in 0..2u32 {
            net.elements.push(FlowElement {
                interface: i,
                nodes: [i, i + 1],
                length: 0.78,
            });
        }
        net
    }

    /// A step of Δt `dt` of a 0.003 Pa·s fluid with no leak-off to the pore space.
    fn shut_in_step<'a>(
        net: &'a FlowNetwork,
        w: &'a [[f64; 2]],
        w_old: &'a [[f64; 2]],
        leaked: &'a [f64],
        sources: &'a [(u32, f64)],
        dt: f64,
    ) -> LubricationStep<'a> {
        LubricationStep {
            network: net,
            viscosity: 0.003,
            dt,
            width: w,
            width_old: w_old,
            leaked,
            node_leaked: &[],
            sources,
        }
    }

    /// A shut tip element beside a pressurised one: opening it raises its conductance so
    /// much that the tip node's residual falls as its pressure rises (negative diagonal of
    /// the full Jacobian). The correction must still raise the tip node off the floor to
    /// absorb the surplus it receives; with the full row it went down, was held at the
    /// floor and the iteration stalled (the Table 3 case at 0.85 m, seed 42, at 18.51 s).
    #[test]
    fn a_surplus_at_a_shut_tip_raises_its_pressure() {
        let floor = 28e6;
        let net = chain_of_three();
        let w = vec![[5e-4, 1e-4], [1e-4, 1.67e-5]];
        let w_old = vec![[5e-4, 1e-4], [1.63e-5, 1.637e-5]];
        let p = vec![45e6, 44.7e6, floor];
        // Each end opens with its own node's pressure.
        let mut c = faer::Mat::<f64>::zeros(4, 3);
        for (e, el) in net.elements.iter().enumerate() {
            for j in 0..2 {
                c[(2 * e + j, el.nodes[j] as usize)] = 4e-12;
            }
        }
        let leaked = vec![0.0; 2];
        let sources = [(0u32, 1e-3)];
        let flow = shut_in_step(&net, &w, &w_old, &leaked, &sources, 0.1625);
        let r = flow.residual(&p);
        assert!(r[2] < 0.0, "the tip must receive a surplus: r = {:e}", r[2]);
        let is_source = [true, false, false];
        let dp = plain_step(&flow, &p, &w, &c, &r, floor, &is_source);
        assert!(dp[2] > 0.0, "tip correction {:e} Pa", dp[2]);
    }

    /// A pocket, as at (24.20, 103.88) m of full-size two-well design 6 at 6.43 s (the
    /// figures below are that node's): node 1 sits at a kink between a sliding contact
    /// end (element 0's end at it, shut at the flow floor) and an open end (element 1's)
    /// that its own pressure closes, c = −4.4e-12 m/Pa; the open end widened since the
    /// last step, so the node is short of fluid (R > 0), and at Δt = 1.3e-6 s the flow
    /// through the shut ends cannot make it up. Newton raises the node (its diagonal is
    /// negative) toward the pressure where the contact end opens; with `drain` the
    /// correction takes it down to the floor instead, where pore fluid fills the lag.
    #[test]
    fn a_pocket_short_of_fluid_is_taken_to_the_floor_only_when_drained() {
        let floor = 25e6;
        let net = chain_of_three();
        let w = vec![[1.2814e-4, 1.6910e-5], [8.0676e-5, 1.6532e-5]];
        let mut w_old = vec![[1.2831e-4, 1.6936e-5], [8.0589e-5, 1.6532e-5]];
        let p = vec![36.98e6, 35.82e6, 32.60e6];
        let mut c = faer::Mat::<f64>::zeros(4, 3);
        for (row, col, v) in [
            (0, 0, 6.2e-11),
            (0, 1, 1.5e-11),
            (1, 0, 8.7e-13),
            (1, 1, 1.1e-12),
            (2, 1, -4.4e-12),
            (2, 2, 4.7e-13),
            (3, 2, 2.2e-14),
        ] {
            c[(row, col)] = v;
        }
        let leaked = vec![0.0; 2];
        let is_source = [false; 3];
        // Node 1's residual and the correction without and with `drain`.
        let corrections = |w_old: &[[f64; 2]]| {
            let flow = shut_in_step(&net, &w, w_old, &leaked, &[], 1.256e-6);
            let r = flow.residual(&p);
            let step = |drain| {
                newton_step(
                    &flow,
                    &p,
                    &w,
                    &c,
                    (&leaked, &[]),
                    &r,
                    floor,
                    &is_source,
                    drain,
                )
            };
            (r[1], step(false), step(true))
        };
        let (r, newton, drained) = corrections(&w_old);
        assert!(r > 0.0, "node 1 must be short of fluid: r = {r:e}");
        assert!(newton.1 && drained.1, "node 1 is a pocket");
        assert!(
            newton.0[1] > 0.0,
            "Newton's correction {:e} Pa",
            newton.0[1]
        );
        assert_eq!(p[1] + drained.0[1], floor, "drained: {:e} Pa", drained.0[1]);
        // With fluid to spare at node 1 it is no pocket: the same correction either way.
        w_old[1][0] = 8.07e-5;
        let (r, newton, drained) = corrections(&w_old);
        assert!(r < 0.0, "node 1 must have fluid to spare: r = {r:e}");
        assert!(!newton.1 && !drained.1);
        assert_eq!(newton.0, drained.0);
    }

    /// A junction node held at the lag floor with fluid to spare (R < 0), fed by a
    /// neighbour 2.6 MPa above it, where raising its own pressure closes its shut
    /// elements more than it drives fluid out: the compliance makes its row's diagonal
    /// negative. With the full row the free correction goes below the floor, the node is
    /// held and dp = 0, so the surplus is never absorbed (measured: section 4.4's 0.85
    /// simultaneous case, node 135 at 27.94 s, every step stalled). The correction must
    /// raise the node to pass the surplus on.
    #[test]
    fn a_surplus_at_a_lag_node_whose_diagonal_is_negative_raises_its_pressure() {
        let floor = 28e6;
        let net = chain_of_three();
        let w = vec![[3e-4, 3e-5], [2e-5, 2e-5]];
        let w_old = w.clone();
        let p = vec![floor + 2.6e6, floor, floor];
        // The far ends open with their own node's pressure; both ends at the junction
        // (node 1) close with it.
        let mut c = faer::Mat::<f64>::zeros(4, 3);
        c[(0, 0)] = 4e-12;
        c[(1, 1)] = -1e-12;
        c[(2, 1)] = -1e-12;
        c[(3, 2)] = 4e-12;
        let leaked = vec![0.0; 2];
        let sources = [(0u32, 1e-3)];
        let flow = shut_in_step(&net, &w, &w_old, &leaked, &sources, 1e-3);
        let r = flow.residual(&p);
        assert!(
            r[1] < 0.0,
            "the junction must receive a surplus: r = {:e}",
            r[1]
        );
        // The conduction out of node 1 is far below its negative storage term
        // 0.5 h (c_11 + c_21) = -7.8e-13 m/Pa: the full row's diagonal is negative.
        let conduction: f64 = w
            .iter()
            .map(|e| flow.dt * crate::flow::lubrication::element_cube(e[0], e[1]).0)
            .sum::<f64>()
            / (12.0 * flow.viscosity * 0.78);
        assert!(conduction < 0.1 * 7.8e-13, "conduction {conduction:e}");
        let is_source = [true, false, false];
        let dp = plain_step(&flow, &p, &w, &c, &r, floor, &is_source);
        assert!(dp[1] > 0.0, "junction correction {:e} Pa", dp[1]);
        assert!(p[2] + dp[2] >= floor, "node 2 below the floor: {:e}", dp[2]);
        // The monolithic Newton's correction (`exact_step`, the conductances' change
        // with the openings in every row) likewise.
        let dp = exact_step(&flow, &p, &w, &c, (flow.leaked, &[]), &r, floor, &is_source);
        assert!(dp[1] > 0.0, "monolithic junction correction {:e} Pa", dp[1]);
        assert!(p[2] + dp[2] >= floor, "node 2 below the floor: {:e}", dp[2]);
        // Raised 0.3 MPa off the floor with fluid still to spare, the junction is raised
        // again: with the whole row only at the floor it went back to it, and the
        // monolithic iteration cycled between the two points (measured: full-size
        // two-well design 1 at 31.62 s, node (63.75, 306.56) m).
        let p = vec![floor + 2.6e6, floor + 0.3e6, floor];
        let r = flow.residual(&p);
        assert!(r[1] < 0.0, "the junction keeps a surplus: r = {:e}", r[1]);
        let dp = exact_step(&flow, &p, &w, &c, (flow.leaked, &[]), &r, floor, &is_source);
        assert!(dp[1] > 0.0, "raised junction correction {:e} Pa", dp[1]);
    }
}
