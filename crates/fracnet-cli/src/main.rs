//! The `fracnet` command line.

// The summary.json object literal nests deeper than serde_json::json!'s default limit.
#![recursion_limit = "256"]

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

mod bench;
mod run;
mod study;

#[derive(Parser)]
#[command(
    name = "fracnet",
    version,
    about = "2D finite–discrete element simulator of hydraulic fracture networks in laminated, naturally fractured shale",
    long_about = None
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the verification cases against their analytical solutions.
    ///
    /// Prints, per case and quantity: reference, computed, relative error, tolerance and
    /// pass. Exit status 0 when every check passes, 1 otherwise.
    ///
    /// Examples:
    ///   fracnet verify
    ///   fracnet verify --case sneddon --json sneddon.json
    #[command(verbatim_doc_comment)]
    Verify {
        /// Write the checks as a JSON list to FILE.
        #[arg(long, value_name = "FILE")]
        json: Option<PathBuf>,
        /// Run only these cases (repeatable): patch, sneddon, tensile_strength,
        /// shear_slip, force_fd, kgd_viscosity, kgd_toughness, carter_leakoff, leakoff_dominated,
        /// mass_balance (the balance checks of the coupled cases, which run for it).
        #[arg(long = "case", value_name = "NAME")]
        cases: Vec<String>,
        /// The implicit solver's tangent in the coupled (KGD) cases: condensed (the
        /// default), sparse (with the bordered pressure correction) or auto.
        #[arg(long, value_name = "NAME", default_value = "condensed")]
        tangent: String,
        /// How the coupled (KGD) cases solve a step: monolithic (the default: one Newton
        /// in the displacements and pressures together; `[solver] coupled_newton`) or
        /// nested (the pressure Newton around mechanical equilibria).
        #[arg(
            long = "coupled-newton",
            value_name = "NAME",
            default_value = "monolithic"
        )]
        coupled_newton: String,
    },
    /// Run a scenario (the built-in default when none is given).
    ///
    /// Builds the mesh and the pre-stressed rock, cuts each cluster's initial flaw and pumps
    /// the schedule: fluid flow in the fracture network coupled to the rock's deformation
    /// and failure. Writes DIR/summary.json, DIR/timeseries.csv (a row per time step),
    /// DIR/profile.csv (pressure and opening along each cluster's fracture), DIR/plots/
    /// and DIR/maps/ (PNG) and, with `[output] vtk`, DIR/vtk/*.vtu + fracnet.pvd every
    /// output interval, and DIR/checkpoint/state.cbor (the whole state, for `fracnet
    /// resume`). A run that stops on an error keeps what it wrote and exits with status 1;
    /// Ctrl-C stops it after the current step the same way (status 130).
    /// Scenario keys: docs/scenario-reference.md.
    ///
    /// Examples:
    ///   fracnet run
    ///   fracnet run scenarios/default.toml --out results/base
    ///   fracnet run scenarios/regional_nf.toml --out results/regional --checkpoint-every "10 s"
    #[command(verbatim_doc_comment)]
    Run {
        /// Scenario file (TOML); default: the built-in Table 3 case.
        scenario: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "fracnet-out")]
        out: PathBuf,
        /// No progress: print only errors (without a terminal, progress is a plain line every 5 s).
        #[arg(long)]
        quiet: bool,
        /// Simulated time between checkpoints ("10 s", "2 min", or seconds; 0: none).
        /// Default: the scenario's output interval. One is also written when the run ends
        /// or stops.
        #[arg(long, value_name = "TIME")]
        checkpoint_every: Option<String>,
    },
    /// Continue a stopped, interrupted or killed run from its last checkpoint.
    ///
    /// Reads DIR/scenario.toml and DIR/checkpoint/state.cbor, refuses a checkpoint written
    /// by another fracnet version or for another scenario (exit status 2), and goes on
    /// from the checkpoint's time: timeseries.csv is written again with every row (none
    /// missing, none twice), the maps, VTK frames and summary as `fracnet run` writes them.
    ///
    /// Example:
    ///   fracnet resume results/regional
    #[command(verbatim_doc_comment)]
    Resume {
        /// The run's output folder.
        dir: PathBuf,
        /// No progress: print only errors.
        #[arg(long)]
        quiet: bool,
        /// Simulated time between checkpoints from here on (default: the output interval).
        #[arg(long, value_name = "TIME")]
        checkpoint_every: Option<String>,
    },
    /// Validate a scenario and print it resolved to SI with its mesh statistics.
    ///
    /// Exit status 0 when valid, 2 when refused (each problem printed with file, line and
    /// key).
    ///
    /// Example:
    ///   fracnet check scenarios/default.toml
    #[command(verbatim_doc_comment)]
    Check {
        /// Scenario file (TOML).
        scenario: PathBuf,
    },
    /// Redraw the charts (plots/) and maps (maps/) of a finished or stopped run from the
    /// files it left: scenario.toml, timeseries.csv and maps/map_data.json (the last
    /// output time).
    ///
    /// Exit status 0 when drawn, 2 when the folder lacks what is needed.
    ///
    /// Example:
    ///   fracnet plot fracnet-out
    #[command(verbatim_doc_comment)]
    Plot {
        /// The run's output folder.
        dir: PathBuf,
    },
    /// Build only a scenario's natural-fracture network and write it out.
    ///
    /// Writes DIR/natural_fractures.csv (x1_m, y1_m, x2_m, y2_m, length_m, strike_deg, set,
    /// drawn_length_m), DIR/natural_fractures.vtu, DIR/natural_fractures.png (the network
    /// by set over the domain), DIR/lengths.png (each generated set's drawn lengths per bin
    /// against its power law) and DIR/dfn.json (counts, drawn and inserted lengths,
    /// realised densities per set, region and zone). Nothing is meshed or pumped.
    /// Exit status 0 when written, 2 when the scenario is refused.
    ///
    /// Example:
    ///   fracnet dfn scenarios/regional_nf.toml --out nf
    #[command(verbatim_doc_comment)]
    Dfn {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "fracnet-dfn")]
        out: PathBuf,
    },
    /// Run a study: a base scenario and named variants of it, in parallel, compared.
    ///
    /// Each variant runs into DIR/<variant>/ as `fracnet run` would. Then DIR/study.md (the
    /// cases with their metrics, the claims with their verdicts, the charts and maps),
    /// DIR/study.json, DIR/chart_<metric>.png (bar charts) and DIR/maps_<map>.png (the
    /// variants' maps side by side). A study file that does not check (an override of a
    /// key that does not exist, a variant that is not a valid scenario, a claim naming an
    /// unknown variant) is refused before any case runs, with exit status 2; a case that
    /// stops makes the status 1 (the others still run). Study keys: docs/guide.md.
    ///
    /// Examples:
    ///   fracnet study scenarios/studies/nf_stress_angle.toml --out results/nf52
    ///   fracnet study scenarios/studies/nf_stress_angle.toml --smoke --jobs 2
    ///   fracnet study scenarios/studies/staging.toml --out results/staging --resume
    #[command(verbatim_doc_comment)]
    Study {
        /// Study file (TOML).
        study: PathBuf,
        /// Output folder.
        #[arg(long, default_value = "fracnet-study")]
        out: PathBuf,
        /// Apply the study's `smoke` overrides (smaller meshes, shorter pumping) to every case.
        #[arg(long)]
        smoke: bool,
        /// Cases run at a time (0: one per core).
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Run nothing: rebuild the report from the case folders already in DIR (after
        /// editing the claims or metrics, say).
        #[arg(long, conflicts_with = "resume")]
        report_only: bool,
        /// Go on with a study an earlier invocation left unfinished in DIR: cases that
        /// were interrupted or killed continue from their checkpoints, cases never started
        /// run, completed and stopped ones are kept; then the report of them all. Refused
        /// (exit status 2, nothing run) when a case's folder holds another scenario than
        /// the study now gives it.
        #[arg(long)]
        resume: bool,
    },
    /// Time whole solves of the Sneddon case with each solver (one run each), or with
    /// --coupled the coupled kgd_viscosity case (h = 0.5 m) and the Table 3 default, or
    /// with --scaling one coupled iteration's mechanics on precut fracture networks of
    /// given sizes with the condensed and the sparse tangent.
    ///
    /// Examples:
    ///   fracnet bench --elements-per-half-length 16 32
    ///   fracnet bench --coupled --budget-seconds 300
    ///   fracnet bench --scaling --triangles 10000 50000 --broken 1000 5000 --json rows.json
    #[command(verbatim_doc_comment)]
    Bench {
        /// Time the coupled cases instead of the Sneddon solves.
        #[arg(long)]
        coupled: bool,
        /// Scaling rows: --triangles × --broken × --solvers, each in its own process.
        #[arg(long)]
        scaling: bool,
        /// One scaling row in this process (used by --scaling).
        #[arg(long, hide = true)]
        scaling_row: bool,
        /// Triangles of the scaling cases (about).
        #[arg(long, num_args = 1.., default_values_t = [10_000usize, 50_000, 100_000])]
        triangles: Vec<usize>,
        /// Broken springs of the scaling cases (about).
        #[arg(long, num_args = 1.., default_values_t = [1_000usize, 5_000, 20_000])]
        broken: Vec<usize>,
        /// Tangent strategies of the scaling rows: condensed, sparse.
        #[arg(long, num_args = 1.., default_values = ["condensed", "sparse"])]
        solvers: Vec<String>,
        /// The strategy of --scaling-row.
        #[arg(long, hide = true, default_value = "sparse")]
        solver: String,
        /// Scaling rows to this JSON file (a list of objects with at least triangles,
        /// broken_springs, solver, seconds_per_iteration, peak_memory_bytes).
        #[arg(long)]
        json: Option<PathBuf>,
        /// Wall-time budget of the Table 3 run in --coupled, s (it stops there and the
        /// whole pumping time is extrapolated from the rate reached); with --scaling, of
        /// each row (killed there, and larger rows of that solver and mesh skipped).
        #[arg(long, default_value_t = 300.0)]
        budget_seconds: f64,
        /// Element counts along the crack half-length (sets the mesh size).
        #[arg(long = "elements-per-half-length", num_args = 1.., default_values_t = [16usize, 32])]
        sizes: Vec<usize>,
        /// Skip dynamic relaxation above this many triangles (it needs hours at 100 k).
        #[arg(long, default_value_t = 200_000)]
        dr_max_triangles: usize,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Verify {
            json,
            cases,
            tangent,
            coupled_newton,
        } => verify(json, cases, &tangent, &coupled_newton),
        Command::Run {
            scenario,
            out,
            quiet,
            checkpoint_every,
        } => run::run(
            scenario.as_deref(),
            &out,
            quiet,
            checkpoint_every.as_deref(),
        ),
        Command::Resume {
            dir,
            quiet,
            checkpoint_every,
        } => run::resume(&dir, quiet, checkpoint_every.as_deref()),
        Command::Check { scenario } => run::check(&scenario),
        Command::Plot { dir } => run::plot(&dir),
        Command::Dfn { scenario, out } => run::dfn(&scenario, &out),
        Command::Study {
            study,
            out,
            smoke,
            jobs,
            report_only,
            resume,
        } => {
            let mode = if report_only {
                study::Mode::ReportOnly
            } else if resume {
                study::Mode::Resume
            } else {
                study::Mode::Run
            };
            study::study(&study, &out, smoke, jobs, mode)
        }
        Command::Bench {
            scaling_row: true,
            triangles,
            broken,
            solver,
            ..
        } => run::in_pool(|| bench::scaling_row(triangles[0], broken[0], &solver)),
        Command::Bench {
            scaling: true,
            triangles,
            broken,
            solvers,
            budget_seconds,
            json,
            ..
        } => bench::scaling(
            &triangles,
            &broken,
            &solvers,
            budget_seconds,
            json.as_deref(),
        ),
        Command::Bench {
            coupled: true,
            budget_seconds,
            ..
        } => run::in_pool(|| bench::coupled(budget_seconds)),
        Command::Bench {
            sizes,
            dr_max_triangles,
            ..
        } => run::in_pool(|| bench::run(&sizes, dr_max_triangles)),
    }
}

