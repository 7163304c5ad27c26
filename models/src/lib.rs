//! The models of Anguilla, built on its graph: fixed benchmark workloads (`bench`), and later
//! geometry, structure, fluid, the eel co-design and measured-data assimilation.
//!
//! - `bench`: the fixed workloads of BENCHMARKS.md, shared by `anguilla bench` and `benches/`.
//! - `error`: [`ModelError`].
//! - `structure`: hyperelastic finite elements of the actuator module, materials, coupons.
#![warn(missing_docs)]

pub mod bench;
mod error;
mod structure;

pub use bench::{
    AllocationCounter, B0Graph, B0Options, B0Report, B2Options, B2Report, B4Record, BenchOptions, BenchRecord,
    Benchmark, CountingAllocator, HS_PROBLEMS, HsProblem, NotAvailable, UnknownBenchmark, b2_problem, build_b0,
    hs_problem, run_b0, run_b2, run_b4, run_b4_problem, run_benchmark,
};
pub use error::ModelError;
pub use structure::{
    Assembly, BendingOptions, BendingPoint, BendingResult, CellShape, CouponMode, CouponPoint, ElementKind, FemMesh,
    FemNewton, FemNewtonOptions, FemResidual, FemResidualJvp, FemResidualVjp, Law, MAX_PARAMS, MODULE_HEIGHT_M,
    MODULE_LENGTH_M, MODULE_WIDTH_M, Material, OutputKind, PressureLoad, SOFT_REGION, STIFF_REGION, SolveOptions,
    StepOptions, StepReport, StructureError, StructureGraph, StructureOutput, StructureOutputJvp, StructureOutputVjp,
    StructureProblem, Tangent9, baseline_parameters, box_mesh, coupon_curve, fem_residual, max_principal_stretch,
    module_problem, reaction_forces, simulate_bending, solution_vtu, step_to, strain_energy, structure_output,
    structure_solve,
};
