//! Studies: a base scenario and named variants of it, each a set of overrides of scenario
//! keys, run and compared in one report (`fracnet study STUDY.toml`).
//!
//! A study file:
//!
//! ```toml
//! [study]
//! name = "Section 5.2: a fracture meeting two natural fractures"
//! base = "../nf_interaction.toml"          # relative to this file
//! metrics = ["natural_fractures.opened", "natural_fractures.crossed"]   # summary.json paths
//! charts = ["natural_fractures.opened_length_m"]                        # bar charts
//! maps = ["failure_mode"]                  # maps put side by side
//! smoke = { "domain.element_size" = 2.0 }  # with --smoke, applied after each variant's set
//!
//! [[variants]]
//! name = "open, 3 MPa"
//! set = { "stress.syy" = "43.9 MPa" }
//!
//! [[claims]]
//! claim = "A larger stress difference makes the fracture cross"
//! source = "Fig. 33"
//! metric = "natural_fractures.crossed"
//! larger = ["cross, 20 MPa"]               # or increasing = [...] / decreasing = [...]
//! smaller = ["open, 3 MPa"]
//! ```
//!
//! An override's key is a dotted path into the scenario: table keys, array indices
//! (`wells.0.clusters.1.at`), whole tables or arrays (`dfn_sets = [...]`). Every table
//! and array on the way must exist in the base scenario; the leaf may be new, and each
//! variant is then checked as a scenario, so that a key the scenario does not know is
//! refused, with the variant's line, before any case runs.
//!
//! A metric is a dotted path into summary.json; in an array of named objects (`clusters`,
//! `wells`) an element is picked by index or by name (`clusters.C2.fracture_length_m`).
//!
//! A claim compares one metric across variants: `increasing` (strictly, in the order
//! given), `decreasing`, `larger` / `smaller` (every variant in `larger` above every
//! one in `smaller`), or `similar` ("has little effect": the values spread by at most
//! `within`, default 0.2, of the largest magnitude among them). It agrees, disagrees, or is undetermined when a variant left no
//! value or its run did not complete. The verdict is computed from the runs, never written by hand.