fn verify(json: Option<PathBuf>, cases: Vec<String>, tangent: &str, newton: &str) -> ExitCode {
    use fracnet::coupling::CoupledNewton;
    use fracnet::mechanics::TangentStrategy;
    let tangent = match tangent {
        "condensed" => TangentStrategy::Condensed,
        "sparse" => TangentStrategy::Sparse,
        "auto" => TangentStrategy::Auto,
        other => {
            eprintln!(
                "fracnet verify: unknown --tangent '{other}'; expected condensed, sparse or auto"
            );
            return ExitCode::from(2);
        }
    };
    let newton = match newton {
        "nested" => CoupledNewton::Nested,
        "monolithic" => CoupledNewton::Monolithic,
        other => {
            eprintln!(
                "fracnet verify: unknown --coupled-newton '{other}'; expected nested or monolithic"
            );
            return ExitCode::from(2);
        }
    };
    let solver = fracnet::verify::CoupledSolver { tangent, newton };
    let names: Vec<String> = if cases.is_empty() {
        fracnet::verify::default_cases()
            .map(|s| s.to_string())
            .collect()
    } else {
        cases
    };
    for n in &names {
        if !fracnet::verify::CASES.contains(&n.as_str()) {
            eprintln!(
                "fracnet verify: unknown case '{n}'; known cases: {}",
                fracnet::verify::CASES.join(", ")
            );
            return ExitCode::from(2);
        }
    }
    let mut all = Vec::new();
    let mut failed_to_run = false;
    println!(
        "{:<17} {:<78} {:>12} {:>12} {:>10} {:>9}  result",
        "case", "quantity", "reference", "computed", "rel. error", "tolerance"
    );
    for name in &names {
        let t = std::time::Instant::now();
        match fracnet::verify::run_case_with(name, solver) {
            Ok(checks) => {
                for c in &checks {
                    println!("{c}");
                }
                eprintln!("  ({name}: {:.1} s)", t.elapsed().as_secs_f64());
                all.extend(checks);
            }
            Err(e) => {
                eprintln!("{name}: could not run: {e}");
                failed_to_run = true;
            }
        }
    }
    let failed = all.iter().filter(|c| !c.pass).count();
    println!("{} passed, {} failed", all.len() - failed, failed);
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(&all).expect("checks serialise");
        if let Err(e) = fracnet::output::write_atomic(&path, text.as_bytes()) {
            eprintln!("fracnet verify: cannot write {}: {e}", path.display());
            return ExitCode::from(1);
        }
    }
    if failed > 0 || failed_to_run {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}
