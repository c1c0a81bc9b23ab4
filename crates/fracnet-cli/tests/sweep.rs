//! Robustness sweep: random valid smoke-size scenarios across the ranges users meet (moduli,
//! Poisson's ratio, stresses, strengths, rate, viscosity, permeability, natural fractures,
//! bedding planes), each run by the `fracnet` binary. Every one must either complete with
//! a volume balance within 1e-6, or stop with a typed error (exit status 1, summary.json
//! `stopped` with its reason) with its outputs intact: never a panic, never a hang (each
//! run is killed after `TIMEOUT`). The generator draws keys within their ranges, but the
//! random segments may fall nearly on top of each other, which only the mesh can tell: a
//! refusal with exit status 2 and an error naming the file is the clean answer to those
//! and is counted apart. Seeded: the same 100 scenarios every time. About a minute on 2
//! cores.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Scenarios in the sweep.
const CASES: usize = 100;

/// Wall time after which a run counts as hung.
const TIMEOUT: Duration = Duration::from_secs(120);

fn scenario(rng: &mut ChaCha8Rng, i: usize) -> String {
    let e = rng.random_range(10.0..80.0);
    let nu = rng.random_range(0.1..0.35);
    let sxx = rng.random_range(5.0..50.0);
    let syy = sxx + rng.random_range(0.0..10.0);
    let pore = sxx * rng.random_range(0.3..0.8);
    let t0 = rng.random_range(0.5..8.0);
    let cohesion = rng.random_range(2.0..10.0);
    let friction = rng.random_range(20.0..40.0);
    let rate = 10f64.powf(rng.random_range(-2.5..-1.3));
    let viscosity = 10f64.powf(rng.random_range(-3.0..0.0));
    let k = 10f64.powf(rng.random_range(-7.0..-3.0));
    let mut text = format!(
        r#"[simulation]
name = "sweep {i}"
seed = {seed}
output_interval = "0.25 s"

[domain]
width = 40.0
height = 40.0
element_size = 2.0
thickness = 10.0
refine = [{{ center = [20, 20], radius = 8, element_size = 0.5 }}]

[stress]
sxx = "{sxx:.3} MPa"
syy = "{syy:.3} MPa"
sxy = 0.0
pore_pressure = "{pore:.3} MPa"

[rock]
youngs_modulus = "{e:.3} GPa"
poisson_ratio = {nu:.4}
tensile_strength = "{t0:.3} MPa"
cohesion = "{cohesion:.3} MPa"
friction_angle = {friction:.2}
permeability = "{k:.3e} um2"
porosity = 0.05
compressibility = "1e-9 1/Pa"

[fluid]
viscosity = "{viscosity:.4e} Pa s"
reservoir_viscosity = "0.02 cP"

[[wells]]
name = "W1"
path = [[0.0, 20.0], [40.0, 20.0]]
clusters = [{{ name = "C1", at = [20.0, 20.0] }}]

[[schedule]]
clusters = ["C1"]
rate = "{rate:.4e} m3/s"
duration = "0.5 s"

[solver]
max_time_step = "0.25 s"
"#,
        seed = rng.random_range(0..1000u32),
    );
    let nfs = rng.random_range(0..6usize);
    for _ in 0..nfs {
        let (cx, cy) = (rng.random_range(12.0..28.0), rng.random_range(12.0..28.0));
        let half = rng.random_range(1.0..5.0);
        let a: f64 = rng.random_range(0.0..std::f64::consts::PI);
        let (dx, dy) = (half * a.cos(), half * a.sin());
        text += &format!(
            "\n[[natural_fractures]]\nfrom = [{:.3}, {:.3}]\nto = [{:.3}, {:.3}]\ntensile_strength = \"{:.3} MPa\"\ncohesion = \"{:.3} MPa\"\npermeability = \"{:.3e} um2\"\n",
            cx - dx,
            cy - dy,
            cx + dx,
            cy + dy,
            rng.random_range(0.0..2.0),
            rng.random_range(0.0..3.0),
            10f64.powf(rng.random_range(-6.0..-2.0)),
        );
    }
    if rng.random_bool(0.3) {
        text += &format!(
            "\n[bedding_planes]\nspacing = {:.3}\ndip = {:.2}\noffset = {:.3}\ntensile_strength = \"{:.3} MPa\"\ncohesion = \"{:.3} MPa\"\nfriction_angle = 30.0\npermeability = \"{:.3e} um2\"\nporosity = 0.1\n",
            rng.random_range(4.0..12.0),
            rng.random_range(-60.0..60.0),
            rng.random_range(0.0..10.0),
            rng.random_range(0.2..3.0),
            rng.random_range(0.5..4.0),
            10f64.powf(rng.random_range(-5.0..-2.0)),
        );
    }
    text
}

