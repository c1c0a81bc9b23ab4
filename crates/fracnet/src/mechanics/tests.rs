/// Sides of each triangle that are free: failed interfaces and outer-boundary edges.
fn free_sides(model: &MechModel, state: &MechState) -> Vec<u8> {
    let mut free = vec![0u8; model.mesh.triangles.len()];
    for be in &model.mesh.boundary {
        free[be.triangle as usize] += 1;
    }
    for (k, itf) in model.mesh.interfaces.iter().enumerate() {
        if state.failures[k].is_some() {
            for t in itf.triangles {
                free[t as usize] += 1;
            }
        }
    }
    free
}

/// A triangle with two failed sides keeps its third bond however overstressed it is;
/// the same overstress on an interface of a triangle with fewer free sides breaks.
/// A spring sits at the vertex its two nodes share: interface k's springs 2k and
/// 2k + 1 at the edge's vertices P and Q, for every interface of a small mesh.
#[test]
fn a_spring_sits_at_its_interfaces_vertex() {
    let model = test_model(6.0, 6.0, 3, 10e6, 10e6);
    assert!(!model.mesh.interfaces.is_empty());
    for (k, itf) in model.mesh.interfaces.iter().enumerate() {
        for (end, &v) in itf.vertices.iter().enumerate() {
            let s = 2 * k + end;
            assert_eq!(model.springs[s].interface as usize, k);
            assert_eq!(
                model.spring_position(s),
                model.mesh.vertices[v as usize],
                "spring {s}"
            );
        }
    }
}

#[test]
fn no_element_is_cut_loose() {
    let model = test_model(6.0, 6.0, 3, 10e6, 10e6);
    let mut state = MechState::initial(&model);
    // An interior triangle: none of its sides on the boundary.
    let on_boundary: std::collections::BTreeSet<u32> =
        model.mesh.boundary.iter().map(|b| b.triangle).collect();
    let sides = |t: u32| -> Vec<usize> {
        (0..model.mesh.interfaces.len())
            .filter(|&k| model.mesh.interfaces[k].triangles.contains(&t))
            .collect()
    };
    let t = (0..model.mesh.triangles.len() as u32)
        .find(|t| {
            !on_boundary.contains(t)
                && sides(*t).iter().all(|&k| {
                    model.mesh.interfaces[k]
                        .triangles
                        .iter()
                        .all(|x| !on_boundary.contains(x))
                })
        })
        .expect("an interior triangle");
    let k3 = sides(t);
    assert_eq!(k3.len(), 3);
    let failure = Failure {
        mode: FailureMode::Tensile,
        time: 0.0,
    };
    // Pull every interface apart (20 MPa of fluid in effective stress): the breaks
    // found, all applied, leave no triangle with three free sides.
    let all = check_failure_with_fluid(&model, &state, |_| 20e6);
    assert!(all.len() > 10, "{} breaks", all.len());
    let mut broken = state.clone();
    for o in &all {
        broken.break_interface(&model, o.interface, failure);
    }
    assert!(free_sides(&model, &broken).iter().all(|&f| f < 3));
    // Only the third side can fail: it breaks while the triangle has one free side,
    // not once it has two.
    let mut weak = model.clone();
    for (k, st) in weak.strengths.iter_mut().enumerate() {
        if k != k3[2] {
            *st = InterfaceStrength::new(1e12, 1e12, 30.0);
        }
    }
    state.break_interface(&model, k3[0], failure);
    let over = check_failure_with_fluid(&weak, &state, |_| 20e6);
    assert_eq!(
        over.iter().map(|o| o.interface).collect::<Vec<_>>(),
        [k3[2]]
    );
    state.break_interface(&model, k3[1], failure);
    assert!(check_failure_with_fluid(&weak, &state, |_| 20e6).is_empty());
}

use super::*;

/// A small model whose interface 0 is cut, its spring 0 in contact: the model, its
/// state, the spring's (g, sh), its k_s and its friction limit.
fn precut_in_contact() -> (MechModel, MechState, (f64, f64), f64, f64) {
    let model = test_model(4.0, 4.0, 3, 10e6, 10e6);
    let mut state = MechState::initial(&model);
    state.precut_where(&model, |k| k == 0);
    let (g, sh) = spring_kinematics(&model, &state, &state.u, 0);
    assert!(g < 0.0, "the precut spring is in contact");
    let ks = model.springs[0].ks;
    let (_, _, limit) = friction(&model, &state, 0, g, sh);
    (model, state, (g, sh), ks, limit)
}

