//! The CSV tables of a run: timeseries.csv (a row per time step) and profile.csv (pressure
//! and opening along each cluster's main fracture), columns as SCENARIO.md lists them.

use crate::driver::Record;

/// timeseries.csv: the contract's columns, then the solver's counters, then per cluster
/// `<name>_half_length_m`, `<name>_max_width_m`, `<name>_volume_m3`.
pub fn timeseries_csv(records: &[Record], clusters: &[String]) -> csv::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = [
        "time_s",
        "injected_m3",
        "stored_m3",
        "leaked_m3",
        "wellbore_pressure_pa",
        "net_pressure_pa",
        "half_length_m",
        "wellbore_width_m",
        "broken_interfaces",
        "dt_s",
        "rate_m3_s",
        "coupling_iterations",
        "mechanics_iterations",
        "cuts",
        "mass_balance_error",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for c in clusters {
        for q in ["half_length_m", "max_width_m", "volume_m3"] {
            header.push(format!("{c}_{q}"));
        }
    }
    w.write_record(&header)?;
    for r in records {
        let mut row: Vec<String> = vec![
            format!("{}", r.time_s),
            format!("{:e}", r.injected_m3),
            format!("{:e}", r.stored_m3),
            format!("{:e}", r.leaked_m3),
            format!("{}", r.wellbore_pressure_pa),
            format!("{}", r.net_pressure_pa),
            format!("{}", r.half_length_m),
            format!("{:e}", r.wellbore_width_m),
            format!("{}", r.broken_interfaces),
            format!("{:e}", r.dt_s),
            format!("{}", r.rate_m3_s),
            format!("{}", r.coupling_iterations),
            format!("{}", r.mechanics_iterations),
            format!("{}", r.cuts),
            format!("{:e}", r.mass_balance_error),
        ];
        for c in &r.clusters {
            row.push(format!("{}", c.half_length_m));
            row.push(format!("{:e}", c.max_width_m));
            row.push(format!("{:e}", c.volume_m3));
        }
        w.write_record(&row)?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

/// profile.csv: `cluster, s_m, x_m, y_m, pressure_pa, width_m`.
pub fn profile_csv(rows: &[(String, f64, f64, f64, f64, f64)]) -> csv::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(["cluster", "s_m", "x_m", "y_m", "pressure_pa", "width_m"])?;
    for (c, s, x, y, p, wd) in rows {
        w.write_record([
            c.clone(),
            format!("{s}"),
            format!("{x}"),
            format!("{y}"),
            format!("{p}"),
            format!("{wd:e}"),
        ])?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}
