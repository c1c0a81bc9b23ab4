use super::*;
use crate::mechanics::Friction;

/// A broken interface pressed shut and sheared past its friction limit slides; a
/// correction that would carry it through its stick cone into sliding the other way is
/// cut where its elastic shear vanishes, and there the spring sticks.
#[test]
fn a_sliding_spring_is_stopped_inside_its_stick_cone() {
    let model = crate::mechanics::test_model(4.0, 4.0, 3, 10e6, 10e6);
    let mut state = MechState::initial(&model);
    state.precut_where(&model, |k| k == 0);
    let s = 0;
    let sp = &model.springs[s];
    let mu = model.strengths[sp.interface as usize]
        .residual_friction_angle_deg
        .to_radians()
        .tan();
    // Slide: elastic shear 10× the cone half-width at the initial (closed) gap.
    let (g0, _) = spring_kinematics(&model, &state, &state.u, s);
    assert!(g0 < 0.0, "the interface must start shut (g = {g0:e})");
    let fnc = super::super::contact_force(sp.kn, g0, super::super::contact_band(&model, sp));
    let cone = mu * (-fnc) / sp.ks;
    let t = sp.tangent();
    let b = sp.nodes[1] as usize;
    let push = 10.0 * cone - state.springs[s].s_offset;
    state.u[2 * b] += push * t[0];
    state.u[2 * b + 1] += push * t[1];
    let mut solver = ImplicitSolver::default();
    solver.ensure_slots(&model, &state, &[]).unwrap();
    let slot = solver.slots.index[&s];
    let q = solver.coordinates(&model, &state, &state.u);
    assert_eq!(
        spring_law(&model, &state, s, q[2 * slot], q[2 * slot + 1]).2,
        Regime::Slip
    );
    // A correction that moves node b back by 30 cone half-widths: to −20.
    let mut dq = vec![0.0; q.len()];
    dq[2 * slot + 1] = -30.0 * cone;
    let alpha = solver.slip_reversal_step(&model, &state, &q, &dq);
    assert!((alpha - 1.0 / 3.0).abs() < 1e-9, "alpha {alpha}");
    let (g, sh) = (q[2 * slot], q[2 * slot + 1] + alpha * dq[2 * slot + 1]);
    assert_eq!(spring_law(&model, &state, s, g, sh).2, Regime::Stick);
    // Moving further into the slide is not cut.
    dq.iter_mut().for_each(|d| *d = -*d);
    assert_eq!(solver.slip_reversal_step(&model, &state, &q, &dq), 1.0);
}