/// A lagged friction limit replaces μ|F_n(g)| in the spring's law, its regime and its
/// tangent (no ∂F_s/∂g); the commit keeps the spring's force as far as the live limit
/// allows, lags the limit again while the spring slides and ends the lag once it sticks.
#[test]
fn a_lagged_friction_limit_ignores_the_normal_force_while_the_spring_slides() {
    let (model, mut state, (g, sh), ks, limit) = precut_in_contact();
    let s = 0;
    assert_eq!(live_friction_limit(&model, s, g), limit);
    assert_eq!(live_friction_limit(&model, s, 1e-9), 0.0);
    // Trial force 0.7 L: sticking by the live limit, sliding past a lag of 0.5 L.
    state.springs[s].slip = sh - 0.7 * limit / ks;
    assert_eq!(
        natural_friction(&model, &state, s, g, sh),
        Some(Friction::Stick)
    );
    let live_tangent = spring_tangent(&model, &state, s, g, sh);
    lag_friction_limit(&mut state, s, 0.5 * limit);
    assert_eq!(
        natural_friction(&model, &state, s, g, sh),
        Some(Friction::Slip(1.0))
    );
    let deeper = 1.5 * g;
    assert!(live_friction_limit(&model, s, deeper) > 1.4 * limit);
    for gi in [g, deeper] {
        let (_, fs, regime) = spring_law(&model, &state, s, gi, sh);
        assert_eq!(regime, Regime::Slip);
        assert_eq!(fs, 0.5 * limit, "at g = {gi:e}");
    }
    let lagged_tangent = spring_tangent(&model, &state, s, g, sh);
    assert_eq!(live_tangent[1], [0.0, ks]);
    assert_eq!(lagged_tangent[1], [0.0, 0.0]);
    assert_eq!(lagged_tangent[0], live_tangent[0]);
    // Committed sliding at a lag below the live limit: the force stays (sticking under
    // the live law) and the lag follows the committed normal force.
    let (gu, shu) = spring_kinematics(&model, &state, &state.u, s);
    state.springs[s].slip = shu - 3.0 * limit / ks;
    commit(&model, &mut state, 1.0);
    assert_eq!(
        state.lagged_limit.get(&s),
        Some(&live_friction_limit(&model, s, gu))
    );
    state.lagged_limit.clear();
    let (_, fs, regime) = spring_law(&model, &state, s, gu, shu);
    assert_eq!(regime, Regime::Stick);
    assert!((fs - 0.5 * limit).abs() <= 1e-9 * limit, "{fs}");
    // Above the live limit: the force falls to the live limit (the overstress shed).
    state.springs[s].slip = shu - 3.0 * limit / ks;
    lag_friction_limit(&mut state, s, 2.0 * limit);
    commit(&model, &mut state, 2.0);
    assert_eq!(state.lagged_limit.get(&s), Some(&limit));
    let (_, fs, regime) = spring_law(&model, &state, s, gu, shu);
    assert_eq!(regime, Regime::Slip);
    assert!((fs - limit).abs() <= 1e-9 * limit, "{fs}");
    // Committed sticking: the lag ends.
    state.springs[s].slip = shu - 0.2 * limit / ks;
    commit(&model, &mut state, 3.0);
    assert!(state.lagged_limit.is_empty());
}

