//! Fluid flow in the fracture network (eq. 2.1–2.8, 2.36–2.46): the network of broken
//! interfaces connected to the wells (`network`), the lubrication equation on it
//! (`lubrication`) and leak-off into the rock (`leakoff`).

pub mod leakoff;
pub mod lubrication;
pub mod network;
