//! The models of Anguilla, built on its graph: fixed benchmark workloads, geometry, and later
//! structure, fluid, the eel co-design and measured-data assimilation.
//!
//! - `assimilation`: measured data, calibration and discrepancy discovery.
//! - `bench`: the fixed workloads of BENCHMARKS.md, shared by `anguilla bench` and `benches/`.
//! - `error`: [`ModelError`].
//! - [`fluid`]: the unsteady panel method and the boundary layer of the swimming body (public,
//!   like `geometry`).
//! - [`geometry`]: B-spline volumes, FFD, sectional parametrization, the nested solve, the eel
//!   body and actuator-module meshes (a public module: its API is large enough to keep
//!   namespaced, `anguilla_models::geometry::…`).
//! - [`io`]: VTK .vtu write/read, Gmsh .msh 4.1 import, SVG plots, atomic writes (public, like
//!   `geometry`).
//! - `structure`: hyperelastic finite elements of the actuator module, materials, coupons.
#![warn(missing_docs)]

pub mod assimilation;
pub mod bench;
mod error;
pub mod fluid;
pub mod geometry;
pub mod io;
mod structure;

pub use bench::{
    AllocationCounter, B0Graph, B0Options, B0Report, B2Options, B2Report, B3Graph, B3Options, B3Report, B4Record,
    BenchOptions, BenchRecord, Benchmark, CountingAllocator, HS_PROBLEMS, HsProblem, NotAvailable, UnknownBenchmark,
    b2_problem, b3_implicit_options, build_b0, build_b3, hs_problem, negative_laplacian, run_b0, run_b2, run_b3,
    run_b4, run_b4_problem, run_benchmark,
};
pub use error::ModelError;
pub use structure::{
    Assembly, BendingCheckpoint, BendingOptions, BendingPoint, BendingResult, CONTACT_FILL, CellShape, CouponMode,
    CouponPoint, DEFAULT_MODULE_LEVEL, DesignGraph, ElementKind, FILL_REGION, FemMesh, FemNewton, FemNewtonOptions,
    FemResidual, FemResidualJvp, FemResidualVjp, GROW_WITHIN_ITERATIONS, Law, MAX_MODULE_DIVISIONS, MAX_MODULE_LEVEL,
    MAX_PARAMS, MODULE_HEIGHT_M, MODULE_LENGTH_M, MODULE_WIDTH_M, Material, ModuleDesign, ModuleOptions, ObservedOrder,
    OutputKind, PressureLoad, SOFT_REGION, STIFF_REGION, STRUCTURE_LABEL, SolveOptions, StepOptions, StepReport,
    StructureError, StructureGraph, StructureOutput, StructureOutputJvp, StructureOutputVjp, StructureProblem,
    Tangent9, baseline_geometry, baseline_module_mesh, baseline_module_mesh_divided, baseline_module_mesh_with_fill,
    baseline_parameters, box_mesh, coupon_curve, design_module_nodes, fem_residual, hex_mesh_problem,
    max_principal_stretch, module_design_graph, module_hex_mesh, module_problem, observed_order, reaction_forces,
    reconstruction_error_m, simulate_bending, solution_vtu, sphere_layer_nodes, sphere_octant_problem, step_to,
    strain_energy, structure_linear_solver, structure_output, structure_solve,
};