/// Committing a sliding spring leaves its force where it was: held at the friction
/// limit, and sliding naturally inside the rounded corner (trial force 0.99 L). With
/// plain Coulomb's commit (slip = s − F/k_s) the spring's own law gave 1.25 % and 0.6 %
/// less after the commit, and the first and second assertions failed. The inverse
/// (`friction_trial_for`) is checked against the law across the corner.
#[test]
fn committing_a_sliding_spring_keeps_its_force() {
    let (model, mut state, (g, sh), ks, limit) = precut_in_contact();
    let s = 0;
    let force_after_commit = |state: &mut MechState| {
        let before = spring_law(&model, state, s, g, sh);
        assert_eq!(before.2, Regime::Slip);
        commit(&model, state, 1.0);
        state.held_friction.clear();
        let after = spring_law(&model, state, s, g, sh);
        (before.1, after.1)
    };
    // Held sliding (force −L whatever the trial force).
    state.held_friction.insert(s, Friction::Slip(-1.0));
    let (before, after) = force_after_commit(&mut state);
    assert!(
        (after - before).abs() <= 1e-12 * limit,
        "{before} → {after}"
    );
    // Sliding by its own law inside the corner.
    state.springs[s].slip = sh - 0.99 * limit / ks;
    let (before, after) = force_after_commit(&mut state);
    assert!(before < 0.99 * limit && before > 0.98 * limit);
    assert!(
        (after - before).abs() <= 1e-12 * limit,
        "{before} → {after}"
    );
    let delta = model.settings.friction_smoothing;
    for i in 0..=100 {
        let a = limit * (1.0 - delta + 2.0 * delta * f64::from(i) / 100.0);
        let m = friction_force(a, limit, delta).force;
        let back = friction_force(friction_trial_for(m, limit, delta), limit, delta).force;
        assert!((back - m).abs() <= 1e-9 * limit, "a = {a}: {m} → {back}");
    }
    assert_eq!(
        friction_trial_for(limit, limit, delta),
        (1.0 + delta) * limit
    );
    assert_eq!(friction_trial_for(0.5 * limit, limit, delta), 0.5 * limit);
    assert_eq!(friction_trial_for(limit, limit, 0.0), limit);
}

/// `in_friction_corner` is where the law's shear tangent is between k_s (sticking)
/// and 0 (sliding at the limit): trial forces of 0.9 and 1.1 of the limit are
/// outside, 0.96, 1.0 and 1.04 inside (δ = 0.05).
#[test]
fn the_friction_corner_is_where_the_shear_tangent_bends() {
    let (model, mut state, (g, sh), ks, limit) = precut_in_contact();
    let s = 0;
    for (x, inside) in [
        (0.9, false),
        (0.96, true),
        (1.0, true),
        (1.04, true),
        (1.1, false),
    ] {
        state.springs[s].slip = sh - x * limit / ks;
        let corner = in_friction_corner(&model, &state, s, g, sh);
        let shear = spring_tangent(&model, &state, s, g, sh)[1][1] / ks;
        assert_eq!(corner, inside, "trial {x} L");
        if inside {
            assert!(
                shear > 0.0 && shear < 1.0,
                "trial {x} L: tangent {shear} k_s"
            );
        } else {
            assert!(
                shear == 0.0 || shear == 1.0,
                "trial {x} L: tangent {shear} k_s"
            );
        }
    }
    state.springs[s].broken = false;
    assert!(!in_friction_corner(&model, &state, s, g, sh), "bonded");
}

/// An interface broken in compression carries the normal force it carried bonded, at
/// the same displacement: deep in contact (1.5 δ) and within the contact's smoothing
/// band (0.1 δ). Without the shift of `break_interface` the contact law gave 1/3 less
/// at g = −1.5 δ (measured: −6.02e6 → −4.01e6 N/m) and 20 times less at g = −0.1 δ;
/// the faces then closed by up to δ/2 in the next solve. The inverse
/// `contact_elongation` is checked across the band and beyond.
#[test]
fn a_spring_broken_in_compression_keeps_its_force() {
    let model = test_model(4.0, 4.0, 3, 10e6, 10e6);
    let band = contact_band(&model, &model.springs[0]);
    for depth in [1.5, 0.1] {
        let mut state = MechState::initial(&model);
        for s in [0, 1] {
            state.springs[s].g_offset = -depth * band;
        }
        let bonded = [0, 1].map(|s| {
            let (g, sh) = spring_kinematics(&model, &state, &state.u, s);
            spring_law(&model, &state, s, g, sh)
        });
        state.precut_where(&model, |k| k == 0);
        for s in [0, 1] {
            let (g, sh) = spring_kinematics(&model, &state, &state.u, s);
            let broken = spring_law(&model, &state, s, g, sh);
            assert!(matches!(broken.2, Regime::Stick | Regime::Slip));
            let before = bonded[s].0;
            assert!(
                (broken.0 - before).abs() <= 1e-12 * before.abs(),
                "depth {depth} δ, spring {s}: {before} → {}",
                broken.0
            );
        }
    }
    let kn = model.springs[0].kn;
    for i in 1..=200 {
        let g = -3.0 * band * f64::from(i) / 200.0;
        let back = contact_elongation(kn, contact_force(kn, g, band), band);
        assert!((back - g).abs() <= 1e-9 * band, "g = {g}: {back}");
    }
}

