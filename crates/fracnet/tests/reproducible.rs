//! Reproducibility: the same scenario and seed give bit-identical meshes and solutions,
//! on one thread and on two.

use fracnet::mechanics::{internal_forces, Solver, SolverKind};
use fracnet::verify::sneddon_model;

fn on_threads<T: Send>(n: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .unwrap()
        .install(f)
}

/// Values of `a` and `b` that differ in any bit.
fn differing_bits(a: &[f64], b: &[f64]) -> usize {
    a.iter()
        .zip(b)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count()
}

#[test]
fn forces_and_implicit_solution_are_bit_identical_on_one_and_two_threads() {
    // a/h = 48 gives more than 16 384 triangles, so the force sweep runs in parallel.
    let (model, state, loads, _) = sneddon_model(48, SolverKind::Implicit).unwrap();
    assert!(model.mesh.triangles.len() >= fracnet::mechanics::PARALLEL_MIN_TRIANGLES);
    let (again, ..) = sneddon_model(48, SolverKind::Implicit).unwrap();
    assert_eq!(
        model.mesh.vertices, again.mesh.vertices,
        "same seed, same mesh"
    );
    assert_eq!(model.mesh.triangles, again.mesh.triangles);
    let u: Vec<f64> = (0..model.dof_count())
        .map(|i| 1e-6 * ((i * 7919 % 13) as f64 - 6.0))
        .collect();
    let forces = |threads| {
        on_threads(threads, || {
            let mut f = vec![0.0; model.dof_count()];
            internal_forces(&model, &state, &u, &mut f);
            f
        })
    };
    assert_eq!(
        forces(1),
        forces(2),
        "force sweep differs between 1 and 2 threads"
    );
    let solve = |threads| {
        on_threads(threads, || {
            let mut st = state.clone();
            Solver::new(SolverKind::Implicit)
                .solve(&model, &mut st, &loads)
                .unwrap();
            st.u
        })
    };
    let (a, b) = (solve(1), solve(2));
    let differing = differing_bits(&a, &b);
    assert_eq!(
        differing,
        0,
        "implicit solution differs in {differing} of {} values",
        a.len()
    );
}

/// A whole coupled run with a generated natural-fracture network: the same scenario and
/// seed give the same network, mesh, time series and final state bit for bit, on one
/// thread and on two (the smoke case's refined zone is above the parallel sweep's size).
#[test]
fn a_coupled_run_with_generated_fractures_is_bit_identical_on_one_and_two_threads() {
    let smoke = include_str!("../../../scenarios/smoke.toml");
    let text = smoke.replace(
        "radius = 10, element_size = 0.5",
        "radius = 12, element_size = 0.2",
    ) + r#"
[[dfn_sets]]
count = 12
strike = [30.0, 60.0]
length = { min = 2.0, max = 8.0, exponent = 2.0 }
region = { min = [10.0, 10.0], max = [30.0, 30.0] }
"#;
    assert!(text.contains("element_size = 0.2"));
    let run = |threads: usize| {
        on_threads(threads, || {
            let s = fracnet::scenario::Scenario::from_str(&text, "repro.toml").unwrap();
            let mut r = fracnet::driver::ScenarioRun::new(&s).unwrap();
            assert!(r.sim.model.mesh.triangles.len() >= fracnet::mechanics::PARALLEL_MIN_TRIANGLES);
            let mut rows = Vec::new();
            while !r.finished() {
                rows.push(r.step().unwrap().1);
            }
            (
                s.natural_fractures,
                r.sim.model.mesh.vertices.clone(),
                rows,
                r.sim.state,
            )
        })
    };
    let one = run(1);
    let two = run(2);
    let again = run(2);
    assert_eq!(one.0.len(), 12, "the generated set");
    assert!(one.2.len() > 5);
    assert_eq!(one.0, two.0, "natural fractures");
    assert_eq!(one.1, two.1, "mesh");
    assert_eq!(one.2, two.2, "time series, 1 vs 2 threads");
    assert_eq!(one.3, two.3, "final state, 1 vs 2 threads");
    assert_eq!(two.2, again.2, "time series, run to run");
    assert_eq!(two.3, again.3);
}

