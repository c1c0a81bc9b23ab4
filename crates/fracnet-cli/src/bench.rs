//! `fracnet bench`: whole-solve timings of the Sneddon case with both solvers.

use fracnet::mechanics::{Solver, SolverKind};
use fracnet::verify::sneddon_model;
use std::process::ExitCode;
use std::time::Instant;

pub fn run(sizes: &[usize], dr_max_triangles: usize) -> ExitCode {
    println!(
        "machine: {} logical cores; times are wall-clock seconds of one run",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    );
    println!(
        "{:>6} {:>10} {:>10} {:>12} {:>12} {:>12} {:>12} {:>12} {:>9}",
        "a/h",
        "triangles",
        "DOF",
        "implicit s",
        "re-solve s",
        "DR iters",
        "DR s",
        "DR ns/tri/it",
        "DR/impl"
    );
    for &per_half in sizes {
        let (model, state0, mut loads, _) = match sneddon_model(per_half, SolverKind::Implicit) {
            Ok(m) => m,
            Err(e) => {
                eprintln!("fracnet bench: {e}");
                return ExitCode::from(1);
            }
        };
        let tri = model.mesh.triangles.len();
        let mut implicit = Solver::new(SolverKind::Implicit);
        let mut st = state0.clone();
        let t = Instant::now();
        if let Err(e) = implicit.solve(&model, &mut st, &loads) {
            eprintln!("fracnet bench: implicit: {e}");
            return ExitCode::from(1);
        }
        let t_imp = t.elapsed().as_secs_f64();
        // Re-solve with a 1 % higher pressure: same regimes, the factor is reused.
        for fp in &mut loads.face_pressure {
            fp.1 = fp.1.map(|p| p * 1.01);
        }
        let t = Instant::now();
        let _ = implicit.solve(&model, &mut st, &loads);
        let t_re = t.elapsed().as_secs_f64();
        for fp in &mut loads.face_pressure {
            fp.1 = fp.1.map(|p| p / 1.01);
        }
        let (mut it_dr, mut t_dr) = (0usize, f64::NAN);
        if tri <= dr_max_triangles {
            let mut st = state0.clone();
            let mut dr = Solver::new(SolverKind::DynamicRelaxation);
            let t = Instant::now();
            match dr.solve(&model, &mut st, &loads) {
                Ok(rep) => it_dr = rep.iterations,
                Err(e) => eprintln!("fracnet bench: dynamic relaxation: {e}"),
            }
            t_dr = t.elapsed().as_secs_f64();
        }
        println!(
            "{:>6} {:>10} {:>10} {:>12.4} {:>12.4} {:>12} {:>12.2} {:>12.1} {:>9.0}",
            per_half,
            tri,
            model.dof_count(),
            t_imp,
            t_re,
            it_dr,
            t_dr,
            t_dr * 1e9 / (tri as f64 * it_dr.max(1) as f64),
            t_dr / t_imp
        );
    }
    ExitCode::SUCCESS
}
