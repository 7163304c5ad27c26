//! Nearly incompressible hyperelastic finite elements of the actuator module as an implicit
//! graph model, with a material library (paper §3, `reference/paper-model-chain.md`).
//!
//! - `material`: the laws of `CLI.md` (neo-Hookean as the paper's, Gent, Yeoh, Mooney–Rivlin,
//!   Ogden, Ogden–Roxburgh softening) and homogeneous coupon deformations.
// Comparisons are written `!(x > 0.0)` on purpose so NaN fails them, and index loops follow
// the tensor index notation of the formulas they implement.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

mod assemble;
mod element;
mod error;
mod loads;
mod material;
mod mesh;
mod module;
mod newton;
mod op;
mod outputs;
mod stepping;
mod vtu;

pub use assemble::Assembly;
pub use element::{CellShape, ElementKind};
pub use error::StructureError;
pub use material::homogeneous::{CouponMode, CouponPoint, coupon_curve};
pub use material::{Law, MAX_PARAMS, Material, Tangent9};
pub use module::{
    BendingOptions, BendingPoint, BendingResult, MODULE_HEIGHT_M, MODULE_LENGTH_M, MODULE_WIDTH_M, SOFT_REGION,
    STIFF_REGION, baseline_parameters, module_problem, simulate_bending,
};
pub use newton::{FemNewton, FemNewtonOptions};
pub use op::{FemResidual, FemResidualJvp, FemResidualVjp, fem_residual};
pub use outputs::{
    OutputKind, StructureOutput, StructureOutputJvp, StructureOutputVjp, max_principal_stretch, reaction_forces,
    strain_energy, structure_output,
};
pub use stepping::{SolveOptions, StepOptions, StepReport, StructureGraph, step_to, structure_solve};
pub use vtu::solution_vtu;

#[cfg(test)]
mod tests;
pub use mesh::{FemMesh, PressureLoad, StructureProblem, box_mesh};