use crate::scenario::{Scenario, ScenarioError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStudy {
    study: RawHeader,
    #[serde(default)]
    variants: Vec<RawVariant>,
    #[serde(default)]
    claims: Vec<RawClaim>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawHeader {
    name: String,
    base: String,
    #[serde(default)]
    description: Option<String>,
    metrics: Vec<String>,
    #[serde(default)]
    charts: Vec<String>,
    #[serde(default)]
    maps: Vec<String>,
    #[serde(default)]
    set: toml::Table,
    #[serde(default)]
    smoke: toml::Table,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVariant {
    name: String,
    #[serde(default)]
    set: toml::Table,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawClaim {
    claim: String,
    #[serde(default)]
    source: Option<String>,
    metric: String,
    #[serde(default)]
    increasing: Vec<String>,
    #[serde(default)]
    decreasing: Vec<String>,
    #[serde(default)]
    larger: Vec<String>,
    #[serde(default)]
    smaller: Vec<String>,
    #[serde(default)]
    similar: Vec<String>,
    #[serde(default)]
    within: Option<f64>,
}

/// How a claim compares its variants.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Comparison {
    /// The metric rises strictly along the variants, in order.
    Increasing(Vec<String>),
    /// It falls strictly along them.
    Decreasing(Vec<String>),
    /// Every variant of the first list above every one of the second.
    Larger(Vec<String>, Vec<String>),
    /// The variants' values spread by at most `within` of the largest magnitude among
    /// them: (max − min) ≤ within · max |x| ("has little effect").
    Similar(Vec<String>, f64),
}

impl Comparison {
    fn variants(&self) -> Vec<&String> {
        match self {
            Comparison::Increasing(v) | Comparison::Decreasing(v) => v.iter().collect(),
            Comparison::Larger(a, b) => a.iter().chain(b).collect(),
            Comparison::Similar(v, _) => v.iter().collect(),
        }
    }
}

/// One of the dissertation's claims, as a comparison of a metric across variants.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Claim {
    pub claim: String,
    pub source: Option<String>,
    pub metric: String,
    pub comparison: Comparison,
}

/// One case of a study: its name, output folder name and scenario text.
#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    /// Folder of its outputs inside the study's output folder.
    pub slug: String,
    /// The variant as a scenario file.
    pub text: String,
    pub scenario: Scenario,
}

/// A parsed and checked study.
#[derive(Debug, Clone)]
pub struct Study {
    pub name: String,
    pub description: Option<String>,
    pub file: String,
    pub base: PathBuf,
    pub metrics: Vec<String>,
    pub charts: Vec<String>,
    pub maps: Vec<String>,
    pub claims: Vec<Claim>,
    pub cases: Vec<Case>,
    /// Whether the smoke overrides were applied.
    pub smoke: bool,
}

/// Default `within` of a `similar` claim: a fifth of the largest value.
pub const DEFAULT_WITHIN: f64 = 0.2;

/// Top-level keys of summary.json a metric may start with.
pub const SUMMARY_KEYS: &[&str] = &[
    "time_s",
    "elements",
    "interfaces",
    "nodes",
    "steps",
    "wall_time_s",
    "injected_volume_m3",
    "stored_volume_m3",
    "lag_pore_fluid_m3",
    "leaked_volume_m3",
    "leaked_into_intact_planes_m3",
    "mass_balance_error",
    "max_step_mass_balance_error",
    "final_wellbore_pressure_pa",
    "final_net_pressure_pa",
    "wells",
    "total_fracture_length_m",
    "tensile_length_m",
    "shear_length_m",
    "shear_fraction",
    "initial_flaw_length_m",
    "natural_fractures",
    "effective_fracture_area_m2",
    "unpropped_fraction",
    "clusters",
    "cluster_length_spread",
    "stimulated_area_m2",
    "near_wellbore_tortuosity",
    "longitudinal_length_m",
    "branch_points",
    "severe_kinks",
    "bedding_planes",
    "treatment",
    "counters",
];

/// The axis label of a summary.json path: its words, then its unit read off the key's
/// suffix (`_m` → m, `_m2` → m², `_m3` → m³, `_pa` → Pa, `_s` → s; none for counts and
/// fractions), then the path itself, e.g. `total fracture length, m
/// (total_fracture_length_m)`.
pub fn metric_axis_label(path: &str) -> String {
    const UNITS: &[(&str, &str)] = &[
        ("_m2", "m²"),
        ("_m3", "m³"),
        ("_pa", "Pa"),
        ("_m", "m"),
        ("_s", "s"),
    ];
    let (stem, unit) = UNITS
        .iter()
        .find_map(|(suffix, unit)| path.strip_suffix(suffix).map(|stem| (stem, Some(*unit))))
        .unwrap_or((path, None));
    let words = stem.replace(['_', '.'], " ");
    match unit {
        Some(unit) => format!("{words}, {unit} ({path})"),
        None => format!("{words} ({path})"),
    }
}

/// A case's name on a chart: with the time it stopped at when it did not complete, so
/// that a partial run's value is not read as a whole one.
pub fn chart_label(case: &CaseResult) -> String {
    let reached = case
        .summary
        .as_ref()
        .and_then(|s| s.get("time_s"))
        .and_then(serde_json::Value::as_f64);
    match (case.status.as_str(), reached) {
        ("completed", _) => case.name.clone(),
        (status, Some(t)) => format!("{} ({status} at {t:.1} s)", case.name),
        (status, None) => format!("{} ({status})", case.name),
    }
}

/// Folder name of a variant: lower-case letters, digits and single dashes.
pub fn slug(name: &str) -> String {
    let mut s = String::new();
    for c in name.chars() {
        if c.is_ascii_alphanumeric() {
            s.push(c.to_ascii_lowercase());
        } else if !s.ends_with('-') && !s.is_empty() {
            s.push('-');
        }
    }
    while s.ends_with('-') {
        s.pop();
    }
    if s.is_empty() {
        "case".into()
    } else {
        s
    }
}

/// Sets `path` (dotted; numeric parts index arrays) in `doc` to `value`. Every table or
/// array on the way must exist; the leaf may be new in a table, or one past the end of an
/// array (appended).
pub fn apply_override(doc: &mut toml::Table, path: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(format!("`{path}` is not a dotted key path (an empty part)"));
    }
    let mut root = toml::Value::Table(std::mem::take(doc));
    let result = set_at(&mut root, &parts, 0, value);
    if let toml::Value::Table(t) = root {
        *doc = t;
    }
    result
}

