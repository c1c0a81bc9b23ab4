//! Runs the viscosity-dominated KGD verification case and prints it against the M-vertex:
//! `cargo run --release -p fracnet --example kgd -- [element_size_m] [end_time_s]`.
use fracnet::verify::hydraulic::{kgd_viscosity_case, run_kgd};

fn main() {
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let mut case = kgd_viscosity_case(args.first().copied().unwrap_or(0.5));
    if let Some(&t) = args.get(1) {
        case.end_time = t;
    }
    let kgd = case.reference();
    let start = std::time::Instant::now();
    println!("time_s  half_length_m (M-vertex)  inlet_width_mm (M)  inlet_p_MPa (M)  balance  elements  wall_s");
    let run = run_kgd(&case, |s| {
        let (l, w, p) = kgd.viscosity_vertex(s.time_s);
        println!(
            "{:7.3} {:7.3} ({:7.3})  {:7.4} ({:7.4})  {:7.4} ({:7.4})  {:.1e}  {}  {:.1}",
            s.time_s,
            s.half_length_m,
            l,
            s.inlet_width_m * 1e3,
            w * 1e3,
            s.inlet_net_pressure_pa * 1e-6,
            p * 1e-6,
            s.balance,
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
