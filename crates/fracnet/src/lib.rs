//! fracnet: a 2D finite–discrete element model of hydraulic fracture networks in laminated,
//! naturally fractured shale.
//!
//! Data flows one way: scenario → model (mesh, materials: immutable) → state (displacements,
//! spring states: mutable) → solvers → analysis. See ARCHITECTURE.md.

pub mod checkpoint;
pub mod coupling;
pub mod dfn;
pub mod driver;
pub mod flow;
pub mod material;
pub mod mechanics;
pub mod mesh;
pub mod output;
pub mod reference;
pub mod scaling;
pub mod scenario;
pub mod study;
pub mod verify;

/// A unit test's scratch folder, named `<prefix>…` in the system's temporary folder and
/// removed with everything in it when dropped, whether the test passed or failed.
#[cfg(test)]
pub(crate) fn scratch(prefix: &str) -> tempfile::TempDir {
    tempfile::Builder::new().prefix(prefix).tempdir().unwrap()
}