/// `apply_override` below `parts[..depth]`, which is `here`.
fn set_at(
    here: &mut toml::Value,
    parts: &[&str],
    depth: usize,
    value: toml::Value,
) -> Result<(), String> {
    let part = parts[depth];
    let last = depth + 1 == parts.len();
    let at = if depth == 0 {
        "the scenario".to_string()
    } else {
        format!("`{}`", parts[..depth].join("."))
    };
    match here {
        toml::Value::Table(t) => {
            if last {
                t.insert(part.to_string(), value);
                return Ok(());
            }
            let keys = t.keys().cloned().collect::<Vec<_>>().join(", ");
            match t.get_mut(part) {
                Some(next) => set_at(next, parts, depth + 1, value),
                None => Err(format!(
                    "{at} has no `{part}` in the base scenario (keys there: {keys})"
                )),
            }
        }
        toml::Value::Array(a) => {
            let Ok(index) = part.parse::<usize>() else {
                return Err(format!(
                    "{at} is an array: `{part}` must be an index 0–{}",
                    a.len().saturating_sub(1)
                ));
            };
            if last && index == a.len() {
                a.push(value);
                return Ok(());
            }
            if index >= a.len() {
                return Err(format!(
                    "{at} has {} entries in the base scenario: no index {index}",
                    a.len()
                ));
            }
            if last {
                a[index] = value;
                return Ok(());
            }
            set_at(&mut a[index], parts, depth + 1, value)
        }
        _ => Err(format!("{at} is a value, not a table or array")),
    }
}

impl Study {
    /// Reads and checks a study file; `smoke` applies its smoke overrides to every case.
    pub fn from_file(path: &Path, smoke: bool) -> Result<Study, Vec<ScenarioError>> {
        let (text, file) = crate::scenario::read_input(path, "study")?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Study::from_str(&text, &file, dir, smoke)
    }

