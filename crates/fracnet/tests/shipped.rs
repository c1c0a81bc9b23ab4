//! Every scenario and study shipped in `scenarios/` is valid: a scenario a user copies or
//! a study they rerun must not be refused because the parser moved on.

use fracnet::scenario::Scenario;
use fracnet::study::Study;
use std::path::{Path, PathBuf};

fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    out.sort();
    out
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

#[test]
fn every_shipped_scenario_is_valid() {
    let files = toml_files(&root());
    assert!(files.len() >= 10, "{} scenarios", files.len());
    for f in files {
        if let Err(e) = Scenario::from_file(&f) {
            panic!("{}: {e:?}", f.display());
        }
    }
}

#[test]
fn every_shipped_study_is_valid_at_both_sizes() {
    let files = toml_files(&root().join("studies"));
    assert!(files.len() >= 8, "{} studies", files.len());
    for f in files {
        for smoke in [false, true] {
            if let Err(e) = Study::from_file(&f, smoke) {
                panic!("{} (smoke {smoke}): {e:?}", f.display());
            }
        }
    }
}