/// A 6 m square of 0.5 m elements (the test rock, compressed by `sx`, `sy`) with a
/// matrix flaw from `from` to `to`, cut: the model, its initial state and the cut
/// interfaces (at least three).
fn flawed_square(
    from: [f64; 2],
    to: [f64; 2],
    sx: f64,
    sy: f64,
) -> (MechModel, MechState, Vec<usize>) {
    let mut spec = crate::mesh::MeshSpec::rectangle(6.0, 6.0, 0.5, 3);
    spec.constraints.push(crate::mesh::ConstraintSegment {
        from,
        to,
        tag: crate::mesh::InterfaceTag::Matrix,
    });
    let base = crate::mechanics::test_model(2.0, 2.0, 1, sx, sy);
    let model = MechModel::new(
        crate::mesh::Mesh::build(&spec).unwrap(),
        base.rock.clone(),
        base.initial_stress,
        base.settings,
    );
    let mut state = MechState::initial(&model);
    // On the segment: on its line, and between its ends.
    let d = [to[0] - from[0], to[1] - from[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    let on_flaw = |v: u32| {
        let [x, y] = model.mesh.vertices[v as usize];
        let (rx, ry) = (x - from[0], y - from[1]);
        let along = (rx * d[0] + ry * d[1]) / len2;
        (rx * d[1] - ry * d[0]).abs() < 1e-9 && (-1e-9..=1.0 + 1e-9).contains(&along)
    };
    let cut = state.precut_where(&model, |k| {
        model.mesh.interfaces[k]
            .vertices
            .iter()
            .all(|&v| on_flaw(v))
    });
    assert!(cut.len() >= 3, "{} flaw interfaces", cut.len());
    (model, state, cut)
}

/// Initial-stiffness iterations (`relax`) from a solve's first linearisation reach the
/// equilibrium the condensed Newton finds, on a flaw that slides: a 2 m flaw at 45°
/// across a 6 m square under 20 and 2 MPa carries 9 MPa of shear against a friction
/// limit of tan 30° × 11 MPa = 6.4 MPa (8 of its springs slide). Both stop at 1e-10 of
/// the reference load, so their displacements agree to 1e-8 of the largest (measured
/// 1.2e-10, after 22 559 iterations: the sliding mode, nearly free in shear, contracts
/// slowly). The iterations start 1e9 above that residual, so the test is not vacuous.
#[test]
fn relaxation_reaches_the_newton_equilibrium_of_a_sliding_flaw() {
    let (model, state, cut) = flawed_square([2.3, 2.3], [3.7, 3.7], 20e6, 2e6);
    let loads = Loads::default();
    let tol = 1e-10;
    let mut newton = state.clone();
    let mut settings = model.settings;
    settings.implicit_tolerance = tol;
    let model = MechModel { settings, ..model };
    ImplicitSolver::default()
        .solve(&model, &mut newton, &loads)
        .unwrap();
    let sliding = cut
        .iter()
        .flat_map(|&k| [2 * k, 2 * k + 1])
        .filter(|&s| {
            let (g, sh) = spring_kinematics(&model, &newton, &newton.u, s);
            spring_law(&model, &newton, s, g, sh).2 == Regime::Slip
        })
        .count();
    assert!(sliding > 0, "the flaw must slide");

    let mut solver = ImplicitSolver::default();
    solver.ensure_slots(&model, &state, &[]).unwrap();
    let start = SolveStart::new(&model, &state, &loads, tol);
    let mut r = vec![0.0; model.dof_count()];
    residual(&model, &state, &state.u, &start.f_ext, &mut r);
    let (u_lin, q_lin, phi0) = solver.linearise(&model, &state, &r);
    let (rn0, f0, _) = solver.condensed_residual(&model, &state, &phi0, &q_lin);
    let target = start.target;
    assert!(rn0 > 1e3 * target, "the start is in equilibrium already");
    // rn = 0: never "half of it"; only the target stops the iterations.
    let ((psi, (rn, _, _)), taken) =
        solver.relax(&model, &state, (phi0, 0.0, f0), &q_lin, target, 1_000_000);
    assert!(
        rn <= target,
        "residual {rn:e} above {target:e} after {taken}"
    );
    assert!(taken > 1, "{taken} iterations");
    let back = solver.base_solve_vec(&solver.spread(&model, &psi));
    let mag = newton.u.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let err = (0..model.dof_count())
        .map(|i| (u_lin[i] - back[i] - newton.u[i]).abs())
        .fold(0.0f64, f64::max);
    assert!(
        err <= 1e-8 * mag,
        "relaxed {err:e} of {mag:e} ({taken} iterations)"
    );
}

/// The largest entry of `a − b` relative to the largest of `b`.
fn relative_gap(a: &[f64], b: &[f64]) -> f64 {
    let mag = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let err = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f64, f64::max);
    err / mag
}

/// The sparse tangent (`TangentStrategy::Sparse`) reaches the condensed path's
/// equilibrium: on the 45° flaw under 20 / 2 MPa, with springs sliding, and with a
/// pressure of 12 MPa on the flaw's faces that opens it. Both stop at 1e-10 of the
/// load, from which the displacements may differ by the residual over the softest
/// stiffness: the bound is 1e-9 of the largest displacement (measured 1.6e-12 shut,
/// 6.1e-12 open), with the same regime at every flaw spring. The compliance of the
/// open flaw's normal elongations to unit face loads, the same tangent factorised two
/// ways, agrees to 1e-9 of its largest entry (measured 2.0e-13).
#[test]
fn the_bordered_solve_equals_the_pressure_system_of_the_compliance() {
    // The pressure correction of the bordered (u, p) system equals that of the dense
    // pressure system B + R J⁻¹ S built from the compliance, held rows included:
    // the same linear algebra, two factorisations. Tolerance 1e-8 of the largest
    // correction: both are direct solves of systems whose condition (scaled) stays
    // below 1e6, so they agree to well within it unless the border is assembled
    // wrongly, which changes the correction at O(1).
    let (model, state, cut) = flawed_square([2.3, 2.3], [3.7, 3.7], 20e6, 2e6);
    let mut settings = model.settings;
    settings.implicit_tolerance = 1e-10;
    settings.tangent = TangentStrategy::Sparse;
    let model = MechModel { settings, ..model };
    let loads = Loads {
        face_pressure: cut.iter().map(|&k| (k as u32, [12e6; 2])).collect(),
        ..Loads::default()
    };
    let mut st = state.clone();
    let mut solver = ImplicitSolver::default();
    solver.solve(&model, &mut st, &loads).unwrap();
    let n = cut.len();
    let unit_loads: Vec<Vec<(usize, f64)>> = cut
        .iter()
        .map(|&k| vec![(2 * k, 1.0), (2 * k + 1, 0.5)])
        .collect();
    let rows: Vec<Vec<(usize, usize, f64)>> = cut
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            let next = cut[(i + 1) % n];
            vec![(2 * k, 0, 1.0), (2 * k + 1, 1, 0.3), (2 * next, 0, -0.2)]
        })
        .collect();
    let mut block = Vec::new();
    for i in 0..n {
        block.push((i, i, 2e-10));
        block.push((i, (i + 1) % n, -0.5e-10));
    }
    let held: Vec<bool> = (0..n).map(|i| i == 1).collect();
    let rhs: Vec<f64> = (0..n).map(|i| 1e-3 * (i as f64 + 1.0).sin()).collect();
    let border = Border {
        loads: &unit_loads,
        rows: &rows,
        block: &block,
        held: &held,
        rhs: &rhs,
        forces: None,
    };
    let dp = solver
        .bordered_solve(&model, &st, &border)
        .unwrap()
        .expect("nonsingular")
        .dp;
    // The dense reference.
    let probes: Vec<(usize, usize)> = rows.iter().flatten().map(|&(s, c, _)| (s, c)).collect();
    let c = solver
        .elongation_compliance(&model, &st, &unit_loads, &probes)
        .unwrap();
    let mut jac = Mat::<f64>::zeros(n, n);
    let mut b = Mat::<f64>::zeros(n, 1);
    let mut probe = 0;
    for (i, row) in rows.iter().enumerate() {
        for &(_, _, coef) in row {
            for col in 0..n {
                jac[(i, col)] += coef * c[(probe, col)];
            }
            probe += 1;
        }
        b[(i, 0)] = rhs[i];
    }
    for &(r, col, v) in &block {
        jac[(r, col)] += v;
    }
    for col in 0..n {
        jac[(1, col)] = f64::from(u8::from(col == 1));
    }
    let x = dense_lu_solve(jac, b.as_ref());
    let reference: Vec<f64> = (0..n).map(|i| x[(i, 0)]).collect();
    assert_eq!(dp[1], rhs[1], "a held row gives its right-hand side");
    let gap = relative_gap(&dp, &reference);
    assert!(
        gap <= 1e-8,
        "bordered and dense corrections differ by {gap:e}"
    );
}

