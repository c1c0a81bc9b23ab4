//! Checkpoints: the whole state of a run, written atomically to `DIR/checkpoint/state.cbor`
//! so that `fracnet resume DIR` continues a stopped or killed run exactly.
//!
//! Format (version [`FORMAT`]): one CBOR map (RFC 8949, written and read with ciborium)
//! holding
//! - `format` (this module's [`FORMAT`]) and `fracnet_version` (the crate version that
//!   wrote it): a checkpoint of another format or version is refused, since the state's
//!   meaning may have changed with the code;
//! - `scenario_text`: the scenario file as the run read it (the run folder's
//!   `scenario.toml`); resuming against another text is refused;
//! - `run`: the [`RunState`] (mechanical state, fluid pressures and volumes, the leak-off
//!   clocks, the driver's phase, step and counters); the mesh, model and network are built
//!   again from the scenario and the state;
//! - `records`: every time-series row so far (timeseries.csv is written again from them,
//!   so a resumed run has neither duplicate nor missing rows);
//! - `frame_times`, `next_frame`, `next_checkpoint`: the output schedule;
//! - `wall_s`: wall time spent so far, and of it `setup_s` and `steps_s` in building the
//!   run and in its time steps (summary.json's `stage_seconds`, which add up the
//!   invocations of a resumed run as its other stages do).
//!
//! Floating-point numbers are stored as IEEE doubles, so a resumed run continues from the
//! very state it saved.

use crate::driver::{Record, RunState};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Version of the checkpoint layout.
pub const FORMAT: u32 = 1;

/// The checkpoint of a run folder.
pub fn path_in(dir: &Path) -> PathBuf {
    dir.join("checkpoint").join("state.cbor")
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    pub format: u32,
    pub fracnet_version: String,
    pub scenario_text: String,
    /// The scenario file's name as the run gave it (summary.json's `scenario_file`).
    pub scenario_file: String,
    pub run: RunState,
    pub records: Vec<Record>,
    pub frame_times: Vec<f64>,
    pub next_frame: f64,
    pub next_checkpoint: f64,
    pub wall_s: f64,
    #[serde(default)]
    pub setup_s: f64,
    #[serde(default)]
    pub steps_s: f64,
}

/// The two fields read first, to refuse a foreign checkpoint before decoding the rest.
#[derive(Deserialize)]
struct Header {
    format: u32,
    fracnet_version: String,
}

/// Why a checkpoint could not be written or used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("cannot read {0}: {1}")]
    Read(String, std::io::Error),
    #[error("cannot write {0}: {1}")]
    Write(String, std::io::Error),
    #[error("{0} is not a fracnet checkpoint: {1}")]
    Decode(String, String),
    #[error(
        "{file} was written by fracnet {found} (checkpoint format {found_format}); this is fracnet {this} (format {this_format}): run the scenario again with this version"
    )]
    Version {
        file: String,
        found: String,
        found_format: u32,
        this: String,
        this_format: u32,
    },
    #[error(
        "{file} belongs to another scenario than {scenario} (the scenario text differs): resume only the run that wrote it"
    )]
    OtherScenario { file: String, scenario: String },
}

/// This crate's version, as checkpoints record it.
pub fn this_version() -> String {
    env!("CARGO_PKG_VERSION").to_string()
}

/// Writes `c` to `path` atomically (temporary sibling, then rename).
pub fn write(path: &Path, c: &Checkpoint) -> Result<(), CheckpointError> {
    let mut bytes = Vec::new();
    ciborium::into_writer(c, &mut bytes).map_err(|e| {
        CheckpointError::Write(
            path.display().to_string(),
            std::io::Error::other(e.to_string()),
        )
    })?;
    crate::output::write_atomic(path, &bytes)
        .map_err(|e| CheckpointError::Write(path.display().to_string(), e))
}

/// Reads the checkpoint at `path` for the scenario whose text is `scenario_text` (named
/// `scenario` in messages): refused when written by another version or format, or for
/// another scenario.
pub fn read(
    path: &Path,
    scenario_text: &str,
    scenario: &str,
) -> Result<Checkpoint, CheckpointError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| CheckpointError::Read(file.clone(), e))?;
    let header: Header = ciborium::from_reader(bytes.as_slice())
        .map_err(|e| CheckpointError::Decode(file.clone(), e.to_string()))?;
    if header.format != FORMAT || header.fracnet_version != this_version() {
        return Err(CheckpointError::Version {
            file,
            found: header.fracnet_version,
            found_format: header.format,
            this: this_version(),
            this_format: FORMAT,
        });
    }
    let c: Checkpoint = ciborium::from_reader(bytes.as_slice())
        .map_err(|e| CheckpointError::Decode(file.clone(), e.to_string()))?;
    if c.scenario_text != scenario_text {
        return Err(CheckpointError::OtherScenario {
            file,
            scenario: scenario.into(),
        });
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::driver::ScenarioRun;
    use crate::scenario::Scenario;

    const SMOKE: &str = include_str!("../../../scenarios/smoke.toml");

    /// A run saved after a few steps, written, read back and restored, continues to the
    /// same end as the run that was never saved: every time-series number and the final
    /// state equal (bit for bit: the restored run repeats the same operations).
    #[test]
    fn a_restored_run_continues_exactly() {
        let s = Scenario::from_str(SMOKE, "smoke.toml").unwrap();
        let mut a = ScenarioRun::new(&s).unwrap();
        let mut rows_a = Vec::new();
        for _ in 0..4 {
            rows_a.push(a.step().unwrap().1);
        }
        let tmp = crate::scratch("fracnet-ckpt-");
        let dir = tmp.path();
        let path = path_in(dir);
        let c = Checkpoint {
            format: FORMAT,
            fracnet_version: this_version(),
            scenario_text: SMOKE.into(),
            scenario_file: "smoke.toml".into(),
            run: a.save_state(),
            records: rows_a.clone(),
            frame_times: vec![],
            next_frame: 0.25,
            next_checkpoint: 1.0,
            wall_s: 0.0,
            setup_s: 0.0,
            steps_s: 0.0,
        };
        write(&path, &c).unwrap();
        let back = read(&path, SMOKE, "smoke.toml").unwrap();
        assert_eq!(back, c, "the file holds the state exactly");
        let mut b = ScenarioRun::restore(&s, back.run).unwrap();
        let mut rows_b = rows_a.clone();
        while !a.finished() {
            rows_a.push(a.step().unwrap().1);
        }
        while !b.finished() {
            rows_b.push(b.step().unwrap().1);
        }
        assert!(rows_a.len() > 8, "the continued part must have steps");
        assert_eq!(rows_a, rows_b);
        assert_eq!(a.sim.state, b.sim.state);
        assert_eq!(a.sim.balance_error(), b.sim.balance_error());
        // Another scenario text, another version: refused.
        let other = SMOKE.replace("seed = 7", "seed = 8");
        assert!(matches!(
            read(&path, &other, "other.toml"),
            Err(CheckpointError::OtherScenario { .. })
        ));
        let old = Checkpoint {
            fracnet_version: "0.0.1".into(),
            ..c
        };
        write(&path, &old).unwrap();
        let e = read(&path, SMOKE, "smoke.toml").unwrap_err();
        assert!(e.to_string().contains("0.0.1"), "{e}");
    }
}
