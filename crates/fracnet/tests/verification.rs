//! Verification tier: every case of `fracnet verify` against its analytical reference
//! (see `fracnet::verify` for each tolerance and its reason). Run in release:
//! `cargo test --release --test verification`.

use fracnet::verify::{run_case, Check};

fn check_case(name: &str) {
    check_checks(
        name,
        run_case(name).unwrap_or_else(|e| panic!("case {name} could not run: {e}")),
    );
}

fn check_checks(name: &str, checks: Vec<Check>) {
    assert!(!checks.is_empty(), "case {name} produced no checks");
    for c in &checks {
        println!("{c}");
    }
    let failed: Vec<&Check> = checks.iter().filter(|c| !c.pass).collect();
    assert!(
        failed.is_empty(),
        "{name}: {} checks failed: {failed:#?}",
        failed.len()
    );
}

#[test]
fn patch() {
    check_case("patch");
}

#[test]
fn sneddon() {
    check_case("sneddon");
}

#[test]
fn tensile_strength() {
    check_case("tensile_strength");
}

#[test]
fn shear_slip() {
    check_case("shear_slip");
}

#[test]
fn force_fd() {
    check_case("force_fd");
}

/// With cohesive zones ahead of the tips of a pressurised crack (linear softening), the
/// implicit solver's secant iterations and dynamic relaxation must reach the same
/// state after the same solve/commit rounds: max |u_DR − u_implicit| ≤ 1e-4 · max |u|
/// (the DR force tolerance of 1e-7 gives about 1e-5), with some springs softened past onset.
#[test]
fn cohesive_zones_agree_between_solvers() {
    use fracnet::mechanics::*;
    use fracnet::verify::sneddon_model;
    let (mut model, mut state, mut loads, _) = sneddon_model(8, SolverKind::Implicit).unwrap();
    // Net pressure 3 MPa over the 5 MPa closure stress; a weak matrix so that the tips
    // reach their strength; G_c large enough (K_Ic ≈ 10 MPa·m^0.5) for a stable zone.
    for fp in &mut loads.face_pressure {
        fp.1 = [8e6, 8e6];
    }
    model.strengths.iter_mut().for_each(|s| {
        if s.tensile_strength > 1e9 {
            *s = InterfaceStrength::new(0.6e6, 5e6, 30.0);
        }
    });
    let gc = 2000.0;
    Solver::new(SolverKind::Implicit)
        .solve(&model, &mut state, &loads)
        .unwrap();
    let over = check_failure(&model, &state);
    assert!(!over.is_empty(), "the tips should reach their strength");
    for o in &over {
        apply_failure(&model, &mut state, o, Some(gc), 0.0);
    }
    // A little more pressure pushes the zones onto their softening branch.
    for fp in &mut loads.face_pressure {
        fp.1 = [8.3e6, 8.3e6];
    }
    let mut results = Vec::new();
    for kind in [SolverKind::Implicit, SolverKind::DynamicRelaxation] {
        let mut st = state.clone();
        // Two solve/commit rounds of the sequentially linear scheme: each round is the
        // same linear problem for both solvers.
        let mut solver = Solver::new(kind);
        for _ in 0..2 {
            solver.solve(&model, &mut st, &loads).unwrap();
            commit(&model, &mut st, 0.0);
        }
        results.push(st);
    }
    let softening = (0..model.springs.len())
        .filter(|&s| {
            let (g, sh) = spring_kinematics(&model, &results[0], &results[0].u, s);
            let _ = spring_law(&model, &results[0], s, g, sh);
            results[0].springs[s]
                .cohesive
                .as_deref()
                .is_some_and(|c| c.max_opening > c.onset_opening * (1.0 + 1e-6))
                && g > 0.0
        })
        .count();
    assert!(softening > 0, "some springs must be softening");
    let umax = results[0].u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let diff = results[0]
        .u
        .iter()
        .zip(&results[1].u)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    println!(
        "cohesive: {} zones, {softening} springs softening, max |Δu| / max |u| = {:.3e}",
        over.len(),
        diff / umax
    );
    assert!(diff <= 1e-4 * umax, "solvers differ: {:.3e}", diff / umax);
}

/// The M-vertex case (implicit mechanics, the monolithic Newton, h = 0.5 and 0.25 m):
/// every check gated — half-length (5 %), inlet opening (10 %), inlet net pressure (15 %)
/// over the last half at h = 0.25 m, volume balance (1e-6) at both sizes, the errors
/// falling with h (measured with at least 200 steps: 2.8 %, 1.9 %, 2.3 %; ratio 0.18).
#[test]
fn kgd_viscosity() {
    check_case("kgd_viscosity");
}

/// The M-vertex case on the nested Newton (`coupled_newton = "nested"`), which stays a
/// setting: the same checks (measured: 2.6 %, 2.4 %, 2.9 %; ratio 0.19).
#[test]
fn kgd_viscosity_on_the_nested_newton() {
    let solver = fracnet::verify::CoupledSolver {
        newton: fracnet::coupling::CoupledNewton::Nested,
        ..Default::default()
    };
    let checks = fracnet::verify::run_case_with("kgd_viscosity", solver)
        .unwrap_or_else(|e| panic!("nested kgd_viscosity could not run: {e}"));
    check_checks("kgd_viscosity (nested)", checks);
}

#[test]
fn kgd_toughness() {
    check_case("kgd_toughness");
}

#[test]
fn carter_leakoff() {
    check_case("carter_leakoff");
}

/// Leak-off-dominated KGD (h = 0.5 m, 200 s of pumping, about 1 minute of wall time): half-length at the end
/// within 10 % of Q0 √t / (π C') (measured −6.7 %, the front moving by whole elements),
/// fluid efficiency ≤ 0.15 (0.09), volume balance 1e-6.
#[test]
fn leakoff_dominated() {
    check_case("leakoff_dominated");
}

#[test]
fn layered_equilibrium() {
    check_case("layered_equilibrium");
}

#[test]
fn containment() {
    check_case("containment");
}

#[test]
fn gravity() {
    check_case("gravity");
}

#[test]
fn dilation() {
    check_case("dilation");
}
