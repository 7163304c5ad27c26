//! The models crate's error type.

use crate::eel::EelError;
use crate::fluid::{BoundaryLayerError, FluidError};
use crate::structure::StructureError;
use anguilla_graph::{EvalError, GraphError};
use anguilla_solvers::OptimizeError;

/// An error from building or running a model or benchmark workload.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// Building or transforming the model's graph failed.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// Running a compiled program of the model failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The structural model failed (bad material, mesh or load; a load it cannot carry).
    #[error(transparent)]
    Structure(#[from] StructureError),
    /// The eel robot's models failed (the actuator module's design, bending run or checkpoint).
    #[error(transparent)]
    Eel(#[from] EelError),
    /// The panel method failed (a surface that cannot carry panels, sizes that do not fit).
    #[error(transparent)]
    Fluid(#[from] FluidError),
    /// The boundary layer's input was bad when the program ran (a line and station named).
    #[error(transparent)]
    BoundaryLayer(#[from] BoundaryLayerError),
    /// Setting up an optimization or estimation problem failed.
    #[error(transparent)]
    Optimize(#[from] OptimizeError),
    /// Geometry (B-splines, FFD, the nested solve, meshes) failed.
    #[error(transparent)]
    Geometry(#[from] crate::geometry::GeometryError),
    /// Reading or writing a file (VTK, Gmsh, SVG) failed.
    #[error(transparent)]
    Io(#[from] crate::io::IoError),
    /// A value about to be written is NaN or infinite (nothing is written).
    #[error("{what} is {value}: not finite, nothing written")]
    NonFiniteOutput {
        /// Where: the file or frame, the column or field, the row or panel.
        what: String,
        /// The value found.
        value: f64,
    },
    /// An option has a value the model or workload cannot use.
    #[error("{option}: {message}")]
    InvalidOption {
        /// The option, as the user spelled it (`--size`).
        option: String,
        /// What was expected and what was found.
        message: String,
    },
}
