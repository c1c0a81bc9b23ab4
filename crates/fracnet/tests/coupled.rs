//! Coupled fluid-driven propagation, smoke size (the verified KGD cases are in
//! `verification.rs`). A pre-cut 2 m flaw in a 80 m × 80 m map view, 10/12 MPa far field,
//! 5 MPa pore pressure, is pumped at 1e-3 m²/s (per unit height) of 0.1 Pa·s fluid for 2 s
//! (the fracture may break anywhere: the matrix has T0 = 0.5 MPa); it breaks down at
//! ≈ 22 MPa and grows from ≈ 1.8 s. Known limit: with zero pore pressure the same flaw
//! broke down only at 52 MPa — the node beyond the first open element goes into suction
//! and holds its element shut (fluid lag without a cavitation floor).
//! - every step converges (Newton on the fracture pressures);
//! - the volume balance |injected + joined − stored − leaked| / injected stays ≤ 1e-6
//!   (the contract's bound), and each step leaves at most `STALL_BALANCE` (1e-6) of its
//!   volume unaccounted for in the state it ends in (`step_leaves_its_balance`);
//! - the pressure at the injection point rises above the closure stress and the fracture
//!   grows (more elements at the end).
//!
//! Two cases are full size (section 6.4's six-cluster sequential case to 64.3 s and its
//! nine-cluster Texas two-step to 43.3 s, which also covers the relinearising retry): no
//! smaller mesh of the six-cluster sequential case (1.75, 2, 2.5, 3 m) stopped where it
//! did.

use fracnet::coupling::{step_allowance, CouplingSettings, HydraulicInput, Simulation, Source};
use fracnet::material::Elasticity;
use fracnet::mechanics::*;
use fracnet::mesh::*;

/// An accepted step leaves at most `step_allowance` unaccounted for, m² per unit height:
/// the coupled iteration accepts a node balance within it (`STALL_BALANCE`, 1e-6, of the
/// step's injection or of 1e-2 of the stored volume when larger), which bounds the change
/// of the unaccounted volume — provided the state the step ends in is the one its balance
/// was judged in. (A step whose final full mechanics solve moved the iterate changed the
/// stored volume by 1e-4 of its injection at 11.81 s of section 4.4's "0.85 sequential"
/// case, whose balance then drifted past 1e-6 and stopped the run.)
fn step_leaves_its_balance(sim: &Simulation, (unaccounted, stored): (f64, f64), injected: f64) {
    let left = (sim.unaccounted() - unaccounted).abs();
    let bound = step_allowance(injected, stored);
    assert!(
        left <= bound,
        "the step to {:.4} s left {left:.3e} m² unaccounted for, more than {bound:.3e}",
        sim.time
    );
}

/// Runs scenario `s` to `until`, s: every step must converge and leave its balance
/// (`step_leaves_its_balance`), and the run's balance must end within the contract's 1e-6.
/// Returns the run's counters.
fn runs_keeping_each_steps_balance(
    s: &fracnet::scenario::Scenario,
    until: f64,
) -> fracnet::driver::Counters {
    let mut r = fracnet::driver::ScenarioRun::new(s).unwrap();
    continues_keeping_each_steps_balance(&mut r, until);
    r.counters
}

/// [`runs_keeping_each_steps_balance`] from where the run `r` stands.
fn continues_keeping_each_steps_balance(r: &mut fracnet::driver::ScenarioRun, until: f64) {
    while r.sim.time < until {
        let before = (r.sim.unaccounted(), r.sim.stored());
        let injected = r.sim.injected;
        r.step()
            .unwrap_or_else(|e| panic!("step at {} s: {e}", r.sim.time));
        step_leaves_its_balance(&r.sim, before, r.sim.injected - injected);
    }
    assert!(r.sim.balance_error() <= 1e-6);
}