#[test]
fn the_sparse_tangent_reaches_the_condensed_equilibrium() {
    let (model, state, cut) = flawed_square([2.3, 2.3], [3.7, 3.7], 20e6, 2e6);
    let mut settings = model.settings;
    settings.implicit_tolerance = 1e-10;
    let condensed = MechModel { settings, ..model };
    settings.tangent = TangentStrategy::Sparse;
    let sparse = MechModel {
        settings,
        ..condensed.clone()
    };
    for pressure in [0.0, 12e6] {
        let loads = Loads {
            face_pressure: cut.iter().map(|&k| (k as u32, [pressure; 2])).collect(),
            ..Loads::default()
        };
        let (mut a, mut b) = (state.clone(), state.clone());
        let mut solver_a = ImplicitSolver::default();
        let mut solver_b = ImplicitSolver::default();
        solver_a.solve(&condensed, &mut a, &loads).unwrap();
        let report = solver_b.solve(&sparse, &mut b, &loads).unwrap();
        assert!(report.factorizations >= 1, "{report:?}");
        assert!(solver_b.slots.springs.is_empty(), "no condensed slots");
        let gap = relative_gap(&b.u, &a.u);
        assert!(
            gap <= 1e-9,
            "p = {pressure:e}: displacements differ by {gap:e}"
        );
        let regimes = |m: &MechModel, st: &MechState| -> Vec<Regime> {
            cut.iter()
                .flat_map(|&k| [2 * k, 2 * k + 1])
                .map(|s| {
                    let (g, sh) = spring_kinematics(m, st, &st.u, s);
                    spring_law(m, st, s, g, sh).2
                })
                .collect()
        };
        assert_eq!(regimes(&condensed, &a), regimes(&sparse, &b));
        if pressure > 0.0 {
            let loads: Vec<Vec<(usize, f64)>> = cut
                .iter()
                .map(|&k| vec![(2 * k, 1.0), (2 * k + 1, 0.5)])
                .collect();
            let probes: Vec<(usize, usize)> = cut.iter().map(|&k| (2 * k, 0)).collect();
            let ca = solver_a
                .elongation_compliance(&condensed, &a, &loads, &probes)
                .unwrap();
            let cb = solver_b
                .elongation_compliance(&sparse, &b, &loads, &probes)
                .unwrap();
            let flat = |c: &Mat<f64>| -> Vec<f64> {
                (0..c.ncols())
                    .flat_map(|j| (0..c.nrows()).map(move |i| (i, j)))
                    .map(|(i, j)| c[(i, j)])
                    .collect()
            };
            let gap = relative_gap(&flat(&cb), &flat(&ca));
            assert!(gap <= 1e-9, "compliances differ by {gap:e}");
        }
    }
}

