//! The eel models' errors: the structure's, the geometry's and the fluid's, and checkpoints.

use crate::fluid::FluidError;
use crate::geometry::GeometryError;
use crate::structure::StructureError;
use anguilla_graph::{EvalError, GraphError};

/// An error of the eel robot's models: the actuator module's structure or geometry failed, a
/// design is outside its bounds, or a checkpoint cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EelError {
    /// The structural model failed (bad material, mesh or load; a load it cannot carry).
    #[error(transparent)]
    Structure(#[from] StructureError),
    /// The geometry model failed or a design is outside its bounds.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// The fluid model failed (a panel surface that cannot carry panels).
    #[error(transparent)]
    Fluid(#[from] FluidError),
    /// A checkpoint that cannot be read or written, or belongs to another problem.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// Building the model's graph failed.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// Running the model's program failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
}