/// What one run did.
#[derive(Debug)]
enum Outcome {
    Completed,
    Stopped(String),
    Refused(String),
    Bad(String),
}

fn run_case(dir: &Path, text: &str) -> Outcome {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("case.toml");
    std::fs::write(&path, text).unwrap();
    let out = dir.join("out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_fracnet"))
        .args(["run", "--quiet", "--checkpoint-every", "0", "--out"])
        .arg(&out)
        .arg(&path)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > TIMEOUT {
            child.kill().unwrap();
            return Outcome::Bad(format!("hung: killed after {TIMEOUT:?}"));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut stderr);
    }
    let summary: Option<serde_json::Value> = std::fs::read_to_string(out.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let rows_ok = std::fs::read_to_string(out.join("timeseries.csv")).is_ok_and(|t| {
        t.lines()
            .skip(1)
            .all(|l| l.split(',').all(|x| x.parse::<f64>().is_ok()))
    });
    match (status.code(), summary) {
        (Some(0), Some(s)) => {
            let balance = s["mass_balance_error"].as_f64().unwrap_or(f64::NAN);
            if s["status"] == "completed" && balance <= 1e-6 && rows_ok {
                Outcome::Completed
            } else {
                Outcome::Bad(format!(
                    "exit 0 but status {} balance {balance:e}",
                    s["status"]
                ))
            }
        }
        (Some(1), Some(s)) => {
            let reason = s["stop_reason"].as_str().unwrap_or("").to_string();
            if s["status"] == "stopped" && !reason.is_empty() && rows_ok {
                Outcome::Stopped(reason)
            } else {
                Outcome::Bad(format!("exit 1 without a stopped summary: {stderr}"))
            }
        }
        (Some(2), _) if stderr.contains("error:") && stderr.contains("case.toml") => {
            Outcome::Refused(stderr.lines().next().unwrap_or("").to_string())
        }
        (code, _) => Outcome::Bad(format!("exit {code:?}: {stderr}")),
    }
}

#[test]
fn random_valid_scenarios_complete_or_stop_cleanly() {
    let root: PathBuf = std::env::temp_dir().join(format!("fracnet-sweep-{}", std::process::id()));
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let cases: Vec<String> = (0..CASES).map(|i| scenario(&mut rng, i)).collect();
    let next = Mutex::new(0usize);
    let outcomes: Mutex<Vec<(usize, Outcome)>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..2 {
            scope.spawn(|| loop {
                let i = {
                    let mut n = next.lock().unwrap();
                    *n += 1;
                    *n - 1
                };
                let Some(text) = cases.get(i) else { break };
                let o = run_case(&root.join(i.to_string()), text);
                outcomes.lock().unwrap().push((i, o));
            });
        }
    });
    let mut outcomes = outcomes.into_inner().unwrap();
    outcomes.sort_by_key(|o| o.0);
    let completed = outcomes
        .iter()
        .filter(|o| matches!(o.1, Outcome::Completed))
        .count();
    // The (case, reason) pairs of one kind of outcome.
    let of_kind = |kind: fn(&Outcome) -> Option<&String>| -> Vec<(&usize, &String)> {
        outcomes
            .iter()
            .filter_map(|(i, o)| kind(o).map(|r| (i, r)))
            .collect()
    };
    let stopped = of_kind(|o| match o {
        Outcome::Stopped(r) => Some(r),
        _ => None,
    });
    let refused = of_kind(|o| match o {
        Outcome::Refused(r) => Some(r),
        _ => None,
    });
    let bad: Vec<_> = outcomes
        .iter()
        .filter_map(|(i, o)| match o {
            Outcome::Bad(r) => Some(format!("case {i}: {r}\n{}", cases[*i])),
            _ => None,
        })
        .collect();
    eprintln!(
        "sweep: {CASES} scenarios, {completed} completed, {} stopped with a typed error, {} refused, {} bad",
        stopped.len(),
        refused.len(),
        bad.len()
    );
    for (i, r) in &stopped {
        eprintln!("  case {i} stopped: {r}");
    }
    for (i, r) in &refused {
        eprintln!("  case {i} refused: {r}");
    }
    assert!(bad.is_empty(), "{}", bad.join("\n\n"));
    assert_eq!(completed + stopped.len() + refused.len(), CASES);
    // Most draws must run: a sweep of refusals would check nothing.
    assert!(
        completed >= CASES * 3 / 4,
        "only {completed} of {CASES} completed"
    );
    let _ = std::fs::remove_dir_all(&root);
}
