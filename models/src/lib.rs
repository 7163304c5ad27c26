//! The models of Anguilla, built on its graph: fixed benchmark workloads (`bench`), and later
//! geometry, structure, fluid, the eel co-design and measured-data assimilation.
//!
//! - `bench`: the fixed workloads of BENCHMARKS.md, shared by `anguilla bench` and `benches/`.
//! - `error`: [`ModelError`].
//! - `structure`: hyperelastic finite elements of the actuator module, materials, coupons.
#![warn(missing_docs)]

mod bench;
mod error;
mod structure;

pub use bench::{
    AllocationCounter, B0Graph, B0Options, B0Report, B2Options, B2Report, BenchOptions, BenchRecord, Benchmark, CountingAllocator,
    NotAvailable, UnknownBenchmark, b2_problem, build_b0, run_b0, run_b2, run_benchmark,
};
pub use error::ModelError;
pub use structure::{
    Assembly, CellShape, CouponMode, MODULE_HEIGHT_M, MODULE_LENGTH_M, MODULE_WIDTH_M, SOFT_REGION, STIFF_REGION,
    BendingOptions, BendingPoint, BendingResult, baseline_parameters, module_problem, simulate_bending, solution_vtu, CouponPoint, ElementKind, FemMesh, FemNewton, FemNewtonOptions, FemResidual,
    FemResidualJvp, FemResidualVjp, Law, MAX_PARAMS, Material, OutputKind, PressureLoad, SolveOptions, StepOptions,
    StepReport, StructureError, StructureGraph, StructureOutput, StructureOutputJvp, StructureOutputVjp,
    StructureProblem, Tangent9, box_mesh, coupon_curve, fem_residual, max_principal_stretch, reaction_forces,
    step_to, strain_energy, structure_output, structure_solve,
};
