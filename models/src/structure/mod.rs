//! Nearly incompressible hyperelastic finite elements as an implicit graph model, with a
//! material library (paper §3, `reference/paper-model-chain.md`). Generic: the actuator module
//! built on them is the `eel` module.
//!
//! - `material`: the laws of `CLI.md` (neo-Hookean as the paper's, Gent, Yeoh, Mooney–Rivlin,
//!   Ogden, Ogden–Roxburgh softening) with tangents and parameter sensitivities, and
//!   homogeneous coupon deformations through the same code.
//! - `element`: hex8 with full integration, hex8 mean dilatation (Q1/P0, locking free), tet4.
//! - `mesh`: meshes, regions, pressure loads, clamps; a structured box mesh.
//! - `loads`: facet pressure (follower by Nanson's formula, or dead) and its stiffness.
//! - `assemble`: free-dof map, fixed CSR pattern with precomputed positions, residual, tangent,
//!   forward and reverse products.
//! - `op`: the graph operations `fem_residual` (tangent as local Jacobian) and its rules.
//! - `newton`: full-step Newton for nearly incompressible solids.
//! - `stepping`: the implicit solve, linear-solver choice, adaptive load stepping, the
//!   [`StructureGraph`] builder.
//! - `outputs`: applied work, bending angle, chamber volume change, mean displacement (graph
//!   operations), principal stretch, reactions, strain energy.
//! - `convergence`: observed order of convergence and Richardson extrapolation over meshes.
//! - `sphere`: the octant of a thick-walled sphere under cavity pressure (verification).
//! - `vtu`: solution output as VTK unstructured grid.
// Comparisons are written `!(x > 0.0)` on purpose so NaN fails them, and index loops follow
// the tensor index notation of the formulas they implement.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

mod assemble;
mod convergence;
mod element;
mod error;
mod loads;
mod material;
mod mesh;
mod newton;
mod op;
mod outputs;
mod sphere;
mod stability;
mod stepping;
mod vtu;

pub use assemble::Assembly;
pub use convergence::{ObservedOrder, observed_order};
pub use element::{CellShape, ElementKind};
pub use error::{DomainViolation, MeshPart, SolverReport, StructureError};
pub use material::homogeneous::{CouponMode, CouponPoint, coupon_curve};
pub use material::{Law, MAX_PARAMS, Material, Tangent9};
pub use mesh::{FemMesh, PressureLoad, StructureProblem, box_mesh};
pub use newton::{FemNewton, FemNewtonOptions};
pub use op::{FemResidual, FemResidualJvp, FemResidualVjp, fem_residual};
pub use outputs::{
    OutputKind, StructureOutput, StructureOutputJvp, StructureOutputVjp, max_principal_stretch, reaction_forces,
    strain_energy, structure_output,
};
pub use sphere::{sphere_layer_nodes, sphere_octant_problem};
pub use stepping::{
    GROW_WITHIN_ITERATIONS, INTERMEDIATE_RTOL, STRUCTURE_LABEL, SolveOptions, StepOptions, StepReport, StructureGraph,
    step_to, structure_linear_solver, structure_solve,
};
pub use vtu::solution_vtu;

/// Internals the eel's tests measure the module mesh with: the bending-angle functional on
/// prescribed displacement fields, and the facet flux that gives a chamber's volume.
#[cfg(test)]
pub(crate) use {
    element::shape::facet_rule,
    loads::flux,
    outputs::{BendingAngle, Functional},
};

#[cfg(test)]
mod sphere_tests;
#[cfg(test)]
mod tests;