/// A closed broken spring held in a friction regime follows that regime's law whatever
/// its trial force, and its natural regime is still reported; the tangent follows the
/// held law.
#[test]
fn held_friction_overrides_the_regime_but_not_the_natural_one() {
    let model = crate::mechanics::test_model(4.0, 4.0, 3, 10e6, 10e6);
    let mut state = MechState::initial(&model);
    state.precut_where(&model, |k| k == 0);
    let s = 0;
    let (g, sh) = spring_kinematics(&model, &state, &state.u, s);
    assert!(g < 0.0);
    let natural = crate::mechanics::natural_friction(&model, &state, s, g, sh).unwrap();
    let regime_of = |f: Friction| match f {
        Friction::Stick => Regime::Stick,
        Friction::Slip(_) => Regime::Slip,
        Friction::Open => Regime::Open,
    };
    assert_eq!(regime_of(natural), spring_law(&model, &state, s, g, sh).2);
    let other = match natural {
        Friction::Stick => Friction::Slip(-1.0),
        Friction::Slip(_) | Friction::Open => Friction::Stick,
    };
    state.held_friction.insert(s, other);
    let (fnc, fs, regime) = spring_law(&model, &state, s, g, sh);
    assert_eq!(regime, regime_of(other));
    assert_eq!(
        crate::mechanics::natural_friction(&model, &state, s, g, sh),
        Some(natural)
    );
    let sp = &model.springs[s];
    let trial = sp.ks * (sh - state.springs[s].slip);
    let t = spring_tangent(&model, &state, s, g, sh);
    if other == Friction::Stick {
        assert_eq!(fs, trial);
        assert_eq!(t[1][1], sp.ks);
    } else {
        let mu = model.strengths[sp.interface as usize]
            .residual_friction_angle_deg
            .to_radians()
            .tan();
        // Held sliding keeps its sign whatever the trial force's.
        assert!((fs + mu * (-fnc)).abs() <= 1e-12 * fnc.abs());
        assert_eq!(t[1][1], 0.0);
    }
    // Held open, the overlapping faces carry only the open residual stiffness, in
    // force and tangent, and the natural regime is still the contact's.
    state.held_friction.insert(s, Friction::Open);
    let eps = model.settings.open_stiffness_fraction;
    let (fo, fso, regime) = spring_law(&model, &state, s, g, sh);
    assert_eq!(regime, Regime::Open);
    assert_eq!(fo, eps * sp.kn * g);
    assert_eq!(fso, eps * sp.ks * (sh - state.springs[s].slip));
    assert_eq!(
        spring_tangent(&model, &state, s, g, sh),
        [[eps * sp.kn, 0.0], [0.0, eps * sp.ks]]
    );
    assert_eq!(
        crate::mechanics::natural_friction(&model, &state, s, g, sh),
        Some(natural)
    );
}

