//! Hostile input: valid scenarios mutated at random (a line dropped or repeated, a value
//! retyped or made extreme or non-finite, garbage bytes, huge sizes, deep nesting) must be
//! refused with an error or give a model that runs; never a panic. Those that pass
//! validation with a mesh of at most `RUN_TRIANGLES` are built and stepped a few times.

use fracnet::driver::ScenarioRun;
use fracnet::scenario::Scenario;
use proptest::prelude::*;

const SMOKE: &str = include_str!("../../../scenarios/smoke.toml");
const NF: &str = include_str!("../../../scenarios/nf_interaction.toml");

/// Valid scenarios that are small enough to build and step here are.
const RUN_TRIANGLES: f64 = 20_000.0;

/// Values put in place of a key's own.
const VALUES: &[&str] = &[
    "\"abc\"",
    "true",
    "[1, 2]",
    "{ a = 1 }",
    "1e308",
    "-1e308",
    "0",
    "-0.0",
    "nan",
    "inf",
    "-inf",
    "1e-320",
    "99999999999999999999",
    "\"1e9 m\"",
    "\"5 parsecs\"",
    "\"-3 MPa\"",
    "\"nan MPa\"",
    "\"\"",
    "1e12",
    "1e-9",
];

#[derive(Debug, Clone)]
enum Mutation {
    Drop(usize),
    Repeat(usize),
    Retype(usize, usize),
    Garbage(usize, Vec<u8>),
    Nest(usize, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Drop),
        any::<usize>().prop_map(Mutation::Repeat),
        (any::<usize>(), 0..VALUES.len()).prop_map(|(l, v)| Mutation::Retype(l, v)),
        (
            any::<usize>(),
            proptest::collection::vec(any::<u8>(), 1..40)
        )
            .prop_map(|(at, b)| Mutation::Garbage(at, b)),
        (any::<usize>(), 1usize..3000).prop_map(|(l, d)| Mutation::Nest(l, d)),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let n = lines.len();
    match m {
        Mutation::Drop(l) => {
            lines.remove(l % n);
        }
        Mutation::Repeat(l) => {
            let line = lines[l % n].clone();
            lines.insert(l % n, line);
        }
        Mutation::Retype(l, v) | Mutation::Nest(l, v) => {
            // The value of the l-th `key = value` line.
            let keyed: Vec<usize> = (0..n).filter(|&i| lines[i].contains(" = ")).collect();
            let i = keyed[l % keyed.len()];
            let key = lines[i].split(" = ").next().unwrap_or("").to_string();
            let value = match m {
                Mutation::Retype(..) => VALUES[*v].to_string(),
                _ => format!("{}1{}", "[".repeat(*v), "]".repeat(*v)),
            };
            lines[i] = format!("{key} = {value}");
        }
        Mutation::Garbage(at, bytes) => {
            let joined = lines.join("\n");
            let cut = joined
                .char_indices()
                .map(|(i, _)| i)
                .nth(at % joined.chars().count())
                .unwrap_or(0);
            return format!(
                "{}{}{}",
                &joined[..cut],
                String::from_utf8_lossy(bytes),
                &joined[cut..]
            );
        }
    }
    lines.join("\n")
}

/// Parses `text`; a scenario it accepts is built and stepped when small enough.
fn survive(text: &str) {
    let Ok(s) = Scenario::from_str(text, "mutated.toml") else {
        return;
    };
    let triangles = s.mesh_spec().estimated_triangles();
    if triangles.is_nan() || triangles > RUN_TRIANGLES {
        return;
    }
    let Ok(mut r) = ScenarioRun::new(&s) else {
        return;
    };
    for _ in 0..3 {
        if r.finished() || r.step().is_err() {
            break;
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn mutated_smoke_scenarios_are_refused_or_run(m in mutation()) {
        survive(&apply(SMOKE, &m));
    }

    #[test]
    fn twice_mutated_natural_fracture_scenarios_are_refused_or_run(a in mutation(), b in mutation()) {
        let coarse = NF.replace("element_size = 1.0", "element_size = 4.0");
        survive(&apply(&apply(&coarse, &a), &b));
    }
}

/// Every value of `VALUES` in every keyed line of the smoke case, one at a time: the
/// exhaustive version of `Retype` (the errors must name the key's file and line).
#[test]
fn every_value_in_every_key_is_refused_or_runs() {
    let keyed = SMOKE.lines().filter(|l| l.contains(" = ")).count();
    for l in 0..keyed {
        for v in 0..VALUES.len() {
            let text = apply(SMOKE, &Mutation::Retype(l, v));
            if let Err(errors) = Scenario::from_str(&text, "mutated.toml") {
                for e in &errors {
                    assert!(e.to_string().starts_with("mutated.toml:"), "{e}");
                }
            } else {
                survive(&text);
            }
        }
    }
}