    /// Parses a study from its text; `dir` is where its `base` path starts.
    pub fn from_str(
        text: &str,
        file: &str,
        dir: &Path,
        smoke: bool,
    ) -> Result<Study, Vec<ScenarioError>> {
        let raw: RawStudy =
            toml::from_str(text).map_err(|e| vec![crate::scenario::toml_error(e, text, file)])?;
        let mut errors = Vec::new();
        let line_of = |needle: &str| text.lines().position(|l| l.contains(needle)).map(|i| i + 1);
        let mut err = |key: String, line: Option<usize>, message: String| {
            errors.push(ScenarioError {
                file: file.into(),
                line,
                key,
                message,
            })
        };
        let h = &raw.study;
        let base = dir.join(&h.base);
        let base_text = match std::fs::read_to_string(&base) {
            Ok(t) => t,
            Err(e) => {
                err(
                    "study.base".into(),
                    line_of("base"),
                    format!("cannot read the base scenario {}: {e}", base.display()),
                );
                return Err(errors);
            }
        };
        let base_doc: toml::Table = match toml::from_str(&base_text) {
            Ok(d) => d,
            Err(e) => {
                let e = crate::scenario::toml_error(e, &base_text, &base.display().to_string());
                err("study.base".into(), line_of("base"), e.to_string());
                return Err(errors);
            }
        };
        if raw.variants.is_empty() {
            err(
                "variants".into(),
                None,
                "a study needs at least one [[variants]] entry (a variant with no `set` runs the base)".into(),
            );
        }
        for m in h
            .metrics
            .iter()
            .chain(&h.charts)
            .chain(raw.claims.iter().map(|c| &c.metric))
        {
            let head = m.split('.').next().unwrap_or("");
            if !SUMMARY_KEYS.contains(&head) {
                err(
                    "study.metrics".into(),
                    line_of(m),
                    format!(
                        "`{m}` is not a summary.json path: it must start with one of {}",
                        SUMMARY_KEYS.join(", ")
                    ),
                );
            }
        }
        for name in &h.maps {
            if !crate::output::maps::MAPS.iter().any(|(n, _)| n == name) {
                err(
                    "study.maps".into(),
                    line_of("maps"),
                    format!(
                        "unknown map `{name}`: one of {}",
                        crate::output::maps::MAPS
                            .iter()
                            .map(|(n, _)| *n)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                );
            }
        }
        let mut cases: Vec<Case> = Vec::new();
        for (i, v) in raw.variants.iter().enumerate() {
            let vline = line_of(&format!("\"{}\"", v.name));
            if cases.iter().any(|c| c.name == v.name) {
                err(
                    format!("variants[{i}].name"),
                    vline,
                    format!("two variants are named `{}`", v.name),
                );
                continue;
            }
            let slug_v = slug(&v.name);
            if cases.iter().any(|c| c.slug == slug_v) {
                err(
                    format!("variants[{i}].name"),
                    vline,
                    format!(
                        "`{}` would share the output folder `{slug_v}` with another variant: rename one",
                        v.name
                    ),
                );
                continue;
            }
            let mut doc = base_doc.clone();
            if let Some(toml::Value::Table(sim)) = doc.get_mut("simulation") {
                sim.insert("name".into(), toml::Value::String(v.name.clone()));
            }
            let smoke_set = if smoke { Some(&h.smoke) } else { None };
            let mut ok = true;
            // The smoke overrides come last: they shrink every case whatever it varies.
            for (table, origin) in [
                (Some(&h.set), "study.set".to_string()),
                (Some(&v.set), format!("variants[{i}].set")),
                (smoke_set, "study.smoke".to_string()),
            ] {
                for (key, value) in table.into_iter().flatten() {
                    if let Err(m) = apply_override(&mut doc, key, value.clone()) {
                        err(
                            format!("{origin}.\"{key}\""),
                            line_of(&format!("\"{key}\"")).or(vline),
                            m,
                        );
                        ok = false;
                    }
                }
            }
            if !ok {
                continue;
            }
            let case_text = match toml::to_string(&doc) {
                Ok(t) => t,
                Err(e) => {
                    err(
                        format!("variants[{i}]"),
                        vline,
                        format!("cannot write the variant: {e}"),
                    );
                    continue;
                }
            };
            let case_file = format!("{file} (variant `{}`)", v.name);
            match Scenario::from_str(&case_text, &case_file) {
                Ok(scenario) => cases.push(Case {
                    name: v.name.clone(),
                    slug: slug_v,
                    text: case_text,
                    scenario,
                }),
                Err(es) => {
                    for e in es {
                        err(
                            format!("variants[{i}] → {}", e.key),
                            vline,
                            format!("the variant is not a valid scenario: {}", e.message),
                        );
                    }
                }
            }
        }
        let mut claims = Vec::new();
        for (i, c) in raw.claims.iter().enumerate() {
            let cline = line_of(&c.claim);
            let forms = [
                !c.increasing.is_empty(),
                !c.decreasing.is_empty(),
                !c.larger.is_empty() || !c.smaller.is_empty(),
                !c.similar.is_empty(),
            ];
            let within = c.within.unwrap_or(DEFAULT_WITHIN);
            if c.within.is_some() && !forms[3] {
                err(
                    format!("claims[{i}].within"),
                    cline,
                    "`within` goes with `similar` only".into(),
                );
            } else if !(within.is_finite() && within > 0.0) {
                err(
                    format!("claims[{i}].within"),
                    cline,
                    format!("within = {within}: give a positive fraction of the largest value"),
                );
            }
            let comparison = match forms {
                [true, false, false, false] => Comparison::Increasing(c.increasing.clone()),
                [false, true, false, false] => Comparison::Decreasing(c.decreasing.clone()),
                [false, false, true, false] if !c.larger.is_empty() && !c.smaller.is_empty() => {
                    Comparison::Larger(c.larger.clone(), c.smaller.clone())
                }
                [false, false, false, true] => Comparison::Similar(c.similar.clone(), within),
                _ => {
                    err(
                        format!("claims[{i}]"),
                        cline,
                        "give exactly one comparison: `increasing`, `decreasing`, `similar`, or both `larger` and `smaller`".into(),
                    );
                    continue;
                }
            };
            if let Comparison::Increasing(v)
            | Comparison::Decreasing(v)
            | Comparison::Similar(v, _) = &comparison
            {
                if v.len() < 2 {
                    err(
                        format!("claims[{i}]"),
                        cline,
                        "a trend needs at least two variants".into(),
                    );
                }
            }
            for name in comparison.variants() {
                if !raw.variants.iter().any(|v| &v.name == name) {
                    err(
                        format!("claims[{i}]"),
                        cline,
                        format!(
                            "no variant is named `{name}` (variants: {})",
                            raw.variants
                                .iter()
                                .map(|v| v.name.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    );
                }
            }
            claims.push(Claim {
                claim: c.claim.clone(),
                source: c.source.clone(),
                metric: c.metric.clone(),
                comparison,
            });
        }
        if !errors.is_empty() {
            return Err(errors);
        }
        Ok(Study {
            name: h.name.clone(),
            description: h.description.clone(),
            file: file.into(),
            base,
            metrics: h.metrics.clone(),
            charts: h.charts.clone(),
            maps: h.maps.clone(),
            claims,
            cases,
            smoke,
        })
    }
}

/// A metric of a summary: the number at a dotted path (array elements by index or by their
/// `name`); booleans count 0/1.
pub fn metric(summary: &serde_json::Value, path: &str) -> Option<f64> {
    let mut here = summary;
    for part in path.split('.') {
        here = match here {
            serde_json::Value::Object(m) => m.get(part)?,
            serde_json::Value::Array(a) => match part.parse::<usize>() {
                Ok(i) => a.get(i)?,
                Err(_) => a
                    .iter()
                    .find(|x| x.get("name").and_then(|n| n.as_str()) == Some(part))?,
            },
            _ => return None,
        };
    }
    match here {
        serde_json::Value::Number(n) => n.as_f64(),
        serde_json::Value::Bool(b) => Some(f64::from(u8::from(*b))),
        _ => None,
    }
}

/// What became of one case.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseResult {
    pub name: String,
    pub slug: String,
    /// `completed`, `stopped` (with the summary's reason) or `failed` (no summary).
    pub status: String,
    pub reason: Option<String>,
    pub wall_time_s: f64,
    pub summary: Option<serde_json::Value>,
}

/// A claim's verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Agrees,
    Disagrees,
    /// A variant left no value of the metric, or its run did not complete.
    Undetermined,
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Verdict::Agrees => "agrees",
            Verdict::Disagrees => "disagrees",
            Verdict::Undetermined => "undetermined",
        })
    }
}

