//! The geometry module's error type: invalid B-spline data, failed fits and projections, design
//! values out of bounds, meshes too large for the memory budget.

use anguilla_graph::{EvalError, GraphError};

/// An error from building, fitting, projecting, parametrizing or meshing geometry.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// B-spline data that cannot define a volume (knots, degrees, control point counts).
    #[error("invalid b-spline: {0}")]
    InvalidSpline(String),
    /// A least-squares fit whose normal equations are singular or did not converge.
    #[error("fit failed: {0}")]
    FitFailed(String),
    /// Input values (points, parameters) that are not finite or have the wrong length.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// A design value outside its bounds (CLI.md): the parameter, its value and the bounds.
    #[error("{name} = {value} is outside its bounds [{lower}, {upper}]")]
    OutOfBounds {
        /// The parameter as the user spells it (`--height-m`, `--width-deltas-m[2]`).
        name: String,
        /// The value given.
        value: f64,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A mesh whose estimated memory exceeds the budget (checked before allocating).
    #[error(
        "refinement level {level} needs about {} MiB for {} nodes, more than the {budget_mib:.0} MiB \
         budget; use a lower --refine",
        readable(*.needed_mib),
        readable(*.n_nodes)
    )]
    MeshTooLarge {
        /// The requested refinement level.
        level: u32,
        /// Estimated node count.
        n_nodes: f64,
        /// Estimated memory in MiB.
        needed_mib: f64,
        /// The budget in MiB.
        budget_mib: f64,
    },
    /// A mesh with an inverted or degenerate element.
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    /// Building the geometry's graph failed.
    #[error(transparent)]
    Graph(#[from] GraphError),
    /// Running the geometry's graph failed (including the nested solve).
    #[error(transparent)]
    Eval(#[from] EvalError),
}

/// A count or size for a message: whole numbers up to a billion, four significant digits in
/// scientific notation beyond (a level of 99 implies a 90-digit node count).
fn readable(v: f64) -> String {
    if v.abs() < 1e9 { format!("{v:.0}") } else { format!("{v:.3e}") }
}
