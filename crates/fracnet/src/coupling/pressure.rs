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
    for (i, row) in lag_rows.iter().zip(storage_rows(net, c, &lag_rows)) {
        for (col, v) in row.into_iter().enumerate() {
            jac[(*i, col)] -= v;
        }
    }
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
    let n = flow.network.node_count();
    let (mut jac, opening) = flow_jacobian(flow, p, w, c, leak_slope);
    for i in 0..n {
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