/// The anchored solve of changed face pressures reaches the same equilibrium as a
/// full solve (1e-9 of the largest displacement: both stop at the solve tolerance,
/// 1e-10 of the load) with no back-substitution until u is rebuilt (one), and its
/// pending slot kinematics are those of the rebuilt u (1e-9).
#[test]
fn anchored_solve_matches_a_full_solve_with_one_back_substitution() {
    // A 1.5 m flaw across the middle of a 6 m square, opened by 12–13 MPa against a
    // 10 MPa closure stress.
    let (model, mut state, cut) = flawed_square([3.0, 2.25], [3.0, 3.75], 10e6, 5e6);
    let loads = |p: f64| Loads {
        face_pressure: cut
            .iter()
            .enumerate()
            .map(|(j, &k)| (k as u32, [p * (1.0 + 0.01 * j as f64), p]))
            .collect(),
        ..Loads::default()
    };
    let mut solver = ImplicitSolver::default();
    solver.solve(&model, &mut state, &loads(12e6)).unwrap();
    let mut near = state.clone();
    let before = solver.total_solves;
    solver.solve_near(&model, &mut near, &loads(13e6)).unwrap();
    assert_eq!(
        solver.total_solves, before,
        "no back-substitution until u is needed"
    );
    let pending: Vec<(f64, f64)> = cut
        .iter()
        .map(|&k| solver.pending_kinematics(2 * k).expect("slot kinematics"))
        .collect();
    solver.materialise(&model, &mut near);
    assert_eq!(
        solver.total_solves - before,
        1,
        "one back-substitution to rebuild u"
    );
    for (&k, &(g, sh)) in cut.iter().zip(&pending) {
        let (g_u, sh_u) = spring_kinematics(&model, &near, &near.u, 2 * k);
        assert!(
            (g - g_u).abs() <= 1e-9 * g_u.abs().max(1e-6),
            "gap {g:e} vs {g_u:e}"
        );
        assert!(
            (sh - sh_u).abs() <= 1e-9 * g_u.abs().max(1e-6),
            "slip {sh:e} vs {sh_u:e}"
        );
    }
    let mut full = state.clone();
    ImplicitSolver::default()
        .solve(&model, &mut full, &loads(13e6))
        .unwrap();
    let mag = full.u.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let err = full
        .u
        .iter()
        .zip(&near.u)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(err <= 1e-9 * mag, "anchored {err:e} of {mag:e}");
    assert!(mag > 1e-6, "the pressures move the mesh: {mag:e}");
}