/// The rounded friction law is continuous with a continuous slope across both ends of
/// its corner, its derivatives match central differences (1e-6 relative: the step is
/// 1e-7 of the limit on a quadratic), it equals Coulomb friction outside the corner and
/// stays within δL/4 of it inside.
#[test]
fn rounded_friction_is_c1_and_close_to_coulomb() {
    let (limit, delta) = (4e5, 0.05);
    let mag = |a: f64, l: f64| friction_force(a, l, delta).force;
    let h = 1e-7 * limit;
    let mut worst = 0.0f64;
    for i in 0..=400 {
        let a = limit * (0.8 + 0.4 * f64::from(i) / 400.0);
        let f = friction_force(a, limit, delta);
        let coulomb = a.min(limit);
        assert!(
            f.force <= coulomb + 1e-9 && coulomb - f.force <= 0.25 * delta * limit * (1.0 + 1e-12)
        );
        worst = worst.max(coulomb - f.force);
        let fd_a = (mag(a + h, limit) - mag(a - h, limit)) / (2.0 * h);
        let fd_l = (mag(a, limit + h) - mag(a, limit - h)) / (2.0 * h);
        assert!(
            (fd_a - f.d_trial).abs() < 1e-6,
            "a = {a}: {fd_a} vs {}",
            f.d_trial
        );
        assert!(
            (fd_l - f.d_limit).abs() < 1e-6,
            "a = {a}: {fd_l} vs {}",
            f.d_limit
        );
        if a < (1.0 - delta) * limit || a > (1.0 + delta) * limit {
            assert_eq!(f.force, coulomb);
        }
    }
    assert!(
        (worst - 0.25 * delta * limit).abs() < 1e-3 * limit,
        "largest gap at a = L"
    );
    // Sign follows the trial force; δ = 0 is plain Coulomb.
    assert_eq!(friction_force(-5e5, limit, delta).force, -limit);
    assert_eq!(friction_force(3.99e5, limit, 0.0).force, 3.99e5);
    assert_eq!(friction_force(4.01e5, limit, 0.0).force, limit);
}

fn zone(kn: f64, g_on: f64, gc: f64, area: f64) -> CohesiveZone {
    let f0 = kn * g_on;
    CohesiveZone {
        onset_force: f0,
        onset_opening: g_on,
        critical_opening: 2.0 * gc * area / f0,
        max_opening: g_on,
    }
}

#[test]
fn cohesive_work_of_separation_is_the_fracture_energy() {
    // k_n, onset opening, G_c (J/m²), spring area (m): the work of a monotonic
    // separation to beyond g_c must be G_c · A (trapezoid rule, 1e-6).
    let (kn, g_on, gc, area) = (2.5e13, 4e-8, 50.0, 0.25);
    let mut cz = zone(kn, g_on, gc, area);
    let n = 200_000;
    let g_end = 1.2 * cz.critical_opening;
    let mut work = 0.0;
    let mut prev = 0.0;
    for i in 1..=n {
        let g = g_end * i as f64 / n as f64;
        if g > cz.max_opening {
            cz.max_opening = g.min(cz.critical_opening);
        }
        let f = if g <= g_on {
            kn * g
        } else if g >= cz.critical_opening {
            0.0
        } else {
            cz.normal(kn, g).0
        };
        work += 0.5 * (prev + f) * g_end / n as f64;
        prev = f;
    }
    assert!(
        (work - gc * area).abs() <= 1e-6 * gc * area,
        "work {work} vs {}",
        gc * area
    );
    cz.max_opening = cz.critical_opening;
    assert_eq!(cz.normal(kn, 1.1 * cz.critical_opening).0, 0.0);
}

#[test]
fn cohesive_damage_is_irreversible() {
    let (kn, g_on) = (1e12, 1e-6);
    let mut cz = zone(kn, g_on, 10.0, 0.5);
    let g1 = 0.5 * (g_on + cz.critical_opening);
    assert_eq!(cz.normal(kn, g1).2, Regime::Softening);
    cz.max_opening = g1;
    let f1 = cz.softening_force(g1);
    assert!(f1 < cz.onset_force && f1 > 0.0);
    assert!((cz.normal(kn, g1).0 - f1).abs() <= 1e-12 * f1);
    // Unloading follows the secant through the origin.
    let (f, _, r) = cz.normal(kn, 0.5 * g1);
    assert_eq!(r, Regime::Cohesive);
    assert!((f - 0.5 * f1).abs() <= 1e-12 * f1);
    // Compression gets the full contact penalty.
    assert_eq!(cz.normal(kn, -1e-9).0, -kn * 1e-9);
}