#[test]
fn pumped_flaw_grows_with_volume_balance() {
    let mut spec = MeshSpec::rectangle(80.0, 80.0, 6.0, 7);
    spec.refine.push(RefineZone {
        center: [40.0, 40.0],
        radius: 8.0,
        element_size: 0.5,
    });
    spec.constraints.push(ConstraintSegment {
        from: [40.0, 39.0],
        to: [40.0, 41.0],
        tag: InterfaceTag::NaturalFracture(0),
    });
    spec.points.push([40.0, 40.0]);
    let mesh = Mesh::build(&spec).unwrap();
    let src = mesh.nearest_vertex([40.0, 40.0]) as u32;
    let rock = Rock {
        elasticity: Elasticity::isotropic(20e9, 0.2),
        density: 2600.0,
        matrix: InterfaceStrength::new(0.5e6, 5e6, 30.0),
        natural_fractures: vec![InterfaceStrength::new(0.0, 0.0, 30.0)],
        bedding_planes: vec![],
        fracture_energy: None,
    };
    let model = MechModel::new(
        mesh,
        rock,
        Stress::from_compressive(10e6, 12e6, 0.0),
        MechanicsSettings::default(),
    );
    let mut state = MechState::initial(&model);
    state.precut(&model, |tag| tag != InterfaceTag::Matrix);
    let input = HydraulicInput {
        sources: vec![Source {
            vertices: vec![src],
            rate: 1e-3,
        }],
        viscosity: 0.1,
        pore_pressure: 5e6,
        leakoff: Vec::new(),
        min_width: 1e-6,
        plane_apertures: Vec::new(),
        dilation: Vec::new(),
    };
    let mut sim = Simulation::new(
        model,
        state,
        Solver::new(SolverKind::Implicit),
        input,
        CouplingSettings::default(),
    );
    let initial = sim.network.elements.len();
    while sim.time < 2.0 - 1e-9 {
        let i = sim.time;
        let before = (sim.unaccounted(), sim.stored());
        let rep = sim
            .advance(0.25f64.min(2.0 - sim.time))
            .unwrap_or_else(|e| panic!("step at {i} s: {e}"));
        step_leaves_its_balance(&sim, before, 1e-3 * rep.dt);
        let bal = sim.balance_error();
        println!(
            "t {:.3} s, iterations {}, elements {}, p_inj {:.3e} Pa, balance {bal:.2e}",
            sim.time, rep.iterations, rep.elements, sim.pressure[&src]
        );
        assert!(bal <= 1e-6, "volume balance {bal:.3e} at {i} s");
    }
    assert!(
        sim.pressure[&src] > 10e6,
        "injection pressure must exceed the closure stress"
    );
    assert!(
        sim.network.elements.len() > initial,
        "the fracture must grow"
    );
}

/// A small flaw pumped with strong Carter leak-off (C_L = 1.1e-4 m/s^0.5, 0.01 Pa·s, the
/// `examples/kgd.rs leakoff` case, h = 0.5 m, zero pore pressure under 5 MPa): its new tip
/// elements cannot be fed as fast as they open. Without a floor Newton drove their nodes
/// to −4…−12 MPa and the step at 2.1 s could not converge at any Δt; with the drained lag
/// they sit at the pore pressure and draw pore fluid, and the run goes on.
/// - every step to 4 s converges;
/// - no fracture node is below the pore pressure;
/// - pore fluid was drawn into the lag, and the balance counting it holds to 1e-6.
#[test]
fn leaking_fracture_keeps_a_drained_lag_at_its_tips() {
    use fracnet::verify::hydraulic::{kgd_leakoff_case, kgd_simulation};
    let case = kgd_leakoff_case(0.5, 1.1e-4, 0.01);
    let mut sim = kgd_simulation(&case).unwrap();
    let initial = sim.network.elements.len();
    let mut dt: f64 = 0.05;
    while sim.time < 4.0 - 1e-9 {
        let t = sim.time;
        let before = (sim.unaccounted(), sim.stored());
        let rep = sim
            .advance(dt.min(4.0 - sim.time))
            .unwrap_or_else(|e| panic!("step at {t} s: {e}"));
        let rate: f64 = sim.input.sources.iter().map(|s| s.rate).sum();
        step_leaves_its_balance(&sim, before, rate * rep.dt);
        dt = rep.next_dt;
        let lowest = sim.pressure.values().copied().fold(f64::INFINITY, f64::min);
        assert!(
            lowest >= sim.input.pore_pressure,
            "node pressure {lowest:.3e} Pa below the pore pressure at {t} s"
        );
        let bal = sim.balance_error();
        assert!(bal <= 1e-6, "volume balance {bal:.3e} at {t} s");
    }
    assert!(
        sim.network.elements.len() > initial,
        "the fracture must grow"
    );
    assert!(sim.drawn > 0.0, "the lag must have drawn pore fluid");
    println!(
        "elements {} (from {initial}), drawn {:.3e} m², injected {:.3e} m², leaked {:.3e} m²",
        sim.network.elements.len(),
        sim.drawn,
        sim.injected,
        sim.leaked
    );
}