/// The condensed tangent solve (Woodbury on the bonded factor) agrees with a dense
/// solve of the same tangent to round-off, and the condensed compliance with it.
/// `dense_lu_solve` on a system that needs row exchanges (a zero first pivot, a
/// nonsymmetric fill): the residual of each column within 1e-12 of |A| |x| + |b| (the
/// backward error of LU with partial pivoting on a 30 × 30 matrix is a few units of
/// round-off, 1e-16, times growth; 1e-12 leaves room for both).
#[test]
fn dense_lu_solve_solves_a_system_that_needs_pivoting() {
    let n = 30;
    let a = Mat::<f64>::from_fn(n, n, |i, j| {
        if i == 0 && j == 0 {
            0.0
        } else {
            ((i * 31 + j * 17) % 23) as f64 - 11.0 + if i == j { 40.0 } else { 0.0 }
        }
    });
    let b = Mat::<f64>::from_fn(n, 3, |i, j| (i as f64 + 1.0) * (j as f64 - 1.5));
    let x = dense_lu_solve(a.clone(), b.as_ref());
    assert_solves(&a, &x, &b, 1e-12);
}

/// Tolerance 1e-8 relative: the dense LU and the sparse Cholesky round differently,
/// and the penalty springs make K ill-conditioned (≈ 1e6).
#[test]
fn condensed_tangent_matches_a_dense_solve() {
    let departing_rows = |d: &[[f64; 2]; 2]| d.iter().filter(|r| **r != [0.0, 0.0]).count();
    let model = crate::mechanics::test_model(4.0, 4.0, 5, 10e6, 5e6);
    let mut state = MechState::initial(&model);
    let cut = state.precut_where(&model, |k| k % 7 == 0);
    assert!(cut.len() >= 3);
    // Open some, shut others, slide one.
    for (j, &k) in cut.iter().enumerate() {
        let itf = &model.mesh.interfaces[k];
        let [_, nb] = itf.nodes[0];
        let push = if j % 2 == 0 { 1e-4 } else { -1e-5 };
        state.u[2 * nb as usize] += push * itf.normal[0];
        state.u[2 * nb as usize + 1] += push * itf.normal[1];
    }
    let mut solver = ImplicitSolver::default();
    let n = model.dof_count();
    let mut b = Mat::<f64>::zeros(n, 2);
    for i in 0..n {
        if !model.fixed.contains(&i) {
            b[(i, 0)] = ((i * 37) % 11) as f64 - 5.0;
            b[(i, 1)] = ((i * 13) % 7) as f64 - 3.0;
        }
    }
    let x = solver.solve_tangent(&model, &state, b.as_ref()).unwrap();
    // Both kinds of rows in the condensed solve (`newton_solve`): slots whose law
    // departs from the bonded one (open) and slots that behave as bonded (shut).
    let q = solver.current_coordinates(&model, &state);
    let t = solver.departure_tangents(&model, &state, &q, false);
    let rows: Vec<[f64; 2]> = t.iter().flatten().copied().collect();
    let bonded = rows.iter().filter(|r| **r == [0.0, 0.0]).count();
    assert!(
        bonded > 0 && bonded < rows.len(),
        "{bonded} of {} rows bonded",
        rows.len()
    );
    // The reduced solve against the whole I + Φ' G, for loads on every row.
    let m2 = rows.len();
    let g = &solver.slots.green;
    // The reduced solve reads G's entry (c, r) as its (r, c) (`newton_solve`), which
    // gives the same block only while G is symmetric to the bit.
    for i in 0..m2 {
        for j in 0..i {
            assert_eq!(g[(i, j)].to_bits(), g[(j, i)].to_bits(), "G at ({i}, {j})");
        }
    }
    let full = Mat::<f64>::from_fn(m2, m2, |r, c| {
        let d = t[r / 2][r % 2];
        let i = r / 2;
        f64::from(u8::from(r == c)) + d[0] * g[(2 * i, c)] + d[1] * g[(2 * i + 1, c)]
    });
    let loads = Mat::<f64>::from_fn(m2, 2, |r, j| ((r * 7 + j * 3) % 5) as f64 - 2.0);
    let reduced = solver.newton_solve(&t, loads.as_ref());
    let whole = full.partial_piv_lu().solve(&loads);
    let scale = whole.norm_max();
    let off = (&reduced - &whole).norm_max();
    assert!(
        off <= 1e-10 * scale,
        "reduced solve off by {off:e} of {scale:e}"
    );
    // The same solve with the factor of other tangents on the same slots, updated to
    // these (`updated_solve`, as in the trial points' re-equilibration). The update is
    // exact: the solution to 1e-10 of its size, as the direct solve (its residual is
    // checked at 1e-8 of ‖b‖ inside). A factor of the first departing slot bonded (its
    // rows departing since) and the last a third stiffer (its rows changed) needs a
    // rank-2-per-new-row and 1-per-changed-row update, within the rank limit; a factor
    // of every departing row a third stiffer needs one of the block's full rank, exact
    // too where the limit allows it.
    let first = t
        .iter()
        .position(|d| *d != [[0.0; 2]; 2])
        .expect("a departing slot");
    let last = t
        .iter()
        .rposition(|d| *d != [[0.0; 2]; 2])
        .expect("a departing slot");
    assert!(last != first, "two departing slots");
    let stiffer: Vec<[[f64; 2]; 2]> = t
        .iter()
        .map(|d| d.map(|row| row.map(|v| 1.3 * v)))
        .collect();
    let column = Mat::<f64>::from_fn(m2, 1, |r, _| loads[(r, 0)]);
    let mut few = t.clone();
    few[first] = [[0.0; 2]; 2];
    few[last] = stiffer[last];
    let mut factor = solver.factor_active(&few).expect("departing rows");
    assert!(factor.serves(&t) && !factor.serves(&t[1..]));
    let rank = 2 * departing_rows(&t[first]) + departing_rows(&t[last]);
    assert!(rank as f64 <= update_rank_limit(factor.active.len()));
    for pass in 0..2 {
        // The second pass reuses the first's columns of the inverse.
        let (x_u, gx) = solver
            .updated_solve(&mut factor, &t, &column)
            .expect("a small update");
        let off = (0..m2).fold(0.0f64, |m, r| m.max((x_u[r] - whole[(r, 0)]).abs()));
        assert!(
            off <= 1e-10 * scale,
            "pass {pass}: updated solve off by {off:e} of {scale:e}"
        );
        let g_off = solver
            .green_times(&x_u)
            .iter()
            .zip(&gx)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        let g_scale = gx.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(
            g_off <= 1e-12 * g_scale,
            "G x off by {g_off:e} of {g_scale:e}"
        );
    }
    let mut factor = solver.factor_active(&stiffer).expect("departing rows");
    let k = factor.active.len();
    match solver.updated_solve(&mut factor, &t, &column) {
        None => assert!(
            k as f64 > update_rank_limit(k),
            "a full-rank update refused"
        ),
        Some((x_u, _)) => {
            let off = (0..m2).fold(0.0f64, |m, r| m.max((x_u[r] - whole[(r, 0)]).abs()));
            assert!(
                off <= 1e-10 * scale,
                "full update off by {off:e} of {scale:e}"
            );
        }
    }
    let k = dense_tangent_for_check(&model, &state, false);
    let free: Vec<usize> = (0..n).filter(|i| !model.fixed.contains(i)).collect();
    let kd = Mat::<f64>::from_fn(free.len(), free.len(), |i, j| k[free[i]][free[j]]);
    let bd = Mat::<f64>::from_fn(free.len(), 2, |i, j| b[(free[i], j)]);
    let xd = kd.partial_piv_lu().solve(&bd);
    let mut err: f64 = 0.0;
    let mut mag: f64 = 0.0;
    for j in 0..2 {
        for (fi, &i) in free.iter().enumerate() {
            err = err.max((x[(i, j)] - xd[(fi, j)]).abs());
            mag = mag.max(xd[(fi, j)].abs());
        }
    }
    assert!(err <= 1e-8 * mag, "tangent solve: error {err:e} of {mag:e}");
    // Compliance: unit normal load on the first cut spring, opening and shear of all
    // cut ones.
    let probes: Vec<(usize, usize)> = cut.iter().flat_map(|&k| [(2 * k, 0), (2 * k, 1)]).collect();
    let c = solver
        .elongation_compliance(&model, &state, &[vec![(probes[0].0, 1.0)]], &probes)
        .unwrap();
    let (dofs, v) = directions(&model, probes[0].0);
    let mut bl = Mat::<f64>::zeros(free.len(), 1);
    for (k, &dof) in dofs.iter().enumerate() {
        if let Some(fi) = free.iter().position(|&f| f == dof) {
            bl[(fi, 0)] += v[0][k];
        }
    }
    let xl = kd.partial_piv_lu().solve(&bl);
    for (p, &(s, component)) in probes.iter().enumerate() {
        let (dofs, v) = directions(&model, s);
        let expect: f64 = (0..4)
            .filter_map(|k| {
                free.iter()
                    .position(|&f| f == dofs[k])
                    .map(|fi| v[component][k] * xl[(fi, 0)])
            })
            .sum();
        assert!(
            (c[(p, 0)] - expect).abs() <= 1e-8 * c[(0, 0)].abs(),
            "compliance {p}: {} vs {expect}",
            c[(p, 0)]
        );
    }
}

