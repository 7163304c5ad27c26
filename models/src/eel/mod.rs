//! The eel robot's models: the actuator module — its mesh on the geometry model's body,
//! regions, chamber loads and clamp, the design (height, width deltas) composed with the
//! structure solve, checkpoints of a load path, and the bending study — the dynamic geometry
//! of the swimming body and its energy cost, and later the co-design.
//!
//! The generic finite elements it runs on are [`crate::structure`]; the body and the module
//! meshes come from [`crate::geometry`].
//!
//! - `module`: the actuator module as a structural problem (regions, push–pull chamber loads,
//!   mid-plane clamp, the contact fill), its dimensions and refinement levels.
//! - `design`: the geometry model (height, width deltas → module nodes) composed with the
//!   structure solve, so derivatives with respect to the design are graph traversal.
//! - `bending`: the virtual bending experiment (angle and applied work over a pressure range).
//! - `checkpoint`: checkpoints of a bending run's load path.
//! - `dynamic`: the dynamic geometry (displacement fit, mirrored strokes, phased modules with
//!   first-order extrapolation, the body and panel nodes at every instant, their velocities).
//! - `energy`: the energy cost `CoT = W·f/U`.
//! - `swim`: the whole chain from the design and control to the panel nodes and the energy cost.
//! - `error`: [`EelError`].
// Comparisons are written `!(x > 0.0)` on purpose so NaN fails them.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod bending;
mod checkpoint;
mod design;
mod dynamic;
mod energy;
mod error;
mod module;
mod swim;

pub use bending::{BendingOptions, BendingPoint, BendingResult, simulate_bending};
pub use checkpoint::BendingCheckpoint;
pub use design::{
    DesignGraph, ModuleDesign, ModuleOptions, baseline_geometry, baseline_module_mesh, baseline_module_mesh_divided,
    baseline_module_mesh_with_fill, design_module_nodes, module_design_graph, reconstruction_error_m,
};
pub use dynamic::{
    DEFAULT_STEPS_PER_CYCLE, DISPLACEMENT_DEGREE, DynamicGeometry, DynamicOptions, Kinematics, ModuleSpan,
    N_CONTROL_VECTORS, displacement_basis, displacement_fit, displacement_fit_matrix, dynamic_body_points,
    dynamic_mesh_nodes, kinematics, module_u_range, nodal_displacement, split_instants,
};
pub use energy::cost_of_transport;
pub use error::EelError;
pub use module::{
    CONTACT_FILL, DEFAULT_MODULE_LEVEL, FILL_REGION, MAX_MODULE_DIVISIONS, MAX_MODULE_LEVEL, MODULE_HEIGHT_M,
    MODULE_LENGTH_M, MODULE_WIDTH_M, SOFT_REGION, STIFF_REGION, baseline_parameters, hex_mesh_problem, module_hex_mesh,
    module_problem,
};
pub use swim::{SwimGraph, SwimPoint, SwimSetup};

#[cfg(test)]
mod angle_tests;
#[cfg(test)]
mod contact_tests;
#[cfg(test)]
mod dynamic_tests;
#[cfg(test)]
mod tests;
