//! The eel robot's models: the actuator module — its mesh on the geometry model's body,
//! regions, chamber loads and clamp, the design (height, width deltas) composed with the
//! structure solve, checkpoints of a load path, and the bending study — the dynamic geometry
//! of the swimming body, its forces and energy cost, and the co-design problems.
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
//! - `swim`: the whole chain from the design and control to the panel nodes, the fluid's
//!   forces and the energy cost.
//! - `codesign`: the co-design problems of the paper's Table II marked on that chain.
//! - `error`: [`EelError`].
// Comparisons are written `!(x > 0.0)` on purpose so NaN fails them.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod bending;
mod checkpoint;
mod codesign;
mod design;
mod dynamic;
mod energy;
mod error;
mod module;
mod swim;

pub use bending::{BendingOptions, BendingPoint, BendingResult, simulate_bending};
pub use checkpoint::BendingCheckpoint;
pub use codesign::{
    BASELINE_SPEED_M_S, BODY_LENGTHS_PER_SECOND, CodesignGraph, FREQUENCY_BOUNDS_HZ, FREQUENCY_SCALER, HEIGHT_SCALER,
    NET_FORCE_SCALER, OBJECTIVE_SCALER, PRESSURE_BOUNDS_PA, PRESSURE_SCALER, Parametrization, StructureClock,
    WIDTH_SCALER, check_control,
};
pub use design::{
    DesignGraph, ModuleDesign, ModuleOptions, baseline_geometry, baseline_module_mesh, baseline_module_mesh_divided,
    baseline_module_mesh_with_fill, design_module_nodes, module_design_graph, module_design_graph_on,
    reconstruction_error_m,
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
pub use swim::{SwimFluid, SwimFluidOptions, SwimGraph, SwimPoint, SwimSetup, WidthInputs};

#[cfg(test)]
mod angle_tests;
#[cfg(test)]
mod contact_tests;
#[cfg(test)]
mod dynamic_tests;
#[cfg(test)]
mod swim_tests;
#[cfg(test)]
mod tests;
