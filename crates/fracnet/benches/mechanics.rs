//! Kernel benchmarks of the mechanics at about 10 k and 100 k triangles (the Sneddon
//! model refined to a/h = 32 and a/h = 110):
//! - one dynamic-relaxation force sweep, and 50 whole iterations (force sweep and leapfrog
//!   update), reported per triangle by dividing by the triangle count printed at start;
//! - the implicit solver's numeric factorisation + solve (a fresh solver each time, so the
//!   symbolic analysis is included) and a re-solve with the factor reused.
//!
//! Whole solves (iterations to converge, implicit vs dynamic relaxation) are timed by
//! `fracnet bench`, one run each: a dynamic-relaxation solve at 100 k triangles takes
//! far longer than criterion's sampling allows.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use fracnet::mechanics::{internal_forces_with, Solver, SolverKind};
use fracnet::verify::sneddon_model;

fn bench(c: &mut Criterion) {
    for per_half in [32usize, 110] {
        let (model, state, loads, _) =
            sneddon_model(per_half, SolverKind::Implicit).expect("model");
        let tri = model.mesh.triangles.len();
        eprintln!(
            "a/h = {per_half}: {tri} triangles, {} DOF, {} springs",
            model.dof_count(),
            model.springs.len()
        );
        let mut g = c.benchmark_group(format!("sneddon_{tri}_triangles"));
        g.sample_size(10);
        let mut f = vec![0.0; model.dof_count()];
        let mut sf = vec![[0.0; 2]; model.springs.len()];
        let u: Vec<f64> = (0..model.dof_count())
            .map(|i| 1e-6 * ((i % 7) as f64 - 3.0))
            .collect();
        g.bench_function("dr_force_sweep", |b| {
            b.iter(|| internal_forces_with(&model, &state, &u, &mut f, &mut sf))
        });
        // 50 whole dynamic-relaxation iterations (force sweep + leapfrog update): the
        // solve stops at its iteration cap; divide the time by 50 × triangles.
        let mut capped = model.clone();
        capped.settings.dr_max_iterations = 50;
        g.bench_function("dr_50_iterations", |b| {
            b.iter_batched(
                || state.clone(),
                |mut st| {
                    let mut s = Solver::new(SolverKind::DynamicRelaxation);
                    let _ = s.solve(&capped, &mut st, &loads);
                },
                BatchSize::LargeInput,
            )
        });
        g.bench_function("implicit_symbolic_factor_solve", |b| {
            b.iter_batched(
                || state.clone(),
                |mut st| {
                    let mut s = Solver::new(SolverKind::Implicit);
                    s.solve(&model, &mut st, &loads).expect("solve")
                },
                BatchSize::LargeInput,
            )
        });
        let mut solver = Solver::new(SolverKind::Implicit);
        let mut st = state.clone();
        solver.solve(&model, &mut st, &loads).expect("solve");
        let mut scaled = loads.clone();
        let mut k = 0u32;
        g.bench_function("implicit_resolve_reused_factor", |b| {
            b.iter(|| {
                k += 1;
                let factor = 1.0 + 1e-3 * (k % 2) as f64;
                for (fp, base) in scaled.face_pressure.iter_mut().zip(&loads.face_pressure) {
                    fp.1 = base.1.map(|p| p * factor);
                }
                solver.solve(&model, &mut st, &scaled).expect("solve")
            })
        });
        g.finish();
    }
}

// No plots: criterion draws them with system fonts, which a bare machine lacks (the
// bench panicked after its first measurement with `FontUnavailable`).
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
