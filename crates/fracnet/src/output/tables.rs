//! The CSV tables of a run: timeseries.csv (a row per time step) and profile.csv (pressure
//! and opening along each cluster's main fracture), columns as docs/outputs.md lists them.

use crate::driver::Record;

/// The columns of timeseries.csv before the per-cluster ones, in order.
const COLUMNS: [&str; 15] = [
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
];

/// The bedding-plane activity columns of timeseries.csv (with bedding planes).
const BEDDING_COLUMNS: [&str; 3] = ["new_matrix_breaks", "new_bedding_breaks", "meets_bedding"];

/// The volumes, pressures, half-length and width of each row of a timeseries.csv (what the
/// history charts draw; the other columns are not read back).
pub fn read_timeseries(text: &str) -> Result<Vec<Record>, String> {
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let header = rd.headers().map_err(|e| e.to_string())?.clone();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("no column {name}"))
    };
    let cols: Vec<usize> = COLUMNS[..8]
        .iter()
        .map(|c| col(c))
        .collect::<Result<_, _>>()?;
    // Per-well pressures (written with more than one well), in the wells' order.
    let wells: Vec<usize> = header
        .iter()
        .enumerate()
        .filter(|(_, h)| h.ends_with("_pressure_pa") && !COLUMNS.contains(h))
        .map(|(c, _)| c)
        .collect();
    let bedding: Option<Vec<usize>> = BEDDING_COLUMNS.iter().map(|c| col(c).ok()).collect();
    let mut out = Vec::new();
    for (i, row) in rd.records().enumerate() {
        let row = row.map_err(|e| format!("row {}: {e}", i + 2))?;
        let v: Vec<f64> = cols
            .iter()
            .chain(&wells)
            .map(|&c| {
                row.get(c)
                    .and_then(|x| x.parse::<f64>().ok())
                    .ok_or_else(|| format!("row {}: column {} is not a number", i + 2, &header[c]))
            })
            .collect::<Result<_, _>>()?;
        let count = |c: usize| {
            row.get(c)
                .and_then(|x| x.parse::<usize>().ok())
                .unwrap_or(0)
        };
        let (new_matrix_breaks, new_bedding_breaks, meets_bedding) = match &bedding {
            Some(b) => (count(b[0]), count(b[1]), count(b[2]) > 0),
            None => (0, 0, false),
        };
        out.push(Record {
            new_matrix_breaks,
            new_bedding_breaks,
            meets_bedding,
            time_s: v[0],
            injected_m3: v[1],
            stored_m3: v[2],
            leaked_m3: v[3],
            wellbore_pressure_pa: v[4],
            net_pressure_pa: v[5],
            half_length_m: v[6],
            wellbore_width_m: v[7],
            well_pressures_pa: v[8..].to_vec(),
            ..Record::default()
        });
    }
    Ok(out)
}

/// timeseries.csv: the contract's columns, then the solver's counters, then per cluster
/// `<name>_half_length_m`, `<name>_max_width_m`, `<name>_volume_m3`, then, with more than
/// one well, per well `<name>_pressure_pa`, then, with `bedding` (the scenario has bedding
/// planes), `new_matrix_breaks, new_bedding_breaks, meets_bedding` (0 / 1).
pub fn timeseries_csv(
    records: &[Record],
    clusters: &[String],
    wells: &[String],
    bedding: bool,
) -> csv::Result<Vec<u8>> {
    let wells = if wells.len() > 1 { wells } else { &[] };
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = COLUMNS.iter().map(|s| s.to_string()).collect();
    for c in clusters {
        for q in ["half_length_m", "max_width_m", "volume_m3"] {
            header.push(format!("{c}_{q}"));
        }
    }
    for wl in wells {
        header.push(format!("{wl}_pressure_pa"));
    }
    if bedding {
        header.extend(BEDDING_COLUMNS.map(String::from));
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
        for i in 0..wells.len() {
            let p = r.well_pressures_pa.get(i).copied().unwrap_or(f64::NAN);
            row.push(format!("{p}"));
        }
        if bedding {
            row.push(format!("{}", r.new_matrix_breaks));
            row.push(format!("{}", r.new_bedding_breaks));
            row.push(format!("{}", u8::from(r.meets_bedding)));
        }
        w.write_record(&row)?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

/// A row of profile.csv: cluster, arc length s (m), x, y (m), pressure (Pa), width (m).
pub type ProfileRow = (String, f64, f64, f64, f64, f64);

/// profile.csv: `cluster, s_m, x_m, y_m, pressure_pa, width_m`.
pub fn profile_csv(rows: &[ProfileRow]) -> csv::Result<Vec<u8>> {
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

/// The rows of a profile.csv, as `profile_csv` writes them.
pub fn read_profile(text: &str) -> Result<Vec<ProfileRow>, String> {
    let mut rd = csv::Reader::from_reader(text.as_bytes());
    let mut out = Vec::new();
    for (i, row) in rd.records().enumerate() {
        let row = row.map_err(|e| format!("row {}: {e}", i + 2))?;
        let num = |c: usize| {
            row.get(c)
                .and_then(|x| x.parse::<f64>().ok())
                .ok_or_else(|| format!("row {}: column {} is not a number", i + 2, c + 1))
        };
        out.push((
            row.get(0).unwrap_or_default().to_string(),
            num(1)?,
            num(2)?,
            num(3)?,
            num(4)?,
            num(5)?,
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What `fracnet plot` reads back from timeseries.csv is what the run wrote (the
    /// values are written in full precision).
    #[test]
    fn timeseries_reads_back_what_was_written() {
        let records: Vec<Record> = (0..4)
            .map(|i| {
                let t = 0.1 * f64::from(i) + 1.0 / 3.0;
                Record {
                    time_s: t,
                    injected_m3: 0.2 * t,
                    stored_m3: 0.15 * t,
                    leaked_m3: 0.05 * t,
                    wellbore_pressure_pa: 4.1e7 + t,
                    net_pressure_pa: 2e6 / t,
                    half_length_m: 3.0 * t,
                    wellbore_width_m: 1e-3 * t,
                    well_pressures_pa: vec![4.1e7 + t, 3.9e7 - t],
                    new_matrix_breaks: i as usize,
                    new_bedding_breaks: 3 - i as usize,
                    meets_bedding: i >= 2,
                    ..Record::default()
                }
            })
            .collect();
        let wells = ["W1".to_string(), "W2".to_string()];
        let csv = timeseries_csv(&records, &[], &wells, true).unwrap();
        let back = read_timeseries(std::str::from_utf8(&csv).unwrap()).unwrap();
        assert_eq!(back, records);
        // With one well, no per-well columns: its pressure is wellbore_pressure_pa.
        let one = timeseries_csv(&records, &[], &wells[..1], false).unwrap();
        let back = read_timeseries(std::str::from_utf8(&one).unwrap()).unwrap();
        assert!(back.iter().all(|r| r.well_pressures_pa.is_empty()));
        assert!(read_timeseries("time_s\n1\n")
            .unwrap_err()
            .contains("no column"));
    }
}
