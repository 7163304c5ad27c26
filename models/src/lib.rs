//! The models of Anguilla, built on its graph: fixed benchmark workloads, geometry, and later
//! structure, fluid, the eel co-design and measured-data assimilation.
//!
//! - `bench`: the fixed workloads of BENCHMARKS.md, shared by `anguilla bench` and `benches/`.
//! - `error`: [`ModelError`].
//! - [`geometry`]: B-spline volumes, FFD, sectional parametrization, the nested solve, the eel
//!   body and actuator-module meshes (a public module: its API is large enough to keep
//!   namespaced, `anguilla_models::geometry::…`).
//! - [`io`]: VTK .vtu write/read, Gmsh .msh 4.1 import, SVG plots, atomic writes (public, like
//!   `geometry`).
#![warn(missing_docs)]

pub mod bench;
mod error;
pub mod geometry;
pub mod io;

pub use bench::{
    AllocationCounter, B0Graph, B0Options, B0Report, B3Graph, B3Options, B3Report, B4Record, BenchOptions, BenchRecord,
    Benchmark, CountingAllocator, HS_PROBLEMS, HsProblem, NotAvailable, UnknownBenchmark, b3_implicit_options,
    build_b0, build_b3, hs_problem, negative_laplacian, run_b0, run_b3, run_b4, run_b4_problem, run_benchmark,
};
pub use error::ModelError;
