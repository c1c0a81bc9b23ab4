//! Layered sections: the initial equilibrium of layers with their own stiffness and
//! stress, and height containment by a stress contrast against the equilibrium height of
//! a crack across a pay layer (Simonson, Abou-Sayed and Clifton, 1978).
//!
//! The scenario is `scenarios/containment.toml`: a vertical section with an 8 m pay at
//! 2 MPa minimum horizontal stress between barriers at 6 MPa (a 4 MPa contrast), thin
//! fluid pumped slowly into a fracture started in the pay. For a crack of height h centred
//! on a pay of thickness H under a uniform pressure p, with no toughness, the stress
//! intensity at both tips vanishes when
//!
//!   p − σ_pay = Δσ (1 − (2/π) asin(H / h)),
//!
//! so the crack grows into the barriers only as its net pressure rises, and without bound
//! as the net pressure approaches the contrast Δσ.
//!
//! Why the stresses are low: the strength criterion's apparent toughness grows with the
//! closure stress wherever the tip runs ahead of the fluid (docs/results.md, "What the strength
//! criterion implies"). At 30 MPa of closure over 20 MPa of pore pressure and 0.4 m
//! elements, the same section with no contrast needed 0.84 MPa of net pressure at a 13 m
//! height (K ≈ 3.8 MPa m^0.5), a fifth of a 4 MPa contrast, and its net pressure at 19 m
//! stood 0.6 MPa above the zero-toughness relation; at the 6 MPa used here the
//! relation holds within a few per cent of the contrast.

use super::{Check, VerifyError};
use crate::driver::ScenarioRun;
use crate::mechanics::{external_forces, residual, Loads, MechState, Solver, SolverKind};
use crate::scenario::Scenario;

/// The containment scenario (also `scenarios/containment.toml`).
pub const CONTAINMENT: &str = include_str!("../../../../scenarios/containment.toml");

/// Net pressure over the pay's stress at which a crack of height `h` across a pay of
/// thickness `pay` is in equilibrium with no toughness, for a barrier contrast `contrast`
/// (Pa); `None` while the crack is inside the pay.
pub fn contained_net_pressure(h: f64, pay: f64, contrast: f64) -> Option<f64> {
    (h > pay).then(|| contrast * (1.0 - std::f64::consts::FRAC_2_PI * (pay / h).asin()))
}

fn scenario(text: &str) -> Result<Scenario, VerifyError> {
    Scenario::from_str(text, "containment.toml").map_err(|e| {
        VerifyError::Scenario(
            e.iter()
                .map(|x| format!("{}: {}", x.key, x.message))
                .collect::<Vec<_>>()
                .join("; "),
        )
    })
}

/// The `layered_equilibrium` checks: a section whose pay is half as stiff as its barriers
/// and carries its own horizontal stress starts in equilibrium (the residual of the
/// initial state, relative to the applied load, at most 1e-12: round-off) and a solve with
/// no load moves no node by more than 1e-12 m.
pub fn layered_equilibrium() -> Result<Vec<Check>, VerifyError> {
    let text = CONTAINMENT.replace(
        "sxx = \"2 MPa\"",
        "sxx = \"2 MPa\"\nyoungs_modulus = \"10 GPa\"\npoisson_ratio = 0.3",
    );
    let s = scenario(&text)?;
    let run = ScenarioRun::new(&s)?;
    let model = &run.sim.model;
    // Intact: the state before the clusters' flaws are cut.
    let mut state = MechState::initial(model);
    let f = external_forces(model, &Loads::default());
    let mut r = vec![0.0; f.len()];
    let norm = residual(model, &state, &state.u.clone(), &f, &mut r);
    let load = f.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut out = vec![Check::at_most(
        "layered_equilibrium",
        "initial residual / load".into(),
        1e-12,
        norm / load,
    )];
    Solver::new(SolverKind::Implicit).solve(model, &mut state, &Loads::default())?;
    let moved = state.u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    out.push(Check::at_most(
        "layered_equilibrium",
        "largest displacement with no load, m".into(),
        1e-12,
        moved,
    ));
    Ok(out)
}

/// The section of `layered_equilibrium` with stresses rising with depth: the vertical one
/// by the rock's weight (with the body force), the horizontal one by 0.7 of it.
pub fn gravity_section() -> String {
    let weight = 2600.0 * crate::scenario::GRAVITY;
    CONTAINMENT
        .replace(
            "sxx = \"2 MPa\"",
            "sxx = \"2 MPa\"\nyoungs_modulus = \"10 GPa\"\npoisson_ratio = 0.3",
        )
        .replace(
            "pore_pressure = \"1 MPa\"",
            &format!(
                "pore_pressure = \"1 MPa\"\nsyy_gradient = {weight}\nsxx_gradient = {}\ndatum = 30.0",
                0.7 * weight
            ),
        )
}