/// A dense LU and a solve of many right-hand sides split over tasks ([`DENSE_SPLIT_ROWS`])
/// give the same factor and the same solutions, bit for bit, whether the pool they run on
/// has one thread or two: a run's results must not depend on the machine's core count
/// (tolerance: none). The matrix is nonsymmetric and needs pivoting, and above the split
/// size, so the split path is the one compared; its solution is checked against the matrix (backward error within 1e-10
/// of |A| |x| + |b|: round-off 1e-16 times a pivot growth and a sum over 700 terms).
#[test]
fn a_split_dense_lu_is_the_same_on_one_and_two_threads() {
    let n = DENSE_SPLIT_ROWS + 188;
    let a = Mat::<f64>::from_fn(n, n, |i, j| {
        let x = ((i * 7919 + j * 104_729) % 1_000_003) as f64 / 1_000_003.0 - 0.5;
        x + if i == j && i % 5 != 0 { 3.0 } else { 0.0 }
    });
    let b = Mat::<f64>::from_fn(n, DENSE_SPLIT_COLUMNS + 8, |i, j| {
        ((i * 13 + j * 29) % 17) as f64 - 8.0
    });
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let lu = DenseLu::new(a.clone());
            let one = lu.solve(b.col(0).as_mat());
            (lu.solve(b.as_ref()), one, lu.lu.clone())
        })
    };
    let (x1, y1, lu1) = on(1);
    let (x2, y2, lu2) = on(2);
    let bits = |m: &Mat<f64>| -> Vec<u64> {
        (0..m.ncols())
            .flat_map(|j| (0..m.nrows()).map(move |i| m[(i, j)].to_bits()))
            .collect()
    };
    assert!(bits(&lu1) == bits(&lu2), "the factors differ");
    assert!(bits(&x1) == bits(&x2), "the solutions differ");
    assert!(bits(&y1) == bits(&y2), "the one-column solutions differ");
    assert_solves(&a, &x1, &b, 1e-10);
}

/// Every entry of A X − B within `tol` of the sum of its terms' sizes.
fn assert_solves(a: &Mat<f64>, x: &Mat<f64>, b: &Mat<f64>, tol: f64) {
    let n = a.nrows();
    for j in 0..b.ncols() {
        for i in 0..n {
            let (mut ax, mut size) = (0.0, b[(i, j)].abs());
            for k in 0..n {
                ax += a[(i, k)] * x[(k, j)];
                size += (a[(i, k)] * x[(k, j)]).abs();
            }
            let r = (ax - b[(i, j)]).abs();
            assert!(
                r <= tol * size,
                "row {i}, column {j}: residual {r:e} of {size:e}"
            );
        }
    }
}
