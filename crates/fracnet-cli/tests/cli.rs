//! The `fracnet` command line end to end: verify's JSON, bad scenarios refused with
//! file, line and key and exit status 2, and `run` writing its summary.

use std::path::Path;
use std::process::Command;

fn fracnet() -> Command {
    Command::new(env!("CARGO_BIN_EXE_fracnet"))
}

/// `fracnet run --quiet --out DIR SCENARIO`.
fn run_quiet(dir: &Path, scenario: &Path) -> std::process::Output {
    fracnet()
        .args(["run", "--quiet", "--out"])
        .arg(dir)
        .arg(scenario)
        .output()
        .unwrap()
}

/// A command that must have succeeded (its stderr shown when it did not).
fn assert_ok(out: &std::process::Output) {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `fracnet run` that must succeed.
fn run_ok(dir: &Path, scenario: &Path) {
    assert_ok(&run_quiet(dir, scenario));
}

/// A test's scratch folder, removed with everything in it when the test ends (passed or
/// failed); it derefs to its path.
struct Scratch(tempfile::TempDir);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        self.0.path()
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.path().as_os_str()
    }
}

fn scratch(name: &str) -> Scratch {
    Scratch(
        tempfile::Builder::new()
            .prefix(&format!("fracnet-cli-{name}-"))
            .tempdir()
            .unwrap(),
    )
}

const DEFAULT: &str = include_str!("../../../scenarios/default.toml");