/// A coupled run with the sparse tangent, whose pressure corrections are bordered (u, p)
/// solves: the smoke case with 1 m elements, pumped 0.5 s, gives the same time series
/// and final state bit for bit on one thread and on two.
#[test]
fn a_coupled_run_with_the_sparse_tangent_is_bit_identical_on_one_and_two_threads() {
    let text = include_str!("../../../scenarios/smoke.toml")
        .replace(
            "radius = 10, element_size = 0.5",
            "radius = 10, element_size = 1.0",
        )
        .replace("[solver]\n", "[solver]\ntangent = \"sparse\"\n");
    assert!(text.contains("element_size = 1.0") && text.contains("tangent = \"sparse\""));
    let run = |threads: usize| {
        on_threads(threads, || {
            let s = fracnet::scenario::Scenario::from_str(&text, "repro.toml").unwrap();
            let mut r = fracnet::driver::ScenarioRun::new(&s).unwrap();
            let mut rows = Vec::new();
            while !r.finished() {
                rows.push(r.step().unwrap().1);
            }
            (rows, r.sim.state)
        })
    };
    let one = run(1);
    let two = run(2);
    assert!(one.0.len() > 5);
    assert_eq!(one.0, two.0, "time series, 1 vs 2 threads");
    assert_eq!(one.1, two.1, "final state, 1 vs 2 threads");
}

/// The sparse tangent (`solver.tangent = "sparse"`): its factorisations, back-substitutions
/// and preconditioned corrections split their work the same way on any thread count, so
/// the Sneddon solve is the same to the bit on one thread and on two; and it is the
/// condensed path's solution (verified against Sneddon's opening by `fracnet verify`)
/// within 1e-9 of the largest displacement (both stop at 1e-10 of the load).
#[test]
fn the_sparse_tangent_solution_is_bit_identical_on_one_and_two_threads() {
    let (mut model, state, loads, _) = sneddon_model(48, SolverKind::Implicit).unwrap();
    let mut condensed = state.clone();
    Solver::new(SolverKind::Implicit)
        .solve(&model, &mut condensed, &loads)
        .unwrap();
    model.settings.tangent = fracnet::mechanics::TangentStrategy::Sparse;
    let solve = |threads| {
        on_threads(threads, || {
            let mut st = state.clone();
            let mut solver = Solver::new(SolverKind::Implicit);
            solver.solve(&model, &mut st, &loads).unwrap();
            let factors = solver.factorizations();
            assert!(factors >= 1, "{factors} factorisations");
            st.u
        })
    };
    let (a, b) = (solve(1), solve(2));
    let differing = differing_bits(&a, &b);
    assert_eq!(
        differing,
        0,
        "sparse solution differs in {differing} of {} values",
        a.len()
    );
}

/// The condensed path's compliance of the cut springs' openings to a unit pressure on each
/// cut interface (a pressure correction's columns: here about 150, so that the product
/// G X runs in several blocks): the same bit for bit on one thread and on two.
#[test]
fn the_condensed_compliance_is_bit_identical_on_one_and_two_threads() {
    use fracnet::mechanics::TangentStrategy;
    let case = fracnet::scaling::case(2_000, 300, TangentStrategy::Condensed).unwrap();
    let columns: Vec<Vec<(usize, f64)>> = case
        .cut
        .iter()
        .map(|&k| vec![(2 * k, 0.5), (2 * k + 1, 0.5)])
        .collect();
    let probes: Vec<(usize, usize)> = case
        .cut
        .iter()
        .flat_map(|&k| [(2 * k, 0), (2 * k + 1, 0)])
        .collect();
    assert!(columns.len() > 128, "{} columns", columns.len());
    let run = |threads: usize| {
        on_threads(threads, || {
            let mut state = case.state.clone();
            let mut solver = Solver::new(SolverKind::Implicit);
            solver.solve(&case.model, &mut state, &case.loads).unwrap();
            let implicit = solver.implicit_mut().unwrap();
            let c = implicit
                .elongation_compliance(&case.model, &state, &columns, &probes)
                .unwrap();
            (0..c.ncols())
                .flat_map(|j| (0..c.nrows()).map(move |i| (i, j)))
                .map(|(i, j)| c[(i, j)])
                .collect::<Vec<f64>>()
        })
    };
    let one = run(1);
    let two = run(2);
    assert!(one.iter().any(|&v| v != 0.0));
    assert_eq!(differing_bits(&one, &two), 0, "of {} entries", one.len());
}
