//! `fracnet run` and `fracnet check`.

use fracnet::driver::{Record, ScenarioRun};
use fracnet::mesh::Mesh;
use fracnet::output::tables;
use fracnet::scenario::Scenario;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Set by the first Ctrl-C (or SIGTERM): the run stops after the current step and writes
/// its outputs. A second one ends the process at once (every file written so far is
/// complete: each is written to a temporary name, then renamed).
static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// The exit status of a run stopped by an interrupt (128 + SIGINT, as shells report it).
const INTERRUPTED_STATUS: u8 = 130;

fn on_interrupt() {
    if INTERRUPTED.swap(true, Ordering::SeqCst) {
        eprintln!("\ninterrupted again: quitting now; the files written so far are complete");
        std::process::exit(i32::from(INTERRUPTED_STATUS));
    }
    eprintln!(
        "\ninterrupt: stopping after the current time step and writing the outputs (again to quit at once)"
    );
}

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

/// A table of a run folder parsed by `parse`, or why not (printed; exit status 2).
fn read_table<T>(path: &Path, parse: impl Fn(&str) -> Result<T, String>) -> Result<T, ExitCode> {
    std::fs::read_to_string(path)
        .map_err(|e| e.to_string())
        .and_then(|t| parse(&t))
        .map_err(|e| {
            eprintln!("error: {}: {e}", path.display());
            ExitCode::from(2)
        })
}

/// `fracnet plot DIR`: the history charts and maps of a run redrawn from its files.
pub fn plot(dir: &Path) -> ExitCode {
    let s = match load(Some(&dir.join("scenario.toml"))) {
        Ok(s) => s,
        Err(code) => return code,
    };
    let records = match read_table(&dir.join("timeseries.csv"), tables::read_timeseries) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let profile = match read_table(&dir.join("profile.csv"), tables::read_profile) {
        Ok(r) => r,
        Err(code) => return code,
    };
    let charts =
        match fracnet::output::plots::write_histories(&dir.join("plots"), &s, &records, &profile) {
            Ok(n) => n,
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(1);
            }
        };
    let md = dir.join("maps/map_data.json");
    let data: fracnet::output::maps::MapData = match std::fs::read(&md)
        .map_err(|e| e.to_string())
        .and_then(|b| serde_json::from_slice(&b).map_err(|e| e.to_string()))
    {
        Ok(d) => d,
        Err(e) => {
            eprintln!("error: {}: {e}", md.display());
            return ExitCode::from(2);
        }
    };
    if let Err(e) = fracnet::output::maps::write_maps(&dir.join("maps"), &s.maps, &data) {
        eprintln!("error: {e}");
        return ExitCode::from(1);
    }
    eprintln!(
        "redrew {} charts and {} maps of {} ({} time steps, t = {:.3} s) in {}",
        charts,
        s.maps.len(),
        s.name,
        records.len(),
        data.time_s,
        dir.display()
    );
    ExitCode::SUCCESS
}

/// `fracnet dfn SCENARIO --out DIR`: the natural-fracture network only.
pub fn dfn(path: &Path, out: &Path) -> ExitCode {
    let s = match load(Some(path)) {
        Ok(s) => s,
        Err(code) => return code,
    };
    if let Err(e) = fracnet::output::dfn::write_network(out, &s) {
        eprintln!("error: {e}");
        return ExitCode::from(1);
    }
    let explicit = s.natural_fractures.len() - s.dfn.len();
    eprintln!(
        "{}: {explicit} explicit and {} generated natural fractures ({} candidates redrawn to keep clear of other segments); written to {}",
        s.name,
        s.dfn.len(),
        s.dfn_redrawn,
        out.display()
    );
    for (k, set) in s.dfn_sets.iter().enumerate() {
        let of: Vec<_> = s.dfn.iter().filter(|f| f.set == k).cloned().collect();
        eprintln!(
            "  set {k}: {} fractures, realised density {:.4} m/m² in its region{}",
            of.len(),
            fracnet::dfn::realised_density(&of, set.region),
            set.zones
                .iter()
                .map(|z| format!(
                    ", {:.4} m/m² in zone [{}, {}]–[{}, {}] m",
                    fracnet::dfn::realised_density(&of, z.rect),
                    z.rect.min[0],
                    z.rect.min[1],
                    z.rect.max[0],
                    z.rect.max[1]
                ))
                .collect::<String>()
        );
    }
    ExitCode::SUCCESS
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
                "apparent toughness of the strength criterion ≈ {:.2} MPa·m^0.5 (2 (σ_min + T0) √h, measured on the Sneddon crack; see docs/results.md)",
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

/// Sets the Ctrl-C / SIGTERM handler (`on_interrupt`): set before anything is written,
/// so that a run folder with its scenario.toml always has the handler behind it. Without
/// one (already set) a Ctrl-C ends the process at once.
pub fn handle_interrupts() {
    let _ = ctrlc::set_handler(on_interrupt);
}

/// Whether the user asked to stop (Ctrl-C or SIGTERM).
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

/// The global thread pool with `threads` threads (0: every core). Results do not depend
/// on it (the sweeps and the factorisation split their work in a fixed way).
pub fn set_threads(threads: usize) {
    if rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .is_err()
    {
        eprintln!("warning: the thread pool was already set up; [solver] threads ignored");
    }
}

/// Runs `f` on a thread of the global pool. The sweeps and the sparse back-substitutions
/// then share their work with the pool's other threads by work stealing, where from a
/// thread outside the pool every parallel part wakes a pool thread and sleeps until it is
/// done. Measured on the built-in Table 3 case on the 2-core workplace machine, the two
/// binaries one after the other (the same time series to the byte): see CHANGELOG.
pub fn in_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    rayon::scope(|_| f())
}