#[test]
fn verify_writes_json_with_the_contract_fields() {
    let dir = scratch("verify");
    let json = dir.join("v.json");
    let out = fracnet()
        .args(["verify", "--case", "force_fd", "--json"])
        .arg(&json)
        .output()
        .unwrap();
    assert_ok(&out);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let list = v.as_array().unwrap();
    assert!(!list.is_empty());
    for item in list {
        let mut keys: Vec<&str> = item
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        keys.sort();
        assert_eq!(
            keys,
            [
                "case",
                "computed",
                "pass",
                "quantity",
                "reference",
                "relative_error",
                "tolerance"
            ]
        );
    }
    let bad = fracnet()
        .args(["verify", "--case", "nonsense"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

/// Applies `from → to` to the default scenario and checks `fracnet check` refuses it with
/// exit status 2 and a message naming `key` (and `line` when given) and containing `what`.
fn refused(tag: &str, from: &str, to: &str, key: &str, what: &str) {
    assert!(
        DEFAULT.contains(from),
        "{tag}: the default scenario has no '{from}'"
    );
    let text = DEFAULT.replacen(from, to, 1);
    let dir = scratch("bad");
    let path = dir.join(format!("{tag}.toml"));
    std::fs::write(&path, &text).unwrap();
    let out = fracnet().arg("check").arg(&path).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{tag}: expected exit 2, stderr: {err}"
    );
    assert!(!err.contains("panicked"), "{tag}: panicked: {err}");
    let file = path.display().to_string();
    let line = err
        .lines()
        .find(|l| l.contains(key))
        .unwrap_or_else(|| panic!("{tag}: no line names '{key}':\n{err}"));
    assert!(
        line.contains(&file),
        "{tag}: message does not name the file: {line}"
    );
    assert!(line.contains(what), "{tag}: message lacks '{what}': {line}");
    // file:LINE: must be a real line number.
    let after = &line[line.find(&file).unwrap() + file.len() + 1..];
    let num: String = after.chars().take_while(|c| c.is_ascii_digit()).collect();
    assert!(!num.is_empty(), "{tag}: no line number in: {line}");
    let n: usize = num.parse().unwrap();
    assert!(
        n >= 1 && n <= text.lines().count(),
        "{tag}: line {n} out of the file"
    );
}

#[test]
fn bad_scenarios_are_refused_with_file_line_key() {
    refused(
        "unknown_key",
        "poisson_ratio = 0.2",
        "poisson_ratio = 0.2\npoison_ratio = 0.3",
        "poison_ratio",
        "unknown field",
    );
    refused(
        "missing_key",
        "viscosity = \"3 cP\"\n",
        "",
        "viscosity",
        "missing field",
    );
    refused(
        "unknown_reference",
        "vtk = true",
        "vtk = true\ncompare = [\"pkn\", \"sneddon\"]",
        "output.compare",
        "unknown reference solution 'sneddon'",
    );
    refused(
        "wrong_type",
        "seed = 42",
        "seed = \"forty-two\"",
        "seed",
        "invalid type",
    );
    refused(
        "unknown_unit",
        "\"50.33 GPa\"",
        "\"50.33 GPascal\"",
        "rock.youngs_modulus",
        "unknown unit",
    );
    refused(
        "wrong_dimension",
        "\"3 cP\"",
        "\"3 MPa\"",
        "fluid.viscosity",
        "measures a pressure",
    );
    refused(
        "poisson_high",
        "poisson_ratio = 0.2",
        "poisson_ratio = 0.5",
        "rock.poisson_ratio",
        "(−1, 0.5)",
    );
    refused(
        "poisson_low",
        "poisson_ratio = 0.2",
        "poisson_ratio = -1.5",
        "rock.poisson_ratio",
        "(−1, 0.5)",
    );
    refused(
        "negative_modulus",
        "\"50.33 GPa\"",
        "\"-50.33 GPa\"",
        "rock.youngs_modulus",
        "must be > 0",
    );
    refused(
        "negative_strength",
        "tensile_strength = \"4 MPa\"",
        "tensile_strength = \"-4 MPa\"",
        "rock.tensile_strength",
        "must be ≥ 0",
    );
    refused(
        "negative_cohesion",
        "cohesion = \"0.273 MPa\"",
        "cohesion = -1.0",
        "rock.cohesion",
        "must be ≥ 0",
    );
    refused(
        "cluster_outside",
        "at = [44.0, 40.0]",
        "at = [144.0, 40.0]",
        "wells[0].clusters[0].at",
        "outside the domain",
    );
    refused(
        "cluster_off_well",
        "at = [44.0, 40.0]",
        "at = [44.0, 41.0]",
        "wells[0].clusters[0].at",
        "off the path",
    );
    refused(
        "unknown_cluster",
        "clusters = [\"C1\", \"C2\", \"C3\"]",
        "clusters = [\"C1\", \"C9\"]",
        "schedule[0].clusters",
        "unknown cluster 'C9'",
    );
    refused(
        "nan_value",
        "width = 100.0",
        "width = nan",
        "domain.width",
        "not a finite number",
    );
    refused(
        "inf_value",
        "height = 80.0",
        "height = inf",
        "domain.height",
        "not a finite number",
    );
    refused(
        "zero_element",
        "element_size = 1.0",
        "element_size = 0.0",
        "domain.element_size",
        "must be > 0",
    );
    refused(
        "huge_element",
        "element_size = 1.0",
        "element_size = 60.0",
        "domain.element_size",
        "larger than half",
    );
    refused(
        "bad_solver",
        "mechanics = \"implicit\"",
        "mechanics = \"magic\"",
        "magic",
        "unknown variant",
    );
    refused(
        "duration_and_volume",
        "duration = \"60 s\"",
        "duration = \"60 s\"\nvolume = \"14 m3\"",
        "schedule[0].duration",
        "exactly one of duration or volume",
    );
    refused(
        "bad_map",
        "\"stress_yy\"]",
        "\"stress_zz\"]",
        "output.maps",
        "unknown map 'stress_zz'",
    );
    // Generated natural-fracture sets (`[[dfn_sets]]`).
    let set = |body: &str| format!("[[dfn_sets]]\n{body}\n\n[[wells]]");
    let good_length = "length = { min = 8.0, max = 36.0, exponent = 2.0 }";
    refused(
        "dfn_inverted_length",
        "[[wells]]",
        &set(
            "count = 10\nstrike = [40.0, 60.0]\nlength = { min = 36.0, max = 8.0, exponent = 2.0 }",
        ),
        "dfn_sets[0].length.max",
        "empty or inverted",
    );
    refused(
        "dfn_pareto_exponent",
        "[[wells]]",
        &set("count = 10\nstrike = [40.0, 60.0]\nlength = { min = 8.0, max = 36.0, exponent = 1.0, form = \"pareto\" }"),
        "dfn_sets[0].length.exponent",
        "exponent > 1",
    );
    refused(
        "dfn_strike",
        "[[wells]]",
        &set(&format!(
            "count = 10\nstrike = [40.0, 260.0]\n{good_length}"
        )),
        "dfn_sets[0].strike",
        "[-180, 180]",
    );
    refused(
        "dfn_count_and_density",
        "[[wells]]",
        &set(&format!(
            "count = 10\ndensity = 0.06\nstrike = [40.0, 60.0]\n{good_length}"
        )),
        "dfn_sets[0].count",
        "not both",
    );
    refused(
        "dfn_too_dense",
        "[[wells]]",
        &set(&format!(
            "density = 3.0\nstrike = [40.0, 40.0]\n{good_length}"
        )),
        "dfn_sets[0]",
        "too dense for the mesh",
    );
    refused(
        "porosity",
        "porosity = 0.05",
        "porosity = 1.5",
        "rock.porosity",
        "[0, 1)",
    );
    refused(
        "friction",
        "friction_angle = 20.44",
        "friction_angle = 95.0",
        "rock.friction_angle",
        "[0, 90)",
    );
    refused(
        "relaxation",
        "mechanics = \"implicit\"",
        "mechanics = \"implicit\"\npicard_relaxation = 0.9",
        "solver.picard_relaxation",
        "(0, 0.5]",
    );
    refused("syntax", "[fluid]", "[fluid", "(syntax)", "");
    refused(
        "duplicate_cluster",
        "{ name = \"C2\", at = [50.0, 40.0] }",
        "{ name = \"C1\", at = [50.0, 40.0] }",
        "wells[0].clusters[1].name",
        "used twice",
    );
}

/// `fracnet run` on the smoke scenario: exit 0, and the contract's files with a volume
/// balance within 1e-6 and the pumped volume equal to rate × duration.
#[test]
fn run_writes_the_contract_files_of_a_coupled_case() {
    let dir = scratch("run");
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/smoke.toml");
    run_ok(&dir, &scenario);
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(Path::new(&dir).join("summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(s["fracnet_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(s["status"], "completed");
    // 0.01 m³/s for 0.5 s.
    let injected = s["injected_volume_m3"].as_f64().unwrap();
    assert!((injected - 0.005).abs() <= 1e-12, "injected {injected}");
    assert!(s["mass_balance_error"].as_f64().unwrap() <= 1e-6);
    let stored = s["stored_volume_m3"].as_f64().unwrap();
    let leaked = s["leaked_volume_m3"].as_f64().unwrap();
    assert!(((stored + leaked) - injected).abs() <= 1e-6 * injected);
    assert!(s["counters"]["time_steps"].as_u64().unwrap() > 0);
    assert_eq!(s["clusters"][0]["name"], "C1");
    // A study may name every metric of the summary: each key it lists is written.
    for key in fracnet::study::SUMMARY_KEYS {
        assert!(s.get(key).is_some(), "summary.json has no {key}");
    }
    let ts = std::fs::read_to_string(Path::new(&dir).join("timeseries.csv")).unwrap();
    let header = ts.lines().next().unwrap();
    for col in [
        "time_s",
        "injected_m3",
        "stored_m3",
        "leaked_m3",
        "wellbore_pressure_pa",
        "net_pressure_pa",
        "half_length_m",
        "wellbore_width_m",
        "broken_interfaces",
    ] {
        assert!(
            header.split(',').any(|c| c == col),
            "timeseries.csv lacks {col}"
        );
    }
    assert_eq!(
        ts.lines().count() - 1,
        s["counters"]["time_steps"].as_u64().unwrap() as usize
    );
    let profile = std::fs::read_to_string(Path::new(&dir).join("profile.csv")).unwrap();
    assert!(profile.starts_with("cluster,s_m,x_m,y_m,pressure_pa,width_m"));
    assert!(profile.lines().count() > 3);
    assert!(Path::new(&dir).join("vtk/fracnet.pvd").exists());
    for chart in [
        "half_length",
        "wellbore_width",
        "net_pressure",
        "wellbore_pressure",
        "nolte_smith",
        "profile_pressure",
        "profile_width",
    ] {
        let png = std::fs::read(Path::new(&dir).join(format!("plots/{chart}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{chart}.png is not a PNG");
    }
    for map in [
        "pressure",
        "width",
        "failure_mode",
        "stress_xx",
        "stress_yy",
    ] {
        let png = std::fs::read(Path::new(&dir).join(format!("maps/{map}.png"))).unwrap();
        assert_eq!(&png[1..4], b"PNG", "{map}.png is not a PNG");
    }
    // `fracnet plot` redraws the charts and maps from what the run left.
    std::fs::remove_dir_all(dir.join("plots")).unwrap();
    let map = dir.join("maps/width.png");
    std::fs::remove_file(&map).unwrap();
    let out = fracnet().arg("plot").arg(&dir).output().unwrap();
    assert_ok(&out);
    assert_eq!(&std::fs::read(&map).unwrap()[1..4], b"PNG");
    assert!(dir.join("plots/net_pressure.png").exists());
    let missing = fracnet()
        .arg("plot")
        .arg(dir.join("nowhere"))
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(2));
}

/// Two clusters pumped together share one wellbore pressure: profile.csv gives that
/// pressure at S = 0 of both (the smoke case with its cluster split in two, 6 m apart).
#[test]
fn clusters_pumped_together_report_one_wellbore_pressure() {
    let dir = scratch("two_clusters");
    let smoke = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/smoke.toml"),
    )
    .unwrap();
    let two = smoke
        .replace(
            r#"clusters = [{ name = "C1", at = [20.0, 20.0] }]"#,
            r#"clusters = [{ name = "C1", at = [17.0, 20.0] }, { name = "C2", at = [23.0, 20.0] }]"#,
        )
        .replace(r#"clusters = ["C1"]"#, r#"clusters = ["C1", "C2"]"#);
    assert_ne!(two, smoke);
    let scenario = dir.join("two.toml");
    std::fs::write(&scenario, two).unwrap();
    run_ok(&dir, &scenario);
    let profile = std::fs::read_to_string(dir.join("profile.csv")).unwrap();
    let at_clusters: Vec<(String, f64)> = profile
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|c| c[1].parse::<f64>().unwrap() == 0.0)
        .map(|c| (c[0].to_string(), c[4].parse::<f64>().unwrap()))
        .collect();
    assert_eq!(at_clusters.len(), 2, "{at_clusters:?}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let p_w = s["final_wellbore_pressure_pa"].as_f64().unwrap();
    for (c, p) in &at_clusters {
        assert!(
            (p - p_w).abs() <= 1e-9 * p_w,
            "{c}: {p} Pa at S = 0, wellbore {p_w} Pa"
        );
    }
}

/// A fracture that reaches the edge of the model stops the run there with the reason,
/// exit status 1, and every output up to then (the smoke case in an 8 m square pumped
/// for 10 s: its fracture reaches the edge at 7.5 s).
#[test]
fn a_fracture_reaching_the_domain_boundary_stops_the_run_with_its_outputs() {
    let dir = scratch("boundary");
    let smoke = include_str!("../../../scenarios/smoke.toml")
        .replace("width = 40.0", "width = 8.0")
        .replace("height = 40.0", "height = 8.0")
        .replace("element_size = 2.0", "element_size = 0.5")
        .replace(
            "refine = [{ center = [20, 20], radius = 10, element_size = 0.5 }]\n",
            "",
        )
        .replace("[[0.0, 20.0], [40.0, 20.0]]", "[[0.0, 4.0], [8.0, 4.0]]")
        .replace("at = [20.0, 20.0]", "at = [4.0, 4.0]")
        .replace("duration = \"0.5 s\"", "duration = \"10 s\"");
    let file = dir.join("boundary.toml");
    std::fs::write(&file, smoke).unwrap();
    let out = run_quiet(&dir, &file);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("reached the domain boundary"), "{stderr}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "stopped");
    assert!(s["stop_reason"]
        .as_str()
        .unwrap()
        .contains("reached the domain boundary"));
    let t = s["time_s"].as_f64().unwrap();
    assert!(t > 0.5 && t < 10.0, "stopped at {t} s");
    assert!(dir.join("maps/failure_mode.png").exists());
    assert!(dir.join("timeseries.csv").exists());
}

/// Ctrl-C (SIGINT) stops a run after its current step: exit status 130, every output
/// written, the summary `stopped` with the reason and the time reached (the built-in
/// default, 60 s of pumping in about 20 s of wall time, interrupted once its first
/// checkpoint, at 5 s of pumping, is written: a fixed wait of 1 s after the start
/// interrupted it before its first step on a machine loaded by two other runs).
#[test]
fn an_interrupted_run_keeps_its_outputs_and_says_why() {
    let dir = scratch("interrupted");
    let child = fracnet()
        .args(["run", "--quiet", "--out"])
        .arg(&dir)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The handler is set before scenario.toml is written, the checkpoint after a step.
    let started = std::time::Instant::now();
    while !fracnet::checkpoint::path_in(&dir).exists() {
        assert!(
            started.elapsed().as_secs() < 300,
            "the run never checkpointed"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["status"], "stopped");
    assert!(
        s["stop_reason"].as_str().unwrap().contains("interrupted"),
        "{}",
        s["stop_reason"]
    );
    let t = s["time_s"].as_f64().unwrap();
    assert!(t > 0.0 && t < 60.0, "stopped at {t} s");
    let ts = std::fs::read_to_string(dir.join("timeseries.csv")).unwrap();
    assert_eq!(
        ts.lines().count() - 1,
        s["counters"]["time_steps"].as_u64().unwrap() as usize
    );
    for f in ["profile.csv", "plots/net_pressure.png", "maps/pressure.png"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
}

/// `fracnet dfn` writes the network alone: the CSV with a row per fracture and the
/// contract's columns, the VTK, the map, the length histogram and dfn.json with the counts
/// (the section 5.4 scenario: 200 fractures, strikes 40–60°, lengths 8–36 m).
#[test]
fn dfn_writes_the_network_alone() {
    let dir = scratch("dfn");
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/regional_nf.toml");
    let out = fracnet()
        .args(["dfn", "--out"])
        .arg(&dir)
        .arg(&scenario)
        .output()
        .unwrap();
    assert_ok(&out);
    let csv = std::fs::read_to_string(dir.join("natural_fractures.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "x1_m,y1_m,x2_m,y2_m,length_m,strike_deg,set,drawn_length_m"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 200);
    for r in &rows {
        assert!(
            (40.0 - 1e-9..=60.0 + 1e-9).contains(&r[5]),
            "strike {}",
            r[5]
        );
        assert!((8.0..=36.0).contains(&r[7]), "drawn length {}", r[7]);
        assert!(r[4] <= r[7] + 1e-9, "inserted longer than drawn");
        assert!([r[0], r[2]].iter().all(|x| (0.0..=200.0).contains(x)));
        assert!([r[1], r[3]].iter().all(|y| (0.0..=300.0).contains(y)));
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("dfn.json")).unwrap()).unwrap();
    assert_eq!(summary["generated_fractures"], 200);
    assert_eq!(summary["sets"][0]["fractures"], 200);
    for f in [
        "natural_fractures.vtu",
        "natural_fractures.png",
        "lengths.png",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
}

/// `fracnet study`: two variants of the smoke case (viscosity 0.1 and 1 Pa·s) run in
/// parallel, each into its folder; the report carries the metrics and the claim's verdict
/// computed from the two summaries (whatever it is, it must match them); a study whose
/// variant overrides a key that does not exist is refused with exit status 2 and runs
/// nothing.
#[test]
fn study_runs_variants_and_judges_claims_from_their_summaries() {
    let dir = scratch("study");
    let smoke = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/smoke.toml");
    std::fs::copy(&smoke, dir.join("base.toml")).unwrap();
    let study = r#"
[study]
name = "viscosity"
base = "base.toml"
metrics = ["total_fracture_length_m", "clusters.C1.max_width_m"]
charts = ["clusters.C1.max_width_m"]
maps = ["width"]

[[variants]]
name = "thin"

[[variants]]
name = "thick"
set = { "fluid.viscosity" = "1 Pa s" }

[[claims]]
claim = "thicker fluid, wider fracture"
metric = "clusters.C1.max_width_m"
increasing = ["thin", "thick"]
"#;
    std::fs::write(dir.join("study.toml"), study).unwrap();
    let out = fracnet()
        .args(["study", "--jobs", "2", "--out"])
        .arg(dir.join("out"))
        .arg(dir.join("study.toml"))
        .output()
        .unwrap();
    assert_ok(&out);
    let width = |case: &str| {
        let s: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("out").join(case).join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(s["status"], "completed");
        s["clusters"][0]["max_width_m"].as_f64().unwrap()
    };
    let (thin, thick) = (width("thin"), width("thick"));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/study.json")).unwrap())
            .unwrap();
    let expect = if thick > thin { "agrees" } else { "disagrees" };
    assert_eq!(report["claims"][0]["verdict"], expect);
    assert_eq!(
        report["cases"][1]["metrics"]["clusters.C1.max_width_m"],
        thick
    );
    let md = std::fs::read_to_string(dir.join("out/study.md")).unwrap();
    assert!(md.contains("| thick | completed |") && md.contains(&format!("**{expect}**")));
    for f in ["maps_width.png", "chart_clusters-c1-max-width-m.png"] {
        assert!(dir.join("out").join(f).exists(), "{f} missing");
    }
    std::fs::write(
        dir.join("bad.toml"),
        study.replace("fluid.viscosity", "fluid.viscosty"),
    )
    .unwrap();
    let out = fracnet()
        .args(["study", "--out"])
        .arg(dir.join("bad"))
        .arg(dir.join("bad.toml"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("viscosty") && err.contains("bad.toml:"),
        "{err}"
    );
    assert!(!dir.join("bad").exists(), "nothing may run");
}

/// The smoke case pumped for 3 s on a finer mesh: about 5 s of wall time, 28 steps, a
/// checkpoint every 0.25 s (its output interval).
fn long_smoke() -> String {
    let smoke = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/smoke.toml"),
    )
    .unwrap();
    let text = smoke
        .replace("duration = \"0.5 s\"", "duration = \"3 s\"")
        .replace(
            "radius = 10, element_size = 0.5",
            "radius = 10, element_size = 0.25",
        );
    assert!(text.contains("\"3 s\"") && text.contains("element_size = 0.25"));
    text
}

/// Kills `child` (SIGKILL) as soon as run folder `run` holds a checkpoint; fails if the
/// process ends before.
fn kill_at_checkpoint(mut child: std::process::Child, run: &Path) {
    let ckpt = run.join("checkpoint/state.cbor");
    while !ckpt.exists() {
        assert!(
            child.try_wait().unwrap().is_none(),
            "{} ended before its first checkpoint",
            run.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
}

/// The time series of run folders `a` and `b` are the same, row for row (none missing,
/// none twice), to 1e-12 relative: a resumed run repeats the operations of the run it
/// continues, so only the last digits of the text may differ.
fn assert_same_rows(a: &Path, b: &Path) {
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-300);
    let rows = |d: &Path| -> Vec<Vec<f64>> {
        std::fs::read_to_string(d.join("timeseries.csv"))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect()
    };
    let (a, b) = (rows(a), rows(b));
    assert!(a.len() > 10);
    assert_eq!(a.len(), b.len(), "rows missing or repeated");
    for (ra, rb) in a.iter().zip(&b) {
        assert!(
            ra.iter().zip(rb).all(|(x, y)| close(*x, *y)),
            "{ra:?}\n{rb:?}"
        );
    }
}

/// `fracnet study --resume`: a study killed (SIGKILL) while its second case runs, after
/// that case's first checkpoint, goes on. The completed case is kept (its summary the same
/// to the byte), the killed one continues from its checkpoint to the time series of an
/// uninterrupted run of its scenario, and the report gives both completed. Once the study
/// file gives a case another scenario than its folder holds, `--resume` is refused with
/// exit status 2 and runs nothing.
#[test]
fn a_killed_study_resumes_its_unfinished_case_and_keeps_the_finished_one() {
    let dir = scratch("study-resume");
    let text = long_smoke();
    std::fs::write(dir.join("base.toml"), &text).unwrap();
    let study = r#"
[study]
name = "resume"
base = "base.toml"
metrics = ["total_fracture_length_m"]

[[variants]]
name = "short"
set = { "schedule.0.duration" = "0.5 s" }

[[variants]]
name = "long"
"#;
    std::fs::write(dir.join("study.toml"), study).unwrap();
    let out = dir.join("out");
    let study_cmd = |extra: &[&str]| {
        let mut c = fracnet();
        c.args(["study", "--jobs", "1"])
            .args(extra)
            .arg("--out")
            .arg(&out)
            .arg(dir.join("study.toml"));
        c
    };
    let child = study_cmd(&[])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    kill_at_checkpoint(child, &out.join("long"));
    let summary = |case: &str| std::fs::read(out.join(case).join("summary.json")).unwrap();
    let short = summary("short");
    let status = |bytes: &[u8]| {
        serde_json::from_slice::<serde_json::Value>(bytes).unwrap()["status"].clone()
    };
    assert_eq!(status(&short), "completed");
    assert_ne!(status(&summary("long")), "completed", "killed too late");
    let done = study_cmd(&["--resume"]).output().unwrap();
    assert_ok(&done);
    let err = String::from_utf8_lossy(&done.stderr);
    assert!(
        err.contains("1 kept as they are, 1 continued from their checkpoints")
            && err.contains("long: continued from its checkpoint at"),
        "{err}"
    );
    assert_eq!(summary("short"), short, "the finished case was touched");
    assert_eq!(status(&summary("long")), "completed");
    let whole = dir.join("whole");
    std::fs::write(dir.join("long.toml"), &text).unwrap();
    assert_ok(&run_quiet(&whole, &dir.join("long.toml")));
    assert_same_rows(&whole, &out.join("long"));
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert!(
        md.contains("| short | completed |") && md.contains("| long | completed |"),
        "{md}"
    );
    // The study file edited: the short case's folder no longer holds its scenario.
    std::fs::write(dir.join("study.toml"), study.replace("0.5 s", "0.75 s")).unwrap();
    let refused = study_cmd(&["--resume"]).output().unwrap();
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{err}");
    assert!(
        err.contains("case \"short\"") && err.contains("no case was run"),
        "{err}"
    );
    assert_eq!(summary("short"), short, "nothing may run");
}

/// Checkpoint and resume: a run killed with SIGKILL after its first checkpoint, then
/// `fracnet resume`d, ends with the same time series (every row once) and the same summary
/// as the run that was never interrupted, to 1e-12 relative (wall and stage times aside:
/// they measure this machine), and its stage times add up both invocations. A run folder
/// whose scenario.toml was edited afterwards is refused (exit status 2).
#[test]
fn a_killed_run_resumes_to_the_uninterrupted_result() {
    let dir = scratch("resume");
    let text = long_smoke();
    let scenario = dir.join("long.toml");
    std::fs::write(&scenario, &text).unwrap();
    let whole = dir.join("whole");
    let cut = dir.join("cut");
    let args = |out: &Path| {
        let mut c = fracnet();
        c.args(["run", "--quiet", "--checkpoint-every", "2.5 s", "--out"])
            .arg(out)
            .arg(&scenario);
        c
    };
    assert_ok(&args(&whole).output().unwrap());
    kill_at_checkpoint(args(&cut).spawn().unwrap(), &cut);
    let status = std::fs::read_to_string(cut.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .map(|s| s["status"].clone());
    assert_ne!(
        status,
        Some(serde_json::json!("completed")),
        "killed too late"
    );
    let out = fracnet()
        .args(["resume", "--quiet"])
        .arg(&cut)
        .output()
        .unwrap();
    assert_ok(&out);
    assert_same_rows(&whole, &cut);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-300);
    let summary = |d: &Path| -> serde_json::Value {
        let mut s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.join("summary.json")).unwrap())
                .unwrap();
        s.as_object_mut().unwrap().remove("wall_time_s");
        s["counters"]
            .as_object_mut()
            .unwrap()
            .remove("stage_seconds");
        s
    };
    fn same(
        a: &serde_json::Value,
        b: &serde_json::Value,
        close: &dyn Fn(f64, f64) -> bool,
    ) -> bool {
        match (a, b) {
            (serde_json::Value::Number(x), serde_json::Value::Number(y)) => {
                close(x.as_f64().unwrap(), y.as_f64().unwrap())
            }
            (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                x.len() == y.len()
                    && x.iter()
                        .all(|(k, v)| y.get(k).is_some_and(|w| same(v, w, close)))
            }
            (serde_json::Value::Array(x), serde_json::Value::Array(y)) => {
                x.len() == y.len() && x.iter().zip(y).all(|(v, w)| same(v, w, close))
            }
            _ => a == b,
        }
    }
    // The resumed run's stage seconds add up both invocations, as its wall time does:
    // setup and time steps within the wall time, the solver stages within the steps.
    // Killed at 2.5 s of 3 s, the second invocation's steps alone are shorter than the
    // solver stages of both (which the checkpoint carries): with only its own time
    // steps counted, as before, the second assertion failed.
    let raw: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cut.join("summary.json")).unwrap()).unwrap();
    let stage = |k: &str| raw["counters"]["stage_seconds"][k].as_f64().unwrap();
    let solver: f64 = ["mechanics", "compliance", "flow", "failure"]
        .iter()
        .map(|k| stage(k))
        .sum();
    assert!(
        stage("setup") + stage("time_steps") <= raw["wall_time_s"].as_f64().unwrap(),
        "{raw:#}"
    );
    assert!(solver <= stage("time_steps"), "{raw:#}");
    let (sa, sb) = (summary(&whole), summary(&cut));
    assert_eq!(sa["status"], "completed");
    assert!(same(&sa, &sb, &close), "{sa:#}\n{sb:#}");
    // Another scenario in the folder: refused.
    std::fs::write(
        cut.join("scenario.toml"),
        text.replace("seed = 7", "seed = 8"),
    )
    .unwrap();
    let out = fracnet().args(["resume"]).arg(&cut).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("another scenario"), "{err}");
}

/// `fracnet bench --scaling` on a small grid writes a JSON row per (mesh, broken springs,
/// solver) with the fields the issue names, the two tangents' iterations and peak memory
/// measured; an unknown solver is refused with exit status 2 before any row runs.
#[test]
fn the_scaling_bench_writes_its_rows() {
    let dir = scratch("scaling");
    let json = dir.join("rows.json");
    let out = fracnet()
        .args([
            "bench",
            "--scaling",
            "--triangles",
            "2000",
            "--broken",
            "100",
            "200",
        ])
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert_ok(&out);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("slope of s/iter against broken springs"),
        "{stdout}"
    );
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(rows.len(), 4, "{rows:?}");
    for row in &rows {
        for key in [
            "triangles",
            "broken_springs",
            "solver",
            "seconds_per_iteration",
            "peak_memory_bytes",
        ] {
            assert!(row.get(key).is_some(), "{key} missing in {row}");
        }
        assert!(row["seconds_per_iteration"].as_f64().unwrap() > 0.0);
        assert!(row["peak_memory_bytes"].as_u64().unwrap() > 0);
        let broken = row["broken_springs"].as_u64().unwrap();
        assert!((80..=280).contains(&broken), "{row}");
    }
    let solvers: Vec<&str> = rows.iter().map(|r| r["solver"].as_str().unwrap()).collect();
    assert_eq!(solvers, ["condensed", "condensed", "sparse", "sparse"]);

    let bad = fracnet()
        .args(["bench", "--scaling", "--solvers", "dense"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown solver"));
}
