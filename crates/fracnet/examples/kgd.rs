//! Runs a KGD verification case and prints it against its reference:
//! `cargo run --release -p fracnet --example kgd -- [element_size_m] [end_time_s]` (the
//! viscosity-dominated case against the M-vertex), or
//! `... --example kgd -- leakoff [element_size_m] [end_time_s] [C_L] [viscosity_Pa_s]`
//! (against the leak-off-dominated length Q0 √t / (π C')), or
//! `... --example kgd -- toughness [element_size_m] [end_time_s] [K_Ic_Pa_m05] [T0_Pa]`
//! (cohesive law, against the K-vertex). A further argument `sparse` runs the case with
//! the sparse tangent and its bordered pressure correction (`solver.tangent`), and
//! `monolithic` with the monolithic Newton (`solver.coupled_newton`), on the condensed
//! tangent or, with `sparse` too, on the sparse one.
use fracnet::verify::hydraulic::{
    kgd_leakoff_case, kgd_toughness_case, kgd_viscosity_case, run_kgd,
};

fn main() {
    let raw: Vec<String> = std::env::args().skip(1).collect();
    let leakoff = raw.first().is_some_and(|a| a == "leakoff");
    let toughness = raw.first().is_some_and(|a| a == "toughness");
    let args: Vec<f64> = raw.iter().filter_map(|a| a.parse().ok()).collect();
    let h = args.first().copied().unwrap_or(0.5);
    let mut case = if toughness {
        kgd_toughness_case(
            h,
            args.get(2).copied().unwrap_or(3e6),
            args.get(3).copied().unwrap_or(1.5e6),
        )
    } else if leakoff {
        kgd_leakoff_case(
            h,
            args.get(2).copied().unwrap_or(1.1e-4),
            args.get(3).copied().unwrap_or(0.01),
        )
    } else {
        kgd_viscosity_case(h)
    };
    if let Some(&t) = args.get(1) {
        case.end_time = t;
    }
    if raw.iter().any(|a| a == "sparse") {
        case.tangent = fracnet::mechanics::TangentStrategy::Sparse;
    }
    if raw.iter().any(|a| a == "monolithic") {
        case.coupled_newton = fracnet::coupling::CoupledNewton::Monolithic;
    }
    let kgd = case.reference();
    if case.toughness.is_some() {
        // Longer runs: the path reaches past the K-vertex tip at the end, and the domain
        // stays ten times the fracture.
        let l_end = kgd.toughness_vertex(case.end_time).0;
        if 1.1 * l_end > case.path_half_length {
            case.path_half_length = 1.25 * l_end;
            case.domain = case.domain.max(10.0 * case.path_half_length);
        }
    }
    let reference = |t: f64| {
        if let Some(cl) = case.carter {
            let l = fracnet::reference::leakoff_dominated_half_length(case.rate, cl, t);
            (l, f64::NAN, f64::NAN)
        } else if case.toughness.is_some() {
            kgd.toughness_vertex(t)
        } else {
            kgd.viscosity_vertex(t)
        }
    };
    println!(
        "dimensionless toughness 𝒦 = {:.2}",
        kgd.dimensionless_toughness()
    );
    let start = std::time::Instant::now();
    println!("time_s  half_length_m (ref)  traction_free_m  equivalent_m  inlet_width_mm (ref)  inlet_p_MPa (ref)  balance  efficiency  elements  wall_s");
    let run = run_kgd(&case, |s| {
        let (l, w, p) = reference(s.time_s);
        println!(
            "{:7.3} {:7.3} ({:7.3})  {:7.3}  {:7.3}  {:7.4} ({:7.4})  {:7.4} ({:7.4})  {:.1e}  {:.3}  {}  {:.1}",
            s.time_s,
            s.half_length_m,
            l,
            s.broken_half_length_m,
            s.equivalent_half_length_m,
            s.inlet_width_m * 1e3,
            w * 1e3,
            s.inlet_net_pressure_pa * 1e-6,
            p * 1e-6,
            s.balance,
            1.0 - s.leaked_m2 / s.injected_m2,
            s.elements,
            start.elapsed().as_secs_f64()
        );
    })
    .expect("KGD run");
    for [x, p, w] in &run.profile {
        println!(
            "profile x {x:8.3} m  net p {:9.4} MPa  w {:8.4} mm",
            p * 1e-6,
            w * 1e3
        );
    }
    println!(
        "triangles {}, steps {}, coupled iterations {}, mechanics iterations {}, cuts {}",
        run.triangles, run.steps, run.coupled_iterations, run.mechanics_iterations, run.cuts
    );
}
