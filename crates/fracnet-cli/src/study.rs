//! `fracnet study STUDY [--out DIR] [--smoke] [--jobs N] [--resume | --report-only]`:
//! runs a study's variants in parallel, each into its own folder, and writes the
//! comparison.

use crate::run;
use fracnet::study::{CaseResult, Study};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Wall time between two lines of a study's progress that give its running cases'
/// simulated times, s.
const RUNNING_EVERY_S: f64 = 60.0;

/// The progress line of a study with `done` of its `n` cases finished and `running`
/// (name, simulated time reached, end time in s) under way.
fn running_line(done: usize, n: usize, running: &[(&str, f64, f64)]) -> String {
    let cases: Vec<String> = running
        .iter()
        .map(|(name, t, end)| format!("{name} at {t:.2} of {end:.2} s"))
        .collect();
    format!(
        "[{done}/{n} done, {} running] {}",
        running.len(),
        cases.join("; ")
    )
}

/// A pool of `threads` for the cases one worker of a study runs, one after another.
/// Measured with two cases at a time on the 2-core workplace machine, every time series
/// the same to the byte (the factorisation's task split is fixed, `FACTOR_TASKS`):
/// - one pool shared by both workers: section 6.2's study 507.9 s (993.5 s summed over
///   its 24 cases), three cases 4-6 times as long as alone, in their mechanics solves
///   (A1 dip 30: 131.7 s against 26.6 s run alone); section 4.3's 99.7 s (171.1 s);
/// - a pool of one thread per worker: 337.1 s (646.0 s) and 125.8 s (222.3 s; every case
///   15-50 % slower, without the other core when the other case waits);
/// - a pool of both cores per worker (this): 383.4 s (759.7 s; no case above 47 s) and
///   102.1 s (181.3 s); the last case running keeps both cores.
fn case_pool(threads: usize) -> Option<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .ok()
}

/// Reads the summary a case left, if any.
fn read_summary(dir: &Path) -> Option<serde_json::Value> {
    let bytes = std::fs::read(dir.join("summary.json")).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// What became of a case, from the folder it left.
fn case_result(
    case: &fracnet::study::Case,
    dir: &Path,
    wall: f64,
    code: Option<ExitCode>,
) -> CaseResult {
    let summary = read_summary(dir);
    let (status, reason) = match &summary {
        Some(s) => (
            s["status"].as_str().unwrap_or("unknown").to_string(),
            s["stop_reason"].as_str().map(str::to_string),
        ),
        None => (
            "failed".to_string(),
            Some(match code {
                Some(code) => format!("no summary.json ({code:?})"),
                None => "no summary.json".into(),
            }),
        ),
    };
    CaseResult {
        name: case.name.clone(),
        slug: case.slug.clone(),
        status,
        reason,
        wall_time_s: wall,
        summary,
    }
}

/// What `fracnet study` does with the cases.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Runs every case from its start.
    Run,
    /// Continues the cases an earlier invocation left unfinished ([`plan`]).
    Resume,
    /// Runs nothing: the report is rebuilt from the case folders.
    ReportOnly,
}

/// What `--resume` does with one case.
enum Plan {
    /// Runs it from its start: it has no folder, or its folder holds no checkpoint.
    Fresh,
    /// Continues it from its checkpoint: it was interrupted (Ctrl-C, SIGTERM) or killed.
    Continue(Box<fracnet::checkpoint::Checkpoint>),
    /// Leaves it as it is and reports it from its folder: it completed, or stopped on an
    /// error (continued, it would stop again where it stopped; `fracnet resume` of its
    /// folder tries).
    Keep,
}

/// The plan of `--resume` for `case`, from the folder `dir` it left. An error when the
/// folder was written for another scenario than the study now gives the case (the study
/// file or its base was edited since), or its checkpoint cannot be used.
fn plan(case: &fracnet::study::Case, dir: &Path) -> Result<Plan, String> {
    let Some(summary) = read_summary(dir) else {
        return Ok(Plan::Fresh);
    };
    let scenario = dir.join("scenario.toml");
    if std::fs::read_to_string(&scenario).ok().as_deref() != Some(case.text.as_str()) {
        return Err(format!(
            "case \"{}\": {} is not the scenario the study now gives this case (the study \
             file or its base changed since it ran); remove {} to run it afresh",
            case.name,
            scenario.display(),
            dir.display()
        ));
    }
    let status = summary["status"].as_str().unwrap_or("");
    let reason = summary["stop_reason"].as_str().unwrap_or("");
    let unfinished =
        status == "running" || (status == "stopped" && reason.starts_with(INTERRUPTED));
    if !unfinished {
        return Ok(Plan::Keep);
    }
    let ckpt = fracnet::checkpoint::path_in(dir);
    if !ckpt.exists() {
        return Ok(Plan::Fresh);
    }
    fracnet::checkpoint::read(&ckpt, &case.text, &scenario.display().to_string())
        .map(|c| Plan::Continue(Box::new(c)))
        .map_err(|e| format!("case \"{}\": {e}", case.name))
}