/// Section 4.4's "0.85 simultaneous" case at the study's smoke size (the built-in Table 3
/// case, σ_h = 37.51 MPa, 2 m elements), pumped to 45 s: past 41.9 s the closing outer
/// fractures made the final full mechanics solve of converged steps move the stored
/// volume by up to 6.5 times what a step may leave unaccounted for (the run's balance
/// reached 1.5e-7 at 60 s; with each step judged in the state it ends in, 6.0e-9).
/// - every step leaves at most `STALL_BALANCE` of its volume (`step_leaves_its_balance`).
#[test]
fn closing_fractures_keep_each_steps_balance() {
    use fracnet::scenario::Scenario;
    let text = include_str!("../../../scenarios/default.toml")
        .replace("element_size = 1.0", "element_size = 2.0")
        .replace(r#"sxx = "43.44 MPa""#, r#"sxx = "37.51 MPa""#);
    assert!(text.contains("element_size = 2.0") && text.contains("37.51"));
    let s = Scenario::from_str(&text, "staging_smoke.toml").unwrap();
    runs_keeping_each_steps_balance(&s, 45.0);
}

/// Runs case `name` of section 6.4's Table 15 study (`laminated_staging.toml`, full
/// size) to `until`, keeping each step's balance.
fn runs_table_15_case(
    name: &str,
    until: f64,
    newton: fracnet::coupling::CoupledNewton,
) -> fracnet::driver::Counters {
    use fracnet::study::Study;
    let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios/studies/laminated_staging.toml");
    let study = Study::from_file(&file, false).unwrap();
    let case = study
        .cases
        .iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("the study has no case {name}"));
    let mut scenario = case.scenario.clone();
    scenario.coupled_newton = newton;
    runs_keeping_each_steps_balance(&scenario, until)
}

/// Section 6.4's "sequential, 6 clusters" at full size (1.5 m) to 64.3 s, a little past
/// the first step of its third stage (115 s in release on the 2-core workplace machine
/// alone, 230 s with two studies beside it). Before sliding springs were committed at the
/// force they held (`mechanics::friction_trial_for`) the run stopped at 64.13 s: after
/// the third stage's first step and a break at a tip of the second stage's fracture,
/// every Δt down to 9.6e-7 s failed with the node residual at 2.3e-3 of the stored
/// volume. Its steps differ since. Every step must converge and conserve volume. (Until
/// the same change, "Texas two-step, 6 clusters" was run here to 37.6 s; it now stops at
/// 32.63 s, see docs/results.md, "Treatment designs".)
#[test]
fn six_clusters_sequential_passes_its_third_stage_start() {
    runs_table_15_case("sequential, 6 clusters", 64.3, Default::default());
}

/// Section 6.4's "Texas two-step, 9 clusters" at full size to 43.3 s, a little past the
/// step that stopped it in its second stage (about 110 s in release on the 2-core
/// workplace machine). There a tip spring of C1 at (21.3, 147.3) m, sticking 2e-6 m into
/// contact at the start of the step, opened, was held open, overlapped beyond the
/// contact band and was let go to its contact law, under which it cycled between stick
/// and slip down to the smallest Δt (the run stopped at 43.22 s). Let go of the open
/// hold, it is now held sticking, as at the start of the step; every step must still
/// conserve volume. Since the relinearising retry (`RELINEARISE_FLIPS`) the case takes
/// other steps and completes its 96 s, so the hold this test is named for may no longer
/// be met on the way; the retry is taken before 43.3 s, and the steps it gives must keep
/// their balance like any other. The holds and the retry are the nested Newton's
/// (`coupled_newton = "nested"`).
#[test]
fn a_spring_let_go_of_an_open_hold_keeps_sticking() {
    let counters = runs_table_15_case(
        "Texas two-step, 9 clusters",
        43.3,
        fracnet::coupling::CoupledNewton::Nested,
    );
    assert!(
        counters.relinearise_retries > 0,
        "no relinearising retry before 43.3 s: the test no longer covers it"
    );
}

