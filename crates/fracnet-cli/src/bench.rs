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

/// One row of `fracnet bench --scaling`.
type ScalingRow = fracnet::scaling::Measure;

/// The process's peak resident set (VmHWM), bytes; 0 where /proc does not tell.
fn peak_memory_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

fn parse_strategy(name: &str) -> Option<fracnet::mechanics::TangentStrategy> {
    use fracnet::mechanics::TangentStrategy as T;
    match name {
        "condensed" => Some(T::Condensed),
        "sparse" => Some(T::Sparse),
        _ => None,
    }
}

/// `fracnet bench --scaling-row`: builds and measures one case in this process and prints
/// its row as one JSON line (the parent reads it, with this process's peak memory).
pub fn scaling_row(triangles: usize, broken: usize, solver: &str) -> ExitCode {
    let Some(tangent) = parse_strategy(solver) else {
        eprintln!("fracnet bench: unknown solver {solver:?} (condensed or sparse)");
        return ExitCode::from(2);
    };
    let case = match fracnet::scaling::case(triangles, broken, tangent) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("fracnet bench: {e}");
            return ExitCode::from(1);
        }
    };
    match fracnet::scaling::measure(&case) {
        Ok(measure) => {
            let row = ScalingRow {
                peak_memory_bytes: peak_memory_bytes(),
                ..measure
            };
            println!("{}", serde_json::to_string(&row).expect("row serialises"));
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("fracnet bench: {e}");
            ExitCode::from(1)
        }
    }
}

/// Least-squares slope of log y against log x over the points with both positive.
fn log_slope(points: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|(x, y)| (x.ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// `fracnet bench --scaling`: every (triangles, broken springs) pair with each solver,
/// each row in a process of its own (so that its peak memory is its own), killed after
/// `budget_s`; a solver whose row ran out of budget or failed is not tried on larger
/// rows of the same mesh. Prints the table and the log–log slopes; `json` gets the rows.
pub fn scaling(
    triangles: &[usize],
    broken: &[usize],
    solvers: &[String],
    budget_s: f64,
    json: Option<&std::path::Path>,
) -> ExitCode {
    if let Some(bad) = solvers.iter().find(|s| parse_strategy(s).is_none()) {
        eprintln!("fracnet bench: unknown solver {bad:?} (condensed or sparse)");
        return ExitCode::from(2);
    }
    let exe = match std::env::current_exe() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("fracnet bench: cannot find this program: {e}");
            return ExitCode::from(1);
        }
    };
    print_machine();
    println!("each row: one coupled iteration's mechanics (equilibrium at +1 % pressure, then the pressure correction: compliance and dense pressure system when condensed, one bordered (u, p) system when sparse) after a first solve; budget {budget_s:.0} s per row");
    println!(
        "{:>9} {:>9} {:>8} {:>10} {:>9} {:>9} {:>11} {:>10} {:>7} {:>9}",
        "triangles",
        "broken",
        "unknowns",
        "solver",
        "setup s",
        "solve s",
        "pressure s",
        "s/iter",
        "factors",
        "peak GB"
    );
    // Each row with the triangles and broken springs asked for (the cases' own counts
    // differ a little: the fractures' vertices are added to the mesh).
    let mut rows: Vec<(usize, usize, ScalingRow)> = Vec::new();
    for &n in triangles {
        for solver in solvers {
            for &m in broken {
                let mut child = match std::process::Command::new(&exe)
                    .args(["bench", "--scaling-row", "--triangles"])
                    .arg(n.to_string())
                    .arg("--broken")
                    .arg(m.to_string())
                    .arg("--solver")
                    .arg(solver)
                    .stdout(std::process::Stdio::piped())
                    .stderr(std::process::Stdio::piped())
                    .spawn()
                {
                    Ok(c) => c,
                    Err(e) => {
                        eprintln!("fracnet bench: cannot start a row: {e}");
                        return ExitCode::from(1);
                    }
                };
                let clock = Instant::now();
                let status = loop {
                    match child.try_wait() {
                        Ok(Some(s)) => break Some(s),
                        Ok(None) if clock.elapsed().as_secs_f64() > budget_s => {
                            let _ = child.kill();
                            let _ = child.wait();
                            break None;
                        }
                        Ok(None) => std::thread::sleep(std::time::Duration::from_millis(200)),
                        Err(_) => break None,
                    }
                };
                let output = child.wait_with_output().ok();
                let text = |b: &Option<std::process::Output>, err: bool| {
                    b.as_ref()
                        .map(|o| {
                            String::from_utf8_lossy(if err { &o.stderr } else { &o.stdout })
                                .into_owned()
                        })
                        .unwrap_or_default()
                };
                let parsed = status.filter(|s| s.success()).and_then(|_| {
                    serde_json::from_str::<ScalingRow>(text(&output, false).trim()).ok()
                });
                match parsed {
                    Some(row) => {
                        let r = &row;
                        println!(
                            "{:>9} {:>9} {:>8} {:>10} {:>9.2} {:>9.3} {:>11.3} {:>10.3} {:>7} {:>9.2}",
                            r.triangles,
                            r.broken_springs,
                            r.pressure_unknowns,
                            r.solver,
                            r.setup_seconds,
                            r.solve_seconds,
                            r.pressure_seconds,
                            r.seconds_per_iteration,
                            r.factorizations,
                            row.peak_memory_bytes as f64 / 1e9
                        );
                        rows.push((n, m, row));
                    }
                    None => {
                        let why = if status.is_none() {
                            format!("over the {budget_s:.0} s budget")
                        } else {
                            text(&output, true).trim().to_string()
                        };
                        println!("{n:>9} {m:>9} {:>7} {solver:>10} not measured: {why}", "");
                        if status.is_none() {
                            break;
                        }
                    }
                }
            }
        }
    }
    for solver in solvers {
        let mine: Vec<&(usize, usize, ScalingRow)> =
            rows.iter().filter(|r| &r.2.solver == solver).collect();
        for &n in triangles {
            let pts: Vec<(f64, f64)> = mine
                .iter()
                .filter(|r| r.0 == n)
                .map(|r| (r.2.broken_springs as f64, r.2.seconds_per_iteration))
                .collect();
            if let Some(s) = log_slope(&pts) {
                println!("{solver}: slope of s/iter against broken springs at about {n} triangles: {s:.2}");
            }
        }
        for &m in broken {
            let pts: Vec<(f64, f64)> = mine
                .iter()
                .filter(|r| r.1 == m)
                .map(|r| (r.2.triangles as f64, r.2.seconds_per_iteration))
                .collect();
            if let Some(s) = log_slope(&pts) {
                println!("{solver}: slope of s/iter against triangles at about {m} broken springs: {s:.2}");
            }
        }
    }
    if let Some(path) = json {
        let list: Vec<&ScalingRow> = rows.iter().map(|r| &r.2).collect();
        let text = serde_json::to_string_pretty(&list).expect("rows serialise");
        if let Err(e) = fracnet::output::write_atomic(path, text.as_bytes()) {
            eprintln!("fracnet bench: cannot write {}: {e}", path.display());
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}