/// How the stop reason of an interrupted run begins (`run::execute`).
const INTERRUPTED: &str = "interrupted by the user";

/// The wall time a case's summary gives (all of its run's parts), s.
fn summary_wall(res: &CaseResult) -> Option<f64> {
    res.summary.as_ref().and_then(|s| s["wall_time_s"].as_f64())
}

/// A case not run by this invocation, as its folder records it.
fn recorded_result(case: &fracnet::study::Case, dir: &Path) -> CaseResult {
    let mut res = case_result(case, dir, 0.0, None);
    res.wall_time_s = summary_wall(&res).unwrap_or(0.0);
    res
}

/// `fracnet study`, in `mode`.
pub fn study(path: &Path, out: &Path, smoke: bool, jobs: usize, mode: Mode) -> ExitCode {
    let start = Instant::now();
    run::handle_interrupts();
    let st = match Study::from_file(path, smoke) {
        Ok(s) => s,
        Err(errors) => {
            for e in &errors {
                eprintln!("error: {e}");
            }
            eprintln!(
                "{} refused: {} problem(s); no case was run",
                path.display(),
                errors.len()
            );
            return ExitCode::from(2);
        }
    };
    let n = st.cases.len();
    // With `--resume`: the cases kept as their folders left them, and the checkpoint each
    // continued case starts from (taken by the worker that runs it).
    let mut kept = vec![false; n];
    let mut checkpoints: Vec<Mutex<Option<fracnet::checkpoint::Checkpoint>>> =
        (0..n).map(|_| Mutex::new(None)).collect();
    if mode == Mode::Resume {
        let mut errors = Vec::new();
        for (i, case) in st.cases.iter().enumerate() {
            match plan(case, &out.join(&case.slug)) {
                Ok(Plan::Fresh) => {}
                Ok(Plan::Continue(c)) => checkpoints[i] = Mutex::new(Some(*c)),
                Ok(Plan::Keep) => kept[i] = true,
                Err(e) => errors.push(e),
            }
        }
        if !errors.is_empty() {
            for e in &errors {
                eprintln!("error: {e}");
            }
            eprintln!(
                "{} --resume refused: {} problem(s); no case was run",
                path.display(),
                errors.len()
            );
            return ExitCode::from(2);
        }
    }
    // The cases to run, in order.
    let order: Vec<usize> = match mode {
        Mode::Run | Mode::Resume => (0..n).filter(|&i| !kept[i]).collect(),
        Mode::ReportOnly => Vec::new(),
    };
    let continued = checkpoints
        .iter()
        .filter(|c| c.lock().expect("checkpoint lock").is_some())
        .count();
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    let jobs = if jobs == 0 { cores } else { jobs }.clamp(1, order.len().max(1));
    // One case at a time runs in the shared pool of every core.
    run::set_threads(0);
    let pooled = jobs <= rayon::current_num_threads();
    let resumed = if mode == Mode::Resume {
        format!(
            " ({} kept as they are, {continued} continued from their checkpoints, {} from their starts)",
            n - order.len(),
            order.len() - continued
        )
    } else {
        String::new()
    };
    eprintln!(
        "study: {} — {n} cases{}, {jobs} at a time{resumed}; outputs in {}",
        st.name,
        if smoke { " (smoke size)" } else { "" },
        out.display()
    );
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(n - order.len());
    let results: Mutex<Vec<Option<CaseResult>>> = Mutex::new(vec![None; n]);
    // The simulated time each running case has reached (`None`: not running).
    let reached: Mutex<Vec<Option<f64>>> = Mutex::new(vec![None; n]);
    // Sets case i's entry; the number of cases running after it.
    let set_reached = |i: usize, t: Option<f64>| {
        let mut r = reached.lock().expect("progress lock");
        r[i] = t;
        r.iter().filter(|t| t.is_some()).count()
    };
    let all_done = AtomicBool::new(false);
    // The cases not run are reported from their folders, with the wall times they took.
    {
        let mut r = results.lock().expect("results lock");
        for (i, case) in st.cases.iter().enumerate() {
            if order.contains(&i) {
                continue;
            }
            r[i] = Some(recorded_result(case, &out.join(&case.slug)));
        }
    }
    // With several cases at a time each worker has a pool of its own, of every core
    // (`case_pool`): in one shared pool a case's thread, waiting on its share of a sweep
    // or a solve, takes up the other case's pieces.
    std::thread::scope(|scope| {
        // Every RUNNING_EVERY_S, how far the running cases have got.
        scope.spawn(|| {
            let mut last = Instant::now();
            while !all_done.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(200));
                if last.elapsed().as_secs_f64() < RUNNING_EVERY_S {
                    continue;
                }
                last = Instant::now();
                let times = reached.lock().expect("progress lock").clone();
                let running: Vec<(&str, f64, f64)> = times
                    .iter()
                    .enumerate()
                    .filter_map(|(i, t)| {
                        let case = &st.cases[i];
                        t.map(|t| (case.name.as_str(), t, case.scenario.end_time))
                    })
                    .collect();
                if !running.is_empty() {
                    eprintln!("{}", running_line(done.load(Ordering::SeqCst), n, &running));
                }
            }
        });
        let workers: Vec<_> = (0..jobs)
            .map(|_| {
                scope.spawn(|| {
                    let pool = (jobs > 1).then(|| case_pool(cores)).flatten();
                    loop {
                        if run::interrupted() {
                            break;
                        }
                        let Some(&i) = order.get(next.fetch_add(1, Ordering::SeqCst)) else {
                            break;
                        };
                        let case = &st.cases[i];
                        let from = checkpoints[i].lock().expect("checkpoint lock").take();
                        let t0 = from.as_ref().map(|c| c.run.sim.time);
                        let now = set_reached(i, Some(t0.unwrap_or(0.0)));
                        eprintln!(
                            "[{}/{n} done, {now} running] {}: {}",
                            done.load(Ordering::SeqCst),
                            case.name,
                            match t0 {
                                Some(t) => format!("continued from its checkpoint at {t:.2} s"),
                                None => "started".into(),
                            }
                        );
                        let dir = out.join(&case.slug);
                        let t = Instant::now();
                        let every = case.scenario.output_interval;
                        let report = |time: f64| {
                            set_reached(i, Some(time));
                        };
                        let exec = || {
                            let progress = run::Progress::Report(&report);
                            run::execute(&case.scenario, &case.text, &dir, progress, t, every, from)
                        };
                        // Several cases at a time: each in its worker's own pool; one at a
                        // time: on a thread of the shared pool (`run::in_pool`).
                        let code = match &pool {
                            Some(pool) => pool.install(exec),
                            None if pooled => run::in_pool(exec),
                            None => exec(),
                        };
                        let wall = t.elapsed().as_secs_f64();
                        let left = set_reached(i, None);
                        let mut res = case_result(case, &dir, wall, Some(code));
                        if t0.is_some() {
                            // Every part of the case's run, as its summary counts it.
                            res.wall_time_s = summary_wall(&res).unwrap_or(wall);
                        }
                        let finished = done.fetch_add(1, Ordering::SeqCst) + 1;
                        eprintln!(
                            "[{finished}/{n} done, {left} running] {}: {} in {wall:.1} s{}",
                            case.name,
                            res.status,
                            res.reason
                                .as_deref()
                                .map(|r| format!(" ({r})"))
                                .unwrap_or_default()
                        );
                        results.lock().expect("results lock")[i] = Some(res);
                    }
                })
            })
            .collect();
        for w in workers {
            // A worker that panicked has left its case unrecorded ("not run" below).
            if w.join().is_err() {
                eprintln!("error: a case's run panicked; the cases it had left are not run");
            }
        }
        all_done.store(true, Ordering::SeqCst);
    });
    let results: Vec<CaseResult> = results
        .into_inner()
        .expect("results lock")
        .into_iter()
        .enumerate()
        .map(|(i, r)| {
            r.unwrap_or_else(|| CaseResult {
                name: st.cases[i].name.clone(),
                slug: st.cases[i].slug.clone(),
                status: "not run".into(),
                reason: Some("interrupted before it started".into()),
                wall_time_s: 0.0,
                summary: None,
            })
        })
        .collect();
    let wall = start.elapsed().as_secs_f64();
    let images = match write_figures(&st, &results, out) {
        Ok(i) => i,
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let timing = match mode {
        Mode::Run => fracnet::study::Timing::Ran(wall),
        Mode::Resume => fracnet::study::Timing::Resumed {
            wall_s: wall,
            continued,
        },
        Mode::ReportOnly => fracnet::study::Timing::Rebuilt,
    };
    let md = fracnet::study::report_markdown(&st, &results, &images, timing);
    let json = serde_json::json!({
        "study": st.name,
        "study_file": st.file,
        "smoke": smoke,
        "wall_time_s": (mode != Mode::ReportOnly).then_some(wall),
        "resumed": mode == Mode::Resume,
        "case_wall_time_sum_s": results.iter().map(|r| r.wall_time_s).sum::<f64>(),
        "cases": results.iter().map(|r| serde_json::json!({
            "name": r.name, "folder": r.slug, "status": r.status, "stop_reason": r.reason,
            "wall_time_s": r.wall_time_s,
            "metrics": st.metrics.iter().map(|m| (m.clone(), r.summary.as_ref().and_then(|s| fracnet::study::metric(s, m)).into())).collect::<serde_json::Map<String, serde_json::Value>>(),
        })).collect::<Vec<_>>(),
        "claims": st.claims.iter().map(|c| {
            let (verdict, values) = fracnet::study::judge(c, &results);
            serde_json::json!({"claim": c.claim, "source": c.source, "metric": c.metric,
                "comparison": c.comparison, "verdict": verdict, "values": values})
        }).collect::<Vec<_>>(),
    });
    for (name, bytes) in [
        ("study.md", md.into_bytes()),
        (
            "study.json",
            serde_json::to_vec_pretty(&json).expect("json"),
        ),
    ] {
        if let Err(e) = fracnet::output::write_atomic(&out.join(name), &bytes) {
            eprintln!("error: cannot write {}: {e}", out.join(name).display());
            return ExitCode::from(1);
        }
    }
    let completed = results.iter().filter(|r| r.status == "completed").count();
    eprintln!(
        "study done in {wall:.1} s ({:.1} s summed over the cases): {completed}/{n} completed; report in {}",
        results.iter().map(|r| r.wall_time_s).sum::<f64>(),
        out.join("study.md").display()
    );
    if run::interrupted() {
        ExitCode::from(130)
    } else if completed < n {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    }
}