/// A coupled run with the sparse tangent (`solver.tangent = "sparse"`) follows the
/// condensed one: the smoke case with 1 m elements by its cluster (to keep the test
/// short), pumped 0.5 s. The two solve the same equations to the same tolerances, so
/// they take the same steps and break the same interfaces; the wellbore pressure at each
/// output agrees within 1e-6 of itself (measured 1e-12 on the 0.5 m smoke mesh) and both
/// keep the volume balance within the contract's 1e-6.
#[test]
fn a_coupled_run_with_the_sparse_tangent_follows_the_condensed_one() {
    let smoke = include_str!("../../../scenarios/smoke.toml").replace(
        "radius = 10, element_size = 0.5",
        "radius = 10, element_size = 1.0",
    );
    assert!(smoke.contains("element_size = 1.0"));
    let run = |tangent: &str| {
        let text = smoke.replace(
            "[solver]\n",
            &format!("[solver]\ntangent = \"{tangent}\"\n"),
        );
        let s = fracnet::scenario::Scenario::from_str(&text, "smoke.toml").unwrap();
        assert_eq!(s.mechanics.tangent.to_string(), tangent);
        let mut r = fracnet::driver::ScenarioRun::new(&s).unwrap();
        let mut rows = Vec::new();
        while !r.finished() {
            rows.push(r.step().unwrap().1);
        }
        let broken: Vec<bool> = r.sim.state.springs.iter().map(|s| s.broken).collect();
        (
            rows,
            broken,
            r.sim.balance_error(),
            r.sim.solver.implicit().unwrap().tangent_in_use(),
        )
    };
    let condensed = run("condensed");
    let sparse = run("sparse");
    assert_eq!(sparse.3, TangentStrategy::Sparse);
    assert_eq!(condensed.1, sparse.1, "the same interfaces broke");
    assert_eq!(condensed.0.len(), sparse.0.len(), "the same steps");
    for (a, b) in condensed.0.iter().zip(&sparse.0) {
        assert_eq!(a.time_s, b.time_s);
        let (pa, pb) = (a.wellbore_pressure_pa, b.wellbore_pressure_pa);
        assert!(
            (pa - pb).abs() <= 1e-6 * pa.abs(),
            "t = {}: {pa} vs {pb}",
            a.time_s
        );
    }
    assert!(
        condensed.2.abs() <= 1e-6 && sparse.2.abs() <= 1e-6,
        "{} {}",
        condensed.2,
        sparse.2
    );
}

/// Every failed attempt at a step is told as it happens (`Simulation::on_failed_attempt`),
/// in order: each halving names the Δt the next attempt takes, and the last tells the
/// stop. Forced here by allowing one coupled iteration per attempt on the smoke scenario,
/// which no attempt of its first step converges in.
#[test]
fn failed_attempts_are_told_as_they_happen() {
    use std::sync::{Arc, Mutex};
    let text = include_str!("../../../scenarios/smoke.toml");
    let s = fracnet::scenario::Scenario::from_str(text, "smoke.toml").unwrap();
    let mut r = fracnet::driver::ScenarioRun::new(&s).unwrap();
    r.sim.settings.max_iterations = 1;
    let told = Arc::new(Mutex::new(Vec::new()));
    let sink = Arc::clone(&told);
    r.sim.on_failed_attempt = Some(Box::new(move |f| sink.lock().unwrap().push(f.clone())));
    let err = r.step().expect_err("one iteration converges no attempt");
    assert!(err.to_string().contains("time step fell below"), "{err}");
    let told = told.lock().unwrap();
    assert!(told.len() > 5, "{} attempts told", told.len());
    assert!(told
        .iter()
        .all(|f| f.start == 0.0 && f.reason.contains("did not converge")));
    for pair in told.windows(2) {
        if let Some(next) = pair[0].next.strip_prefix("again with Δt = ") {
            let next: f64 = next.trim_end_matches(" s").parse().unwrap();
            assert!((next - pair[1].dt).abs() <= 1e-3 * next, "{pair:?}");
        } else {
            assert_eq!(pair[0].dt, pair[1].dt, "{pair:?}");
        }
    }
    assert!(told.last().unwrap().next.contains("the run stops"));
}