/// The `gravity` checks: in a layered section under its own weight (ρ g = 25.5 kPa/m,
/// a soft pay) the applied loads balance (the sum of the nodal loads, boundary tractions
/// and weight, at most 1e-10 of the weight: round-off); after the initial solve every
/// element's σxx and σyy is within 1 % of the stress change across one element (ρ g h)
/// of the far field at its centroid (the CST stress is constant per element while the
/// field varies linearly, so the solve redistributes a small fraction of ρ g h: 0.15 %
/// measured), and no node moves more than 1e-6 m.
pub fn gravity() -> Result<Vec<Check>, VerifyError> {
    let s = scenario(&gravity_section())?;
    let run = ScenarioRun::new(&s)?;
    let model = &run.sim.model;
    let f = external_forces(model, &Loads::default());
    let weight = s.density * crate::scenario::GRAVITY * s.width * s.height;
    let sum = [0, 1].map(|i| f.iter().skip(i).step_by(2).sum::<f64>());
    let mut out = vec![Check::at_most(
        "gravity",
        "|Σ nodal loads| / weight".into(),
        1e-10,
        sum[0].hypot(sum[1]) / weight,
    )];
    let mut worst = 0.0f64;
    let mut h_max = 0.0f64;
    for t in 0..model.mesh.triangles.len() {
        let tri = model.mesh.triangles[t].map(|v| model.mesh.vertices[v as usize]);
        let yc = (tri[0][1] + tri[1][1] + tri[2][1]) / 3.0;
        let h = (0..3)
            .map(|i| {
                let (a, b) = (tri[i], tri[(i + 1) % 3]);
                (a[0] - b[0]).hypot(a[1] - b[1])
            })
            .fold(0.0f64, f64::max);
        let sigma = model.element_stress(&run.sim.state.u, t);
        let exact = model.initial_stress_at(model.tri_material[t] as usize, yc);
        let scale = s.syy_gradient * h;
        worst = worst.max(((sigma.xx - exact.xx).abs().max((sigma.yy - exact.yy).abs())) / scale);
        h_max = h_max.max(h);
    }
    out.push(Check::at_most(
        "gravity",
        format!("largest |σ − σ_far| / (ρ g h), h up to {h_max:.2} m"),
        0.01,
        worst,
    ));
    let moved = run.sim.state.u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    out.push(Check::at_most(
        "gravity",
        "largest displacement of the initial solve, m".into(),
        1e-6,
        moved,
    ));
    Ok(out)
}

/// The `containment` checks: over the heights 1.25 H to 2.5 H the net pressure follows the
/// zero-toughness equilibrium within 10 % of the contrast (the apparent toughness at this
/// confinement adds about 4 %, one 0.4 m element of height 1–2 %); the crack ends taller
/// than 2.5 H (it grows into the barriers) while its net pressure never exceeds the
/// contrast by more than 5 %; the volume balance stays within 1e-6 at every step.
pub fn containment() -> Result<Vec<Check>, VerifyError> {
    let s = scenario(CONTAINMENT)?;
    let pay_layer = &s.layers[0];
    let pay = pay_layer.between[1] - pay_layer.between[0];
    let contrast = s.sxx - pay_layer.sxx;
    let mut run = ScenarioRun::new(&s)?;
    let mut worst: (f64, f64, f64) = (0.0, 0.0, 0.0);
    let mut compared = 0;
    let mut max_net = f64::NEG_INFINITY;
    let mut balance = 0.0f64;
    let mut height = 0.0;
    while !run.finished() {
        run.step()?;
        balance = balance.max(run.sim.balance_error());
        let net = run.wellbore_pressure() - pay_layer.sxx;
        max_net = max_net.max(net);
        height = run.network_extent().map_or(0.0, |(lo, hi)| hi[1] - lo[1]);
        if (1.25 * pay..=2.5 * pay).contains(&height) {
            let expected = contained_net_pressure(height, pay, contrast).expect("h > H");
            compared += 1;
            if (net - expected).abs() >= (worst.1 - worst.2).abs() {
                worst = (height, net, expected);
            }
        }
    }
    let (h, net, expected) = worst;
    Ok(vec![
        Check::relative(
            "containment",
            format!("net pressure at h = {h:.2} m ({compared} steps compared), Pa"),
            expected,
            net,
            contrast,
            0.10,
        ),
        Check::at_most(
            "containment",
            "H / final height (grows into the barriers: ≤ 1 / 2.5)".into(),
            0.4,
            pay / height,
        ),
        Check::at_most(
            "containment",
            "largest net pressure / contrast".into(),
            1.05,
            max_net / contrast,
        ),
        Check::at_most(
            "mass_balance",
            "containment: largest volume balance error".into(),
            1e-6,
            balance,
        ),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equilibrium_height_grows_without_bound_at_the_contrast() {
        let dp = 4e6;
        assert_eq!(contained_net_pressure(8.0, 8.0, dp), None);
        // h = √2 H at half the contrast: asin(1/√2) = π/4.
        let half = contained_net_pressure(8.0 * 2f64.sqrt(), 8.0, dp).unwrap();
        assert!((half - 0.5 * dp).abs() < 1e-6 * dp, "{half}");
        let tall = contained_net_pressure(8000.0, 8.0, dp).unwrap();
        assert!(tall < dp && tall > 0.999 * dp, "{tall}");
    }
}
