//! `fracnet run` and `fracnet check`.

use fracnet::mechanics::{MechModel, MechState, Solver, Stress};
use fracnet::mesh::Mesh;
use fracnet::scenario::Scenario;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

/// Loads a scenario or prints why not (exit status 2).
fn load(path: Option<&Path>) -> Result<Scenario, ExitCode> {
    match path {
        None => Ok(Scenario::default_scenario()),
        Some(p) => Scenario::from_file(p).map_err(|errors| {
            for e in &errors {
                eprintln!("error: {e}");
            }
            eprintln!(
                "{} refused: {} problem(s); nothing was run",
                p.display(),
                errors.len()
            );
            ExitCode::from(2)
        }),
    }
}

pub fn check(path: &Path) -> ExitCode {
    let s = match load(Some(path)) {
        Ok(s) => s,
        Err(code) => return code,
    };
    println!(
        "{}",
        serde_json::to_string_pretty(&s).expect("scenario serialises")
    );
    match Mesh::build(&s.mesh_spec()) {
        Ok(mesh) => {
            let m = &mesh.stats;
            println!(
                "mesh: {} triangles, {} interfaces, {} nodes; min angle {:.1}° ({:.1}° away from constraint crossings); edge length mean {:.3} m (min {:.3}, max {:.3})",
                m.triangles,
                m.interfaces,
                m.nodes,
                m.min_angle_deg,
                m.min_angle_away_from_crossings_deg,
                m.mean_edge_length_m,
                m.min_edge_length_m,
                m.max_edge_length_m
            );
            if let Some(k0) = s.elasticity.anisotropy_factor() {
                println!("anisotropy factor K0 (eq. 6.1): {k0:.3}");
            }
            // Smallest far-field compression (principal), Pa.
            let centre = 0.5 * (s.sxx + s.syy);
            let radius = (0.25 * (s.sxx - s.syy).powi(2) + s.sxy * s.sxy).sqrt();
            let sigma_min = centre - radius;
            let k_eff = 2.0
                * (sigma_min.max(0.0) + s.matrix.strength.tensile_strength)
                * s.element_size.sqrt();
            println!(
                "apparent toughness of the strength criterion ≈ {:.2} MPa·m^0.5 (2 (σ_min + T0) √h, measured on the Sneddon crack; see README)",
                k_eff / 1e6
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {}: mesh: {e}", path.display());
            ExitCode::from(2)
        }
    }
}

pub fn run(path: Option<&Path>, out: &Path, quiet: bool) -> ExitCode {
    let start = Instant::now();
    let s = match load(path) {
        Ok(s) => s,
        Err(code) => return code,
    };
    let say = |msg: &str| {
        if !quiet {
            eprintln!("{msg}");
        }
    };
    say(&format!("scenario: {} ({})", s.name, s.file));
    // `[solver] threads`: 0 uses every core. Results do not depend on it (the sweeps and
    // the factorisation split their work in a fixed way).
    if rayon::ThreadPoolBuilder::new()
        .num_threads(s.threads)
        .build_global()
        .is_err()
    {
        eprintln!("warning: the thread pool was already set up; [solver] threads ignored");
    }
    let mesh = match Mesh::build(&s.mesh_spec()) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {}: mesh: {e}", s.file);
            return ExitCode::from(2);
        }
    };
    let stats = mesh.stats.clone();
    say(&format!(
        "mesh: {} triangles, {} interfaces, min angle {:.1}°",
        stats.triangles, stats.interfaces, stats.min_angle_deg
    ));
    let model = MechModel::new(
        mesh,
        s.rock(),
        Stress::from_compressive(s.sxx, s.syy, s.sxy),
        s.mechanics,
    );
    let mut state = MechState::initial(&model);
    let mut solver = Solver::new(s.solver);
    let t = Instant::now();
    let report = solver.solve(&model, &mut state, &Default::default());
    let solve_s = t.elapsed().as_secs_f64();
    let (ok, report_json) = match &report {
        Ok(r) => (true, serde_json::to_value(r).expect("report serialises")),
        Err(e) => (false, serde_json::Value::String(e.to_string())),
    };
    let summary = serde_json::json!({
        "scenario": s.name,
        "scenario_file": s.file,
        "fracnet_version": env!("CARGO_PKG_VERSION"),
        "elements": stats.triangles,
        "interfaces": stats.interfaces,
        "nodes": stats.nodes,
        "steps": 0,
        "wall_time_s": start.elapsed().as_secs_f64(),
        "mesh": stats,
        "mechanics": {
            "solver": s.solver.to_string(),
            "initial_equilibrium": report_json,
            "solve_s": solve_s,
        },
        "stage": "initial equilibrium only: coupled propagation is not implemented in this version",
    });
    if s.vtk {
        let dir = out.join("vtk");
        if let Err(e) = fracnet::output::vtk::write_frame(&dir, 0, &[0.0], &model, &state) {
            eprintln!("error: cannot write {}: {e}", dir.display());
            return ExitCode::from(1);
        }
        say(&format!("wrote {}", dir.join("fracnet.pvd").display()));
    }
    let path = out.join("summary.json");
    if let Err(e) = fracnet::output::write_atomic(
        &path,
        serde_json::to_string_pretty(&summary)
            .expect("json")
            .as_bytes(),
    ) {
        eprintln!("error: cannot write {}: {e}", path.display());
        return ExitCode::from(1);
    }
    say(&format!("wrote {}", path.display()));
    eprintln!("note: this version stops after the initial equilibrium (fluid-driven propagation is not implemented yet)");
    if ok {
        ExitCode::SUCCESS
    } else {
        eprintln!("error: initial equilibrium failed: {}", report.unwrap_err());
        ExitCode::from(1)
    }
}