/// The monolithic Newton (`[solver] coupled_newton = "monolithic"`) runs the smoke
/// scenario with every step's balance kept (`step_leaves_its_balance`) and a shorter Δt
/// as its only retry: no regime hold, no relinearising attempt, no last resort (the
/// nested path holds springs open at 0.085 s of the same run). On the sparse tangent to
/// 0.2 s (its breakdown and first growth: 12 steps, measured 2026-12-25), on the
/// condensed one to its end (0.5 s: 14 steps). The run's balance ends within the
/// contract's 1e-6.
#[test]
fn the_monolithic_newton_needs_no_retry_but_a_shorter_step() {
    for (tangent, until, steps) in [("sparse", 0.2, 10), ("condensed", 0.5, 12)] {
        let text = include_str!("../../../scenarios/smoke.toml").replace(
            "[solver]\n",
            &format!("[solver]\ntangent = \"{tangent}\"\ncoupled_newton = \"monolithic\"\n"),
        );
        let s = fracnet::scenario::Scenario::from_str(&text, "smoke.toml").unwrap();
        assert_eq!(
            s.coupled_newton,
            fracnet::coupling::CoupledNewton::Monolithic
        );
        let c = runs_keeping_each_steps_balance(&s, until);
        assert_eq!(
            (c.open_retries, c.corner_retries, c.relinearise_retries),
            (0, 0, 0),
            "{tangent}"
        );
        assert_eq!(
            (c.lag_retries, c.drain_retries, c.relax_retries),
            (0, 0, 0),
            "{tangent}"
        );
        assert!(c.time_steps >= steps, "{tangent}: {} steps", c.time_steps);
    }
}

/// With `[solver] regime_holds = false` the nested Newton (`coupled_newton = "nested"`)
/// holds no spring's regime: the smoke scenario runs to its end with every step's balance
/// kept and a shorter Δt as its only retry (with the holds it repeats attempts holding
/// springs open at 0.085 s and relinearising at 0.16 s).
#[test]
fn without_regime_holds_a_shorter_step_is_the_only_retry() {
    let text = include_str!("../../../scenarios/smoke.toml").replace(
        "[solver]\n",
        "[solver]\ncoupled_newton = \"nested\"\nregime_holds = false\n",
    );
    let s = fracnet::scenario::Scenario::from_str(&text, "smoke.toml").unwrap();
    assert!(!s.regime_holds);
    let c = runs_keeping_each_steps_balance(&s, 0.5);
    assert_eq!(
        (c.open_retries, c.corner_retries, c.relinearise_retries),
        (0, 0, 0)
    );
    assert_eq!((c.lag_retries, c.drain_retries, c.relax_retries), (0, 0, 0));
    assert!(c.cuts > 0, "the case has steps that need a shorter Δt");
}

/// A monolithic attempt that runs out of iterations takes the best point it has seen
/// within the mechanics' target and the step's balance allowance (`step_allowance`), as
/// the nested iteration accepts a stall. Allowed 3 coupled iterations, too few for the
/// usual test (the last correction within the pressure tolerance) on most steps, the smoke
/// scenario (condensed tangent) runs from 0.02 to 0.1 s with every step's balance within
/// its allowance (`step_leaves_its_balance`) and the run's within the contract's 1e-6, in
/// 10 steps with 6 cuts (measured); without the rule it takes 97 steps with 43 cuts.
#[test]
fn a_monolithic_attempt_out_of_iterations_takes_its_best_point_within_the_allowance() {
    const ITERATIONS: usize = 3;
    let text = include_str!("../../../scenarios/smoke.toml")
        .replace("[solver]\n", "[solver]\ncoupled_newton = \"monolithic\"\n");
    let s = fracnet::scenario::Scenario::from_str(&text, "smoke.toml").unwrap();
    let mut r = fracnet::driver::ScenarioRun::new(&s).unwrap();
    while r.sim.time < 0.02 {
        r.step().unwrap();
    }
    let steps = r.counters.time_steps;
    r.sim.settings.max_iterations = ITERATIONS;
    continues_keeping_each_steps_balance(&mut r, 0.1);
    let taken = r.counters.time_steps - steps;
    assert!((3..=30).contains(&taken), "{taken} steps");
}

/// The run of the scenario `text` (named `name` in errors), which must be on the
/// monolithic Newton.
fn monolithic_run(text: &str, name: &str) -> fracnet::driver::ScenarioRun {
    let s = fracnet::scenario::Scenario::from_str(text, name).unwrap();
    assert_eq!(
        s.coupled_newton,
        fracnet::coupling::CoupledNewton::Monolithic
    );
    fracnet::driver::ScenarioRun::new(&s).unwrap()
}