/// How often a run writes its checkpoint: `--checkpoint-every` (a time: `"10 s"`, `"2 min"`,
/// or seconds; 0 turns checkpoints off), by default every output interval.
pub fn checkpoint_interval(arg: Option<&str>, s: &Scenario) -> Result<f64, String> {
    let Some(text) = arg else {
        return Ok(s.output_interval);
    };
    let q = match text.trim().parse::<f64>() {
        Ok(v) => fracnet::scenario::units::Quantity::Number(v),
        Err(_) => fracnet::scenario::units::Quantity::Text(text.to_string()),
    };
    match q.si(fracnet::scenario::units::Dimension::Time) {
        Ok(v) if v >= 0.0 => Ok(v),
        Ok(_) => Err(format!(
            "--checkpoint-every {text}: must be ≥ 0 (0 turns checkpoints off)"
        )),
        Err(e) => Err(format!("--checkpoint-every {text}: {e}")),
    }
}

pub fn run(
    path: Option<&Path>,
    out: &Path,
    quiet: bool,
    checkpoint_every: Option<&str>,
) -> ExitCode {
    let start = Instant::now();
    handle_interrupts();
    let s = match load(path) {
        Ok(s) => s,
        Err(code) => return code,
    };
    if !quiet {
        eprintln!("scenario: {} ({})", s.name, s.file);
    }
    set_threads(s.threads);
    let every = match checkpoint_interval(checkpoint_every, &s) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    // The run's own copy of its scenario, from which `fracnet plot` redraws it.
    let text = match path {
        None => fracnet::scenario::DEFAULT_SCENARIO.to_string(),
        Some(p) => std::fs::read_to_string(p).unwrap_or_default(),
    };
    in_pool(|| execute(&s, &text, out, Progress::console(quiet), start, every, None))
}

/// `fracnet resume DIR`: continues the run in DIR from its checkpoint.
pub fn resume(dir: &Path, quiet: bool, checkpoint_every: Option<&str>) -> ExitCode {
    let start = Instant::now();
    handle_interrupts();
    let scenario_path = dir.join("scenario.toml");
    let text = match std::fs::read_to_string(&scenario_path) {
        Ok(t) => t,
        Err(e) => {
            eprintln!(
                "error: {}: {e} (is {} a run folder?)",
                scenario_path.display(),
                dir.display()
            );
            return ExitCode::from(2);
        }
    };
    let ckpt_path = fracnet::checkpoint::path_in(dir);
    let c = match fracnet::checkpoint::read(&ckpt_path, &text, &scenario_path.display().to_string())
    {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            eprintln!("nothing was resumed");
            return ExitCode::from(2);
        }
    };
    let s = match Scenario::from_str(&text, &c.scenario_file) {
        Ok(s) => s,
        Err(errors) => {
            for e in &errors {
                eprintln!("error: {e}");
            }
            return ExitCode::from(2);
        }
    };
    let every = match checkpoint_interval(checkpoint_every, &s) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(2);
        }
    };
    if !quiet {
        eprintln!(
            "resuming {} ({}) at t = {:.4} s from {}",
            s.name,
            c.scenario_file,
            c.run.sim.time,
            ckpt_path.display()
        );
    }
    set_threads(s.threads);
    in_pool(|| {
        execute(
            &s,
            &text,
            dir,
            Progress::console(quiet),
            start,
            every,
            Some(c),
        )
    })
}

