//! `fracnet bench`: whole-solve timings of the Sneddon case with both solvers.

use fracnet::mechanics::{Solver, SolverKind};
use fracnet::verify::sneddon_model;
use std::process::ExitCode;
use std::time::Instant;

/// The machine line every table starts with.
fn print_machine() {
    println!(
        "machine: {} logical cores; times are wall-clock seconds of one run each",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    );
}

pub fn run(sizes: &[usize], dr_max_triangles: usize) -> ExitCode {
    print_machine();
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

/// Counts of a coupled run, for `fracnet bench --coupled`.
struct CoupledFigures {
    simulated_s: f64,
    wall_s: f64,
    steps: usize,
    coupled_iterations: usize,
    mechanics_iterations: usize,
    cuts: usize,
    factorizations: usize,
    triangles: usize,
}

impl CoupledFigures {
    fn print(&self, name: &str, pumping_s: f64) {
        let per = self.wall_s / self.simulated_s.max(1e-12);
        println!(
            "{name:<28} {:>9} {:>9.3} {:>9.1} {:>7} {:>9} {:>10} {:>6} {:>8} {:>10.1} {:>12.0}",
            self.triangles,
            self.simulated_s,
            self.wall_s,
            self.steps,
            self.coupled_iterations,
            self.mechanics_iterations,
            self.cuts,
            self.factorizations,
            per,
            per * pumping_s
        );
    }
}

/// `fracnet bench --coupled`: the kgd_viscosity case at h = 0.5 m (50 s of pumping, to
/// its end) and the built-in Table 3 scenario (three clusters, 60 s of pumping) for at
/// most `budget_s` of wall time, with their counts; the last column extrapolates the
/// wall time of the whole pumping time at the measured rate.
pub fn coupled(budget_s: f64) -> ExitCode {
    use fracnet::driver::ScenarioRun;
    use fracnet::scenario::Scenario;
    use fracnet::verify::hydraulic::{kgd_viscosity_case, run_kgd};
    print_machine();
    println!(
        "{:<28} {:>9} {:>9} {:>9} {:>7} {:>9} {:>10} {:>6} {:>8} {:>10} {:>12}",
        "case",
        "triangles",
        "sim s",
        "wall s",
        "steps",
        "coupled",
        "mechanics",
        "cuts",
        "factors",
        "wall/sim",
        "wall, whole"
    );
    let case = kgd_viscosity_case(0.5);
    let t = Instant::now();
    let kgd = match run_kgd(&case, |_| {}) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("fracnet bench: kgd_viscosity: {e}");
            return ExitCode::from(1);
        }
    };
    let f = CoupledFigures {
        simulated_s: case.end_time,
        wall_s: t.elapsed().as_secs_f64(),
        steps: kgd.steps,
        coupled_iterations: kgd.coupled_iterations,
        mechanics_iterations: kgd.mechanics_iterations,
        cuts: kgd.cuts,
        factorizations: kgd.factorizations,
        triangles: kgd.triangles,
    };
    f.print("kgd_viscosity h = 0.5 m", case.end_time);

    let scenario = Scenario::default_scenario();
    let t = Instant::now();
    let mut run = match ScenarioRun::new(&scenario) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("fracnet bench: Table 3: {e}");
            return ExitCode::from(1);
        }
    };
    let setup = t.elapsed().as_secs_f64();
    let t = Instant::now();
    while !run.finished() && t.elapsed().as_secs_f64() < budget_s {
        if let Err(e) = run.step() {
            eprintln!("fracnet bench: Table 3 stopped: {e}");
            break;
        }
    }
    let c = run.counters;
    let f = CoupledFigures {
        simulated_s: run.sim.time,
        wall_s: t.elapsed().as_secs_f64(),
        steps: c.time_steps,
        coupled_iterations: c.picard_iterations,
        mechanics_iterations: c.mechanics_iterations,
        cuts: c.cuts,
        factorizations: run.sim.solver.factorizations(),
        triangles: run.sim.model.mesh.triangles.len(),
    };
    f.print("Table 3 (built-in default)", scenario.end_time);
    let st = run.sim.times;
    println!(
        "(Table 3 set-up, mesh and initial equilibrium: {setup:.1} s; in the steps: mechanics \
         {:.1} s, compliance {:.1} s, flow {:.1} s, failure {:.1} s)",
        st.mechanics, st.compliance, st.flow, st.failure
    );
    ExitCode::SUCCESS
}