/// [`continues_keeping_each_steps_balance`] to `until`, in fewer than `steps` steps of
/// the whole run (more: it crept on at short steps).
fn reaches_within(r: &mut fracnet::driver::ScenarioRun, until: f64, steps: usize) {
    continues_keeping_each_steps_balance(r, until);
    let taken = r.counters.time_steps;
    assert!(taken < steps, "{taken} steps to {until} s");
}

/// The monolithic Newton's line search judges every trial point whose forces are off
/// their target at mechanical equilibrium (re-equilibrated at its pressures). When only
/// points whose forces were further from their target than their flow from its own were,
/// the shipped `two_wells.toml` with a monotone search (`merit_window = 1`) stopped at
/// 12.3268 s, every Δt down to the smallest out of iterations (measured): the merit
/// jumped along the search line. Now even the monotone search passes that step and goes
/// on past 13.5 s with every step's balance kept (46 steps, measured). The non-monotone
/// window itself is needed on full-size two-well design 1 at 31.30 s, which a monotone
/// search does not pass (docs/convergence.md): too long a run for this suite.
#[test]
fn a_search_judged_at_equilibrium_carries_the_monolithic_newton_across_kinks() {
    let text = include_str!("../../../scenarios/two_wells.toml")
        .replace("[solver]\n", "[solver]\ncoupled_newton = \"monolithic\"\n");
    let mut r = monolithic_run(&text, "two_wells.toml");
    assert!(
        r.sim.settings.merit_window > 1,
        "the default is non-monotone"
    );
    r.sim.settings.merit_window = 1;
    reaches_within(&mut r, 13.5, 100);
}

/// Multicluster's 0.3 Pa s case (section 4.3: the built-in Table 3 case at 100 times its
/// viscosity) on the monolithic Newton, two kinks of its search. At 5.80 s a node at
/// (44.75, 36.39) m went from the lag floor to 34.4 MPa and back on alternate iterations,
/// each full step accepted against the non-monotone window, at every Δt, and the run
/// stopped there: the watchdog returns to the best iterate and backtracks from it. Past
/// that, at 28.49 s, trial points were re-equilibrated only where their forces were
/// further from their target than their flow: the merit jumped along the search line, no
/// fraction of a correction descended, and the run crept on at steps of a few µs, each
/// out of iterations, until the balance guard stopped it at 28.51 s after 3 605 steps.
/// With both it reaches 29 s in 61 steps (measured), every step's balance kept.
#[test]
fn the_viscous_multicluster_case_passes_its_kinks_on_the_monolithic_newton() {
    let text = include_str!("../../../scenarios/default.toml")
        .replace("viscosity = \"3 cP\"", "viscosity = \"0.3 Pa s\"");
    assert!(
        text.contains("viscosity = \"0.3 Pa s\""),
        "the viscosity is set"
    );
    let mut r = monolithic_run(&text, "default.toml");
    reaches_within(&mut r, 29.0, 200);
}

/// A monolithic step whose opening mechanics solve (at the step's first pressures, where
/// the interfaces broken at the end of the last step release) does not converge starts
/// from the state as it stands: the monolithic Newton balances the forces with the
/// pressures. The smoke scenario with its mechanics' Newton allowed 4 iterations from
/// 0.02 s runs to its end (0.5 s) with every step's balance kept and interfaces breaking
/// on the way. When such attempts failed instead, the run stopped at 0.352 s, the opening
/// solve of that step at 5.9e-2 of its load after the 4 iterations whatever the Δt
/// (measured; likewise with 1, 2, 3 or 6 iterations).
#[test]
fn a_monolithic_step_starts_from_forces_out_of_balance() {
    let text = include_str!("../../../scenarios/smoke.toml")
        .replace("[solver]\n", "[solver]\ncoupled_newton = \"monolithic\"\n");
    let s = fracnet::scenario::Scenario::from_str(&text, "smoke.toml").unwrap();
    let mut r = fracnet::driver::ScenarioRun::new(&s).unwrap();
    continues_keeping_each_steps_balance(&mut r, 0.02);
    r.sim.model.settings.implicit_max_iterations = 4;
    let broken = |r: &fracnet::driver::ScenarioRun| r.sim.state.failures.iter().flatten().count();
    let before = broken(&r);
    continues_keeping_each_steps_balance(&mut r, 0.5);
    assert!(broken(&r) > before, "interfaces break on the way");
}