/// How a run shows its progress.
#[derive(Clone, Copy)]
pub enum Progress<'a> {
    /// A bar (or a line every 5 s when stderr is not a terminal), the steps' cuts.
    Console,
    /// Errors only.
    Quiet,
    /// Errors only; the simulated time reached is handed to the function after every
    /// step (a study's report of its running cases).
    Report(&'a (dyn Fn(f64) + Sync)),
}

impl Progress<'_> {
    /// `Quiet` when `quiet`, else `Console`.
    pub fn console(quiet: bool) -> Self {
        if quiet {
            Progress::Quiet
        } else {
            Progress::Console
        }
    }
}

/// Runs scenario `s` (its file's text `text`) into `out`, every output written as the run
/// goes, a checkpoint every `checkpoint_every` of simulated time (0: none) and at the
/// end; from `resume` when given. The exit status: 0 completed, 1 stopped on an error
/// (outputs kept), 2 refused, 130 interrupted.
pub fn execute(
    s: &Scenario,
    text: &str,
    out: &Path,
    progress: Progress<'_>,
    start: Instant,
    checkpoint_every: f64,
    resume: Option<fracnet::checkpoint::Checkpoint>,
) -> ExitCode {
    let quiet = !matches!(progress, Progress::Console);
    let plain = quiet || !std::io::stderr().is_terminal();
    let say = |msg: &str| {
        if !quiet {
            eprintln!("{msg}");
        }
    };
    let t_setup = Instant::now();
    let resumed = resume.is_some();
    // Wall, setup and time-step seconds of the invocations before this one.
    let (built, mut records, mut frame_times, mut next_frame, mut next_checkpoint, before) =
        match resume {
            Some(c) => (
                ScenarioRun::restore(s, c.run),
                c.records,
                c.frame_times,
                c.next_frame,
                c.next_checkpoint,
                [c.wall_s, c.setup_s, c.steps_s],
            ),
            None => (
                ScenarioRun::new(s),
                Vec::new(),
                Vec::new(),
                s.output_interval,
                checkpoint_every,
                [0.0; 3],
            ),
        };
    let [wall_before, setup_before, steps_before] = before;
    let mut r = match built {
        Ok(r) => r,
        Err(e) => {
            eprintln!("error: {}: {e}", s.file);
            return ExitCode::from(2);
        }
    };
    if next_checkpoint <= 0.0 || checkpoint_every <= 0.0 {
        next_checkpoint = f64::INFINITY;
    }
    // Wall time of the whole run, the part before a resume included; of it, the setup
    // (done here) and the time steps (this invocation's start with its loop, below).
    let wall_now = || wall_before + start.elapsed().as_secs_f64();
    let setup_s = setup_before + t_setup.elapsed().as_secs_f64();
    let steps_start: std::cell::Cell<Option<Instant>> = std::cell::Cell::new(None);
    let steps_now = || steps_before + steps_start.get().map_or(0.0, |t| t.elapsed().as_secs_f64());
    let checkpoint =
        |r: &ScenarioRun, records: &[Record], frames: &[f64], next_frame: f64, next: f64| {
            if checkpoint_every <= 0.0 {
                return Ok(());
            }
            let c = fracnet::checkpoint::Checkpoint {
                format: fracnet::checkpoint::FORMAT,
                fracnet_version: fracnet::checkpoint::this_version(),
                scenario_text: text.to_string(),
                scenario_file: s.file.clone(),
                run: r.save_state(),
                records: records.to_vec(),
                frame_times: frames.to_vec(),
                next_frame,
                next_checkpoint: next,
                wall_s: wall_now(),
                setup_s,
                steps_s: steps_now(),
            };
            fracnet::checkpoint::write(&fracnet::checkpoint::path_in(out), &c)
                .map_err(|e| e.to_string())
        };
    let stats = r.sim.model.mesh.stats.clone();
    say(&format!(
        "mesh: {} triangles, {} interfaces, min angle {:.1}°; pumping {:.1} s, {} phase(s)",
        stats.triangles,
        stats.interfaces,
        stats.min_angle_deg,
        s.end_time,
        r.phases.len()
    ));
    let out_files = Outputs::new(out, s);
    if let Err(e) = out_files.write("scenario.toml", text.as_bytes()) {
        eprintln!("error: {e}");
        return ExitCode::from(1);
    }
    if !resumed {
        if let Err(e) = out_files.frame(&r, &mut frame_times) {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    }
    let bar = if plain {
        None
    } else {
        let b = ProgressBar::new((s.end_time * 1000.0).ceil() as u64);
        b.set_style(
            ProgressStyle::with_template("{bar:30} {msg} [{elapsed_precise}, ETA {eta_precise}]")
                .expect("progress template"),
        );
        Some(b)
    };
    if !quiet {
        let bar = bar.clone();
        r.sim.on_failed_attempt = Some(Box::new(move |f: &fracnet::coupling::FailedAttempt| {
            let msg = format!(
                "step from t = {:.4} s: attempt at Δt {:.3e} s failed ({}); {}",
                f.start, f.dt, f.reason, f.next
            );
            match &bar {
                Some(b) => b.println(msg),
                None => eprintln!("{msg}"),
            }
        }));
    }
    let mut last_line = Instant::now();
    let mut last_write = Instant::now();
    steps_start.set(Some(Instant::now()));
    let mut stop: Option<String> = None;
    while !r.finished() {
        if INTERRUPTED.load(Ordering::SeqCst) {
            stop = Some(format!(
                "interrupted by the user (Ctrl-C or SIGTERM) at t = {:.4} s",
                r.sim.time
            ));
            break;
        }
        match r.step() {
            Ok((rep, rec)) => {
                if !quiet {
                    // The failed attempts were told as they happened (`on_failed_attempt`).
                    let start = rec.time_s - rep.dt;
                    let mut msgs: Vec<String> = Vec::new();
                    // The last resorts of a step that failed down to the smallest Δt.
                    if rep.lag_retries > 0 {
                        msgs.push(format!(
                            "step from t = {start:.4} s passed with {} friction limit(s) lagged, tried again from its first Δt",
                            rep.lagged_limits
                        ));
                    }
                    if rep.drain_retries > 0 {
                        msgs.push(format!(
                            "step from t = {start:.4} s passed with pockets short of fluid taken to the lag floor, tried again from its first Δt"
                        ));
                    }
                    if rep.relax_retries > 0 {
                        msgs.push(format!(
                            "step from t = {start:.4} s passed with the mechanics' stalled Newton corrections relaxed (initial-stiffness iterations), tried again from its first Δt"
                        ));
                    }
                    for msg in msgs {
                        match &bar {
                            Some(b) => b.println(msg),
                            None => eprintln!("{msg}"),
                        }
                    }
                }
                let line = format!(
                    "t {:8.3} s  pumped {:8.3} m³  p_w {:7.3} MPa  net {:6.3} MPa  half-length {:6.2} m  step {} (Δt {:.2e} s, {} iterations)  wall {}",
                    rec.time_s,
                    rec.injected_m3,
                    rec.wellbore_pressure_pa * 1e-6,
                    rec.net_pressure_pa * 1e-6,
                    rec.half_length_m,
                    r.counters.time_steps,
                    rec.dt_s,
                    rec.coupling_iterations,
                    clock_time(wall_now())
                );
                match &bar {
                    Some(b) => {
                        b.set_position((rec.time_s * 1000.0) as u64);
                        b.set_message(line);
                    }
                    None => {
                        if !quiet && last_line.elapsed().as_secs_f64() >= 5.0 {
                            eprintln!("{line}");
                            last_line = Instant::now();
                        }
                    }
                }
                records.push(rec);
                if let Progress::Report(f) = progress {
                    f(r.sim.time);
                }
                // Frames at every output interval; the tables and summary with them, and
                // also every TABLES_EVERY_S of wall time between frames (long steps), so a
                // run that is killed leaves its record up to the last minute.
                let frame_due = r.sim.time >= next_frame * (1.0 - 1e-9) || r.finished();
                if frame_due || last_write.elapsed().as_secs_f64() >= TABLES_EVERY_S {
                    let mut res = Ok(());
                    if frame_due {
                        while next_frame <= r.sim.time * (1.0 + 1e-9) {
                            next_frame += s.output_interval;
                        }
                        res = out_files.frame(&r, &mut frame_times);
                    }
                    let wall = wall_now();
                    if let Err(e) = res.and_then(|_| out_files.progress(&r, &records, wall)) {
                        stop = Some(e);
                        break;
                    }
                    last_write = Instant::now();
                }
                if r.sim.time >= next_checkpoint * (1.0 - 1e-9) && !r.finished() {
                    while next_checkpoint <= r.sim.time * (1.0 + 1e-9) {
                        next_checkpoint += checkpoint_every;
                    }
                    if let Err(e) =
                        checkpoint(&r, &records, &frame_times, next_frame, next_checkpoint)
                    {
                        stop = Some(e);
                        break;
                    }
                }
            }
            Err(e) => {
                stop = Some(e.to_string());
                break;
            }
        }
    }
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let steps_s = steps_now();
    let wall = wall_now();
    let status = if stop.is_some() {
        "stopped"
    } else {
        "completed"
    };
    // The maps of the last state (a stopped run's too), unless a frame just drew it.
    let mut summary_res = if frame_times.last() == Some(&r.sim.time) {
        Ok(())
    } else {
        out_files.maps(&r)
    };
    if summary_res.is_ok() {
        summary_res = out_files.tables(&r, &records);
    }
    if summary_res.is_ok() {
        summary_res = out_files.summary_with_stages(
            &r,
            &records,
            wall,
            status,
            stop.as_deref(),
            [("setup", setup_s), ("time_steps", steps_s)],
        );
    }
    // The last state too: a stopped run can be resumed from where it stopped.
    if summary_res.is_ok() {
        summary_res = checkpoint(&r, &records, &frame_times, next_frame, next_checkpoint);
    }
    if let Err(e) = summary_res {
        eprintln!("error: {e}");
        return ExitCode::from(1);
    }
    let bal = r.sim.balance_error();
    say(&format!(
        "{status} at t = {:.3} s after {} steps in {:.1} s: pumped {:.4} m³, wellbore pressure {:.3} MPa, volume balance {:.1e}; results in {}",
        r.sim.time,
        r.counters.time_steps,
        wall,
        r.sim.injected * s.thickness,
        r.wellbore_pressure() * 1e-6,
        bal,
        out.display()
    ));
    match stop {
        Some(why) => {
            eprintln!(
                "error: run stopped: {why} (outputs up to t = {:.4} s kept in {})",
                r.sim.time,
                out.display()
            );
            if INTERRUPTED.load(Ordering::SeqCst) {
                ExitCode::from(INTERRUPTED_STATUS)
            } else {
                ExitCode::from(1)
            }
        }
        None => ExitCode::SUCCESS,
    }
}

/// Wall seconds between rewrites of the tables and the summary when no frame is due.
const TABLES_EVERY_S: f64 = 60.0;

/// The files of a run folder.
struct Outputs {
    dir: std::path::PathBuf,
    vtk: bool,
    cluster_names: Vec<String>,
    well_names: Vec<String>,
    bedding: bool,
}

impl Outputs {
    fn new(dir: &Path, s: &Scenario) -> Self {
        Self {
            dir: dir.to_path_buf(),
            vtk: s.vtk,
            cluster_names: s.clusters.iter().map(|c| c.name.clone()).collect(),
            well_names: s.wells.iter().map(|w| w.name.clone()).collect(),
            bedding: !s.bedding_planes.is_empty(),
        }
    }

    fn write(&self, name: &str, bytes: &[u8]) -> Result<(), String> {
        let p = self.dir.join(name);
        fracnet::output::write_atomic(&p, bytes)
            .map_err(|e| format!("cannot write {}: {e}", p.display()))
    }

    /// A VTK frame at the current time (when the scenario asks for VTK).
    fn frame(&self, r: &ScenarioRun, times: &mut Vec<f64>) -> Result<(), String> {
        if !self.vtk {
            return self.maps(r);
        }
        times.push(r.sim.time);
        let dir = self.dir.join("vtk");
        let data = (!r.scenario.maps.is_empty()).then(|| r.map_data());
        let pressures = r.interface_pressures();
        let (model, state, names) = (&r.sim.model, &r.sim.state, &r.scenario.maps);
        let times = &*times;
        // The VTK frame is written while the maps are drawn.
        let (maps, vtk) = rayon::join(
            || match &data {
                Some(data) => self.write_maps(names, data),
                None => Ok(()),
            },
            || {
                fracnet::output::vtk::write_frame(
                    &dir,
                    times.len() - 1,
                    times,
                    model,
                    state,
                    &pressures,
                )
                .map_err(|e| format!("cannot write {}: {e}", dir.display()))
            },
        );
        maps.and(vtk)
    }

    /// The `[output] maps` of the current state, in `DIR/maps/`.
    fn maps(&self, r: &ScenarioRun) -> Result<(), String> {
        if r.scenario.maps.is_empty() {
            return Ok(());
        }
        self.write_maps(&r.scenario.maps, &r.map_data())
    }

    /// The maps `names` of `data` and their data as JSON, in `DIR/maps/`.
    fn write_maps(
        &self,
        names: &[String],
        data: &fracnet::output::maps::MapData,
    ) -> Result<(), String> {
        let json = serde_json::to_vec(data).map_err(|e| format!("map_data.json: {e}"))?;
        self.write("maps/map_data.json", &json)?;
        fracnet::output::maps::write_maps(&self.dir.join("maps"), names, data)
            .map_err(|e| e.to_string())
    }

    fn tables(&self, r: &ScenarioRun, records: &[Record]) -> Result<(), String> {
        let ts =
            tables::timeseries_csv(records, &self.cluster_names, &self.well_names, self.bedding)
                .map_err(|e| format!("timeseries.csv: {e}"))?;
        self.write("timeseries.csv", &ts)?;
        let profile = r.profiles();
        let pr = tables::profile_csv(&profile).map_err(|e| format!("profile.csv: {e}"))?;
        self.write("profile.csv", &pr)?;
        fracnet::output::plots::write_histories(
            &self.dir.join("plots"),
            &r.scenario,
            records,
            &profile,
        )
        .map(|_| ())
        .map_err(|e| e.to_string())
    }

    /// Tables and a `running` summary of the run so far.
    fn progress(&self, r: &ScenarioRun, records: &[Record], wall: f64) -> Result<(), String> {
        self.tables(r, records)?;
        self.summary_with_stages(r, records, wall, "running", None, [])
    }

    fn summary_with_stages<const N: usize>(
        &self,
        r: &ScenarioRun,
        records: &[Record],
        wall: f64,
        status: &str,
        reason: Option<&str>,
        stages: [(&str, f64); N],
    ) -> Result<(), String> {
        let s = &r.scenario;
        let h = s.thickness;
        let stats = &r.sim.model.mesh.stats;
        let (tensile, shear, initial) = r.lengths_by_mode();
        let outcomes = r.natural_fracture_outcomes();
        let (wide, total) = r.length_wider_than(s.effective_width);
        let clusters = r.cluster_states();
        let treatment = r.treatment();
        let p_final = r.wellbore_pressure();
        let well_final = r.well_pressures();
        let wells: Vec<serde_json::Value> = s
            .wells
            .iter()
            .enumerate()
            .map(|(i, w)| {
                serde_json::json!({
                    "name": w.name,
                    "final_pressure_pa": well_final[i],
                    "max_pressure_pa": r.max_pressure[i],
                })
            })
            .collect();
        let t = &r.sim.times;
        let solver_stages = [
            ("mechanics", t.mechanics),
            ("compliance", t.compliance),
            ("flow", t.flow),
            ("failure", t.failure),
        ];
        let stage_seconds: serde_json::Map<String, serde_json::Value> = stages
            .iter()
            .chain(&solver_stages)
            .map(|(k, v)| (k.to_string(), serde_json::json!(v)))
            .collect();
        let mut summary = serde_json::json!({
            "scenario": s.name,
            "scenario_file": s.file,
            "fracnet_version": env!("CARGO_PKG_VERSION"),
            "status": status,
            "stop_reason": reason,
            "time_s": r.sim.time,
            "end_time_s": s.end_time,
            "elements": stats.triangles,
            "interfaces": stats.interfaces,
            "nodes": stats.nodes,
            "steps": r.counters.time_steps,
            "wall_time_s": wall,
            "mesh": stats,
            "injected_volume_m3": r.sim.injected * h,
            "stored_volume_m3": r.sim.stored_pumped() * h,
            "lag_pore_fluid_m3": r.sim.drawn * h,
            "leaked_volume_m3": r.sim.leaked * h,
            "mass_balance_error": r.sim.balance_error(),
            "max_step_mass_balance_error": records.iter().map(|x| x.mass_balance_error).fold(0.0, f64::max),
            "final_wellbore_pressure_pa": p_final,
            "final_net_pressure_pa": p_final - fracnet::driver::smallest_compression(s),
            "wells": wells,
            "total_fracture_length_m": total,
            "tensile_length_m": tensile,
            "shear_length_m": shear,
            "shear_fraction": if tensile + shear > 0.0 { shear / (tensile + shear) } else { 0.0 },
            "initial_flaw_length_m": initial,
            "natural_fractures": {
                "count": outcomes.len(),
                "opened": outcomes.iter().filter(|o| o.opened).count(),
                "crossed": outcomes.iter().filter(|o| o.crossed).count(),
                "arrested": outcomes.iter().filter(|o| o.arrested()).count(),
                "untouched": outcomes.iter().filter(|o| !o.touched).count(),
                "opened_length_m": outcomes.iter().map(|o| o.opened_length_m).sum::<f64>(),
                "tensile_length_m": outcomes.iter().map(|o| o.tensile_length_m).sum::<f64>(),
                "shear_length_m": outcomes.iter().map(|o| o.shear_length_m).sum::<f64>(),
                "leaked_volume_m3": outcomes.iter().map(|o| o.leaked).sum::<f64>() * h,
            },
            "leaked_into_intact_planes_m3": r.sim.plane_leaked * h,
            "effective_fracture_area_m2": wide * h,
            "unpropped_fraction": if total > 0.0 { 1.0 - wide / total } else { 0.0 },
            "clusters": clusters,
            "cluster_length_spread": fracnet::driver::spread(clusters.iter().map(|c| c.fracture_length_m)),
            "counters": {
                "time_steps": r.counters.time_steps,
                "picard_iterations": r.counters.picard_iterations,
                "mechanics_iterations": r.counters.mechanics_iterations,
                "step_cuts": r.counters.cuts,
                "open_retries": r.counters.open_retries,
                "corner_retries": r.counters.corner_retries,
                "relinearise_retries": r.counters.relinearise_retries,
                "lagged_friction_limits": r.counters.lagged_limits,
                "lag_retries": r.counters.lag_retries,
                "drain_retries": r.counters.drain_retries,
                "relax_retries": r.counters.relax_retries,
                "factorizations": r.sim.solver.factorizations(),
                "linear_solves": r.sim.solver.implicit().map_or(0, |s| s.total_solves),
                "krylov_iterations": r.sim.solver.implicit().map_or(0, |s| s.total_krylov_iterations),
                "stage_seconds": stage_seconds,
            },
            "mechanics": {
                "solver": s.solver.to_string(),
                "tangent": s.mechanics.tangent.to_string(),
                "tangent_at_end": r.sim.solver.implicit().map(|i| i.tangent_in_use().to_string()),
                "coupling": if r.sim.solver.implicit().is_some() { "newton" } else { "picard" },
                "coupled_newton": s.coupled_newton,
                "regime_holds": s.regime_holds,
            },
        });
        // The treatment metrics (a second object: one json! of all keys exceeds the macro's
        // recursion limit).
        let extra = serde_json::json!({
            "stimulated_area_m2": treatment.stimulated_area_m2,
            "near_wellbore_tortuosity": treatment.near_wellbore_tortuosity,
            "longitudinal_length_m": treatment.longitudinal_length_m,
            "branch_points": r.branch_points(),
            "severe_kinks": treatment.severe_kinks,
            "bedding_planes": r.bedding_summary(),
            "layers": r.layer_summary(),
            "fracture_height_m": r.network_extent().map_or(0.0, |(lo, hi)| hi[1] - lo[1]),
            "treatment": treatment.clusters,
        });
        if let (Some(m), serde_json::Value::Object(e)) = (summary.as_object_mut(), extra) {
            m.extend(e);
        }
        self.write(
            "summary.json",
            serde_json::to_string_pretty(&summary)
                .expect("json")
                .as_bytes(),
        )
    }
}

/// Seconds as h:mm:ss (wall time in the progress lines).
fn clock_time(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

#[cfg(test)]
mod clock_tests {
    use super::clock_time;

    #[test]
    fn wall_time_reads_as_hours_minutes_seconds() {
        assert_eq!(clock_time(0.4), "0:00:00");
        assert_eq!(clock_time(59.6), "0:01:00");
        assert_eq!(clock_time(3725.0), "1:02:05");
    }
}
