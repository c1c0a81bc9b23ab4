//! A hydraulic fracture meeting natural fractures (dissertation section 5.2, Table 6,
//! `scenarios/nf_interaction.toml`), checked against the dissertation's finding for Fig. 33:
//! at a small approach angle and stress difference the fracture opens the natural fractures
//! it meets (it turns along them), at a larger angle and stress difference it crosses them.
//! The scenario's 60 s of pumping (the fracture reaches the natural fractures, 12–15 m
//! from the well, after 40–50 s), the two cases side by side: about 40 s of wall time on
//! 2 cores.
//!
//! Qualitative, as the dissertation's result is: the test fails if the opened and crossed
//! counts change class, not on their lengths.

use fracnet::driver::ScenarioRun;
use fracnet::scenario::Scenario;
use std::path::Path;

const SCENARIO: &str = include_str!("../../../scenarios/nf_interaction.toml");

/// The scenario's fractures turned to 60° from the fracture path, σ_H − σ_h = 20 MPa.
fn large_angle() -> String {
    let text = SCENARIO
        .replace("syy = \"43.9 MPa\"", "syy = \"60.9 MPa\"")
        .replace("from = [42.5, 52.0]", "from = [37.01, 57.5]")
        .replace("to = [57.5, 78.0]", "to = [62.99, 72.5]")
        .replace("from = [42.5, 48.0]", "from = [37.01, 42.5]")
        .replace("to = [57.5, 22.0]", "to = [62.99, 27.5]");
    assert_eq!(
        text.matches("37.01").count(),
        2,
        "the scenario's fractures moved"
    );
    text
}

/// (opened, crossed) at the end of the scenario's pumping.
fn outcomes(text: &str) -> (usize, usize) {
    let s = Scenario::from_str(text, "nf_interaction.toml").unwrap();
    let mut r = ScenarioRun::new(&s).unwrap();
    while !r.finished() {
        r.step().unwrap();
    }
    assert!(r.sim.balance_error() <= 1e-6);
    let o = r.natural_fracture_outcomes();
    (
        o.iter().filter(|o| o.opened).count(),
        o.iter().filter(|o| o.crossed).count(),
    )
}

#[test]
fn small_angles_open_natural_fractures_large_angles_cross_them() {
    assert!(Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/nf_interaction.toml")
        .exists());
    let large = large_angle();
    let (small, large) = std::thread::scope(|scope| {
        let a = scope.spawn(|| outcomes(SCENARIO));
        let b = scope.spawn(|| outcomes(&large));
        (a.join().unwrap(), b.join().unwrap())
    });
    assert_eq!(small, (2, 0), "30°, 3 MPa: (opened, crossed)");
    assert!(large.1 >= 1, "60°, 20 MPa: (opened, crossed) = {large:?}");
}

/// Section 5.3's three clusters at 0.9 Pa s (`scenarios/nf_multicluster.toml`, the
/// study's "viscosity 0.9 Pa s" case) pumped for 40 s: at t = 21.475 s the mechanics
/// solve of the step after an interface broke stalls at every Δt down to the smallest
/// (by C2, a triangle between two sliding faces: Newton corrections nearly free in shear
/// that find no decrease), and before the step's relaxed retry
/// (`ImplicitSolver::set_relaxation`) the run stopped there. (Over the study's 60 s the
/// steps fall otherwise and the stall comes at 24.775 s.) With it the run completes,
/// with the volume balanced as in every other step. About 14 s of wall time on 2 cores.
/// The relaxed retry is the nested Newton's (`coupled_newton = "nested"`); on the
/// monolithic Newton the case completes with no retry but Δt cuts.
#[test]
fn the_viscous_three_cluster_case_passes_its_stalled_mechanics_step() {
    assert!(!include_str!("../../../scenarios/nf_multicluster.toml").contains("[solver]"));
    let text = (include_str!("../../../scenarios/nf_multicluster.toml").to_owned()
        + "\n[solver]\ncoupled_newton = \"nested\"\n")
        .replace("viscosity = \"0.009 Pa s\"", "viscosity = \"0.9 Pa s\"")
        .replace("duration = \"60 s\"", "duration = \"40 s\"");
    assert_eq!(
        text.matches("0.9 Pa s").count(),
        1,
        "the scenario's viscosity moved"
    );
    assert_eq!(
        text.matches("\"40 s\"").count(),
        1,
        "the scenario's schedule moved"
    );
    let s = Scenario::from_str(&text, "nf_multicluster.toml").unwrap();
    let mut r = ScenarioRun::new(&s).unwrap();
    while !r.finished() {
        r.step().unwrap();
    }
    assert!(
        r.counters.relax_retries >= 1,
        "the case no longer reaches a stalled mechanics step: the test has lost its subject"
    );
    assert!(
        r.sim.balance_error() <= 1e-9,
        "balance {:e}",
        r.sim.balance_error()
    );
}
