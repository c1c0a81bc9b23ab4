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
    let differing = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert_eq!(
        differing,
        0,
        "implicit solution differs in {differing} of {} values",
        a.len()
    );
}