/// The bar charts of the study's `charts` metrics and the `maps` side by side; returns
/// their file names in `out`.
fn write_figures(st: &Study, results: &[CaseResult], out: &Path) -> Result<Vec<String>, String> {
    let mut images = Vec::new();
    for m in &st.charts {
        let bars = fracnet::output::plots::Bars {
            title: format!("{} — {m}", st.name),
            y_label: fracnet::study::metric_axis_label(m),
            bars: results
                .iter()
                .map(|r| {
                    let v = r
                        .summary
                        .as_ref()
                        .and_then(|s| fracnet::study::metric(s, m));
                    (fracnet::study::chart_label(r), v.unwrap_or(f64::NAN))
                })
                .collect(),
        };
        let file = format!("chart_{}.png", fracnet::study::slug(m));
        fracnet::output::plots::write_bars(&out.join(&file), &bars, (960, 540))
            .map_err(|e| e.to_string())?;
        images.push(file);
    }
    let columns = if results.len() == 4 {
        2
    } else {
        results.len().min(3)
    };
    for map in &st.maps {
        let Some((_, file)) = fracnet::output::maps::MAPS.iter().find(|(n, _)| n == map) else {
            continue;
        };
        let inputs: Vec<PathBuf> = results
            .iter()
            .map(|r| out.join(&r.slug).join("maps").join(file))
            .collect();
        if inputs.iter().all(|p| !p.exists()) {
            continue;
        }
        let name = format!("maps_{map}.png");
        fracnet::output::maps::montage(&inputs, columns, &out.join(&name))
            .map_err(|e| e.to_string())?;
        images.push(name);
    }
    Ok(images)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_running_line_gives_each_cases_simulated_time() {
        let line = running_line(
            3,
            9,
            &[
                ("0.85 sequential", 42.733, 60.0),
                ("0.85 alternating", 47.07, 60.0),
            ],
        );
        assert_eq!(
            line,
            "[3/9 done, 2 running] 0.85 sequential at 42.73 of 60.00 s; \
             0.85 alternating at 47.07 of 60.00 s"
        );
    }
}
