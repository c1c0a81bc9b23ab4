//! The user guide's scenario examples and key reference are checked against the parser:
//! every scenario in `docs/` parses, and the reference's complete scenario uses every key
//! its tables document (so a key that is documented but not accepted, or misspelt, fails).

use fracnet::scenario::Scenario;
use std::collections::BTreeSet;
use std::path::Path;

fn doc(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../docs")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The fenced ```toml blocks of a markdown text, with the heading they follow.
fn toml_blocks(md: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut heading = String::new();
    let mut block: Option<String> = None;
    for line in md.lines() {
        match &mut block {
            Some(b) if line.trim_start().starts_with("```") => {
                out.push((heading.clone(), std::mem::take(b)));
                block = None;
            }
            Some(b) => {
                b.push_str(line);
                b.push('\n');
            }
            None if line.trim_start().starts_with("```toml") => block = Some(String::new()),
            None if line.starts_with('#') => heading = line.trim_start_matches('#').trim().into(),
            None => {}
        }
    }
    out
}

/// Every key name (the last segment of its path) in a TOML document, tables and arrays of
/// tables included.
fn toml_keys(v: &toml::Value, out: &mut BTreeSet<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                out.insert(k.clone());
                toml_keys(x, out);
            }
        }
        toml::Value::Array(a) => a.iter().for_each(|x| toml_keys(x, out)),
        _ => {}
    }
}

/// The keys a markdown reference documents: the first cell of each table row, when it is
/// a `code` span (a dotted path counts by its last segment).
fn documented_keys(md: &str) -> BTreeSet<String> {
    md.lines()
        .filter_map(|l| l.trim().strip_prefix("| `"))
        .filter_map(|rest| rest.split('`').next())
        .map(|k| k.rsplit('.').next().unwrap_or(k).to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('['))
        .collect()
}

#[test]
fn every_scenario_in_the_docs_parses() {
    let mut parsed = 0;
    for name in ["guide.md", "scenario-reference.md"] {
        for (heading, block) in toml_blocks(&doc(name)) {
            if !block.contains("[simulation]") {
                continue;
            }
            if let Err(errors) = Scenario::from_str(&block, &format!("docs/{name}: {heading}")) {
                let msgs: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
                panic!(
                    "docs/{name}, block under \"{heading}\":\n{}",
                    msgs.join("\n")
                );
            }
            parsed += 1;
        }
    }
    assert!(parsed >= 2, "only {parsed} scenarios found in docs/");
}

#[test]
fn the_reference_scenario_uses_every_documented_key() {
    let md = doc("scenario-reference.md");
    let (_, block) = toml_blocks(&md)
        .into_iter()
        .find(|(h, _)| h == "Every key at once")
        .expect("docs/scenario-reference.md has a toml block under \"Every key at once\"");
    let value: toml::Value = toml::from_str(&block).expect("the block is TOML");
    let mut used = BTreeSet::new();
    toml_keys(&value, &mut used);
    let documented = documented_keys(&md);
    assert!(
        documented.len() >= 40,
        "only {} keys found in the reference's tables",
        documented.len()
    );
    let missing: Vec<&String> = documented.difference(&used).collect();
    assert!(
        missing.is_empty(),
        "documented but not in the complete scenario: {missing:?}"
    );
    let undocumented: Vec<&String> = used.difference(&documented).collect();
    assert!(
        undocumented.is_empty(),
        "in the complete scenario but not documented: {undocumented:?}"
    );
}