/// The verdict of `claim` on the results, with the values it compared (in the claim's
/// order; `None` where a variant left no value). Only completed runs count: a run that
/// stopped early holds the values of an earlier time, so a claim on it is undetermined
/// (its values are still shown).
pub fn judge(claim: &Claim, results: &[CaseResult]) -> (Verdict, Vec<(String, Option<f64>)>) {
    let case = |name: &String| results.iter().find(|r| &r.name == name);
    let value = |name: &String| {
        case(name)
            .and_then(|r| r.summary.as_ref())
            .and_then(|s| metric(s, &claim.metric))
    };
    let values: Vec<(String, Option<f64>)> = claim
        .comparison
        .variants()
        .into_iter()
        .map(|n| (n.clone(), value(n)))
        .collect();
    let completed = claim
        .comparison
        .variants()
        .into_iter()
        .all(|n| case(n).is_some_and(|r| r.status == "completed"));
    let Some(xs) = values.iter().map(|v| v.1).collect::<Option<Vec<f64>>>() else {
        return (Verdict::Undetermined, values);
    };
    if !completed {
        return (Verdict::Undetermined, values);
    }
    let agrees = match &claim.comparison {
        Comparison::Increasing(_) => xs.windows(2).all(|w| w[1] > w[0]),
        Comparison::Decreasing(_) => xs.windows(2).all(|w| w[1] < w[0]),
        Comparison::Larger(a, _) => {
            let (hi, lo) = xs.split_at(a.len());
            let min_hi = hi.iter().copied().fold(f64::INFINITY, f64::min);
            let max_lo = lo.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            min_hi > max_lo
        }
        Comparison::Similar(_, within) => {
            let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
            let scale = xs.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            hi - lo <= within * scale
        }
    };
    let verdict = if agrees {
        Verdict::Agrees
    } else {
        Verdict::Disagrees
    };
    (verdict, values)
}

