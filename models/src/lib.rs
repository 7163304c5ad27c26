//! The models of Anguilla, built on its graph: fixed benchmark workloads (`bench`), and later
//! geometry, structure, fluid, the eel co-design and measured-data assimilation.
//!
//! - `geometry`: B-spline volumes, FFD, sectional parametrization, the nested solve, the eel
//!   body and actuator-module meshes.
#![warn(missing_docs)]

pub mod geometry;
