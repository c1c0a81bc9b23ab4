//! Verification tier: every case of `fracnet verify` against its analytical reference
//! (see `fracnet::verify` for each tolerance and its reason). Run in release:
//! `cargo test --release --test verification`.

use fracnet::verify::{run_case, Check};

fn check_case(name: &str) {
    let checks: Vec<Check> =
        run_case(name).unwrap_or_else(|e| panic!("case {name} could not run: {e}"));
    assert!(!checks.is_empty(), "case {name} produced no checks");
    for c in &checks {
        println!(
            "{:<18} {:<80} ref {:>12.5e} got {:>12.5e} err {:>10.3e} tol {:>8.1e} {}",
            c.case,
            c.quantity,
            c.reference,
            c.computed,
            c.relative_error,
            c.tolerance,
            if c.pass { "pass" } else { "FAIL" }
        );
    }
    let failed: Vec<&Check> = checks.iter().filter(|c| !c.pass).collect();
    assert!(
        failed.is_empty(),
        "{name}: {} checks failed: {failed:#?}",
        failed.len()
    );
}

#[test]
fn patch() {
    check_case("patch");
}

#[test]
fn sneddon() {
    check_case("sneddon");
}

#[test]
fn tensile_strength() {
    check_case("tensile_strength");
}

#[test]
fn shear_slip() {
    check_case("shear_slip");
}

#[test]
fn force_fd() {
    check_case("force_fd");
}