/// A number for a table: 4 significant figures, plain or scientific.
fn fmt_value(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.fract() == 0.0 && v.abs() < 1e7 {
        format!("{v:.0}")
    } else if (1e-3..1e6).contains(&v.abs()) {
        let digits = (3 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
        format!("{v:.digits$}")
    } else {
        format!("{v:.3e}")
    }
}

/// How the cases of a study's report came to be, for the line that times them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Timing {
    /// Run by this invocation, in this wall time, s.
    Ran(f64),
    /// `--resume`: this invocation's wall time, s, and how many cases it continued from
    /// their checkpoints (the cases' own wall times count every part of their runs).
    Resumed { wall_s: f64, continued: usize },
    /// Rebuilt from the case folders, nothing run.
    Rebuilt,
}

/// The study's report in markdown: the cases with their status and metrics, the claims
/// with their verdicts, the charts and maps side by side (file names in the study folder).
pub fn report_markdown(
    study: &Study,
    results: &[CaseResult],
    images: &[String],
    timing: Timing,
) -> String {
    use std::fmt::Write;
    let mut md = String::new();
    let _ = writeln!(md, "# {}\n", study.name);
    if let Some(d) = &study.description {
        let _ = writeln!(md, "{d}\n");
    }
    let sum: f64 = results.iter().map(|r| r.wall_time_s).sum();
    let timing = match timing {
        Timing::Ran(w) => format!("{w:.1} s of wall time ({sum:.1} s summed over the cases)"),
        Timing::Resumed { wall_s, continued } => format!(
            "{sum:.1} s summed over the cases from their starts (the resumption that wrote \
             this report took {wall_s:.1} s of wall time and continued {continued} case(s) \
             from their checkpoints)"
        ),
        Timing::Rebuilt => {
            format!("{sum:.1} s summed over the cases (report rebuilt from their folders)")
        }
    };
    let _ = writeln!(
        md,
        "Study file `{}`, base scenario `{}`{}. {} cases in {timing}.\n",
        study.file,
        study.base.display(),
        if study.smoke { ", smoke size" } else { "" },
        results.len(),
    );
    let _ = writeln!(md, "## Cases\n");
    let mut header = "| case | status | wall s |".to_string();
    let mut rule = "|---|---|---:|".to_string();
    for m in &study.metrics {
        let _ = write!(header, " {m} |");
        rule.push_str("---:|");
    }
    let _ = writeln!(md, "{header}\n{rule}");
    for r in results {
        let mut row = format!(
            "| {} | {} | {:.1} |",
            r.name,
            match &r.reason {
                Some(why) => format!("{} ({})", r.status, why.replace('|', "/")),
                None => r.status.clone(),
            },
            r.wall_time_s
        );
        for m in &study.metrics {
            let v = r.summary.as_ref().and_then(|s| metric(s, m));
            let _ = write!(row, " {} |", v.map(fmt_value).unwrap_or_else(|| "—".into()));
        }
        let _ = writeln!(md, "{row}");
    }
    if !study.claims.is_empty() {
        let _ = writeln!(md, "\n## The dissertation's claims\n");
        let _ = writeln!(md, "| claim | source | metric | values | verdict |");
        let _ = writeln!(md, "|---|---|---|---|---|");
        for c in &study.claims {
            let (verdict, values) = judge(c, results);
            let shown: Vec<String> = values
                .iter()
                .map(|(n, v)| {
                    format!(
                        "{n}: {}",
                        v.map(fmt_value).unwrap_or_else(|| "no value".into())
                    )
                })
                .collect();
            let how = match &c.comparison {
                Comparison::Increasing(_) => "rises along".to_string(),
                Comparison::Decreasing(_) => "falls along".to_string(),
                Comparison::Larger(..) => "larger first".to_string(),
                Comparison::Similar(_, w) => format!("within {w} of each other"),
            };
            let _ = writeln!(
                md,
                "| {} | {} | {} ({how}) | {} | **{verdict}** |",
                c.claim,
                c.source.as_deref().unwrap_or(""),
                c.metric,
                shown.join("; ")
            );
        }
    }
    if !images.is_empty() {
        let _ = writeln!(md, "\n## Charts and maps\n");
        for img in images {
            let _ = writeln!(md, "![{img}]({img})\n");
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = include_str!("../../../scenarios/smoke.toml");

    /// Chart axes carry the metric's words and unit; a case that stopped says when.
    #[test]
    fn charts_name_units_and_stopped_cases() {
        assert_eq!(
            metric_axis_label("total_fracture_length_m"),
            "total fracture length, m (total_fracture_length_m)"
        );
        assert_eq!(
            metric_axis_label("treatment.C1.effective_area_m2"),
            "treatment C1 effective area, m² (treatment.C1.effective_area_m2)"
        );
        assert_eq!(
            metric_axis_label("near_wellbore_tortuosity"),
            "near wellbore tortuosity (near_wellbore_tortuosity)"
        );
        let mut case = CaseResult {
            name: "sequential, 9 clusters".into(),
            slug: "sequential-9-clusters".into(),
            status: "stopped".into(),
            reason: Some("the time step fell below its smallest".into()),
            wall_time_s: 1.0,
            summary: Some(serde_json::json!({ "time_s": 79.773752 })),
        };
        assert_eq!(
            chart_label(&case),
            "sequential, 9 clusters (stopped at 79.8 s)"
        );
        case.status = "completed".into();
        assert_eq!(chart_label(&case), "sequential, 9 clusters");
        case.status = "failed".into();
        case.summary = None;
        assert_eq!(chart_label(&case), "sequential, 9 clusters (failed)");
    }

    fn study(body: &str) -> Result<Study, Vec<ScenarioError>> {
        // A folder per call (the tests run in parallel and each writes its base), removed
        // on return: the base is read while parsing.
        let dir = crate::scratch("fracnet-study-");
        std::fs::write(dir.path().join("base.toml"), BASE).unwrap();
        let text = format!(
            "[study]\nname = \"t\"\nbase = \"base.toml\"\nmetrics = [\"total_fracture_length_m\"]\n{body}"
        );
        Study::from_str(&text, "t.toml", dir.path(), false)
    }

    #[test]
    fn overrides_reach_tables_arrays_and_new_leaves() {
        let s = study(
            r#"
[[variants]]
name = "stiffer, wider"
set = { "rock.youngs_modulus" = "30 GPa", "wells.0.clusters.0.at" = [21.0, 20.0], "fluid.viscosity" = 0.2 }
[[variants]]
name = "base"
"#,
        )
        .unwrap();
        assert_eq!(s.cases.len(), 2);
        let a = &s.cases[0].scenario;
        assert_eq!(a.name, "stiffer, wider");
        assert_eq!(a.clusters[0].at, [21.0, 20.0]);
        assert!((a.viscosity - 0.2).abs() < 1e-15);
        assert_eq!(s.cases[0].slug, "stiffer-wider");
        let b = &s.cases[1].scenario;
        assert!((b.viscosity - 0.1).abs() < 1e-15, "the base is untouched");
    }

    #[test]
    fn bad_variants_are_refused_before_any_case_runs() {
        let cases = [
            (r#"set = { "stress.syyy" = 1.0 }"#, "syyy"),
            (r#"set = { "wells.3.name" = "W4" }"#, "no index 3"),
            (r#"set = { "nosuch.key" = 1.0 }"#, "has no `nosuch`"),
            (r#"set = { "rock.poisson_ratio" = 0.7 }"#, "poisson_ratio"),
        ];
        for (set, expect) in cases {
            let e = study(&format!("[[variants]]\nname = \"v\"\n{set}\n")).unwrap_err();
            let text = e
                .iter()
                .map(|e| e.to_string())
                .collect::<Vec<_>>()
                .join("\n");
            assert!(text.contains(expect), "{set}: {text}");
            assert!(e.iter().all(|e| e.line.is_some()), "{text}");
        }
        let e = study("[[variants]]\nname = \"v\"\n[[claims]]\nclaim = \"c\"\nmetric = \"steps\"\nincreasing = [\"v\", \"w\"]\n")
            .unwrap_err();
        assert!(e[0].message.contains("no variant is named `w`"), "{:?}", e);
        let e = study("metricz = 1\n").unwrap_err();
        assert!(e[0].to_string().contains("metricz"), "{:?}", e);
    }

    #[test]
    fn metrics_by_path_index_and_name_and_claim_verdicts() {
        let summary = |l: f64, c2: f64| {
            serde_json::json!({
                "total_fracture_length_m": l,
                "clusters": [{"name": "C1", "fracture_length_m": 1.0}, {"name": "C2", "fracture_length_m": c2}],
                "natural_fractures": {"crossed": 1},
            })
        };
        let s = summary(3.0, 2.5);
        assert_eq!(metric(&s, "clusters.C2.fracture_length_m"), Some(2.5));
        assert_eq!(metric(&s, "clusters.0.fracture_length_m"), Some(1.0));
        assert_eq!(metric(&s, "natural_fractures.crossed"), Some(1.0));
        assert_eq!(metric(&s, "clusters.C9.fracture_length_m"), None);
        let result = |name: &str, v: Option<serde_json::Value>| CaseResult {
            name: name.into(),
            slug: slug(name),
            status: "completed".into(),
            reason: None,
            wall_time_s: 1.0,
            summary: v,
        };
        let results = vec![
            result("a", Some(summary(1.0, 0.0))),
            result("b", Some(summary(2.0, 0.0))),
            result("c", Some(summary(2.0, 0.0))),
            result("d", None),
            CaseResult {
                status: "stopped".into(),
                ..result("e", Some(summary(9.0, 0.0)))
            },
        ];
        let claim = |comparison| Claim {
            claim: "x".into(),
            source: None,
            metric: "total_fracture_length_m".into(),
            comparison,
        };
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let cases = [
            (Comparison::Increasing(names(&["a", "b"])), Verdict::Agrees),
            (
                Comparison::Increasing(names(&["a", "b", "c"])),
                Verdict::Disagrees,
            ),
            (Comparison::Decreasing(names(&["b", "a"])), Verdict::Agrees),
            (
                Comparison::Larger(names(&["b", "c"]), names(&["a"])),
                Verdict::Agrees,
            ),
            (
                Comparison::Larger(names(&["a"]), names(&["b"])),
                Verdict::Disagrees,
            ),
            (
                Comparison::Increasing(names(&["a", "d"])),
                Verdict::Undetermined,
            ),
            (
                Comparison::Increasing(names(&["a", "e"])),
                Verdict::Undetermined,
            ),
            (
                Comparison::Similar(names(&["b", "c"]), 0.01),
                Verdict::Agrees,
            ),
            (
                Comparison::Similar(names(&["a", "b"]), 0.2),
                Verdict::Disagrees,
            ),
        ];
        for (c, expect) in cases {
            assert_eq!(judge(&claim(c.clone()), &results).0, expect, "{c:?}");
        }
    }
}
