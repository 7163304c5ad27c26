//! The models of Anguilla, built on its graph, one namespaced module per discipline
//! (`anguilla_models::structure::…`, `anguilla_models::eel::…`, `anguilla_models::bench::…`);
//! only [`ModelError`] is at the root.
//!
//! - [`assimilation`]: measured data, calibration and discrepancy discovery.
//! - [`bench`]: the fixed workloads of BENCHMARKS.md, shared by `anguilla bench` and `benches/`.
//! - [`eel`]: the eel robot's models: the actuator module (mesh, regions, loads, design →
//!   structure, checkpoints, the bending study), later the dynamic geometry, energy cost and
//!   co-design.
//! - [`fluid`]: the unsteady panel method and the boundary layer of the swimming body.
//! - [`geometry`]: B-spline volumes, FFD, sectional parametrization, the nested solve, the eel
//!   body and actuator-module meshes.
//! - [`io`]: VTK .vtu write/read, Gmsh .msh 4.1 import, SVG plots, atomic writes.
//! - [`structure`]: generic hyperelastic finite elements (materials, elements, assembly, the
//!   implicit solve, load stepping, outputs), verified on coupons, beams and a sphere.
//! - `error`: [`ModelError`].
#![warn(missing_docs)]

pub mod assimilation;
pub mod bench;
pub mod eel;
mod error;
pub mod fluid;
pub mod geometry;
pub mod io;
pub mod structure;

pub use error::ModelError;
