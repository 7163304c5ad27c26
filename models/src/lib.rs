//! The models of Anguilla, built on its graph: fixed benchmark workloads (`bench`), and later
//! geometry, structure, fluid, the eel co-design and measured-data assimilation.
//!
//! - `assimilation`: measured data, calibration and discrepancy discovery.
//! - `bench`: the fixed workloads of BENCHMARKS.md, shared by `anguilla bench` and `benches/`.
//! - `error`: [`ModelError`].
//! - `structure`: hyperelastic finite elements of the actuator module, materials, coupons.
#![warn(missing_docs)]

pub mod assimilation;
pub mod bench;
mod error;
mod structure;

pub use bench::{
    AllocationCounter, B0Graph, B0Options, B0Report, B4Record, BenchOptions, BenchRecord, Benchmark, CountingAllocator,
    HS_PROBLEMS, HsProblem, NotAvailable, UnknownBenchmark, build_b0, hs_problem, run_b0, run_b4, run_b4_problem,
    run_benchmark,
};
pub use error::ModelError;
pub use structure::{CouponMode, CouponPoint, Law, MAX_PARAMS, Material, StructureError, Tangent9, coupon_curve};
